//! Hostile map and config files: seeded property tests (fixed seeds and case counts, so every
//! run tries the same inputs) over the experiment TOML, the TOML map and the ROS YAML + PGM
//! loader, plus hand-made worst cases at the limits. Each input gives an error or a valid
//! world, never a panic, an endless loop or unbounded memory.
//!
//! Random bytes, valid files with a value replaced by a hostile one (NaN, infinities, huge,
//! tiny, negative, wrong type), lines deleted or repeated, huge dimensions, zero, negative and
//! NaN resolutions, NaN coordinates, polygons of random points, PGM headers that lie about
//! their size, 16-bit and ASCII PGMs, junk PNGs.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::env::rollout_scenarios;
use prm_ddpg::sim::geometry::Point;
use prm_ddpg::sim::maps::{Map, load_map, parse_toml_map};
use prm_ddpg::sim::world::{MAX_MAP_SIDE, MAX_OBSTACLES, Obstacle, World};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngAlgorithm, TestRng, TestRunner};
use rand::SeedableRng;

/// A bound on one case that only a hang (or a quadratic blow-up) would exceed.
const CASE_LIMIT: Duration = Duration::from_secs(10);

/// A deterministic runner: `cases` cases drawn from `seed`, no regression files written.
fn runner(cases: u32, seed: u8) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        max_shrink_iters: 200,
        ..Config::default()
    };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]))
}

/// Runs `f` under a real deadline of [`CASE_LIMIT`]: a case that hangs ends the test process
/// with its name, instead of blocking forever.
fn timed<T>(what: &str, f: impl FnOnce() -> T) -> Result<T, TestCaseError> {
    Ok(common::with_deadline(what, CASE_LIMIT, f))
}

/// Numbers a hostile or broken file may hold, as (TOML text, YAML text).
fn hostile_number() -> impl Strategy<Value = (String, String)> {
    let special = prop_oneof![
        Just(("nan", ".nan")),
        Just(("inf", ".inf")),
        Just(("-inf", "-.inf")),
        Just(("0", "0")),
        Just(("-0.0", "-0.0")),
        Just(("-1", "-1")),
        Just(("1e308", "1e308")),
        Just(("-1e308", "-1e308")),
        Just(("5e-324", "5e-324")),
        Just(("1e-300", "1e-300")),
        Just(("100000.000001", "100000.000001")),
        Just(("18446744073709551615", "18446744073709551615")),
        Just(("9223372036854775807", "9223372036854775807")),
        Just(("4294967296", "4294967296")),
        Just(("\"x\"", "\"x\"")),
        Just(("true", "true")),
        Just(("[]", "[]")),
        Just(("{}", "{}")),
    ]
    .prop_map(|(t, y)| (t.to_string(), y.to_string()));
    let plain =
        prop_oneof![-1e6f64..1e6, 0.0f64..30.0, -3.0f64..3.0].prop_map(|v| (format!("{v:?}"), format!("{v:?}")));
    let int = (0u64..5000).prop_map(|v| (v.to_string(), v.to_string()));
    prop_oneof![3 => special, 2 => plain, 1 => int]
}

/// Edits of a valid text file: a number replaced, a line deleted or repeated, a byte changed.
#[derive(Debug, Clone)]
enum Edit {
    Number(usize, String),
    DeleteLine(usize),
    RepeatLine(usize),
    Byte(usize, u8),
}

fn edits(yaml: bool) -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        4 => (any::<usize>(), hostile_number()).prop_map(move |(k, (t, y))| Edit::Number(k, if yaml { y } else { t })),
        1 => any::<usize>().prop_map(Edit::DeleteLine),
        1 => any::<usize>().prop_map(Edit::RepeatLine),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(k, b)| Edit::Byte(k, b)),
    ];
    proptest::collection::vec(edit, 1..4)
}

/// Applies the edits; indices wrap around the numbers, lines or bytes present.
fn apply(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut text = text.to_string();
    for e in edits {
        match e {
            Edit::Number(k, value) => {
                let spans = number_spans(&text);
                if !spans.is_empty() {
                    let (a, b) = spans[k % spans.len()];
                    text.replace_range(a..b, value);
                }
            }
            Edit::DeleteLine(k) | Edit::RepeatLine(k) => {
                let mut lines: Vec<&str> = text.lines().collect();
                if !lines.is_empty() {
                    let i = k % lines.len();
                    if matches!(e, Edit::DeleteLine(_)) {
                        lines.remove(i);
                    } else {
                        lines.insert(i, lines[i]);
                    }
                }
                text = lines.join("\n") + "\n";
            }
            Edit::Byte(k, b) => {
                let mut bytes = text.into_bytes();
                if !bytes.is_empty() {
                    let i = k % bytes.len();
                    bytes[i] = *b;
                }
                text = String::from_utf8_lossy(&bytes).into_owned();
            }
        }
    }
    text.into_bytes()
}

