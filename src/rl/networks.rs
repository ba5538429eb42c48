//! The paper's actor and critic (figure 8) as Burn modules, with seeded initialisation.
//!
//! Weights are drawn from a [`ChaCha8Rng`] we seed, not from Burn's backend RNG: Burn 0.22
//! seeds a process-wide generator per backend (`Device::seed` stores one RNG in a global
//! mutex) and initialises parameters lazily on first use, so the draw order, and therefore the
//! weights, depend on whatever else the process (or a parallel test) does with that backend.
//! Burn stores a linear layer's weight as `[d_in, d_out]`; we fill it in that layout.

use burn::module::{Module, Param, ParamId};
use burn::nn::Linear;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;

use crate::rl::config::InitKind;

pub use crate::sim::robot::ACTION_DIM;

/// The sizes that fix the networks' parameter shapes; a checkpoint must match them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct NetworkShape {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length (always [`ACTION_DIM`] here).
    pub action_dim: usize,
    /// Actor hidden widths.
    pub actor_hidden: [usize; 2],
    /// Critic widths `[state path first layer, joint width]`.
    pub critic_hidden: [usize; 2],
}

impl NetworkShape {
    /// Number of trainable scalars in the actor.
    pub fn actor_params(&self) -> usize {
        let [h1, h2] = self.actor_hidden;
        linear_params(self.obs_dim, h1) + linear_params(h1, h2) + linear_params(h2, self.action_dim)
    }

    /// Number of trainable scalars in one critic.
    pub fn critic_params(&self) -> usize {
        let [h1, j] = self.critic_hidden;
        linear_params(self.obs_dim, h1) + linear_params(h1, j) + linear_params(self.action_dim, j) + linear_params(j, 1)
    }
}

/// Parameters of a linear layer with bias: `d_in * d_out + d_out`.
pub fn linear_params(d_in: usize, d_out: usize) -> usize {
    d_in * d_out + d_out
}

/// A linear layer `[d_in] -> [d_out]` with weights from `rng` on `device`.
pub fn seeded_linear(d_in: usize, d_out: usize, init: InitKind, rng: &mut ChaCha8Rng, device: &Device) -> Linear {
    let (w_bound, b_bound) = match init {
        InitKind::Kaiming => {
            let b = 1.0 / (d_in as f64).sqrt();
            (b, b)
        }
        InitKind::Glorot => ((6.0 / (d_in + d_out) as f64).sqrt(), 0.0),
    };
    let mut draw = |n: usize, bound: f64| -> Vec<f32> {
        (0..n).map(|_| if bound > 0.0 { rng.random_range(-bound..bound) as f32 } else { 0.0 }).collect()
    };
    let w = draw(d_in * d_out, w_bound);
    let b = draw(d_out, b_bound);
    // Parameter ids come from the seeded stream too: Burn draws them from a process-wide
    // generator, which would make two runs with one seed write different checkpoint bytes
    // (ids are saved with the weights and key the Adam state).
    let mut weight = Param::from_data(TensorData::new(w, [d_in, d_out]), device);
    weight.id = ParamId::from(rng.next_u64());
    let mut bias = Param::from_data(TensorData::new(b, [d_out]), device);
    bias.id = ParamId::from(rng.next_u64());
    Linear { weight, bias: Some(bias) }
}

/// The deterministic policy mu(s): Linear(obs, 50) ReLU, Linear(50, 50) ReLU, Linear(50, 2) tanh.
#[derive(Module, Debug)]
pub struct Actor {
    /// First hidden layer.
    pub fc1: Linear,
    /// Second hidden layer.
    pub fc2: Linear,
    /// Output layer, before tanh.
    pub out: Linear,
}

impl Actor {
    /// A fresh actor of `shape`, weights drawn from `rng`.
    pub fn new(shape: &NetworkShape, init: InitKind, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let [h1, h2] = shape.actor_hidden;
        Self {
            fc1: seeded_linear(shape.obs_dim, h1, init, rng, device),
            fc2: seeded_linear(h1, h2, init, rng, device),
            out: seeded_linear(h2, shape.action_dim, init, rng, device),
        }
    }

