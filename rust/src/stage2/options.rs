//! Every tunable of the interior-point solver, with its meaning and its default.

use std::time::Instant;

use crate::error::{Error, Result};

/// How a solve runs. The defaults are IPOPT's where the method is IPOPT's (filter line search,
/// barrier update, inertia correction) and were chosen on the Table II cases elsewhere
/// (`docs/benchmarks.md` gives the figures).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// The most Newton iterations a solve takes (> 0). Default 300.
    pub max_iterations: usize,
    /// The solve converges when the scaled KKT error is below this (> 0). Default 1e-6.
    pub tolerance: f64,
    /// The barrier parameter a cold start begins with (> 0). Default 0.1.
    pub mu_init: f64,
    /// The instant the solve stops at, before its next iteration, if any.
    pub deadline: Option<Instant>,

    /// Convergence: the stationarity error allowed, as a multiple of `tolerance`. The Lagrangian's
    /// gradient carries the elastic penalty's 1e3 per metre, against which 1e-6 is rounding.
    /// Default 100.
    pub dual_tolerance_factor: f64,
    /// An iterate ends the solve as acceptable (IPOPT's acceptable level; the verifier still
    /// checks the plan) when the rows and the pose's dynamics hold to `acceptable_primal` (m), the
    /// linear rest (v and phi dynamics, terminal rows) to `tolerance`, and complementarity and
    /// stationarity to these multiples of the multipliers' scale. The first such iterate ends it,
    /// where IPOPT waits for 15 in a row. Defaults 1e-5 (a tenth of what the verifier allows an
    /// element's motion), 1e-4 and 1e-2.
    pub acceptable_primal: f64,
    pub acceptable_complementarity: f64,
    pub acceptable_dual: f64,
    /// The solve has stalled after this many steps in a row shorter than `short_step`, at any
    /// barrier (a solve that only backtracks makes no progress). Defaults 10 and 0.01.
    pub short_steps: usize,
    pub short_step: f64,

    /// Barrier update (IPOPT's monotone rule): once the barrier problem's error is below
    /// `barrier_error_factor` times the barrier, it becomes `min(barrier_linear * mu,
    /// mu^barrier_superlinear)`, and never less than a tenth of `tolerance`. Defaults 10, 0.2, 1.5.
    pub barrier_error_factor: f64,
    pub barrier_linear: f64,
    pub barrier_superlinear: f64,
    /// The fraction-to-boundary rule keeps slacks and multipliers at least `1 - tau` of their
    /// value with `tau = max(fraction_to_boundary, 1 - mu)`. Default 0.99.
    pub fraction_to_boundary: f64,
    /// Each multiplier stays within this factor of its central value `mu / t`. Default 1e10.
    pub multiplier_spread: f64,

    /// Inertia correction (IPOPT's): where a control block of the recursion is not positive
    /// definite, the Hessian gains `damping * I`, first `damping_first` (or a
    /// `1 / damping_decrease` share of the last correction, at least `damping_min`), then
    /// `damping_increase` times more each time, up to `damping_max`, after which the step fails.
    /// Defaults 1e-4, 3, 1e-12, 8 and 1e8.
    pub damping_first: f64,
    pub damping_decrease: f64,
    pub damping_min: f64,
    pub damping_increase: f64,
    pub damping_max: f64,
    /// Added to every variable's curvature: keeps steps bounded along directions nothing curves,
    /// such as the heading of a vehicle at rest once the barrier's curvature has faded.
    /// Default 1e-6.
    pub proximal: f64,
    /// Curvature added on the terminal rows' variables `v_N`, `phi_N`; those rows fix the step
    /// there, so it changes no step, but lets the recursion's definiteness test see the curvature
    /// the rows remove. Default 1e3.
    pub terminal_curvature: f64,

    /// Filter line search (Wachter and Biegler 2006): margins `gamma_theta`, `gamma_phi` (1e-5,
    /// 1e-5), the Armijo factor `armijo` (1e-4), the switching condition
    /// `alpha (-slope)^switching_objective > theta^switching_infeasibility` (2.3, 1.1), the filter's
    /// ceiling and the infeasibility below which the objective rules, as multiples of the first
    /// iterate's infeasibility (at least 1): `theta_max_factor` 1e4, `theta_min_factor` 1e-4.
    pub gamma_theta: f64,
    pub gamma_phi: f64,
    pub armijo: f64,
    pub switching_objective: f64,
    pub switching_infeasibility: f64,
    pub theta_max_factor: f64,
    pub theta_min_factor: f64,
    /// Up to `second_order_corrections` (4) corrections of a full step that raised the
    /// infeasibility, while each cuts it below `correction_progress` (0.99) of the last; then
    /// backtracking by `backtrack` (0.5) down to steps of `min_step` (1e-12).
    pub second_order_corrections: usize,
    pub correction_progress: f64,
    pub backtrack: f64,
    pub min_step: f64,

    /// A cold start puts the guess's speeds, steering angles and controls within this share of
    /// their bounds (0.99), each stage's elastic slack `slack_init` (0.01 m) above its deepest
    /// overlap, and each row's slack at least `slack_floor` (0.01).
    pub bound_push: f64,
    pub slack_init: f64,
    pub slack_floor: f64,
    /// A cold start's multiplier of each bound row (speed, steering, controls, elastic slack),
    /// 1 as IPOPT's `bound_mult_init_val`: on the central path, `mu / t`, a bound the guess nearly
    /// reaches takes a large multiplier, and the first steps are cut short. Clearance and map rows
    /// start on the central path.
    pub bound_multiplier_init: f64,
    /// A warm start's share of the bounds (1 - 1e-9: a solution holds them to rounding), each
    /// row's least slack `warm_floor` (1e-8, its value however small), the most a row's
    /// complementarity may exceed the previous barrier by, `warm_complementarity` (1), and the
    /// value below which a row counts as still on its bound, `warm_active` (1e-4), whose slack may
    /// then go down to `warm_active_floor` (1e-14).
    pub warm_bound_push: f64,
    pub warm_floor: f64,
    pub warm_complementarity: f64,
    pub warm_active: f64,
    pub warm_active_floor: f64,
    /// A warm start's barrier starts no smaller than its point's infeasibility, up to this
    /// (0.1): from a shifted plan the new predictions put inside an obstacle, a small barrier pins
    /// the rows to their bounds.
    pub warm_mu_infeasible: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            max_iterations: 300,
            tolerance: 1e-6,
            mu_init: 0.1,
            deadline: None,
            dual_tolerance_factor: 100.0,
            acceptable_primal: 1e-5,
            acceptable_complementarity: 1e-4,
            acceptable_dual: 1e-2,
            short_steps: 10,
            short_step: 1e-2,
            barrier_error_factor: 10.0,
            barrier_linear: 0.2,
            barrier_superlinear: 1.5,
            fraction_to_boundary: 0.99,
            multiplier_spread: 1e10,
            damping_first: 1e-4,
            damping_decrease: 3.0,
            damping_min: 1e-12,
            damping_increase: 8.0,
            damping_max: 1e8,
            proximal: 1e-6,
            terminal_curvature: 1e3,
            gamma_theta: 1e-5,
            gamma_phi: 1e-5,
            armijo: 1e-4,
            switching_objective: 2.3,
            switching_infeasibility: 1.1,
            theta_max_factor: 1e4,
            theta_min_factor: 1e-4,
            second_order_corrections: 4,
            correction_progress: 0.99,
            backtrack: 0.5,
            min_step: 1e-12,
            bound_push: 0.99,
            slack_init: 0.01,
            slack_floor: 0.01,
            bound_multiplier_init: 1.0,
            warm_bound_push: 1.0 - 1e-9,
            warm_floor: 1e-8,
            warm_complementarity: 1.0,
            warm_active: 1e-4,
            warm_active_floor: 1e-14,
            warm_mu_infeasible: 0.1,
        }
    }
}

