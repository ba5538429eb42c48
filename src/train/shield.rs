//! Training behind a safety filter (`[train.shield]`, off by default).
//!
//! Safe reinforcement learning by shielding (Alshiekh et al. 2018) puts the filter inside the
//! environment during learning: the agent proposes, the filter replaces a proposal that would
//! hit something, and the agent is charged for proposing it. Here the check is the one
//! `prm-ddpg-shield` applies at evaluation ([`Dwa::admissible`]: the command held for a
//! horizon along the exact arc, the disc kept `inflation` from every hit of the current scan,
//! or no closer than now), and the replacement is the nearest command in (v, w), each scaled
//! by its limit, on a grid over the robot's limits that passes the check (turning in place
//! always passes: the disc does not move). The filter reads only the scan the policy reads,
//! nothing of the map, and remembers nothing between steps, so it has no state to save: a
//! resume continues exactly. With `imitation` the trainer also keeps the vetoed states and
//! their replacements ([`crate::config::GUIDE_CAPACITY`] of them, saved with the replay
//! buffer), and the actor's loss pulls its action toward the replacement there: what the
//! filter did for the policy, the policy learns to do alone.

use crate::config::TrainShieldConfig;
use crate::drive::dwa::{Dwa, DwaConfig, Sensed};
use crate::env::NavEnv;
use crate::sim::geometry::Real;
use crate::sim::lidar::LidarConfig;
use crate::sim::robot::DiffDrive;

/// Forward speeds of the replacement grid, 0 to v_max.
const V_CANDIDATES: usize = 11;
/// Turn rates of the replacement grid, -w_max to w_max (odd: straight ahead is one).
const W_CANDIDATES: usize = 21;

/// The filter of the shielded environments.
pub struct TrainShield {
    cfg: TrainShieldConfig,
    /// DWA's collision check, one per shielded environment (its scratch holds the points).
    checks: Vec<Dwa>,
    robot: DiffDrive,
}

impl TrainShield {
    /// The filter for `cfg.envs` environments of `robot` reading `lidar`; DWA's settings other
    /// than what the check needs come from `dwa` and do not matter to it.
    pub fn new(cfg: &TrainShieldConfig, dwa: &DwaConfig, robot: &DiffDrive, lidar: &LidarConfig) -> Self {
        // Only the current scan (no memory, no stuck recovery, no map layer), gathered as far
        // as the check's horizon and inflation reach.
        let check = DwaConfig {
            beams: 0,
            map_layer: false,
            horizon_s: cfg.horizon_s.max(dwa.sim_step_s),
            inflation: cfg.inflation,
            memory_s: 0.0,
            stuck_window_s: 0.0,
            ..dwa.clone()
        };
        let checks = (0..cfg.envs).map(|_| Dwa::new(&check, robot, lidar)).collect();
        Self { cfg: cfg.clone(), checks, robot: robot.clone() }
    }

    /// Whether any environment is shielded.
    pub fn enabled(&self) -> bool {
        !self.checks.is_empty()
    }

    /// The reward charged for a vetoed step.
    pub fn penalty(&self) -> Real {
        self.cfg.penalty
    }

    /// The weight of the imitation term in the actor's loss (0: off).
    pub fn imitation(&self) -> f32 {
        self.cfg.imitation as f32
    }

    /// Writes into `executed` the actions to drive: `proposed` where the filter lets it pass
    /// (and in every unshielded environment), the nearest admissible one where it does not;
    /// `vetoed[i]` says which. Both slices are `[n_envs, 2]` and `[n_envs]`.
    pub fn filter(&mut self, envs: &[NavEnv], proposed: &[f32], executed: &mut [f32], vetoed: &mut [bool]) {
        executed.copy_from_slice(proposed);
        vetoed.fill(false);
        for (i, (check, env)) in self.checks.iter_mut().zip(envs).enumerate() {
            let a = [proposed[2 * i], proposed[2 * i + 1]];
            if let Some(b) = Self::replacement(check, &self.cfg, &self.robot, env, a) {
                executed[2 * i..2 * i + 2].copy_from_slice(&b);
                vetoed[i] = true;
            }
        }
    }

