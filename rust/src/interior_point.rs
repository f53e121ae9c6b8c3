//! Stage 2's optimal control problem solved by a primal-dual interior-point method whose Newton
//! steps come from a Riccati recursion over the elements.
//!
//! The problem is the one `fsto.ocp` builds for CasADi with distance collision rows: the kinematic
//! bicycle discretized by a [`Scheme`] (RK4 by default, the paper's explicit Euler as an option),
//! states `[x, y, theta, v, phi]`, controls `[a, omega]` plus, when elastic, one slack per stage
//! shared by its collision rows (and its map rows, where [`MapRows::slacked`]). The start fixes
//! `X_0`, `U_0` and so `X_1`; the decisions
//! are `U_1 .. U_N-1` and `X_2 .. X_N`.
//!
//! Every row is an inequality `g(z) >= 0` with a slack `t > 0` and a multiplier; each Newton step
//! condenses the rows' barrier terms into their stage, takes the exact Hessian of the Lagrangian
//! (the dynamics' and the rows' curvature included) and solves the KKT system by a Riccati
//! recursion, the two terminal rows by two more sweeps and a 2 x 2 system. Where a control block
//! of the recursion is not positive definite, an inertia correction damps the Hessian (as
//! IPOPT's). A backtracking filter line search with second-order corrections (Wachter and
//! Biegler's) globalizes the steps. On 30 Table II cases at N_obs = 10, with the l1 merit line
//! search this solver had first, the exact Hessian verified 12, without the rows' curvature 9 and
//! without the dynamics' 3; the filter then took the exact Hessian to 27.

use std::time::Instant;

use nalgebra::{SMatrix, SVector};

use crate::bicycle::{Discretization, Linearized, Scheme};
use crate::error::{Error, Result};

pub const NX: usize = crate::bicycle::NX;
/// `a`, `omega` and the stage's elastic slack (fixed at zero without elastic rows).
pub const NU: usize = 3;
const NZ: usize = NX + NU;

type Mat5 = SMatrix<f64, NX, NX>;
type Mat53 = SMatrix<f64, NX, NU>;
type Mat35 = SMatrix<f64, NU, NX>;
type Mat3 = SMatrix<f64, NU, NU>;
type Mat8 = SMatrix<f64, NZ, NZ>;
type Vec5 = SVector<f64, NX>;
type Vec3 = SVector<f64, NU>;
type Vec8 = SVector<f64, NZ>;

/// Added under the square roots of the distance rows, as in `fsto.ocp.ROOT_SMOOTHING`.
const ROOT_SMOOTHING: f64 = 1e-6;

/// Everything one solve needs, as plain data.
#[derive(Clone, Debug)]
pub struct Problem {
    pub elements: usize,
    pub step: f64,
    pub wheelbase: f64,
    /// How each element's motion is integrated.
    pub scheme: Scheme,
    /// `x, y, theta, v, phi, a, omega` at t = 0.
    pub start: [f64; 7],
    /// `x, y, theta, v, phi` at t_f; the cost pulls the first three, the last two are imposed.
    pub target: [f64; 5],
    pub v_max: f64,
    pub phi_max: f64,
    pub a_max: f64,
    pub omega_max: f64,
    /// Footprint disc centres ahead of P along the heading.
    pub disc_offsets: Vec<f64>,
    /// Where G, the point kept in the map, sits ahead of P.
    pub centre_offset: f64,
    /// Where G keeps to at every node, if anywhere.
    pub map: Option<MapRows>,
    pub obstacles: usize,
    /// Obstacle centres at the nodes, (elements + 1, obstacles, 2) row-major.
    pub positions: Vec<f64>,
    /// Distance each disc centre keeps from each obstacle centre, (elements + 1, discs, obstacles).
    pub distances: Vec<f64>,
    /// Terminal-safety samples that X_N keeps clear: (samples, obstacles, 2) and (samples, discs, obstacles).
    pub terminal_positions: Vec<f64>,
    pub terminal_distances: Vec<f64>,
    pub regularization: f64,
    /// Price per metre of the elastic slack; `None` makes the collision and map rows hard.
    pub slack_penalty: Option<f64>,
}

/// The box `x_min, x_max, y_min, y_max` that G keeps to at the nodes, and whether the stages'
/// elastic slack relaxes it (for a start closer to the map's edge than the box keeps, whose
/// first nodes could not meet it).
#[derive(Clone, Copy, Debug)]
pub struct MapRows {
    pub area: [f64; 4],
    pub slacked: bool,
}

#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub max_iterations: usize,
    pub tolerance: f64,
    pub mu_init: f64,
    pub deadline: Option<Instant>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Converged,
    /// The iterate is feasible to the tolerance and nearly optimal (IPOPT's acceptable level).
    Acceptable,
    MaxIterations,
    Deadline,
    /// The line search found no acceptable step, or the iterates stopped being finite.
    Stalled,
}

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

/// The solver's own variables at a solution besides the states and controls: each element's
/// elastic slack, each row's multiplier, the multipliers of the dynamics and of the terminal
/// rows, and the barrier parameter. A later solve of the same shape, shifted in time,
/// starts from them ([`WarmStart`]).
#[derive(Clone, Debug)]
pub struct Duals {
    shape: [usize; 4],
    slacks: Vec<f64>,
    lambda: Vec<f64>,
    nu: Vec<Vec5>,
    eta: [f64; 2],
    mu: f64,
}

/// Start the duals from a previous solution `shift` elements earlier.
#[derive(Clone, Copy, Debug)]
pub struct WarmStart<'a> {
    pub duals: &'a Duals,
    pub shift: usize,
}

/// Row values `g(z) >= 0`, stage after stage, and the gradients over `[X_k, U_k]` of the general
/// rows (clearances and map rows; a bound's gradient is its [`Dependence`]).
struct Rows {
    value: Vec<f64>,
    gradient: Vec<Vec8>,
    /// A general row's `1 / |D - o|` if it is a clearance, from which its curvature follows; else 0.
    inverse_root: Vec<f64>,
}

impl Rows {
    fn with_capacity(rows: usize, general: usize) -> Self {
        Rows { value: Vec::with_capacity(rows), gradient: Vec::with_capacity(general), inverse_root: Vec::with_capacity(general) }
    }
    fn push_general(&mut self, value: f64, gradient: Vec8, inverse_root: f64) {
        self.value.push(value);
        self.gradient.push(gradient);
        self.inverse_root.push(inverse_root);
    }
    /// `bound - value` and `bound + value`: the upper and lower bound on one variable.
    fn push_bounds(&mut self, value: f64, bound: f64) {
        self.value.extend([bound - value, bound + value]);
    }
}

/// How a row depends on the stage's variables: a bound, `coefficient * z[index]` plus a constant,
/// or a general row whose gradient is `slot` in [`Rows::gradient`].
#[derive(Clone, Copy)]
enum Dependence {
    Bound { index: usize, coefficient: f64 },
    General { slot: usize },
}

impl Dependence {
    /// `gradient' z`, using only the variables the row depends on.
    fn dot(self, gradients: &[Vec8], z: &Vec8) -> f64 {
        match self {
            Dependence::Bound { index, coefficient } => coefficient * z[index],
            Dependence::General { slot } => GENERAL_SUPPORT.iter().map(|&i| gradients[slot][i] * z[i]).sum(),
        }
    }

