//! `export`: a trained actor out of the project, for a robot: ONNX (a standard graph of Gemm,
//! Relu and Tanh that ONNX Runtime, TensorRT and tract run) or safetensors (PyTorch's layout:
//! `nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh)`, tensors `0.weight`, `0.bias`,
//! `2.weight`, ..., Linear weights `[out, in]`), with a sidecar JSON that says how to build
//! the observation and read the action (beams, ranges, scales, limits, control period).
//!
//! Both formats are written here: each is a few fixed messages (safetensors a JSON header
//! and raw little-endian floats; ONNX seven protocol-buffer message types), and the tests
//! read them back with independent readers (the `safetensors` crate, `tract-onnx`) and check
//! the outputs against the Burn actor.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::ExperimentConfig;
use crate::error::{Error, Result};
use crate::experiment::{load_policy, resolve_policy};
use crate::io::protobuf::{bytes_field as pb_bytes, int_field as pb_int};
use crate::io::write_atomic;
use crate::rl::Agent;
use crate::sim::lidar::Lidar;

/// The export formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// ONNX, opset 13.
    Onnx,
    /// safetensors, PyTorch's names and layout.
    Safetensors,
}

/// One Linear layer in PyTorch's layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// `[out, in]`, row-major.
    pub weight: Vec<f32>,
    /// `[out]`.
    pub bias: Vec<f32>,
    /// Inputs.
    pub d_in: usize,
    /// Outputs.
    pub d_out: usize,
}

/// The actor's three layers, first to last (ReLU after the first two, tanh after the last).
pub fn actor_layers(agent: &Agent) -> Result<Vec<Layer>> {
    let actor = agent.actor();
    [&actor.fc1, &actor.fc2, &actor.out]
        .into_iter()
        .map(|l| {
            let [d_in, d_out] = l.weight.val().dims();
            let w = crate::rl::host_values(l.weight.val())?;
            let bias = match &l.bias {
                Some(b) => crate::rl::host_values(b.val())?,
                None => vec![0.0; d_out],
            };
            // Burn keeps [in, out]; PyTorch and ONNX's Gemm with transB read [out, in].
            let weight =
                (0..d_out).flat_map(|o| (0..d_in).map(move |i| (o, i))).map(|(o, i)| w[i * d_out + o]).collect();
            Ok(Layer { weight, bias, d_in, d_out })
        })
        .collect()
}

/// How to build the observation and read the action, for a robot.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyCard {
    /// What this file describes.
    pub format: &'static str,
    /// Input length.
    pub obs_dim: usize,
    /// Output length (forward speed, turn rate).
    pub action_dim: usize,
    /// Lidar beams, right (negative) to left, radians relative to the heading.
    pub beam_angles_rad: Vec<f64>,
    /// Rays a beam pools: each beam reads the nearest of this many rays at the centres of
    /// equal slices of its sector (1: the ray at the beam's angle).
    pub rays_per_beam: usize,
    /// A reading below this is reported as this, metres.
    pub lidar_min_range_m: f64,
    /// A beam that hits nothing reads this, metres.
    pub lidar_max_range_m: f64,
    /// Goal distance scale, metres.
    pub distance_scale_m: f64,
    /// Speed limit, m/s.
    pub v_max: f64,
    /// Turn-rate limit, rad/s.
    pub w_max: f64,
    /// Control period, seconds: one action per period.
    pub control_period_s: f64,
    /// Robot radius the policy was trained for, metres.
    pub robot_radius_m: f64,
    /// The observation, entry by entry.
    pub observation: Vec<String>,
    /// The action, entry by entry.
    pub action: Vec<String>,
}

/// The card of a policy trained with `cfg`.
pub fn policy_card(cfg: &ExperimentConfig, format: Format) -> PolicyCard {
    let lidar = Lidar::new(cfg.lidar.clone());
    let beams = lidar.beams();
    PolicyCard {
        format: match format {
            Format::Onnx => "onnx: input \"obs\" [batch, obs_dim] float32, output \"action\" [batch, 2] float32",
            Format::Safetensors => {
                "safetensors: nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh), tensors 0.*, 2.*, 4.*, \
                 Linear weights [out, in]"
            }
        },
        obs_dim: crate::env::obs_dim(beams, cfg.env.scan_stack),
        action_dim: crate::sim::robot::ACTION_DIM,
        beam_angles_rad: lidar.angles().to_vec(),
        rays_per_beam: cfg.lidar.rays_per_beam,
        lidar_min_range_m: cfg.lidar.min_range,
        lidar_max_range_m: cfg.lidar.max_range,
        distance_scale_m: cfg.env.distance_scale,
        v_max: cfg.robot.v_max,
        w_max: cfg.robot.w_max,
        control_period_s: cfg.robot.dt,
        robot_radius_m: cfg.robot.radius,
        observation: observation_entries(beams, cfg.env.scan_stack, cfg.env.scan_stack_every),
        action: vec![
            "[0]: a1 in [-1, 1]: forward speed v = (a1 + 1) / 2 * v_max".to_string(),
            "[1]: a2 in [-1, 1]: turn rate w = a2 * w_max (positive: left, counter-clockwise)".to_string(),
        ],
    }
}

