//! `export`: the actor as ONNX and safetensors, read back by independent implementations
//! (tract-onnx, the safetensors crate) and checked against the Burn actor to 1e-5 on a few
//! hundred observations; the card says how to build the observation; bad input is refused.
//! An ensemble exports whole: the ONNX graph picks the action by the ensemble's rule as
//! `rl::Policy` does (and, driven in the simulator, drives as it does), and the safetensors
//! file holds every member's networks.

mod common;

use std::path::Path;

use common::{fails_with, succeeds};
use prm_ddpg::experiment::{load_policies, load_policy, policy_of};
use prm_ddpg::export::{MemberLayers, actor_layers, critic_layers, onnx_ensemble_bytes};
use prm_ddpg::rl::{AgentConfig, Combine, Learner, Policy};
use rand::{Rng, SeedableRng};
use tract_onnx::prelude::*;

const POLICY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/ddpg-fe");
/// Three seeds driving as one (critic rule).
const ENSEMBLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist-ensemble");
/// Observations checked.
const N: usize = 300;

/// The Burn actor's actions on `N` seeded observations in [-1, 1].
fn reference(policy: &Path) -> (usize, Vec<f32>, Vec<f32>) {
    let file = prm_ddpg::experiment::resolve_policy(policy).unwrap();
    let (agent, cfg) = load_policy(&file).unwrap();
    let d = prm_ddpg::env::obs_dim(cfg.lidar.beams, &cfg.env);
    let obs = observations(N, d);
    let actions = agent.act(&obs, N).unwrap();
    (d, obs, actions)
}

/// `n` seeded observations of `d` values in [-1, 1].
fn observations(n: usize, d: usize) -> Vec<f32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    (0..n * d).map(|_| rng.random_range(-1.0f32..=1.0)).collect()
}

/// The ONNX model at `path` run by tract on `n` observations of `d` values.
fn run_onnx(path: &Path, n: usize, d: usize, obs: &[f32]) -> Vec<f32> {
    let model = tract_onnx::onnx()
        .model_for_path(path)
        .unwrap()
        .with_input_fact(0, f32::fact([n, d]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let input: Tensor = tract_ndarray::Array2::from_shape_vec((n, d), obs.to_vec()).unwrap().into();
    let result = model.run(tvec!(input.into())).unwrap();
    result[0].to_array_view::<f32>().unwrap().iter().copied().collect()
}

/// Per observation: each member's proposal, and the members' summed value of each proposal
/// (the critic rule's score, as `Policy` computes it).
fn proposals_and_scores(learners: &[Learner], row: &[f32]) -> (Vec<[f32; 2]>, Vec<f64>) {
    let proposals: Vec<[f32; 2]> = learners
        .iter()
        .map(|l| {
            let a = l.act(row, 1).unwrap();
            [a[0], a[1]]
        })
        .collect();
    let scores = proposals
        .iter()
        .map(|p| learners.iter().map(|l| f64::from(l.as_ddpg().unwrap().value(row, p, 1).unwrap()[0])).sum())
        .collect();
    (proposals, scores)
}

/// Checks an exported critic-rule ensemble's actions `got` against `Policy`'s: equal to 1e-5
/// except where two proposals' scores are within float rounding of each other (the graph
/// averages in f32 where `Policy` sums in f64), and there one of those proposals. Returns how
/// many observations each member's proposal drove.
fn check_critic_rule(learners: &[Learner], d: usize, obs: &[f32], got: &[f32]) -> Vec<usize> {
    let policy = Policy::ensemble(learners, Combine::Critic).unwrap();
    let mut driven = vec![0; learners.len()];
    for (k, (row, g)) in obs.chunks_exact(d).zip(got.chunks_exact(2)).enumerate() {
        let want = policy.act(row).unwrap();
        let (proposals, scores) = proposals_and_scores(learners, row);
        let best = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let near: Vec<usize> = (0..scores.len()).filter(|&i| best - scores[i] <= 1e-5 * (1.0 + best.abs())).collect();
        let same = |a: &[f32], b: &[f32; 2]| (a[0] - b[0]).abs() <= 1e-5 && (a[1] - b[1]).abs() <= 1e-5;
        assert!(
            same(g, &want) || near.iter().any(|&i| same(g, &proposals[i])),
            "observation {k}: exported {g:?}, eval's rule {want:?}, proposals {proposals:?}, scores {scores:?}"
        );
        if let Some(i) = proposals.iter().position(|p| same(g, p)) {
            driven[i] += 1;
        }
    }
    driven
}

/// A safetensors F32 tensor's values.
fn floats(t: &safetensors::tensor::TensorView) -> Vec<f32> {
    t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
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
    let got = run_onnx(&out, N, d, &obs);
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
        (w.shape().to_vec(), floats(&w), floats(&b))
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
fn an_ensemble_exports_as_one_onnx_graph_that_picks_as_eval_does() {
    let dir = tempfile::tempdir().unwrap();
    let loaded = load_policies(&[ENSEMBLE.into()]).unwrap();
    let d = prm_ddpg::env::obs_dim(loaded.cfg.lidar.beams, &loaded.cfg.env);
    let obs = observations(N, d);
    // The rule ensemble.toml names (critic), and the mean asked on the command line.
    let critic = dir.path().join("ensemble.onnx");
    succeeds(&["export", "--checkpoint", ENSEMBLE, "--format", "onnx", "--out", critic.to_str().unwrap()]);
    let got = run_onnx(&critic, N, d, &obs);
    let driven = check_critic_rule(&loaded.learners, d, &obs, &got);
    assert_eq!(driven.iter().sum::<usize>(), N, "every action is one member's proposal: {driven:?}");
    assert!(driven.iter().filter(|&&n| n > 0).count() >= 2, "the pick varies between members: {driven:?}");
    let mean = dir.path().join("mean.onnx");
    let args = ["export", "--checkpoint", ENSEMBLE, "--ensemble", "mean", "--format", "onnx", "--out"];
    succeeds(&[&args[..], &[mean.to_str().unwrap()]].concat());
    let want = policy_of(&loaded.learners, Some(Combine::Mean), None).unwrap().unwrap().act_many(&obs, N).unwrap();
    let got_mean = run_onnx(&mean, N, d, &obs);
    close(&got_mean, &want, "mean rule");
    assert!(got_mean.iter().zip(&got).any(|(a, b)| (a - b).abs() > 1e-3), "the two rules give other actions");
    // The card says what the graph does.
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("ensemble.json")).unwrap()).unwrap();
    assert_eq!(card["ensemble"]["members"], 3);
    assert_eq!(card["ensemble"]["combine"], "critic");
    assert_eq!(card["ensemble"]["critics_per_member"], 1);
    assert_eq!(card["obs_dim"], d);
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("mean.json")).unwrap()).unwrap();
    assert_eq!(card["ensemble"]["combine"], "mean");
}

