//! The primal-dual interior-point iteration: start, convergence checks, barrier update, Newton
//! step with inertia correction, line search, multiplier update.

use std::time::Instant;

use super::convergence::{reduced_barrier, KktError};
use super::layout::{Layout, Residuals};
use super::line_search::{fraction_to_boundary, Acceptance, Filter, LineSearch};
use super::problem::Problem;
use super::riccati::Linearization;
use super::start::{Duals, Start, WarmStart};
use super::{Options, NX};
use crate::error::{Error, Result};

/// How a solve ended: its return flag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The KKT error is below the tolerance.
    Converged,
    /// The iterate is feasible to the tolerance and nearly optimal (IPOPT's acceptable level).
    Acceptable,
    /// It took `Options::max_iterations` iterations.
    MaxIterations,
    /// It reached `Options::deadline`.
    Deadline,
    /// The line search found no acceptable step, `Options::short_steps` steps in a row were
    /// shorter than `Options::short_step`, or the iterates stopped being finite.
    Stalled,
}

/// A solve's outcome: the last iterate and the duals a later solve may start from.
#[derive(Clone, Debug)]
pub struct Solution {
    pub status: Status,
    pub iterations: usize,
    /// The cost without the elastic penalty.
    pub cost: f64,
    /// (elements + 1) x 5 and elements x 2, row-major.
    pub states: Vec<f64>,
    pub controls: Vec<f64>,
    pub duals: Duals,
}

