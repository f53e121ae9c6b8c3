//! Property tests on raw inputs: every entry point returns `Ok` or `Err`, never panics, keeps to
//! its memory limit, and a found path obeys the rules. `PROPTEST_CASES=100000 cargo test --release
//! fuzz` runs a long campaign.

use proptest::prelude::*;

use crate::motion::{sample_times, Motion};
use crate::{rasterize, search, Cone, Ego, Grid, Mode, MoveSet, Obstacles, SearchParams, Status};

/// Mostly an ordinary value from `usual`, sometimes a hostile one.
fn mostly(usual: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![12 => usual, 1 => number()]
}

fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -60.0..60.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-f64::INFINITY),
        1 => Just(0.0),
        1 => Just(1e-300),
        1 => Just(1e300),
    ]
}

fn moves() -> impl Strategy<Value = Vec<(i32, i32)>> {
    prop_oneof![
        4 => prop::collection::hash_set((-2..=2i32, -2..=2i32), 1..6).prop_map(|set| set.into_iter().collect()),
        1 => prop::collection::vec((-3..=3i32, -3..=3i32), 0..6),
    ]
}

/// A place along an axis as a fraction of its length (slightly beyond it at times), or `None` for
/// a hostile NaN.
fn fraction() -> impl Strategy<Value = Option<f64>> {
    prop_oneof![12 => (-0.05..1.05f64).prop_map(Some), 1 => Just(None)]
}

/// Mostly well-shaped obstacle arrays (sorted times, matching lengths) with hostile values mixed
/// in, sometimes ill-shaped ones.
fn obstacle_arrays() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>)> {
    let shaped = (0usize..4, 1usize..5).prop_flat_map(|(count, samples)| {
        (
            prop::collection::vec(-5.0..25.0f64, samples).prop_map(|mut t| {
                t.sort_by(f64::total_cmp);
                t
            }),
            prop::collection::vec(mostly(-5.0..35.0), count * samples),
            prop::collection::vec(mostly(-5.0..15.0), count * samples),
            prop::collection::vec(mostly(0.0..3.0), count),
        )
    });
    let any_shape = (
        prop::collection::vec(number(), 0..5),
        prop::collection::vec(number(), 0..12),
        prop::collection::vec(number(), 0..12),
        prop::collection::vec(number(), 0..4),
    );
    prop_oneof![9 => shaped, 1 => any_shape]
}

