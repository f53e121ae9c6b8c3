//! The problem one solve takes, as plain data, and what it defines: the rows `g(z) >= 0` of each
//! stage with their gradients and curvature, the cost, and the element map of the dynamics.

use super::bicycle::{Discretization, Scheme};
use super::layout::{RowKey, Rows, SupportGradient, FIRST_FREE_POSE};
use super::riccati::Dynamics;
use super::{Iterate, Vec3, Vec5, Vec8, NX};
use crate::error::{Error, Result};
use crate::geometry::{ConvexPolygon, Nearest};
use nalgebra::SMatrix;

/// Added under the square roots of the distance rows, as in `fsto.ocp.ROOT_SMOOTHING`.
pub(super) const ROOT_SMOOTHING: f64 = 1e-6;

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
    /// Which node clearances have rows, (elements + 1, discs, obstacles) like `distances`; `None`
    /// for all of them. A caller screens out the disc-obstacle pairs too far from the vehicle at
    /// a node to matter there, and checks the solution against them.
    pub node_rows: Option<Vec<bool>>,
    /// Which obstacle of the caller's scene each obstacle is, and which piece each polygon is,
    /// increasing; `None` for 0, 1, 2, ... A warm start matches rows by them ([`RowKey`]), so that
    /// a solve with more obstacles or pieces than the one before it (screened ones joining)
    /// starts every row the two share from its multiplier there.
    pub obstacle_keys: Option<Vec<usize>>,
    pub polygon_keys: Option<Vec<usize>>,
    /// Terminal-safety samples that X_N keeps clear: (samples, obstacles, 2) and (samples, discs, obstacles).
    pub terminal_positions: Vec<f64>,
    pub terminal_distances: Vec<f64>,
    /// Static convex polygons every disc keeps clear of.
    pub polygons: Vec<ConvexPolygon>,
    /// Distance each disc centre keeps from every polygon, (elements + 1, discs); empty without polygons.
    pub polygon_distances: Vec<f64>,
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

impl Problem {
    pub(super) fn discs(&self) -> usize {
        self.disc_offsets.len()
    }
    pub(super) fn samples(&self) -> usize {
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
        if self.node_rows.as_ref().is_some_and(|rows| rows.len() != nodes * discs * obstacles) {
            return Err(Error::invalid("node_rows", format!("must have shape ({nodes}, {discs}, {obstacles}) like distances")));
        }
        if self.terminal_positions.len() != self.samples() * obstacles * 2
            || self.terminal_distances.len() != self.samples() * discs * obstacles
        {
            return Err(Error::invalid("terminal_positions", "terminal positions and distances must describe the same samples"));
        }
        let increasing = |keys: &Option<Vec<usize>>, count: usize| {
            keys.as_ref().is_none_or(|keys| keys.len() == count && keys.windows(2).all(|pair| pair[0] < pair[1]))
        };
        if !increasing(&self.obstacle_keys, obstacles) || !increasing(&self.polygon_keys, self.polygons.len()) {
            return Err(Error::invalid("obstacle_keys", "obstacle and polygon keys must be increasing, one per obstacle and per polygon"));
        }
        if self.polygon_distances.len() != if self.polygons.is_empty() { 0 } else { nodes * discs } {
            return Err(Error::invalid("polygon_distances", format!("must have shape ({nodes}, {discs}) with polygons, none without")));
        }
        self.scheme.validate()?;
        let scalars = [self.step, self.wheelbase, self.v_max, self.phi_max, self.a_max, self.omega_max];
        if scalars.iter().any(|value| !(value.is_finite() && *value > 0.0)) {
            return Err(Error::invalid("step", "step, wheelbase and the bounds must be finite and > 0"));
        }
        let all = self.start.iter().chain(&self.target).chain(&self.disc_offsets).chain(&self.positions).chain(&self.distances);
        if !all
            .chain(&self.terminal_positions)
            .chain(&self.terminal_distances)
            .chain(&self.polygon_distances)
            .all(|value| value.is_finite())
        {
            return Err(Error::invalid("start", "every number of the problem must be finite"));
        }
        Ok(())
    }

    pub(super) fn model(&self) -> Discretization {
        Discretization { scheme: self.scheme, step: self.step, wheelbase: self.wheelbase }
    }

    /// One element from state `x` under the controls `u`.
    pub(super) fn advance(&self, x: &Vec5, u: &Vec3) -> Vec5 {
        self.model().advance(x, u[0], u[1])
    }

