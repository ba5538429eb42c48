//! `train` and the disk: an output directory that does not exist is created (with its
//! parents); one that cannot be created, is read-only or is full fails with a message naming
//! the path, and the checkpoint already there stays intact and loadable.
//!
//! Read-only by `chmod` only blocks an unprivileged user: as root (CI containers) that case
//! is skipped with a note. The full and read-only filesystem cases mount a 4 MiB tmpfs in a
//! private mount namespace (`unshare --user --map-root-user --mount`), where root cannot
//! write either; where namespaces or tmpfs mounts are not permitted they are skipped with a
//! note.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use common::{fails_with, succeeds, write};
use prm_ddpg::io::Bundle;

/// 80 steps, a checkpoint every 40, no periodic evaluation (so the first write of a resumed
/// run that needs room is the next checkpoint).
const TINY: &str = "[agent]\nbatch_size = 16\nbuffer_capacity = 1000\nwarmup_steps = 16\n\
[train]\nn_envs = 2\nmax_steps = 80\nlearning_starts = 16\ncheckpoint_interval = 40\neval_interval = 0\neval_scenarios = 2\n";

fn configs(dir: &Path) -> (String, String) {
    let short = write(dir, "tiny.toml", TINY);
    let long = write(dir, "longer.toml", &TINY.replace("max_steps = 80", "max_steps = 400"));
    (short, long)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_missing_output_directory_is_created_and_a_bad_one_named() {
    let dir = tempfile::tempdir().unwrap();
    let (cfg, _) = configs(dir.path());
    let nested = dir.path().join("a").join("b").join("run");
    succeeds(&["train", "--config", &cfg, "--out", s(&nested), "--quiet"]);
    Bundle::read(&nested.join("checkpoint.bin")).unwrap();
    // A file where the directory should be, or above it.
    let file = write(dir.path(), "file", "x");
    fails_with(&["train", "--config", &cfg, "--out", &file, "--quiet"], &["file", "cannot create run directory"]);
    let below = Path::new(&file).join("run");
    fails_with(
        &["train", "--config", &cfg, "--out", s(&below), "--quiet"],
        &[s(&below), "cannot create run directory"],
    );
    // --resume never creates anything.
    let nowhere = dir.path().join("nowhere");
    fails_with(&["train", "--config", &cfg, "--resume", s(&nowhere), "--quiet"], &["nowhere", "no checkpoint.bin"]);
    assert!(!nowhere.exists());
}

#[cfg(unix)]
#[test]
fn a_read_only_run_directory_fails_and_keeps_the_checkpoint() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let (cfg, longer) = configs(dir.path());
    let run = dir.path().join("run");
    succeeds(&["train", "--config", &cfg, "--out", s(&run), "--quiet"]);
    let before = std::fs::read(run.join("checkpoint.bin")).unwrap();
    let set = |mode| std::fs::set_permissions(&run, std::fs::Permissions::from_mode(mode)).unwrap();
    set(0o555);
    if std::fs::write(run.join("probe"), b"").is_ok() {
        set(0o755);
        eprintln!("note: skipping the chmod case: this user (root?) can write into a 0o555 directory");
        return;
    }
    fails_with(&["train", "--config", &longer, "--resume", s(&run), "--quiet"], &[s(&run), "Permission denied"]);
    // A fresh run below it cannot create its directory.
    let below = run.join("sub");
    fails_with(&["train", "--config", &cfg, "--out", s(&below), "--quiet"], &["sub", "cannot create run directory"]);
    set(0o755);
    assert_eq!(std::fs::read(run.join("checkpoint.bin")).unwrap(), before);
}

/// The shell script run inside the private mount namespace. Exit 77: mounting is not
/// permitted here. Copies what the test checks out of the tmpfs, which vanishes with it.
const SCRIPT: &str = r#"
set -u
M="$1"; BIN="$2"; CFG="$3"; LONGER="$4"; OUT="$5"
mount -t tmpfs -o size=4m tmpfs "$M" 2>/dev/null || exit 77
"$BIN" train --config "$CFG" --out "$M/run" --quiet > /dev/null 2> "$OUT/first.err" || exit 78
cp "$M/run/checkpoint.bin" "$OUT/before.bin"
# Full: keep 64 KiB free, room for the logs but not for a checkpoint.
head -c 65536 /dev/zero > "$M/pad"
cat /dev/zero > "$M/fill" 2> /dev/null
rm "$M/pad"
"$BIN" train --config "$LONGER" --resume "$M/run" --quiet > /dev/null 2> "$OUT/full.err"
echo $? > "$OUT/full.rc"
cp "$M/run/checkpoint.bin" "$OUT/after-full.bin"
ls -a "$M/run" > "$OUT/full.ls"
# Read-only: even root cannot write.
rm "$M/fill"
mount -o remount,ro tmpfs "$M" || exit 79
"$BIN" train --config "$LONGER" --resume "$M/run" --quiet > /dev/null 2> "$OUT/ro.err"
echo $? > "$OUT/ro.rc"
cp "$M/run/checkpoint.bin" "$OUT/after-ro.bin"
"#;

#[cfg(target_os = "linux")]
#[test]
fn a_full_or_read_only_filesystem_fails_and_keeps_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let (cfg, longer) = configs(dir.path());
    let (mnt, out) = (dir.path().join("mnt"), dir.path().join("out"));
    std::fs::create_dir_all(&mnt).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    let status = Command::new("unshare")
        .args(["--user", "--map-root-user", "--mount", "sh", "-c", SCRIPT, "sh"])
        .args([s(&mnt), env!("CARGO_BIN_EXE_prm-ddpg"), &cfg, &longer, s(&out)])
        .status();
    let code = match status {
        Ok(st) => st.code(),
        Err(e) => {
            eprintln!("note: skipping the full and read-only filesystem cases: cannot run unshare: {e}");
            return;
        }
    };
    let read = |name: &str| std::fs::read_to_string(out.join(name)).unwrap_or_default();
    match code {
        Some(0) => {}
        Some(1 | 77) if !out.join("first.err").exists() => {
            eprintln!("note: skipping the full and read-only filesystem cases: no private tmpfs mount here");
            return;
        }
        other => panic!("the script failed ({other:?}): {}", read("first.err")),
    }
    let before = std::fs::read(out.join("before.bin")).unwrap();
    let run = mnt.join("run");
    for (case, needle) in [("full", "No space left on device"), ("ro", "Read-only file system")] {
        let err = read(&format!("{case}.err"));
        eprintln!("{case}: {}", err.trim());
        assert_ne!(read(&format!("{case}.rc")).trim(), "0", "{case}: train succeeded: {err}");
        assert!(!err.contains("panicked"), "{case}: {err}");
        assert!(err.contains(needle) && err.contains(s(&run)), "{case}: {err}");
        let after: PathBuf = out.join(format!("after-{case}.bin"));
        assert_eq!(std::fs::read(&after).unwrap(), before, "{case}: the checkpoint changed");
        Bundle::read(&after).unwrap();
        prm_ddpg::experiment::load_policy(&after).unwrap();
    }
    // The failed checkpoint write says so and removed its partial temporary file.
    let full = read("full.err");
    assert!(full.contains("checkpoint.bin: cannot write (any previous version is unchanged)"), "{full}");
    assert!(!read("full.ls").contains(".tmp-"), "{}", read("full.ls"));
}
