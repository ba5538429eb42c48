//! The agent's parts of a checkpoint, in the container of [`crate::io::Bundle`].
//!
//! | part | content |
//! |---|---|
//! | `agent.meta` | JSON: [`AGENT_FORMAT_VERSION`], network shape, critic count, update count, target-noise RNG position |
//! | `agent.actor`, `agent.actor_target` | Burn module records (burnpack) |
//! | `agent.critics`, `agent.critic_targets` | Burn module records of the critic list |
//! | `agent.actor_optim`, `agent.critic_optim` | Burn Adam records (burnpack), keyed by parameter id |
//!
//! Loading builds a fresh agent from the caller's config, refuses a checkpoint whose shape
//! (observation length, hidden widths, critic count) differs, then loads every record. The
//! module records restore the saved parameter ids, so the Adam states line up again and the
//! next update is bit-identical to the one the saved agent would have made.

use std::path::Path;

use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::Bundle;
use crate::rl::config::AgentConfig;
use crate::rl::ddpg::Agent;
use crate::rl::networks::NetworkShape;

/// Version of the agent's parts (bump when their meaning changes).
pub const AGENT_FORMAT_VERSION: u32 = 1;

/// Rewrites a burnpack buffer with its tensors sorted by name.
///
/// Burn writes an optimizer's state in the iteration order of a hash map, which changes from
/// process to process; sorting makes one run's checkpoint byte-identical to the next one's.
pub(crate) fn canonical_pack(bytes: Bytes) -> Result<Vec<u8>, burn_pack::Error> {
    let reader = burn_pack::Reader::from_bytes(bytes)?;
    let scalars = reader.scalars().clone();
    let metadata = reader.metadata().clone();
    let mut tensors = reader.into_tensors()?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut writer = burn_pack::Writer::new(tensors);
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    Ok(writer.into_bytes()?.to_vec())
}

/// The agent's `agent.meta` part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct AgentMeta {
    format_version: u32,
    shape: NetworkShape,
    n_critics: usize,
    updates: u64,
    /// Target-noise RNG: seed (hex), stream, word position (decimal string: JSON has no u128).
    rng_seed: String,
    rng_stream: u64,
    rng_word_pos: String,
}

pub(crate) fn module_bytes<M: Module>(m: &M, name: &str) -> Result<Vec<u8>> {
    m.clone()
        .into_record()
        .into_bytes()
        .map(|b| b.to_vec())
        .map_err(|e| Error::internal(format!("cannot serialise `{name}`: {e}")))
}

