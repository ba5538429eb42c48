//! What the two jobs, [`crate::train`] and [`crate::eval`], share: environments made from an
//! experiment config, the training maps, the fixed evaluation scenarios, the deterministic
//! evaluation of a policy on them, and policy files (writing, finding and loading them).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::{ExperimentConfig, GenerateSpec, resolve_relative};
use crate::env::route::{Following, RouteTraining};
use crate::env::{NavEnv, Scenario, outcome_rates, rollout_following, rollout_scenarios, unseen};
use crate::error::{Error, Result};
use crate::io::{Bundle, crc32};
use crate::rl::{Combine, Learner, Policy};
use crate::rng;
use crate::run_dir::{ENSEMBLE_FILE, POLICY_FILES};
use crate::sim::geometry::{Point, Real};
use crate::sim::lidar::Lidar;
use crate::sim::maps::{MAP_EXTENSIONS, load_map, maps_in_folder};
use crate::sim::robot::DiffDrive;
use crate::sim::world::{Obstacle, World};
use crate::validate::Validate;
use crate::worldgen;

/// Result of one evaluation on the fixed scenario set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Environment steps when it ran.
    pub step: u64,
    /// Fraction of scenarios that reached the goal.
    pub success: f64,
    /// Fraction that collided.
    pub collision: f64,
    /// Fraction that ran out of time.
    pub timeout: f64,
    /// Mean episode reward.
    pub mean_reward: f64,
}

/// One case of the fixed evaluation set: a scenario on one of the evaluation worlds, with the
/// unseen obstacles that stand in the world it is driven in (none unless `scenario.unseen`).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalCase {
    /// Index into the evaluation worlds.
    pub map: usize,
    /// Start and goal.
    pub scenario: Scenario,
    /// Obstacles the map does not show.
    pub unseen: Vec<Obstacle>,
    /// The PRM route on the known map the case follows (the start left out, the goal last),
    /// or empty for a point-to-point case (`train.eval_route_share`).
    pub route: Vec<Point>,
}

