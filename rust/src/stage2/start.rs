//! How a solve starts: from a guess of the states and controls (cold), or also from a previous
//! solution's slacks and multipliers shifted in time (warm), which a solve returns for that.

use super::convergence::KktError;
use super::layout::{Dependence, Evaluation, Layout, RowKey};
use super::problem::Problem;
use super::{Iterate, Options, Vec3, Vec5, NX};

/// The solver's own variables at a solution besides the states and controls: each element's
/// elastic slack, each row's multiplier with the row's key and where each stage's rows start,
/// the multipliers of the dynamics and of the terminal rows, and the barrier parameter. A later
/// solve with the same elements and discs, shifted in time or not, starts from them
/// ([`WarmStart`]): each of its rows from the multiplier of the row with its key, if any.
#[derive(Clone, Debug)]
pub struct Duals {
    pub(super) shape: [usize; 2],
    pub(super) keys: Vec<RowKey>,
    pub(super) starts: Vec<usize>,
    pub(super) slacks: Vec<f64>,
    pub(super) lambda: Vec<f64>,
    pub(super) nu: Vec<Vec5>,
    pub(super) eta: [f64; 2],
    pub(super) mu: f64,
}

/// Start the duals from a previous solution `shift` elements earlier.
#[derive(Clone, Copy, Debug)]
pub struct WarmStart<'a> {
    pub duals: &'a Duals,
    pub shift: usize,
}

/// Copies a previous solution's duals, `warm.shift` elements on, into the iterate: stage k takes
/// the multipliers of stage k + shift's rows (the last element's past the end of the old horizon,
/// the last node its own) by their keys, both stages' rows in increasing order of them. Returns
/// the barrier parameter the previous solve ended with and which rows took a multiplier.
// k indexes the stages of the rows, the slacks and the dynamics multipliers alike.
#[allow(clippy::needless_range_loop)]
fn copy_duals(
    problem: &Problem,
    layout: &Layout,
    iterate: &mut Iterate,
    nu: &mut [Vec5],
    eta: &mut [f64; 2],
    warm: WarmStart<'_>,
) -> (f64, Vec<bool>) {
    let (n, old) = (problem.elements, warm.duals);
    let mut copied = vec![false; layout.rows.len()];
    for k in 1..=n {
        let source = if k == n { n } else { (k + warm.shift).min(n - 1) };
        let (mut from, end) = (old.starts[source], old.starts[source + 1]);
        for r in layout.stage(k) {
            while from < end && old.keys[from] < layout.keys[r] {
                from += 1;
            }
            if from < end && old.keys[from] == layout.keys[r] {
                iterate.lambda[r] = old.lambda[from];
                copied[r] = true;
            }
        }
        if k < n {
            iterate.u[k][2] = old.slacks[source].max(0.0);
            nu[k] = old.nu[source];
        }
    }
    *eta = old.eta;
    (old.mu, copied)
}

/// The first iterate of a solve, with its evaluation, the dynamics' and terminal rows'
/// multipliers and the barrier parameter.
pub(super) struct Start {
    pub(super) iterate: Iterate,
    pub(super) eval: Evaluation,
    pub(super) nu: Vec<Vec5>,
    pub(super) eta: [f64; 2],
    pub(super) mu: f64,
}

