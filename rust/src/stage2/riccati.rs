//! The Newton step: each stage's rows condensed into its Hessian, and the KKT system solved by a
//! Riccati recursion over the elements, with the two terminal rows by two more sweeps and a 2 x 2
//! system. An inertia correction (a multiple of the identity) makes the control blocks definite.

use super::bicycle::Linearized;
use super::layout::{Dependence, Evaluation, Layout, Residuals, GENERAL_SUPPORT};
use super::problem::Problem;
use super::{Iterate, Mat3, Mat35, Mat5, Mat53, Mat8, Options, Vec3, Vec5, Vec8, NU, NX, NZ};

/// The element maps' derivatives at stages 1 .. N-1 of one iterate.
pub(super) struct Dynamics {
    pub(super) stages: Vec<Linearized>,
}

impl Dynamics {
    pub(super) fn at(&self, k: usize) -> &Linearized {
        &self.stages[k - 1]
    }

    /// Stage k's Jacobians over the state and over `[a, omega, slack]` (the slack moves nothing).
    pub(super) fn jacobians(&self, k: usize) -> (Mat5, Mat53) {
        let linear = self.at(k);
        let mut b = Mat53::zeros();
        b.fixed_view_mut::<NX, 2>(0, 0).copy_from(&linear.control);
        (linear.state, b)
    }
}

/// Each stage's condensed Hessian over `[X_k, U_k]` and the cost's gradient.
pub(super) struct Condensed {
    pub(super) hessians: Vec<Mat8>,
    pub(super) cost_gradients: Vec<Vec8>,
}

/// One stage of the Riccati factorization, k = 1 .. N-1.
pub(super) struct Factor {
    pub(super) a: Mat5,
    pub(super) b: Mat53,
    pub(super) gain: Mat35,
    /// Feedforward for the main right-hand side and for each terminal row's unit gradient.
    pub(super) feedforward: [Vec3; 3],
    /// The value function at stage k + 1: its Hessian and its gradients for the three right-hand sides.
    pub(super) next_hessian: Mat5,
    pub(super) next_gradient: [Vec5; 3],
}

/// The Newton step and what the line search and the error need from it.
pub(super) struct Step {
    pub(super) dx: Vec<Vec5>,
    pub(super) du: Vec<Vec3>,
    /// The new multipliers of the dynamics (index k for element k) and of the terminal rows.
    pub(super) nu: Vec<Vec5>,
    pub(super) eta: [f64; 2],
    /// The rows' slack and multiplier steps.
    pub(super) dt: Vec<f64>,
    pub(super) dlambda: Vec<f64>,
    /// `grad F' dz` summed over the stages.
    pub(super) slope: f64,
}

pub(super) fn stacked(dx: &Vec5, du: Option<&Vec3>) -> Vec8 {
    let du = du.copied().unwrap_or_else(Vec3::zeros);
    Vec8::from_iterator(dx.iter().chain(du.iter()).copied())
}

/// What a Newton step is computed from: the iterate with its evaluation and the dynamics'
/// derivatives there, the multipliers of the dynamics, the barrier parameter and the inertia
/// correction.
pub(super) struct Linearization<'a> {
    pub(super) problem: &'a Problem,
    pub(super) layout: &'a Layout,
    pub(super) options: &'a Options,
    pub(super) iterate: &'a Iterate,
    pub(super) eval: &'a Evaluation,
    pub(super) dynamics: &'a Dynamics,
    pub(super) nu: &'a [Vec5],
    pub(super) mu: f64,
    pub(super) damping: f64,
}

