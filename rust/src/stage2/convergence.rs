//! How far an iterate is from a KKT point: stationarity, primal feasibility, complementarity.

use super::layout::{Evaluation, Layout};
use super::problem::Problem;
use super::riccati::Dynamics;
use super::{Iterate, Options, Vec3, Vec5, NU, NX};

/// The stationarity error of the Lagrangian at `iterate` with multipliers `nu`, `eta`.
pub(super) fn dual_infeasibility(
    problem: &Problem,
    layout: &Layout,
    iterate: &Iterate,
    eval: &Evaluation,
    dynamics: &Dynamics,
    nu: &[Vec5],
    eta: [f64; 2],
) -> f64 {
    let n = problem.elements;
    let mut worst: f64 = 0.0;
    for k in 1..=n {
        let u = (k < n).then(|| &iterate.u[k]);
        let (_, mut gradient, _) = problem.stage_cost(k, &iterate.x[k], u);
        for r in layout.stage(k) {
            layout.rows[r].add_to(&eval.rows.gradient, -iterate.lambda[r], &mut gradient);
        }
        let mut gx: Vec5 = gradient.fixed_rows::<NX>(0).into_owned();
        if k < n {
            let (a, b) = dynamics.jacobians(k);
            let gu: Vec3 = gradient.fixed_rows::<NU>(NX) + b.transpose() * nu[k];
            let free = if problem.elastic() { 3 } else { 2 };
            worst = gu.iter().take(free).fold(worst, |w, g| w.max(g.abs()));
            gx += a.transpose() * nu[k];
        } else {
            gx[3] += eta[0];
            gx[4] += eta[1];
        }
        if k > 1 {
            gx -= nu[k - 1];
            worst = worst.max(gx.amax());
        }
    }
    worst
}

/// An iterate's distance from a KKT point, measured once per iteration.
pub(super) struct KktError<'a> {
    iterate: &'a Iterate,
    /// The largest equality residual: dynamics, terminal rows, `g - t`.
    primal: f64,
    /// The largest residual of the rows and of the pose's dynamics, and of the linear rest.
    nonlinear: f64,
    linear: f64,
    /// The largest stationarity residual.
    dual: f64,
    /// The multipliers' mean size over 100, at least 1: the scale of the dual measures (IPOPT's s_d).
    scale: f64,
}

impl<'a> KktError<'a> {
    pub(super) fn measure(
        problem: &Problem,
        layout: &Layout,
        iterate: &'a Iterate,
        eval: &Evaluation,
        dynamics: &Dynamics,
        nu: &[Vec5],
        eta: [f64; 2],
    ) -> Self {
        let (nonlinear, linear) = eval.infeasibility_parts(iterate);
        let dual = dual_infeasibility(problem, layout, iterate, eval, dynamics, nu, eta);
        let multipliers: f64 = iterate.lambda.iter().sum::<f64>() + nu.iter().map(|v| v.abs().sum()).sum::<f64>();
        let scale = (multipliers / (layout.rows.len().max(1) + NX * problem.elements) as f64).max(100.0) / 100.0;
        KktError { iterate, primal: nonlinear.max(linear), nonlinear, linear, dual, scale }
    }

    /// The largest equality residual.
    pub(super) fn primal(&self) -> f64 {
        self.primal
    }

    /// The largest residual, equality or stationarity, unscaled.
    pub(super) fn largest(&self) -> f64 {
        self.primal.max(self.dual)
    }

    /// The largest `|t lambda - mu|`.
    fn complementarity(&self, mu: f64) -> f64 {
        self.iterate.t.iter().zip(&self.iterate.lambda).map(|(t, l)| (t * l - mu).abs()).fold(0.0, f64::max)
    }

    /// The error of the barrier problem at `mu`.
    pub(super) fn at(&self, mu: f64) -> f64 {
        (self.dual / self.scale).max(self.primal).max(self.complementarity(mu) / self.scale)
    }

    /// Converged: the KKT error below the tolerance, stationarity below its multiple of it.
    pub(super) fn converged(&self, options: &Options) -> bool {
        let stationarity = self.dual / (options.dual_tolerance_factor * self.scale);
        stationarity.max(self.primal).max(self.complementarity(0.0) / self.scale) <= options.tolerance
    }

    /// Acceptable: [`Options::acceptable_primal`] and its companions.
    pub(super) fn acceptable(&self, options: &Options) -> bool {
        self.nonlinear <= options.acceptable_primal.max(options.tolerance)
            && self.linear <= options.tolerance
            && self.complementarity(0.0) <= options.acceptable_complementarity * self.scale
            && self.dual <= options.acceptable_dual * self.scale
    }
}

/// IPOPT's monotone barrier update: a smaller barrier once the current one's problem is solved
/// well enough, repeatedly; `None` when the barrier stays.
pub(super) fn reduced_barrier(mu: f64, error: &KktError<'_>, options: &Options) -> Option<f64> {
    let mut reduced = mu;
    while reduced > options.mu_min() && error.at(reduced) <= options.barrier_error_factor * reduced {
        reduced = (options.barrier_linear * reduced).min(reduced.powf(options.barrier_superlinear)).max(options.mu_min());
    }
    (reduced < mu).then_some(reduced)
}