    /// `gradient += weight * the row's gradient`.
    fn add_to(self, gradients: &[Vec8], weight: f64, gradient: &mut Vec8) {
        match self {
            Dependence::Bound { index, coefficient } => gradient[index] += weight * coefficient,
            Dependence::General { slot } => {
                for &i in &GENERAL_SUPPORT {
                    gradient[i] += weight * gradients[slot][i];
                }
            }
        }
    }
}

/// Row counts are the same at every iterate: where each stage's rows and general rows start in the
/// flat arrays, and how each row depends on the variables.
struct Layout {
    start: Vec<usize>,
    general_start: Vec<usize>,
    rows: Vec<Dependence>,
}

/// The first node whose position and heading the variables move freely: node 1 follows from the
/// start state and controls, and node 2's x, y and theta from node 1's state up to what the first
/// free controls add within one element (nothing with Euler, O(h^2) with RK4). A row of those
/// alone at an earlier node is (nearly) a constant, which a barrier cannot keep on its bound (a
/// start on the map's inset edge at rest stalled the solve), so such rows are kept only where a
/// slack can change them.
const FIRST_FREE_POSE: usize = 3;

/// The variables a clearance or map row depends on: x, y, theta and the stage's slack.
const GENERAL_SUPPORT: [usize; 4] = [0, 1, 2, NX + 2];

impl Layout {
    fn new(problem: &Problem) -> Self {
        let n = problem.elements;
        let (mut start, mut general_start) = (vec![0; n + 2], vec![0; n + 2]);
        let mut rows = Vec::new();
        let mut general = 0;
        // Each bounded variable has its upper bound (bound - z) and its lower bound (bound + z).
        let bounds = |indices: [usize; 2]| indices.into_iter().flat_map(|index| [-1.0, 1.0].map(|coefficient| Dependence::Bound { index, coefficient }));
        for k in 1..=n {
            let [clearances, map, state, control, slack] = Self::kinds(problem, k);
            rows.extend((general..general + clearances + map).map(|slot| Dependence::General { slot }));
            general += clearances + map;
            rows.extend(bounds([3, 4]).take(state));
            rows.extend(bounds([NX, NX + 1]).take(control));
            rows.extend(std::iter::repeat_n(Dependence::Bound { index: NX + 2, coefficient: 1.0 }, slack));
            start[k + 1] = rows.len();
            general_start[k + 1] = general;
        }
        Layout { start, general_start, rows }
    }

    fn general(&self, k: usize) -> std::ops::Range<usize> {
        self.general_start[k]..self.general_start[k + 1]
    }

    fn stage(&self, k: usize) -> std::ops::Range<usize> {
        self.start[k]..self.start[k + 1]
    }

    /// How many rows stage k has of each kind, in their order: clearances, map, state bounds,
    /// control bounds, slack.
    fn kinds(problem: &Problem, k: usize) -> [usize; 5] {
        let n = problem.elements;
        let map = if problem.map_rows(k).is_some() { 4 } else { 0 };
        let (state, control) = (if k > 1 { 4 } else { 0 }, if k < n { 4 } else { 0 });
        [problem.clearance_count(k), map, state, control, usize::from(k < n && problem.elastic())]
    }
}

impl Problem {
    fn discs(&self) -> usize {
        self.disc_offsets.len()
    }
    fn samples(&self) -> usize {
        if self.obstacles == 0 || self.discs() == 0 {
            0
        } else {
            self.terminal_distances.len() / (self.discs() * self.obstacles)
        }
    }

    pub fn validate(&self) -> Result<()> {
        let nodes = self.elements + 1;
        let (discs, obstacles) = (self.discs(), self.obstacles);
        if self.elements < 2 {
            return Err(Error::invalid("elements", format!("must be >= 2, got {}", self.elements)));
        }
        if self.positions.len() != nodes * obstacles * 2 || self.distances.len() != nodes * discs * obstacles {
            return Err(Error::invalid(
                "positions",
                format!("positions and distances must have shapes ({nodes}, {obstacles}, 2) and ({nodes}, {discs}, {obstacles})"),
            ));
        }
        if self.terminal_positions.len() != self.samples() * obstacles * 2 || self.terminal_distances.len() != self.samples() * discs * obstacles {
            return Err(Error::invalid("terminal_positions", "terminal positions and distances must describe the same samples"));
        }
        self.scheme.validate()?;
        let scalars = [self.step, self.wheelbase, self.v_max, self.phi_max, self.a_max, self.omega_max];
        if scalars.iter().any(|value| !(value.is_finite() && *value > 0.0)) {
            return Err(Error::invalid("step", "step, wheelbase and the bounds must be finite and > 0"));
        }
        let all = self.start.iter().chain(&self.target).chain(&self.disc_offsets).chain(&self.positions).chain(&self.distances);
        if !all.chain(&self.terminal_positions).chain(&self.terminal_distances).all(|value| value.is_finite()) {
            return Err(Error::invalid("start", "every number of the problem must be finite"));
        }
        Ok(())
    }

    fn model(&self) -> Discretization {
        Discretization { scheme: self.scheme, step: self.step, wheelbase: self.wheelbase }
    }

    /// One element from state `x` under the controls `u`.
    fn advance(&self, x: &Vec5, u: &Vec3) -> Vec5 {
        self.model().advance(x, u[0], u[1])
    }

    /// The element maps' derivatives at every stage k = 1 .. N-1 of `iterate`: what each Newton
    /// step from it needs of the dynamics, computed once per iterate.
    fn linearize(&self, iterate: &Iterate) -> Dynamics {
        let model = self.model();
        Dynamics { stages: (1..self.elements).map(|k| model.linearize(&iterate.x[k], iterate.u[k][0], iterate.u[k][1])).collect() }
    }

    fn elastic(&self) -> bool {
        self.slack_penalty.is_some()
    }

    /// Whether stage k's collision rows share the stage's slack: every stage but the last, whose
    /// node has no control and so no slack.
    fn slacked(&self, k: usize) -> bool {
        self.elastic() && k < self.elements
    }

    /// Stage k's map rows, if it has any: their box, and whether the stage's slack relaxes them.
    /// Before [`FIRST_FREE_POSE`] they are kept only where the slack relaxes them.
    fn map_rows(&self, k: usize) -> Option<([f64; 4], bool)> {
        let map = self.map?;
        let relaxed = map.slacked && self.slacked(k);
        (k >= FIRST_FREE_POSE || relaxed).then_some((map.area, relaxed))
    }

    /// How many of stage k's clearances are node rows and how many terminal-sample rows, and
    /// whether the stage's slack relaxes them. Before [`FIRST_FREE_POSE`] the node rows are kept
    /// only when a slack can change them.
    fn clearance_tally(&self, k: usize) -> (usize, usize, bool) {
        let last = k == self.elements;
        let slacked = self.slacked(k);
        let per_sample = self.discs() * self.obstacles;
        let nodes = if k >= FIRST_FREE_POSE || slacked { per_sample } else { 0 };
        (nodes, if last { self.samples() * per_sample } else { 0 }, slacked)
    }

