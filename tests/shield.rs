//! The policy's safety shield (`prm-ddpg-shield`): DWA's collision check overrides a reckless
//! controller before it hits an obstacle the map lacks, leaves a safe one alone step for step,
//! and its config is checked against DWA's reach.

use std::sync::Arc;

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::drive::dwa::Dwa;
use prm_ddpg::drive::follower::{LocalController, WaypointDrive, drive_waypoints_with};
use prm_ddpg::drive::{Outcome, Shielded};
use prm_ddpg::env::NavEnv;
use prm_ddpg::error::Result;
use prm_ddpg::sim::geometry::Point;
use prm_ddpg::sim::robot::{DiffDrive, Pose, wrap_angle};
use prm_ddpg::sim::world::{Obstacle, World};
use prm_ddpg::validate::Validate;

/// Full speed, turning toward the waypoint: it avoids nothing.
struct Reckless;

impl LocalController for Reckless {
    fn act(&mut self, env: &NavEnv, _known: &World) -> Result<[f32; 2]> {
        let (pose, goal) = (env.pose(), env.goal());
        let off = wrap_angle((goal.y - pose.y).atan2(goal.x - pose.x) - pose.theta);
        Ok([1.0, (2.0 * off / std::f64::consts::PI).clamp(-1.0, 1.0) as f32])
    }
}

fn open() -> World {
    World::new("open", 12.0, 6.0, Vec::new()).expect("world")
}

/// Drives `controller` (shielded when `shield`) from the left to the right of `actual`, the
/// known map being empty. Returns the drive and the shield's overrides.
fn drive(actual: &World, shield: bool) -> (WaypointDrive, usize) {
    drive_with(actual, shield, ExperimentConfig::default())
}

/// [`drive`] with the settings of `cfg`.
fn drive_with(actual: &World, shield: bool, mut cfg: ExperimentConfig) -> (WaypointDrive, usize) {
    // 10 m at 0.3 m/s takes 34 s; a stuck drive ends at the limit.
    cfg.drive.time_limit_s = 60.0;
    let mut env = prm_ddpg::experiment::make_env(&cfg, Arc::new(actual.clone())).expect("env");
    let start = Pose::new(1.0, 3.0, 0.0);
    let goal = [Point::new(11.0, 3.0)];
    if shield {
        let dwa = Dwa::new(&cfg.dwa, &DiffDrive::new(cfg.robot.clone()), &cfg.lidar);
        let mut c = Shielded::new(Reckless, dwa, &cfg.shield);
        let out = drive_waypoints_with(&mut env, &open(), &goal, start, &cfg.nav, &cfg.drive, &mut c).expect("drive");
        (out, c.overrides())
    } else {
        let out =
            drive_waypoints_with(&mut env, &open(), &goal, start, &cfg.nav, &cfg.drive, &mut Reckless).expect("drive");
        (out, 0)
    }
}

#[test]
fn the_shield_keeps_a_reckless_controller_off_an_unmapped_box() {
    let boxed =
        World::new("boxed", 12.0, 6.0, vec![Obstacle::Rect { min: [5.0, 2.4], max: [5.6, 3.6] }]).expect("world");
    let (alone, _) = drive(&boxed, false);
    assert_eq!(
        alone.drive.outcome,
        Outcome::Collided,
        "the controller alone must hit the box for the test to mean anything"
    );
    let (shielded, overrides) = drive(&boxed, true);
    assert_ne!(shielded.drive.outcome, Outcome::Collided, "shielded, it hit the box");
    assert!(overrides > 0);
    let gap =
        shielded.drive.trajectory.iter().map(|p| boxed.clearance(&p.position()) - 0.2).fold(f64::INFINITY, f64::min);
    assert!(gap > 0.0, "closest gap {gap}");
}

/// A controller that pushes straight at a wide box stalls behind the shield until the time
/// limit; handed over to DWA after its first stuck recovery, the robot goes round and arrives.
#[test]
fn a_shield_that_hands_over_to_dwa_frees_a_stalled_controller() {
    let wall = World::new("wall", 12.0, 6.0, vec![Obstacle::Rect { min: [5.0, 1.2], max: [5.6, 4.8] }]).expect("world");
    let (stalled, _) = drive(&wall, true);
    assert_eq!(
        stalled.drive.outcome,
        Outcome::TimedOut,
        "the shielded controller must stall for the test to mean anything"
    );
    let mut cfg = ExperimentConfig::default();
    cfg.shield.handover_after_escapes = 1;
    cfg.validate().expect("valid");
    let (freed, _) = drive_with(&wall, true, cfg);
    assert_eq!(freed.drive.outcome, Outcome::Arrived, "{:?}", freed.drive.trajectory.last());
    // Before the handover both drives are the same, step for step.
    let k = stalled.drive.trajectory.iter().zip(&freed.drive.trajectory).take_while(|(a, b)| a == b).count();
    assert!(k > 10, "the drives part after {k} steps");
}

#[test]
fn the_shield_leaves_a_safe_drive_step_for_step_as_it_was() {
    let (alone, _) = drive(&open(), false);
    let (shielded, overrides) = drive(&open(), true);
    assert_eq!(alone.drive.outcome, Outcome::Arrived);
    assert_eq!(overrides, 0);
    assert_eq!(alone.drive.trajectory, shielded.drive.trajectory);
}

#[test]
fn a_shield_reaching_past_dwa_is_refused_by_key() {
    let mut cfg = ExperimentConfig::default();
    cfg.shield.horizon_s = cfg.dwa.horizon_s + 1.0;
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("shield.horizon_s") && e.contains("dwa.horizon_s"), "{e}");
    let mut cfg = ExperimentConfig::default();
    cfg.shield.inflation = 0.9;
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("shield.inflation"), "{e}");
    cfg.shield.inflation = 2.0;
    assert!(cfg.validate().unwrap_err().to_string().contains("shield.inflation"));
}

/// `eval --methods prm-ddpg-shield` through the binary: the records count DWA's steps, and
/// with obstacles the map lacks the shield acts and nothing is hit.
#[test]
fn eval_runs_the_shielded_policy_and_counts_its_overrides() {
    let out = tempfile::tempdir().unwrap();
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/ddpg-fe");
    let args = [
        "eval",
        "--checkpoint",
        policy,
        "--map",
        "fe",
        "--scenarios",
        "6",
        "--seed",
        "3",
        "--unseen",
        "3",
        "--methods",
        "prm-ddpg-shield",
        "--no-figures",
        "--out",
        out.path().to_str().unwrap(),
    ];
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_prm-ddpg")).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("PRM-DDPG+shield"));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("results.json")).unwrap()).unwrap();
    let records = doc["records"].as_array().unwrap();
    assert_eq!(records.len(), 6);
    assert!(records.iter().all(|r| r["outcome"] != "collision"), "{records:?}");
    let overrides: u64 = records.iter().map(|r| r["overrides"].as_u64().expect("overrides counted")).sum();
    assert!(overrides > 0);
    // Without a handover set, no record speaks of one.
    assert!(records.iter().all(|r| r.get("handed_over").is_none()), "{records:?}");
}
