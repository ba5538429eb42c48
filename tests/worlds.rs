//! BARN worlds and generated worlds: the shipped BARN worlds load with their exact cylinder
//! counts and reference lengths; hostile `.world` and `.npy` files give errors naming the
//! file and the model, never panics.

use std::path::{Path, PathBuf};

use prm_ddpg::sim::geometry::Point;
use prm_ddpg::sim::maps::load_map;
use prm_ddpg::sim::world::Obstacle;
use prm_ddpg::sim::{barn, npy, sdf};

mod common;

fn barn_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/maps/barn")
}

/// Cylinder models in the `<state>` element, counted by hand (`grep -c "<model
/// name='unit_cylinder"` on the part of the file after `<state`).
const CYLINDERS: [(u32, usize); 3] = [(1, 237), (3, 200), (250, 365)];
/// Reference lengths computed independently (Python, from the raw .npy bytes), metres.
const REFERENCE_LENGTHS: [(u32, f64); 3] = [(1, 12.4312291574343), (3, 11.950941575423535), (250, 10.518025280700408)];

#[test]
fn shipped_barn_worlds_load_with_their_exact_cylinder_count() {
    for (n, count) in CYLINDERS {
        let path = barn_dir().join(format!("world_{n}.world"));
        let w = sdf::load_sdf_world(&path).unwrap();
        let obstacles = w.map.world.obstacles();
        assert_eq!(obstacles.len(), count, "world_{n}");
        assert!(
            obstacles.iter().all(|o| matches!(o, Obstacle::Circle { radius, .. } if (*radius - 0.075).abs() < 1e-12))
        );
        // The same BARN frame for every world: BARN's start and goal at fixed map points.
        assert_eq!(w.offset, prm_ddpg::sim::geometry::Vector::new(6.75, 2.0));
        assert_eq!(w.map.start, Some(Point::new(4.5, 5.0)));
        assert_eq!(w.map.goal, Some(Point::new(4.5, 15.0)));
        assert_eq!((w.map.world.width(), w.map.world.height()), (9.0, 17.0));
        assert_eq!(w.to_sdf(w.to_map(Point::new(-1.0, 2.0))), Point::new(-1.0, 2.0));
        // Through `load_map`, as `map info`, `plan` and `eval` take it.
        let m = load_map(&path).unwrap();
        assert_eq!(m.world.obstacles().len(), count);
        for r in [0.2, barn::JACKAL_RADIUS] {
            assert!(m.world.placement_problem(&m.start.unwrap(), r).is_none(), "world_{n} start, radius {r}");
            assert!(m.world.placement_problem(&m.goal.unwrap(), r).is_none(), "world_{n} goal, radius {r}");
        }
    }
}

#[test]
fn shipped_reference_paths_give_the_benchmarks_length() {
    for (n, want) in REFERENCE_LENGTHS {
        let l = barn::world_reference_length(&barn_dir().join(format!("world_{n}.world"))).unwrap();
        assert!((l - want).abs() < 1e-9, "world_{n}: {l} vs {want}");
    }
}

/// A minimal world with one model whose body is `model`.
fn world_with(model: &str) -> String {
    format!(
        "<?xml version='1.0'?><sdf version='1.6'><world name='default'>\
         <model name='ground_plane'><static>1</static><link name='link'><collision name='c'><geometry><plane><normal>0 0 1</normal></plane></geometry></collision></link></model>\
         {model}</world></sdf>"
    )
}

fn cylinder(name: &str, pose: &str) -> String {
    format!(
        "<model name='{name}'><static>1</static>{pose}<link name='link'><collision name='c'><geometry>\
         <cylinder><radius>0.075</radius><length>1</length></cylinder></geometry></collision></link></model>"
    )
}

fn parse(text: &str) -> Result<sdf::SdfWorld, String> {
    sdf::parse_sdf_world(text, Path::new("hostile.world")).map_err(|e| e.to_string())
}