/// The fixed evaluation set: scenarios spread over the evaluation worlds (the validation
/// worlds, or the training maps when none are configured), seeded by the config, drawn without
/// the training curriculum, with unseen obstacles drawn as training draws them.
///
/// With `train.eval_route_share` that share of the cases follows a PRM route on the known map,
/// its start and goal drawn as a route episode of training draws them; the choice and the
/// plans come from streams of their own, so without it the set is what it always was.
pub fn eval_scenarios(cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<Vec<EvalCase>> {
    let mut out = Vec::with_capacity(cfg.train.eval_scenarios);
    let n_maps = worlds.len();
    let (p2p, routed) = (cfg.scenario.uniform(), cfg.scenario.uniform().for_routes());
    let routes = route_training(cfg, cfg.train.eval_route_share);
    for (m, world) in worlds.iter().enumerate() {
        let n = cfg.train.eval_scenarios / n_maps + usize::from(m < cfg.train.eval_scenarios % n_maps);
        let mut rng = rng::stream(cfg.seed, "eval-scenarios", m as u64);
        // A stream of its own (drawn from only with `scenario.unseen` > 0), so the scenarios
        // are those of a config without unseen obstacles.
        let mut unseen_rng = rng::stream(cfg.seed, "eval-scenarios-unseen", m as u64);
        let mut route_rng = rng::stream(cfg.seed, "eval-scenarios-routes", m as u64);
        for _ in 0..n {
            let follows = routes.share > 0.0 && route_rng.random::<Real>() < routes.share;
            let s = if follows { &routed } else { &p2p }.sample(world, cfg.robot.radius, &mut rng)?;
            let route = match follows {
                true => routes.plan(world, cfg.robot.radius, &s.start.position(), &s.goal, &mut route_rng)?,
                false => None,
            };
            // Evaluation sets keep `scenario.unseen` throughout (no curriculum).
            let draw = cfg.scenario.unseen_draw(u64::MAX, &cfg.planner.reference);
            let unseen = unseen::draw_for_episode(
                world,
                cfg.robot.radius,
                &s.start.position(),
                &s.goal,
                &draw,
                &mut unseen_rng,
            )?;
            out.push(EvalCase { map: m, scenario: s, unseen, route: route.unwrap_or_default() });
        }
    }
    Ok(out)
}

/// What route episodes of `share` need from the experiment: the follower's rule of `[nav]` and
/// PRM's settings of `[planner]`, as `eval`'s PRM-DDPG plans and follows its routes.
pub fn route_training(cfg: &ExperimentConfig, share: Real) -> RouteTraining {
    RouteTraining { share, rule: cfg.nav.waypoint_rule(), planner: cfg.planner.clone() }
}

/// A navigation environment with the experiment's robot, lidar, episode and reward settings.
pub fn make_env(cfg: &ExperimentConfig, world: Arc<World>) -> Result<NavEnv> {
    NavEnv::new(
        world,
        DiffDrive::new(cfg.robot.clone()),
        Lidar::new(cfg.lidar.clone()),
        cfg.env.clone(),
        cfg.reward.clone(),
        rng::stream(cfg.lidar.noise_seed, "lidar-noise-eval", 0),
    )
}

/// Runs the agent deterministically (no noise) on `cases`.
pub fn evaluate(
    agent: &Learner,
    cfg: &ExperimentConfig,
    worlds: &[Arc<World>],
    cases: &[EvalCase],
    step: u64,
) -> Result<EvalPoint> {
    let mut all = Vec::with_capacity(cases.len());
    let mut perturbed = Vec::new();
    for (m, world) in worlds.iter().enumerate() {
        // The point-to-point cases on a map as it is run together; each case with unseen
        // obstacles has a world of its own, and those and the route cases run together at the end.
        let plain = |c: &&EvalCase| c.map == m && c.unseen.is_empty() && c.route.is_empty();
        let plain_scenarios: Vec<Scenario> = cases.iter().filter(plain).map(|c| c.scenario).collect();
        // The map's environment (and its grid), made only when a case drives the map as it is.
        let template = match cases.iter().any(|c| c.map == m && c.unseen.is_empty()) {
            true => Some(make_env(cfg, world.clone())?),
            false => None,
        };
        if let (Some(t), false) = (&template, plain_scenarios.is_empty()) {
            all.extend(rollout_scenarios(t, &plain_scenarios, cfg.env.max_steps, false, |obs, n| agent.act(obs, n))?);
        }
        for case in cases.iter().filter(|c| c.map == m && !plain(c)) {
            let mut env = match (&template, case.unseen.is_empty()) {
                (Some(t), true) => t.clone(),
                _ => make_env(cfg, Arc::new(unseen::driven_world(world, &case.unseen)?))?,
            };
            env.reset(case.scenario.start, case.scenario.goal);
            perturbed.push((env, Following::new(cfg.nav.waypoint_rule(), world.clone(), case.route.clone())));
        }
    }
    all.extend(rollout_following(perturbed, cfg.env.max_steps, false, |obs, n| agent.act(obs, n))?);
    let (success, collision, timeout) = outcome_rates(&all);
    let mean_reward = all.iter().map(|r| r.reward).sum::<f64>() / all.len().max(1) as f64;
    Ok(EvalPoint { step, success, collision, timeout, mean_reward })
}

/// Loads the experiment's training maps: files, folders and generated families of `[map]`.
pub fn load_train_worlds(cfg: &ExperimentConfig, config_path: &Path) -> Result<Vec<Arc<World>>> {
    load_worlds(cfg, &cfg.map.train, &cfg.map.generate, "map.train", config_path)
}

/// The worlds `best.bin` is picked on: `[map]`'s validation worlds, or `train` (the training
/// maps) when none are configured.
pub fn load_validation_worlds(
    cfg: &ExperimentConfig,
    config_path: &Path,
    train: &[Arc<World>],
) -> Result<Vec<Arc<World>>> {
    if !cfg.map.has_validation() {
        return Ok(train.to_vec());
    }
    load_worlds(cfg, &cfg.map.validation, &cfg.map.validation_generate, "map.validation", config_path)
}

/// The worlds of one list (files, folders of maps, built-in names; `key` names it in errors)
/// and its generated families, in that order.
fn load_worlds(
    cfg: &ExperimentConfig,
    list: &[String],
    families: &[GenerateSpec],
    key: &str,
    config_path: &Path,
) -> Result<Vec<Arc<World>>> {
    let mut worlds = load_map_list(list, key, config_path)?;
    let mut jobs = Vec::new();
    for spec in families {
        let kind = spec.world_kind().map_err(|e| Error::Usage(format!("{}: {key}: {e}", config_path.display())))?;
        let params = spec.params(cfg.robot.radius);
        jobs.extend(spec.seed_range().map(|seed| (kind, seed, params.clone(), spec.world_name(seed))));
    }
    worlds.extend(generate_all(&jobs)?);
    Ok(worlds)
}

/// The maps of `list`, a list of the config file `config_path` under `key`: files (relative
/// to the config file), folders of them (every map inside, by name) and built-in names. Fails
/// naming the key and the entry when one does not exist or a folder holds no map.
pub fn load_map_list(list: &[String], key: &str, config_path: &Path) -> Result<Vec<Arc<World>>> {
    let mut worlds = Vec::new();
    for entry in list {
        let p = resolve_relative(config_path, entry);
        if p.is_dir() {
            let files = maps_in_folder(&p)?;
            if files.is_empty() {
                return Err(Error::Usage(format!(
                    "{}: {key} names the folder {}, which holds no map (files ending in .{}): name a folder of maps",
                    config_path.display(),
                    p.display(),
                    MAP_EXTENSIONS.join(", .")
                )));
            }
            for f in files {
                worlds.push(Arc::new(load_map(&f)?.world));
            }
        } else if !p.exists() && crate::sim::maps::builtin_map(entry).is_none() {
            return Err(Error::Usage(format!(
                "{}: {key} names {}, which does not exist and is no built-in map (fe, se): fix the path (relative to \
                 the config file)",
                config_path.display(),
                p.display()
            )));
        } else {
            worlds.push(Arc::new(load_map(&p)?.world));
        }
    }
    Ok(worlds)
}

/// The worlds of `jobs` (kind, seed, parameters, name), in order, generated on every core:
/// each world depends on its own job alone, so the result is the same on any number of cores.
fn generate_all(jobs: &[(worldgen::WorldKind, u64, worldgen::GenParams, String)]) -> Result<Vec<Arc<World>>> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(jobs.len().max(1));
    // Thread t makes jobs t, t + threads, ...: the kinds differ in cost and come in blocks.
    let parts: Vec<Result<Vec<Arc<World>>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                scope.spawn(move || {
                    jobs.iter()
                        .skip(t)
                        .step_by(threads)
                        .map(|(kind, seed, params, name)| {
                            worldgen::generate(*kind, *seed, params, name).map(|g| Arc::new(g.map.world))
                        })
                        .collect()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(Error::internal("a world generator thread panicked"))))
            .collect()
    });
    let mut parts: Vec<std::vec::IntoIter<Arc<World>>> =
        parts.into_iter().map(|p| p.map(Vec::into_iter)).collect::<Result<_>>()?;
    let mut worlds = Vec::with_capacity(jobs.len());
    for k in 0..jobs.len() {
        match parts[k % threads].next() {
            Some(w) => worlds.push(w),
            None => return Err(Error::internal("a world generator returned too few worlds")),
        }
    }
    Ok(worlds)
}