impl Options {
    /// Rejects options a solve cannot run with, naming the field.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("tolerance", self.tolerance),
            ("mu_init", self.mu_init),
            ("dual_tolerance_factor", self.dual_tolerance_factor),
            ("acceptable_primal", self.acceptable_primal),
            ("acceptable_complementarity", self.acceptable_complementarity),
            ("acceptable_dual", self.acceptable_dual),
            ("barrier_error_factor", self.barrier_error_factor),
            ("multiplier_spread", self.multiplier_spread),
            ("damping_first", self.damping_first),
            ("damping_min", self.damping_min),
            ("damping_max", self.damping_max),
            ("theta_max_factor", self.theta_max_factor),
            ("theta_min_factor", self.theta_min_factor),
            ("bound_push", self.bound_push),
            ("slack_floor", self.slack_floor),
            ("bound_multiplier_init", self.bound_multiplier_init),
            ("warm_bound_push", self.warm_bound_push),
            ("warm_floor", self.warm_floor),
            ("warm_complementarity", self.warm_complementarity),
            ("warm_active_floor", self.warm_active_floor),
            ("min_step", self.min_step),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::invalid(field, format!("must be finite and > 0, got {value}")));
            }
        }
        let shares = [
            ("barrier_linear", self.barrier_linear),
            ("fraction_to_boundary", self.fraction_to_boundary),
            ("backtrack", self.backtrack),
            ("correction_progress", self.correction_progress),
            ("armijo", self.armijo),
        ];
        for (field, value) in shares {
            if !(value > 0.0 && value < 1.0) {
                return Err(Error::invalid(field, format!("must lie in (0, 1), got {value}")));
            }
        }
        if !(self.barrier_superlinear > 1.0 && self.damping_increase > 1.0 && self.damping_decrease > 1.0) {
            return Err(Error::invalid("barrier_superlinear", "barrier_superlinear, damping_increase and damping_decrease must exceed 1"));
        }
        Ok(())
    }

    /// The smallest barrier parameter: a tenth of the tolerance.
    pub fn mu_min(&self) -> f64 {
        self.tolerance / 10.0
    }

    /// `tau` of the fraction-to-boundary rule at barrier `mu`.
    pub fn tau(&self, mu: f64) -> f64 {
        (1.0 - mu).max(self.fraction_to_boundary)
    }
}
