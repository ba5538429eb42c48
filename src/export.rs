//! `export`: a trained policy out of the project, for a robot: ONNX (a standard graph of Gemm,
//! Relu and Tanh that ONNX Runtime, TensorRT and tract run) or safetensors (PyTorch's layout:
//! `nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh)`, tensors `0.weight`, `0.bias`,
//! `2.weight`, ..., Linear weights `[out, in]`), with a sidecar JSON that says how to build
//! the observation and read the action (beams, ranges, scales, limits, control period).
//!
//! An ensemble (several seeds driving as one, [`crate::rl::Policy`]) exports whole: its ONNX
//! graph runs every member's actor and, for the critic rule, every member's target critics on
//! every proposal, and picks the action as `eval` does, so a robot runs the policy that was
//! measured and not one of its members. Its safetensors file holds every member's networks
//! under `members.{k}.`, and the card says the rule.
//!
//! Both formats are written here: each is a few fixed messages (safetensors a JSON header
//! and raw little-endian floats; ONNX seven protocol-buffer message types), and the tests
//! read them back with independent readers (the `safetensors` crate, `tract-onnx`) and check
//! the outputs against the Burn policy.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::nn::Linear;
use serde::Serialize;

use crate::config::ExperimentConfig;
use crate::error::{Error, Result};
use crate::experiment::{load_policies, policy_of};
use crate::io::protobuf::{bytes_field as pb_bytes, int_field as pb_int};
use crate::io::write_atomic;
use crate::rl::networks::Critic;
use crate::rl::{Agent, Combine};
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

/// A Burn Linear layer in PyTorch's layout.
fn layer_of(l: &Linear) -> Result<Layer> {
    let [d_in, d_out] = l.weight.val().dims();
    let w = crate::rl::host_values(l.weight.val())?;
    let bias = match &l.bias {
        Some(b) => crate::rl::host_values(b.val())?,
        None => vec![0.0; d_out],
    };
    // Burn keeps [in, out]; PyTorch and ONNX's Gemm with transB read [out, in].
    let weight = (0..d_out).flat_map(|o| (0..d_in).map(move |i| (o, i))).map(|(o, i)| w[i * d_out + o]).collect();
    Ok(Layer { weight, bias, d_in, d_out })
}

/// The actor's three layers, first to last (ReLU after the first two, tanh after the last).
pub fn actor_layers(agent: &Agent) -> Result<Vec<Layer>> {
    let actor = agent.actor();
    [&actor.fc1, &actor.fc2, &actor.out].into_iter().map(layer_of).collect()
}

/// A critic's four layers: `q = out(relu(state_fc2(relu(state_fc1(obs))) + action_fc(action)))`.
#[derive(Debug, Clone, PartialEq)]
pub struct CriticLayers {
    /// State path, first layer (ReLU after it).
    pub state_fc1: Layer,
    /// State path, second layer.
    pub state_fc2: Layer,
    /// Action path.
    pub action_fc: Layer,
    /// Output layer, after the ReLU of the two paths' sum.
    pub out: Layer,
}

impl CriticLayers {
    fn of(c: &Critic) -> Result<Self> {
        Ok(Self {
            state_fc1: layer_of(&c.state_fc1)?,
            state_fc2: layer_of(&c.state_fc2)?,
            action_fc: layer_of(&c.action_fc)?,
            out: layer_of(&c.out)?,
        })
    }

