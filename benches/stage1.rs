//! Criterion benches of Stage 1: rasterization (of the whole grid, and of the nodes reachable from
//! the start) and search on the paper's 41 x 11 x 41 grid with 1, 5 and 10 obstacles on cubic
//! Bézier paths, and on a 401 x 101 x 401 grid.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;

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
/// time step, radius uniform in [0.5, 1.0] m.
fn bezier_obstacles(count: usize, width: f64, height: f64, horizon: f64, seed: u64) -> Obstacles {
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
                    let occupancy = rasterize(&grid, obstacles, ego, reach, Mode::Swept, None).unwrap();
                    search(&occupancy, &moves, start, goal, &SearchParams::default()).is_ok()
                })
                .unwrap();
            group.bench_with_input(BenchmarkId::new("rasterize", count), &obstacles, |b, obstacles| {
                b.iter(|| rasterize(&grid, black_box(obstacles), ego, reach, Mode::Swept, None).unwrap())
            });
            // As the planner rasterizes: only the nodes a search from the start can reach.
            let cone = Cone::new([grid.x.nearest(start.0).unwrap(), grid.y.nearest(start.1).unwrap()], moves.steps());
            group.bench_with_input(BenchmarkId::new("rasterize_reachable", count), &obstacles, |b, obstacles| {
                b.iter(|| rasterize(&grid, black_box(obstacles), ego, reach, Mode::Swept, Some(cone)).unwrap())
            });
            let occupancy = rasterize(&grid, &obstacles, ego, reach, Mode::Swept, None).unwrap();
            group.bench_with_input(BenchmarkId::new("search", count), &occupancy, |b, occupancy| {
                b.iter(|| search(black_box(occupancy), &moves, start, goal, &SearchParams::default()).unwrap())
            });
        }
        group.finish();
    }
}

criterion_group!(benches, stage1);
criterion_main!(benches);