impl Linearization<'_> {
    /// The Newton step for `residuals` with IPOPT's inertia correction: none if the recursion's
    /// control blocks are definite, else from a share of the `last` correction up (or the first
    /// one), a multiple more each time, until they are, or `None` past the largest. Keeps the
    /// correction it needed in `self.damping` and, if any, in `last`.
    pub(super) fn corrected_step(&mut self, condensed: &Condensed, residuals: &Residuals, last: &mut f64) -> Option<Step> {
        let options = self.options;
        self.damping = 0.0;
        let step = loop {
            match self.step(condensed, residuals) {
                Some(step) => break Some(step),
                None if self.damping < options.damping_max => {
                    self.damping = if self.damping > 0.0 {
                        self.damping * options.damping_increase
                    } else if *last > 0.0 {
                        (*last / options.damping_decrease).max(options.damping_min)
                    } else {
                        options.damping_first
                    };
                }
                None => break None,
            }
        };
        if self.damping > 0.0 {
            *last = self.damping;
        }
        step
    }

    /// Condenses the rows' barrier terms and the curvature into each stage's Hessian: the same
    /// for every inertia correction and second-order correction from this iterate.
    pub(super) fn condense(&self) -> Condensed {
        let (problem, layout, iterate) = (self.problem, self.layout, self.iterate);
        let n = problem.elements;
        let mut hessians = vec![Mat8::zeros(); n + 1];
        let mut cost_gradients = vec![Vec8::zeros(); n + 1];
        for k in 1..=n {
            let u = (k < n).then(|| &iterate.u[k]);
            let (_, gradient, diagonal) = problem.stage_cost(k, &iterate.x[k], u);
            let mut w = Mat8::from_diagonal(&diagonal);
            let stage = layout.stage(k);
            let mut curved = w.fixed_view_mut::<3, 3>(0, 0);
            let rows = &self.eval.rows;
            curved += problem.row_curvature(
                k,
                &self.eval.poses[k],
                &iterate.lambda[stage.clone()],
                &rows.gradient[layout.general(k)],
                &rows.inverse_root[layout.general(k)],
            );
            if k < n {
                // The element map is nonlinear in theta, v, phi, a and omega (z[2..7]).
                let mut nonlinear = w.fixed_view_mut::<5, 5>(2, 2);
                nonlinear += self.dynamics.at(k).curvature(&self.nu[k]);
            }
            for r in stage {
                let sigma = iterate.lambda[r] / iterate.t[r];
                match layout.rows[r] {
                    // coefficient^2 = 1
                    Dependence::Bound { index, .. } => w[(index, index)] += sigma,
                    Dependence::General { slot } => {
                        let grad = &rows.gradient[slot];
                        for &i in &GENERAL_SUPPORT {
                            for &j in &GENERAL_SUPPORT {
                                w[(i, j)] += sigma * grad[i] * grad[j];
                            }
                        }
                    }
                }
            }
            // The slack is not a variable without elastic rows, nor anywhere at the last node.
            if !problem.elastic() || k == n {
                w[(NX + 2, NX + 2)] += 1.0;
            }
            for i in 0..NZ {
                w[(i, i)] += self.options.proximal;
            }
            hessians[k] = w;
            cost_gradients[k] = gradient;
        }
        // The terminal rows fix E dx_N, so adding (rho / 2) |E dx_N - r|^2 changes no step; it lets
        // the recursion's definiteness test see the curvature those rows remove.
        for i in 0..2 {
            hessians[n][(3 + i, 3 + i)] += self.options.terminal_curvature;
        }
        Condensed { hessians, cost_gradients }
    }

    /// Solves the Newton system for `residuals` by a Riccati recursion over the condensed stages,
    /// with the inertia correction `self.damping`; `None` when a control block is not positive definite.
    pub(super) fn step(&self, condensed: &Condensed, residuals: &Residuals) -> Option<Step> {
        let (problem, layout, iterate, eval, mu) = (self.problem, self.layout, self.iterate, self.eval, self.mu);
        let n = problem.elements;
        let cost_gradients = &condensed.cost_gradients;
        // Stage k's damped Hessian and its gradient with the rows' pull.
        let stage = |k: usize| -> (Mat8, Vec8) {
            let mut q = cost_gradients[k];
            for r in layout.stage(k) {
                let (t, lambda) = (iterate.t[r], iterate.lambda[r]);
                layout.rows[r].add_to(&eval.rows.gradient, -(mu - lambda * residuals.gaps[r]) / t, &mut q);
            }
            (condensed.hessians[k] + Mat8::identity() * self.damping, q)
        };
        let (last_hessian, mut last_gradient) = stage(n);
        for i in 0..2 {
            last_gradient[3 + i] += self.options.terminal_curvature * residuals.terminal[i];
        }
        let unit = |i: usize| Vec5::ith(3 + i, 1.0);
        let mut value_hessian: Mat5 = last_hessian.fixed_view::<NX, NX>(0, 0).into();
        let mut value_gradient = [last_gradient.fixed_rows::<NX>(0).into_owned(), unit(0), unit(1)];
        let mut factors: Vec<Factor> = Vec::with_capacity(n);
        for k in (1..n).rev() {
            let (a, b) = self.dynamics.jacobians(k);
            let (w, q_k) = stage(k);
            let q: Mat5 = w.fixed_view::<NX, NX>(0, 0).into();
            let s: Mat35 = w.fixed_view::<NU, NX>(NX, 0).into();
            let r: Mat3 = w.fixed_view::<NU, NU>(NX, NX).into();
            let pb = value_hessian * b;
            let r_bar = r + b.transpose() * pb;
            let s_bar = s + pb.transpose() * a;
            let chol = r_bar.cholesky()?;
            let gain = -chol.solve(&s_bar);
            let mut feedforward = [Vec3::zeros(); 3];
            let mut gradient = [Vec5::zeros(); 3];
            for i in 0..3 {
                // X_k+1 = f + A dx + B du - defect: the defect enters the main right-hand side only.
                let (shifted, r_vec, q_vec) = if i == 0 {
                    (
                        value_gradient[0] - value_hessian * residuals.defects[k],
                        q_k.fixed_rows::<NU>(NX).into_owned(),
                        q_k.fixed_rows::<NX>(0).into_owned(),
                    )
                } else {
                    (value_gradient[i], Vec3::zeros(), Vec5::zeros())
                };
                feedforward[i] = -chol.solve(&(r_vec + b.transpose() * shifted));
                gradient[i] = q_vec + a.transpose() * shifted + s_bar.transpose() * feedforward[i];
            }
            let hessian = q + a.transpose() * value_hessian * a + s_bar.transpose() * gain;
            factors.push(Factor { a, b, gain, feedforward, next_hessian: value_hessian, next_gradient: value_gradient });
            value_hessian = (hessian + hessian.transpose()) * 0.5;
            value_gradient = gradient;
        }
        factors.reverse();
        let forward = |weights: [f64; 3]| -> (Vec<Vec5>, Vec<Vec3>) {
            let mut dx = vec![Vec5::zeros(); n + 1];
            let mut du = vec![Vec3::zeros(); n];
            for k in 1..n {
                let f = &factors[k - 1];
                let feedforward = f.feedforward[0] * weights[0] + f.feedforward[1] * weights[1] + f.feedforward[2] * weights[2];
                du[k] = f.gain * dx[k] + feedforward;
                dx[k + 1] = f.a * dx[k] + f.b * du[k] - residuals.defects[k] * weights[0];
            }
            (dx, du)
        };
        // The step is linear in the terminal rows' multipliers eta: two more sweeps and a 2 x 2
        // system give the eta whose step satisfies their linearization.
        let (dx0, _) = forward([1.0, 0.0, 0.0]);
        let (dx1, _) = forward([0.0, 1.0, 0.0]);
        let (dx2, _) = forward([0.0, 0.0, 1.0]);
        let m = nalgebra::Matrix2::new(dx1[n][3], dx2[n][3], dx1[n][4], dx2[n][4]);
        let rhs = nalgebra::Vector2::new(-residuals.terminal[0] - dx0[n][3], -residuals.terminal[1] - dx0[n][4]);
        let eta = m.lu().solve(&rhs)?;
        let (dx, du) = forward([1.0, eta[0], eta[1]]);
        let mut nu = vec![Vec5::zeros(); n];
        for k in 1..n {
            let f = &factors[k - 1];
            nu[k] = f.next_hessian * dx[k + 1] + f.next_gradient[0] + f.next_gradient[1] * eta[0] + f.next_gradient[2] * eta[1];
        }
        let mut slope = 0.0;
        let mut dt = vec![0.0; layout.rows.len()];
        let mut dlambda = vec![0.0; layout.rows.len()];
        for k in 1..=n {
            let z = stacked(&dx[k], (k < n).then(|| &du[k]));
            slope += cost_gradients[k].dot(&z);
            for r in layout.stage(k) {
                let (t, lambda) = (iterate.t[r], iterate.lambda[r]);
                let change = layout.rows[r].dot(&eval.rows.gradient, &z) + residuals.gaps[r];
                dt[r] = change;
                dlambda[r] = (mu - lambda * t - lambda * change) / t;
            }
        }
        Some(Step { dx, du, nu, eta: [eta[0], eta[1]], dt, dlambda, slope })
    }
}
