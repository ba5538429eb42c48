//! Writes the policy file (agent and config, without the replay buffer or trainer state) of a
//! training checkpoint, as `train` writes `best.bin`: how the end-of-run policy of a run is
//! shipped.
//!
//! `cargo run --release --example export_policy -- RUN_DIR/checkpoint.bin OUT.bin`
//! (the evaluation stored with it is `RUN_DIR/final_eval.json`).

use std::path::Path;

use prm_ddpg::experiment::{EvalPoint, load_policy, write_policy};
use prm_ddpg::run_dir::FINAL_EVAL_FILE;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [checkpoint, out] = args.as_slice() else {
        return Err("usage: export_policy RUN_DIR/checkpoint.bin OUT.bin".into());
    };
    let checkpoint = Path::new(checkpoint);
    let (agent, cfg) = load_policy(checkpoint)?;
    let eval_path = checkpoint.with_file_name(FINAL_EVAL_FILE);
    let text = std::fs::read_to_string(&eval_path).map_err(|e| format!("{}: {e}", eval_path.display()))?;
    let eval: EvalPoint = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", eval_path.display()))?;
    write_policy(&agent, &cfg, &eval, Path::new(out))?;
    println!("wrote {out}: the policy at step {} ({} updates)", eval.step, agent.updates());
    Ok(())
}