    /// How many clearances stage k keeps: `self.clearances(k).count()`.
    fn clearance_count(&self, k: usize) -> usize {
        let (nodes, samples, _) = self.clearance_tally(k);
        nodes + samples
    }

    /// The clearances stage k keeps ([`Problem::clearance_tally`]): disc offset, obstacle centre,
    /// required distance and whether the stage's slack relaxes it.
    fn clearances(&self, k: usize) -> impl Iterator<Item = (f64, [f64; 2], f64, bool)> + '_ {
        let (discs, obstacles) = (self.discs(), self.obstacles);
        let (nodes, samples, slacked) = self.clearance_tally(k);
        let node = (0..nodes).map(move |n| {
            let (j, i) = (n / obstacles, n % obstacles);
            let at = 2 * (k * obstacles + i);
            (self.disc_offsets[j], [self.positions[at], self.positions[at + 1]], self.distances[(k * discs + j) * obstacles + i], slacked)
        });
        let terminal = (0..samples).map(move |n| {
            let (sample, j, i) = (n / (discs * obstacles), (n / obstacles) % discs, n % obstacles);
            let at = 2 * (sample * obstacles + i);
            (self.disc_offsets[j], [self.terminal_positions[at], self.terminal_positions[at + 1]], self.terminal_distances[(sample * discs + j) * obstacles + i], false)
        });
        node.chain(terminal)
    }

    /// Stage k's rows at `x`, `u` (`u` is `None` at the last node): the clearances, G in the map
    /// ([`Problem::map_rows`]), then the bounds. Stage 1's state is fixed, so only rows its controls
    /// can change are kept.
    fn rows(&self, k: usize, x: &Vec5, pose: Pose, u: Option<&Vec3>, rows: &mut Rows) {
        let s = u.map_or(0.0, |u| u[2]);
        for (offset, centre, required, slacked) in self.clearances(k) {
            let (value, gradient, inverse_root, _) = clearance(pose, offset, centre, required);
            let mut gradient = Vec8::from_iterator(gradient.iter().copied().chain([0.0; NX - 3 + NU]));
            if slacked {
                gradient[NX + 2] = 1.0;
            }
            rows.push_general(value + if slacked { s } else { 0.0 }, gradient, inverse_root);
        }
        if let Some(([x_min, x_max, y_min, y_max], relaxed)) = self.map_rows(k) {
            let (cos, sin) = (pose.cos, pose.sin);
            let (gx, gy) = (x[0] + self.centre_offset * cos, x[1] + self.centre_offset * sin);
            let relax = if relaxed { 1.0 } else { 0.0 };
            let along_x = Vec8::from_column_slice(&[1.0, 0.0, -self.centre_offset * sin, 0.0, 0.0, 0.0, 0.0, 0.0]);
            let along_y = Vec8::from_column_slice(&[0.0, 1.0, self.centre_offset * cos, 0.0, 0.0, 0.0, 0.0, 0.0]);
            let mut push = |value: f64, mut gradient: Vec8| {
                gradient[NX + 2] = relax;
                rows.push_general(value + relax * s, gradient, 0.0);
            };
            push(gx - x_min, along_x);
            push(x_max - gx, -along_x);
            push(gy - y_min, along_y);
            push(y_max - gy, -along_y);
        }
        if k > 1 {
            rows.push_bounds(x[3], self.v_max);
            rows.push_bounds(x[4], self.phi_max);
        }
        if let Some(u) = u {
            rows.push_bounds(u[0], self.a_max);
            rows.push_bounds(u[1], self.omega_max);
            if self.elastic() {
                rows.value.push(u[2]);
            }
        }
    }

    /// `-sum(lambda_r * Hessian of row r)` over stage k's rows, in the order of [`Problem::rows`],
    /// from their `gradient` and `inverse_root` there; the bounds are linear and add nothing.
    fn row_curvature(&self, k: usize, pose: &Pose, lambda: &[f64], gradient: &[Vec8], inverse_root: &[f64]) -> SMatrix<f64, 3, 3> {
        let (sin, cos) = (pose.sin, pose.cos);
        let count = self.clearance_count(k);
        // A clearance's Hessian is (J'J - g g') / root, less offset (dx cos + dy sin) / root in
        // theta, where (dx, dy) = root (g_x, g_y) and the gap's Jacobian J over x, y, theta is
        // [1 0 -o sin; 0 1 o cos]: J'J depends on the row only through its offset o, so the
        // rows' weights are summed against 1, o and o^2 and J'J is formed once.
        let (mut plain, mut first, mut second) = (0.0, 0.0, 0.0);
        let mut outer = [0.0; 6];
        // The rows come disc by disc, `obstacles` at a time.
        for (group, rows) in (0..count).step_by(self.obstacles.max(1)).enumerate() {
            let offset = self.disc_offsets[group % self.discs()];
            for r in rows..rows + self.obstacles {
                let g = &gradient[r];
                let c = lambda[r] * inverse_root[r];
                plain += c;
                first += c * offset;
                second += c * offset * offset - lambda[r] * offset * (g[0] * cos + g[1] * sin);
                for (sum, (i, j)) in outer.iter_mut().zip([(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]) {
                    *sum += c * g[i] * g[j];
                }
            }
        }
        let mut curvature = SMatrix::<f64, 3, 3>::new(
            outer[0] - plain, outer[1], outer[2] + first * sin,
            outer[1], outer[3] - plain, outer[4] - first * cos,
            outer[2] + first * sin, outer[4] - first * cos, outer[5] - second,
        );
        if self.map_rows(k).is_some() {
            let m = &lambda[count..count + 4];
            // d2/dtheta2 of G_x - x_min, x_max - G_x, G_y - y_min, y_max - G_y.
            let second = [-cos, cos, -sin, sin].map(|c| c * self.centre_offset);
            curvature[(2, 2)] -= m.iter().zip(second).map(|(l, c)| l * c).sum::<f64>();
        }
        curvature
    }

    /// The cost and its gradient and (diagonal) Hessian over stage k's `[X_k, U_k]`.
    fn stage_cost(&self, k: usize, x: &Vec5, u: Option<&Vec3>) -> (f64, Vec8, Vec8) {
        let (mut cost, mut gradient, mut hessian) = (0.0, Vec8::zeros(), Vec8::zeros());
        if k == self.elements {
            for i in 0..3 {
                let gap = x[i] - self.target[i];
                cost += gap * gap;
                gradient[i] = 2.0 * gap;
                hessian[i] = 2.0;
            }
        }
        if let Some(u) = u {
            let weight = self.regularization * self.step;
            for i in 0..2 {
                cost += weight * u[i] * u[i];
                gradient[NX + i] = 2.0 * weight * u[i];
                hessian[NX + i] = 2.0 * weight;
            }
            if let Some(price) = self.slack_penalty {
                cost += price * u[2];
                gradient[NX + 2] = price;
            }
        }
        (cost, gradient, hessian)
    }
}

/// Where P is and which way it heads, with the trigonometry of the heading that the rows share,
/// computed once per state.
#[derive(Clone, Copy)]
struct Pose {
    x: f64,
    y: f64,
    cos: f64,
    sin: f64,
}

