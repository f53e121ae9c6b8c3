//! Where each stage's rows sit in the flat arrays and how they depend on the variables; the
//! iterate; its evaluation (cost, rows, dynamics defects); the residuals a Newton step drives to zero.

use super::problem::{Pose, Problem};
use super::{Vec3, Vec5, Vec8, NX};

/// A general row's gradient over [`GENERAL_SUPPORT`], the only variables it depends on.
pub(super) type SupportGradient = [f64; 4];

/// Row values `g(z) >= 0`, stage after stage, and the gradients of the general rows (clearances
/// and map rows) over [`GENERAL_SUPPORT`]; a bound's gradient is its [`Dependence`].
pub(super) struct Rows {
    pub(super) value: Vec<f64>,
    pub(super) gradient: Vec<SupportGradient>,
    /// A general row's `1 / |D - o|` if it is a clearance, from which its curvature follows; else 0.
    pub(super) inverse_root: Vec<f64>,
}

impl Rows {
    pub(super) fn with_capacity(rows: usize, general: usize) -> Self {
        Rows { value: Vec::with_capacity(rows), gradient: Vec::with_capacity(general), inverse_root: Vec::with_capacity(general) }
    }
    pub(super) fn push_general(&mut self, value: f64, gradient: SupportGradient, inverse_root: f64) {
        self.value.push(value);
        self.gradient.push(gradient);
        self.inverse_root.push(inverse_root);
    }
    /// `bound - value` and `bound + value`: the upper and lower bound on one variable.
    pub(super) fn push_bounds(&mut self, value: f64, bound: f64) {
        self.value.extend([bound - value, bound + value]);
    }
}

/// How a row depends on the stage's variables: a bound, `coefficient * z[index]` plus a constant,
/// or a general row whose gradient is `slot` in [`Rows::gradient`].
#[derive(Clone, Copy)]
pub(super) enum Dependence {
    Bound { index: usize, coefficient: f64 },
    General { slot: usize },
}

impl Dependence {
    /// `gradient' z`, using only the variables the row depends on.
    pub(super) fn dot(self, gradients: &[SupportGradient], z: &Vec8) -> f64 {
        match self {
            Dependence::Bound { index, coefficient } => coefficient * z[index],
            Dependence::General { slot } => GENERAL_SUPPORT.iter().zip(&gradients[slot]).map(|(&i, g)| g * z[i]).sum(),
        }
    }

    /// `gradient += weight * the row's gradient`.
    pub(super) fn add_to(self, gradients: &[SupportGradient], weight: f64, gradient: &mut Vec8) {
        match self {
            Dependence::Bound { index, coefficient } => gradient[index] += weight * coefficient,
            Dependence::General { slot } => {
                for (&i, g) in GENERAL_SUPPORT.iter().zip(&gradients[slot]) {
                    gradient[i] += weight * g;
                }
            }
        }
    }
}

/// What a row stands for within its stage, the same in any solve of the same elements and discs:
/// its kind (0 node clearance, 1 terminal-sample clearance, 2 polygon, 3 map, 4 state bound, 5
/// control bound, 6 slack) and its indices (disc, obstacle or piece key, sample, which bound).
/// Within a stage the rows are in increasing order of their keys, by which a warm start matches them.
pub(super) type RowKey = [usize; 4];

/// Row counts are the same at every iterate: where each stage's rows and general rows start in the
/// flat arrays, how each row depends on the variables, and each row's key.
pub(super) struct Layout {
    pub(super) start: Vec<usize>,
    pub(super) general_start: Vec<usize>,
    pub(super) rows: Vec<Dependence>,
    pub(super) keys: Vec<RowKey>,
}

/// The first node whose position and heading the variables move freely: node 1 follows from the
/// start state and controls, and node 2's x, y and theta from node 1's state up to what the first
/// free controls add within one element (nothing with Euler, O(h^2) with RK4). A row of those
/// alone at an earlier node is (nearly) a constant, which a barrier cannot keep on its bound (a
/// start on the map's inset edge at rest stalled the solve), so such rows are kept only where a
/// slack can change them.
pub(super) const FIRST_FREE_POSE: usize = 3;

/// The variables a clearance or map row depends on: x, y, theta and the stage's slack.
pub(super) const GENERAL_SUPPORT: [usize; 4] = [0, 1, 2, NX + 2];

impl Layout {
    pub(super) fn new(problem: &Problem) -> Self {
        let n = problem.elements;
        let (mut start, mut general_start) = (vec![0; n + 2], vec![0; n + 2]);
        let (mut rows, mut keys) = (Vec::new(), Vec::new());
        let mut general = 0;
        // Each bounded variable has its upper bound (bound - z) and its lower bound (bound + z).
        let bounds = |indices: [usize; 2]| {
            indices.into_iter().flat_map(|index| [-1.0, 1.0].map(|coefficient| Dependence::Bound { index, coefficient }))
        };
        for k in 1..=n {
            let [clearances, map, state, control, slack] = Self::kinds(problem, k);
            rows.extend((general..general + clearances + map).map(|slot| Dependence::General { slot }));
            general += clearances + map;
            rows.extend(bounds([3, 4]).take(state));
            rows.extend(bounds([NX, NX + 1]).take(control));
            rows.extend(std::iter::repeat_n(Dependence::Bound { index: NX + 2, coefficient: 1.0 }, slack));
            keys.extend(problem.clearance_keys(k));
            for (kind, count) in [(3, map), (4, state), (5, control), (6, slack)] {
                keys.extend((0..count).map(|i| [kind, i, 0, 0]));
            }
            start[k + 1] = rows.len();
            general_start[k + 1] = general;
        }
        debug_assert_eq!(keys.len(), rows.len());
        Layout { start, general_start, rows, keys }
    }

