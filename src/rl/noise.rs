//! Exploration noise with MATLAB's semantics: Ornstein-Uhlenbeck or Gaussian, with a standard
//! deviation that decays every agent step down to a floor.
//!
//! Ornstein-Uhlenbeck, as `rlOrnsteinUhlenbeckActionNoise` documents it:
//!
//! ```text
//! x(k+1) = x(k) + MeanAttractionConstant .* (Mean - x(k)) .* SampleTime
//!                + StandardDeviation .* randn(size(Mean)) .* sqrt(SampleTime)
//! ```
//!
//! Gaussian (`rlGaussianActionNoise`): `x = Mean + StandardDeviation .* randn`. After each
//! sample, `StandardDeviation <- max(StandardDeviationMin, StandardDeviation .* (1 - decay))`,
//! so after `k` agent steps `std_k = max(std_min, std_0 (1 - decay)^k)`.
//!
//! One process per environment (each env's OU state is its own and is reset at the start of its
//! episodes); the standard deviation is shared and decays once per agent step, whichever env
//! took it. The caller adds the noise to the actor's action and clips to [-1, 1].

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::rl::config::{NoiseConfig, NoiseKind};

/// Exploration noise for `n_envs` environments of `action_dim` actions each.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionNoise {
    cfg: NoiseConfig,
    state: NoiseState,
}

/// Everything that evolves: serialise it to resume a run exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseState {
    /// Action length per environment.
    pub action_dim: usize,
    /// OU state, `[n_envs, action_dim]` row-major (unused for Gaussian).
    pub x: Vec<f64>,
    /// Current standard deviation.
    pub std: f64,
    /// Agent steps sampled so far (all envs together).
    pub steps: u64,
}

impl ActionNoise {
    /// Fresh noise: every OU state at the mean, the standard deviation at its initial value.
    pub fn new(cfg: &NoiseConfig, n_envs: usize, action_dim: usize) -> Self {
        Self {
            cfg: cfg.clone(),
            state: NoiseState { action_dim, x: vec![cfg.mean; n_envs * action_dim], std: cfg.std, steps: 0 },
        }
    }

    /// Restores noise saved with [`state`](Self::state). `None` if the state does not fit
    /// `n_envs` and `action_dim`.
    pub fn from_state(cfg: &NoiseConfig, state: NoiseState, n_envs: usize, action_dim: usize) -> Option<Self> {
        (state.action_dim == action_dim && state.x.len() == n_envs * action_dim)
            .then(|| Self { cfg: cfg.clone(), state })
    }

    /// The evolving state, for checkpoints.
    pub fn state(&self) -> &NoiseState {
        &self.state
    }

    /// The current standard deviation (the "noise scale" to log).
    pub fn std(&self) -> f64 {
        self.state.std
    }

    /// Number of environments.
    pub fn n_envs(&self) -> usize {
        self.state.x.len() / self.state.action_dim.max(1)
    }

    /// Puts env `env`'s OU state back at the mean (start of an episode). Out-of-range envs are
    /// ignored.
    pub fn reset(&mut self, env: usize) {
        let a = self.state.action_dim;
        if let Some(x) = self.state.x.get_mut(env * a..(env + 1) * a) {
            x.fill(self.cfg.mean);
        }
    }

    /// One agent step for env `env`: writes `action_dim` noise values into `out` and decays the
    /// standard deviation. Panics if `env` or `out.len()` is out of range (a caller bug).
    pub fn sample(&mut self, env: usize, rng: &mut impl Rng, out: &mut [f32]) {
        let a = self.state.action_dim;
        assert_eq!(out.len(), a, "noise output must hold action_dim values");
        let std = self.state.std;
        let x = &mut self.state.x[env * a..(env + 1) * a];
        match self.cfg.kind {
            NoiseKind::Ou => {
                let ts = self.cfg.sample_time;
                for (xi, o) in x.iter_mut().zip(out.iter_mut()) {
                    let z: f64 = rng.sample(StandardNormal);
                    *xi += self.cfg.mean_attraction * (self.cfg.mean - *xi) * ts + std * z * ts.sqrt();
                    *o = *xi as f32;
                }
            }
            NoiseKind::Gaussian => {
                for o in out.iter_mut() {
                    let z: f64 = rng.sample(StandardNormal);
                    *o = (self.cfg.mean + std * z) as f32;
                }
            }
        }
        self.state.std = (std * (1.0 - self.cfg.std_decay)).max(self.cfg.std_min);
        self.state.steps += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn std_decay_matches_the_closed_form() {
        let cfg = NoiseConfig { std: 0.1, std_decay: 1e-3, std_min: 0.02, ..NoiseConfig::default() };
        let mut noise = ActionNoise::new(&cfg, 3, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut out = [0.0f32; 2];
        for k in 1..=3000u64 {
            noise.sample((k % 3) as usize, &mut rng, &mut out);
            let closed = (cfg.std * (1.0 - cfg.std_decay).powi(k as i32)).max(cfg.std_min);
            assert!((noise.std() - closed).abs() <= 1e-12 * closed, "step {k}: {} vs {closed}", noise.std());
        }
        // 0.1 * 0.999^3000 = 0.005 < floor.
        assert_eq!(noise.std(), 0.02);
        assert_eq!(noise.state().steps, 3000);
    }

    #[test]
    fn ou_step_follows_matlab_formula_and_resets() {
        let cfg = NoiseConfig { std_decay: 0.0, ..NoiseConfig::default() };
        let mut noise = ActionNoise::new(&cfg, 2, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut check_rng = rng.clone();
        let mut out = [0.0f32; 2];
        let mut x = [0.0f64; 2];
        for _ in 0..50 {
            noise.sample(1, &mut rng, &mut out);
            for (xi, o) in x.iter_mut().zip(out) {
                let z: f64 = check_rng.sample(StandardNormal);
                *xi += 0.15 * (0.0 - *xi) * 0.1 + 0.1 * z * 0.1f64.sqrt();
                assert_eq!(o, *xi as f32);
            }
        }
        // Env 0 was never stepped; env 1 was, and reset puts it back at the mean.
        assert_eq!(&noise.state().x[..2], &[0.0, 0.0]);
        assert_ne!(&noise.state().x[2..], &[0.0, 0.0]);
        noise.reset(1);
        assert_eq!(&noise.state().x[2..], &[0.0, 0.0]);
        // The state survives a JSON round trip.
        let json = serde_json::to_string(noise.state()).unwrap();
        let back = ActionNoise::from_state(&cfg, serde_json::from_str(&json).unwrap(), 2, 2).unwrap();
        assert_eq!(back, noise);
        assert!(ActionNoise::from_state(&cfg, noise.state().clone(), 3, 2).is_none());
    }

    #[test]
    fn gaussian_has_the_configured_spread() {
        let cfg = NoiseConfig { kind: NoiseKind::Gaussian, std: 0.3, std_decay: 0.0, ..NoiseConfig::default() };
        let mut noise = ActionNoise::new(&cfg, 1, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut out = [0.0f32; 2];
        let (mut s, mut s2, n) = (0.0f64, 0.0f64, 20_000);
        for _ in 0..n {
            noise.sample(0, &mut rng, &mut out);
            s += f64::from(out[0]);
            s2 += f64::from(out[0]).powi(2);
        }
        let mean = s / n as f64;
        let std = (s2 / n as f64 - mean * mean).sqrt();
        assert!(mean.abs() < 0.01 && (std - 0.3).abs() < 0.01, "mean {mean}, std {std}");
    }
}
