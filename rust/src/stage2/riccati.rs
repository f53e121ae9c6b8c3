//! The Newton step: each stage's rows condensed into its Hessian, the KKT matrix factorized by a
//! Riccati recursion over the elements (with the two terminal rows' unit right-hand sides swept
//! once), and each right-hand side of that matrix (the Newton step, its second-order
//! corrections) solved by one backward and one forward sweep and a 2 x 2 system. An inertia
//! correction (a multiple of the identity) makes the control blocks definite.

use std::ops::AddAssign;

use nalgebra::SMatrix;

use super::bicycle::Linearized;
use super::layout::{Dependence, Evaluation, Layout, Residuals, GENERAL_SUPPORT};
use super::problem::Problem;
use super::{Iterate, Mat3, Mat35, Mat5, Mat53, Mat8, Options, Vec3, Vec5, Vec8, NU, NX, NZ};

/// The pairs `(a, b)`, `a <= b`, of [`GENERAL_SUPPORT`]'s entries: the upper triangle of the
/// general rows' block of a stage's Hessian.
const SUPPORT_PAIRS: [(usize, usize); 10] = [(0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3)];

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

/// An element map's state Jacobian, the identity but for its block of rows x, y, theta and
/// columns theta, v, phi (how the pose moves with the heading, the speed and the steering): the
/// products the recursion takes of it touch that block only.
#[derive(Clone, Copy)]
struct StateJacobianBlock {
    /// `A - I` on rows 0..3 and columns 2..5.
    block: Mat3,
}

impl StateJacobianBlock {
    fn of(a: &Mat5) -> Self {
        let mut block: Mat3 = a.fixed_view::<3, 3>(0, 2).into();
        block[(2, 0)] -= 1.0;
        debug_assert!((a - Mat5::identity()).iter().enumerate().all(|(at, v)| {
            let (row, column) = (at % NX, at / NX);
            (row < 3 && column >= 2) || *v == 0.0
        }));
        StateJacobianBlock { block }
    }

    /// `A x`.
    fn apply(&self, x: &Vec5) -> Vec5 {
        let mut out = *x;
        let moved = self.block * x.fixed_rows::<3>(2);
        out.fixed_rows_mut::<3>(0).add_assign(&moved);
        out
    }

    /// `A' x`.
    fn apply_transpose(&self, x: &Vec5) -> Vec5 {
        let mut out = *x;
        let moved = self.block.transpose() * x.fixed_rows::<3>(0);
        out.fixed_rows_mut::<3>(2).add_assign(&moved);
        out
    }

    /// `M A` for a matrix `m` of five columns.
    fn right_of<const R: usize>(&self, m: &SMatrix<f64, R, NX>) -> SMatrix<f64, R, NX> {
        let mut out = *m;
        let moved = m.fixed_columns::<3>(0) * self.block;
        out.fixed_columns_mut::<3>(2).add_assign(&moved);
        out
    }

    /// `A' P A` for a symmetric `p`: `P + E' P + P E + E' P E` with `E = A - I`.
    fn congruence(&self, p: &Mat5) -> Mat5 {
        let pe: SMatrix<f64, NX, 3> = p.fixed_columns::<3>(0) * self.block;
        let mut out = *p;
        out.fixed_columns_mut::<3>(2).add_assign(&pe);
        out.fixed_rows_mut::<3>(2).add_assign(&pe.transpose());
        let inner = self.block.transpose() * pe.fixed_rows::<3>(0);
        out.fixed_view_mut::<3, 3>(2, 2).add_assign(&inner);
        out
    }
}

/// An element map's Jacobian over `[a, omega, slack]`: how x, y and theta move with the controls
/// (its 3 x 2 block), v and phi with their rates over the element's `step`, nothing with the
/// slack; the products the recursion takes of it touch those entries only.
#[derive(Clone, Copy)]
struct ControlJacobianBlock {
    block: SMatrix<f64, 3, 2>,
    step: f64,
}

impl ControlJacobianBlock {
    fn of(b: &Mat53) -> Self {
        let step = b[(3, 0)];
        debug_assert!(b[(4, 1)] == step && b[(3, 1)] == 0.0 && b[(4, 0)] == 0.0 && b.column(2).iter().all(|v| *v == 0.0));
        ControlJacobianBlock { block: b.fixed_view::<3, 2>(0, 0).into(), step }
    }