    /// The layers with their names, in the order the tensors are written.
    fn named(&self) -> [(&'static str, &Layer); 4] {
        [
            ("state_fc1", &self.state_fc1),
            ("state_fc2", &self.state_fc2),
            ("action_fc", &self.action_fc),
            ("out", &self.out),
        ]
    }
}

/// The target critics of `agent` (two for TD3), the ones the critic rule asks
/// ([`Agent::value`]).
pub fn critic_layers(agent: &Agent) -> Result<Vec<CriticLayers>> {
    agent.critic_targets().iter().map(CriticLayers::of).collect()
}

/// One member of an exported policy: its actor, and its target critics when the rule asks them.
#[derive(Debug, Clone, PartialEq)]
pub struct MemberLayers {
    /// The actor, first layer to last.
    pub actor: Vec<Layer>,
    /// The target critics (empty when the rule does not ask them).
    pub critics: Vec<CriticLayers>,
}

/// What an exported ensemble is: the rule, for a robot to run it as `eval` did.
#[derive(Debug, Clone, Serialize)]
pub struct EnsembleCard {
    /// Members.
    pub members: usize,
    /// How their actions become one.
    pub combine: Combine,
    /// Critics each member values a proposal with (the smallest of them counts); 0 for the mean.
    pub critics_per_member: usize,
    /// The rule in words.
    pub rule: String,
    /// The member policy files, in order.
    pub sources: Vec<String>,
}

impl EnsembleCard {
    fn new(combine: Combine, critics_per_member: usize, sources: Vec<String>) -> Self {
        let rule = match combine {
            Combine::Mean => "each member's actor maps the observation to an action; the action driven is their \
                              per-component mean"
                .to_string(),
            Combine::Critic => "each member's actor proposes an action; each member values every proposal with \
                                its critics, q = out(relu(state_fc2(relu(state_fc1(obs))) + action_fc(action))), \
                                the smallest over its critics; the proposal with the highest mean value over the \
                                members is driven (the first of equal ones)"
                .to_string(),
        };
        let critics_per_member = if combine == Combine::Critic { critics_per_member } else { 0 };
        Self { members: sources.len(), combine, critics_per_member, rule, sources }
    }
}

/// How to build the observation and read the action, for a robot.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyCard {
    /// What this file describes.
    pub format: String,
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
    /// For an ensemble: its members and rule.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<EnsembleCard>,
    /// For a policy that observes arc clearances (`env.arcs`): how to compute them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arcs: Option<ArcCard>,
}

/// The arc clearances of the observation (`env.arcs`, [`crate::env::arcs`]), so a robot
/// computes them as training did.
#[derive(Debug, Clone, Serialize)]
pub struct ArcCard {
    /// One arc per turn rate, in observation order, rad/s.
    pub turn_rates_rad_s: Vec<f64>,
    /// Forward speed along every arc, m/s.
    pub speed_m_s: f64,
    /// How far ahead each arc is checked, seconds.
    pub horizon_s: f64,
    /// Time between two checked poses, seconds.
    pub step_s: f64,
    /// The disc checked, metres: blocked where a beam's hit point is closer than this.
    pub radius_m: f64,
}

impl ArcCard {
    /// The card of `cfg`'s arcs, or `None` when its policy observes none.
    fn of(cfg: &ExperimentConfig) -> Option<Self> {
        let fan = crate::env::arcs::ArcFan::new(&cfg.env, &cfg.robot);
        (fan.arcs > 0).then(|| Self {
            turn_rates_rad_s: (0..fan.arcs).map(|j| fan.turn_rate(j)).collect(),
            speed_m_s: fan.v,
            horizon_s: fan.horizon_s,
            step_s: crate::env::arcs::ARC_STEP_S,
            radius_m: fan.radius,
        })
    }
}

/// What the model file holds, in one line.
fn format_line(format: Format, ensemble: Option<&EnsembleCard>) -> String {
    match (format, ensemble) {
        (Format::Onnx, _) => {
            "onnx: input \"obs\" [batch, obs_dim] float32, output \"action\" [batch, 2] float32".into()
        }
        (Format::Safetensors, None) => "safetensors: nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh), tensors \
                                        0.*, 2.*, 4.*, Linear weights [out, in]"
            .into(),
        (Format::Safetensors, Some(e)) => {
            let critics = if e.critics_per_member > 0 {
                "; members.{k}.critics.{c}.{state_fc1,state_fc2,action_fc,out}.*: its target critics"
            } else {
                ""
            };
            format!(
                "safetensors: members.{{k}}.actor.0.*, .2.*, .4.* for k in 0..{}: member k's \
                 nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, Tanh){critics}; Linear weights [out, in]",
                e.members
            )
        }
    }
}

/// The card of a policy trained with `cfg`.
pub fn policy_card(cfg: &ExperimentConfig, format: Format) -> PolicyCard {
    policy_card_of(cfg, format, None)
}

