//! The motion a plan describes: the kinematic bicycle of eq. (1a) integrated from a start state
//! with the controls `a` and `omega` held over each element. The verifier checks Stage 2's nodes
//! against it, and replays read the vehicle's states from it; it shares nothing with Stage 2's
//! discretization.
//!
//! `v` and `phi` move linearly within an element. Over each interval the heading turns by the
//! integral of the known rate `v tan(phi) / L`, and P moves by the integrals of `v cos(theta)` and
//! `v sin(theta)`, each by three-point Gauss-Legendre quadrature, with the heading at the
//! quadrature nodes from the quadratic through the turn rate there. Intervals never span a node,
//! where the controls change, and are at most [`integration_step`] long: there the error is about
//! 1e-10 m per interval for the paper's vehicle.

use crate::error::{Error, Result};

/// The longest interval, and the most the heading or the steering angle may turn over one.
pub const MAX_STEP: f64 = 0.25;
pub const MAX_TURN: f64 = 0.1;

/// The most intervals a motion or a set of sample times may take: beyond it the call is an error,
/// not an allocation that never ends.
pub const MAX_INTERVALS: f64 = 1e7;

/// Three-point Gauss-Legendre on [0, 1], exact for polynomials of degree 5.
const NODES: [f64; 3] = [0.112_701_665_379_258_3, 0.5, 0.887_298_334_620_741_7];
const WEIGHTS: [f64; 3] = [5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0];

/// `PARTIAL[i][k]`: the integral from 0 to node i of the quadratic through 1 at node k and 0 at
/// the other nodes (Lagrange's basis), so that `sum_k PARTIAL[i][k] f(node k)` integrates a
/// quadratic through those values from 0 to node i.
fn partial_integrals() -> [[f64; 3]; 3] {
    let mut rows = [[0.0; 3]; 3];
    for k in 0..3 {
        let (p, q) = match k {
            0 => (NODES[1], NODES[2]),
            1 => (NODES[0], NODES[2]),
            _ => (NODES[0], NODES[1]),
        };
        // (s - p)(s - q) / ((x_k - p)(x_k - q)) = (s^2 - (p + q) s + p q) / scale
        let scale = (NODES[k] - p) * (NODES[k] - q);
        for (i, row) in rows.iter_mut().enumerate() {
            let s = NODES[i];
            row[k] = (s * s * s / 3.0 - (p + q) * s * s / 2.0 + p * q * s) / scale;
        }
    }
    rows
}

/// A vehicle's motion model: its wheelbase and the quadrature's partial integrals.
#[derive(Clone, Copy, Debug)]
pub struct Motion {
    wheelbase: f64,
    partial: [[f64; 3]; 3],
}

/// Over one interval: the heading's turn and P's displacement along and across the heading at
/// the interval's start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Increment {
    pub turn: f64,
    pub along: f64,
    pub across: f64,
}

impl Motion {
    pub fn new(wheelbase: f64) -> Result<Self> {
        if !(wheelbase.is_finite() && wheelbase > 0.0) {
            return Err(Error::invalid("wheelbase", format!("must be finite and > 0, got {wheelbase}")));
        }
        Ok(Motion { wheelbase, partial: partial_integrals() })
    }

    /// Over an interval of `length` seconds that starts at speed `v` and steering angle `phi`
    /// with `a` and `omega` held.
    pub fn increment(&self, v: f64, phi: f64, a: f64, omega: f64, length: f64) -> Increment {
        let mut speed = [0.0; 3];
        let mut rate = [0.0; 3];
        for i in 0..3 {
            let s = length * NODES[i];
            speed[i] = v + a * s;
            rate[i] = speed[i] * (phi + omega * s).tan() / self.wheelbase;
        }
        let (mut turn, mut along, mut across) = (0.0, 0.0, 0.0);
        for i in 0..3 {
            let row = &self.partial[i];
            let heading = length * (rate[0] * row[0] + rate[1] * row[1] + rate[2] * row[2]);
            let (sin, cos) = heading.sin_cos();
            turn += WEIGHTS[i] * rate[i];
            along += WEIGHTS[i] * speed[i] * cos;
            across += WEIGHTS[i] * speed[i] * sin;
        }
        Increment { turn: length * turn, along: length * along, across: length * across }
    }

