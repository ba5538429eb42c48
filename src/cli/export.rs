//! `prm-ddpg export`: a trained policy (one actor, or an ensemble with its rule) as ONNX or
//! safetensors, with its observation card.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use crate::error::Result;
use crate::export::{Format, export};
use crate::rl::Combine;

/// The formats on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// ONNX (opset 13), for ONNX Runtime, TensorRT, tract: Gemm, Relu, Tanh (an ensemble also
    /// Mean, Min, Add, Concat, ArgMax, Equal, Where).
    Onnx,
    /// safetensors in PyTorch's nn.Sequential layout.
    Safetensors,
}

/// Arguments of `export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The policy: a run directory, a checkpoint directory (checkpoints/ddpg-fe) or a file.
    /// Repeat it, or name a directory with an ensemble.toml (checkpoints/generalist-ensemble),
    /// to export several policies driving as one: the ONNX graph then runs them all and picks
    /// the action by the ensemble's rule, as `eval` does.
    #[arg(long, required = true)]
    pub checkpoint: Vec<PathBuf>,
    /// How an ensemble's actions become one: `mean`, or `critic` (the proposal the members'
    /// critics value most). Default: the rule the ensemble.toml names, else `critic`.
    #[arg(long, value_name = "RULE")]
    pub ensemble: Option<Combine>,
    /// The format written.
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// The model file; the observation card goes beside it with the ending .json.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `export`.
pub fn run(args: ExportArgs) -> Result<()> {
    let format = match args.format {
        FormatArg::Onnx => Format::Onnx,
        FormatArg::Safetensors => Format::Safetensors,
    };
    for f in export(&args.checkpoint, args.ensemble, format, &args.out)? {
        super::say!("wrote {}", f.display())?;
    }
    Ok(())
}