#[test]
fn small_worlds_read_cylinders_boxes_and_state_poses() {
    let boxes = "<model name='unit_box_0'><static>1</static><pose>0 1 0.5 0 0 0.7853981633974483</pose><link name='link'>\
                 <collision name='c'><geometry><box><size>1 1 1</size></box></geometry></collision></link></model>\
                 <model name='unit_box_1'><static>1</static><pose>-1 1 0.5 0 0 1.5707963267948966</pose><link name='link'>\
                 <collision name='c'><geometry><box><size>2 1 1</size></box></geometry></collision></link></model>";
    let state = "<state world_name='default'><model name='unit_cylinder_0'><pose>-3 4 0 0 0 0</pose><scale>2 2 1</scale></model></state>";
    let w = parse(&world_with(&format!("{}{boxes}{state}", cylinder("unit_cylinder_0", "<pose>9 9 0 0 0 0</pose>"))))
        .unwrap();
    let o = w.map.world.obstacles();
    assert_eq!(o.len(), 3);
    // The state pose wins over the model pose, and its scale grows the radius.
    assert_eq!(o[0], Obstacle::Circle { center: [-3.0 + 6.75, 4.0 + 2.0], radius: 0.15 });
    assert!(matches!(&o[1], Obstacle::Polygon { points } if points.len() == 4));
    let Obstacle::Rect { min, max } = o[2] else { panic!("{:?}", o[2]) };
    assert!((max[0] - min[0] - 1.0).abs() < 1e-12 && (max[1] - min[1] - 2.0).abs() < 1e-12, "{min:?} {max:?}");
}

#[test]
fn hostile_world_files_give_errors_naming_file_and_model() {
    let plain = cylinder("unit_cylinder_7", "<pose>0 5 0 0 0 0</pose>");
    let cases: Vec<(String, &str)> = vec![
        ("this is not xml <<<".into(), "not well-formed XML"),
        ("<html><body>hi</body></html>".into(), "root element is <html>"),
        (world_with(""), "no obstacles"),
        (world_with(&cylinder("unit_cylinder_7", "")), "unit_cylinder_7"),
        (world_with(&plain.replace("<cylinder>", "<mesh>").replace("</cylinder>", "</mesh>")), "<mesh>"),
        (world_with(&plain.replace("<radius>0.075</radius>", "")), "without <radius>"),
        (world_with(&plain.replace("0.075", "-1")), "greater than 0"),
        (world_with(&plain.replace("0.075", "nan")), "greater than 0"),
        (world_with(&plain.replace("<pose>0 5 0 0 0 0</pose>", "<pose>0 5 0</pose>")), "6 finite numbers"),
        (world_with(&plain.replace("<pose>0 5 0 0 0 0</pose>", "<pose>0 5 0 0.5 0 0</pose>")), "tilted"),
        (world_with(&plain.replace("<static>1</static>", "")), "not static"),
        (
            world_with(&format!("{plain}<state><model name='unit_cylinder_7'><scale>0 0 1</scale></model></state>")),
            "greater than 0",
        ),
        (world_with("<include><uri>model://tree</uri></include>"), "model://tree"),
        (world_with(&plain.replace("<box>", "")).replace("</world>", ""), "not well-formed XML"),
        (
            world_with(
                "<model name='m'><static>1</static><pose>0 0 0 0 0 0</pose><link name='l'><collision name='c'><geometry><box><size>1 0 1</size></box></geometry></collision></link></model>",
            ),
            "greater than 0",
        ),
        (
            world_with(
                "<model name='m'><static>1</static><pose>0 0 0 0 0 0</pose><link name='l'><collision name='c'><geometry><box><size>1 1</size></box></geometry></collision></link></model>",
            ),
            "3 finite numbers",
        ),
        (format!("<!DOCTYPE sdf [<!ENTITY a 'aaaa'>]>{}", world_with(&plain)), "not well-formed XML"),
    ];
    for (text, needle) in &cases {
        let err = parse(text).expect_err(needle);
        assert!(err.contains("hostile.world") && err.contains(needle), "expected {needle:?} in: {err}");
    }
    // Every prefix of a real world is an error or a world, never a panic.
    let real = std::fs::read_to_string(barn_dir().join("world_3.world")).unwrap();
    for cut in (0..real.len()).step_by(real.len() / 97) {
        let _ = parse(&real[..cut]);
    }
    // A model with a missing pose is named.
    let err = parse(&world_with(&cylinder("unit_cylinder_7", ""))).unwrap_err();
    assert!(err.contains("no <pose>"), "{err}");
}

