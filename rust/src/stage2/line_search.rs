//! The globalization: IPOPT's filter test and a backtracking line search with second-order
//! corrections, and the fraction-to-boundary rule that keeps slacks and multipliers positive.

use super::layout::{Evaluation, Residuals};
use super::riccati::{Condensed, Factorization, Linearization, Step};
use super::{Iterate, Options};

/// The largest step in (0, 1] that keeps every entry of `values + alpha * steps` at least
/// `1 - tau` of its value.
pub(super) fn fraction_to_boundary(values: &[f64], steps: &[f64], tau: f64) -> f64 {
    values.iter().zip(steps).filter(|(_, step)| **step < 0.0).fold(1.0, |alpha: f64, (value, step)| alpha.min(-tau * value / step))
}

#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Acceptance {
    /// The barrier objective fell enough along a descent direction: the filter stays as it is.
    Objective,
    /// The infeasibility or the objective fell enough against the current iterate.
    Infeasibility,
}

/// IPOPT's filter (Wachter and Biegler 2006): the pairs (infeasibility, barrier objective) a
/// trial point must improve on, and the infeasibility ceiling and floor of the test.
pub(super) struct Filter {
    entries: Vec<(f64, f64)>,
    theta_max: f64,
    theta_min: f64,
}

impl Filter {
    /// An empty filter for a solve whose first iterate has infeasibility `first`.
    pub(super) fn new(first: f64, options: &Options) -> Self {
        let scale = first.max(1.0);
        Filter { entries: Vec::new(), theta_max: options.theta_max_factor * scale, theta_min: options.theta_min_factor * scale }
    }

    pub(super) fn clear(&mut self) {
        self.entries.clear();
    }

    /// Adds the point `(theta, phi)` a step left with an infeasibility-type acceptance, less the margins.
    pub(super) fn augment(&mut self, (theta, phi): (f64, f64), options: &Options) {
        self.entries.push(((1.0 - options.gamma_theta) * theta, phi - options.gamma_phi * theta));
    }

    /// The filter test for a trial point `(theta, phi)` reached with step `alpha` from `current`,
    /// whose barrier slope along the step is `slope`.
    fn accepts(&self, options: &Options, current: (f64, f64), trial: (f64, f64), alpha: f64, slope: f64) -> Option<Acceptance> {
        let (theta0, phi0) = current;
        let (theta, phi) = trial;
        if !(theta.is_finite() && phi.is_finite()) || theta > self.theta_max {
            return None;
        }
        if self.entries.iter().any(|&(t, p)| theta >= t && phi >= p) {
            return None;
        }
        let switching = slope < 0.0 && alpha * (-slope).powf(options.switching_objective) > theta0.powf(options.switching_infeasibility);
        let armijo = phi <= phi0 + options.armijo * alpha * slope;
        if theta0 <= self.theta_min && switching {
            return armijo.then_some(Acceptance::Objective);
        }
        if theta <= (1.0 - options.gamma_theta) * theta0 || phi <= phi0 - options.gamma_phi * theta0 {
            // A descent step that lowered the objective leaves the filter alone, as IPOPT's f-type steps do.
            return Some(if switching && armijo { Acceptance::Objective } else { Acceptance::Infeasibility });
        }
        None
    }
}

/// A backtracking filter line search from one iterate along a Newton step, with IPOPT's
/// second-order corrections when the full step raises the infeasibility.
pub(super) struct LineSearch<'a> {
    pub(super) linearization: &'a Linearization<'a>,
    pub(super) factorization: &'a Factorization,
    pub(super) condensed: &'a Condensed,
    pub(super) residuals: &'a Residuals,
    pub(super) filter: &'a Filter,
}

impl LineSearch<'_> {
    pub(super) fn advanced(&self, step: &Step, alpha: f64) -> (Iterate, Evaluation) {
        let (problem, iterate) = (self.linearization.problem, self.linearization.iterate);
        let mut trial = iterate.clone();
        let n = problem.elements;
        for k in 1..=n {
            trial.x[k] += step.dx[k] * alpha;
            if k < n {
                trial.u[k] += step.du[k] * alpha;
            }
        }
        for (t, dt) in trial.t.iter_mut().zip(&step.dt) {
            *t += alpha * dt;
        }
        trial.slacks_changed();
        let eval = Evaluation::new(problem, self.linearization.layout, &trial);
        (trial, eval)
    }

    pub(super) fn run(&self, step: Step) -> Option<(Iterate, Evaluation, Step, f64, Acceptance)> {
        let Linearization { iterate, eval, mu, options, .. } = *self.linearization;
        let tau = options.tau(mu);
        let current = (eval.infeasibility(iterate), eval.barrier(iterate, mu));
        let slope = step.slope - mu * iterate.t.iter().zip(&step.dt).map(|(t, dt)| dt / t).sum::<f64>();
        let test = |trial: &Iterate, eval: &Evaluation, alpha: f64| {
            let point = (eval.infeasibility(trial), eval.barrier(trial, mu));
            (self.filter.accepts(options, current, point, alpha, slope), point.0)
        };
        let mut alpha = fraction_to_boundary(&iterate.t, &step.dt, tau);
        let (trial, trial_eval) = self.advanced(&step, alpha);
        let (verdict, theta) = test(&trial, &trial_eval, alpha);
        if let Some(kind) = verdict {
            return Some((trial, trial_eval, step, alpha, kind));
        }
        if theta >= current.0 {
            let mut rhs = self.residuals.blend(alpha, &Residuals::of(&trial_eval, &trial));
            let mut previous = current.0;
            for _ in 0..options.second_order_corrections {
                let correction = self.linearization.solve(self.factorization, self.condensed, &rhs)?;
                let reach = fraction_to_boundary(&iterate.t, &correction.dt, tau);
                let (trial, trial_eval) = self.advanced(&correction, reach);
                let (verdict, theta) = test(&trial, &trial_eval, alpha);
                if let Some(kind) = verdict {
                    return Some((trial, trial_eval, correction, reach, kind));
                }
                if theta > options.correction_progress * previous {
                    break;
                }
                previous = theta;
                rhs = rhs.blend(reach, &Residuals::of(&trial_eval, &trial));
            }
        }
        while alpha > options.min_step {
            alpha *= options.backtrack;
            let (trial, trial_eval) = self.advanced(&step, alpha);
            if let (Some(kind), _) = test(&trial, &trial_eval, alpha) {
                return Some((trial, trial_eval, step, alpha, kind));
            }
        }
        None
    }
}