/// Closed loop: the exported ensemble, run by tract at every control step, drives SE's query
/// along the reference path in the simulator as `eval`'s ensemble does, and arrives.
#[test]
fn the_exported_ensemble_drives_a_route_in_the_simulator_as_eval_does() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ensemble.onnx");
    succeeds(&["export", "--checkpoint", ENSEMBLE, "--format", "onnx", "--out", out.to_str().unwrap()]);
    let loaded = load_policies(&[ENSEMBLE.into()]).unwrap();
    let cfg = &loaded.cfg;
    let d = prm_ddpg::env::obs_dim(cfg.lidar.beams, &cfg.env);
    let model = tract_onnx::onnx()
        .model_for_path(&out)
        .unwrap()
        .with_input_fact(0, f32::fact([1, d]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let map = prm_ddpg::sim::maps::load_map(Path::new("se")).unwrap();
    let (start, goal) = (map.start.unwrap(), map.goal.unwrap());
    let world = std::sync::Arc::new(map.world);
    let radius = cfg.robot.radius + cfg.planner.margin;
    let plan = prm_ddpg::planning::reference::reference_path(&world, radius, &start, &goal, &cfg.planner.reference);
    let route = plan.unwrap().path.expect("SE's query has a path").points;
    let pose = prm_ddpg::sim::robot::Pose::new(start.x, start.y, 0.0);
    let policy = Policy::ensemble(&loaded.learners, Combine::Critic).unwrap();
    let drive = |steer: &mut dyn FnMut(&[f32]) -> prm_ddpg::error::Result<[f32; 2]>| {
        let mut env = prm_ddpg::experiment::make_env(cfg, world.clone()).unwrap();
        prm_ddpg::drive::follower::drive_waypoints(&mut env, &world, &route[1..], pose, &cfg.nav, &cfg.drive, steer)
            .unwrap()
            .drive
    };
    let burn = drive(&mut |obs: &[f32]| policy.act(obs));
    let onnx = drive(&mut |obs: &[f32]| {
        let input: Tensor = tract_ndarray::Array2::from_shape_vec((1, d), obs.to_vec()).unwrap().into();
        let a = model.run(tvec!(input.into())).unwrap();
        let a = a[0].to_array_view::<f32>().unwrap();
        Ok([a[[0, 0]], a[[0, 1]]])
    });
    assert_eq!(
        burn.outcome,
        prm_ddpg::drive::Outcome::Arrived,
        "eval's ensemble must arrive for the test to mean anything"
    );
    assert_eq!(onnx.outcome, burn.outcome);
    // Float rounding could part the two drives near the end (here they agree throughout).
    let same = burn
        .trajectory
        .iter()
        .zip(&onnx.trajectory)
        .take_while(|(a, b)| (a.position() - b.position()).norm() < 1e-3)
        .count();
    assert!(10 * same >= 9 * burn.trajectory.len(), "the drives part after {same} of {} steps", burn.trajectory.len());
    assert!((onnx.length - burn.length).abs() < 0.02 * burn.length, "{} m against {} m", onnx.length, burn.length);
}

#[test]
fn td3_ensembles_take_the_smaller_of_each_members_twin_critics() {
    // Fresh TD3 learners (two target critics each), written by the library directly.
    let (d, n) = (6, 200);
    let cfg = AgentConfig { actor_hidden: [16, 16], critic_hidden: [16, 8], ..AgentConfig::default() }.td3();
    let learners: Vec<Learner> = (1..=4).map(|s| Learner::new(d, 0, &cfg, s).unwrap()).collect();
    let members: Vec<MemberLayers> = learners
        .iter()
        .map(|l| {
            let a = l.as_ddpg().unwrap();
            MemberLayers { actor: actor_layers(a).unwrap(), critics: critic_layers(a).unwrap() }
        })
        .collect();
    assert!(members.iter().all(|m| m.critics.len() == 2));
    // No member, or the critic rule without critics, is refused, not written.
    let bare: Vec<MemberLayers> =
        members.iter().map(|m| MemberLayers { actor: m.actor.clone(), critics: Vec::new() }).collect();
    assert!(onnx_ensemble_bytes(&[], Combine::Mean, &Default::default()).is_err());
    assert!(onnx_ensemble_bytes(&bare, Combine::Critic, &Default::default()).is_err());
    assert!(onnx_ensemble_bytes(&bare, Combine::Mean, &Default::default()).is_ok());
    let other = Learner::new(d + 1, 0, &cfg, 9).unwrap();
    let mut mixed = bare.clone();
    mixed.push(MemberLayers { actor: actor_layers(other.as_ddpg().unwrap()).unwrap(), critics: Vec::new() });
    assert!(onnx_ensemble_bytes(&mixed, Combine::Mean, &Default::default()).is_err());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("td3.onnx");
    std::fs::write(&path, onnx_ensemble_bytes(&members, Combine::Critic, &Default::default()).unwrap()).unwrap();
    // Wide inputs, so fresh networks' proposals and values vary enough for the pick to change.
    let obs: Vec<f32> = observations(n, d).into_iter().map(|x| 20.0 * x).collect();
    let driven = check_critic_rule(&learners, d, &obs, &run_onnx(&path, n, d, &obs));
    assert!(driven.iter().filter(|&&k| k > 0).count() >= 2, "the pick varies between members: {driven:?}");
}

#[test]
fn an_ensembles_safetensors_hold_every_members_actor_and_critics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ensemble.safetensors");
    succeeds(&["export", "--checkpoint", ENSEMBLE, "--format", "safetensors", "--out", out.to_str().unwrap()]);
    let bytes = std::fs::read(&out).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let tensor = |name: &str| -> (Vec<usize>, Vec<f32>) {
        let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        (t.shape().to_vec(), floats(&t))
    };
    // y = W x + b with W [out, in], as PyTorch's Linear.
    let linear = |name: &str, x: &[f32]| -> Vec<f32> {
        let ((shape, w), (_, b)) = (tensor(&format!("{name}.weight")), tensor(&format!("{name}.bias")));
        let (o, i) = (shape[0], shape[1]);
        assert_eq!(i, x.len(), "{name}");
        (0..o).map(|r| b[r] + (0..i).map(|c| w[r * i + c] * x[c]).sum::<f32>()).collect()
    };
    let relu = |v: Vec<f32>| -> Vec<f32> { v.into_iter().map(|x| x.max(0.0)).collect() };
    let loaded = load_policies(&[ENSEMBLE.into()]).unwrap();
    let d = prm_ddpg::env::obs_dim(loaded.cfg.lidar.beams, &loaded.cfg.env);
    let obs = observations(60, d);
    let mut got = Vec::new();
    for row in obs.chunks_exact(d) {
        let proposals: Vec<Vec<f32>> = (0..3)
            .map(|k| {
                let x = relu(linear(&format!("members.{k}.actor.0"), row));
                let x = relu(linear(&format!("members.{k}.actor.2"), &x));
                linear(&format!("members.{k}.actor.4"), &x).into_iter().map(f32::tanh).collect()
            })
            .collect();
        let value = |k: usize, a: &[f32]| -> f32 {
            let p = format!("members.{k}.critics.0");
            let s = relu(linear(&format!("{p}.state_fc1"), row));
            let s = linear(&format!("{p}.state_fc2"), &s);
            let h: Vec<f32> =
                s.iter().zip(linear(&format!("{p}.action_fc"), a)).map(|(s, a)| (s + a).max(0.0)).collect();
            linear(&format!("{p}.out"), &h)[0]
        };
        let scores: Vec<f64> = proposals.iter().map(|a| (0..3).map(|k| f64::from(value(k, a))).sum()).collect();
        let best = (1..3).fold(0, |b, i| if scores[i] > scores[b] { i } else { b });
        got.extend_from_slice(&proposals[best]);
    }
    check_critic_rule(&loaded.learners, d, &obs, &got);
    assert!(st.tensor("members.3.actor.0.weight").is_err() && st.tensor("members.0.critics.1.out.weight").is_err());
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("ensemble.json")).unwrap()).unwrap();
    assert!(card["format"].as_str().unwrap().contains("members.{k}.critics.{c}"), "{}", card["format"]);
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
    // A rule for one policy combines nothing.
    fails_with(
        &["export", "--checkpoint", POLICY, "--ensemble", "mean", "--format", "onnx", "--out", "x.onnx"],
        &["--ensemble mean", "repeat --checkpoint"],
    );
    assert!(!Path::new("x.onnx").exists());
}