    /// The element maps' derivatives at every stage k = 1 .. N-1 of `iterate`: what each Newton
    /// step from it needs of the dynamics, computed once per iterate.
    pub(super) fn linearize(&self, iterate: &Iterate) -> Dynamics {
        let model = self.model();
        Dynamics { stages: (1..self.elements).map(|k| model.linearize(&iterate.x[k], iterate.u[k][0], iterate.u[k][1])).collect() }
    }

    pub(super) fn elastic(&self) -> bool {
        self.slack_penalty.is_some()
    }

    /// Whether stage k's collision rows share the stage's slack: every stage but the last, whose
    /// node has no control and so no slack.
    pub(super) fn slacked(&self, k: usize) -> bool {
        self.elastic() && k < self.elements
    }

    /// Stage k's map rows, if it has any: their box, and whether the stage's slack relaxes them.
    /// Before [`FIRST_FREE_POSE`] they are kept only where the slack relaxes them.
    pub(super) fn map_rows(&self, k: usize) -> Option<([f64; 4], bool)> {
        let map = self.map?;
        let relaxed = map.slacked && self.slacked(k);
        (k >= FIRST_FREE_POSE || relaxed).then_some((map.area, relaxed))
    }

    /// How many of stage k's clearances from the obstacles are node rows and how many
    /// terminal-sample rows, and whether the stage's slack relaxes them. Before
    /// [`FIRST_FREE_POSE`] the node rows are kept only when a slack can change them.
    pub(super) fn clearance_tally(&self, k: usize) -> (usize, usize, bool) {
        let last = k == self.elements;
        let slacked = self.slacked(k);
        let per_sample = self.discs() * self.obstacles;
        let nodes = if k >= FIRST_FREE_POSE || slacked { self.node_pairs(k).count() } else { 0 };
        (nodes, if last { self.samples() * per_sample } else { 0 }, slacked)
    }