pub(crate) fn load_module<M: Module>(m: M, bundle: &Bundle, name: &str, origin: &Path) -> Result<M> {
    let bytes = bundle.require(name, origin)?;
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes.to_vec()))
        .map_err(|e| Error::checkpoint(origin, format!("part `{name}`: {e}")))?;
    m.try_load_record(record)
        .map_err(|e| Error::checkpoint(origin, format!("part `{name}` does not fit the network: {e}")))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex32(s: &str) -> Option<[u8; 32]> {
    let mut out = [0u8; 32];
    if s.len() != 64 {
        return None;
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

/// Whether every float parameter of `m` is finite; `Err` with the name otherwise.
pub(crate) fn check_finite<M: Module>(m: &M, name: &str) -> Result<()> {
    struct Finite(Result<bool>);
    impl burn::module::ModuleVisitor for Finite {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<burn::tensor::Tensor<D>>) {
            if let Ok(true) = self.0 {
                self.0 = crate::rl::ddpg::host(param.val()).map(|v| v.iter().all(|x| x.is_finite()));
            }
        }
    }
    let mut f = Finite(Ok(true));
    m.visit(&mut f);
    if f.0? {
        Ok(())
    } else {
        Err(Error::Numerical(format!(
            "`{name}` holds a weight that is NaN or infinite (training diverged); it was not saved"
        )))
    }
}

impl Agent {
    /// Checks that every weight of the four network sets is finite, so that no checkpoint or
    /// policy file ever holds a poisoned network; [`Error::Numerical`] names the first that
    /// is not.
    pub fn check_finite(&self) -> Result<()> {
        check_finite(&self.actor, "agent.actor")?;
        check_finite(&self.actor_target, "agent.actor_target")?;
        check_finite(&self.critics, "agent.critics")?;
        check_finite(&self.critic_targets, "agent.critic_targets")
    }

    /// Test hook: makes every actor weight NaN, as a diverged update would.
    #[cfg(test)]
    pub(crate) fn poison_actor(&mut self) {
        struct Nan;
        impl burn::module::ModuleMapper for Nan {
            fn map_float<const D: usize>(
                &mut self,
                param: burn::module::Param<burn::tensor::Tensor<D>>,
            ) -> burn::module::Param<burn::tensor::Tensor<D>> {
                let (id, w, mapper) = param.consume();
                burn::module::Param::from_mapped_value(id, w.mul_scalar(f64::NAN), mapper)
            }
        }
        self.actor = self.actor.clone().map(&mut Nan);
        self.actor_infer = self.actor.valid();
    }

    /// Adds the agent's parts (see the module docs) to `bundle`. Refuses (with
    /// [`Error::Numerical`]) an agent whose weights are not all finite.
    pub fn save_parts(&self, bundle: &mut Bundle) -> Result<()> {
        self.check_finite()?;
        let meta = AgentMeta {
            format_version: AGENT_FORMAT_VERSION,
            shape: self.shape,
            n_critics: self.critics.len(),
            updates: self.updates,
            rng_seed: hex(&self.target_rng.get_seed()),
            rng_stream: self.target_rng.get_stream(),
            rng_word_pos: self.target_rng.get_word_pos().to_string(),
        };
        let meta = serde_json::to_vec_pretty(&meta)
            .map_err(|e| Error::internal(format!("cannot serialise agent.meta: {e}")))?;
        bundle.insert("agent.meta", meta);
        bundle.insert("agent.actor", module_bytes(&self.actor, "agent.actor")?);
        bundle.insert("agent.actor_target", module_bytes(&self.actor_target, "agent.actor_target")?);
        bundle.insert("agent.critics", module_bytes(&self.critics, "agent.critics")?);
        bundle.insert("agent.critic_targets", module_bytes(&self.critic_targets, "agent.critic_targets")?);
        let optim = |o: &burn::optim::ModuleOptimizer, name: &str| {
            let bytes = o.into_bytes().map_err(|e| Error::internal(format!("cannot serialise `{name}`: {e}")))?;
            canonical_pack(bytes).map_err(|e| Error::internal(format!("cannot serialise `{name}`: {e}")))
        };
        bundle.insert("agent.actor_optim", optim(&self.actor_optim, "agent.actor_optim")?);
        bundle.insert("agent.critic_optim", optim(&self.critic_optim, "agent.critic_optim")?);
        Ok(())
    }

    /// Rebuilds an agent from the parts in `bundle`, for observations of `obs_dim` values and
    /// the hyperparameters of `cfg` (its network sizes must match the checkpoint's). `origin`
    /// names the file in errors.
    pub fn load_parts(obs_dim: usize, cfg: &AgentConfig, bundle: &Bundle, origin: &Path) -> Result<Self> {
        let bad = |msg: String| Error::checkpoint(origin, msg);
        let meta_bytes = bundle.require("agent.meta", origin)?;
        if let Some(v) = crate::io::json_u64(meta_bytes, "format_version")
            && v != u64::from(AGENT_FORMAT_VERSION)
        {
            return Err(bad(crate::io::version_problem("agent format", v, AGENT_FORMAT_VERSION)));
        }
        let meta: AgentMeta =
            serde_json::from_slice(meta_bytes).map_err(|e| bad(format!("part `agent.meta` is not valid: {e}")))?;
        let mut agent = Agent::new(obs_dim, cfg, 0)?;
        if meta.shape != agent.shape || meta.n_critics != agent.critics.len() {
            let s = &meta.shape;
            return Err(bad(format!(
                "the checkpoint's networks (obs_dim {}, actor_hidden {:?}, critic_hidden {:?}, {} \
                 critic(s)) differ from the configured ones (obs_dim {obs_dim}, actor_hidden {:?}, \
                 critic_hidden {:?}, {} critic(s)): use the config and lidar beams it was trained with",
                s.obs_dim,
                s.actor_hidden,
                s.critic_hidden,
                meta.n_critics,
                cfg.actor_hidden,
                cfg.critic_hidden,
                cfg.n_critics
            )));
        }
        agent.actor = load_module(agent.actor, bundle, "agent.actor", origin)?;
        agent.actor_target = load_module(agent.actor_target, bundle, "agent.actor_target", origin)?;
        agent.critics = load_module(agent.critics, bundle, "agent.critics", origin)?;
        agent.critic_targets = load_module(agent.critic_targets, bundle, "agent.critic_targets", origin)?;
        agent.actor_infer = agent.actor.valid();
        let optim = |o: burn::optim::ModuleOptimizer, name: &str| -> Result<burn::optim::ModuleOptimizer> {
            let bytes = bundle.require(name, origin)?;
            o.from_bytes(Bytes::from_bytes_vec(bytes.to_vec())).map_err(|e| bad(format!("part `{name}`: {e}")))
        };
        agent.actor_optim = optim(agent.actor_optim, "agent.actor_optim")?;
        agent.critic_optim = optim(agent.critic_optim, "agent.critic_optim")?;
        agent.updates = meta.updates;
        let seed = unhex32(&meta.rng_seed).ok_or_else(|| bad("agent.meta: rng_seed is not 64 hex digits".into()))?;
        let word_pos: u128 =
            meta.rng_word_pos.parse().map_err(|_| bad("agent.meta: rng_word_pos is not a number".into()))?;
        use rand::SeedableRng;
        agent.target_rng = rand_chacha::ChaCha8Rng::from_seed(seed);
        agent.target_rng.set_stream(meta.rng_stream);
        agent.target_rng.set_word_pos(word_pos);
        Ok(agent)
    }

    /// Saves the agent alone to `path` (a [`Bundle`] of its parts), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut bundle = Bundle::new();
        self.save_parts(&mut bundle)?;
        bundle.write(path)
    }

    /// Loads an agent saved with [`save`](Self::save) (or any bundle holding its parts).
    pub fn load(path: &Path, obs_dim: usize, cfg: &AgentConfig) -> Result<Self> {
        let bundle = Bundle::read(path)?;
        Self::load_parts(obs_dim, cfg, &bundle, path)
    }
}