/// [`policy_card`], for an ensemble when `ensemble` is given.
fn policy_card_of(cfg: &ExperimentConfig, format: Format, ensemble: Option<EnsembleCard>) -> PolicyCard {
    let lidar = Lidar::new(cfg.lidar.clone());
    let beams = lidar.beams();
    PolicyCard {
        format: format_line(format, ensemble.as_ref()),
        obs_dim: crate::env::obs_dim(beams, &cfg.env),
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
        observation: observation_entries(beams, &cfg.env),
        action: vec![
            "[0]: a1 in [-1, 1]: forward speed v = (a1 + 1) / 2 * v_max".to_string(),
            "[1]: a2 in [-1, 1]: turn rate w = a2 * w_max (positive: left, counter-clockwise)".to_string(),
        ],
        ensemble,
        arcs: ArcCard::of(cfg),
    }
}

/// The policy card's observation, entry by entry: the stacked scans (`env.scan_stack`), the
/// arc clearances (`env.arcs`), then the goal and the previous command.
fn observation_entries(beams: usize, env: &crate::env::EnvConfig) -> Vec<String> {
    let (stack, every) = (env.scan_stack.max(1), env.scan_stack_every.max(1));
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
    let mut n = beams * stack;
    if env.arcs > 0 {
        entries.push(format!(
            "[{n}, {}): for each turn rate of arcs.turn_rates_rad_s, 2 t / horizon_s - 1, where t is the time of the \
             last pose checked (every step_s from 0 up to horizon_s) before the first at which a disc of radius_m \
             driven at speed_m_s along that arc from the robot's pose comes closer than radius_m to a hit point of \
             the newest scan (a beam reading below max range); t = horizon_s when no pose does, 0 when the first does",
            n + env.arcs
        ));
        n += env.arcs;
    }
    entries.extend([
        format!("[{n}]: goal distance d as 2 min(d / distance_scale, 1) - 1"),
        format!("[{}]: goal bearing relative to the heading, wrapped to [-pi, pi], / pi", n + 1),
        format!("[{}]: the previous command's speed v as 2 v / v_max - 1", n + 2),
        format!("[{}]: the previous command's turn rate w as w / w_max", n + 3),
    ]);
    entries
}

/// ONNX TensorProto data types written here.
#[derive(Clone, Copy)]
enum OnnxType {
    Float = 1,
    Int64 = 7,
}