/// The policy card's observation, entry by entry: the stacked scans (`env.scan_stack`), then
/// the goal and the previous command.
fn observation_entries(beams: usize, stack: usize, every: usize) -> Vec<String> {
    let stack = stack.max(1);
    let mut entries =
        vec![format!("[0, {beams}): lidar range r of each beam (clamped to [min, max] range) as 2 r / max_range - 1")];
    for k in 1..stack {
        entries.push(format!(
            "[{}, {}): the same for the scan {} control periods earlier (at an episode's start, the first scan)",
            k * beams,
            (k + 1) * beams,
            k * every
        ));
    }
    let n = beams * stack;
    entries.extend([
        format!("[{n}]: goal distance d as 2 min(d / distance_scale, 1) - 1"),
        format!("[{}]: goal bearing relative to the heading, wrapped to [-pi, pi], / pi", n + 1),
        format!("[{}]: the previous command's speed v as 2 v / v_max - 1", n + 2),
        format!("[{}]: the previous command's turn rate w as w / w_max", n + 3),
    ]);
    entries
}

/// ONNX TensorProto of float data.
fn onnx_tensor(name: &str, dims: &[usize], data: &[f32]) -> Vec<u8> {
    let mut t = Vec::with_capacity(data.len() * 4 + 32);
    for &d in dims {
        pb_int(1, d as u64, &mut t);
    }
    pb_int(2, 1, &mut t); // FLOAT
    pb_bytes(8, name.as_bytes(), &mut t);
    let raw: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    pb_bytes(9, &raw, &mut t);
    t
}

/// ONNX ValueInfoProto of a float tensor `[batch, width]`.
fn onnx_value_info(name: &str, width: usize) -> Vec<u8> {
    let mut batch = Vec::new();
    pb_bytes(2, b"batch", &mut batch); // dim_param
    let mut fixed = Vec::new();
    pb_int(1, width as u64, &mut fixed); // dim_value
    let mut shape = Vec::new();
    pb_bytes(1, &batch, &mut shape);
    pb_bytes(1, &fixed, &mut shape);
    let mut tensor = Vec::new();
    pb_int(1, 1, &mut tensor); // elem_type FLOAT
    pb_bytes(2, &shape, &mut tensor);
    let mut ty = Vec::new();
    pb_bytes(1, &tensor, &mut ty);
    let mut v = Vec::new();
    pb_bytes(1, name.as_bytes(), &mut v);
    pb_bytes(2, &ty, &mut v);
    v
}

/// ONNX NodeProto; `trans_b` adds Gemm's `transB = 1`.
fn onnx_node(op: &str, name: &str, inputs: &[&str], output: &str, trans_b: bool) -> Vec<u8> {
    let mut n = Vec::new();
    for i in inputs {
        pb_bytes(1, i.as_bytes(), &mut n);
    }
    pb_bytes(2, output.as_bytes(), &mut n);
    pb_bytes(3, name.as_bytes(), &mut n);
    pb_bytes(4, op.as_bytes(), &mut n);
    if trans_b {
        let mut a = Vec::new();
        pb_bytes(1, b"transB", &mut a);
        pb_int(3, 1, &mut a); // i
        pb_int(20, 2, &mut a); // type INT
        pb_bytes(5, &a, &mut n);
    }
    n
}