#[test]
fn hostile_npy_files_give_errors() {
    let dir = tempfile::tempdir().unwrap();
    let real = std::fs::read(barn_dir().join("path_1.npy")).unwrap();
    assert_eq!(npy::parse_cells(&real, Path::new("p.npy")).unwrap().len(), 37);
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let header_end = real.iter().position(|&b| b == b'\n').unwrap() + 1;
    let header = std::str::from_utf8(&real[10..header_end]).unwrap();
    let swap = |from: &str, to: &str| {
        let h = header.replace(from, to);
        let mut out = real[..8].to_vec();
        out.extend_from_slice(&(h.len() as u16).to_le_bytes());
        out.extend_from_slice(h.as_bytes());
        out.extend_from_slice(&real[header_end..]);
        out
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated.npy", real[..real.len() - 5].to_vec(), "truncated"),
        ("float.npy", swap("<i8", "<f8"), "dtype"),
        ("int32.npy", swap("<i8", "<i4"), "dtype"),
        ("three.npy", swap("(37, 2)", "(24, 3)"), "2-column"),
        ("fortran.npy", swap("False", "True"), "fortran_order"),
        ("text.npy", b"0 1\n2 3\n".to_vec(), "magic"),
        ("empty.npy", Vec::new(), "magic"),
        ("v9.npy", [&real[..6], &[9, 0], &real[8..]].concat(), "version 9"),
    ];
    for (name, bytes, needle) in cases {
        let err = npy::read_cells(&write(name, &bytes)).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
    }
    let mut huge_header = real[..6].to_vec();
    huge_header.extend_from_slice(&[2, 0]);
    huge_header.extend_from_slice(&(1u32 << 30).to_le_bytes());
    let err = npy::read_cells(&write("huge.npy", &huge_header)).unwrap_err().to_string();
    assert!(err.contains("header is"), "{err}");
    let big = write("big.npy", &vec![0u8; (npy::MAX_NPY_BYTES + 10) as usize]);
    assert!(npy::read_cells(&big).unwrap_err().to_string().contains("larger than"));
}

mod generated {
    use prm_ddpg::planning::{ReferenceConfig, reference_path};
    use prm_ddpg::worldgen::{GenParams, WorldKind, generate};

    /// Seeds per kind in the solvability test.
    const SEEDS: u64 = 20;

    #[test]
    fn same_seed_same_bytes_and_different_seeds_differ() {
        for kind in WorldKind::ALL {
            let p = GenParams::default();
            let a = generate(kind, 7, &p, "w").unwrap();
            let b = generate(kind, 7, &p, "w").unwrap();
            assert_eq!(a.toml, b.toml, "{kind:?}");
            let c = generate(kind, 8, &p, "w").unwrap();
            assert_ne!(a.toml, c.toml, "{kind:?}");
        }
    }

    #[test]
    fn twenty_seeds_per_kind_are_all_solvable() {
        for kind in WorldKind::ALL {
            let p = GenParams::default();
            let mut obstacles = 0;
            for seed in 0..SEEDS {
                let g = generate(kind, seed, &p, "w").unwrap();
                // Independently of the generator: the written file, loaded again, is solvable.
                let map = prm_ddpg::sim::maps::parse_toml_map(&g.toml, std::path::Path::new("w.toml")).unwrap();
                let (s, goal) = (map.start.unwrap(), map.goal.unwrap());
                let plan = reference_path(&map.world, p.radius, &s, &goal, &ReferenceConfig::default()).unwrap();
                assert!(plan.status.is_solved(), "{kind:?} seed {seed}: {}", plan.status);
                obstacles += map.world.obstacles().len();
            }
            assert!(obstacles >= 10 * SEEDS as usize, "{kind:?}: only {obstacles} obstacles over {SEEDS} worlds");
        }
    }