/// ONNX TensorProto of `raw` little-endian data of `ty`.
fn onnx_tensor(name: &str, dims: &[usize], ty: OnnxType, raw: &[u8]) -> Vec<u8> {
    let mut t = Vec::with_capacity(raw.len() + 32);
    for &d in dims {
        pb_int(1, d as u64, &mut t);
    }
    pb_int(2, ty as u64, &mut t);
    pb_bytes(8, name.as_bytes(), &mut t);
    pb_bytes(9, raw, &mut t);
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

/// An ONNX graph being written: nodes in order (each reads only earlier outputs), and the
/// weights they read.
struct OnnxGraph {
    nodes: Vec<u8>,
    initializers: Vec<u8>,
}

impl OnnxGraph {
    fn new() -> Self {
        Self { nodes: Vec::new(), initializers: Vec::new() }
    }

    /// A NodeProto named as its output, with integer attributes (`transB`, `axis`, ...).
    fn node(&mut self, op: &str, inputs: &[&str], output: &str, attrs: &[(&str, u64)]) -> String {
        let mut n = Vec::new();
        for i in inputs {
            pb_bytes(1, i.as_bytes(), &mut n);
        }
        pb_bytes(2, output.as_bytes(), &mut n);
        pb_bytes(3, output.as_bytes(), &mut n);
        pb_bytes(4, op.as_bytes(), &mut n);
        for (name, value) in attrs {
            let mut a = Vec::new();
            pb_bytes(1, name.as_bytes(), &mut a);
            pb_int(3, *value, &mut a); // i
            pb_int(20, 2, &mut a); // type INT
            pb_bytes(5, &a, &mut n);
        }
        pb_bytes(1, &n, &mut self.nodes);
        output.to_string()
    }

    /// `layer`'s weights as initializers `{name}.weight` and `{name}.bias`.
    fn weights(&mut self, name: &str, layer: &Layer) -> (String, String) {
        let (w, b) = (format!("{name}.weight"), format!("{name}.bias"));
        let raw = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
        let wt = onnx_tensor(&w, &[layer.d_out, layer.d_in], OnnxType::Float, &raw(&layer.weight));
        pb_bytes(5, &wt, &mut self.initializers);
        let bt = onnx_tensor(&b, &[layer.d_out], OnnxType::Float, &raw(&layer.bias));
        pb_bytes(5, &bt, &mut self.initializers);
        (w, b)
    }

    /// A one-element int64 initializer.
    fn int64(&mut self, name: &str, value: i64) -> String {
        pb_bytes(5, &onnx_tensor(name, &[1], OnnxType::Int64, &value.to_le_bytes()), &mut self.initializers);
        name.to_string()
    }

    /// `input` through a Linear layer whose weights are `(weight, bias)`.
    fn gemm(&mut self, input: &str, (w, b): &(String, String), output: &str) -> String {
        self.node("Gemm", &[input, w, b], output, &[("transB", 1)])
    }

    /// An actor on `input`: tensors `{prefix}{2k}.*`, nodes `{prefix}gemm{k}` and
    /// `{prefix}relu{k}`, the last output named `output`.
    fn actor(&mut self, input: &str, layers: &[Layer], prefix: &str, output: &str) -> String {
        let mut x = input.to_string();
        for (k, l) in layers.iter().enumerate() {
            let weights = self.weights(&format!("{prefix}{}", 2 * k), l);
            let g = self.gemm(&x, &weights, &format!("{prefix}gemm{k}"));
            x = if k + 1 == layers.len() {
                self.node("Tanh", &[&g], output, &[])
            } else {
                self.node("Relu", &[&g], &format!("{prefix}relu{k}"), &[])
            };
        }
        x
    }

    /// A critic's value of each of `actions` at `obs` (its state path run once), outputs
    /// `{prefix}q{i}`.
    fn critic(&mut self, obs: &str, critic: &CriticLayers, prefix: &str, actions: &[String]) -> Vec<String> {
        let [s1, s2, a, out] = critic.named().map(|(name, l)| self.weights(&format!("{prefix}{name}"), l));
        let h = self.gemm(obs, &s1, &format!("{prefix}state_fc1"));
        let h = self.node("Relu", &[&h], &format!("{prefix}state_relu"), &[]);
        let s = self.gemm(&h, &s2, &format!("{prefix}state_fc2"));
        actions
            .iter()
            .enumerate()
            .map(|(i, action)| {
                let x = self.gemm(action, &a, &format!("{prefix}action_fc{i}"));
                let x = self.node("Add", &[&s, &x], &format!("{prefix}sum{i}"), &[]);
                let x = self.node("Relu", &[&x], &format!("{prefix}relu{i}"), &[]);
                self.gemm(&x, &out, &format!("{prefix}q{i}"))
            })
            .collect()
    }

    /// The model (IR version 8, opset 13) with input `obs` and output `action`.
    fn model(self, d_in: usize, d_out: usize, metadata: &BTreeMap<String, String>) -> Vec<u8> {
        let mut graph = self.nodes;
        pb_bytes(2, b"prm-ddpg actor", &mut graph);
        graph.extend_from_slice(&self.initializers);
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
}

/// The actor as an ONNX model (IR version 8, opset 13), `metadata` in its metadata_props.
pub fn onnx_bytes(layers: &[Layer], metadata: &BTreeMap<String, String>) -> Vec<u8> {
    let mut g = OnnxGraph::new();
    g.actor("obs", layers, "", "action");
    let (d_in, d_out) = (layers.first().map_or(0, |l| l.d_in), layers.last().map_or(0, |l| l.d_out));
    g.model(d_in, d_out, metadata)
}

/// An ensemble as one ONNX model: every member's actor, and for [`Combine::Critic`] every
/// member's critics on every proposal, then the rule ([`EnsembleCard`]'s). Refused: no
/// member, a member without actor layers, members that read observations of other lengths,
/// and for the critic rule a member without critics.
pub fn onnx_ensemble_bytes(
    members: &[MemberLayers],
    combine: Combine,
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    if members.is_empty() || members.iter().any(|m| m.actor.is_empty()) {
        return Err(Error::internal("an ONNX ensemble needs members with actor layers"));
    }
    let d_in = members[0].actor[0].d_in;
    if members.iter().any(|m| m.actor[0].d_in != d_in || m.critics.iter().any(|c| c.state_fc1.d_in != d_in)) {
        return Err(Error::internal("an ONNX ensemble's members must all read observations of one length"));
    }
    if combine == Combine::Critic && members.iter().any(|m| m.critics.is_empty()) {
        return Err(Error::internal("the critic rule needs every member's critics"));
    }
    let mut g = OnnxGraph::new();
    let proposals: Vec<String> = members
        .iter()
        .enumerate()
        .map(|(k, m)| g.actor("obs", &m.actor, &format!("m{k}.actor."), &format!("m{k}.action")))
        .collect();
    let proposal_refs: Vec<&str> = proposals.iter().map(String::as_str).collect();
    match combine {
        Combine::Mean => {
            g.node("Mean", &proposal_refs, "action", &[]);
        }
        Combine::Critic => {
            // values[j][i]: member j's value of proposal i, the smallest over its critics.
            let values: Vec<Vec<String>> = members
                .iter()
                .enumerate()
                .map(|(j, m)| {
                    let each: Vec<Vec<String>> = m
                        .critics
                        .iter()
                        .enumerate()
                        .map(|(c, critic)| g.critic("obs", critic, &format!("m{j}.critic{c}."), &proposals))
                        .collect();
                    (0..proposals.len())
                        .map(|i| match each.as_slice() {
                            [one] => one[i].clone(),
                            many => {
                                let qs: Vec<&str> = many.iter().map(|q| q[i].as_str()).collect();
                                g.node("Min", &qs, &format!("m{j}.min{i}"), &[])
                            }
                        })
                        .collect()
                })
                .collect();
            let means: Vec<String> = (0..proposals.len())
                .map(|i| {
                    let qs: Vec<&str> = values.iter().map(|v| v[i].as_str()).collect();
                    g.node("Mean", &qs, &format!("value{i}"), &[])
                })
                .collect();
            let means: Vec<&str> = means.iter().map(String::as_str).collect();
            let table = g.node("Concat", &means, "values", &[("axis", 1)]);
            // The first of equal values, as `eval`'s rule picks.
            let best = g.node("ArgMax", &[&table], "best", &[("axis", 1), ("keepdims", 1), ("select_last_index", 0)]);
            let mut chosen = proposals[proposals.len() - 1].clone();
            for i in (0..proposals.len() - 1).rev() {
                let index = g.int64(&format!("index{i}"), i as i64);
                let is = g.node("Equal", &[&best, &index], &format!("is{i}"), &[]);
                chosen = g.node("Where", &[&is, &proposals[i], &chosen], &format!("chosen{i}"), &[]);
            }
            g.node("Identity", &[&chosen], "action", &[]);
        }
    }
    let d_out = members[0].actor.last().map_or(0, |l| l.d_out);
    Ok(g.model(d_in, d_out, metadata))
}

/// Tensors written to a safetensors file, in order: name, shape, values.
type NamedTensors<'a> = Vec<(String, Vec<usize>, &'a [f32])>;

/// `layer`'s two tensors as `{name}.weight` and `{name}.bias`.
fn layer_tensors<'a>(name: &str, l: &'a Layer, out: &mut NamedTensors<'a>) {
    out.push((format!("{name}.weight"), vec![l.d_out, l.d_in], &l.weight));
    out.push((format!("{name}.bias"), vec![l.d_out], &l.bias));
}