/// Solves the problem from the guess `states` ((elements + 1) x 5) and `controls` (elements x 2),
/// and from a previous solution's duals with `warm`.
pub fn solve(problem: &Problem, states: &[f64], controls: &[f64], options: &Options, warm: Option<WarmStart<'_>>) -> Result<Solution> {
    problem.validate()?;
    options.validate()?;
    let n = problem.elements;
    if states.len() != (n + 1) * NX || controls.len() != n * 2 {
        return Err(Error::invalid("states", format!("the guess must have {} states and {n} controls", n + 1)));
    }
    if !states.iter().chain(controls).all(|value| value.is_finite()) {
        return Err(Error::invalid("states", "the guess must be finite"));
    }
    let layout = Layout::new(problem);
    let Start { mut iterate, mut eval, mut nu, mut eta, mut mu } = Start::new(problem, &layout, states, controls, options, warm);
    let mut filter = Filter::new(eval.infeasibility(&iterate), options);
    let (mut iterations, mut short_steps, mut last_damping) = (0, 0, 0.0);
    let status = loop {
        let dynamics = problem.linearize(&iterate);
        let error = KktError::measure(problem, &layout, &iterate, &eval, &dynamics, &nu, eta);
        if error.converged(options) {
            break Status::Converged;
        }
        if error.acceptable(options) {
            break Status::Acceptable;
        }
        if let Some(reduced) = reduced_barrier(mu, &error, options) {
            mu = reduced;
            filter.clear();
        }
        if iterations >= options.max_iterations {
            break Status::MaxIterations;
        }
        if options.deadline.is_some_and(|deadline| Instant::now() >= deadline) {
            break Status::Deadline;
        }
        let residuals = Residuals::of(&eval, &iterate);
        let mut linearization = Linearization {
            problem,
            layout: &layout,
            options,
            iterate: &iterate,
            eval: &eval,
            dynamics: &dynamics,
            nu: &nu,
            mu,
            damping: 0.0,
        };
        let condensed = linearization.condense();
        let Some(factorization) = linearization.corrected_factorization(&condensed, &mut last_damping) else { break Status::Stalled };
        let Some(step) = linearization.solve(&factorization, &condensed, &residuals) else { break Status::Stalled };
        let search = LineSearch {
            linearization: &linearization,
            factorization: &factorization,
            condensed: &condensed,
            residuals: &residuals,
            filter: &filter,
        };
        let Some((mut trial, trial_eval, step, alpha, kind)) = search.run(step) else { break Status::Stalled };
        if kind == Acceptance::Infeasibility {
            filter.augment((eval.infeasibility(&iterate), eval.barrier(&iterate, mu)), options);
        }
        // The multipliers: the rows' by their own fraction to the boundary, each kept within a
        // factor of its central value mu / t; the dynamics' and terminal rows' by the primal step.
        let alpha_dual = fraction_to_boundary(&iterate.lambda, &step.dlambda, options.tau(mu));
        for ((lambda, dl), t) in trial.lambda.iter_mut().zip(&step.dlambda).zip(&trial.t) {
            *lambda = (*lambda + alpha_dual * dl).clamp(mu / (options.multiplier_spread * t), options.multiplier_spread * mu / t);
        }
        for (nu, new) in nu.iter_mut().zip(&step.nu) {
            *nu += (new - *nu) * alpha;
        }
        eta = [eta[0] + alpha * (step.eta[0] - eta[0]), eta[1] + alpha * (step.eta[1] - eta[1])];
        iterate = trial;
        eval = trial_eval;
        iterations += 1;
        // Steps this short, one after another, make no progress any more, at any barrier: a solve
        // that only backtracks ends, and the chain of solves goes on to the next.
        short_steps = if alpha < options.short_step { short_steps + 1 } else { 0 };
        if short_steps >= options.short_steps {
            break Status::Stalled;
        }
    };
    let cost = eval.cost - eval.penalty;
    let states = iterate.x.iter().flat_map(|x| x.iter().copied()).collect();
    let controls = iterate.u.iter().flat_map(|u| [u[0], u[1]]).collect();
    let duals = Duals {
        shape: Layout::shape(problem),
        keys: layout.keys,
        starts: layout.start,
        slacks: iterate.u.iter().map(|u| u[2]).collect(),
        lambda: iterate.lambda,
        nu,
        eta,
        mu,
    };
    Ok(Solution { status, iterations, cost, states, controls, duals })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage2::problem::tests::problem;
    use crate::stage2::problem::{clearance, MapRows, Pose};
    use crate::stage2::{Vec3, Vec5};
    use proptest::prelude::*;

    /// A straight guess from the start to the goal at constant speed, controls zero.
    fn guess(problem: &Problem) -> (Vec<f64>, Vec<f64>) {
        let n = problem.elements;
        let (gx, gy) = (problem.target[0], problem.target[1]);
        let states = (0..=n).flat_map(|k| {
            let s = k as f64 / n as f64;
            [s * gx, s * gy, 0.0, 0.5, 0.0]
        });
        (states.collect(), vec![0.0; 2 * n])
    }

    fn solved(status: Status) -> bool {
        matches!(status, Status::Converged | Status::Acceptable)
    }

    /// Solves from [`guess`] with [`settings`] and checks that the solve ended solved.
    fn solve_from_guess(problem: &Problem) -> Solution {
        let (states, controls) = guess(problem);
        let solution = solve(problem, &states, &controls, &settings(), None).unwrap();
        assert!(solved(solution.status), "{:?}", solution.status);
        solution
    }

    fn settings() -> Options {
        Options::default()
    }

    /// The largest violation of the dynamics, the bounds and the terminal rows by a solution.
    fn violation(problem: &Problem, solution: &Solution) -> f64 {
        let n = problem.elements;
        let x: Vec<Vec5> = solution.states.chunks(NX).map(Vec5::from_column_slice).collect();
        let mut worst: f64 = 0.0;
        for k in 0..n {
            let u = Vec3::new(solution.controls[2 * k], solution.controls[2 * k + 1], 0.0);
            worst = worst.max((x[k + 1] - problem.advance(&x[k], &u)).amax());
            worst = worst.max(u[0].abs() - problem.a_max).max(u[1].abs() - problem.omega_max);
        }
        for state in &x {
            worst = worst.max(state[3].abs() - problem.v_max).max(state[4].abs() - problem.phi_max);
        }
        worst.max((x[n][3] - problem.target[3]).abs()).max((x[n][4] - problem.target[4]).abs())
    }

    fn clearance_at(problem: &Problem, solution: &Solution, k: usize, obstacle: usize) -> f64 {
        let x = Vec5::from_column_slice(&solution.states[k * NX..(k + 1) * NX]);
        let at = 2 * (k * problem.obstacles + obstacle);
        let centre = [problem.positions[at], problem.positions[at + 1]];
        clearance(Pose::of(&x), problem.disc_offsets[0], centre, problem.distances[k * problem.obstacles + obstacle]).0
    }

    #[test]
    fn reaches_a_goal_in_free_space_and_keeps_every_row() {
        let problem = problem((12.0, 2.0), &[], 0.0);
        let solution = solve_from_guess(&problem);
        assert!(violation(&problem, &solution) <= settings().acceptable_primal, "violation {}", violation(&problem, &solution));
        // 12.2 m in 20 s from rest to rest is well within reach: the cost (5) vanishes.
        assert!(solution.cost < 1e-6, "cost {}", solution.cost);
        let last = &solution.states[problem.elements * NX..];
        assert!((last[0] - 12.0).abs() < 1e-3 && (last[1] - 2.0).abs() < 1e-3 && last[2].abs() < 1e-3, "{last:?}");
    }

    #[test]
    fn goes_around_an_obstacle_on_the_straight_line() {
        // A parked obstacle whose circle (with the vehicle's) covers the line to the goal.
        let problem = problem((16.0, 0.0), &[(8.0, 0.3)], 3.0);
        let solution = solve_from_guess(&problem);
        assert!(violation(&problem, &solution) <= settings().acceptable_primal);
        let worst = (1..=problem.elements).map(|k| clearance_at(&problem, &solution, k, 0)).fold(f64::INFINITY, f64::min);
        assert!(worst > -1e-6, "clearance {worst}");
        assert!(solution.cost < 1e-4, "cost {}", solution.cost);
    }

    #[test]
    fn a_goal_out_of_reach_ends_as_near_as_the_bounds_allow() {
        // 30 m in 20 s from rest to rest at 1 m/s and 0.5 m/s^2 is out of reach: at most 20 - 2 = 18 m.
        let problem = problem((30.0, 0.0), &[], 0.0);
        let solution = solve_from_guess(&problem);
        let reached = solution.states[problem.elements * NX];
        assert!((17.0..18.0 + 1e-6).contains(&reached), "reached x = {reached}");
        assert!((solution.cost - (30.0 - reached).powi(2)).abs() < 1e-3);
    }

    #[test]
    fn a_warm_start_from_the_solution_itself_needs_no_iteration_and_a_shifted_one_few() {
        let problem = problem((16.0, 0.0), &[(8.0, 0.3)], 3.0);
        let cold = solve_from_guess(&problem);
        let tiny = Options { mu_init: 1e-9, ..settings() };
        let again = solve(&problem, &cold.states, &cold.controls, &tiny, Some(WarmStart { duals: &cold.duals, shift: 0 })).unwrap();
        assert!(solved(again.status) && again.iterations == 0, "{:?} after {}", again.status, again.iterations);
        assert!((again.cost - cold.cost).abs() < 1e-9);
        // Two elements on: the vehicle starts where the plan had it at t = 1 s, the obstacle
        // parked as before.
        let shift = 2;
        let state = &cold.states[shift * NX..(shift + 1) * NX];
        let mut start = [0.0; 7];
        start[..NX].copy_from_slice(state);
        start[NX..].copy_from_slice(&cold.controls[2 * shift..2 * shift + 2]);
        let shifted = Problem { start, ..problem.clone() };
        let n = problem.elements;
        let mut states = cold.states[shift * NX..].to_vec();
        let mut controls = cold.controls[2 * shift..].to_vec();
        for _ in 0..shift {
            states.extend_from_within(n * NX - NX * shift..n * NX - NX * shift + NX);
            controls.extend([0.0, 0.0]);
        }
        let warm =
            solve(&shifted, &states, &controls, &Options { mu_init: 1e-4, ..settings() }, Some(WarmStart { duals: &cold.duals, shift }))
                .unwrap();
        let fresh = solve(&shifted, &guess(&shifted).0, &guess(&shifted).1, &settings(), None).unwrap();
        assert!(solved(warm.status) && solved(fresh.status));
        assert!(warm.iterations < fresh.iterations, "warm {} against cold {}", warm.iterations, fresh.iterations);
        assert!(violation(&shifted, &warm) <= settings().acceptable_primal);
    }

    #[test]
    fn rows_left_out_for_far_pairs_leave_the_solution_and_their_duals_start_the_full_solve() {
        // The obstacle at (8, 0.3) is on the way; the one at (30, -9) is never near it.
        let full = problem((16.0, 0.0), &[(8.0, 0.3), (30.0, -9.0)], 3.0);
        let nodes = full.elements + 1;
        let screened = Problem { node_rows: Some((0..nodes).flat_map(|_| [true, false]).collect()), ..full.clone() };
        // The far obstacle left out altogether, the near one keyed as in the full problem.
        let near = problem((16.0, 0.0), &[(8.0, 0.3)], 3.0);
        let alone = Problem { obstacle_keys: Some(vec![0]), ..near };
        let (a, b, c) = (solve_from_guess(&full), solve_from_guess(&screened), solve_from_guess(&alone));
        for other in [&b, &c] {
            assert!((a.cost - other.cost).abs() <= 1e-4 * (1.0 + a.cost), "cost {} against {}", a.cost, other.cost);
            let apart = a.states.iter().zip(&other.states).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(apart < 1e-2, "states {apart} apart");
            // From the smaller solve's solution, the full one warm-started by its duals (the rows
            // that join start on the central path) takes fewer iterations than from it cold.
            let options = Options { mu_init: 1e-4, ..settings() };
            let warm = solve(&full, &other.states, &other.controls, &options, Some(WarmStart { duals: &other.duals, shift: 0 })).unwrap();
            let cold = solve(&full, &other.states, &other.controls, &settings(), None).unwrap();
            assert!(solved(warm.status) && solved(cold.status));
            assert!(warm.iterations < cold.iterations, "warm {} against cold {}", warm.iterations, cold.iterations);
            assert!((warm.cost - a.cost).abs() <= 1e-4 * (1.0 + a.cost));
        }
        let (states, controls) = guess(&full);
        let wrong = Problem { node_rows: Some(vec![true; 3]), ..full.clone() };
        assert!(solve(&wrong, &states, &controls, &settings(), None).is_err());
        let unordered = Problem { obstacle_keys: Some(vec![1, 0]), ..full };
        assert!(solve(&unordered, &states, &controls, &settings(), None).is_err());
    }

    #[test]
    fn short_steps_in_a_row_stall_the_solve_at_any_barrier() {
        // Every step is shorter than 1.1: three in a row end the solve, at the first barrier.
        let problem = problem((16.0, 0.0), &[(8.0, 0.3)], 3.0);
        let (states, controls) = guess(&problem);
        let options = Options { short_step: 1.1, short_steps: 3, ..settings() };
        let solution = solve(&problem, &states, &controls, &options, None).unwrap();
        assert_eq!((solution.status, solution.iterations), (Status::Stalled, 3));
        assert!(solution.duals.mu > options.mu_min(), "barrier {}", solution.duals.mu);
    }

    #[test]
    fn malformed_input_is_an_error_not_a_panic() {
        let problem = problem((5.0, 0.0), &[(3.0, 0.0)], 2.0);
        let (states, controls) = guess(&problem);
        assert!(solve(&problem, &states[1..], &controls, &settings(), None).is_err());
        let mut nan = states.clone();
        nan[7] = f64::NAN;
        assert!(solve(&problem, &nan, &controls, &settings(), None).is_err());
        let short = Problem { distances: vec![2.0; 3], ..problem.clone() };
        assert!(solve(&short, &states, &controls, &settings(), None).is_err());
        let flat = Problem { elements: 1, ..problem };
        assert!(solve(&flat, &states, &controls, &settings(), None).is_err());
    }

    #[test]
    fn a_start_at_rest_on_the_map_edge_converges() {
        // G sits on the lower edge at nodes 0 to 2 whatever the controls (nearly, with RK4): hard
        // rows there would be constants, so they are kept only where the slack relaxes them.
        for slacked in [false, true] {
            let base = problem((20.0, -6.0), &[], 2.5);
            let map = base.map.map(|map| MapRows { slacked, ..map });
            let problem = Problem { start: [0.0, -10.0, 0.0, 0.0, 0.0, 0.0, 0.0], map, ..base };
            let solution = solve_from_guess(&problem);
            assert!(solved(solution.status), "{:?} after {} iterations", solution.status, solution.iterations);
            assert!(violation(&problem, &solution) <= settings().acceptable_primal);
            let lowest = solution.states.chunks(NX).map(|x| x[1] + problem.centre_offset * x[2].sin()).fold(f64::INFINITY, f64::min);
            assert!(lowest >= -10.0 - 1e-9, "G reaches y = {lowest}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Whatever the goal and the parked obstacles, the solver returns, and a converged
        /// solution keeps the dynamics, the bounds and the terminal rows.
        #[test]
        fn converged_solutions_are_feasible(
            gx in 2.0..25.0f64, gy in -6.0..6.0f64,
            parked in proptest::collection::vec((2.0..30.0f64, -8.0..8.0f64), 0..4),
        ) {
            let problem = problem((gx, gy), &parked, 2.5);
            let (states, controls) = guess(&problem);
            let solution = solve(&problem, &states, &controls, &Options { max_iterations: 150, ..settings() }, None).unwrap();
            if solved(solution.status) {
                prop_assert!(violation(&problem, &solution) < 1e-5, "violation {}", violation(&problem, &solution));
            }
            prop_assert!(solution.states.iter().all(|v| v.is_finite()));
        }
    }
}