/// The actor as an ONNX model (IR version 8, opset 13), `metadata` in its metadata_props.
pub fn onnx_bytes(layers: &[Layer], metadata: &BTreeMap<String, String>) -> Vec<u8> {
    let mut graph = Vec::new();
    let mut input = "obs".to_string();
    for k in 0..layers.len() {
        let (w, b) = (format!("{}.weight", 2 * k), format!("{}.bias", 2 * k));
        let gemm = format!("gemm{k}");
        pb_bytes(1, &onnx_node("Gemm", &gemm, &[&input, &w, &b], &gemm, true), &mut graph);
        let last = k + 1 == layers.len();
        let (op, out) = if last { ("Tanh", "action".to_string()) } else { ("Relu", format!("relu{k}")) };
        pb_bytes(1, &onnx_node(op, &out, &[&gemm], &out, false), &mut graph);
        input = out;
    }
    pb_bytes(2, b"prm-ddpg actor", &mut graph);
    for (k, l) in layers.iter().enumerate() {
        pb_bytes(5, &onnx_tensor(&format!("{}.weight", 2 * k), &[l.d_out, l.d_in], &l.weight), &mut graph);
        pb_bytes(5, &onnx_tensor(&format!("{}.bias", 2 * k), &[l.d_out], &l.bias), &mut graph);
    }
    let (d_in, d_out) = (layers.first().map_or(0, |l| l.d_in), layers.last().map_or(0, |l| l.d_out));
    pb_bytes(11, &onnx_value_info("obs", d_in), &mut graph);
    pb_bytes(12, &onnx_value_info("action", d_out), &mut graph);
    let mut model = Vec::new();
    pb_int(1, 8, &mut model); // ir_version
    pb_bytes(2, b"prm-ddpg", &mut model);
    pb_bytes(3, env!("CARGO_PKG_VERSION").as_bytes(), &mut model);
    pb_bytes(7, &graph, &mut model);
    let mut opset = Vec::new();
    pb_bytes(1, b"", &mut opset);
    pb_int(2, 13, &mut opset);
    pb_bytes(8, &opset, &mut model);
    for (k, v) in metadata {
        let mut e = Vec::new();
        pb_bytes(1, k.as_bytes(), &mut e);
        pb_bytes(2, v.as_bytes(), &mut e);
        pb_bytes(14, &e, &mut model);
    }
    model
}

/// The actor as a safetensors file, `metadata` in its `__metadata__`.
pub fn safetensors_bytes(layers: &[Layer], metadata: &BTreeMap<String, String>) -> Result<Vec<u8>> {
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(metadata).map_err(|e| Error::internal(e.to_string()))?);
    let mut data: Vec<u8> = Vec::new();
    for (k, l) in layers.iter().enumerate() {
        for (name, shape, values) in [
            (format!("{}.weight", 2 * k), vec![l.d_out, l.d_in], &l.weight),
            (format!("{}.bias", 2 * k), vec![l.d_out], &l.bias),
        ] {
            let start = data.len();
            data.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            header.insert(
                name,
                serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [start, data.len()] }),
            );
        }
    }
    let mut text = serde_json::to_string(&header).map_err(|e| Error::internal(e.to_string()))?;
    // The data that follows starts 8-byte aligned, as the format recommends.
    while (8 + text.len()) % 8 != 0 {
        text.push(' ');
    }
    let mut out = Vec::with_capacity(8 + text.len() + data.len());
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&data);
    Ok(out)
}

/// Exports the actor of the policy at `checkpoint` (a run or checkpoint directory, or a
/// policy file) as `format` to `out`, with the card beside it (`out` with `.json`). Returns
/// the files written.
pub fn export(checkpoint: &Path, format: Format, out: &Path) -> Result<Vec<PathBuf>> {
    let card_path = out.with_extension("json");
    if card_path == out {
        return Err(Error::Usage(format!(
            "--out {}: the policy card goes beside the model as .json: name the model .onnx or .safetensors",
            out.display()
        )));
    }
    let file = resolve_policy(checkpoint)?;
    let (learner, cfg) = load_policy(&file)?;
    let Some(agent) = learner.as_ddpg() else {
        return Err(Error::Usage(format!(
            "{}: holds a DQN-family policy; export writes DDPG actors (a network from observation to (v, w)) and does not write Q-networks yet",
            file.display()
        )));
    };
    let layers = actor_layers(agent)?;
    let card = policy_card(&cfg, format);
    let card_json = serde_json::to_string_pretty(&card).map_err(|e| Error::internal(e.to_string()))? + "\n";
    let mut metadata = BTreeMap::new();
    metadata.insert("prm_ddpg_policy_card".to_string(), card_json.clone());
    metadata.insert("source".to_string(), file.display().to_string());
    let bytes = match format {
        Format::Onnx => onnx_bytes(&layers, &metadata),
        Format::Safetensors => safetensors_bytes(&layers, &metadata)?,
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create directory", e))?;
    }
    write_atomic(out, &bytes)?;
    write_atomic(&card_path, card_json.as_bytes())?;
    Ok(vec![out.to_path_buf(), card_path])
}