    /// The longest interval for a motion whose speeds and steering angles at the nodes are
    /// `v` and `phi` (linear in between) under the steering rates `omega`: at most [`MAX_STEP`],
    /// and short enough that neither the heading nor the steering angle turns by more than
    /// [`MAX_TURN`] over it.
    pub fn integration_step(&self, v: &[f64], phi: &[f64], omega: impl Iterator<Item = f64>) -> f64 {
        let rate = v.iter().zip(phi).map(|(v, phi)| (v * phi.tan()).abs()).fold(0.0, f64::max) / self.wheelbase;
        let steer = omega.map(f64::abs).fold(0.0, f64::max);
        MAX_STEP.min(MAX_TURN / rate.max(steer).max(1e-12))
    }

    /// The states `[x, y, theta, v, phi]` at `times` (increasing, from `t[0]` to the last node,
    /// every node among them) of the motion from `start` under `controls` (`[a, omega]` per
    /// element) held over the elements of the node times `t`. Intervals longer than
    /// [`Motion::integration_step`] are split at the step's samples of each element.
    pub fn replay(&self, t: &[f64], start: [f64; 5], controls: &[[f64; 2]], times: &[f64]) -> Result<Vec<[f64; 5]>> {
        check_elements(t, controls)?;
        check_times(t, times)?;
        if !start.iter().all(|value| value.is_finite()) {
            return Err(Error::invalid("start", "must be finite"));
        }
        let n = t.len() - 1;
        let (mut v, mut phi) = (vec![start[3]; n + 1], vec![start[4]; n + 1]);
        let (mut dv, mut dphi) = (0.0, 0.0);
        for k in 0..n {
            let h = t[k + 1] - t[k];
            dv += h * controls[k][0];
            dphi += h * controls[k][1];
            v[k + 1] = start[3] + dv;
            phi[k + 1] = start[4] + dphi;
        }
        let step = self.integration_step(&v, &phi, controls.iter().map(|c| c[1]));
        check_step(t, step)?;
        let refined = if times.windows(2).any(|w| w[1] - w[0] > step) { Some(sample_times(t, step, Some(times))?) } else { None };
        let grid = refined.as_deref().unwrap_or(times);
        let mut states = Vec::with_capacity(grid.len());
        let (mut x, mut y, mut theta, mut turned) = (start[0], start[1], start[2], 0.0);
        let (mut dx, mut dy) = (0.0, 0.0);
        let mut element = 0;
        for (i, &time) in grid.iter().enumerate() {
            while element + 1 < n && t[element + 1] <= time {
                element += 1;
            }
            let offset = time - t[element];
            let [a, omega] = controls[element];
            states.push([x, y, theta, v[element] + a * offset, phi[element] + omega * offset]);
            if let Some(&next) = grid.get(i + 1) {
                let step = self.increment(v[element] + a * offset, phi[element] + omega * offset, a, omega, next - time);
                let (sin, cos) = theta.sin_cos();
                // Sums from the start, as the heading's: each sample's pose is the start's plus them.
                turned += step.turn;
                dx += cos * step.along - sin * step.across;
                dy += sin * step.along + cos * step.across;
                theta = start[2] + turned;
                x = start[0] + dx;
                y = start[1] + dy;
            }
        }
        // The last sample is the end of the last element.
        let last = states.len() - 1;
        let h = t[n] - t[n - 1];
        states[last][3] = v[n - 1] + controls[n - 1][0] * h;
        states[last][4] = phi[n - 1] + controls[n - 1][1] * h;
        Ok(match refined {
            None => states,
            Some(grid) => {
                let mut at = 0;
                times
                    .iter()
                    .map(|&time| {
                        while grid[at] < time {
                            at += 1;
                        }
                        states[at]
                    })
                    .collect()
            }
        })
    }