#[cfg(test)]
mod agent_tests {
    use super::*;
    use crate::rl::ddpg::test_util::{random_batch, snapshot};

    const OBS: usize = 11;

    /// Trains `a` for a few updates so the Adam states and targets are not at their start.
    fn warm(a: &mut Agent) {
        for k in 0..4 {
            a.update(&random_batch(32, OBS, 100 + k)).unwrap();
        }
    }

    #[test]
    fn save_then_load_gives_a_bit_identical_next_update() {
        let dir = tempfile::tempdir().unwrap();
        for cfg in [AgentConfig::default(), AgentConfig::default().td3()] {
            let mut a = Agent::new(OBS, &cfg, 5).unwrap();
            warm(&mut a);
            let path = dir.path().join("agent.ckpt");
            a.save(&path).unwrap();
            let mut b = Agent::load(&path, OBS, &cfg).unwrap();
            assert_eq!(snapshot(&a), snapshot(&b));
            assert_eq!(b.updates(), a.updates());
            let before = snapshot(&a);
            for k in 0..2 {
                let batch = random_batch(32, OBS, 200 + k);
                assert_eq!(a.update(&batch).unwrap(), b.update(&batch).unwrap());
            }
            let (after_a, after_b) = (snapshot(&a), snapshot(&b));
            assert_eq!(after_a, after_b, "next updates differ after a reload");
            assert!(before.iter().zip(&after_b).all(|(x, y)| x != y), "the loaded agent did not learn");
        }
    }

    #[test]
    fn refuses_other_shapes_and_damaged_files() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = AgentConfig::default();
        let a = Agent::new(OBS, &cfg, 1).unwrap();
        let path = dir.path().join("agent.ckpt");
        a.save(&path).unwrap();
        let msg = |r: Result<Agent>| match r {
            Err(e @ Error::Checkpoint { .. }) => e.to_string(),
            Err(e) => panic!("wrong error kind: {e}"),
            Ok(_) => panic!("a bad checkpoint was accepted"),
        };
        let m = msg(Agent::load(&path, OBS + 1, &cfg));
        assert!(m.contains("agent.ckpt") && m.contains("obs_dim 11") && m.contains("obs_dim 12"), "{m}");
        let m = msg(Agent::load(&path, OBS, &AgentConfig { critic_hidden: [64, 32], ..cfg.clone() }));
        assert!(m.contains("critic_hidden"), "{m}");
        assert!(msg(Agent::load(&path, OBS, &cfg.clone().td3())).contains("critic(s)"));

        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let m = msg(Agent::load(&path, OBS, &cfg));
        assert!(m.contains("truncated"), "{m}");
        let mut damaged = bytes.clone();
        let k = damaged.len() - 100;
        damaged[k] ^= 1;
        std::fs::write(&path, &damaged).unwrap();
        assert!(msg(Agent::load(&path, OBS, &cfg)).contains("is damaged"));
        // A bundle without the agent's parts names the missing one.
        let mut other = Bundle::new();
        other.insert("trainer.counters", b"{}".to_vec());
        other.write(&path).unwrap();
        assert!(msg(Agent::load(&path, OBS, &cfg)).contains("`agent.meta` is missing"));
        assert!(matches!(Agent::load(&dir.path().join("none"), OBS, &cfg), Err(Error::Io { .. })));
    }

    #[test]
    fn a_poisoned_agent_is_never_saved() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = AgentConfig::default();
        let mut a = Agent::new(OBS, &cfg, 3).unwrap();
        let path = dir.path().join("agent.ckpt");
        a.save(&path).unwrap();
        let before = std::fs::read(&path).unwrap();
        a.check_finite().unwrap();
        a.poison_actor();
        let err = a.save(&path).unwrap_err();
        assert!(matches!(err, Error::Numerical(_)) && err.to_string().contains("`agent.actor`"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), before, "the good file was replaced");
        assert!(a.act(&[0.0; OBS], 1).unwrap().iter().all(|v| v.is_nan()));
    }

    #[test]
    fn agent_parts_sit_next_to_trainer_parts() {
        let cfg = AgentConfig::default();
        let a = Agent::new(OBS, &cfg, 2).unwrap();
        let mut bundle = Bundle::new();
        bundle.insert("trainer.step", 42u64.to_le_bytes().to_vec());
        a.save_parts(&mut bundle).unwrap();
        let bytes = bundle.to_bytes();
        let back = Bundle::from_bytes(&bytes, Path::new("mem")).unwrap();
        assert_eq!(back.get("trainer.step"), Some(&42u64.to_le_bytes()[..]));
        let b = Agent::load_parts(OBS, &cfg, &back, Path::new("mem")).unwrap();
        assert_eq!(snapshot(&a), snapshot(&b));
    }
}
