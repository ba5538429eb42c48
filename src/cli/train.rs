//! `prm-ddpg train`: train a DDPG agent as an experiment file says.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Args;

use crate::error::{Error, Result};
use crate::run_dir::{CHECKPOINT_FILE, CONFIG_FILE};
use crate::train::{RunOptions, StopReason, train};

/// Arguments of `train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Experiment file (TOML). Default: the run's own `config.toml` with --resume, else
    /// configs/ddpg.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run directory (default: runs/NAME-seedSEED, NAME the config file name without extension).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Master seed, overriding the file's `seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue the run in this directory from its checkpoint (the config must match; only
    /// the stopping criteria may change).
    #[arg(long, conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// No progress bar; print only the final summary.
    #[arg(long)]
    pub quiet: bool,
    /// Override one key of the experiment file (repeatable): `--set agent.actor_lr=3e-4
    /// --set agent.actor_hidden=[64,64]`. Values are TOML; checked like the file.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Also write the run's final metrics (steps, time, final and best evaluation) to this
    /// JSON file when it finishes, for an external tuner to read.
    #[arg(long, value_name = "FILE")]
    pub result_json: Option<PathBuf>,
}

/// The signals that stop `train` cleanly, and which one came.
struct StopSignals {
    /// Set by the first SIGINT, SIGTERM or SIGHUP; the loop checks it every step.
    stop: Arc<AtomicBool>,
    /// One flag per signal, in the order of [`STOP_SIGNALS`].
    which: Vec<Arc<AtomicBool>>,
}

/// Signals that stop training cleanly, with the exit status each ends the process with
/// (128 + the signal's number, as shells report it).
#[cfg(unix)]
const STOP_SIGNALS: [(i32, u8); 3] =
    [(signal_hook::consts::SIGINT, 130), (signal_hook::consts::SIGTERM, 143), (signal_hook::consts::SIGHUP, 129)];

impl StopSignals {
    /// Registers the handlers: the first signal sets the flags (the loop finishes its step and
    /// writes a checkpoint); a second one, while the first is being honoured, ends the process
    /// at once with that signal's status.
    #[cfg(unix)]
    fn install() -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let mut which = Vec::new();
        for (signal, code) in STOP_SIGNALS {
            let flag = Arc::new(AtomicBool::new(false));
            let registered = signal_hook::flag::register_conditional_shutdown(signal, i32::from(code), stop.clone())
                .and_then(|_| signal_hook::flag::register(signal, stop.clone()))
                .and_then(|_| signal_hook::flag::register(signal, flag.clone()));
            registered.map_err(|e| Error::internal(format!("cannot install the handler of signal {signal}: {e}")))?;
            which.push(flag);
        }
        Ok(Self { stop, which })
    }

    /// Where there are no such signals: a flag nothing sets.
    #[cfg(not(unix))]
    fn install() -> Result<Self> {
        Ok(Self { stop: Arc::new(AtomicBool::new(false)), which: Vec::new() })
    }

    /// The exit status for the signal that came (130, as for SIGINT, if none is recorded).
    fn exit_code(&self) -> u8 {
        #[cfg(unix)]
        for (flag, (_, code)) in self.which.iter().zip(STOP_SIGNALS) {
            if flag.load(Ordering::Relaxed) {
                return code;
            }
        }
        130
    }
}

/// The experiment file of a fresh run when `--config` is not given.
const DEFAULT_CONFIG: &str = "configs/ddpg.toml";

/// Runs `train`.
pub fn run(args: TrainArgs) -> Result<()> {
    // A run directory holds everything a resume needs: its own config is the default.
    let config_path = match (&args.config, &args.resume) {
        (Some(path), _) => path.clone(),
        (None, Some(dir)) => dir.join(CONFIG_FILE),
        (None, None) => PathBuf::from(DEFAULT_CONFIG),
    };
    let cfg = super::load_config(&config_path)?;
    let overrides: Vec<crate::config::Override> = args.set.iter().map(|s| s.parse()).collect::<Result<_>>()?;
    let mut cfg = crate::config::apply_overrides(&cfg, &overrides, &config_path)?;
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    let (out, resume) = match (&args.resume, &args.out) {
        (Some(dir), _) => {
            if !dir.join(CHECKPOINT_FILE).exists() {
                let hint = if dir.join(CONFIG_FILE).exists() {
                    format!("the run stopped before its first checkpoint: start it again with --out {}", dir.display())
                } else {
                    "pass the run directory of an earlier `train`".to_string()
                };
                return Err(Error::Usage(format!("--resume {}: no {} there; {hint}", dir.display(), CHECKPOINT_FILE)));
            }
            (dir.clone(), true)
        }
        (None, Some(dir)) => (dir.clone(), false),
        (None, None) => {
            let stem =
                config_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
            (PathBuf::from("runs").join(format!("{stem}-seed{}", cfg.seed)), false)
        }
    };
    if !args.quiet {
        super::say!(
            "{} {} (config {})",
            if resume { "resuming" } else { "training into" },
            out.display(),
            config_path.display()
        )?;
    }
    let signals = StopSignals::install()?;
    let opts = RunOptions { out: out.clone(), resume, quiet: args.quiet, stop: Some(signals.stop.clone()) };
    let picked_by = match cfg.train.pick.enabled() {
        true => format!(" on [train.pick] ({})", cfg.train.pick.method.name()),
        false => " on the validation set".to_string(),
    };
    let s = train(cfg, &config_path, &opts)?;
    for r in &s.repairs {
        eprintln!("note: {r}");
    }
    if s.reason == StopReason::Interrupted {
        return Err(Error::Interrupted {
            exit_code: signals.exit_code(),
            message: format!(
                "interrupted at step {} ({} episodes): checkpoint written to {}; continue with\n  prm-ddpg train --resume {}",
                s.steps,
                s.episodes,
                out.join(CHECKPOINT_FILE).display(),
                out.display()
            ),
        });
    }
    if let Some(path) = &args.result_json {
        crate::train::write_result_json(&s, &out, path)?;
    }
    let eval = s
        .last_eval
        .map(|e| {
            format!(
                ", eval success {:.1}% collision {:.1}% timeout {:.1}%",
                100.0 * e.success,
                100.0 * e.collision,
                100.0 * e.timeout
            )
        })
        .unwrap_or_default();
    super::say!(
        "stopped ({:?}) after {} steps, {} episodes, {} updates in {:.0} s ({:.0} steps/s){eval}; checkpoint {}",
        s.reason,
        s.steps,
        s.episodes,
        s.updates,
        s.seconds,
        s.steps as f64 / s.seconds.max(1e-9),
        out.join(CHECKPOINT_FILE).display()
    )?;
    if let Some(b) = s.best_eval {
        super::say!(
            "best.bin: the policy of step {} ({:.1}% success, {:.1}% collision{picked_by})",
            b.step,
            100.0 * b.success,
            100.0 * b.collision
        )?;
    }
    Ok(())
}