/// `tensors` as a safetensors file, `metadata` in its `__metadata__`.
fn safetensors_of(tensors: &NamedTensors<'_>, metadata: &BTreeMap<String, String>) -> Result<Vec<u8>> {
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(metadata).map_err(|e| Error::internal(e.to_string()))?);
    let mut data: Vec<u8> = Vec::new();
    for (name, shape, values) in tensors {
        let start = data.len();
        data.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        header.insert(
            name.clone(),
            serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [start, data.len()] }),
        );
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

/// The actor as a safetensors file, `metadata` in its `__metadata__`.
pub fn safetensors_bytes(layers: &[Layer], metadata: &BTreeMap<String, String>) -> Result<Vec<u8>> {
    let mut tensors = Vec::new();
    for (k, l) in layers.iter().enumerate() {
        layer_tensors(&(2 * k).to_string(), l, &mut tensors);
    }
    safetensors_of(&tensors, metadata)
}

/// An ensemble as a safetensors file: member k's actor as `members.{k}.actor.{0,2,4}.*`, its
/// critics as `members.{k}.critics.{c}.{state_fc1,state_fc2,action_fc,out}.*`.
pub fn safetensors_ensemble_bytes(members: &[MemberLayers], metadata: &BTreeMap<String, String>) -> Result<Vec<u8>> {
    let mut tensors = Vec::new();
    for (k, m) in members.iter().enumerate() {
        for (i, l) in m.actor.iter().enumerate() {
            layer_tensors(&format!("members.{k}.actor.{}", 2 * i), l, &mut tensors);
        }
        for (c, critic) in m.critics.iter().enumerate() {
            for (name, l) in critic.named() {
                layer_tensors(&format!("members.{k}.critics.{c}.{name}"), l, &mut tensors);
            }
        }
    }
    safetensors_of(&tensors, metadata)
}