    /// `B u`.
    fn apply(&self, u: &Vec3) -> Vec5 {
        let pose = self.block * u.fixed_rows::<2>(0);
        Vec5::new(pose[0], pose[1], pose[2], self.step * u[0], self.step * u[1])
    }

    /// `B' x`.
    fn apply_transpose(&self, x: &Vec5) -> Vec3 {
        let controls = self.block.transpose() * x.fixed_rows::<3>(0) + x.fixed_rows::<2>(3) * self.step;
        Vec3::new(controls[0], controls[1], 0.0)
    }

    /// `P B` for a matrix `p` of five rows and columns.
    fn right_of(&self, p: &Mat5) -> Mat53 {
        let mut out = Mat53::zeros();
        let controls = p.fixed_columns::<3>(0) * self.block + p.fixed_columns::<2>(3) * self.step;
        out.fixed_columns_mut::<2>(0).copy_from(&controls);
        out
    }

    /// `B' M` for a matrix `m` of five rows and three columns.
    fn left_of(&self, m: &Mat53) -> Mat3 {
        let mut out = Mat3::zeros();
        let controls = self.block.transpose() * m.fixed_rows::<3>(0) + m.fixed_rows::<2>(3) * self.step;
        out.fixed_rows_mut::<2>(0).copy_from(&controls);
        out
    }
}

/// Each stage's condensed Hessian over `[X_k, U_k]` and the cost's gradient.
pub(super) struct Condensed {
    pub(super) hessians: Vec<Mat8>,
    pub(super) cost_gradients: Vec<Vec8>,
}

/// One stage of the Riccati factorization, k = 1 .. N-1: what solving for any right-hand side needs.
struct Factor {
    a: StateJacobianBlock,
    b: ControlJacobianBlock,
    gain: Mat35,
    /// The Cholesky factor of the control block `R + B' P B`.
    control: nalgebra::Cholesky<f64, nalgebra::Const<NU>>,
    s_bar: Mat35,
    /// The value function's Hessian at stage k + 1 and its gradients for each terminal row's unit
    /// gradient there, with the feedforward those give at stage k.
    next_hessian: Mat5,
    next_units: [Vec5; 2],
    unit_feedforward: [Vec3; 2],
}

