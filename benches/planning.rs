//! Planner speed on the paper's maps: PRM build and query, RRT, grid A*, GA and ACO on one
//! grid, the reference.
//!
//! Sampling planners draw from one RNG that advances across iterations, so each iteration is a
//! different roadmap or tree and the median is over seeds, the way sampling planners are
//! compared.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use prm_ddpg::planning::{
    Aco, AcoConfig, AstarConfig, Ga, GaConfig, GridAstar, Prm, PrmConfig, ReferenceConfig, RrtConfig, reference_path,
    reference_path_outlines, rrt,
};
use prm_ddpg::sim::maps::load_map;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Robot radius of the paper, metres.
const RADIUS: f64 = 0.2;

fn bench_planning(c: &mut Criterion) {
    for name in ["fe", "se"] {
        let map = load_map(Path::new(name)).expect("built-in map");
        let world = &map.world;
        let (start, goal) = (map.start.expect("start"), map.goal.expect("goal"));
        for nodes in [100usize, 1000] {
            let config = PrmConfig { nodes, max_nodes: nodes.max(1000), ..PrmConfig::default() };
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            c.bench_function(&format!("prm_build_{nodes}_{name}"), |b| {
                b.iter(|| black_box(Prm::build(world, RADIUS, &config, &mut rng).edge_count()))
            });
        }
        // A 100-node roadmap that answers the default query without growing, queried again
        // and again (start and goal are linked in and removed each time).
        let config = PrmConfig::default();
        let mut prm = (0..)
            .find_map(|seed| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut prm = Prm::build(world, RADIUS, &config, &mut rng);
                let plan = prm.query(&start, &goal, &mut rng);
                (plan.status.is_solved() && prm.nodes().len() == config.nodes).then_some(prm)
            })
            .expect("some seed solves");
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        c.bench_function(&format!("prm_query_100_{name}"), |b| {
            b.iter(|| black_box(prm.query(&start, &goal, &mut rng).status))
        });
        let rrt_config = RrtConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        c.bench_function(&format!("rrt_{name}"), |b| {
            b.iter(|| black_box(rrt(world, RADIUS, &start, &goal, &rrt_config, &mut rng).plan.status))
        });
    }
    let map = load_map(Path::new("fe")).expect("built-in map");
    let world = &map.world;
    let (start, goal) = (map.start.expect("start"), map.goal.expect("goal"));
    let astar_config = AstarConfig::default();
    c.bench_function("astar_grid_and_query_fe_0.05", |b| {
        b.iter(|| {
            let astar = GridAstar::new(world, RADIUS, &astar_config).expect("grid");
            black_box(astar.plan(&start, &goal).status)
        })
    });
    c.bench_function("astar_grid_fe_0.05", |b| {
        b.iter(|| black_box(GridAstar::new(world, RADIUS, &astar_config).expect("grid").grid().free_cells()))
    });
    let astar = GridAstar::new(world, RADIUS, &astar_config).expect("grid");
    c.bench_function("astar_query_fe_0.05", |b| b.iter(|| black_box(astar.plan(&start, &goal).status)));
    // GA and ACO query FE on their default grid (0.1 m); A* on the same grid beside them. Each
    // iteration draws from the advancing RNG: the median is over seeds.
    let coarse = AstarConfig { resolution: GaConfig::default().resolution, ..AstarConfig::default() };
    let astar_coarse = GridAstar::new(world, RADIUS, &coarse).expect("grid");
    c.bench_function("astar_query_fe_0.1", |b| b.iter(|| black_box(astar_coarse.plan(&start, &goal).status)));
    let ga = Ga::new(world, RADIUS, &GaConfig::default()).expect("grid");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    c.bench_function("ga_query_fe_0.1", |b| b.iter(|| black_box(ga.plan(&start, &goal, &mut rng).status)));
    let aco = Aco::new(world, RADIUS, &AcoConfig::default()).expect("grid");
    c.bench_function("aco_query_fe_0.1", |b| b.iter(|| black_box(aco.plan(&start, &goal, &mut rng).status)));
    let reference_config = ReferenceConfig::default();
    c.bench_function("reference_fe", |b| {
        b.iter(|| black_box(reference_path(world, RADIUS, &start, &goal, &reference_config).expect("ref").status))
    });
    c.bench_function("reference_outlines_fe", |b| {
        b.iter(|| {
            black_box(reference_path_outlines(world, RADIUS, &start, &goal, &reference_config).expect("ref").status)
        })
    });
    // BARN worlds 1 (237 cylinders) and 250 (365), BARN's query: the tangent method and the
    // outline method it replaced, measured in the same run.
    for n in [1, 250] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/maps/barn/world_{n}.world"));
        let barn = load_map(&path).expect("BARN");
        let (start, goal) = (barn.start.expect("start"), barn.goal.expect("goal"));
        let world = &barn.world;
        c.bench_function(&format!("reference_barn_{n}"), |b| {
            b.iter(|| black_box(reference_path(world, RADIUS, &start, &goal, &reference_config).expect("ref").status))
        });
        c.bench_function(&format!("reference_outlines_barn_{n}"), |b| {
            b.iter(|| {
                black_box(reference_path_outlines(world, RADIUS, &start, &goal, &reference_config).expect("ref").status)
            })
        });
    }
    c.bench_function("sdf_load_barn_1", |b| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/maps/barn/world_1.world");
        b.iter(|| black_box(load_map(&path).expect("BARN").world.obstacles().len()))
    });
    let params = prm_ddpg::worldgen::GenParams::default();
    for kind in prm_ddpg::worldgen::WorldKind::ALL {
        let mut seed = 0u64;
        c.bench_function(&format!("generate_{}", kind.name()), |b| {
            b.iter(|| {
                seed += 1;
                black_box(prm_ddpg::worldgen::generate(kind, seed, &params, "bench").expect("world").attempt)
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench_planning
}
criterion_main!(benches);
