//! Helpers shared by the integration tests: run the real binary and read what it said, write
//! experiments, compare checkpoints.
#![allow(dead_code)] // each test crate uses its own subset

use std::io::Read;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A bound that only a hang would exceed (termination, not speed).
pub const TERMINATES_WITHIN: Duration = Duration::from_secs(60);

/// Runs `prm-ddpg` with `args` under a real deadline: a run still going after
/// [`TERMINATES_WITHIN`] is killed and the test fails, instead of blocking forever.
pub fn run(args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_prm-ddpg"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary runs");
    // Read both pipes while waiting, so a child that prints a lot cannot block on a full pipe.
    let drain = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = pipe.read_to_end(&mut bytes);
            bytes
        })
    };
    let out = drain(Box::new(child.stdout.take().expect("piped stdout")));
    let err = drain(Box::new(child.stderr.take().expect("piped stderr")));
    let t = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for the binary") {
            break status;
        }
        if t.elapsed() > TERMINATES_WITHIN {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?} still running after {TERMINATES_WITHIN:?}: killed (a hang)");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Output { status, stdout: out.join().expect("stdout reader"), stderr: err.join().expect("stderr reader") }
}

/// Runs `f` under a real deadline: a watchdog thread ends the whole test process with a message
/// if `f` has not returned within `limit`, so a hang fails instead of blocking forever (a
/// hanging call cannot be interrupted from outside, so the process goes).
pub fn with_deadline<T>(what: &str, limit: Duration, f: impl FnOnce() -> T) -> T {
    let (done, finished) = std::sync::mpsc::channel::<()>();
    let label = what.to_string();
    let watchdog = std::thread::spawn(move || {
        if let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = finished.recv_timeout(limit) {
            eprintln!("{label}: still running after {limit:?}, a hang; ending the test process");
            std::process::exit(101);
        }
    });
    let out = f();
    let _ = done.send(());
    let _ = watchdog.join();
    out
}

/// Standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs, expects success, returns standard output.
pub fn succeeds(args: &[&str]) -> String {
    let o = run(args);
    assert!(o.status.success(), "{args:?} failed: {}", stderr(&o));
    stdout(&o)
}

/// Runs and expects failure with every one of `needles` in stderr and no panic.
pub fn fails_with(args: &[&str], needles: &[&str]) {
    let o = run(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} should fail; stderr: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks {n:?}: {err}");
    }
}

/// Writes an experiment file `body` as `dir/exp.toml`, beside the empty 10 m x 10 m map
/// `open.toml` that the small training experiments of the tests name; returns its path.
pub fn experiment(dir: &Path, body: &str) -> std::path::PathBuf {
    std::fs::write(dir.join("open.toml"), "name = \"open\"\nwidth = 10.0\nheight = 10.0\n").unwrap();
    let path = dir.join("exp.toml");
    std::fs::write(&path, body).unwrap();
    path
}

/// The shared small experiment (`tests/data/small-experiment.toml`) with some keys changed:
/// each override is `section.key = value` (or `key = value` at the top). Panics on a key the
/// file does not have, so a test cannot silently run with the base value.
pub fn small_experiment(overrides: &[&str]) -> String {
    let mut lines: Vec<String> = include_str!("../data/small-experiment.toml").lines().map(String::from).collect();
    for o in overrides {
        let (key, value) = o.split_once('=').map(|(k, v)| (k.trim(), v.trim())).expect("override is key = value");
        let (section, leaf) = key.rsplit_once('.').unwrap_or(("", key));
        let mut current = String::new();
        let mut found = false;
        for line in lines.iter_mut() {
            if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                current = s.to_string();
            } else if current == section && line.split('=').next().is_some_and(|k| k.trim() == leaf) {
                *line = format!("{leaf} = {value}");
                found = true;
            }
        }
        assert!(found, "the small experiment has no key {key}");
    }
    lines.join("\n") + "\n"
}

/// Writes `text` to `dir/name` and returns the path as a string.
pub fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

/// Every part of the checkpoint in `dir` but the config copy (whose stopping keys differ
/// between a straight run and a resumed one), sorted by name.
pub fn parts(dir: &Path) -> Vec<(String, Vec<u8>)> {
    bundle_parts(&dir.join("checkpoint.bin"))
}

/// Every part of the checkpoint or policy `file` but the config copy, sorted by name.
pub fn bundle_parts(file: &Path) -> Vec<(String, Vec<u8>)> {
    let b = prm_ddpg::io::Bundle::read(file).unwrap();
    let mut names: Vec<String> = b.names().into_iter().map(String::from).filter(|n| n != "train.config").collect();
    names.sort();
    names.into_iter().map(|n| (n.clone(), b.get(&n).unwrap().to_vec())).collect()
}

/// The checkpoint parts of the straight run in `a`, after asserting that the resumed run in
/// `b` holds the same parts, byte for byte.
pub fn assert_same_parts(a: &Path, b: &Path) -> Vec<(String, Vec<u8>)> {
    let (pa, pb) = (parts(a), parts(b));
    assert_eq!(pa.iter().map(|p| &p.0).collect::<Vec<_>>(), pb.iter().map(|p| &p.0).collect::<Vec<_>>());
    for ((name, x), (_, y)) in pa.iter().zip(&pb) {
        assert!(x == y, "part {name} differs between the straight run and the resumed one");
    }
    pa
}
