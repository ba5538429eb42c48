//! `prm-ddpg train`: train a DDPG agent as an experiment file says.

use std::path::PathBuf;

use clap::Args;

use crate::error::{Error, Result};
use crate::run_dir::{CHECKPOINT_FILE, CONFIG_FILE};
use crate::train::{RunOptions, train};

/// Arguments of `train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Experiment file (TOML).
    #[arg(long, default_value = "configs/ddpg.toml")]
    pub config: PathBuf,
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
}

/// Runs `train`.
pub fn run(args: TrainArgs) -> Result<()> {
    let mut cfg = super::load_config(&args.config)?;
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
                args.config.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
            (PathBuf::from("runs").join(format!("{stem}-seed{}", cfg.seed)), false)
        }
    };
    if !args.quiet {
        super::say!(
            "{} {} (config {})",
            if resume { "resuming" } else { "training into" },
            out.display(),
            args.config.display()
        )?;
    }
    let s = train(cfg, &args.config, &RunOptions { out: out.clone(), resume, quiet: args.quiet })?;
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
    Ok(())
}
