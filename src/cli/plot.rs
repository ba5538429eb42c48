//! `prm-ddpg plot`: draw a training run's curves from its logs, or compare groups of runs
//! (seeds of several algorithms or settings) by their validation success.

use std::path::PathBuf;

use clap::Args;

use crate::error::{Error, Result};

/// Arguments of `plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run directory of `train` (holding episodes.csv, eval.csv and train.csv).
    #[arg(long, required_unless_present = "compare", conflicts_with = "compare")]
    pub run: Option<PathBuf>,
    /// A group of runs to compare, LABEL=DIR,DIR,... (repeatable): the mean validation success
    /// of each group's runs against steps, with its lowest and highest run. Needs --out.
    #[arg(long, requires = "out")]
    pub compare: Vec<String>,
    /// Picture to write, .png or .svg (default: training.png and training.svg in the run
    /// directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Parses `LABEL=DIR,DIR,...`.
fn group(text: &str) -> Result<(String, Vec<PathBuf>)> {
    let usage = || {
        Error::Usage(format!(
            "--compare {text:?}: write LABEL=DIR,DIR,..., for example --compare DQN=runs/dqn/seed-1,runs/dqn/seed-2"
        ))
    };
    let (label, dirs) = text.split_once('=').ok_or_else(usage)?;
    let dirs: Vec<PathBuf> = dirs.split(',').filter(|d| !d.trim().is_empty()).map(PathBuf::from).collect();
    if label.trim().is_empty() || dirs.is_empty() {
        return Err(usage());
    }
    Ok((label.trim().to_string(), dirs))
}

/// Runs `plot`.
pub fn run(args: PlotArgs) -> Result<()> {
    if !args.compare.is_empty() {
        let groups = args.compare.iter().map(|g| group(g)).collect::<Result<Vec<_>>>()?;
        let out = args.out.ok_or_else(|| Error::Usage("--compare needs --out FILE".into()))?;
        for (label, dirs) in &groups {
            if crate::plot::curves::spread_series(label, dirs, crate::plot::Rgb::PALETTE[0])?.is_empty() {
                return Err(Error::Usage(format!(
                    "--compare {label}=...: its runs share no evaluation step (their eval.csv files hold no common \
                     rows): compare runs with train.eval_interval > 0 that evaluated at least once"
                )));
            }
        }
        let chart = crate::plot::curves::comparison_chart(&groups)?;
        crate::plot::render_charts(&[chart], 1, &out)?;
        return super::say!("wrote {}", out.display());
    }
    let Some(run) = args.run else {
        return Err(Error::Usage("pass --run DIR (or --compare LABEL=DIR,...)".into()));
    };
    let outs = match args.out {
        Some(p) => vec![p],
        None => vec![run.join("training.png"), run.join("training.svg")],
    };
    for out in outs {
        crate::plot::curves::draw_training(&run, &out)?;
        super::say!("wrote {}", out.display())?;
    }
    Ok(())
}