    #[test]
    fn bad_parameters_name_the_option() {
        let p = GenParams { door_width: 0.3, ..GenParams::default() };
        let err = generate(WorldKind::Rooms, 1, &p, "w").unwrap_err().to_string();
        assert!(err.contains("--door-width") && err.contains("0.45"), "{err}");
        let p = GenParams { density: 0.9, ..GenParams::default() };
        assert!(generate(WorldKind::Forest, 1, &p, "w").unwrap_err().to_string().contains("--density"));
        let p = GenParams { width: f64::NAN, ..GenParams::default() };
        assert!(generate(WorldKind::Maze, 1, &p, "w").unwrap_err().to_string().contains("--width"));
        let p = GenParams { passage: 0.2, ..GenParams::default() };
        assert!(generate(WorldKind::Maze, 1, &p, "w").unwrap_err().to_string().contains("--passage"));
        // An impossible forest fails after a bounded number of drafts, with a message.
        let p = GenParams { density: 0.35, radius: 1.5, width: 12.0, height: 12.0, ..GenParams::default() };
        let err = generate(WorldKind::Forest, 1, &p, "w").unwrap_err().to_string();
        assert!(err.contains("drafts") || err.contains("--passage"), "{err}");
    }
}

mod fast_reference {
    use super::*;
    use prm_ddpg::planning::{ReferenceConfig, reference_path, reference_path_outlines};

    /// Robot radius of the project, metres.
    const R: f64 = 0.2;

    /// The outline method's error bound for a path: `delta * total turning`, with delta for
    /// the largest rounding radius (see `planning::reference`), plus float slack.
    fn tolerance(rho: f64, turning: f64, sides: usize) -> f64 {
        let delta = rho * (1.0 / (std::f64::consts::PI / sides as f64).cos() - 1.0);
        delta * turning + 1e-6
    }

    fn turning(points: &[Point]) -> f64 {
        points
            .windows(3)
            .map(|w| {
                let (u, v) = (w[1] - w[0], w[2] - w[1]);
                u.perp(&v).atan2(u.dot(&v)).abs()
            })
            .sum()
    }

    #[test]
    fn tangent_reference_matches_the_outline_method_on_barn_and_fe() {
        let cfg = ReferenceConfig::default();
        let mut cases: Vec<(String, prm_ddpg::sim::maps::Map)> = Vec::new();
        for (n, _) in CYLINDERS {
            let path = barn_dir().join(format!("world_{n}.world"));
            cases.push((format!("world_{n}"), load_map(&path).unwrap()));
        }
        cases.push(("fe".into(), load_map(Path::new("fe")).unwrap()));
        cases.push(("se".into(), load_map(Path::new("se")).unwrap()));
        for (name, m) in cases {
            // The largest circle radius: rounding radii are it plus the robot's, or the robot's.
            let largest = m.world.obstacles().iter().map(|o| match o {
                Obstacle::Circle { radius, .. } => *radius,
                _ => 0.0,
            });
            let largest = largest.fold(0.0, f64::max);
            let (s, g) = (m.start.unwrap(), m.goal.unwrap());
            for r in [R, barn::JACKAL_RADIUS] {
                let new = reference_path(&m.world, r, &s, &g, &cfg).unwrap();
                let old = reference_path_outlines(&m.world, r, &s, &g, &cfg).unwrap();
                assert_eq!(new.status, old.status, "{name} radius {r}");
                let (Some(a), Some(b)) = (new.path, old.path) else { continue };
                let tol = tolerance(largest + r, turning(&b.points), cfg.sides);
                assert!(
                    (a.length() - b.length()).abs() <= tol,
                    "{name} radius {r}: new {} old {} (tolerance {tol})",
                    a.length(),
                    b.length()
                );
                for w in a.points.windows(2) {
                    assert!(m.world.segment_free(&w[0], &w[1], r), "{name}: segment {w:?} collides");
                }
            }
        }
    }
}

