//! Criterion benches of the core. Stage 1: rasterization (of the whole grid, and of the nodes
//! reachable from the start) and search on the paper's 41 x 11 x 41 grid with 1, 5 and 10
//! obstacles on cubic Bézier paths, and on a 401 x 101 x 401 grid. Stage 2: the Riccati
//! interior-point solve from the rough path of the paper grid's search (NE = 80).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

use fsto::stage2::{self, MapRows, Options, Problem, Scheme};
use fsto::{rasterize, search, Cone, Ego, Grid, Mode, MoveSet, Obstacles, SearchParams, DEFAULT_MAX_MEMORY_BYTES};

/// A small deterministic generator, so the benches need no random-number crate.
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Obstacles on cubic Bézier curves with control points uniform in the map, sampled every half
/// time step, radius uniform in [0.5, 1.0] m: the samples, their x and y (obstacle-major) and the radii.
fn bezier_paths(count: usize, width: f64, height: f64, horizon: f64, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut rng = Lcg(seed);
    let samples = (2.0 * horizon) as usize + 1;
    let times: Vec<f64> = (0..samples).map(|n| horizon * n as f64 / (samples - 1) as f64).collect();
    let (mut xs, mut ys, mut radii) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..count {
        let control: Vec<(f64, f64)> = (0..4).map(|_| (rng.uniform(0.0, width), rng.uniform(0.0, height))).collect();
        for &t in &times {
            let s = t / horizon;
            let weights = [(1.0 - s).powi(3), 3.0 * s * (1.0 - s).powi(2), 3.0 * s * s * (1.0 - s), s.powi(3)];
            xs.push(weights.iter().zip(&control).map(|(w, c)| w * c.0).sum());
            ys.push(weights.iter().zip(&control).map(|(w, c)| w * c.1).sum());
        }
        radii.push(rng.uniform(0.5, 1.0));
    }
    (times, xs, ys, radii)
}

fn bezier_obstacles(count: usize, width: f64, height: f64, horizon: f64, seed: u64) -> Obstacles {
    let (times, xs, ys, radii) = bezier_paths(count, width, height, horizon, seed);
    Obstacles::new(times, xs, ys, radii).unwrap()
}