    /// The action to drive instead of `a` in `env`, or `None` when `a` passes.
    fn replacement(
        check: &mut Dwa,
        cfg: &TrainShieldConfig,
        robot: &DiffDrive,
        env: &NavEnv,
        a: [f32; 2],
    ) -> Option<[f32; 2]> {
        let pose = env.pose();
        check.forget();
        check.sense(&Sensed {
            pose,
            velocity: env.state().prev_cmd,
            time_s: env.steps() as Real * robot.config.dt,
            ranges: env.scan(),
            known: None,
            target: env.goal(),
        });
        let (v, w) = env.action_to_command(a);
        if check.admissible(&pose, v, w, cfg.horizon_s, cfg.inflation) {
            return None;
        }
        let (v_max, w_max) = (robot.config.v_max, robot.config.w_max);
        let mut best = (Real::INFINITY, 0.0, w);
        for j in 0..V_CANDIDATES {
            let cv = v_max * j as Real / (V_CANDIDATES - 1) as Real;
            for k in 0..W_CANDIDATES {
                let cw = w_max * (2.0 * k as Real / (W_CANDIDATES - 1) as Real - 1.0);
                let d = ((cv - v) / v_max).powi(2) + ((cw - w) / w_max).powi(2);
                if d < best.0 && check.admissible(&pose, cv, cw, cfg.horizon_s, cfg.inflation) {
                    best = (d, cv, cw);
                }
            }
        }
        // Nothing on the grid passed (a disc already touching): stop and keep the turn, which
        // does not move the disc.
        let (_, cv, cw) = best;
        Some(robot.action_for(cv, cw))
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::env::{EnvConfig, RewardConfig};
    use crate::sim::geometry::Point;
    use crate::sim::lidar::Lidar;
    use crate::sim::robot::{Pose, RobotConfig};
    use crate::sim::world::{Obstacle, World};

    fn env_facing_wall(gap: Real) -> NavEnv {
        let wall = Obstacle::Rect { min: [5.0 + gap, 0.0], max: [6.0 + gap, 10.0] };
        let world = Arc::new(World::new("wall", 12.0, 10.0, vec![wall]).unwrap());
        let lidar = Lidar::new(LidarConfig { beams: 36, half_angle: 3.054, ..LidarConfig::default() });
        let mut env = NavEnv::new(
            world,
            DiffDrive::new(RobotConfig::default()),
            lidar,
            EnvConfig::default(),
            RewardConfig::default(),
            crate::rng::stream(0, "t", 0),
        )
        .unwrap();
        env.reset(Pose::new(5.0, 5.0, 0.0), Point::new(9.0, 5.0));
        env
    }

    fn shield(envs: usize) -> TrainShield {
        let lidar = LidarConfig { beams: 36, half_angle: 3.054, ..LidarConfig::default() };
        let cfg = TrainShieldConfig { envs, ..TrainShieldConfig::default() };
        TrainShield::new(&cfg, &DwaConfig::default(), &DiffDrive::new(RobotConfig::default()), &lidar)
    }

    #[test]
    fn a_command_into_a_wall_is_replaced_by_the_nearest_that_keeps_clear() {
        // Wall face 0.5 m ahead of the centre: 0.3 m of room, one second at full speed.
        let envs = [env_facing_wall(0.5), env_facing_wall(0.5)];
        let mut s = shield(1);
        let proposed = [1.0, 0.0, 1.0, 0.0];
        let (mut executed, mut vetoed) = ([0.0f32; 4], [false; 2]);
        s.filter(&envs, &proposed, &mut executed, &mut vetoed);
        assert_eq!(vetoed, [true, false], "only the first environment is shielded");
        assert_eq!(executed[2..], proposed[2..]);
        let (v, w) = envs[0].action_to_command([executed[0], executed[1]]);
        assert!(v < 0.3, "full speed at the wall passed: {v} {w}");
        // What it drives instead passes the same check, and is no farther from the proposal
        // (0.3, 0) than stopping is.
        let (mut check, cfg) = (s.checks[0].clone(), s.cfg.clone());
        assert!(TrainShield::replacement(&mut check, &cfg, &s.robot, &envs[0], [executed[0], executed[1]]).is_none());
        assert!(((v - 0.3) / 0.3).powi(2) + (w / 1.0).powi(2) <= 1.0 + 1e-9, "{v} {w}");
        // With room, full speed passes untouched.
        let open = [env_facing_wall(2.5)];
        let (mut executed, mut vetoed) = ([0.0f32; 2], [true; 1]);
        s.filter(&open, &proposed[..2], &mut executed, &mut vetoed);
        assert_eq!((vetoed, executed), ([false], [1.0, 0.0]));
    }
}
