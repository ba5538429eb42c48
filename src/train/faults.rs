//! Test-only fault injection: a test makes a run's observation, loss or weights non-finite to
//! exercise the numerical guards. Only test builds can set a fault; in other builds
//! [`Trainer::fault_due`] is a constant `false`, so no input, config or flag can reach it.

use super::state::Trainer;

/// A fault a test injects into a run to exercise the numerical guards. Only test builds can
/// set one ([`Trainer::fault`]); in other builds [`Trainer::fault_due`] is a constant `false`,
/// so no input, config or flag can reach it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Fault {
    /// The first observation value becomes infinite.
    Observation,
    /// A reward of the sampled mini-batch becomes NaN, so the critic loss is NaN.
    Loss,
    /// The actor's weights become NaN just before the actor acts.
    WeightsBeforeAct,
    /// The actor's weights become NaN just before a checkpoint is written.
    WeightsBeforeCheckpoint,
}

impl Trainer {
    /// Test builds: whether the injected fault `kind` is due at this step.
    #[cfg(test)]
    pub(super) fn fault_due(&self, kind: Fault) -> bool {
        self.fault.is_some_and(|(k, at)| k == kind && self.state.steps >= at)
    }

    /// Other builds: no fault is ever due.
    #[cfg(not(test))]
    #[inline(always)]
    pub(super) fn fault_due(&self, _kind: Fault) -> bool {
        false
    }

    /// Test builds: makes the actor's weights NaN.
    #[cfg(test)]
    pub(super) fn poison_weights(&mut self) {
        self.agent.poison();
    }

    /// Other builds: never called ([`Trainer::fault_due`] is `false`).
    #[cfg(not(test))]
    pub(super) fn poison_weights(&mut self) {}
}
