//! The kinematic bicycle of Stage 2 (the paper's eq. 1a), discretized over elements with the
//! controls held.
//!
//! With `a` and `omega` held over an element of length `h`, `v` and `phi` move linearly, and the
//! heading turns by `Theta = int v tan(phi) / L` whatever it was at the element's start. P moves
//! by `(C, S)` in the frame of that first heading, `C = int v cos(Theta)` and
//! `S = int v sin(Theta)`: all three depend on `q = (v, phi, a, omega)` only. So every scheme's
//! element map is
//!
//! ```text
//! x+ = x + cos(theta) C - sin(theta) S      theta+ = theta + Theta    v+ = v + h a
//! y+ = y + sin(theta) C + cos(theta) S      phi+ = phi + h omega
//! ```
//!
//! and a scheme is how it approximates `(Theta, C, S)`: the paper's explicit Euler
//! (`Theta = h v tan(phi) / L`, `C = h v`, `S = 0`), or classical RK4 with substeps, which is RK4
//! on the five states written in that frame. Second-order forward-mode dual numbers ([`Jet`]) give
//! the derivatives of `(Theta, C, S)` over `q`; the rotation's are written out.

use std::ops::{Add, AddAssign, Mul};

use nalgebra::{SMatrix, SVector};

use crate::error::{Error, Result};
use crate::stage2::jet::Jet;

pub const NX: usize = 5;

pub type State = SVector<f64, NX>;
/// The element map's Jacobian over the state, and over the controls `a`, `omega`.
pub type StateJacobian = SMatrix<f64, NX, NX>;
pub type ControlJacobian = SMatrix<f64, NX, 2>;
/// A Hessian over `(theta, v, phi, a, omega)`, the variables the element map is nonlinear in.
pub type Curvature = SMatrix<f64, 5, 5>;

/// How an element's motion is integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    /// The paper's first-order explicit Runge-Kutta step: the rates at the element's start held
    /// over it. Its nodes are not a motion the vehicle makes (P misses the next node by up to
    /// `a h^2 / 2`).
    Euler,
    /// Classical fourth-order Runge-Kutta with this many equal substeps per element.
    Rk4 { substeps: usize },
}

impl Scheme {
    pub fn validate(self) -> Result<Self> {
        match self {
            Scheme::Rk4 { substeps: 0 } => Err(Error::invalid("substeps", "must be >= 1")),
            scheme => Ok(scheme),
        }
    }
}

/// The vehicle geometry and element length a scheme needs.
#[derive(Clone, Copy, Debug)]
pub struct Discretization {
    pub scheme: Scheme,
    pub step: f64,
    pub wheelbase: f64,
}

/// What the element map's increments are computed with: plain numbers, or [`Jet`]s for derivatives.
trait Number: Copy + Add<Output = Self> + Add<f64, Output = Self> + AddAssign + Mul<Output = Self> + Mul<f64, Output = Self> {
    fn zero() -> Self;
    fn sin_cos(self) -> (Self, Self);
    fn tan(self) -> Self;
}

impl Number for f64 {
    fn zero() -> Self {
        0.0
    }
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    fn tan(self) -> Self {
        f64::tan(self)
    }
}

impl Number for Jet {
    fn zero() -> Self {
        Jet::constant(0.0)
    }
    fn sin_cos(self) -> (Self, Self) {
        Jet::sin_cos(&self)
    }
    fn tan(self) -> Self {
        Jet::tan(&self)
    }
}

/// `(Theta, C, S)` with their gradients and Hessians over `q = (v, phi, a, omega)`.
#[derive(Clone, Copy, Debug)]
pub struct Increments {
    pub value: [f64; 3],
    pub gradient: [SVector<f64, 4>; 3],
    pub hessian: [SMatrix<f64, 4, 4>; 3],
}

/// The element map's derivatives at one state and control: what a Newton step needs of the dynamics.
#[derive(Clone, Copy, Debug)]
pub struct Linearized {
    pub state: StateJacobian,
    pub control: ControlJacobian,
    cos: f64,
    sin: f64,
    increments: Increments,
}