impl Pose {
    fn of(state: &Vec5) -> Self {
        let (sin, cos) = state[2].sin_cos();
        Pose { x: state[0], y: state[1], cos, sin }
    }
}

/// The element maps' derivatives at stages 1 .. N-1 of one iterate.
struct Dynamics {
    stages: Vec<Linearized>,
}

impl Dynamics {
    fn at(&self, k: usize) -> &Linearized {
        &self.stages[k - 1]
    }

    /// Stage k's Jacobians over the state and over `[a, omega, slack]` (the slack moves nothing).
    fn jacobians(&self, k: usize) -> (Mat5, Mat53) {
        let linear = self.at(k);
        let mut b = Mat53::zeros();
        b.fixed_view_mut::<NX, 2>(0, 0).copy_from(&linear.control);
        (linear.state, b)
    }
}

/// The clearance `|D - o| - required` (smoothed as in the CasADi rows) of the disc centre D
/// `offset` ahead of P from `centre`, its gradient over `x, y, theta`, `1 / |D - o|` and `D - o`.
fn clearance(pose: Pose, offset: f64, centre: [f64; 2], required: f64) -> (f64, [f64; 3], f64, [f64; 2]) {
    let Pose { x, y, cos, sin, .. } = pose;
    let (dx, dy) = (x + offset * cos - centre[0], y + offset * sin - centre[1]);
    let root = (dx * dx + dy * dy + ROOT_SMOOTHING).sqrt();
    let value = root - (required * required + ROOT_SMOOTHING).sqrt();
    // One division: the gradient and the curvature both scale with 1 / root.
    let inverse = 1.0 / root;
    (value, [dx * inverse, dy * inverse, offset * (dy * cos - dx * sin) * inverse], inverse, [dx, dy])
}

/// The iterate: states and controls, and per row its slack `t > 0` and multiplier.
#[derive(Clone)]
struct Iterate {
    x: Vec<Vec5>,
    u: Vec<Vec3>,
    t: Vec<f64>,
    lambda: Vec<f64>,
    /// `sum(ln t)`, kept by [`Iterate::slacks_changed`]: the barrier term, which the line search
    /// needs at every trial and at the iterate.
    log_t: f64,
}

impl Iterate {
    fn slacks_changed(&mut self) {
        // One logarithm per 16 slacks, of their product, unless it leaves the normal range.
        self.log_t = self.t.chunks(16).map(|chunk| {
            let product: f64 = chunk.iter().product();
            if product.is_normal() { product.ln() } else { chunk.iter().map(|t| t.ln()).sum() }
        }).sum();
    }
}

/// What the filter and the error need at an iterate.
struct Evaluation {
    cost: f64,
    penalty: f64,
    rows: Rows,
    /// `X_k+1 - f(X_k, U_k)` for k = 1 .. N-1 (index k).
    defects: Vec<Vec5>,
    terminal: [f64; 2],
    /// Each state's pose, which the linearization reuses.
    poses: Vec<Pose>,
}

impl Evaluation {
    // k indexes the states, the controls and the defects alike.
    #[allow(clippy::needless_range_loop)]
    fn new(problem: &Problem, layout: &Layout, iterate: &Iterate) -> Self {
        let n = problem.elements;
        let (mut cost, mut penalty) = (0.0, 0.0);
        let mut rows = Rows::with_capacity(layout.rows.len(), layout.general_start[n + 1]);
        let mut defects = vec![Vec5::zeros(); n];
        let poses: Vec<Pose> = iterate.x.iter().map(Pose::of).collect();
        for k in 1..=n {
            let u = (k < n).then(|| &iterate.u[k]);
            cost += problem.stage_cost(k, &iterate.x[k], u).0;
            if let Some(u) = u {
                penalty += problem.slack_penalty.unwrap_or(0.0) * u[2];
                let pose = &poses[k];
                defects[k] = iterate.x[k + 1] - problem.model().advance_heading(&iterate.x[k], (pose.sin, pose.cos), u[0], u[1]);
            }
            problem.rows(k, &iterate.x[k], poses[k], u, &mut rows);
        }
        debug_assert_eq!((rows.value.len(), rows.gradient.len()), (layout.rows.len(), layout.general_start[n + 1]));
        let terminal = [iterate.x[n][3] - problem.target[3], iterate.x[n][4] - problem.target[4]];
        Evaluation { cost, penalty, rows, defects, terminal, poses }
    }

    fn gaps<'a>(&'a self, iterate: &'a Iterate) -> impl Iterator<Item = f64> + 'a {
        self.rows.value.iter().zip(&iterate.t).map(|(g, t)| g - t)
    }

    /// The l1 norm of every equality residual: the dynamics, the terminal rows and `g - t`.
    fn infeasibility(&self, iterate: &Iterate) -> f64 {
        let dynamics: f64 = self.defects.iter().map(|d| d.abs().sum()).sum();
        dynamics + self.gaps(iterate).map(f64::abs).sum::<f64>() + self.terminal[0].abs() + self.terminal[1].abs()
    }

    fn max_infeasibility(&self, iterate: &Iterate) -> f64 {
        let (nonlinear, linear) = self.infeasibility_parts(iterate);
        nonlinear.max(linear)
    }

    /// The largest residual of the rows and of the pose's dynamics (x, y, theta), and the largest
    /// of the linear rest: the dynamics of v and phi, which a full Newton step meets exactly, and
    /// the terminal rows.
    fn infeasibility_parts(&self, iterate: &Iterate) -> (f64, f64) {
        let pose = self.defects.iter().map(|d| d.fixed_rows::<3>(0).amax()).fold(0.0, f64::max);
        let rates = self.defects.iter().map(|d| d.fixed_rows::<2>(3).amax()).fold(0.0, f64::max);
        let rows = self.gaps(iterate).map(f64::abs).fold(0.0, f64::max);
        (pose.max(rows), rates.max(self.terminal[0].abs()).max(self.terminal[1].abs()))
    }

    fn barrier(&self, iterate: &Iterate, mu: f64) -> f64 {
        debug_assert!((iterate.log_t - iterate.t.iter().map(|t| t.ln()).sum::<f64>()).abs() <= 1e-9 * (1.0 + iterate.log_t.abs()));
        self.cost - mu * iterate.log_t
    }
}

/// The equality residuals a Newton step drives to zero: the dynamics defects, the terminal rows
/// and each row's `g - t`.
#[derive(Clone)]
struct Residuals {
    defects: Vec<Vec5>,
    terminal: [f64; 2],
    gaps: Vec<f64>,
}

impl Residuals {
    fn of(eval: &Evaluation, iterate: &Iterate) -> Self {
        Residuals { defects: eval.defects.clone(), terminal: eval.terminal, gaps: eval.gaps(iterate).collect() }
    }

    /// `weight * self + other`: the right-hand side of a second-order correction.
    fn blend(&self, weight: f64, other: &Residuals) -> Self {
        Residuals {
            defects: self.defects.iter().zip(&other.defects).map(|(a, b)| a * weight + b).collect(),
            terminal: [weight * self.terminal[0] + other.terminal[0], weight * self.terminal[1] + other.terminal[1]],
            gaps: self.gaps.iter().zip(&other.gaps).map(|(a, b)| weight * a + b).collect(),
        }
    }
}

