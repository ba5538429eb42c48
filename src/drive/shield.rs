//! A safety shield for the learned policy: the policy drives, and DWA's collision check
//! vetoes what it proposes.
//!
//! Each control step the policy proposes an action; the shield holds that command for
//! `horizon_s` along the robot's exact arcs and, when the disc would come within `inflation` of
//! a lidar hit DWA remembers (its 15 s memory of the scan the policy itself reads), drives
//! DWA's own choice for this step instead. This is the "safety filter" or "shield" of safe
//! reinforcement learning (Alshiekh et al. 2018; Wabersich and Zeilinger's predictive safety
//! filters): the policy's action wherever it is safe, a classical planner's where it is not.
//!
//! What it senses is exactly what the policy and `prm-dwa` sense (DWA's lidar settings, by
//! default the policy's own beams), so `prm-ddpg-shield` compares like for like with both.
//! DWA runs at every step the controller is asked, also while the policy drives, so its memory
//! and stuck detection follow the drive (not on the steps the follower turns the robot in place
//! toward a waypoint behind it, which ask no controller).

use serde::{Deserialize, Serialize};

use super::dwa::Dwa;
use super::follower::LocalController;
use crate::env::NavEnv;
use crate::error::{FieldError, Result};
use crate::sim::geometry::Real;
use crate::sim::world::World;
use crate::validate::{self, Validate};

/// `[shield]`: when DWA overrides the policy (`eval`'s `prm-ddpg-shield`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShieldConfig {
    /// How long the policy's command is held when checked, seconds (default 1: 0.3 m at full
    /// speed). At most `dwa.horizon_s`, the span DWA gathers points for. Range 0.1 to 10.
    pub horizon_s: Real,
    /// The policy's command is overridden when the disc would come closer than this to a
    /// remembered lidar hit, metres (default 0.05). At most `dwa.inflation +
    /// dwa.clearance_range`. Range 0 to 1.
    pub inflation: Real,
    /// While DWA runs its stuck recovery (`dwa.stuck_window_s` without moving), DWA drives
    /// (default true).
    pub recover_stuck: bool,
    /// After this many of DWA's stuck recoveries in one drive, DWA drives the rest of it
    /// alone, turning in place by its own scores (default 0: never). A policy the shield keeps
    /// vetoing can stall the robot in front of an obstacle for the whole time limit, DWA's
    /// recovery freeing it only for the policy to push it back. Range 0 to 10,000.
    pub handover_after_escapes: usize,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self { horizon_s: 1.0, inflation: 0.05, recover_stuck: true, handover_after_escapes: 0 }
    }
}

impl Validate for ShieldConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("shield.horizon_s", self.horizon_s, 0.1, 10.0)?;
        validate::in_range("shield.inflation", self.inflation, 0.0, 1.0)?;
        validate::count_in_range("shield.handover_after_escapes", self.handover_after_escapes, 0, 10_000)?;
        Ok(())
    }
}

/// A local controller behind DWA's collision check (see the module docs).
pub struct Shielded<C> {
    policy: C,
    dwa: Dwa,
    cfg: ShieldConfig,
    overrides: usize,
}

impl<C: LocalController> Shielded<C> {
    /// `policy` shielded by `dwa` (a fresh controller for this drive: it remembers what it saw).
    pub fn new(policy: C, dwa: Dwa, cfg: &ShieldConfig) -> Self {
        Self { policy, dwa, cfg: cfg.clone(), overrides: 0 }
    }

    /// Steps DWA drove instead of the policy so far.
    pub fn overrides(&self) -> usize {
        self.overrides
    }

    /// DWA's stuck recoveries so far.
    pub fn escapes(&self) -> usize {
        self.dwa.escapes()
    }

    /// Whether DWA has taken over for the rest of the drive (`handover_after_escapes`).
    pub fn handed_over(&self) -> bool {
        self.cfg.handover_after_escapes > 0 && self.dwa.escapes() >= self.cfg.handover_after_escapes
    }
}

impl<C: LocalController> LocalController for Shielded<C> {
    fn act(&mut self, env: &NavEnv, known: &World) -> Result<[f32; 2]> {
        // DWA first: it remembers this step's scan and gathers the points the check reads.
        let fallback = self.dwa.act(env, known)?;
        let proposed = self.policy.act(env, known)?;
        let (v, w) = env.action_to_command(proposed);
        // A robot that has not moved for DWA's stuck window is recovered by DWA whatever the
        // policy proposes (with `recover_stuck`): the policy that stalled it would stall it again.
        let recover = (self.cfg.recover_stuck && self.dwa.recovering()) || self.handed_over();
        if !recover && self.dwa.admissible(&env.pose(), v, w, self.cfg.horizon_s, self.cfg.inflation) {
            Ok(proposed)
        } else {
            self.overrides += 1;
            Ok(fallback)
        }
    }

    /// The policy's rule (the follower turns it in place toward a waypoint behind it), DWA's
    /// once DWA has taken over.
    fn turns_in_place(&self) -> bool {
        if self.handed_over() { self.dwa.turns_in_place() } else { self.policy.turns_in_place() }
    }
}