/// The KKT matrix of one iterate, barrier and inertia correction factorized: the Riccati factors
/// and the steps the two terminal rows' unit right-hand sides give, which every right-hand side
/// of this matrix (the Newton step, its second-order corrections) reuses.
pub(super) struct Factorization {
    factors: Vec<Factor>,
    /// The state steps of each terminal row's unit right-hand side, and their controls.
    unit_dx: [Vec<Vec5>; 2],
    unit_du: [Vec<Vec3>; 2],
    /// How the terminal rows' values at N move with their multipliers: the 2 x 2 system's matrix.
    terminal: nalgebra::LU<f64, nalgebra::U2, nalgebra::U2>,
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
    /// Factorizes the KKT matrix with IPOPT's inertia correction: none if the recursion's control
    /// blocks are definite, else from a share of the `last` correction up (or the first one), a
    /// multiple more each time, until they are, or `None` past the largest. Keeps the correction
    /// it needed in `self.damping` and, if any, in `last`.
    pub(super) fn corrected_factorization(&mut self, condensed: &Condensed, last: &mut f64) -> Option<Factorization> {
        let options = self.options;
        self.damping = 0.0;
        let factorization = loop {
            match self.factorize(condensed) {
                Some(factorization) => break Some(factorization),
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
        factorization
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
            // The general rows, which come first, summed over their support in a block of its own.
            // The block is symmetric: its upper triangle, row by row, is summed and mirrored.
            let mut support = [0.0; SUPPORT_PAIRS.len()];
            for (entry, &(a, b)) in support.iter_mut().zip(&SUPPORT_PAIRS) {
                *entry = w[(GENERAL_SUPPORT[a], GENERAL_SUPPORT[b])];
            }
            for (r, grad) in stage.clone().zip(&rows.gradient[layout.general(k)]) {
                let sigma = iterate.lambda[r] / iterate.t[r];
                let weighted = grad.map(|g| sigma * g);
                for (entry, &(a, b)) in support.iter_mut().zip(&SUPPORT_PAIRS) {
                    *entry += weighted[a] * grad[b];
                }
            }
            for (entry, &(a, b)) in support.iter().zip(&SUPPORT_PAIRS) {
                let (i, j) = (GENERAL_SUPPORT[a], GENERAL_SUPPORT[b]);
                w[(i, j)] = *entry;
                w[(j, i)] = *entry;
            }
            for r in layout.bounds(k) {
                if let Dependence::Bound { index, .. } = layout.rows[r] {
                    // coefficient^2 = 1
                    w[(index, index)] += iterate.lambda[r] / iterate.t[r];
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

    /// The Riccati recursion over the condensed stages with the inertia correction `self.damping`,
    /// and the steps of the terminal rows' unit right-hand sides; `None` when a control block is
    /// not positive definite or the terminal rows do not move with their multipliers.
    fn factorize(&self, condensed: &Condensed) -> Option<Factorization> {
        let n = self.problem.elements;
        // A stage's state block of the condensed Hessian, the inertia correction on its diagonal.
        let state_block = |k: usize| {
            let mut q: Mat5 = condensed.hessians[k].fixed_view::<NX, NX>(0, 0).into();
            for i in 0..NX {
                q[(i, i)] += self.damping;
            }
            q
        };
        let mut value_hessian = state_block(n);
        let mut value_units = [Vec5::ith(3, 1.0), Vec5::ith(4, 1.0)];
        let mut factors: Vec<Factor> = Vec::with_capacity(n);
        for k in (1..n).rev() {
            let (a, b) = self.dynamics.jacobians(k);
            let (a, b) = (StateJacobianBlock::of(&a), ControlJacobianBlock::of(&b));
            let q = state_block(k);
            let s: Mat35 = condensed.hessians[k].fixed_view::<NU, NX>(NX, 0).into();
            let mut r: Mat3 = condensed.hessians[k].fixed_view::<NU, NU>(NX, NX).into();
            for i in 0..NU {
                r[(i, i)] += self.damping;
            }
            let pb = b.right_of(&value_hessian);
            let r_bar = r + b.left_of(&pb);
            let s_bar = s + a.right_of(&pb.transpose());
            let control = r_bar.cholesky()?;
            let gain = -control.solve(&s_bar);
            let unit_feedforward = value_units.map(|unit| -control.solve(&b.apply_transpose(&unit)));
            let units = [0, 1].map(|i| a.apply_transpose(&value_units[i]) + s_bar.transpose() * unit_feedforward[i]);
            let hessian = q + a.congruence(&value_hessian) + s_bar.transpose() * gain;
            factors.push(Factor { a, b, gain, control, s_bar, next_hessian: value_hessian, next_units: value_units, unit_feedforward });
            value_hessian = (hessian + hessian.transpose()) * 0.5;
            value_units = units;
        }
        factors.reverse();
        let sweep = |i: usize| {
            let mut dx = vec![Vec5::zeros(); n + 1];
            let mut du = vec![Vec3::zeros(); n];
            for k in 1..n {
                let f = &factors[k - 1];
                du[k] = f.gain * dx[k] + f.unit_feedforward[i];
                dx[k + 1] = f.a.apply(&dx[k]) + f.b.apply(&du[k]);
            }
            (dx, du)
        };
        let ((dx1, du1), (dx2, du2)) = (sweep(0), sweep(1));
        let terminal = nalgebra::Matrix2::new(dx1[n][3], dx2[n][3], dx1[n][4], dx2[n][4]).lu();
        if !terminal.is_invertible() {
            return None;
        }
        Some(Factorization { factors, unit_dx: [dx1, dx2], unit_du: [du1, du2], terminal })
    }

    /// Solves the factorized Newton system for `residuals`: one backward and one forward sweep for
    /// the main right-hand side, and the terminal rows' multipliers eta from the 2 x 2 system
    /// their linearization gives, the step being linear in them.
    pub(super) fn solve(&self, factorization: &Factorization, condensed: &Condensed, residuals: &Residuals) -> Option<Step> {
        let (problem, layout, iterate, eval, mu) = (self.problem, self.layout, self.iterate, self.eval, self.mu);
        let n = problem.elements;
        let cost_gradients = &condensed.cost_gradients;
        // Stage k's gradient with the rows' pull.
        let gradient = |k: usize| -> Vec8 {
            let mut q = cost_gradients[k];
            for r in layout.stage(k) {
                let (t, lambda) = (iterate.t[r], iterate.lambda[r]);
                layout.rows[r].add_to(&eval.rows.gradient, -(mu - lambda * residuals.gaps[r]) / t, &mut q);
            }
            q
        };
        let mut last_gradient = gradient(n);
        for i in 0..2 {
            last_gradient[3 + i] += self.options.terminal_curvature * residuals.terminal[i];
        }
        let mut value_gradient: Vec5 = last_gradient.fixed_rows::<NX>(0).into_owned();
        let mut feedforward = vec![Vec3::zeros(); n];
        let mut next_gradient = vec![Vec5::zeros(); n];
        for k in (1..n).rev() {
            let f = &factorization.factors[k - 1];
            let q_k = gradient(k);
            // X_k+1 = f + A dx + B du - defect.
            let shifted = value_gradient - f.next_hessian * residuals.defects[k];
            feedforward[k] = -f.control.solve(&(q_k.fixed_rows::<NU>(NX) + f.b.apply_transpose(&shifted)));
            next_gradient[k] = value_gradient;
            value_gradient = q_k.fixed_rows::<NX>(0) + f.a.apply_transpose(&shifted) + f.s_bar.transpose() * feedforward[k];
        }
        let mut dx = vec![Vec5::zeros(); n + 1];
        let mut du = vec![Vec3::zeros(); n];
        for k in 1..n {
            let f = &factorization.factors[k - 1];
            du[k] = f.gain * dx[k] + feedforward[k];
            dx[k + 1] = f.a.apply(&dx[k]) + f.b.apply(&du[k]) - residuals.defects[k];
        }
        let rhs = nalgebra::Vector2::new(-residuals.terminal[0] - dx[n][3], -residuals.terminal[1] - dx[n][4]);
        let eta = factorization.terminal.solve(&rhs)?;
        let [dx1, dx2] = &factorization.unit_dx;
        let [du1, du2] = &factorization.unit_du;
        for k in 1..=n {
            dx[k] += dx1[k] * eta[0] + dx2[k] * eta[1];
            if k < n {
                du[k] += du1[k] * eta[0] + du2[k] * eta[1];
            }
        }
        let mut nu = vec![Vec5::zeros(); n];
        for k in 1..n {
            let f = &factorization.factors[k - 1];
            nu[k] = f.next_hessian * dx[k + 1] + next_gradient[k] + f.next_units[0] * eta[0] + f.next_units[1] * eta[1];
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage2::problem::tests::problem;
    use crate::stage2::start::Start;
    use proptest::prelude::*;

    proptest! {
        /// The blocks' products are the dense products with the full Jacobians.
        #[test]
        fn the_jacobian_blocks_multiply_as_the_dense_jacobians(
            entries in proptest::collection::vec(-3.0..3.0f64, 9), p in proptest::collection::vec(-3.0..3.0f64, 25),
            x in proptest::collection::vec(-3.0..3.0f64, 5),
        ) {
            let mut a = Mat5::identity();
            for (at, value) in entries.iter().enumerate() {
                let (row, column) = (at / 3, 2 + at % 3);
                if (row, column) != (2, 2) {
                    a[(row, column)] = *value;
                }
            }
            let p = Mat5::from_column_slice(&p);
            let p = p + p.transpose();
            let x = Vec5::from_column_slice(&x);
            let m = SMatrix::<f64, 3, NX>::from_fn(|i, j| p[(i, j)] - x[j]);
            let block = StateJacobianBlock::of(&a);
            let close = |ours: &[f64], dense: &[f64]| ours.iter().zip(dense).all(|(o, d)| (o - d).abs() <= 1e-12 * (1.0 + d.abs()));
            prop_assert!(close(block.apply(&x).as_slice(), (a * x).as_slice()));
            prop_assert!(close(block.apply_transpose(&x).as_slice(), (a.transpose() * x).as_slice()));
            prop_assert!(close(block.right_of(&m).as_slice(), (m * a).as_slice()));
            prop_assert!(close(block.congruence(&p).as_slice(), (a.transpose() * p * a).as_slice()));
            let mut b = Mat53::zeros();
            for (at, value) in entries.iter().take(6).enumerate() {
                b[(at / 2, at % 2)] = *value;
            }
            (b[(3, 0)], b[(4, 1)]) = (0.5, 0.5);
            let controls = ControlJacobianBlock::of(&b);
            let u = Vec3::new(x[0], x[1], x[2]);
            let m = Mat53::from_fn(|i, j| p[(i, j)] + x[i]);
            prop_assert!(close(controls.apply(&u).as_slice(), (b * u).as_slice()));
            prop_assert!(close(controls.apply_transpose(&x).as_slice(), (b.transpose() * x).as_slice()));
            prop_assert!(close(controls.right_of(&p).as_slice(), (p * b).as_slice()));
            prop_assert!(close(controls.left_of(&m).as_slice(), (b.transpose() * m).as_slice()));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Every right-hand side solved from one factorization (the Newton step, and a
        /// second-order correction's blend with other residuals) meets the linearized dynamics
        /// and terminal rows it stands for, and moves each row's slack by its linearization.
        #[test]
        fn each_right_hand_side_meets_its_linearization(
            gx in 4.0..25.0f64, gy in -6.0..6.0f64, wiggle in -0.3..0.3f64, blend in 0.0..1.0f64,
            parked in proptest::collection::vec((2.0..30.0f64, -8.0..8.0f64), 0..3),
        ) {
            let problem = problem((gx, gy), &parked, 2.5);
            let n = problem.elements;
            let layout = Layout::new(&problem);
            let states: Vec<f64> = (0..=n)
                .flat_map(|k| {
                    let s = k as f64 / n as f64;
                    [s * gx, s * gy + wiggle * (7.0 * s).sin(), wiggle, 0.5, 0.1 * wiggle]
                })
                .collect();
            let options = Options::default();
            let start = Start::new(&problem, &layout, &states, &vec![0.05; 2 * n], &options, None);
            let dynamics = problem.linearize(&start.iterate);
            let mut linearization = Linearization {
                problem: &problem,
                layout: &layout,
                options: &options,
                iterate: &start.iterate,
                eval: &start.eval,
                dynamics: &dynamics,
                nu: &start.nu,
                mu: start.mu,
                damping: 0.0,
            };
            let condensed = linearization.condense();
            let factorization = linearization.corrected_factorization(&condensed, &mut 0.0).unwrap();
            let residuals = Residuals::of(&start.eval, &start.iterate);
            let other = Residuals {
                defects: residuals.defects.iter().map(|d| d * 0.5).collect(),
                terminal: [0.1, -0.2],
                gaps: residuals.gaps.iter().map(|g| g + 0.01).collect(),
            };
            for rhs in [residuals.clone(), residuals.blend(blend, &other)] {
                let step = linearization.solve(&factorization, &condensed, &rhs).unwrap();
                for k in 1..n {
                    let (a, b) = dynamics.jacobians(k);
                    let miss = step.dx[k + 1] - (a * step.dx[k] + b * step.du[k] - rhs.defects[k]);
                    prop_assert!(miss.amax() <= 1e-8 * (1.0 + step.dx[k + 1].amax()), "stage {k}: {}", miss.amax());
                }
                for i in 0..2 {
                    let miss = step.dx[n][3 + i] + rhs.terminal[i];
                    prop_assert!(miss.abs() <= 1e-8, "terminal row {i}: {miss}");
                }
                for k in 1..=n {
                    let z = stacked(&step.dx[k], (k < n).then(|| &step.du[k]));
                    for r in layout.stage(k) {
                        let change = layout.rows[r].dot(&start.eval.rows.gradient, &z) + rhs.gaps[r];
                        prop_assert!((step.dt[r] - change).abs() <= 1e-12 * (1.0 + change.abs()));
                    }
                }
            }
        }
    }
}