    /// What a solve's duals must match to start another: the elements and the discs, within
    /// which the rows' keys mean the same.
    pub(super) fn shape(problem: &Problem) -> [usize; 2] {
        [problem.elements, problem.discs()]
    }

    pub(super) fn general(&self, k: usize) -> std::ops::Range<usize> {
        self.general_start[k]..self.general_start[k + 1]
    }

    pub(super) fn stage(&self, k: usize) -> std::ops::Range<usize> {
        self.start[k]..self.start[k + 1]
    }

    /// Stage k's bound rows, which follow its general rows.
    pub(super) fn bounds(&self, k: usize) -> std::ops::Range<usize> {
        self.start[k] + self.general(k).len()..self.start[k + 1]
    }

    /// How many rows stage k has of each kind, in their order: clearances, map, state bounds,
    /// control bounds, slack.
    pub(super) fn kinds(problem: &Problem, k: usize) -> [usize; 5] {
        let n = problem.elements;
        let map = if problem.map_rows(k).is_some() { 4 } else { 0 };
        let (state, control) = (if k > 1 { 4 } else { 0 }, if k < n { 4 } else { 0 });
        [problem.clearance_count(k), map, state, control, usize::from(k < n && problem.elastic())]
    }
}

/// The iterate: states and controls, and per row its slack `t > 0` and multiplier.
#[derive(Clone)]
pub(super) struct Iterate {
    pub(super) x: Vec<Vec5>,
    pub(super) u: Vec<Vec3>,
    pub(super) t: Vec<f64>,
    pub(super) lambda: Vec<f64>,
    /// `sum(ln t)`, kept by [`Iterate::slacks_changed`]: the barrier term, which the line search
    /// needs at every trial and at the iterate.
    pub(super) log_t: f64,
}

impl Iterate {
    pub(super) fn slacks_changed(&mut self) {
        // One logarithm per 16 slacks, of their product, unless it leaves the normal range.
        self.log_t = self
            .t
            .chunks(16)
            .map(|chunk| {
                let product: f64 = chunk.iter().product();
                if product.is_normal() {
                    product.ln()
                } else {
                    chunk.iter().map(|t| t.ln()).sum()
                }
            })
            .sum();
    }
}

/// What the filter and the error need at an iterate.
pub(super) struct Evaluation {
    pub(super) cost: f64,
    pub(super) penalty: f64,
    pub(super) rows: Rows,
    /// `X_k+1 - f(X_k, U_k)` for k = 1 .. N-1 (index k).
    pub(super) defects: Vec<Vec5>,
    pub(super) terminal: [f64; 2],
    /// Each state's pose, which the linearization reuses.
    pub(super) poses: Vec<Pose>,
}

impl Evaluation {
    // k indexes the states, the controls and the defects alike.
    #[allow(clippy::needless_range_loop)]
    pub(super) fn new(problem: &Problem, layout: &Layout, iterate: &Iterate) -> Self {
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

    pub(super) fn gaps<'a>(&'a self, iterate: &'a Iterate) -> impl Iterator<Item = f64> + 'a {
        self.rows.value.iter().zip(&iterate.t).map(|(g, t)| g - t)
    }

    /// The l1 norm of every equality residual: the dynamics, the terminal rows and `g - t`.
    pub(super) fn infeasibility(&self, iterate: &Iterate) -> f64 {
        let dynamics: f64 = self.defects.iter().map(|d| d.abs().sum()).sum();
        dynamics + self.gaps(iterate).map(f64::abs).sum::<f64>() + self.terminal[0].abs() + self.terminal[1].abs()
    }

    /// The largest residual of the rows and of the pose's dynamics (x, y, theta), and the largest
    /// of the linear rest: the dynamics of v and phi, which a full Newton step meets exactly, and
    /// the terminal rows.
    pub(super) fn infeasibility_parts(&self, iterate: &Iterate) -> (f64, f64) {
        let pose = self.defects.iter().map(|d| d.fixed_rows::<3>(0).amax()).fold(0.0, f64::max);
        let rates = self.defects.iter().map(|d| d.fixed_rows::<2>(3).amax()).fold(0.0, f64::max);
        let rows = self.gaps(iterate).map(f64::abs).fold(0.0, f64::max);
        (pose.max(rows), rates.max(self.terminal[0].abs()).max(self.terminal[1].abs()))
    }

    pub(super) fn barrier(&self, iterate: &Iterate, mu: f64) -> f64 {
        debug_assert!((iterate.log_t - iterate.t.iter().map(|t| t.ln()).sum::<f64>()).abs() <= 1e-9 * (1.0 + iterate.log_t.abs()));
        self.cost - mu * iterate.log_t
    }
}

/// The equality residuals a Newton step drives to zero: the dynamics defects, the terminal rows
/// and each row's `g - t`.
#[derive(Clone)]
pub(super) struct Residuals {
    pub(super) defects: Vec<Vec5>,
    pub(super) terminal: [f64; 2],
    pub(super) gaps: Vec<f64>,
}

impl Residuals {
    pub(super) fn of(eval: &Evaluation, iterate: &Iterate) -> Self {
        Residuals { defects: eval.defects.clone(), terminal: eval.terminal, gaps: eval.gaps(iterate).collect() }
    }

    /// `weight * self + other`: the right-hand side of a second-order correction.
    pub(super) fn blend(&self, weight: f64, other: &Residuals) -> Self {
        Residuals {
            defects: self.defects.iter().zip(&other.defects).map(|(a, b)| a * weight + b).collect(),
            terminal: [weight * self.terminal[0] + other.terminal[0], weight * self.terminal[1] + other.terminal[1]],
            gaps: self.gaps.iter().zip(&other.gaps).map(|(a, b)| weight * a + b).collect(),
        }
    }
}