    /// The disc-obstacle pairs `j * obstacles + i` that have rows at node k ([`Problem::node_rows`]).
    fn node_pairs(&self, k: usize) -> impl Iterator<Item = usize> + '_ {
        let per_sample = self.discs() * self.obstacles;
        let kept = self.node_rows.as_ref().map(|rows| &rows[k * per_sample..(k + 1) * per_sample]);
        (0..per_sample).filter(move |&n| kept.is_none_or(|kept| kept[n]))
    }

    /// How many rows stage k keeps against the polygons: one per disc and polygon where it keeps
    /// node rows against the obstacles.
    pub(super) fn polygon_count(&self, k: usize) -> usize {
        if k >= FIRST_FREE_POSE || self.slacked(k) {
            self.discs() * self.polygons.len()
        } else {
            0
        }
    }

    /// How many clearances stage k keeps: `self.clearances(k).count()` and the polygon rows.
    pub(super) fn clearance_count(&self, k: usize) -> usize {
        let (nodes, samples, _) = self.clearance_tally(k);
        nodes + samples + self.polygon_count(k)
    }

    /// The clearances stage k keeps ([`Problem::clearance_tally`]): disc offset, obstacle centre,
    /// required distance and whether the stage's slack relaxes it.
    pub(super) fn clearances(&self, k: usize) -> impl Iterator<Item = (f64, [f64; 2], f64, bool)> + '_ {
        let (discs, obstacles) = (self.discs(), self.obstacles);
        let (nodes, samples, slacked) = self.clearance_tally(k);
        let node = self.node_pairs(k).take(nodes).map(move |n| {
            let (j, i) = (n / obstacles, n % obstacles);
            let at = 2 * (k * obstacles + i);
            (self.disc_offsets[j], [self.positions[at], self.positions[at + 1]], self.distances[(k * discs + j) * obstacles + i], slacked)
        });
        let terminal = (0..samples).map(move |n| {
            let (sample, j, i) = (n / (discs * obstacles), (n / obstacles) % discs, n % obstacles);
            let at = 2 * (sample * obstacles + i);
            (
                self.disc_offsets[j],
                [self.terminal_positions[at], self.terminal_positions[at + 1]],
                self.terminal_distances[(sample * discs + j) * obstacles + i],
                false,
            )
        });
        node.chain(terminal)
    }

    /// The keys of stage k's clearance rows, in the order of [`Problem::clearances`] and then the
    /// polygon rows, disc by disc: each kind's rows in increasing order of their keys.
    pub(super) fn clearance_keys(&self, k: usize) -> impl Iterator<Item = RowKey> + '_ {
        let (discs, obstacles, polygons) = (self.discs(), self.obstacles, self.polygons.len());
        let (nodes, samples, _) = self.clearance_tally(k);
        let key = |keys: &Option<Vec<usize>>, i: usize| keys.as_ref().map_or(i, |keys| keys[i]);
        let node = self.node_pairs(k).take(nodes).map(move |n| [0, n / obstacles, key(&self.obstacle_keys, n % obstacles), 0]);
        let terminal =
            (0..samples).map(move |n| [1, n / (discs * obstacles), (n / obstacles) % discs, key(&self.obstacle_keys, n % obstacles)]);
        let polygon = (0..self.polygon_count(k)).map(move |r| [2, r / polygons, key(&self.polygon_keys, r % polygons), 0]);
        node.chain(terminal).chain(polygon)
    }

    /// Stage k's rows at `x`, `u` (`u` is `None` at the last node): the clearances, G in the map
    /// ([`Problem::map_rows`]), then the bounds. Stage 1's state is fixed, so only rows its controls
    /// can change are kept.
    pub(super) fn rows(&self, k: usize, x: &Vec5, pose: Pose, u: Option<&Vec3>, rows: &mut Rows) {
        let s = u.map_or(0.0, |u| u[2]);
        for (offset, centre, required, slacked) in self.clearances(k) {
            let (value, [gx, gy, gtheta], inverse_root, _) = clearance(pose, offset, centre, required);
            let relax = if slacked { 1.0 } else { 0.0 };
            rows.push_general(value + if slacked { s } else { 0.0 }, [gx, gy, gtheta, relax], inverse_root);
        }
        if self.polygon_count(k) > 0 {
            let slacked = self.slacked(k);
            for (j, &offset) in self.disc_offsets.iter().enumerate() {
                let required = self.polygon_distances[k * self.discs() + j];
                for polygon in &self.polygons {
                    let (value, [gx, gy, gtheta], inverse_root) = polygon_clearance(pose, offset, polygon, required);
                    let relax = if slacked { 1.0 } else { 0.0 };
                    rows.push_general(value + if slacked { s } else { 0.0 }, [gx, gy, gtheta, relax], inverse_root);
                }
            }
        }
        if let Some(([x_min, x_max, y_min, y_max], relaxed)) = self.map_rows(k) {
            let (cos, sin) = (pose.cos, pose.sin);
            let (gx, gy) = (x[0] + self.centre_offset * cos, x[1] + self.centre_offset * sin);
            let relax = if relaxed { 1.0 } else { 0.0 };
            let along_x = [1.0, 0.0, -self.centre_offset * sin];
            let along_y = [0.0, 1.0, self.centre_offset * cos];
            let mut push = |value: f64, [gx, gy, gtheta]: [f64; 3]| rows.push_general(value + relax * s, [gx, gy, gtheta, relax], 0.0);
            push(gx - x_min, along_x);
            push(x_max - gx, along_x.map(|g| -g));
            push(gy - y_min, along_y);
            push(y_max - gy, along_y.map(|g| -g));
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
    pub(super) fn row_curvature(
        &self,
        k: usize,
        pose: &Pose,
        lambda: &[f64],
        gradient: &[SupportGradient],
        inverse_root: &[f64],
    ) -> SMatrix<f64, 3, 3> {
        let (sin, cos) = (pose.sin, pose.cos);
        let count = self.clearance_count(k);
        // A clearance's Hessian is (J'J - g g') / root, less offset (dx cos + dy sin) / root in
        // theta, where (dx, dy) = root (g_x, g_y) and the gap's Jacobian J over x, y, theta is
        // [1 0 -o sin; 0 1 o cos]: J'J depends on the row only through its offset o, so the
        // rows' weights are summed against 1, o and o^2 and J'J is formed once.
        let (mut plain, mut first, mut second) = (0.0, 0.0, 0.0);
        let mut outer = [0.0; 6];
        // The obstacle rows come first ([`Problem::clearances`]), then the polygon rows disc by
        // disc, `polygons` at a time. A polygon row is a clearance from its nearest vertex, or one
        // whose `inverse_root` is 0: a distance along an edge's normal, curved only through the
        // disc's turn ([`polygon_clearance`]).
        let obstacle_offsets = self.clearances(k).map(|(offset, ..)| offset);
        let polygon_offsets = (0..self.polygon_count(k)).map(|r| self.disc_offsets[r / self.polygons.len().max(1)]);
        for (r, offset) in obstacle_offsets.chain(polygon_offsets).enumerate() {
            let g = &gradient[r];
            let c = lambda[r] * inverse_root[r];
            plain += c;
            first += c * offset;
            second += c * offset * offset - lambda[r] * offset * (g[0] * cos + g[1] * sin);
            for (sum, (i, j)) in outer.iter_mut().zip([(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]) {
                *sum += c * g[i] * g[j];
            }
        }
        let mut curvature = SMatrix::<f64, 3, 3>::new(
            outer[0] - plain,
            outer[1],
            outer[2] + first * sin,
            outer[1],
            outer[3] - plain,
            outer[4] - first * cos,
            outer[2] + first * sin,
            outer[4] - first * cos,
            outer[5] - second,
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
    pub(super) fn stage_cost(&self, k: usize, x: &Vec5, u: Option<&Vec3>) -> (f64, Vec8, Vec8) {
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
pub(super) struct Pose {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) cos: f64,
    pub(super) sin: f64,
}

impl Pose {
    pub(super) fn of(state: &Vec5) -> Self {
        let (sin, cos) = state[2].sin_cos();
        Pose { x: state[0], y: state[1], cos, sin }
    }
}

/// The clearance `|D - o| - required` (smoothed as in the CasADi rows) of the disc centre D
/// `offset` ahead of P from `centre`, its gradient over `x, y, theta`, `1 / |D - o|` and `D - o`.
pub(super) fn clearance(pose: Pose, offset: f64, centre: [f64; 2], required: f64) -> (f64, [f64; 3], f64, [f64; 2]) {
    let Pose { x, y, cos, sin, .. } = pose;
    let (dx, dy) = (x + offset * cos - centre[0], y + offset * sin - centre[1]);
    let root = (dx * dx + dy * dy + ROOT_SMOOTHING).sqrt();
    let value = root - (required * required + ROOT_SMOOTHING).sqrt();
    // One division: the gradient and the curvature both scale with 1 / root.
    let inverse = 1.0 / root;
    (value, [dx * inverse, dy * inverse, offset * (dy * cos - dx * sin) * inverse], inverse, [dx, dy])
}

/// The clearance of the disc centre D `offset` ahead of P from a convex polygon, less `required`:
/// smoothed as the obstacle rows near a vertex (`sqrt(|D - v|^2 + e) - sqrt(required^2 + e)`),
/// the same with the distance along the normal near an edge, and inside the polygon the (negative)
/// distance to the nearest edge's line plus `sqrt(e)`, which meets the outside form on the boundary.
/// Returns the value, its gradient over `x, y, theta` and the curvature factor of
/// [`Problem::row_curvature`]: `1 / root` at a vertex, 0 elsewhere, where the distance is linear
/// in D (the smoothing's own curvature along the normal, `e / root^3`, is left out).
pub(super) fn polygon_clearance(pose: Pose, offset: f64, polygon: &ConvexPolygon, required: f64) -> (f64, [f64; 3], f64) {
    let Pose { x, y, cos, sin } = pose;
    let centre = [x + offset * cos, y + offset * sin];
    let floor = (required * required + ROOT_SMOOTHING).sqrt();
    let along = |[dx, dy]: [f64; 2], scale: f64| [dx * scale, dy * scale, offset * (dy * cos - dx * sin) * scale];
    match polygon.nearest(centre) {
        Nearest::Vertex(v) => {
            let (value, gradient, inverse_root, _) = clearance(pose, offset, v, required);
            (value, gradient, inverse_root)
        }
        Nearest::Edge { normal, distance } => {
            let root = (distance * distance + ROOT_SMOOTHING).sqrt();
            (root - floor, along(normal, distance / root), 0.0)
        }
        Nearest::Inside { normal, distance } => (distance + ROOT_SMOOTHING.sqrt() - floor, along(normal, 1.0), 0.0),
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::stage2::layout::Rows;
    use nalgebra::SVector;
    use proptest::prelude::*;

    /// A 20 s plan from rest at the origin to rest at `(goal_x, goal_y)`, heading 0, past obstacles
    /// of radius-sum `reach` parked at `parked`.
    pub(in crate::stage2) fn problem(goal: (f64, f64), parked: &[(f64, f64)], reach: f64) -> Problem {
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
            node_rows: None,
            obstacle_keys: None,
            polygon_keys: None,
            terminal_positions: Vec::new(),
            terminal_distances: Vec::new(),
            polygons: Vec::new(),
            polygon_distances: Vec::new(),
            regularization: 0.0,
            slack_penalty: Some(1e3),
        }
    }

    proptest! {
        /// The stage curvature sums the clearance Hessians in closed form; written out row by row
        /// they agree, and they are the derivative of the clearance's gradient. With
        /// `node_rows`, a stage has rows for its kept disc-obstacle pairs alone, in their order.
        #[test]
        fn row_curvature_sums_the_clearance_hessians(
            x in -5.0..5.0f64, y in -5.0..5.0f64, theta in -3.2..3.2f64,
            parked in proptest::collection::vec((-9.0..9.0f64, -9.0..9.0f64), 1..4),
            weights in proptest::collection::vec(0.0..10.0f64, 8),
            kept in proptest::option::of(proptest::collection::vec(any::<bool>(), 41 * 2 * 3)),
        ) {
            let single = problem((20.0, 0.0), &parked, 2.5);
            let pairs = 2 * parked.len();
            let node_rows = kept.map(|kept| kept[..41 * pairs].to_vec());
            let problem = Problem {
                disc_offsets: vec![-0.7, 2.1],
                distances: (0..41).flat_map(|k| [&single.distances[k * parked.len()..(k + 1) * parked.len()]; 2].concat()).collect(),
                node_rows,
                ..single
            };
            let (k, state) = (5, Vec5::new(x, y, theta, 0.5, 0.1));
            let pose = Pose::of(&state);
            for stage in [1, k, problem.elements] {
                prop_assert_eq!(problem.clearance_count(stage), problem.clearances(stage).count());
            }
            if let Some(node_rows) = &problem.node_rows {
                let stage = &node_rows[k * pairs..(k + 1) * pairs];
                let offsets: Vec<f64> = problem.clearances(k).map(|(offset, ..)| offset).collect();
                let expected: Vec<f64> = (0..pairs).filter(|&n| stage[n]).map(|n| problem.disc_offsets[n / parked.len()]).collect();
                prop_assert_eq!(offsets, expected);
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

    proptest! {
        /// The polygon rows' gradient is their derivative, and the curvature the stage sums for
        /// them is the derivative of that gradient (up to the smoothing's own, left out).
        #[test]
        fn polygon_rows_have_their_derivatives(
            x in -6.0..6.0f64, y in -6.0..6.0f64, theta in -3.2..3.2f64, offset in -1.0..2.0f64, required in 0.5..2.0f64,
        ) {
            let polygon = ConvexPolygon::new(vec![[0.0, 0.0], [3.0, -1.0], [4.0, 2.0], [1.0, 3.0]]).unwrap();
            let state = Vec5::new(x, y, theta, 0.5, 0.1);
            let row = |s: &Vec5| polygon_clearance(Pose::of(s), offset, &polygon, required);
            let (value, gradient, inverse_root) = row(&state);
            let centre = [x + offset * theta.cos(), y + offset * theta.sin()];
            let distance = polygon.distance(centre);
            let floor = (required * required + ROOT_SMOOTHING).sqrt();
            let expected = if distance > 0.0 { (distance * distance + ROOT_SMOOTHING).sqrt() - floor } else { distance + ROOT_SMOOTHING.sqrt() - floor };
            prop_assert!((value - expected).abs() <= 1e-12, "{value} against {expected}");
            let step = 1e-6;
            // Away from the features' borders, where the derivatives jump.
            let nearest = polygon.nearest(centre);
            for i in 0..3 {
                let (mut ahead, mut behind) = (state, state);
                ahead[i] += step;
                behind[i] -= step;
                if polygon.nearest([ahead[0] + offset * ahead[2].cos(), ahead[1] + offset * ahead[2].sin()]) != nearest
                    && !matches!(nearest, Nearest::Edge { .. } | Nearest::Inside { .. }) {
                    continue;
                }
                let numeric = (row(&ahead).0 - row(&behind).0) / (2.0 * step);
                prop_assert!((numeric - gradient[i]).abs() <= 1e-4 * (1.0 + numeric.abs()), "d/d{i}: {numeric} against {}", gradient[i]);
            }
            // One row's curvature through the stage's sum against the derivative of its gradient in theta.
            let problem = Problem { polygons: vec![polygon.clone()], polygon_distances: vec![required; 41], disc_offsets: vec![offset], ..problem((20.0, 0.0), &[], 2.5) };
            let g = [gradient[0], gradient[1], gradient[2], 1.0];
            let curvature = problem.row_curvature(5, &Pose::of(&state), &[1.0, 0.0, 0.0, 0.0, 0.0], &[g], &[inverse_root]);
            let (mut ahead, mut behind) = (state, state);
            ahead[2] += step;
            behind[2] -= step;
            let (a, b) = (row(&ahead).1, row(&behind).1);
            let same = |s: &Vec5| std::mem::discriminant(&polygon.nearest([s[0] + offset * s[2].cos(), s[1] + offset * s[2].sin()])) == std::mem::discriminant(&nearest);
            if same(&ahead) && same(&behind) && distance.abs() > 1e-2 {
                let numeric = (a[2] - b[2]) / (2.0 * step);
                let smoothing = ROOT_SMOOTHING / distance.abs().powi(3) * offset * offset;
                prop_assert!((numeric + curvature[(2, 2)]).abs() <= 1e-4 * (1.0 + numeric.abs()) + smoothing, "theta theta: {numeric} against {}", -curvature[(2, 2)]);
            }
        }
    }

    proptest! {
        /// With polygons, the stage curvature is the sum of every row's Hessian, the polygon rows'
        /// by central differences of their gradients (away from where their nearest feature
        /// changes, and far enough out that the smoothing's own curvature is negligible).
        #[test]
        fn row_curvature_sums_the_polygon_row_hessians(
            x in -6.0..8.0f64, y in -6.0..8.0f64, theta in -3.2..3.2f64,
            weights in proptest::collection::vec(0.0..10.0f64, 16),
        ) {
            let polygons = vec![
                ConvexPolygon::new(vec![[0.0, 0.0], [3.0, -1.0], [4.0, 2.0], [1.0, 3.0]]).unwrap(),
                ConvexPolygon::new(vec![[5.0, 5.0], [7.0, 5.0], [7.0, 6.0], [5.0, 6.0]]).unwrap(),
            ];
            let base = problem((20.0, 0.0), &[(2.0, -4.0)], 2.5);
            let problem = Problem {
                disc_offsets: vec![-0.7, 2.1],
                distances: [base.distances.clone(), base.distances.clone()].concat(),
                polygon_distances: vec![0.9; 2 * 41],
                polygons,
                ..base
            };
            let (k, state) = (5, Vec5::new(x, y, theta, 0.5, 0.1));
            let pose = Pose::of(&state);
            let count = problem.clearance_count(k);
            prop_assert_eq!(count, 2 + 4);
            let lambda: Vec<f64> = weights.iter().cycle().take(count + 4).copied().collect();
            let mut evaluated = Rows::with_capacity(count + 13, count + 4);
            problem.rows(k, &state, pose, Some(&Vec3::new(0.1, 0.0, 0.2)), &mut evaluated);
            let curvature = problem.row_curvature(k, &pose, &lambda, &evaluated.gradient[..count + 4], &evaluated.inverse_root[..count + 4]);
            let step = 1e-6;
            let gradient_of = |s: &Vec5| {
                let mut rows = Rows::with_capacity(count + 13, count + 4);
                problem.rows(k, s, Pose::of(s), Some(&Vec3::new(0.1, 0.0, 0.2)), &mut rows);
                rows.gradient
            };
            let mut expected = SMatrix::<f64, 3, 3>::zeros();
            for i in 0..3 {
                let (mut ahead, mut behind) = (state, state);
                ahead[i] += step;
                behind[i] -= step;
                let (a, b) = (gradient_of(&ahead), gradient_of(&behind));
                for (r, weight) in lambda.iter().enumerate().take(count + 4) {
                    for j in 0..3 {
                        expected[(j, i)] -= weight * (a[r][j] - b[r][j]) / (2.0 * step);
                    }
                }
            }
            let features: Vec<_> = (0..2).flat_map(|j| problem.polygons.iter().map(move |p| (j, p))).map(|(j, p)| {
                let offset = problem.disc_offsets[j];
                p.distance([x + offset * theta.cos(), y + offset * theta.sin()])
            }).collect();
            // Skip the states where a disc centre sits within half a metre of a polygon, where the
            // smoothing's own curvature (e / root^3, left out of the sum) is no longer negligible.
            prop_assume!(features.iter().all(|d| d.abs() > 0.5));
            prop_assert!((curvature - expected).amax() <= 1e-3 * (1.0 + expected.amax()), "{curvature} against {expected}");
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
}