/// A robot computes the arc clearances (`env.arcs`) from the card alone: recomputed here from
/// the card's fields and the scan, they equal what the environment observed, on SE from poses
/// near its walls; a policy without arcs has no `arcs` entry.
#[test]
fn the_card_says_how_to_compute_the_arc_clearances() {
    let mut cfg = prm_ddpg::config::ExperimentConfig::default();
    let plain = serde_json::to_value(prm_ddpg::export::policy_card(&cfg, prm_ddpg::export::Format::Onnx)).unwrap();
    assert!(plain.get("arcs").is_none(), "{plain}");
    cfg.env.arcs = 7;
    cfg.env.arc_horizon_s = 1.2;
    let card = serde_json::to_value(prm_ddpg::export::policy_card(&cfg, prm_ddpg::export::Format::Onnx)).unwrap();
    let nums =
        |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    let (angles, rates) = (nums(&card["beam_angles_rad"]), nums(&card["arcs"]["turn_rates_rad_s"]));
    let a = &card["arcs"];
    let (v, horizon, step, radius) = (
        a["speed_m_s"].as_f64().unwrap(),
        a["horizon_s"].as_f64().unwrap(),
        a["step_s"].as_f64().unwrap(),
        a["radius_m"].as_f64().unwrap(),
    );
    let max_range = card["lidar_max_range_m"].as_f64().unwrap();
    let d = card["obs_dim"].as_u64().unwrap() as usize;
    assert_eq!((rates.len(), d), (7, angles.len() + 7 + 4));
    let map = prm_ddpg::sim::maps::load_map(Path::new("se")).unwrap();
    let world = std::sync::Arc::new(map.world);
    let mut env = prm_ddpg::experiment::make_env(&cfg, world.clone()).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let (mut obs, mut checked, mut blocked) = (vec![0.0f32; d], 0, 0);
    while checked < 200 {
        let p = prm_ddpg::sim::geometry::Point::new(
            rng.random_range(0.0..world.width()),
            rng.random_range(0.0..world.height()),
        );
        if !world.is_free(&p, radius) {
            continue;
        }
        let theta = rng.random_range(-3.1..3.1);
        env.reset(prm_ddpg::sim::robot::Pose::new(p.x, p.y, theta), p);
        env.observe(&mut obs);
        let hits: Vec<(f64, f64)> = angles
            .iter()
            .zip(env.scan())
            .filter(|(_, r)| **r < max_range - 1e-6)
            .map(|(a, r)| (r * a.cos(), r * a.sin()))
            .collect();
        for (j, w) in rates.iter().enumerate() {
            let at = |t: f64| {
                if w.abs() < 1e-9 { (v * t, 0.0) } else { (v / w * (w * t).sin(), v / w * (1.0 - (w * t).cos())) }
            };
            let clear =
                |t: f64| hits.iter().all(|(hx, hy)| (hx - at(t).0).powi(2) + (hy - at(t).1).powi(2) >= radius * radius);
            let poses = (horizon / step).round() as usize;
            let free = (0..=poses).take_while(|&k| clear(k as f64 * step)).count();
            let t = if free > poses { horizon } else { free.saturating_sub(1) as f64 * step };
            let want = (2.0 * t / horizon - 1.0) as f32;
            assert!(
                (obs[angles.len() + j] - want).abs() < 1e-6,
                "arc {j} at {p:?}: {} against {want}",
                obs[angles.len() + j]
            );
            blocked += usize::from(want < 1.0);
        }
        checked += 1;
    }
    assert!(blocked > 100, "only {blocked} arcs of 1400 met a wall: the check would mean little");
}
