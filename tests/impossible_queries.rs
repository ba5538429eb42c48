//! Impossible queries through the real binary: start or goal inside an obstacle or outside the
//! map, a map with no free space, scenarios that cannot be drawn. Each command answers
//! promptly with a message naming the problem and a non-zero exit, never a panic or a hang.
//! (Walled-in goals for `plan` are in `planning_cli.rs`.)

use std::time::{Duration, Instant};

mod common;

use common::{fails_with, succeeds, write};

/// A map that one rectangle covers completely.
const FULL: &str = "width = 4\nheight = 3\n[[obstacles]]\nrect = { min = [-1, -1], max = [5, 4] }\n";
/// Promptly: well within a second here; the bound only catches loops.
const PROMPT: Duration = Duration::from_secs(10);

#[test]
fn map_info_on_maps_without_free_space() {
    let dir = tempfile::tempdir().unwrap();
    let full = write(dir.path(), "full.toml", FULL);
    let out = succeeds(&["map", "info", &full]);
    assert!(out.contains("free area 0.00 m^2 of 12.00 m^2"), "{out}");
    let with_start = write(dir.path(), "full-start.toml", &format!("start = [1.0, 1.0]\n{FULL}"));
    fails_with(&["map", "info", &with_start], &["full-start.toml", "start = [1, 1]", "inside obstacles[0]"]);
    // Narrower than the robot: no obstacle, and still no room.
    let thin = write(dir.path(), "thin.toml", "width = 5\nheight = 0.3\nstart = [1.0, 0.15]\n");
    fails_with(&["map", "info", &thin], &["start (1, 0.15)", "less than the robot radius"]);
}

#[test]
fn plan_refuses_impossible_queries() {
    let dir = tempfile::tempdir().unwrap();
    let full = write(dir.path(), "full.toml", FULL);
    for planner in ["prm", "rrt", "astar", "reference"] {
        let t = Instant::now();
        fails_with(
            &["plan", "--map", &full, "--planner", planner, "--start", "1,1", "--goal", "2,2"],
            &["--start", "inside obstacles[0]"],
        );
        fails_with(&["plan", "--map", "fe", "--planner", planner, "--start=-1,2"], &["--start", "outside the map"]);
        fails_with(&["plan", "--map", "fe", "--planner", planner, "--goal", "4,4"], &["--goal", "inside obstacles[0]"]);
        fails_with(&["plan", "--map", "fe", "--planner", planner, "--start", "nan,2"], &["--start", "x,y"]);
        fails_with(&["plan", "--map", "fe", "--planner", planner, "--goal", "inf,2"], &["--goal", "x,y"]);
        // The trivial query is possible: solved with a path of length 0.
        let out = succeeds(&["plan", "--map", "fe", "--planner", planner, "--start", "2,2", "--goal", "2,2"]);
        assert!(out.contains("solved: length 0.000 m"), "{out}");
        assert!(t.elapsed() < PROMPT, "{planner} took {:?}", t.elapsed());
    }
}

#[test]
fn train_refuses_maps_where_no_scenario_fits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "full.toml", FULL);
    write(d, "tiny.toml", "width = 1.2\nheight = 1.2\n");
    for (map, needles) in [
        // Refused by the supply check before training starts (it once stopped mid-run).
        ("full.toml", ["map full", "only 0 of", "scenario.start_clearance = 0.5 m"]),
        ("tiny.toml", ["map tiny", "1-8 m apart", "fewer than 1 in 1000"]),
    ] {
        let cfg = write(d, "exp.toml", &format!("[map]\ntrain = [\"{map}\"]\n"));
        let out = d.join(format!("run-{map}"));
        let t = Instant::now();
        fails_with(&["train", "--config", &cfg, "--out", out.to_str().unwrap(), "--quiet"], &needles[..]);
        assert!(t.elapsed() < PROMPT, "{map} took {:?}", t.elapsed());
        assert!(!out.exists(), "a refused run left {} behind", out.display());
    }
    // A map whose default start is in an obstacle is refused when it loads.
    write(d, "bad-start.toml", &format!("start = [1.0, 1.0]\n{FULL}"));
    let cfg = write(d, "exp.toml", "[map]\ntrain = [\"bad-start.toml\"]\n");
    fails_with(
        &["train", "--config", &cfg, "--out", d.join("r").to_str().unwrap()],
        &["bad-start.toml", "inside obstacles[0]"],
    );
}
