//! The `prm-ddpg` binary: parse, run, report. All logic lives in the library.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = prm_ddpg::cli::Cli::parse();
    match prm_ddpg::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
