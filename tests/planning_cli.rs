//! The real binary's `plan` subcommand: good runs print the summary and write the picture and
//! JSON; bad input gives a clear message and a non-zero exit, never a panic, promptly.

mod common;

use common::{fails_with, succeeds, write};

#[test]
fn plan_prints_summary_and_writes_picture_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("fe.svg");
    let json = dir.path().join("fe.json");
    let out = succeeds(&[
        "plan",
        "--map",
        "fe",
        "--planner",
        "prm",
        "--seed",
        "3",
        "--drive",
        "--out",
        svg.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    for needle in ["prm solved", "length", "corners", "clearance", "planning", "drive", "driven"] {
        assert!(out.contains(needle), "summary lacks {needle:?}: {out}");
    }
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["status"], "solved");
    let pts = doc["points"].as_array().unwrap();
    assert_eq!(pts.first().unwrap(), &serde_json::json!([2.0, 2.0]));
    assert_eq!(pts.last().unwrap(), &serde_json::json!([14.0, 12.0]));
    assert!(doc["metrics"]["length"].as_f64().unwrap() >= 17.08);
    assert!(doc["drive"]["trajectory"].as_array().unwrap().len() > 10);
}

#[test]
fn every_planner_runs_on_se() {
    let dir = tempfile::tempdir().unwrap();
    for planner in ["prm", "rrt", "astar", "reference"] {
        let png = dir.path().join(format!("{planner}.png"));
        let out = succeeds(&["plan", "--map", "se", "--planner", planner, "--smooth", "--out", png.to_str().unwrap()]);
        assert!(out.contains(&format!("{planner} solved")), "{out}");
        assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    }
    let out = succeeds(&["plan", "--map", "se", "--planner", "reference"]);
    assert!(out.contains("length 13.76"), "{out}");
}

#[test]
fn runs_print_success_rate_and_medians() {
    let out = succeeds(&["plan", "--map", "fe", "--planner", "rrt", "--runs", "10", "--seed", "5", "--drive"]);
    for needle in ["over 10 runs", "seeds 5..=14", "success", "median length", "median time", "arrived"] {
        assert!(out.contains(needle), "lacks {needle:?}: {out}");
    }
}

#[test]
fn bad_input_fails_with_a_message() {
    fails_with(&["plan", "--map", "fe", "--planner", "dijkstra"], &["dijkstra", "prm, rrt, astar, reference"]);
    fails_with(&["plan", "--map", "fe", "--planner", "prm", "--start", "4,4"], &["--start", "inside obstacles[0]"]);
    fails_with(&["plan", "--map", "fe", "--planner", "rrt", "--goal", "25,3"], &["--goal", "outside the map"]);
    fails_with(&["plan", "--map", "fe", "--planner", "astar", "--goal", "19.9,3"], &["--goal", "robot radius"]);
    fails_with(&["plan", "--map", "fe", "--planner", "prm", "--start", "1;2"], &["--start", "x,y"]);
    fails_with(&["plan", "--map", "fe", "--planner", "prm", "--runs", "0"], &["--runs"]);
    fails_with(&["plan", "--map", "fe", "--planner", "prm", "--radius=-1"], &["--radius"]);
    fails_with(&["plan", "--map", "nope.toml", "--planner", "prm"], &["nope.toml", "cannot read"]);
    fails_with(&["plan", "--map", "fe", "--planner", "prm", "--out", "x.bmp"], &["x.bmp", ".svg or .png"]);
    let dir = tempfile::tempdir().unwrap();
    let bare = write(dir.path(), "bare.toml", "width = 10\nheight = 10\n");
    fails_with(&["plan", "--map", &bare, "--planner", "prm"], &["no start", "--start"]);
}

#[test]
fn walled_in_goal_fails_promptly_for_every_planner() {
    let dir = tempfile::tempdir().unwrap();
    let map = write(
        dir.path(),
        "walled.toml",
        "width = 10\nheight = 10\nstart = [1.0, 1.0]\ngoal = [8.0, 8.0]\n\
         [[obstacles]]\nrect = { min = [7.0, 7.0], max = [9.0, 7.2] }\n\
         [[obstacles]]\nrect = { min = [7.0, 8.8], max = [9.0, 9.0] }\n\
         [[obstacles]]\nrect = { min = [7.0, 7.0], max = [7.2, 9.0] }\n\
         [[obstacles]]\nrect = { min = [8.8, 7.0], max = [9.0, 9.0] }\n",
    );
    fails_with(&["plan", "--map", &map, "--planner", "astar"], &["no_path", "walled in"]);
    fails_with(&["plan", "--map", &map, "--planner", "reference"], &["no_path"]);
    fails_with(&["plan", "--map", &map, "--planner", "prm"], &["budget_exhausted"]);
    fails_with(&["plan", "--map", &map, "--planner", "rrt", "--runs", "3"], &["budget_exhausted"]);
}