impl Discretization {
    /// `(Theta, C, S)` over one element from `q = (v, phi, a, omega)`, for plain numbers or dual numbers.
    fn increments<D: Number>(&self, q: [D; 4]) -> [D; 3] {
        let [v, phi, a, omega] = q;
        let l = self.wheelbase;
        match self.scheme {
            Scheme::Euler => [v * phi.tan() * (self.step / l), v * self.step, D::zero()],
            Scheme::Rk4 { substeps } => {
                let d = self.step / substeps as f64;
                let speed = |s: f64| v + a * s;
                let turn_rate = |s: f64| speed(s) * (phi + omega * s).tan() * (1.0 / l);
                let (mut theta, mut c, mut s_) = (D::zero(), D::zero(), D::zero());
                let mut rate_start = turn_rate(0.0);
                for j in 0..substeps {
                    let begin = j as f64 * d;
                    let (speed_start, speed_mid, speed_end) = (speed(begin), speed(begin + d / 2.0), speed(begin + d));
                    let rate_mid = turn_rate(begin + d / 2.0);
                    let rate_end = turn_rate(begin + d);
                    // The element's frame starts at its first heading: there theta is 0.
                    let (sin0, cos0) = if j == 0 { (D::zero(), D::zero() + 1.0) } else { theta.sin_cos() };
                    let (sin2, cos2) = (theta + rate_start * (d / 2.0)).sin_cos();
                    let (sin3, cos3) = (theta + rate_mid * (d / 2.0)).sin_cos();
                    let (sin4, cos4) = (theta + rate_mid * d).sin_cos();
                    c += (speed_start * cos0 + speed_mid * (cos2 + cos3) * 2.0 + speed_end * cos4) * (d / 6.0);
                    s_ += (speed_start * sin0 + speed_mid * (sin2 + sin3) * 2.0 + speed_end * sin4) * (d / 6.0);
                    theta += (rate_start + rate_mid * 4.0 + rate_end) * (d / 6.0);
                    rate_start = rate_end;
                }
                [theta, c, s_]
            }
        }
    }

    /// The state after one element from `x` under the controls `a`, `omega`.
    pub fn advance(&self, x: &State, a: f64, omega: f64) -> State {
        self.advance_heading(x, x[2].sin_cos(), a, omega)
    }

    /// [`Discretization::advance`] with the heading's `(sin, cos)` already known.
    pub fn advance_heading(&self, x: &State, (sin, cos): (f64, f64), a: f64, omega: f64) -> State {
        let [theta, c, s] = self.increments([x[3], x[4], a, omega]);
        State::new(x[0] + cos * c - sin * s, x[1] + sin * c + cos * s, x[2] + theta, x[3] + self.step * a, x[4] + self.step * omega)
    }

    /// `(Theta, C, S)` and their first and second derivatives over `(v, phi, a, omega)`.
    pub fn increments_with_derivatives(&self, x: &State, a: f64, omega: f64) -> Increments {
        let q = [x[3], x[4], a, omega];
        let out = self.increments(std::array::from_fn(|i| Jet::variable(q[i], i)));
        Increments { value: out.map(|d| d.value), gradient: out.map(|d| d.gradient()), hessian: out.map(|d| d.hessian()) }
    }

    /// The Jacobians of [`Discretization::advance`] at `x`, `a`, `omega`.
    pub fn linearize(&self, x: &State, a: f64, omega: f64) -> Linearized {
        let increments = self.increments_with_derivatives(x, a, omega);
        let (sin, cos) = x[2].sin_cos();
        let [_, c, s] = increments.value;
        let [d_theta, d_c, d_s] = increments.gradient;
        let mut state = StateJacobian::identity();
        let mut control = ControlJacobian::zeros();
        state[(0, 2)] = -sin * c - cos * s;
        state[(1, 2)] = cos * c - sin * s;
        // q = (v, phi, a, omega): v and phi are state columns 3 and 4, a and omega the controls.
        for i in 0..4 {
            let change = [cos * d_c[i] - sin * d_s[i], sin * d_c[i] + cos * d_s[i], d_theta[i]];
            for (row, value) in change.into_iter().enumerate() {
                if i < 2 {
                    state[(row, 3 + i)] += value;
                } else {
                    control[(row, i - 2)] += value;
                }
            }
        }
        control[(3, 0)] = self.step;
        control[(4, 1)] = self.step;
        Linearized { state, control, cos, sin, increments }
    }
}

