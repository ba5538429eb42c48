//! `eval --suite`: a folder or list of the shipped maps through the planners, the table and
//! files, the same bytes for one thread and two, BARN's protocol and metric, and the refusals.

mod common;

use std::path::Path;

use common::{fails_with, succeeds, write};

const MAPS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/maps");

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// A suite folder holding copies of FE and BARN world 1 (with its reference path).
fn small_suite(dir: &Path) {
    for (from, to) in
        [("fe.toml", "fe.toml"), ("barn/world_1.world", "world_1.world"), ("barn/path_1.npy", "path_1.npy")]
    {
        std::fs::copy(Path::new(MAPS).join(from), dir.join(to)).unwrap_or_else(|e| panic!("{from}: {e}"));
    }
}

fn suite_run(suite: &str, out: &Path, extra: &[&str]) -> String {
    let args = ["eval", "--suite", suite, "--methods", "prm,dwa", "--out", out.to_str().unwrap()];
    succeeds(&[&args[..], extra].concat())
}

#[test]
fn a_folder_runs_every_map_and_gives_the_same_bytes_on_one_thread_and_two() {
    let maps = tempfile::tempdir().unwrap();
    small_suite(maps.path());
    let suite = maps.path().to_str().unwrap();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let text = suite_run(suite, a.path(), &["--scenarios", "2", "--jobs", "1"]);
    suite_run(suite, b.path(), &["--scenarios", "2", "--jobs", "2"]);
    for method in ["PRM", "DWA"] {
        assert!(text.contains(&format!("| {method} |")), "{text}");
    }
    // The per-map table names both maps, and nothing else in the folder (path_1.npy).
    assert!(text.contains("| fe.toml |") && text.contains("| world_1.world |"), "{text}");
    assert!(!text.contains("path_1.npy"), "{text}");
    for name in ["suite.md", "results.json"] {
        assert_eq!(read(a.path(), name), read(b.path(), name), "{name} differs between --jobs 1 and 2");
    }
    let doc: serde_json::Value = serde_json::from_str(&read(a.path(), "results.json")).unwrap();
    let maps = doc["maps"].as_array().unwrap();
    assert_eq!(maps.len(), 2);
    for m in maps {
        // Two scenarios, both methods once each.
        assert_eq!(m["report"]["records"].as_array().unwrap().len(), 4, "{}", m["name"]);
    }
    assert_eq!(doc["methods"][0]["runs"], 4);
    let csv = read(a.path(), "suite.csv");
    assert_eq!(csv.lines().count(), 3, "{csv}");
}

#[test]
fn a_list_file_names_maps_relative_to_itself() {
    let maps = tempfile::tempdir().unwrap();
    small_suite(maps.path());
    let list = write(maps.path(), "suite.txt", "# FE only\nfe.toml  # the paper's map\n\n");
    let out = tempfile::tempdir().unwrap();
    let text = suite_run(&list, out.path(), &["--scenarios", "2"]);
    assert!(text.contains("| fe.toml |") && !text.contains("world_1"), "{text}");
}

#[test]
fn barn_protocol_scores_every_run_with_the_metric() {
    let out = tempfile::tempdir().unwrap();
    let text = suite_run(&format!("{MAPS}/barn"), out.path(), &["--barn", "--runs", "1"]);
    assert!(text.contains("BARN metric") && text.contains("time limit 100 s"), "{text}");
    let doc: serde_json::Value = serde_json::from_str(&read(out.path(), "results.json")).unwrap();
    let maps = doc["maps"].as_array().unwrap();
    assert_eq!(maps.len(), 3, "the three shipped worlds");
    for m in maps {
        let records = m["report"]["records"].as_array().unwrap();
        let metric = m["barn"]["metric"].as_array().unwrap();
        assert_eq!(records.len(), metric.len());
        for (r, v) in records.iter().zip(metric) {
            let v = v.as_f64().unwrap();
            assert!((0.0..=0.5).contains(&v), "{}: metric {v}", m["name"]);
            // A failed run scores 0; a success scores at least 1/8 (the clip at 8 OT).
            assert_eq!(r["outcome"] == "success", v >= 0.125 - 1e-12, "{}: {r} scored {v}", m["name"]);
        }
        // BARN's start faces +y.
        let theta = m["report"]["cases"][0]["start"]["theta"].as_f64().unwrap();
        assert!((theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{theta}");
    }
    for m in doc["methods"].as_array().unwrap() {
        let mean = m["barn_metric_mean"].as_f64().unwrap();
        assert!((0.0..=0.5).contains(&mean), "{m}");
    }
}

#[test]
fn empty_folders_missing_maps_and_non_barn_maps_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    fails_with(
        &["eval", "--suite", empty.to_str().unwrap(), "--methods", "prm", "--out", out],
        &["empty", "holds no map"],
    );
    let list = write(dir.path(), "list.txt", "nowhere.toml\n");
    fails_with(&["eval", "--suite", &list, "--methods", "prm", "--out", out], &["list.txt line 1", "nowhere.toml"]);
    let fe = write(dir.path(), "fe-list.txt", &format!("{MAPS}/fe.toml\n"));
    fails_with(
        &["eval", "--suite", &fe, "--methods", "prm", "--barn", "--out", out],
        &["fe.toml", "--barn needs BARN"],
    );
    fails_with(&["eval", "--suite", &fe, "--map", "fe"], &["--map"]);
    fails_with(&["eval", "--suite", &fe, "--methods", "prm", "--jobs", "0", "--out", out], &["--jobs 0"]);
    fails_with(&["eval", "--suite", &fe, "--methods", "prm", "--radius", "0", "--out", out], &["--radius 0"]);
}

#[test]
fn failed_runs_are_drawn_on_a_contact_sheet_bounded_by_failure_panels() {
    let maps = tempfile::tempdir().unwrap();
    small_suite(maps.path());
    let suite = maps.path().to_str().unwrap();
    // Pure pursuit avoids nothing: with three unseen obstacles on every route some runs fail.
    let args = ["--scenarios", "4", "--unseen", "3"];
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let text = suite_run(suite, a.path(), &[&args[..], &["--failure-panels", "2"]].concat());
    let doc: serde_json::Value = serde_json::from_str(&read(a.path(), "results.json")).unwrap();
    let failed = doc["maps"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|m| m["report"]["records"].as_array().unwrap().iter())
        .filter(|r| r["outcome"] != "success")
        .count();
    assert!(failed > 0, "no failed run to draw: {text}");
    let sheet = a.path().join("failures.png");
    assert!(text.contains("failures.png") && sheet.is_file(), "{text}");
    let png = std::fs::read(&sheet).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // With room for one panel the sheet is narrower: the bound holds.
    let width = |p: &[u8]| u32::from_be_bytes([p[16], p[17], p[18], p[19]]);
    if failed >= 2 {
        suite_run(suite, b.path(), &[&args[..], &["--failure-panels", "1"]].concat());
        assert!(width(&std::fs::read(b.path().join("failures.png")).unwrap()) < width(&png));
    }
    // No sheet when asked for none, and the tables do not change with it.
    let c = tempfile::tempdir().unwrap();
    suite_run(suite, c.path(), &[&args[..], &["--failure-panels", "0"]].concat());
    assert!(!c.path().join("failures.png").exists());
    assert_eq!(read(a.path(), "results.json"), read(c.path(), "results.json"));
    fails_with(
        &["eval", "--suite", suite, "--methods", "prm", "--failure-panels", "100000"],
        &["--failure-panels", "at most"],
    );
}