/// Byte ranges of the numeric literals in `text` (outside comments).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let code = line.split('#').next().unwrap_or("");
        let b = code.as_bytes();
        let mut i = 0;
        while i < b.len() {
            let starts = (b[i].is_ascii_digit() || b[i] == b'-')
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_' || b[i - 1] == b'.'));
            if starts {
                let j = (i + 1..b.len())
                    .find(|&j| !(b[j].is_ascii_alphanumeric() || b"._-+".contains(&b[j])))
                    .unwrap_or(b.len());
                if b[i..j].iter().any(u8::is_ascii_digit) {
                    spans.push((offset + i, offset + j));
                }
                i = j;
            } else {
                i += 1;
            }
        }
        offset += line.len();
    }
    spans
}

/// What every accepted world must satisfy, and queries that must not panic on it.
fn check_world(w: &World) -> Result<(), TestCaseError> {
    prop_assert!(w.width().is_finite() && w.width() > 0.0 && w.width() <= MAX_MAP_SIDE);
    prop_assert!(w.height().is_finite() && w.height() > 0.0 && w.height() <= MAX_MAP_SIDE);
    prop_assert!(w.obstacles().len() <= MAX_OBSTACLES);
    for (k, o) in w.obstacles().iter().enumerate() {
        let key = format!("obstacles[{k}]");
        prop_assert!(o.validate(&key).is_ok(), "{} was accepted but is invalid", key);
    }
    let mut pts = vec![Point::new(f64::NAN, 1.0), Point::new(-1.0, -1.0), Point::new(w.width() * 2.0, 0.5)];
    for i in 0..5 {
        for j in 0..5 {
            pts.push(Point::new(w.width() * (i as f64 + 0.5) / 5.0, w.height() * (j as f64 + 0.5) / 5.0));
        }
    }
    let half_side = w.width().min(w.height()) / 2.0;
    for (k, p) in pts.iter().enumerate() {
        let c = w.clearance(p);
        prop_assert!(c >= 0.0 && c <= half_side * (1.0 + 1e-12), "clearance {} at {}", c, p);
        let _ = w.placement_problem(p, 0.2);
        let _ = w.cast_ray(p, 0.3 * k as f64, 3.0);
        let q = &pts[(k * 7 + 3) % pts.len()];
        let _ = w.segment_free(p, q, 0.2);
        let sc = w.segment_clearance(p, q);
        prop_assert!(sc >= 0.0, "segment clearance {} from {} to {}", sc, p, q);
    }
    Ok(())
}

fn check_map(m: &Map) -> Result<(), TestCaseError> {
    check_world(&m.world)?;
    for p in [m.start, m.goal].into_iter().flatten() {
        prop_assert!(m.world.placement_problem(&p, 0.0).is_none(), "accepted a query point {} that is not free", p);
    }
    Ok(())
}

#[test]
fn experiment_files_give_an_error_or_a_valid_config() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("exp.toml");
    let shipped = std::fs::read_to_string("configs/ddpg.toml").unwrap();
    let fe = Arc::new(prm_ddpg::sim::maps::load_map(Path::new("fe")).unwrap().world);
    let input = prop_oneof![
        1 => proptest::collection::vec(any::<u8>(), 0..400),
        4 => edits(false).prop_map(move |e| apply(&shipped, &e)),
    ];
    let accepted = std::cell::Cell::new(0);
    runner(300, 1)
        .run(&input, |bytes| {
            std::fs::write(&path, &bytes).unwrap();
            let Ok(cfg) = timed("load", || ExperimentConfig::load(&path))? else { return Ok(()) };
            accepted.set(accepted.get() + 1);
            // An accepted config survives the run directory's config.toml, which resume compares.
            let text = toml::to_string(&cfg).unwrap();
            prop_assert_eq!(&toml::from_str::<ExperimentConfig>(&text).unwrap(), &cfg);
            // Scenario sampling ends, with scenarios or an error.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let scenario = timed("sample", || cfg.scenario.sample(&fe, cfg.robot.radius, &mut rng))?;
            // And the environment it configures steps (20 steps of a fixed action).
            if let Ok(s) = scenario {
                let env = prm_ddpg::experiment::make_env(&cfg, Arc::clone(&fe));
                prop_assert!(env.is_ok(), "{:?}", env.err());
                let env = env.unwrap();
                let r = timed("rollout", || rollout_scenarios(&env, &[s], 20, false, |_, n| Ok(vec![0.5; 2 * n])))?;
                prop_assert!(r.is_ok(), "{:?}", r.err());
            }
            Ok(())
        })
        .unwrap();
    eprintln!("{} of 300 hostile experiment files were valid", accepted.get());
}