/// Exports the policy `checkpoints` name (one run or checkpoint directory or policy file; or
/// several, or an ensemble directory, driving as one by `combine`, else by the rule its
/// ensemble file names) as `format` to `out`, with the card beside it (`out` with `.json`).
/// Returns the files written.
pub fn export(checkpoints: &[PathBuf], combine: Option<Combine>, format: Format, out: &Path) -> Result<Vec<PathBuf>> {
    let card_path = out.with_extension("json");
    if card_path == out {
        return Err(Error::Usage(format!(
            "--out {}: the policy card goes beside the model as .json: name the model .onnx or .safetensors",
            out.display()
        )));
    }
    let loaded = load_policies(checkpoints)?;
    // Which rule, refusing one for a single policy (the same words as `eval`'s).
    let Some(policy) = policy_of(&loaded.learners, combine, loaded.combine)? else {
        return Err(Error::Usage("no policy to export: pass --checkpoint DIR".to_string()));
    };
    let mut agents = Vec::with_capacity(loaded.learners.len());
    for (learner, file) in loaded.learners.iter().zip(&loaded.files) {
        agents.push(learner.as_ddpg().ok_or_else(|| {
            Error::Usage(format!(
                "{}: holds a DQN-family policy; export writes DDPG actors (a network from observation to (v, w)) and does not write Q-networks yet",
                file.file.display()
            ))
        })?);
    }
    let sources: Vec<String> = loaded.files.iter().map(|f| f.file.display().to_string()).collect();
    let combine = policy.combine();
    let ensemble = match agents.as_slice() {
        [_] => None,
        many => Some(EnsembleCard::new(combine, many[0].critic_targets().len(), sources.clone())),
    };
    let card = card_json(&policy_card_of(&loaded.cfg, format, ensemble))?;
    let metadata = BTreeMap::from([
        ("prm_ddpg_policy_card".to_string(), card.clone()),
        ("source".to_string(), sources.join("\n")),
    ]);
    let bytes = match agents.as_slice() {
        [agent] => {
            let layers = actor_layers(agent)?;
            match format {
                Format::Onnx => onnx_bytes(&layers, &metadata),
                Format::Safetensors => safetensors_bytes(&layers, &metadata)?,
            }
        }
        many => {
            let members = many
                .iter()
                .map(|a| {
                    let critics = if combine == Combine::Critic { critic_layers(a)? } else { Vec::new() };
                    Ok(MemberLayers { actor: actor_layers(a)?, critics })
                })
                .collect::<Result<Vec<_>>>()?;
            match format {
                Format::Onnx => onnx_ensemble_bytes(&members, combine, &metadata)?,
                Format::Safetensors => safetensors_ensemble_bytes(&members, &metadata)?,
            }
        }
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create directory", e))?;
    }
    write_atomic(out, &bytes)?;
    write_atomic(&card_path, card.as_bytes())?;
    Ok(vec![out.to_path_buf(), card_path])
}

/// The card as the JSON written beside the model.
fn card_json(card: &PolicyCard) -> Result<String> {
    Ok(serde_json::to_string_pretty(card).map_err(|e| Error::internal(e.to_string()))? + "\n")
}
