//! `prm-ddpg export`: a trained actor as ONNX or safetensors, with its observation card.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use crate::error::Result;
use crate::export::{Format, export};

/// The formats on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// ONNX (opset 13): Gemm, Relu, Tanh; for ONNX Runtime, TensorRT, tract.
    Onnx,
    /// safetensors in PyTorch's nn.Sequential layout.
    Safetensors,
}

/// Arguments of `export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The policy: a run directory, a checkpoint directory (checkpoints/ddpg-fe) or a file.
    #[arg(long)]
    pub checkpoint: PathBuf,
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
    for f in export(&args.checkpoint, format, &args.out)? {
        super::say!("wrote {}", f.display())?;
    }
    Ok(())
}