impl Linearized {
    /// The Hessian of `nu' f(x, u)` over `(theta, v, phi, a, omega)`; x and y enter linearly.
    pub fn curvature(&self, nu: &State) -> Curvature {
        let (cos, sin) = (self.cos, self.sin);
        // nu' f = nu_x x + nu_y y + nu_theta theta + alpha C + beta S + nu_theta Theta + (linear in v, phi),
        // with alpha and beta the weights of C and S after the rotation by theta.
        let alpha = nu[0] * cos + nu[1] * sin;
        let beta = -nu[0] * sin + nu[1] * cos;
        let Increments { value: [_, c, s], gradient: [_, d_c, d_s], hessian: [h_theta, h_c, h_s], .. } = self.increments;
        let mut m = Curvature::zeros();
        m[(0, 0)] = -alpha * c - beta * s;
        let mixed = d_c * beta - d_s * alpha;
        let inner = h_c * alpha + h_s * beta + h_theta * nu[2];
        for i in 0..4 {
            m[(0, i + 1)] = mixed[i];
            m[(i + 1, 0)] = mixed[i];
            for j in 0..4 {
                m[(i + 1, j + 1)] = inner[(i, j)];
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const L: f64 = 1.414;

    fn rk4(substeps: usize, step: f64) -> Discretization {
        Discretization { scheme: Scheme::Rk4 { substeps }, step, wheelbase: L }
    }

    /// RK4 on the five states in the world frame, written out as the textbook has it.
    fn textbook_rk4(x: State, a: f64, omega: f64, step: f64, substeps: usize) -> State {
        let rate = |z: State| State::new(z[3] * z[2].cos(), z[3] * z[2].sin(), z[3] * z[4].tan() / L, a, omega);
        let d = step / substeps as f64;
        (0..substeps).fold(x, |z, _| {
            let k1 = rate(z);
            let k2 = rate(z + k1 * (d / 2.0));
            let k3 = rate(z + k2 * (d / 2.0));
            let k4 = rate(z + k3 * d);
            z + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (d / 6.0)
        })
    }

    fn state() -> impl Strategy<Value = (State, f64, f64)> {
        (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64, -1.0..1.0f64, -0.3..0.3f64, -1.0..1.0f64, -0.3..0.3f64)
            .prop_map(|(x, y, theta, v, phi, a, omega)| (State::new(x, y, theta, v, phi), a, omega))
    }

    proptest! {
        /// The frame-rotated RK4 is the textbook RK4 of the five states.
        #[test]
        fn rk4_in_the_element_frame_is_textbook_rk4((x, a, omega) in state(), substeps in 1usize..5, step in 0.05..2.0f64) {
            let ours = rk4(substeps, step).advance(&x, a, omega);
            let textbook = textbook_rk4(x, a, omega, step, substeps);
            prop_assert!((ours - textbook).amax() <= 1e-12, "{ours} against {textbook}");
        }

        /// The Jacobians and the curvature are the derivatives of the map, by central differences.
        #[test]
        fn derivatives_match_finite_differences(
            (x, a, omega) in state(), nu in proptest::collection::vec(-3.0..3.0f64, 5), euler in proptest::bool::ANY,
        ) {
            let model = if euler { Discretization { scheme: Scheme::Euler, step: 0.5, wheelbase: L } } else { rk4(2, 0.5) };
            let nu = State::from_column_slice(&nu);
            let linear = model.linearize(&x, a, omega);
            // z = (x, y, theta, v, phi, a, omega)
            let at = |z: &SVector<f64, 7>| model.advance(&State::new(z[0], z[1], z[2], z[3], z[4]), z[5], z[6]);
            let z0 = SVector::<f64, 7>::from_iterator(x.iter().copied().chain([a, omega]));
            let step = 1e-5;
            let gradient = |z: &SVector<f64, 7>| -> SVector<f64, 7> {
                SVector::<f64, 7>::from_fn(|i, _| {
                    let (mut ahead, mut behind) = (*z, *z);
                    ahead[i] += step;
                    behind[i] -= step;
                    (nu.dot(&at(&ahead)) - nu.dot(&at(&behind))) / (2.0 * step)
                })
            };
            for i in 0..7 {
                let (mut ahead, mut behind) = (z0, z0);
                ahead[i] += step;
                behind[i] -= step;
                let column = (at(&ahead) - at(&behind)) / (2.0 * step);
                let analytic = if i < 5 { linear.state.column(i).into_owned() } else { linear.control.column(i - 5).into_owned() };
                prop_assert!((column - analytic).amax() <= 1e-7, "column {i}: {column} against {analytic}");
                let second = (gradient(&ahead) - gradient(&behind)) / (2.0 * step);
                let curvature = linear.curvature(&nu);
                for j in 0..7 {
                    let exact = if i >= 2 && j >= 2 { curvature[(i - 2, j - 2)] } else { 0.0 };
                    prop_assert!((second[j] - exact).abs() <= 1e-4 * (1.0 + exact.abs()), "d2/d{i}d{j}: {} against {exact}", second[j]);
                }
            }
        }
    }

    #[test]
    fn euler_is_the_papers_step() {
        let x = State::new(1.0, 2.0, 0.3, 0.8, 0.2);
        let model = Discretization { scheme: Scheme::Euler, step: 0.5, wheelbase: L };
        let expected = State::new(
            1.0 + 0.5 * 0.8 * 0.3f64.cos(),
            2.0 + 0.5 * 0.8 * 0.3f64.sin(),
            0.3 + 0.5 * 0.8 * 0.2f64.tan() / L,
            0.8 + 0.5 * 0.4,
            0.2 + 0.5 * -0.1,
        );
        assert!((model.advance(&x, 0.4, -0.1) - expected).amax() <= 1e-15);
    }

    #[test]
    fn two_substeps_of_rk4_stay_within_a_micrometre_of_the_exact_motion_over_half_a_second() {
        // The paper's vehicle at its bounds: the exact motion is RK4 with 2000 substeps.
        let mut worst: f64 = 0.0;
        for (v, a) in [(-1.0, 1.0), (0.0, 1.0), (0.5, -1.0), (1.0, -1.0)] {
            for (phi, omega) in [(-0.35, 0.3), (0.0, 0.3), (0.2, -0.3), (0.35, -0.3)] {
                let x = State::new(0.0, 0.0, 0.4, v, phi);
                let exact = rk4(2000, 0.5).advance(&x, a, omega);
                worst = worst.max((rk4(2, 0.5).advance(&x, a, omega) - exact).fixed_rows::<3>(0).amax());
            }
        }
        assert!(worst < 1e-5, "RK4 with 2 substeps is {worst} from the exact motion");
    }
}