/// Each stage's condensed Hessian over `[X_k, U_k]` and the cost's gradient.
struct Condensed {
    hessians: Vec<Mat8>,
    cost_gradients: Vec<Vec8>,
}

/// One stage of the Riccati factorization, k = 1 .. N-1.
struct Factor {
    a: Mat5,
    b: Mat53,
    gain: Mat35,
    /// Feedforward for the main right-hand side and for each terminal row's unit gradient.
    feedforward: [Vec3; 3],
    /// The value function at stage k + 1: its Hessian and its gradients for the three right-hand sides.
    next_hessian: Mat5,
    next_gradient: [Vec5; 3],
}

/// The Newton step and what the line search and the error need from it.
struct Step {
    dx: Vec<Vec5>,
    du: Vec<Vec3>,
    /// The new multipliers of the dynamics (index k for element k) and of the terminal rows.
    nu: Vec<Vec5>,
    eta: [f64; 2],
    /// The rows' slack and multiplier steps.
    dt: Vec<f64>,
    dlambda: Vec<f64>,
    /// `grad F' dz` summed over the stages.
    slope: f64,
}

fn stacked(dx: &Vec5, du: Option<&Vec3>) -> Vec8 {
    let du = du.copied().unwrap_or_else(Vec3::zeros);
    Vec8::from_iterator(dx.iter().chain(du.iter()).copied())
}

/// What a Newton step is computed from: the iterate with its evaluation, the multipliers of the
/// dynamics, the barrier parameter and the inertia correction.
struct Linearization<'a> {
    problem: &'a Problem,
    layout: &'a Layout,
    iterate: &'a Iterate,
    eval: &'a Evaluation,
    dynamics: &'a Dynamics,
    nu: &'a [Vec5],
    mu: f64,
    damping: f64,
}