fn stage1(c: &mut Criterion) {
    let moves = MoveSet::forward();
    let ego = Ego::new(2.0, 0.0).unwrap();
    let cases = [
        ("paper", Grid::new(0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap(), [1usize, 5, 10].as_slice()),
        ("large", Grid::new(0.0, 400.0, 0.0, 100.0, 400.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap(), [10usize].as_slice()),
    ];
    for (name, grid, counts) in cases {
        let (width, height, horizon) = (grid.x.max(), grid.y.max(), grid.t.max());
        let reach = moves.reach(&grid);
        let start = (0.0, height / 2.0);
        let goal = (width, height / 2.0);
        let mut group = c.benchmark_group(format!("stage1_{name}"));
        if name == "large" {
            group.sample_size(10);
        }
        for &count in counts {
            // Take the first seed whose start node is free, so every bench searches.
            let obstacles = (1..)
                .map(|seed| bezier_obstacles(count, width, height, horizon, seed))
                .find(|obstacles| {
                    let occupancy = rasterize(&grid, obstacles, ego, reach, Mode::Swept, None, None).unwrap();
                    search(&occupancy, &moves, start, goal, &SearchParams::default()).is_ok()
                })
                .unwrap();
            group.bench_with_input(BenchmarkId::new("rasterize", count), &obstacles, |b, obstacles| {
                b.iter(|| rasterize(&grid, black_box(obstacles), ego, reach, Mode::Swept, None, None).unwrap())
            });
            // As the planner rasterizes: only the nodes a search from the start can reach.
            let cone = Cone::new([grid.x.nearest(start.0).unwrap(), grid.y.nearest(start.1).unwrap()], moves.steps());
            group.bench_with_input(BenchmarkId::new("rasterize_reachable", count), &obstacles, |b, obstacles| {
                b.iter(|| rasterize(&grid, black_box(obstacles), ego, reach, Mode::Swept, Some(cone), None).unwrap())
            });
            let occupancy = rasterize(&grid, &obstacles, ego, reach, Mode::Swept, None, None).unwrap();
            group.bench_with_input(BenchmarkId::new("search", count), &occupancy, |b, occupancy| {
                b.iter(|| search(black_box(occupancy), &moves, start, goal, &SearchParams::default()).unwrap())
            });
        }
        group.finish();
    }
}

/// Stage 2 on the paper's map, horizon 40 s, NE = 80 (so the obstacle samples are the nodes), the
/// vehicle of Table I with its covering circle (centred 0.707 m ahead of P, kept 5 mm inside the
/// map), from the search's rough path: positions along it, headings and speeds from its
/// differences, controls zero. A covering circle centred on P at the map's edge would leave the
/// map row of node 2 no interior (from rest with a_0 = 0, P is still at the start there), and the
/// solve stalls.
fn stage2(c: &mut Criterion) {
    let grid = Grid::new(0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
    let (moves, ego) = (MoveSet::forward(), Ego::new(2.0, 0.0).unwrap());
    let (elements, horizon) = (80, 40.0);
    let h = horizon / elements as f64;
    let mut group = c.benchmark_group("stage2_paper");
    for count in [1usize, 5, 10] {
        let (path, (times, xs, ys, radii)) = (1..)
            .find_map(|seed| {
                let paths = bezier_paths(count, 40.0, 10.0, horizon, seed);
                let obstacles = Obstacles::new(paths.0.clone(), paths.1.clone(), paths.2.clone(), paths.3.clone()).unwrap();
                let occupancy = rasterize(&grid, &obstacles, ego, moves.reach(&grid), Mode::Swept, None, None).unwrap();
                let outcome = search(&occupancy, &moves, (0.0, 5.0), (40.0, 5.0), &SearchParams::default()).ok()?;
                (!outcome.path.is_empty()).then_some((outcome.path, paths))
            })
            .unwrap();
        assert_eq!(times.len(), elements + 1);
        // The rough path has a node per second; the NLP one per half second.
        let at = |k: usize| {
            let (layer, half) = (k / 2, k % 2 == 1);
            let a = path[layer.min(path.len() - 1)];
            let b = path[(layer + 1).min(path.len() - 1)];
            let mid = |i: usize, axis: &fsto::Axis| if half { 0.5 * (axis.coord(a[i]) + axis.coord(b[i])) } else { axis.coord(a[i]) };
            (mid(0, &grid.x), mid(1, &grid.y))
        };
        let mut states = Vec::with_capacity((elements + 1) * 5);
        for k in 0..=elements {
            let (x, y) = at(k);
            let (nx, ny) = at((k + 1).min(elements));
            let (dx, dy) = (nx - x, ny - y);
            let heading = if dx == 0.0 && dy == 0.0 { 0.0 } else { dy.atan2(dx) };
            states.extend([x, y, heading, ((dx * dx + dy * dy).sqrt() / h).min(0.99), 0.0]);
        }
        let controls = vec![0.0; 2 * elements];
        let (xs, ys) = (&xs, &ys);
        let positions =
            (0..=elements).flat_map(|k| (0..count).flat_map(move |i| [xs[i * (elements + 1) + k], ys[i * (elements + 1) + k]])).collect();
        let distances = (0..=elements).flat_map(|_| radii.iter().map(|r| 2.0 + r + 0.005)).collect();
        let problem = Problem {
            elements,
            step: h,
            wheelbase: 1.414,
            scheme: Scheme::Rk4 { substeps: 2 },
            start: [0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            target: [40.0, 5.0, 0.0, 0.0, 0.0],
            v_max: 1.0,
            phi_max: 0.35,
            a_max: 1.0,
            omega_max: 0.3,
            disc_offsets: vec![0.707],
            centre_offset: 0.707,
            map: Some(MapRows { area: [0.005, 39.995, 0.005, 9.995], slacked: false }),
            obstacles: count,
            positions,
            distances,
            node_rows: None,
            obstacle_keys: None,
            polygon_keys: None,
            terminal_positions: Vec::new(),
            terminal_distances: Vec::new(),
            polygons: Vec::new(),
            polygon_distances: Vec::new(),
            regularization: 0.0,
            slack_penalty: Some(1e3),
        };
        let options = Options::default();
        // The time per iteration is what compares across changes that move the iteration count.
        let once = stage2::solve(&problem, &states, &controls, &options, None).unwrap();
        println!("stage2_paper/solve/{count}: {:?} after {} iterations", once.status, once.iterations);
        group.bench_with_input(BenchmarkId::new("solve", count), &problem, |b, problem| {
            b.iter(|| stage2::solve(black_box(problem), &states, &controls, &options, None).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, stage1, stage2);
criterion_main!(benches);