/// A TOML map from generated parts, each number possibly hostile.
fn generated_map() -> impl Strategy<Value = String> {
    // Mostly sensible numbers, so that a good share of the maps is valid and gets checked.
    let n = || {
        prop_oneof![
            1 => hostile_number().prop_map(|(t, _)| t),
            6 => (-2.0f64..22.0).prop_map(|v| format!("{v:?}")),
        ]
    };
    let obstacle = prop_oneof![
        (n(), n(), n(), n()).prop_map(|(a, b, c, d)| format!("rect = {{ min = [{a}, {b}], max = [{c}, {d}] }}")),
        (n(), n(), n()).prop_map(|(a, b, r)| format!("circle = {{ center = [{a}, {b}], radius = {r} }}")),
        proptest::collection::vec((n(), n()), 0..8).prop_map(|pts| {
            let pts: Vec<String> = pts.iter().map(|(x, y)| format!("[{x}, {y}]")).collect();
            format!("polygon = {{ points = [{}] }}", pts.join(", "))
        }),
        proptest::collection::vec((0.0f64..10.0, 0.0f64..10.0), 3..8).prop_map(|pts| {
            let pts: Vec<String> = pts.iter().map(|(x, y)| format!("[{x:?}, {y:?}]")).collect();
            format!("polygon = {{ points = [{}] }}", pts.join(", "))
        }),
    ];
    let side = prop_oneof![n(), (0.5f64..50.0).prop_map(|v| format!("{v:?}"))];
    let point = || proptest::option::of((n(), n()));
    (side.clone(), side, point(), point(), proptest::collection::vec(obstacle, 0..6)).prop_map(
        |(w, h, start, goal, obstacles)| {
            let mut s = format!("width = {w}\nheight = {h}\n");
            if let Some((x, y)) = start {
                s += &format!("start = [{x}, {y}]\n");
            }
            if let Some((x, y)) = goal {
                s += &format!("goal = [{x}, {y}]\n");
            }
            for o in obstacles {
                s += &format!("[[obstacles]]\n{o}\n");
            }
            s
        },
    )
}

#[test]
fn toml_maps_give_an_error_or_a_valid_world() {
    let fe = std::fs::read_to_string("configs/maps/fe.toml").unwrap();
    let input = prop_oneof![
        1 => proptest::collection::vec(any::<u8>(), 0..300).prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        2 => edits(false).prop_map(move |e| String::from_utf8_lossy(&apply(&fe, &e)).into_owned()),
        3 => generated_map(),
    ];
    let accepted = std::cell::Cell::new(0);
    runner(1000, 2)
        .run(&input, |text| {
            if let Ok(m) = timed("parse", || parse_toml_map(&text, Path::new("hostile.toml")))? {
                accepted.set(accepted.get() + 1);
                check_map(&m)?;
            }
            Ok(())
        })
        .unwrap();
    eprintln!("{} of 1000 hostile TOML maps were valid", accepted.get());
}

