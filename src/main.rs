//! The `prm-ddpg` binary: parse, run, report. All logic lives in the library.

use clap::Parser;

fn main() -> std::process::ExitCode {
    prm_ddpg::cli::default_sigpipe();
    let cli = prm_ddpg::cli::Cli::parse();
    match prm_ddpg::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(prm_ddpg::Error::Interrupted { exit_code, message }) => {
            eprintln!("{message}");
            std::process::ExitCode::from(exit_code)
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Burn allocates and frees a few hundred small tensors per DDPG update (every op's output and,
/// for `f32`, an aligned copy of it); with mimalloc instead of glibc malloc an update took about
/// 15% less time on the 2-core machine (README, Speed). The library leaves the choice to binaries.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
