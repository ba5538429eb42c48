//! `prm-ddpg plot`: draw a training run's curves from its logs.

use std::path::PathBuf;

use clap::Args;

use crate::error::Result;

/// Arguments of `plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run directory of `train` (holding episodes.csv, eval.csv and train.csv).
    #[arg(long)]
    pub run: PathBuf,
    /// Picture to write, .png or .svg (default: training.png and training.svg in the run
    /// directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `plot`.
pub fn run(args: PlotArgs) -> Result<()> {
    let outs = match args.out {
        Some(p) => vec![p],
        None => vec![args.run.join("training.png"), args.run.join("training.svg")],
    };
    for out in outs {
        crate::plot::curves::draw_training(&args.run, &out)?;
        super::say!("wrote {}", out.display())?;
    }
    Ok(())
}
