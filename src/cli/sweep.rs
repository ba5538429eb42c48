//! `prm-ddpg sweep`: a grid of settings times seeds as ordinary `train` runs, here or on a
//! cluster, and `sweep report` over them.

use std::path::PathBuf;

use clap::{Args, Subcommand, ValueEnum};

use crate::error::{Error, Result};
use crate::sweep::{self, Axis, RunEnd};

/// Arguments of `sweep`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    /// `report DIR`, or nothing to run a sweep.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The sweep to run.
    #[command(flatten)]
    pub run: SweepRunArgs,
}

/// What `sweep` does besides running.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Measure every finished run of a sweep directory and write report.md, report.csv,
    /// report.json and curves.png there.
    Report(ReportArgs),
}

/// Arguments of `sweep report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The sweep directory.
    pub dir: PathBuf,
    /// Seed of the validation scenarios every run's best.bin drives (the same for all runs).
    #[arg(long, default_value_t = 0)]
    pub scenario_seed: u64,
}

/// What `--emit` writes instead of running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Emit {
    /// runs.txt and a Slurm job-array script, sweep.sbatch.
    Slurm,
    /// runs.txt only (for GNU parallel: `parallel -j 4 < DIR/runs.txt`).
    List,
}

/// Arguments of a sweep run.
#[derive(Debug, Args)]
pub struct SweepRunArgs {
    /// The base experiment file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// One axis of the grid (repeatable): KEY=V1,V2,... (TOML values; commas inside [..]
    /// belong to the value).
    #[arg(long = "set", value_name = "KEY=V1,V2")]
    pub set: Vec<String>,
    /// Seeds of every setting: a range (1-5), a list (1,2,7) or both.
    #[arg(long, default_value = "1-3")]
    pub seeds: String,
    /// The sweep directory: DIR/<setting>/seed-<n> per run.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Runs at a time (default: the number of cores; with --emit slurm, the array's %N).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write the run list (and a Slurm script) instead of running.
    #[arg(long, value_enum)]
    pub emit: Option<Emit>,
}

/// Runs `sweep`.
pub fn run(args: SweepArgs) -> Result<()> {
    match args.command {
        Some(SweepCommand::Report(r)) => report(&r.dir, r.scenario_seed),
        None => run_sweep(args.run),
    }
}

fn report(dir: &std::path::Path, seed: u64) -> Result<()> {
    let (report, written) = sweep::report::write(dir, seed)?;
    super::write_stdout(format_args!("{}", report.markdown()))?;
    for f in written {
        super::say!("wrote {}", f.display())?;
    }
    Ok(())
}

fn run_sweep(args: SweepRunArgs) -> Result<()> {
    let (Some(config), Some(out)) = (&args.config, &args.out) else {
        return Err(Error::Usage("sweep needs --config BASE.toml and --out DIR (or: sweep report DIR)".to_string()));
    };
    let grid: Vec<Axis> = args.set.iter().map(|s| s.parse()).collect::<Result<_>>()?;
    let seeds = sweep::parse_seeds(&args.seeds)?;
    let jobs = match args.jobs {
        Some(0) => return Err(Error::Usage("--jobs 0: pass at least 1".to_string())),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let manifest = sweep::prepare(config, &grid, &seeds, out)?;
    let program = std::env::current_exe()
        .map_err(|e| Error::io(std::path::Path::new("prm-ddpg"), "cannot find the program", e))?;
    if let Some(emit) = args.emit {
        let (written, n) = sweep::emit(&manifest, out, &program.display().to_string(), jobs)?;
        let mut files = written.iter().map(|p| p.display().to_string());
        let runs = files.next().unwrap_or_default();
        match (emit, n) {
            (_, 0) => super::say!("every run of {} has finished; nothing to list", out.display())?,
            (Emit::Slurm, _) => {
                super::say!("{n} runs in {runs}; submit with: sbatch {}", files.next().unwrap_or_default())?
            }
            (Emit::List, _) => super::say!("{n} runs in {runs}; run with: parallel -j {jobs} < {runs}")?,
        }
        return Ok(());
    }
    let runs = sweep::selected(&manifest)?;
    super::say!("sweep of {} runs into {} ({jobs} at a time)", runs.len(), out.display())?;
    let say = |n: usize, total: usize, end: &RunEnd| {
        let what = match (end.skipped, end.code) {
            (true, _) => "finished before, skipped".to_string(),
            (false, Some(0)) => "finished".to_string(),
            (false, code) => format!(
                "failed ({}), see {}",
                code.map_or("killed by a signal".to_string(), |c| format!("exit {c}")),
                end.run.dir(out).join(sweep::LOG_FILE).display()
            ),
        };
        // Progress lines only: a closed output must not stop the runs.
        let _ = super::say!("[{n}/{total}] {}/seed-{}: {what}", end.run.setting, end.run.seed);
    };
    let ends = sweep::run_local(&manifest, out, &program, jobs, &say)?;
    let failed = ends.iter().filter(|e| !e.skipped && e.code != Some(0)).count();
    for file in sweep::write_ensembles(&manifest, out)? {
        super::say!("wrote {} (the setting's seeds as one policy for eval --checkpoint)", file.display())?;
    }
    report(out, 0)?;
    if failed > 0 {
        return Err(Error::Usage(format!(
            "{failed} of {} runs did not finish: read their train.log, fix, and run the same sweep again (finished runs are kept)",
            ends.len()
        )));
    }
    Ok(())
}