    /// Actions for a batch of observations: `[batch, obs_dim] -> [batch, action_dim]`, in [-1, 1].
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        let x = relu(self.fc1.forward(obs)); // [batch, h1]
        let x = relu(self.fc2.forward(x)); // [batch, h2]
        self.out.forward(x).tanh() // [batch, action_dim]
    }
}

/// The action-value Q(s, a): state path Linear(obs, 50) ReLU, Linear(50, 25); action path
/// Linear(2, 25); the two added, ReLU, Linear(25, 1).
#[derive(Module, Debug)]
pub struct Critic {
    /// State path, first layer.
    pub state_fc1: Linear,
    /// State path, second layer (no activation before the addition).
    pub state_fc2: Linear,
    /// Action path (no activation before the addition).
    pub action_fc: Linear,
    /// Output layer after the joint ReLU.
    pub out: Linear,
}

impl Critic {
    /// A fresh critic of `shape`, weights drawn from `rng`.
    pub fn new(shape: &NetworkShape, init: InitKind, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let [h1, j] = shape.critic_hidden;
        Self {
            state_fc1: seeded_linear(shape.obs_dim, h1, init, rng, device),
            state_fc2: seeded_linear(h1, j, init, rng, device),
            action_fc: seeded_linear(shape.action_dim, j, init, rng, device),
            out: seeded_linear(j, 1, init, rng, device),
        }
    }

    /// Q-values: `[batch, obs_dim]` and `[batch, action_dim]` -> `[batch, 1]`.
    pub fn forward(&self, obs: Tensor<2>, action: Tensor<2>) -> Tensor<2> {
        let s = relu(self.state_fc1.forward(obs)); // [batch, h1]
        let s = self.state_fc2.forward(s); // [batch, j]
        let a = self.action_fc.forward(action); // [batch, j]
        self.out.forward(relu(s + a)) // [batch, 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn shape(obs_dim: usize) -> NetworkShape {
        NetworkShape { obs_dim, action_dim: ACTION_DIM, actor_hidden: [50, 50], critic_hidden: [50, 25] }
    }

    #[test]
    fn parameter_counts_match_the_formula() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for obs in [11, 23] {
            let s = shape(obs);
            let actor = Actor::new(&s, InitKind::Kaiming, &mut rng, &device);
            let critic = Critic::new(&s, InitKind::Glorot, &mut rng, &device);
            // Actor: (obs*50+50) + (50*50+50) + (50*2+2); critic: (obs*50+50) + (50*25+25)
            // + (2*25+25) + (25*1+1).
            assert_eq!(s.actor_params(), obs * 50 + 50 + 2550 + 102);
            assert_eq!(s.critic_params(), obs * 50 + 50 + 1275 + 75 + 26);
            assert_eq!(actor.num_params(), s.actor_params());
            assert_eq!(critic.num_params(), s.critic_params());
        }
        assert_eq!(shape(11).actor_params(), 3252);
        assert_eq!(shape(11).critic_params(), 1976);
    }

    #[test]
    fn actions_lie_in_the_unit_box_and_init_is_seeded() {
        let device = Device::flex();
        let s = shape(11);
        let a1 = Actor::new(&s, InitKind::Kaiming, &mut ChaCha8Rng::seed_from_u64(7), &device);
        let a2 = Actor::new(&s, InitKind::Kaiming, &mut ChaCha8Rng::seed_from_u64(7), &device);
        // Large inputs saturate tanh: the output must still be within [-1, 1].
        let obs: Vec<f32> = (0..64 * 11).map(|i| ((i * 37 % 101) as f32 - 50.0) * 10.0).collect();
        let x = Tensor::<2>::from_data(TensorData::new(obs, [64, 11]), &device);
        let y1 = a1.forward(x.clone()).into_data().try_to_vec::<f32>().unwrap();
        let y2 = a2.forward(x).into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(y1.len(), 128);
        assert!(y1.iter().all(|v| (-1.0..=1.0).contains(v)));
        assert_eq!(y1, y2, "same seed must give the same network");
    }
}
