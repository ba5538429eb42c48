//! The command line: one file per subcommand, each a thin layer over the library.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::error::{Error, Result};
use crate::sim::geometry::{Point, parse_numbers, parse_point};
use crate::sim::robot::Pose;

/// Prints a line to standard output like `println!`, but returns an error instead of
/// panicking when the output cannot be written (a full device, a closed descriptor).
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}
pub(crate) use say;

pub mod eval;
pub mod export;
pub mod map;
pub mod plan;
pub mod plot;
pub mod sweep;
pub mod train;

/// Lets `prm-ddpg eval ... | head` (and the examples) end quietly, as other command-line
/// tools do, instead of panicking in `println!` when the reader closes the pipe: Rust ignores
/// SIGPIPE by default. Call it first thing in `main`.
#[cfg(unix)]
pub fn default_sigpipe() {
    const SIGPIPE: i32 = 13; // the same on Linux, macOS and the BSDs
    const SIG_DFL: usize = 0;
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    // SAFETY: restoring the default disposition of one signal before any thread starts.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

/// Nothing to do where there is no SIGPIPE.
#[cfg(not(unix))]
pub fn default_sigpipe() {}

/// prm-ddpg: train and evaluate hybrid PRM + DDPG navigation for a differential-drive robot.
#[derive(Debug, Parser)]
#[command(name = "prm-ddpg", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect and draw map files.
    #[command(subcommand)]
    Map(map::MapCommand),
    /// Train a DDPG or DQN-family agent (progress bar, logs, checkpoints; --resume continues
    /// exactly).
    Train(train::TrainArgs),
    /// Plan a path with a classical planner (prm, rrt, astar, reference, ga, aco) and optionally
    /// drive it.
    Plan(plan::PlanArgs),
    /// Evaluate a policy against PRM and RRT with pure pursuit on a map (the paper's Table I,
    /// random scenarios, unseen obstacles), with tables and figures.
    Eval(eval::EvalArgs),
    /// Draw a training run's curves (reward, evaluation success, critic loss, mean Q).
    Plot(plot::PlotArgs),
    /// Train a grid of settings times seeds (here, or emitted for Slurm / GNU parallel) and
    /// report over seeds (`sweep report DIR`).
    Sweep(sweep::SweepArgs),
    /// Write a trained actor (or a whole ensemble, rule included) as ONNX or safetensors, with
    /// a JSON card of its observation and action (for a robot).
    Export(export::ExportArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Map(cmd) => map::run(cmd),
        Command::Train(args) => train::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Export(args) => export::run(args),
    }
}

/// Parses `x,y` from the command line, naming the option on error.
pub fn point_arg(option: &str, text: &str) -> Result<Point> {
    parse_point(text).ok_or_else(|| {
        Error::Usage(format!("{option} {text:?}: expected two numbers x,y in metres, for example {option} 2.0,3.5"))
    })
}

/// `--start`/`--goal`: the point given, else the map's default, else an error saying to pass it.
pub fn query_arg(option: &str, text: Option<&str>, default: Option<Point>) -> Result<Point> {
    match (text, default) {
        (Some(t), _) => point_arg(option, t),
        (None, Some(p)) => Ok(p),
        (None, None) => {
            Err(Error::Usage(format!("the map gives no {}: pass {option} x,y", option.trim_start_matches('-'))))
        }
    }
}

/// Parses `x,y,theta` from the command line, naming the option on error.
pub fn pose_arg(option: &str, text: &str) -> Result<Pose> {
    match parse_numbers(text).as_deref() {
        Some([x, y, t]) => Ok(Pose::new(*x, *y, *t)),
        _ => Err(Error::Usage(format!(
            "{option} {text:?}: expected x,y,theta (metres, metres, radians), for example {option} 2,2,0.5"
        ))),
    }
}

/// Writes to standard output; a failed write is an error naming standard output, never a
/// panic. (A reader that closed the pipe ends the process by SIGPIPE, see
/// [`default_sigpipe`]; the commands write their files before printing, so that costs none.)
pub fn write_stdout(text: std::fmt::Arguments) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(text)
        .and_then(|_| out.flush())
        .map_err(|e| Error::io(std::path::Path::new("<standard output>"), "cannot write", e))
}

/// Loads an experiment file and prints its warnings (keys under an old name) to stderr.
pub fn load_config(path: &std::path::Path) -> Result<crate::config::ExperimentConfig> {
    let (cfg, warnings) = crate::config::ExperimentConfig::load_with_warnings(path)?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    Ok(cfg)
}

/// A map argument: a built-in name (`fe`, `se`) or a path to a TOML, ROS YAML or Gazebo SDF map.
pub fn map_arg(text: &str) -> PathBuf {
    PathBuf::from(text)
}
