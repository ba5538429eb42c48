//! `export`: the actor as ONNX and safetensors, read back by independent implementations
//! (tract-onnx, the safetensors crate) and checked against the Burn actor to 1e-5 on a few
//! hundred observations; the card says how to build the observation; bad input is refused.

mod common;

use std::path::Path;

use common::{fails_with, succeeds};
use prm_ddpg::experiment::load_policy;
use rand::{Rng, SeedableRng};
use tract_onnx::prelude::*;

const POLICY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/ddpg-fe");
/// Observations checked.
const N: usize = 300;

/// The Burn actor's actions on `N` seeded observations in [-1, 1].
fn reference(policy: &Path) -> (usize, Vec<f32>, Vec<f32>) {
    let file = prm_ddpg::experiment::resolve_policy(policy).unwrap();
    let (agent, cfg) = load_policy(&file).unwrap();
    let d = prm_ddpg::env::obs_dim(cfg.lidar.beams, cfg.env.scan_stack);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let obs: Vec<f32> = (0..N * d).map(|_| rng.random_range(-1.0f32..=1.0)).collect();
    let actions = agent.act(&obs, N).unwrap();
    (d, obs, actions)
}

fn close(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    let worst = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "{what}: largest difference {worst}");
}

#[test]
fn onnx_runs_in_tract_as_the_actor_does() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("actor.onnx");
    succeeds(&["export", "--checkpoint", POLICY, "--format", "onnx", "--out", out.to_str().unwrap()]);
    let (d, obs, want) = reference(Path::new(POLICY));
    let model = tract_onnx::onnx()
        .model_for_path(&out)
        .unwrap()
        .with_input_fact(0, f32::fact([N, d]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let input: Tensor = tract_ndarray::Array2::from_shape_vec((N, d), obs).unwrap().into();
    let result = model.run(tvec!(input.into())).unwrap();
    let got: Vec<f32> = result[0].to_array_view::<f32>().unwrap().iter().copied().collect();
    close(&got, &want, "onnx");
    // The card beside it describes this policy's observation.
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("actor.json")).unwrap()).unwrap();
    assert_eq!(card["obs_dim"], d);
    assert_eq!(card["beam_angles_rad"].as_array().unwrap().len(), d - 4);
    assert_eq!(card["rays_per_beam"], 1, "the shipped policy reads one ray a beam");
    assert_eq!(card["control_period_s"], 0.1);
}

#[test]
fn safetensors_hold_pytorch_layout_weights_that_give_the_actors_actions() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("actor.safetensors");
    succeeds(&["export", "--checkpoint", POLICY, "--format", "safetensors", "--out", out.to_str().unwrap()]);
    let bytes = std::fs::read(&out).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (d, obs, want) = reference(Path::new(POLICY));
    // nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh): Linear weights [out, in].
    let layer = |k: usize| {
        let w = st.tensor(&format!("{k}.weight")).unwrap();
        let b = st.tensor(&format!("{k}.bias")).unwrap();
        assert_eq!(w.dtype(), safetensors::Dtype::F32);
        let f = |t: &safetensors::tensor::TensorView| -> Vec<f32> {
            t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
        };
        (w.shape().to_vec(), f(&w), f(&b))
    };
    let layers = [layer(0), layer(2), layer(4)];
    assert_eq!(layers[0].0, vec![50, d]);
    assert_eq!(layers[2].0, vec![2, 50]);
    let mut got = Vec::with_capacity(N * 2);
    for row in obs.chunks_exact(d) {
        let mut x = row.to_vec();
        for (k, (shape, w, b)) in layers.iter().enumerate() {
            let (o, i) = (shape[0], shape[1]);
            x = (0..o).map(|r| b[r] + (0..i).map(|c| w[r * i + c] * x[c]).sum::<f32>()).collect();
            x = x.into_iter().map(|v| if k == 2 { v.tanh() } else { v.max(0.0) }).collect();
        }
        got.extend(x);
    }
    close(&got, &want, "safetensors");
    assert!(st.tensor("4.weight").is_ok() && st.names().len() == 6);
}

#[test]
fn export_refuses_what_it_cannot_write() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fails_with(
        &["export", "--checkpoint", d.to_str().unwrap(), "--format", "onnx", "--out", "x.onnx"],
        &[d.to_str().unwrap()],
    );
    let json = d.join("card.json");
    fails_with(&["export", "--checkpoint", POLICY, "--format", "onnx", "--out", json.to_str().unwrap()], &[".json"]);
    let damaged = d.join("policy.bin");
    std::fs::write(&damaged, b"PRMDDPG\0 not a policy").unwrap();
    fails_with(
        &["export", "--checkpoint", damaged.to_str().unwrap(), "--format", "onnx", "--out", "x.onnx"],
        &["policy.bin"],
    );
    assert!(!Path::new("x.onnx").exists());
}
