//! The real binary on good and bad map input: messages name the file and the fix, exit codes
//! are non-zero, nothing panics.

use std::path::Path;

mod common;

use common::{fails_with, run, stderr, write};

/// A binary PGM (P5) of `w` x `h` with the given pixels (row 0 = top).
fn pgm(w: usize, h: usize, pixels: &[u8]) -> Vec<u8> {
    let mut v = format!("P5\n{w} {h}\n255\n").into_bytes();
    v.extend_from_slice(pixels);
    v
}

#[test]
fn info_on_paper_maps() {
    let o = run(&["map", "info", "configs/maps/fe.toml"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.contains("20 m x 15 m, 12 obstacles"), "{out}");
    assert!(out.contains("start (2, 2)") && out.contains("free"), "{out}");
    let o = run(&["map", "info", "se"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn render_svg_and_png_with_scan() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["svg", "png"] {
        let out = dir.path().join(format!("fe.{ext}"));
        let o = run(&["map", "render", "fe", "--out", out.to_str().unwrap(), "--pose", "2,4.9,0"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.len() > 1000, "{ext} picture is too small");
        if ext == "png" {
            assert_eq!(&bytes[1..4], b"PNG");
        } else {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"));
        }
    }
    fails_with(
        &["map", "render", "fe", "--out", dir.path().join("x.bmp").to_str().unwrap()],
        &["x.bmp", ".svg or .png"],
    );
    fails_with(
        &["map", "render", "fe", "--out", dir.path().join("x.svg").to_str().unwrap(), "--pose", "1,2"],
        &["--pose", "x,y,theta"],
    );
}

#[test]
fn bad_toml_maps_name_file_key_and_fix() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fails_with(&["map", "info", "nope.toml"], &["nope.toml", "cannot read"]);
    let p = write(d, "syntax.toml", "width = 10\nheight = = 3\n");
    fails_with(&["map", "info", &p], &["syntax.toml", "line 2"]);
    let p = write(d, "unknown.toml", "width = 10\nheight = 3\nwidht = 4\n");
    fails_with(&["map", "info", &p], &["unknown.toml", "widht"]);
    let p = write(d, "neg.toml", "width = -10\nheight = 3\n");
    fails_with(&["map", "info", &p], &["neg.toml", "width = -10", "greater than 0"]);
    let p = write(
        d,
        "start.toml",
        "width = 10\nheight = 5\nstart = [1.0, 1.0]\n[[obstacles]]\nrect = { min = [0.5, 0.5], max = [2, 2] }\n",
    );
    fails_with(&["map", "info", &p], &["start.toml", "start", "inside obstacles[0]"]);
    let p = write(d, "goal.toml", "width = 10\nheight = 5\ngoal = [11.0, 1.0]\n");
    fails_with(&["map", "info", &p], &["goal.toml", "goal", "outside the map"]);
    let p = write(d, "rect.toml", "width = 10\nheight = 5\n[[obstacles]]\nrect = { min = [3, 3], max = [2, 4] }\n");
    fails_with(&["map", "info", &p], &["rect.toml", "obstacles[0].rect", "min must be below and left of max"]);
    let p = write(d, "kind.toml", "width = 10\nheight = 5\n[[obstacles]]\nsquare = { min = [3, 3], max = [2, 4] }\n");
    fails_with(&["map", "info", &p], &["kind.toml", "square"]);
    // A start that is inside the map and outside obstacles but too close for the robot.
    let p = write(d, "tight.toml", "width = 10\nheight = 5\nstart = [0.1, 2.0]\n");
    fails_with(&["map", "info", &p], &["tight.toml", "start", "robot radius"]);
    fails_with(&["map", "info", "map.json"], &["map.json", "unknown map format"]);
}

#[test]
fn ros_map_loads_where_the_pixels_say() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 8 x 4 cells at 0.5 m: a 4 m x 2 m map. Black (0) = occupied, white (254) = free,
    // 205 = unknown (blocked). Top row (y 1.5..2.0): cells 0-1 black; bottom row: cell 7 unknown.
    let mut px = vec![254u8; 32];
    px[0] = 0;
    px[1] = 0;
    px[3 * 8 + 7] = 205;
    std::fs::write(d.join("m.pgm"), pgm(8, 4, &px)).unwrap();
    let yaml = "image: m.pgm\nresolution: 0.5\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nstart: [2.0, 1.0]\n";
    let p = write(d, "m.yaml", yaml);
    let m = prm_ddpg::sim::maps::load_map(Path::new(&p)).unwrap();
    assert_eq!((m.world.width(), m.world.height()), (4.0, 2.0));
    use prm_ddpg::sim::world::Obstacle;
    assert_eq!(
        m.world.obstacles(),
        &[Obstacle::Rect { min: [3.5, 0.0], max: [4.0, 0.5] }, Obstacle::Rect { min: [0.0, 1.5], max: [1.0, 2.0] }]
    );
    use prm_ddpg::sim::geometry::Point;
    assert!(m.world.obstacle_at(&Point::new(0.25, 1.75)).is_some());
    assert!(m.world.obstacle_at(&Point::new(3.75, 0.25)).is_some());
    assert!(m.world.obstacle_at(&Point::new(2.0, 1.0)).is_none());
    let o = run(&["map", "info", &p]);
    assert!(o.status.success(), "{}", stderr(&o));

    // A PGM whose header claims more pixels than it has.
    std::fs::write(d.join("short.pgm"), pgm(80, 40, &px)).unwrap();
    let p = write(d, "short.yaml", &yaml.replace("m.pgm", "short.pgm"));
    fails_with(&["map", "info", &p], &["short.pgm", "cannot decode"]);
    // A YAML naming a missing image.
    let p = write(d, "missing.yaml", &yaml.replace("m.pgm", "gone.pgm"));
    fails_with(&["map", "info", &p], &["missing.yaml", "gone.pgm", "does not exist"]);
    // Zero resolution.
    let p = write(d, "res.yaml", &yaml.replace("resolution: 0.5", "resolution: 0"));
    fails_with(&["map", "info", &p], &["res.yaml", "resolution", "greater than 0"]);
    // A header that claims a huge image.
    std::fs::write(d.join("huge.pgm"), pgm(100_000, 100_000, &[])).unwrap();
    let p = write(d, "huge.yaml", &yaml.replace("m.pgm", "huge.pgm"));
    fails_with(&["map", "info", &p], &["huge.pgm", "cells"]);
    // A checkerboard needs 2 million rectangles: refused promptly, not merged into gigabytes.
    let checker: Vec<u8> = (0..2000 * 2000).map(|k| if (k % 2000 + k / 2000) % 2 == 0 { 0 } else { 254 }).collect();
    std::fs::write(d.join("checker.pgm"), pgm(2000, 2000, &checker)).unwrap();
    let p = write(d, "checker.yaml", &yaml.replace("m.pgm", "checker.pgm").replace("start: [2.0, 1.0]\n", ""));
    fails_with(&["map", "info", &p], &["checker.pgm", "rectangles"]);
    // Malformed YAML.
    let p = write(d, "bad.yaml", "image: [m.pgm\n");
    fails_with(&["map", "info", &p], &["bad.yaml"]);
}