/// The config as the TOML a run directory and a checkpoint store.
pub fn config_to_toml(cfg: &ExperimentConfig) -> Result<String> {
    toml::to_string(cfg).map_err(|e| Error::internal(format!("cannot serialise the config: {e}")))
}

/// Writes a policy file: the agent's parts, the config and the evaluation that chose it.
pub fn write_policy(agent: &Learner, cfg: &ExperimentConfig, eval: &EvalPoint, path: &Path) -> Result<()> {
    let mut bundle = Bundle::new();
    agent.save_parts(&mut bundle)?;
    bundle.insert("train.config", config_to_toml(cfg)?.into_bytes());
    let e = serde_json::to_vec(eval).map_err(|e| Error::internal(format!("cannot serialise the evaluation: {e}")))?;
    bundle.insert("policy.eval", e);
    bundle.write(path)
}

/// The config a checkpoint or policy file (read from `path`) was trained with, validated.
pub fn config_from_bundle(bundle: &Bundle, path: &Path) -> Result<ExperimentConfig> {
    let text = std::str::from_utf8(bundle.require("train.config", path)?)
        .map_err(|_| Error::checkpoint(path, "part train.config is not UTF-8 text"))?;
    // Written by this program, so a renamed key is no news to the user: no warning.
    let (cfg, _) = ExperimentConfig::parse(text, path).map_err(|e| {
        let reason = match e {
            Error::Parse { message, .. } => message,
            Error::Invalid { field, .. } => field.to_string(),
            other => other.to_string(),
        };
        Error::checkpoint(path, format!("part train.config does not parse: {reason}"))
    })?;
    cfg.validate().map_err(|e| Error::checkpoint(path, format!("part train.config: {e}")))?;
    Ok(cfg)
}

/// Loads the agent and its config from a policy or checkpoint file.
pub fn load_policy(path: &Path) -> Result<(Learner, ExperimentConfig)> {
    load_policy_at(path).map(|(agent, cfg, _)| (agent, cfg))
}