/// A valid ROS YAML naming `image`, with `resolution`.
fn ros_yaml(image: &str, resolution: &str) -> String {
    format!(
        "image: {image}\nresolution: {resolution}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
}

/// An image file: a binary or ASCII PGM whose header may lie about its size or depth, or junk
/// behind a PNG signature.
fn image_bytes() -> impl Strategy<Value = Vec<u8>> {
    let dims = prop_oneof![4 => 0u32..24, 1 => Just(8001u32), 1 => Just(100_000u32), 1 => Just(u32::MAX)];
    let maxval =
        prop_oneof![4 => Just(255u32), 1 => Just(0u32), 1 => Just(1u32), 1 => Just(65535u32), 1 => Just(65536u32)];
    let delta = prop_oneof![2 => Just(0i64), 1 => -40i64..40];
    let binary = (dims.clone(), dims, maxval, delta, any::<u64>()).prop_map(|(w, h, maxval, delta, seed)| {
        let bpp = if maxval > 255 { 2 } else { 1 };
        let exact = u64::from(w) * u64::from(h) * bpp;
        let len =
            if exact > 4096 { (delta.unsigned_abs() * 7) as usize } else { (exact as i64 + delta).max(0) as usize };
        let mut v = format!("P5\n{w} {h}\n{maxval}\n").into_bytes();
        let mut s = seed | 1;
        v.extend((0..len).map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s as u8
        }));
        v
    });
    let ascii = (1u32..6, 1u32..6, proptest::collection::vec(0u32..300, 0..40)).prop_map(|(w, h, px)| {
        let px: Vec<String> = px.iter().map(u32::to_string).collect();
        format!("P2\n{w} {h}\n255\n{}\n", px.join(" ")).into_bytes()
    });
    let png = proptest::collection::vec(any::<u8>(), 0..200).prop_map(|junk| {
        let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
        v.extend(junk);
        v
    });
    let junk = proptest::collection::vec(any::<u8>(), 0..200);
    prop_oneof![5 => binary, 1 => ascii, 1 => png, 1 => junk]
}

#[test]
fn ros_maps_give_an_error_or_a_valid_world() {
    let dir = tempfile::tempdir().unwrap();
    let (yaml, pgm) = (dir.path().join("m.yaml"), dir.path().join("m.pgm"));
    let good_yaml = ros_yaml("m.pgm", "0.05");
    let yaml_text = prop_oneof![
        3 => Just(good_yaml.clone().into_bytes()),
        3 => edits(true).prop_map(move |e| apply(&good_yaml, &e)),
        1 => hostile_number().prop_map(|(_, y)| ros_yaml("m.pgm", &y).into_bytes()),
        1 => proptest::collection::vec(any::<u8>(), 0..200),
        1 => prop_oneof![Just("/"), Just("."), Just("m.yaml"), Just("\"\""), Just("missing.pgm")]
            .prop_map(|image| ros_yaml(image, "0.05").into_bytes()),
    ];
    let accepted = std::cell::Cell::new(0);
    runner(800, 3)
        .run(&(yaml_text, image_bytes()), |(y, img)| {
            std::fs::write(&yaml, &y).unwrap();
            std::fs::write(&pgm, &img).unwrap();
            if let Ok(m) = timed("load", || load_map(&yaml))? {
                accepted.set(accepted.get() + 1);
                check_map(&m)?;
            }
            Ok(())
        })
        .unwrap();
    eprintln!("{} of 800 hostile ROS maps were valid", accepted.get());
}

/// On valid small images the obstacles are exactly the blocked cells: every blocked cell's
/// centre is inside an obstacle and every free cell's is not.
#[test]
fn ros_rectangles_cover_exactly_the_blocked_cells() {
    let dir = tempfile::tempdir().unwrap();
    let (yaml, pgm) = (dir.path().join("m.yaml"), dir.path().join("m.pgm"));
    let input =
        (1usize..30, 1usize..30, prop_oneof![Just(0.05), Just(0.5), Just(1.0), Just(0.1)], any::<u64>(), 0u32..4);
    runner(150, 4)
        .run(&input, |(w, h, res, seed, density)| {
            let mut s = seed | 1;
            let px: Vec<u8> = (0..w * h)
                .map(|_| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    // Black, unknown (205, blocked) or white, with a varying share of free cells.
                    match (s % 8) as u32 {
                        k if k <= density => 0,
                        k if k == density + 1 => 205,
                        _ => 254,
                    }
                })
                .collect();
            let mut bytes = format!("P5\n{w} {h}\n255\n").into_bytes();
            bytes.extend_from_slice(&px);
            std::fs::write(&pgm, &bytes).unwrap();
            std::fs::write(&yaml, ros_yaml("m.pgm", &format!("{res:?}"))).unwrap();
            let m = load_map(&yaml).unwrap();
            check_world(&m.world)?;
            for r in 0..h {
                for c in 0..w {
                    // Image row 0 is the top of the map.
                    let p = Point::new((c as f64 + 0.5) * res, ((h - 1 - r) as f64 + 0.5) * res);
                    let blocked = px[r * w + c] != 254;
                    prop_assert_eq!(m.world.obstacle_at(&p).is_some(), blocked, "cell ({}, {})", r, c);
                }
            }
            Ok(())
        })
        .unwrap();
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn err(r: prm_ddpg::Result<impl std::fmt::Debug>) -> String {
    match r {
        Err(e) => e.to_string(),
        Ok(v) => panic!("accepted: {v:?}"),
    }
}

