//! The settings an evaluation takes from a settings file rather than from the policy: how
//! random cases are drawn and how a policy is driven and compared (`[scenario]`, `[planner]`,
//! `[nav]`, `[drive]`, `[pursuit]`, `[dwa]`, `[shield]`). `eval --config FILE --set KEY=VALUE`
//! and `[train.pick]` (which picks `best.bin` the way `eval` would measure it) both read them
//! through here, so the two cannot drift apart.

use std::path::Path;

use super::{ExperimentConfig, Override, apply_overrides};
use crate::error::{Error, Result};

/// The sections of the settings file an evaluation reads; the rest comes from the policy.
/// Exactly the sections [`take_eval_sections`] copies (a test holds the two together).
pub const EVAL_SECTIONS: [&str; 7] = ["scenario", "planner", "nav", "drive", "pursuit", "dwa", "shield"];

/// Puts the [`EVAL_SECTIONS`] of `settings` into the policy's `cfg`. The policy keeps its robot,
/// lidar and observation; how it is driven and compared comes from the settings file (or the
/// defaults), and so does how random cases are drawn: every policy meets the same cases
/// whatever scenarios it trained on.
pub fn take_eval_sections(cfg: &mut ExperimentConfig, settings: ExperimentConfig) {
    cfg.scenario = settings.scenario;
    // How training drew its maps means nothing here, and it is checked against the scenario
    // order just replaced: a policy trained with map.files_share would be refused.
    cfg.map.files_share = None;
    cfg.planner = settings.planner;
    cfg.nav = settings.nav;
    cfg.drive = settings.drive;
    cfg.pursuit = settings.pursuit;
    cfg.dwa = settings.dwa;
    cfg.shield = settings.shield;
}

/// `settings` with the overrides `set` applied (each `KEY=VALUE`). A key outside
/// [`EVAL_SECTIONS`] is refused, not ignored: the robot, lidar and observation are the
/// policy's, and a `lidar.beams=24` that changed nothing would be silent garbage. `flag` names
/// where the overrides came from in messages (`--set`, `train.pick.set`); `file` is the
/// settings file they modify, if any.
pub fn apply_eval_overrides(
    settings: &ExperimentConfig,
    set: &[String],
    file: Option<&Path>,
    flag: &str,
) -> Result<ExperimentConfig> {
    let overrides: Vec<Override> = set.iter().map(|s| s.parse()).collect::<Result<_>>()?;
    if let Some(o) = overrides.iter().find(|o| !EVAL_SECTIONS.contains(&o.key.split('.').next().unwrap_or(""))) {
        return Err(Error::Usage(format!(
            "{flag} {o}: an evaluation reads only [{}] from its settings (the robot, lidar and observation are the \
             policy's): set a key of those",
            EVAL_SECTIONS.join("], [")
        )));
    }
    let file = file.unwrap_or(Path::new("the built-in defaults"));
    apply_overrides(settings, &overrides, file)
}

#[cfg(test)]
mod tests {
    use super::{EVAL_SECTIONS, ExperimentConfig, apply_eval_overrides, take_eval_sections};

    /// The overrides may change exactly what an evaluation takes from the settings: every
    /// section of EVAL_SECTIONS is copied into the policy's config, and no other section is.
    #[test]
    fn the_sections_set_may_change_are_the_ones_taken_from_the_settings() {
        // One key a section, each away from its default, so a section left uncopied shows.
        let keys = [
            "scenario.unseen=2",
            "planner.margin=0.1",
            "nav.switch_radius=0.4",
            "drive.goal_tolerance=0.3",
            "pursuit.lookahead=0.6",
            "dwa.horizon_s=2.5",
            "shield.inflation=0.04",
        ];
        let set: Vec<String> = keys.iter().map(|k| k.to_string()).collect();
        let sections: Vec<&str> = keys.iter().filter_map(|k| k.split('.').next()).collect();
        assert_eq!(sections, EVAL_SECTIONS, "one key of every section the overrides may change");
        let settings = apply_eval_overrides(&ExperimentConfig::default(), &set, None, "--set").expect("valid keys");
        let mut policy = ExperimentConfig::default();
        policy.robot.radius = 0.3;
        policy.lidar.beams = 36;
        policy.env.max_steps += 1;
        let mut cfg = policy.clone();
        take_eval_sections(&mut cfg, settings.clone());
        let table = |c: &ExperimentConfig| match toml::Value::try_from(c) {
            Ok(toml::Value::Table(t)) => t,
            other => panic!("a config writes as a TOML table: {other:?}"),
        };
        let (cfg, settings, policy) = (table(&cfg), table(&settings), table(&policy));
        for (name, value) in &cfg {
            if EVAL_SECTIONS.contains(&name.as_str()) {
                assert_ne!(settings[name], policy[name], "[{name}] was set away from the policy's");
                assert_eq!(*value, settings[name], "[{name}] comes from the settings");
            } else {
                assert_eq!(*value, policy[name], "[{name}] stays the policy's");
            }
        }
    }

    #[test]
    fn a_key_outside_the_evaluation_sections_is_refused_with_where_it_came_from() {
        let set = ["lidar.beams=24".to_string()];
        let e = apply_eval_overrides(&ExperimentConfig::default(), &set, None, "train.pick.set").unwrap_err();
        let e = e.to_string();
        assert!(e.contains("train.pick.set lidar.beams=24") && e.contains("[nav]"), "{e}");
    }
}