/// [`load_policy`], with the training step the policy was saved at when the file says (a
/// policy file's evaluation, a checkpoint's trainer state), so a user sees which policy ran.
pub fn load_policy_at(path: &Path) -> Result<(Learner, ExperimentConfig, Option<u64>)> {
    let bundle = Bundle::read(path)?;
    let step = match (bundle.get("policy.eval"), bundle.get("train.state")) {
        (Some(e), _) => crate::io::json_u64(e, "step"),
        (None, Some(s)) => crate::io::json_u64(s, "steps"),
        (None, None) => None,
    };
    let (agent, cfg) = load_from_bundle(&bundle, path)?;
    Ok((agent, cfg, step))
}

fn load_from_bundle(bundle: &Bundle, path: &Path) -> Result<(Learner, ExperimentConfig)> {
    let cfg = config_from_bundle(bundle, path)?;
    let agent = Learner::load_parts(cfg.obs_dim(), cfg.discrete_actions(), &cfg.agent, bundle, path)?;
    Ok((agent, cfg))
}

/// CRC-32 of each world's size and obstacles, as a cheap identity check for resume.
pub fn map_fingerprints(worlds: &[Arc<World>]) -> Vec<u32> {
    worlds
        .iter()
        .map(|w| {
            let text = format!("{} {} {:?}", w.width(), w.height(), w.obstacles());
            crc32(text.as_bytes())
        })
        .collect()
}

/// One policy file of [`load_policies`]: where it is and the training step it was saved at.
#[derive(Debug, Clone)]
pub struct LoadedPolicy {
    /// The file read (a directory resolved by [`resolve_policy`]).
    pub file: PathBuf,
    /// Its training step, when the file says.
    pub step: Option<u64>,
}

/// Most policies one ensemble drives: every member's actor and critics run at each step, and
/// each is loaded whole, so a list of thousands is a mistake, not a policy.
pub const MAX_ENSEMBLE_MEMBERS: usize = 32;

/// What [`load_policies`] read.
#[derive(Debug)]
pub struct LoadedPolicies {
    /// The policies, in the order given (an ensemble file's members in its order).
    pub learners: Vec<Learner>,
    /// The first policy's training config.
    pub cfg: ExperimentConfig,
    /// Each policy's file and step.
    pub files: Vec<LoadedPolicy>,
    /// The rule the first ensemble file names, if one was given.
    pub combine: Option<Combine>,
}

/// `ensemble.toml` ([`ENSEMBLE_FILE`]): policies that drive together as one, shipped as one
/// checkpoint directory.
///
/// ```toml
/// members = ["seed-1.bin", "seed-2.bin", "seed-3.bin"]  # relative to this file
/// combine = "critic"                                     # the default; or "mean"
/// ```
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleFile {
    /// The member policies: files, checkpoint or run directories, relative to the file.
    pub members: Vec<PathBuf>,
    /// How their actions become one.
    #[serde(default)]
    pub combine: Combine,
}

impl EnsembleFile {
    /// Reads `path` and resolves its members against the file's directory; an empty list is
    /// refused naming the field.
    pub fn read(path: &Path) -> Result<Self> {
        let text = crate::io::read_text_limited(path, crate::io::MAX_CONFIG_FILE_BYTES, "ensemble file")?;
        let mut file: EnsembleFile = toml::from_str(&text).map_err(|e| Error::parse(path, e.to_string()))?;
        if file.members.is_empty() {
            return Err(Error::Invalid {
                path: path.to_path_buf(),
                field: crate::error::FieldError::new(
                    "members",
                    "[]",
                    "must name at least one policy file (relative to this file)",
                ),
            });
        }
        // `join` keeps an absolute member as it is.
        let dir = path.parent().unwrap_or(Path::new(""));
        file.members = file.members.iter().map(|m| dir.join(m)).collect();
        Ok(file)
    }
}

/// The ensemble file of a checkpoint directory, when it has one.
fn ensemble_file_in(path: &Path) -> Option<PathBuf> {
    let file = path.join(ENSEMBLE_FILE);
    (path.is_dir() && file.is_file()).then_some(file)
}