impl Start {
    /// From the guess `states` and `controls` (checked by the caller), and the duals of `warm` if
    /// they fit the problem's shape.
    pub(super) fn new(
        problem: &Problem,
        layout: &Layout,
        states: &[f64],
        controls: &[f64],
        options: &Options,
        warm: Option<WarmStart<'_>>,
    ) -> Self {
        let n = problem.elements;
        let warm = warm.filter(|warm| warm.duals.shape == Layout::shape(problem));
        // A warm start comes from a solution whose bounds hold to rounding: it stays where it is.
        let inside = if warm.is_some() { options.warm_bound_push } else { options.bound_push };
        let push = |value: f64, bound: f64| value.clamp(-inside * bound, inside * bound);
        let start = &problem.start;
        let mut x: Vec<Vec5> = (0..=n).map(|k| Vec5::from_column_slice(&states[k * NX..(k + 1) * NX])).collect();
        let mut u: Vec<Vec3> =
            (0..n).map(|k| Vec3::new(push(controls[2 * k], problem.a_max), push(controls[2 * k + 1], problem.omega_max), 0.0)).collect();
        x[0] = Vec5::from_column_slice(&start[..NX]);
        u[0] = Vec3::new(start[5], start[6], 0.0);
        x[1] = problem.advance(&x[0], &u[0]);
        for state in x.iter_mut().skip(2) {
            state[3] = push(state[3], problem.v_max);
            state[4] = push(state[4], problem.phi_max);
        }
        let mut iterate = Iterate { x, u, t: Vec::new(), lambda: vec![0.0; layout.rows.len()], log_t: 0.0 };
        let (mut nu, mut eta) = (vec![Vec5::zeros(); n], [0.0; 2]);
        let copied = warm.map(|warm| copy_duals(problem, layout, &mut iterate, &mut nu, &mut eta, warm));
        let mut eval = Evaluation::new(problem, layout, &iterate);
        let mut mu = options.mu_init;
        match copied {
            None => {
                if problem.elastic() {
                    // Each stage's slack starts just above its deepest overlap, so that its rows start feasible.
                    for k in 1..n {
                        let clearances = problem.clearance_count(k);
                        let deepest =
                            eval.rows.value[layout.start[k]..layout.start[k] + clearances].iter().fold(0.0_f64, |worst, g| worst.min(*g));
                        iterate.u[k][2] = options.slack_init - deepest;
                    }
                    eval = Evaluation::new(problem, layout, &iterate);
                }
                iterate.t = eval.rows.value.iter().map(|g| g.max(options.slack_floor)).collect();
                iterate.lambda = iterate
                    .t
                    .iter()
                    .zip(&layout.rows)
                    .map(|(t, row)| match row {
                        Dependence::Bound { .. } => options.bound_multiplier_init,
                        Dependence::General { .. } => mu / t,
                    })
                    .collect();
            }
            Some((previous_mu, copied)) => {
                iterate.t = eval.rows.value.iter().map(|g| g.max(options.warm_floor)).collect();
                let most = options.warm_complementarity * previous_mu;
                for (((t, lambda), &g), copied) in iterate.t.iter_mut().zip(iterate.lambda.iter_mut()).zip(&eval.rows.value).zip(copied) {
                    if !copied {
                        *lambda = mu / *t;
                    } else if *t * *lambda > most {
                        // A row still on its bound keeps its multiplier and takes a slack that fits it,
                        // a row the shift moved off its bound a multiplier that fits its slack.
                        if g <= options.warm_active {
                            *t = (most / *lambda).max(options.warm_active_floor);
                        } else {
                            *lambda = most / *t;
                        }
                    }
                }
                // Where the shift left the previous solution optimal the barrier carries on from where
                // it ended; the further from stationary, the larger it starts, up to `mu_init`, and the
                // further from feasible, up to `warm_mu_infeasible`.
                let error = KktError::measure(problem, layout, &iterate, &eval, &problem.linearize(&iterate), &nu, eta);
                mu = error.largest().min(mu).max(previous_mu).max(error.primal().min(options.warm_mu_infeasible));
            }
        }
        iterate.slacks_changed();
        Start { iterate, eval, nu, eta, mu }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage2::problem::tests::problem;

    #[test]
    fn a_cold_start_gives_bound_rows_the_set_multiplier_and_other_rows_the_central_one() {
        let problem = problem((16.0, 0.0), &[(8.0, 0.3)], 3.0);
        let layout = Layout::new(&problem);
        let n = problem.elements;
        let states: Vec<f64> = (0..=n).flat_map(|k| [16.0 * k as f64 / n as f64, 0.0, 0.0, 0.5, 0.0]).collect();
        let options = Options { bound_multiplier_init: 0.7, ..Options::default() };
        let start = Start::new(&problem, &layout, &states, &vec![0.0; 2 * n], &options, None);
        let (mut bounds, mut general) = (0, 0);
        for ((row, lambda), t) in layout.rows.iter().zip(&start.iterate.lambda).zip(&start.iterate.t) {
            match row {
                Dependence::Bound { .. } => {
                    bounds += 1;
                    assert_eq!(*lambda, 0.7);
                }
                Dependence::General { .. } => {
                    general += 1;
                    assert!((lambda * t - start.mu).abs() <= 1e-12 * start.mu, "t {t} lambda {lambda}");
                }
            }
        }
        assert!(bounds > 0 && general > 0, "{bounds} bound rows, {general} general rows");
    }
}