/// 1000 cases by default, `PROPTEST_CASES` for a long campaign.
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|value| value.parse().ok()).unwrap_or(1000)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn grids_respect_their_memory_limit(
        bounds in prop::array::uniform5(number()),
        resolution in prop::array::uniform3(number()),
        limit in prop_oneof![Just(0u64), 1u64..1_000_000, Just(u64::MAX)],
    ) {
        if let Ok(grid) = Grid::new(bounds[0], bounds[1], bounds[2], bounds[3], bounds[4], resolution[0], resolution[1], resolution[2], limit) {
            prop_assert!(grid.memory_bytes() <= limit);
            prop_assert!(grid.x.count >= 2 && grid.y.count >= 2 && grid.t.count >= 2);
        }
    }

    #[test]
    fn rasterize_and_search_never_panic(
        size in (1.0..30.0f64, 1.0..12.0f64, 0.5..20.0f64),
        resolution in (0.3..3.0f64, 0.3..3.0f64, 0.3..3.0f64),
        (samples, obstacle_x, obstacle_y, radii) in obstacle_arrays(),
        ego in (mostly(0.0..3.0), mostly(0.0..1.0)),
        reach in prop_oneof![6 => Just(None), 1 => number().prop_map(Some)],
        point_mode in any::<bool>(),
        steps in moves(),
        start in (fraction(), fraction()),
        goal in (mostly(-10.0..40.0), mostly(-10.0..20.0)),
        weight in mostly(0.0..20.0),
        start_layer in prop_oneof![3 => Just(0usize), 1 => 0usize..30],
        start_moves in prop::option::of(prop::collection::vec(any::<bool>(), 0..6)),
        max_expansions in prop::option::of(0u64..500),
        cone_apex in prop::option::of((0usize..40, 0usize..15)),
    ) {
        let Ok(grid) = Grid::new(0.0, size.0, 0.0, size.1, size.2, resolution.0, resolution.1, resolution.2, 1 << 24) else {
            return Ok(());
        };
        let Ok(obstacles) = Obstacles::new(samples, obstacle_x, obstacle_y, radii) else { return Ok(()) };
        let Ok(ego) = Ego::new(ego.0, ego.1) else { return Ok(()) };
        let mode = if point_mode { Mode::Point } else { Mode::Swept };
        let Ok(moves) = MoveSet::new(steps.clone()) else { return Ok(()) };
        // Usually swept for the moves searched, as the bindings' callers do; sometimes not.
        let reach = reach.unwrap_or_else(|| moves.reach(&grid));
        // Sometimes only the cone of an apex node, which may lie outside the grid.
        let cone = cone_apex.map(|(i, j)| Cone::new([i, j], moves.steps()));
        let Ok(occupancy) = rasterize(&grid, &obstacles, ego, reach, mode, cone, None) else { return Ok(()) };
        let params = SearchParams { goal_weight: weight, max_expansions, start_layer, start_moves: start_moves.clone(), time_limit: None };
        let start = (start.0.map_or(f64::NAN, |f| f * size.0), start.1.map_or(f64::NAN, |f| f * size.1));
        if let Ok(outcome) = search(&occupancy, &moves, start, goal, &params) {
            if outcome.status == Status::Found {
                let path = &outcome.path;
                prop_assert_eq!(path.len(), grid.t.count);
                for (k, node) in path.iter().enumerate() {
                    prop_assert_eq!(node[2], k);
                    prop_assert!(node[0] < grid.x.count && node[1] < grid.y.count);
                    if k > start_layer {
                        prop_assert!(!occupancy.is_occupied(node[0], node[1], k));
                    }
                }
                for pair in path.windows(2) {
                    let step = (pair[1][0] as i32 - pair[0][0] as i32, pair[1][1] as i32 - pair[0][1] as i32);
                    prop_assert!(steps.contains(&step) || (step == (0, 0) && pair[1][2] <= start_layer));
                }
            }
        }
    }

    /// The motion's entry points on hostile numbers and shapes: `Ok` or `Err`, and an `Ok` replay
    /// has a finite state per time asked.
    #[test]
    fn the_motion_never_panics(
        t in prop_oneof![3 => prop::collection::vec(0.01..5.0f64, 1..6).prop_map(|steps| {
            steps.iter().scan(0.0, |end, h| { *end += h; Some(*end) }).fold(vec![0.0], |mut t, end| { t.push(end); t })
        }), 1 => prop::collection::vec(number(), 0..6)],
        start in prop::array::uniform5(mostly(-1.0..1.0)),
        controls in prop::collection::vec(prop::array::uniform2(mostly(-1.0..1.0)), 0..6),
        extra in prop::collection::vec(number(), 0..4),
        step in mostly(0.001..3.0),
        wheelbase in mostly(0.5..3.0),
    ) {
        let _ = sample_times(&t, step, Some(&extra));
        if let Ok(motion) = Motion::new(wheelbase) {
            if let Ok(states) = motion.replay(&t, start, &controls, &t) {
                prop_assert_eq!(states.len(), t.len());
                prop_assert!(states.iter().flatten().all(|value| value.is_finite()) || start.iter().chain(controls.iter().flatten()).any(|v| v.abs() > 1e100), "{states:?}");
            }
            let nodes = vec![start; t.len()];
            let _ = motion.element_ends(&t, &nodes, &controls);
        }
    }
}