/// Loads the policies `paths` name (run directories, checkpoint directories or policy files;
/// a directory with an [`ENSEMBLE_FILE`] stands for its members) to drive together as an
/// ensemble ([`crate::rl::Policy::ensemble`]), with the config of the first, and the rule the
/// ensemble file names (the first one's, when several are given). Every other policy must
/// observe and act the same way (the same task, robot, lidar and observation settings, and
/// algorithm), since one environment feeds them all; a policy that differs is refused naming
/// its file and the first section that differs.
pub fn load_policies(paths: &[PathBuf]) -> Result<LoadedPolicies> {
    // Each policy path with the ensemble file that named it, if one did.
    let mut files: Vec<(PathBuf, Option<PathBuf>)> = Vec::with_capacity(paths.len());
    let mut combine = None;
    for path in paths {
        match ensemble_file_in(path) {
            Some(list) => {
                let ensemble = EnsembleFile::read(&list)?;
                combine.get_or_insert(ensemble.combine);
                files.extend(ensemble.members.into_iter().map(|m| (m, Some(list.clone()))));
            }
            None => files.push((path.clone(), None)),
        }
    }
    if files.len() > MAX_ENSEMBLE_MEMBERS {
        return Err(Error::Usage(format!(
            "{} policies to drive as one: an ensemble holds at most {MAX_ENSEMBLE_MEMBERS} (each one's networks \
             run at every step); pass fewer --checkpoint or list fewer members",
            files.len()
        )));
    }
    let mut learners = Vec::with_capacity(files.len());
    let mut loaded: Vec<LoadedPolicy> = Vec::with_capacity(files.len());
    let mut first: Option<ExperimentConfig> = None;
    for (path, list) in &files {
        let file = resolve_policy(path).map_err(|e| match (list, e) {
            (Some(list), Error::Checkpoint { message, .. }) => Error::Usage(format!(
                "{}: members names {}: {message} (members are relative to the ensemble file)",
                list.display(),
                path.display()
            )),
            (_, e) => e,
        })?;
        let (learner, cfg, step) = load_policy_at(&file)?;
        if let (Some(f), Some(head)) = (&first, loaded.first())
            && let Some(section) = observation_difference(f, &cfg)
        {
            return Err(Error::Usage(format!(
                "policy {}: its {section} differs from the first policy's ({}): an ensemble's policies must \
                 observe and act alike (train them from one config with other seeds)",
                file.display(),
                head.file.display()
            )));
        }
        first.get_or_insert(cfg);
        learners.push(learner);
        loaded.push(LoadedPolicy { file, step });
    }
    let cfg = first.ok_or_else(|| Error::Usage("no policy to load: pass --checkpoint DIR".to_string()))?;
    Ok(LoadedPolicies { learners, cfg, files: loaded, combine })
}

/// The policy `learners` drive as: none, one learner, or an ensemble by `asked` (`--ensemble`),
/// else by the rule its ensemble file names (`listed`), else by [`Combine::default`]. A rule
/// asked for one policy is refused: it would combine nothing, so the user meant something else.
pub fn policy_of(learners: &[Learner], asked: Option<Combine>, listed: Option<Combine>) -> Result<Option<Policy<'_>>> {
    match (learners, asked) {
        ([], _) => Ok(None),
        ([_], Some(c)) => Err(Error::Usage(format!(
            "--ensemble {c}: combines several policies: repeat --checkpoint with each of them, or leave --ensemble out"
        ))),
        (many, c) => Policy::ensemble(many, c.or(listed).unwrap_or_default()).map(Some),
    }
}

/// The first section in which `b` observes or acts unlike `a`, if any.
fn observation_difference(a: &ExperimentConfig, b: &ExperimentConfig) -> Option<&'static str> {
    if a.task != b.task {
        Some("task")
    } else if a.robot != b.robot {
        Some("[robot] section")
    } else if a.lidar != b.lidar {
        Some("[lidar] section")
    } else if a.env != b.env {
        Some("[env] section")
    } else if a.agent.algorithm != b.agent.algorithm {
        Some("agent.algorithm")
    } else {
        None
    }
}

/// The policy file `path` names: the file itself, or the first of [`POLICY_FILES`] in the
/// directory.
pub fn resolve_policy(path: &Path) -> Result<PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if path.exists() && !path.is_dir() {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "is not a regular file or a directory (a device, a pipe?): pass a run directory of `train`, \
                      a checkpoint directory such as checkpoints/ddpg-fe, or a policy file"
                .into(),
        });
    }
    if !path.is_dir() {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "no such file or directory: pass a run directory of `train`, a checkpoint directory \
                      such as checkpoints/ddpg-fe, or a policy file"
                .into(),
        });
    }
    POLICY_FILES.iter().map(|f| path.join(f)).find(|p| p.is_file()).ok_or_else(|| Error::Checkpoint {
        path: path.to_path_buf(),
        message: match ensemble_file_in(path) {
            Some(_) => format!(
                "holds an ensemble ({ENSEMBLE_FILE}), several policies that drive together: `eval` and `export` \
                 take it; elsewhere pass one of the policy files it names"
            ),
            None => {
                format!("holds none of {}: pass a run directory of `train` or a policy file", POLICY_FILES.join(", "))
            }
        },
    })
}