    /// Where each element's motion from its own node in `states` (`[x, y, theta, v, phi]` at the
    /// node times `t`) under its controls ends.
    pub fn element_ends(&self, t: &[f64], states: &[[f64; 5]], controls: &[[f64; 2]]) -> Result<Vec<[f64; 5]>> {
        check_elements(t, controls)?;
        if states.len() != t.len() || !states.iter().flatten().all(|value| value.is_finite()) {
            return Err(Error::invalid(
                "states",
                format!("must hold one finite state per node time, {} of them, got {}", t.len(), states.len()),
            ));
        }
        let v: Vec<f64> = states.iter().map(|s| s[3]).collect();
        let phi: Vec<f64> = states.iter().map(|s| s[4]).collect();
        let step = self.integration_step(&v, &phi, controls.iter().map(|c| c[1]));
        check_step(t, step)?;
        Ok((0..controls.len())
            .map(|k| {
                let [x, y, theta, v, phi] = states[k];
                let [a, omega] = controls[k];
                let h = t[k + 1] - t[k];
                let pieces = pieces(h, step);
                let (mut px, mut py, mut heading) = (x, y, theta);
                let mut offset = 0.0;
                for j in 0..pieces {
                    let next = if j + 1 == pieces { h } else { (j + 1) as f64 / pieces as f64 * h };
                    let step = self.increment(v + a * offset, phi + omega * offset, a, omega, next - offset);
                    let (sin, cos) = heading.sin_cos();
                    px += cos * step.along - sin * step.across;
                    py += sin * step.along + cos * step.across;
                    heading += step.turn;
                    offset = next;
                }
                [px, py, heading, v + h * a, phi + h * omega]
            })
            .collect())
    }
}

/// How many equal intervals at most `step` long an element `length` long takes.
fn pieces(length: f64, step: f64) -> usize {
    ((length / step - 1e-9).ceil() as usize).max(1)
}

/// Sample times at most `step` apart within every element of the node times `t`, the nodes and
/// every one of `extra` strictly within the horizon included, increasing.
pub fn sample_times(t: &[f64], step: f64, extra: Option<&[f64]>) -> Result<Vec<f64>> {
    check_nodes(t)?;
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::invalid("step", format!("must be finite and > 0, got {step}")));
    }
    let total: f64 = t.windows(2).map(|w| ((w[1] - w[0]) / step).ceil().max(1.0)).sum();
    if total > MAX_INTERVALS {
        return Err(Error::invalid(
            "step",
            format!("{step} s would take {total:e} samples, more than {MAX_INTERVALS:e}: use a longer step"),
        ));
    }
    let mut times = Vec::with_capacity(total as usize + 1);
    for k in 0..t.len() - 1 {
        let count = pieces(t[k + 1] - t[k], step);
        times.extend((0..count).map(|j| t[k] + j as f64 / count as f64 * (t[k + 1] - t[k])));
    }
    times.push(t[t.len() - 1]);
    let Some(extra) = extra else { return Ok(times) };
    if extra.iter().any(|time| time.is_nan()) {
        return Err(Error::invalid("extra", "must not hold NaN"));
    }
    let (first, last) = (t[0], t[t.len() - 1]);
    let mut inside: Vec<f64> = extra.iter().copied().filter(|&time| time > first && time < last).collect();
    inside.sort_by(f64::total_cmp);
    let mut merged = Vec::with_capacity(times.len() + inside.len());
    let (mut i, mut j) = (0, 0);
    while i < times.len() || j < inside.len() {
        let next = if j == inside.len() || (i < times.len() && times[i] <= inside[j]) {
            i += 1;
            times[i - 1]
        } else {
            j += 1;
            inside[j - 1]
        };
        if merged.last() != Some(&next) {
            merged.push(next);
        }
    }
    Ok(merged)
}

/// A motion that turns so fast that its integration would take more than [`MAX_INTERVALS`].
fn check_step(t: &[f64], step: f64) -> Result<()> {
    let total = (t[t.len() - 1] - t[0]) / step;
    if total.is_nan() || total > MAX_INTERVALS {
        return Err(Error::invalid(
            "controls",
            format!("the motion turns so fast (intervals of {step:e} s) that integrating it would take {total:e} of them"),
        ));
    }
    Ok(())
}