mod fast_reference_on_generated {
    use prm_ddpg::planning::{ReferenceConfig, reference_path, reference_path_outlines};
    use prm_ddpg::sim::world::Obstacle;
    use prm_ddpg::worldgen::{GenParams, WorldKind, generate};

    /// Seeds per kind; small maps so the outline method stays quick.
    const SEEDS: u64 = 6;

    #[test]
    fn tangent_reference_matches_the_outline_method_on_generated_worlds() {
        let cfg = ReferenceConfig::default();
        let p = GenParams { width: 10.0, height: 8.0, room: 3.0, ..GenParams::default() };
        for kind in WorldKind::ALL {
            for seed in 0..SEEDS {
                let g = generate(kind, seed, &p, "w").unwrap();
                let m = &g.map;
                let (s, goal) = (m.start.unwrap(), m.goal.unwrap());
                let largest = m
                    .world
                    .obstacles()
                    .iter()
                    .map(|o| if let Obstacle::Circle { radius, .. } = o { *radius } else { 0.0 })
                    .fold(0.0, f64::max);
                for r in [0.2, 0.1] {
                    let new = reference_path(&m.world, r, &s, &goal, &cfg).unwrap();
                    let old = reference_path_outlines(&m.world, r, &s, &goal, &cfg).unwrap();
                    assert_eq!(new.status, old.status, "{kind:?} seed {seed} radius {r}");
                    let (Some(a), Some(b)) = (new.path, old.path) else { continue };
                    // Outline error bound with a generous total turning of 4 pi.
                    let delta = (largest + r) * (1.0 / (std::f64::consts::PI / cfg.sides as f64).cos() - 1.0);
                    let tol = delta * 4.0 * std::f64::consts::PI + 1e-6;
                    assert!(
                        (a.length() - b.length()).abs() <= tol,
                        "{kind:?} seed {seed} radius {r}: new {} old {} (tolerance {tol})",
                        a.length(),
                        b.length()
                    );
                }
            }
        }
    }
}

mod command_line {
    use super::common::{fails_with, succeeds, write};
    use super::*;

    #[test]
    fn map_info_plan_and_generate_take_worlds() {
        let world = barn_dir().join("world_1.world");
        let world = world.to_str().unwrap();
        let out = succeeds(&["map", "info", world]);
        assert!(out.contains("9 m x 17 m, 237 obstacles") && out.contains("start (4.5, 5)"), "{out}");
        let out = succeeds(&["plan", "--map", world, "--planner", "reference"]);
        assert!(out.contains("solved"), "{out}");
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("again")).unwrap();
        let (a, b) = (dir.path().join("w.toml"), dir.path().join("again/w.toml"));
        for out in [&a, &b] {
            let said = succeeds(&["map", "generate", "--kind", "maze", "--seed", "5", "--out", out.to_str().unwrap()]);
            assert!(said.contains("maze 20 m x 15 m"), "{said}");
        }
        let text = std::fs::read_to_string(&a).unwrap();
        assert!(text == std::fs::read_to_string(&b).unwrap(), "same seed, different files");
        assert!(!text.contains("00000000"), "coordinates are not rounded: {text}");
        succeeds(&["map", "info", a.to_str().unwrap()]);
        let out = dir.path().join("c.toml");
        let out = out.to_str().unwrap();
        fails_with(
            &["map", "generate", "--kind", "jungle", "--seed", "1", "--out", out],
            &["unknown world kind", "forest"],
        );
        fails_with(
            &["map", "generate", "--kind", "rooms", "--seed", "1", "--out", out, "--door-width", "0.2"],
            &["--door-width", "0.45"],
        );
        let bad = write(
            dir.path(),
            "bad.world",
            "<sdf><world><model name='rock'><static>1</static><link><collision><geometry><mesh/></geometry></collision></link></model></world></sdf>",
        );
        fails_with(&["map", "info", &bad], &["bad.world", "rock", "<mesh>"]);
    }
}