/// The worst cases at the limits, each refused promptly with the limit in the message.
#[test]
fn limits_are_enforced_promptly_and_named() {
    common::with_deadline("the limits", Duration::from_secs(30), limits_are_enforced_and_named);
}

fn limits_are_enforced_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A PGM header just over the cell limit, and one whose data is missing: refused before or
    // while decoding, without allocating beyond the limit.
    write(d, "over.pgm", b"P5\n8001 8000\n255\n\0\0\0");
    let yaml = write(d, "over.yaml", ros_yaml("over.pgm", "0.05").as_bytes());
    let e = err(load_map(&yaml));
    assert!(e.contains("over.pgm") && e.contains("64008000 cells") && e.contains("64000000"), "{e}");
    write(d, "lying.pgm", b"P5\n8000 8000\n255\n\0\0\0");
    let yaml = write(d, "lying.yaml", ros_yaml("lying.pgm", "0.05").as_bytes());
    assert!(err(load_map(&yaml)).contains("cannot decode"));
    // Zero, negative and NaN resolution.
    write(d, "ok.pgm", b"P5\n2 2\n255\n\xfe\xfe\xfe\xfe");
    for res in ["0", "-0.05", ".nan", ".inf", "1000"] {
        let yaml = write(d, "res.yaml", ros_yaml("ok.pgm", res).as_bytes());
        assert!(err(load_map(&yaml)).contains("resolution"), "{res}");
    }
    // Files over the size limits, and a device that never ends.
    let big = vec![b'#'; prm_ddpg::sim::maps::MAX_MAP_FILE_BYTES as usize + 1];
    let e = err(load_map(&write(d, "big.toml", &big)));
    assert!(e.contains("big.toml") && e.contains(&prm_ddpg::sim::maps::MAX_MAP_FILE_BYTES.to_string()), "{e}");
    let e = err(load_map(&write(d, "big.yaml", &big[..prm_ddpg::sim::maps::MAX_ROS_YAML_BYTES as usize + 1])));
    assert!(e.contains(&prm_ddpg::sim::maps::MAX_ROS_YAML_BYTES.to_string()), "{e}");
    let e = err(ExperimentConfig::load(&write(
        d,
        "big-exp.toml",
        &big[..prm_ddpg::io::MAX_CONFIG_FILE_BYTES as usize + 1],
    )));
    assert!(e.contains(&prm_ddpg::io::MAX_CONFIG_FILE_BYTES.to_string()), "{e}");
    #[cfg(unix)]
    for name in ["zero.toml", "zero.yaml"] {
        std::os::unix::fs::symlink("/dev/zero", d.join(name)).unwrap();
        assert!(err(load_map(&d.join(name))).contains("larger than"), "{name}");
    }
    // Deep nesting at the size limits: the parsers' recursion limits and the YAML size bound.
    let deep = format!("width = {}\nheight = 1\n", "[".repeat(prm_ddpg::io::MAX_CONFIG_FILE_BYTES as usize - 100));
    assert!(err(ExperimentConfig::load(&write(d, "deep.toml", deep.as_bytes()))).contains("deep.toml"));
    let deep = format!("image: {}", "[".repeat(prm_ddpg::sim::maps::MAX_ROS_YAML_BYTES as usize - 10));
    assert!(err(load_map(&write(d, "deep.yaml", deep.as_bytes()))).contains("deep.yaml"));
    // Not UTF-8.
    assert!(err(load_map(&write(d, "latin1.toml", b"name = \"caf\xe9\"\nwidth = 1\nheight = 1\n"))).contains("UTF-8"));
    // One obstacle too many, built in memory (a file that size is refused by its size first).
    let many = vec![Obstacle::Circle { center: [1.0, 1.0], radius: 0.1 }; MAX_OBSTACLES + 1];
    let e = World::new("many", 10.0, 10.0, many).unwrap_err().to_string();
    assert!(e.contains("1000001 entries") && e.contains("1000000"), "{e}");
}