fn check_nodes(t: &[f64]) -> Result<()> {
    if t.len() < 2 || !t.iter().all(|time| time.is_finite()) || t.windows(2).any(|w| w[1] <= w[0]) {
        return Err(Error::invalid("t", "node times must be at least two, finite and increasing"));
    }
    Ok(())
}

fn check_elements(t: &[f64], controls: &[[f64; 2]]) -> Result<()> {
    check_nodes(t)?;
    if controls.len() != t.len() - 1 || !controls.iter().flatten().all(|value| value.is_finite()) {
        return Err(Error::invalid(
            "controls",
            format!("must hold one finite control per element, {} of them, got {}", t.len() - 1, controls.len()),
        ));
    }
    Ok(())
}

/// `times` increasing from the first node to the last, every node among them.
fn check_times(t: &[f64], times: &[f64]) -> Result<()> {
    let wrong = || Error::invalid("times", "must increase from the first node time to the last, every node time among them");
    if times.first() != t.first()
        || times.last() != t.last()
        || times.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(wrong());
    }
    let mut at = 0;
    for &node in t {
        while at < times.len() && times[at] < node {
            at += 1;
        }
        if times.get(at) != Some(&node) {
            return Err(wrong());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const L: f64 = 1.414;

    /// Textbook RK4 of the five states in steps of `d` at most, over `length` seconds.
    fn textbook(state: [f64; 5], a: f64, omega: f64, length: f64, d: f64) -> [f64; 5] {
        let rate = |z: [f64; 5]| [z[3] * z[2].cos(), z[3] * z[2].sin(), z[3] * z[4].tan() / L, a, omega];
        let count = (length / d).ceil() as usize;
        let d = length / count as f64;
        let add = |z: [f64; 5], k: [f64; 5], s: f64| std::array::from_fn(|i| z[i] + s * k[i]);
        (0..count).fold(state, |z, _| {
            let k1 = rate(z);
            let k2 = rate(add(z, k1, d / 2.0));
            let k3 = rate(add(z, k2, d / 2.0));
            let k4 = rate(add(z, k3, d));
            std::array::from_fn(|i| z[i] + d / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
        })
    }

    #[test]
    fn the_partial_integrals_integrate_quadratics() {
        let partial = partial_integrals();
        // 1, s and s^2 at the nodes, integrated from 0 to each node.
        for (power, integral) in [(0, 1.0), (1, 0.5), (2, 1.0 / 3.0)] {
            for i in 0..3 {
                let sum: f64 = (0..3).map(|k| partial[i][k] * NODES[k].powi(power)).sum();
                let exact = NODES[i].powi(power + 1) * integral;
                assert!((sum - exact).abs() < 1e-15, "power {power} node {i}: {sum} against {exact}");
            }
        }
        assert!((NODES[0] - (0.5 - 15f64.sqrt() / 10.0)).abs() < 1e-16 && (NODES[2] - (0.5 + 15f64.sqrt() / 10.0)).abs() < 1e-16);
    }

    /// An element of the paper's vehicle within its bounds: |v| <= 1, |phi| <= 0.35 throughout.
    fn element() -> impl Strategy<Value = ([f64; 5], f64, f64, f64)> {
        (-3.2..3.2f64, -1.0..1.0f64, -0.35..0.35f64, -1.0..1.0f64, -0.3..0.3f64, 0.01..2.0f64).prop_map(|(theta, v, phi, a, omega, h)| {
            let a = a.clamp((-1.0 - v) / h, (1.0 - v) / h);
            let omega = omega.clamp((-0.35 - phi) / h, (0.35 - phi) / h);
            ([1.0, -2.0, theta, v, phi], a, omega, h)
        })
    }

    proptest! {
        /// Each element ends where textbook RK4 in steps of 0.1 ms takes it.
        #[test]
        fn an_element_ends_where_the_bicycle_does((state, a, omega, h) in element()) {
            let motion = Motion::new(L).unwrap();
            let ends = motion.element_ends(&[0.0, h], &[state, [0.0; 5]], &[[a, omega]]).unwrap();
            let exact = textbook(state, a, omega, h, 1e-4);
            for i in 0..5 {
                prop_assert!((ends[0][i] - exact[i]).abs() < 1e-9, "state {i}: {} against {}", ends[0][i], exact[i]);
            }
        }

        /// The replay from the start passes through the element ends, and samples between nodes
        /// lie on the same motion.
        #[test]
        fn a_replay_is_the_elements_end_to_end(
            elements in proptest::collection::vec(element(), 1..6), between in 0.05..0.95f64,
        ) {
            let motion = Motion::new(L).unwrap();
            let mut t = vec![0.0];
            for (.., h) in &elements {
                t.push(t.last().unwrap() + h);
            }
            let controls: Vec<[f64; 2]> = elements.iter().map(|&(_, a, omega, _)| [a, omega]).collect();
            let start = elements[0].0;
            let mut times = vec![t[0]];
            for k in 0..elements.len() {
                times.extend([t[k] + between * (t[k + 1] - t[k]), t[k + 1]]);
            }
            let states = motion.replay(&t, start, &controls, &times).unwrap();
            prop_assert_eq!(states.len(), times.len());
            let mut state = start;
            for k in 0..elements.len() {
                let (a, omega) = (controls[k][0], controls[k][1]);
                let h = t[k + 1] - t[k];
                let middle = textbook(state, a, omega, between * h, 1e-4);
                state = textbook(state, a, omega, h, 1e-4);
                for i in 0..5 {
                    prop_assert!((states[2 * k + 1][i] - middle[i]).abs() < 1e-8, "element {k} middle {i}");
                    prop_assert!((states[2 * k + 2][i] - state[i]).abs() < 1e-8, "element {k} end {i}");
                }
            }
        }

        #[test]
        fn sample_times_keep_the_nodes_and_the_extras_within_the_horizon(
            steps in proptest::collection::vec(0.01..3.0f64, 1..12), step in 0.005..4.0f64,
        ) {
            let mut t = vec![0.0];
            for h in &steps {
                t.push(t.last().unwrap() + h);
            }
            let end = *t.last().unwrap();
            let extra = [end / 3.0, end * 2.0, -1.0, end / 3.0, t[1]];
            let times = sample_times(&t, step, Some(&extra)).unwrap();
            prop_assert!(times.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= step * (1.0 + 1e-9)));
            prop_assert!(t.iter().all(|node| times.contains(node)));
            prop_assert!(times.contains(&(end / 3.0)) && !times.contains(&(end * 2.0)) && !times.contains(&-1.0));
        }
    }

    #[test]
    fn malformed_input_is_an_error() {
        let motion = Motion::new(L).unwrap();
        let t = [0.0, 1.0, 2.0];
        let controls = [[0.1, 0.0]; 2];
        assert!(Motion::new(0.0).is_err());
        assert!(motion.replay(&t, [0.0; 5], &controls[..1], &t).is_err());
        assert!(motion.replay(&[0.0, 1.0, 1.0], [0.0; 5], &controls, &t).is_err());
        // Times that skip a node, leave the horizon or go back.
        for times in [&[0.0, 2.0][..], &[0.0, 1.0, 2.5], &[0.0, 1.0, 0.5, 2.0], &[-1.0, 0.0, 1.0, 2.0]] {
            assert!(motion.replay(&t, [0.0; 5], &controls, times).is_err(), "{times:?}");
        }
        assert!(motion.element_ends(&t, &[[0.0; 5]; 2], &controls).is_err());
        assert!(sample_times(&t, 0.0, None).is_err() && sample_times(&t, 0.1, Some(&[f64::NAN])).is_err());
        // Steps that would never end: a tiny sample step, a speed that turns the heading in no time.
        assert!(sample_times(&t, 1e-300, None).is_err());
        assert!(motion.replay(&t, [0.0, 0.0, 0.0, 1e300, 0.3], &controls, &t).is_err());
        assert!(motion.element_ends(&t, &[[0.0, 0.0, 0.0, 1e300, 0.3]; 3], &controls).is_err());
    }
}