impl Linearization<'_> {
    /// Condenses the rows' barrier terms and the curvature into each stage's Hessian: the same
    /// for every inertia correction and second-order correction from this iterate.
    fn condense(&self) -> Condensed {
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
            curved += problem.row_curvature(k, &self.eval.poses[k], &iterate.lambda[stage.clone()], &rows.gradient[layout.general(k)], &rows.inverse_root[layout.general(k)]);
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
                w[(i, i)] += PROXIMAL;
            }
            hessians[k] = w;
            cost_gradients[k] = gradient;
        }
        // The terminal rows fix E dx_N, so adding (rho / 2) |E dx_N - r|^2 changes no step; it lets
        // the recursion's definiteness test see the curvature those rows remove.
        for i in 0..2 {
            hessians[n][(3 + i, 3 + i)] += TERMINAL_CURVATURE;
        }
        Condensed { hessians, cost_gradients }
    }

    /// Solves the Newton system for `residuals` by a Riccati recursion over the condensed stages,
    /// with the inertia correction `self.damping`; `None` when a control block is not positive definite.
    fn step(&self, condensed: &Condensed, residuals: &Residuals) -> Option<Step> {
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
            last_gradient[3 + i] += TERMINAL_CURVATURE * residuals.terminal[i];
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
                    (value_gradient[0] - value_hessian * residuals.defects[k], q_k.fixed_rows::<NU>(NX).into_owned(), q_k.fixed_rows::<NX>(0).into_owned())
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

/// The largest step in (0, 1] that keeps every entry of `values + alpha * steps` at least
/// `1 - tau` of its value.
fn fraction_to_boundary(values: &[f64], steps: &[f64], tau: f64) -> f64 {
    values.iter().zip(steps).filter(|(_, step)| **step < 0.0).fold(1.0, |alpha: f64, (value, step)| alpha.min(-tau * value / step))
}

/// The stationarity error of the Lagrangian at `iterate` with multipliers `nu`, `eta`.
fn dual_infeasibility(problem: &Problem, layout: &Layout, iterate: &Iterate, eval: &Evaluation, dynamics: &Dynamics, nu: &[Vec5], eta: [f64; 2]) -> f64 {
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

const TERMINAL_CURVATURE: f64 = 1e3;
/// Added to every variable's curvature: keeps steps bounded along directions nothing curves,
/// such as the heading of a vehicle at rest once the barrier's curvature has faded. On 100 Table II
/// cases at N_obs = 10, 97 converged and verified without it and 100 with it.
const PROXIMAL: f64 = 1e-6;
/// Where the guess's speeds, steering angles and controls are put, as a fraction of their bounds.
const BOUND_PUSH: f64 = 0.99;
const WARM_BOUND_PUSH: f64 = 1.0 - 1e-9;
/// How far above a stage's deepest overlap its slack starts, and the least slack `t` a row starts with.
const SLACK_INIT: f64 = 0.01;
const SLACK_FLOOR: f64 = 0.01;
/// The least slack `t` a row starts with from a warm start: its value, however small.
const WARM_FLOOR: f64 = 1e-8;
/// The most a warm-started row's complementarity `t * lambda` may exceed the barrier parameter
/// by, and the value below which a row counts as still on its bound.
const WARM_COMPLEMENTARITY: f64 = 1.0;
const WARM_ACTIVE: f64 = 1e-4;
/// A warm start's barrier starts no smaller than its point's infeasibility, up to this: from a
/// shifted plan the new predictions put inside an obstacle, a small barrier pins the rows to their
/// bounds. In closed loop with prediction noise 0.1 m/s at N_obs = 10 (10 runs, 390 warm
/// re-solves), 165 ended verified against 87 without it, and 158 stalled against 285.
const WARM_MU_INFEASIBLE: f64 = 0.1;
/// What an iterate needs to end the solve as acceptable (IPOPT's acceptable level; the verifier
/// still checks it): the rows and the pose's dynamics met to ACCEPTABLE_PRIMAL, the linear rest
/// to the tolerance, and complementarity and stationarity to these. The first such iterate ends
/// it, where IPOPT waits for 15 in a row. ACCEPTABLE_PRIMAL is a tenth of what the verifier allows
/// an element's motion (1e-4 m) and far below the rows' safety margin; requiring the tolerance
/// there instead kept RK4 solves for tens of iterations on a nearly flat direction (a heading
/// near standstill), which the proximal term keeps short.
const ACCEPTABLE_PRIMAL: f64 = 1e-5;
const ACCEPTABLE_COMPLEMENTARITY: f64 = 1e-4;
const ACCEPTABLE_DUAL: f64 = 1e-2;
/// How many steps shorter than SHORT_STEP in a row at the smallest barrier call the solve stalled.
const SHORT_STEP: f64 = 1e-2;
const SHORT_STEPS: usize = 10;
/// The stationarity error the tolerance allows, as a multiple of it: the Lagrangian's gradient
/// carries the elastic penalty's 1e3 per metre, against which 1e-6 is rounding.
const DUAL_TOLERANCE: f64 = 100.0;
const GAMMA_THETA: f64 = 1e-5;
const GAMMA_PHI: f64 = 1e-5;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Acceptance {
    /// The barrier objective fell enough along a descent direction: the filter stays as it is.
    Objective,
    /// The infeasibility or the objective fell enough against the current iterate.
    Infeasibility,
}

/// IPOPT's filter test (Wachter and Biegler 2006) for a trial point `(theta, phi)` (infeasibility,
/// barrier objective) reached with step `alpha` from `current`, whose barrier slope along the step is `slope`.
fn filter_accepts(
    filter: &[(f64, f64)], theta_max: f64, theta_min: f64, current: (f64, f64), trial: (f64, f64), alpha: f64, slope: f64,
) -> Option<Acceptance> {
    let (theta0, phi0) = current;
    let (theta, phi) = trial;
    if !(theta.is_finite() && phi.is_finite()) || theta > theta_max {
        return None;
    }
    if filter.iter().any(|&(t, p)| theta >= t && phi >= p) {
        return None;
    }
    let switching = slope < 0.0 && alpha * (-slope).powf(2.3) > theta0.powf(1.1);
    if theta0 <= theta_min && switching {
        return (phi <= phi0 + 1e-4 * alpha * slope).then_some(Acceptance::Objective);
    }
    if theta <= (1.0 - GAMMA_THETA) * theta0 || phi <= phi0 - GAMMA_PHI * theta0 {
        // A descent step that lowered the objective leaves the filter alone, as IPOPT's f-type steps do.
        return Some(if switching && phi <= phi0 + 1e-4 * alpha * slope { Acceptance::Objective } else { Acceptance::Infeasibility });
    }
    None
}

/// A backtracking filter line search from one iterate along a Newton step, with IPOPT's
/// second-order corrections when the full step raises the infeasibility.
struct LineSearch<'a> {
    linearization: &'a Linearization<'a>,
    condensed: &'a Condensed,
    residuals: &'a Residuals,
    filter: &'a [(f64, f64)],
    theta_max: f64,
    theta_min: f64,
}

impl LineSearch<'_> {
    fn advanced(&self, step: &Step, alpha: f64) -> (Iterate, Evaluation) {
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

    fn run(&self, step: Step) -> Option<(Iterate, Evaluation, Step, f64, Acceptance)> {
        let Linearization { iterate, eval, mu, .. } = *self.linearization;
        let tau = (1.0 - mu).max(0.99);
        let current = (eval.infeasibility(iterate), eval.barrier(iterate, mu));
        let slope = step.slope - mu * iterate.t.iter().zip(&step.dt).map(|(t, dt)| dt / t).sum::<f64>();
        let test = |trial: &Iterate, eval: &Evaluation, alpha: f64| {
            let point = (eval.infeasibility(trial), eval.barrier(trial, mu));
            (filter_accepts(self.filter, self.theta_max, self.theta_min, current, point, alpha, slope), point.0)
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
            for _ in 0..4 {
                let correction = self.linearization.step(self.condensed, &rhs)?;
                let reach = fraction_to_boundary(&iterate.t, &correction.dt, tau);
                let (trial, trial_eval) = self.advanced(&correction, reach);
                let (verdict, theta) = test(&trial, &trial_eval, alpha);
                if let Some(kind) = verdict {
                    return Some((trial, trial_eval, correction, reach, kind));
                }
                if theta > 0.99 * previous {
                    break;
                }
                previous = theta;
                rhs = rhs.blend(reach, &Residuals::of(&trial_eval, &trial));
            }
        }
        while alpha > 1e-12 {
            alpha *= 0.5;
            let (trial, trial_eval) = self.advanced(&step, alpha);
            if let (Some(kind), _) = test(&trial, &trial_eval, alpha) {
                return Some((trial, trial_eval, step, alpha, kind));
            }
        }
        None
    }
}

/// Solves the problem from the guess `states` ((elements + 1) x 5) and `controls` (elements x 2).
pub fn solve(problem: &Problem, states: &[f64], controls: &[f64], settings: &Settings, warm: Option<WarmStart<'_>>) -> Result<Solution> {
    problem.validate()?;
    let n = problem.elements;
    if states.len() != (n + 1) * NX || controls.len() != n * 2 {
        return Err(Error::invalid("states", format!("the guess must have {} states and {n} controls", n + 1)));
    }
    if !states.iter().chain(controls).all(|value| value.is_finite()) {
        return Err(Error::invalid("states", "the guess must be finite"));
    }
    let layout = Layout::new(problem);
    let shape = [n, problem.obstacles, problem.discs(), layout.rows.len()];
    // A warm start comes from a solution whose bounds hold to rounding: it stays where it is.
    let inside = if warm.is_some() { WARM_BOUND_PUSH } else { BOUND_PUSH };
    let push = |value: f64, bound: f64| value.clamp(-inside * bound, inside * bound);
    let start = &problem.start;
    let mut x: Vec<Vec5> = (0..=n).map(|k| Vec5::from_column_slice(&states[k * NX..(k + 1) * NX])).collect();
    let mut u: Vec<Vec3> = (0..n).map(|k| Vec3::new(push(controls[2 * k], problem.a_max), push(controls[2 * k + 1], problem.omega_max), 0.0)).collect();
    x[0] = Vec5::from_column_slice(&start[..NX]);
    u[0] = Vec3::new(start[5], start[6], 0.0);
    x[1] = problem.advance(&x[0], &u[0]);
    for state in x.iter_mut().skip(2) {
        state[3] = push(state[3], problem.v_max);
        state[4] = push(state[4], problem.phi_max);
    }
    let mut mu = settings.mu_init;
    let mut iterate = Iterate { x, u, t: Vec::new(), lambda: vec![0.0; layout.rows.len()], log_t: 0.0 };
    let mut nu = vec![Vec5::zeros(); n];
    let mut eta = [0.0; 2];
    let warm = warm.filter(|warm| warm.duals.shape == shape).map(|warm| warm_start(problem, &layout, &mut iterate, &mut nu, &mut eta, warm));
    let mut eval = Evaluation::new(problem, &layout, &iterate);
    match warm {
        None => {
            if problem.elastic() {
                // Each stage's slack starts just above its deepest overlap, so that its rows start feasible.
                for k in 1..n {
                    let clearances = problem.clearance_count(k);
                    let deepest = eval.rows.value[layout.start[k]..layout.start[k] + clearances].iter().fold(0.0_f64, |worst, g| worst.min(*g));
                    iterate.u[k][2] = SLACK_INIT - deepest;
                }
                eval = Evaluation::new(problem, &layout, &iterate);
            }
            iterate.t = eval.rows.value.iter().map(|g| g.max(SLACK_FLOOR)).collect();
            iterate.lambda = iterate.t.iter().map(|t| mu / t).collect();
        }
        Some((previous_mu, copied)) => {
            iterate.t = eval.rows.value.iter().map(|g| g.max(WARM_FLOOR)).collect();
            let most = WARM_COMPLEMENTARITY * previous_mu;
            for (((t, lambda), &g), copied) in iterate.t.iter_mut().zip(iterate.lambda.iter_mut()).zip(&eval.rows.value).zip(copied) {
                if !copied {
                    *lambda = mu / *t;
                } else if *t * *lambda > most {
                    // A row still on its bound keeps its multiplier and takes a slack that fits it,
                    // a row the shift moved off its bound a multiplier that fits its slack.
                    if g <= WARM_ACTIVE {
                        *t = (most / *lambda).max(WARM_FLOOR * 1e-6);
                    } else {
                        *lambda = most / *t;
                    }
                }
            }
            // Where the shift left the previous solution optimal the barrier carries on from where
            // it ended; the further from stationary, the larger it starts, up to `mu_init`, and the
            // further from feasible, up to WARM_MU_INFEASIBLE.
            let primal = eval.max_infeasibility(&iterate);
            let error = primal.max(dual_infeasibility(problem, &layout, &iterate, &eval, &problem.linearize(&iterate), &nu, eta));
            mu = error.min(mu).max(previous_mu).max(primal.min(WARM_MU_INFEASIBLE));
        }
    }
    iterate.slacks_changed();
    let mut filter: Vec<(f64, f64)> = Vec::new();
    let first_infeasibility = eval.infeasibility(&iterate).max(1.0);
    let (theta_max, theta_min) = (1e4 * first_infeasibility, 1e-4 * first_infeasibility);
    let rows_count = layout.rows.len().max(1);
    let mut iterations = 0;
    let mut last_damping: f64 = 0.0;
    let mut short_steps = 0;
    let status = loop {
        let primal = eval.max_infeasibility(&iterate);
        let dynamics = problem.linearize(&iterate);
        let dual = dual_infeasibility(problem, &layout, &iterate, &eval, &dynamics, &nu, eta);
        let multipliers: f64 = iterate.lambda.iter().sum::<f64>() + nu.iter().map(|v| v.abs().sum()).sum::<f64>();
        let scale = (multipliers / (rows_count + NX * n) as f64).max(100.0) / 100.0;
        let complementarity = |mu: f64| iterate.t.iter().zip(&iterate.lambda).map(|(t, l)| (t * l - mu).abs()).fold(0.0, f64::max);
        let error = |mu: f64| (dual / scale).max(primal).max(complementarity(mu) / scale);
        // The end measures stationarity against the tolerance times DUAL_TOLERANCE.
        if (dual / (DUAL_TOLERANCE * scale)).max(primal).max(complementarity(0.0) / scale) <= settings.tolerance {
            break Status::Converged;
        }
        let (nonlinear, linear) = eval.infeasibility_parts(&iterate);
        let feasible = nonlinear <= ACCEPTABLE_PRIMAL.max(settings.tolerance) && linear <= settings.tolerance;
        if feasible && complementarity(0.0) <= ACCEPTABLE_COMPLEMENTARITY * scale && dual <= ACCEPTABLE_DUAL * scale {
            break Status::Acceptable;
        }
        // IPOPT's monotone rule: a smaller barrier once the current one's problem is solved well enough.
        while mu > settings.tolerance / 10.0 && error(mu) <= 10.0 * mu {
            mu = (0.2 * mu).min(mu.powf(1.5)).max(settings.tolerance / 10.0);
            filter.clear();
        }
        if iterations >= settings.max_iterations {
            break Status::MaxIterations;
        }
        if settings.deadline.is_some_and(|deadline| Instant::now() >= deadline) {
            break Status::Deadline;
        }
        let residuals = Residuals::of(&eval, &iterate);
        // Inertia correction, as IPOPT's: none if the recursion's control blocks are definite,
        // else from a third of the last correction up, eightfold each time.
        let mut linearization = Linearization { problem, layout: &layout, iterate: &iterate, eval: &eval, dynamics: &dynamics, nu: &nu, mu, damping: 0.0 };
        let condensed = linearization.condense();
        let step = loop {
            match linearization.step(&condensed, &residuals) {
                Some(step) => break Some(step),
                None if linearization.damping < 1e8 => {
                    let damping = linearization.damping;
                    linearization.damping = if damping > 0.0 { damping * 8.0 } else if last_damping > 0.0 { (last_damping / 3.0).max(1e-12) } else { 1e-4 };
                }
                None => break None,
            }
        };
        if linearization.damping > 0.0 {
            last_damping = linearization.damping;
        }
        let Some(step) = step else { break Status::Stalled };
        let search = LineSearch { linearization: &linearization, condensed: &condensed, residuals: &residuals, filter: &filter, theta_max, theta_min };
        let Some((mut trial, trial_eval, step, alpha, kind)) = search.run(step) else { break Status::Stalled };
        if kind == Acceptance::Infeasibility {
            let (theta, phi) = (eval.infeasibility(&iterate), eval.barrier(&iterate, mu));
            filter.push(((1.0 - GAMMA_THETA) * theta, phi - GAMMA_PHI * theta));
        }
        let alpha_dual = fraction_to_boundary(&iterate.lambda, &step.dlambda, (1.0 - mu).max(0.99));
        for ((lambda, dl), t) in trial.lambda.iter_mut().zip(&step.dlambda).zip(&trial.t) {
            // Keeps each multiplier within a factor of 1e10 of its central value mu / t.
            *lambda = (*lambda + alpha_dual * dl).clamp(mu / (1e10 * t), 1e10 * mu / t);
        }
        for (nu, new) in nu.iter_mut().zip(&step.nu) {
            *nu += (new - *nu) * alpha;
        }
        eta = [eta[0] + alpha * (step.eta[0] - eta[0]), eta[1] + alpha * (step.eta[1] - eta[1])];
        iterate = trial;
        eval = trial_eval;
        iterations += 1;
        // At the smallest barrier, steps this short make no progress any more.
        short_steps = if alpha < SHORT_STEP && mu <= settings.tolerance / 10.0 { short_steps + 1 } else { 0 };
        if short_steps >= SHORT_STEPS {
            break Status::Stalled;
        }
    };
    let cost = eval.cost - eval.penalty;
    let states = iterate.x.iter().flat_map(|x| x.iter().copied()).collect();
    let controls = iterate.u.iter().flat_map(|u| [u[0], u[1]]).collect();
    let duals = Duals { shape, slacks: iterate.u.iter().map(|u| u[2]).collect(), lambda: iterate.lambda, nu, eta, mu };
    Ok(Solution { status, iterations, cost, states, controls, duals })
}

/// Copies a previous solution's duals, `warm.shift` elements on, into the iterate: stage k takes
/// stage k + shift's rows kind by kind (the last element's past the end of the old horizon, the
/// last node its own). Returns the barrier parameter the previous solve ended with and which rows
/// took a multiplier.
// k indexes the stages of the rows, the slacks and the dynamics multipliers alike.
#[allow(clippy::needless_range_loop)]
fn warm_start(problem: &Problem, layout: &Layout, iterate: &mut Iterate, nu: &mut [Vec5], eta: &mut [f64; 2], warm: WarmStart<'_>) -> (f64, Vec<bool>) {
    let (n, old) = (problem.elements, warm.duals);
    let mut copied = vec![false; layout.rows.len()];
    for k in 1..=n {
        let source = if k == n { n } else { (k + warm.shift).min(n - 1) };
        let (new_kinds, old_kinds) = (Layout::kinds(problem, k), Layout::kinds(problem, source));
        let (mut at, mut from) = (layout.start[k], layout.start[source]);
        for (&count, &old_count) in new_kinds.iter().zip(&old_kinds) {
            if count == old_count {
                iterate.lambda[at..at + count].copy_from_slice(&old.lambda[from..from + count]);
                copied[at..at + count].fill(true);
            }
            at += count;
            from += old_count;
        }
        if k < n {
            iterate.u[k][2] = old.slacks[source].max(0.0);
            nu[k] = old.nu[source];
        }
    }
    *eta = old.eta;
    (old.mu, copied)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A 20 s plan from rest at the origin to rest at `(goal_x, goal_y)`, heading 0, past obstacles
    /// of radius-sum `reach` parked at `parked`.
    fn problem(goal: (f64, f64), parked: &[(f64, f64)], reach: f64) -> Problem {
        let elements = 40;
        let nodes = elements + 1;
        let positions = (0..nodes).flat_map(|_| parked.iter().flat_map(|&(x, y)| [x, y])).collect();
        Problem {
            elements,
            step: 20.0 / elements as f64,
            wheelbase: 2.8,
            scheme: Scheme::Rk4 { substeps: 2 },
            start: [0.0; 7],
            target: [goal.0, goal.1, 0.0, 0.0, 0.0],
            v_max: 1.0,
            phi_max: 0.7,
            a_max: 0.5,
            omega_max: 0.5,
            disc_offsets: vec![1.4],
            centre_offset: 1.4,
            map: Some(MapRows { area: [-10.0, 40.0, -10.0, 10.0], slacked: false }),
            obstacles: parked.len(),
            positions,
            distances: vec![reach; nodes * parked.len()],
            terminal_positions: Vec::new(),
            terminal_distances: Vec::new(),
            regularization: 0.0,
            slack_penalty: Some(1e3),
        }
    }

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

    fn settings() -> Settings {
        Settings { max_iterations: 300, tolerance: 1e-6, mu_init: 0.1, deadline: None }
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
        assert!(violation(&problem, &solution) <= ACCEPTABLE_PRIMAL, "violation {}", violation(&problem, &solution));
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
        assert!(violation(&problem, &solution) <= ACCEPTABLE_PRIMAL);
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
        let tiny = Settings { mu_init: 1e-9, ..settings() };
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
        let warm = solve(&shifted, &states, &controls, &Settings { mu_init: 1e-4, ..settings() }, Some(WarmStart { duals: &cold.duals, shift })).unwrap();
        let fresh = solve(&shifted, &guess(&shifted).0, &guess(&shifted).1, &settings(), None).unwrap();
        assert!(solved(warm.status) && solved(fresh.status));
        assert!(warm.iterations < fresh.iterations, "warm {} against cold {}", warm.iterations, fresh.iterations);
        assert!(violation(&shifted, &warm) <= ACCEPTABLE_PRIMAL);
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
            assert!(violation(&problem, &solution) <= ACCEPTABLE_PRIMAL);
            let lowest = solution.states.chunks(NX).map(|x| x[1] + problem.centre_offset * x[2].sin()).fold(f64::INFINITY, f64::min);
            assert!(lowest >= -10.0 - 1e-9, "G reaches y = {lowest}");
        }
    }

    proptest! {
        /// The stage curvature sums the clearance Hessians in closed form; written out row by row
        /// they agree, and they are the derivative of the clearance's gradient.
        #[test]
        fn row_curvature_sums_the_clearance_hessians(
            x in -5.0..5.0f64, y in -5.0..5.0f64, theta in -3.2..3.2f64,
            parked in proptest::collection::vec((-9.0..9.0f64, -9.0..9.0f64), 1..4),
            weights in proptest::collection::vec(0.0..10.0f64, 8),
        ) {
            let single = problem((20.0, 0.0), &parked, 2.5);
            let problem = Problem { disc_offsets: vec![-0.7, 2.1], distances: [single.distances.clone(), single.distances.clone()].concat(), ..single };
            let (k, state) = (5, Vec5::new(x, y, theta, 0.5, 0.1));
            let pose = Pose::of(&state);
            for stage in [1, k, problem.elements] {
                prop_assert_eq!(problem.clearance_count(stage), problem.clearances(stage).count());
            }
            let rows = problem.clearance_count(k);
            let lambda: Vec<f64> = weights.iter().cycle().take(rows + 4).copied().collect();
            let mut expected = SMatrix::<f64, 3, 3>::zeros();
            for ((offset, centre, required, _), weight) in problem.clearances(k).zip(&lambda) {
                let hessian = clearance_hessian(pose, offset, centre, required);
                expected -= hessian * *weight;
                let step = 1e-6;
                for i in 0..3 {
                    let (mut ahead, mut behind) = (state, state);
                    ahead[i] += step;
                    behind[i] -= step;
                    let (a, b) = (clearance(Pose::of(&ahead), offset, centre, required).1, clearance(Pose::of(&behind), offset, centre, required).1);
                    for j in 0..3 {
                        let numeric = (a[j] - b[j]) / (2.0 * step);
                        prop_assert!((numeric - hessian[(j, i)]).abs() <= 1e-5 * (1.0 + numeric.abs()), "d2/d{i}d{j}: {numeric} against {}", hessian[(j, i)]);
                    }
                }
            }
            let second = [-pose.cos, pose.cos, -pose.sin, pose.sin].map(|c| c * problem.centre_offset);
            expected[(2, 2)] -= lambda[rows..].iter().zip(second).map(|(l, c)| l * c).sum::<f64>();
            let mut evaluated = Rows::with_capacity(rows + 13, rows + 4);
            problem.rows(k, &state, pose, Some(&Vec3::new(0.1, 0.0, 0.2)), &mut evaluated);
            let curvature = problem.row_curvature(k, &pose, &lambda, &evaluated.gradient[..rows + 4], &evaluated.inverse_root[..rows + 4]);
            prop_assert!((curvature - expected).amax() <= 1e-9 * (1.0 + expected.amax()), "{curvature} against {expected}");
        }
    }

    /// The Hessian of [`clearance`] over `x, y, theta`, row by row.
    fn clearance_hessian(pose: Pose, offset: f64, centre: [f64; 2], required: f64) -> SMatrix<f64, 3, 3> {
        let (_, gradient, inverse_root, [dx, dy]) = clearance(pose, offset, centre, required);
        let root = 1.0 / inverse_root;
        let (cos, sin) = (pose.cos, pose.sin);
        // The gap's Jacobian over x, y, theta, and its second derivative in theta.
        let jacobian = SMatrix::<f64, 2, 3>::new(1.0, 0.0, -offset * sin, 0.0, 1.0, offset * cos);
        let g = SVector::<f64, 3>::from(gradient);
        let mut hessian = (jacobian.transpose() * jacobian - g * g.transpose()) / root;
        hessian[(2, 2)] -= offset * (dx * cos + dy * sin) / root;
        hessian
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
            let solution = solve(&problem, &states, &controls, &Settings { max_iterations: 150, ..settings() }, None).unwrap();
            if solved(solution.status) {
                prop_assert!(violation(&problem, &solution) < 1e-5, "violation {}", violation(&problem, &solution));
            }
            prop_assert!(solution.states.iter().all(|v| v.is_finite()));
        }
    }
}
