//! Second-order forward-mode dual numbers over four variables: a value with its gradient and its
//! Hessian, carried through arithmetic and the functions the element map uses. The Hessian is
//! symmetric and kept as its upper triangle, and nothing is optional, so that the arithmetic
//! compiles to straight-line code over fixed arrays.

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

use nalgebra::{SMatrix, SVector};

/// How many variables a [`Jet`] differentiates by.
pub const N: usize = 4;
const PAIRS: usize = N * (N + 1) / 2;

/// `(i, j)` with `i <= j` for each packed Hessian entry, row by row.
const PAIR: [(usize, usize); PAIRS] = {
    let mut pairs = [(0, 0); PAIRS];
    let (mut i, mut at) = (0, 0);
    while i < N {
        let mut j = i;
        while j < N {
            pairs[at] = (i, j);
            at += 1;
            j += 1;
        }
        i += 1;
    }
    pairs
};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet {
    pub value: f64,
    pub gradient: [f64; N],
    hessian: [f64; PAIRS],
}

impl Jet {
    pub fn constant(value: f64) -> Self {
        Jet { value, gradient: [0.0; N], hessian: [0.0; PAIRS] }
    }

    /// Variable `index`: its value, with unit derivative along itself.
    pub fn variable(value: f64, index: usize) -> Self {
        let mut jet = Jet::constant(value);
        jet.gradient[index] = 1.0;
        jet
    }

    pub fn gradient(&self) -> SVector<f64, N> {
        SVector::from(self.gradient)
    }

    pub fn hessian(&self) -> SMatrix<f64, N, N> {
        let mut full = SMatrix::zeros();
        for (&(i, j), &value) in PAIR.iter().zip(&self.hessian) {
            full[(i, j)] = value;
            full[(j, i)] = value;
        }
        full
    }

    /// `f(self)` from `f`, `f'` and `f''` at the value: the chain rule to second order.
    fn compose(&self, f: f64, first: f64, second: f64) -> Self {
        let g = &self.gradient;
        let mut out = Jet { value: f, gradient: g.map(|gi| first * gi), hessian: [0.0; PAIRS] };
        for (at, &(i, j)) in PAIR.iter().enumerate() {
            out.hessian[at] = first * self.hessian[at] + second * g[i] * g[j];
        }
        out
    }

    pub fn sin_cos(&self) -> (Self, Self) {
        let (sin, cos) = self.value.sin_cos();
        (self.compose(sin, cos, -sin), self.compose(cos, -sin, -cos))
    }

    pub fn tan(&self) -> Self {
        let tan = self.value.tan();
        let sec2 = 1.0 + tan * tan;
        self.compose(tan, sec2, 2.0 * tan * sec2)
    }

    pub fn scale(&self, factor: f64) -> Self {
        Jet { value: self.value * factor, gradient: self.gradient.map(|g| g * factor), hessian: self.hessian.map(|h| h * factor) }
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, other: Jet) -> Jet {
        let mut out = self;
        out += other;
        out
    }
}

impl AddAssign for Jet {
    fn add_assign(&mut self, other: Jet) {
        self.value += other.value;
        for (a, b) in self.gradient.iter_mut().zip(other.gradient) {
            *a += b;
        }
        for (a, b) in self.hessian.iter_mut().zip(other.hessian) {
            *a += b;
        }
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        self.scale(-1.0)
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, other: Jet) -> Jet {
        self + -other
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, other: Jet) -> Jet {
        let (a, b) = (&self, &other);
        let mut out = Jet { value: a.value * b.value, gradient: [0.0; N], hessian: [0.0; PAIRS] };
        for i in 0..N {
            out.gradient[i] = a.value * b.gradient[i] + b.value * a.gradient[i];
        }
        for (at, &(i, j)) in PAIR.iter().enumerate() {
            out.hessian[at] =
                a.value * b.hessian[at] + b.value * a.hessian[at] + a.gradient[i] * b.gradient[j] + a.gradient[j] * b.gradient[i];
        }
        out
    }
}

impl Mul<f64> for Jet {
    type Output = Jet;
    fn mul(self, factor: f64) -> Jet {
        self.scale(factor)
    }
}

impl Add<f64> for Jet {
    type Output = Jet;
    fn add(self, offset: f64) -> Jet {
        Jet { value: self.value + offset, ..self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `x0 * tan(x1) + sin(x2 * x3) - cos(x0 + x3)` and its derivatives, written out.
    fn reference(x: [f64; 4]) -> (f64, [f64; 4], [[f64; 4]; 4]) {
        let [a, b, c, d] = x;
        let (t, sec2) = (b.tan(), 1.0 / b.cos().powi(2));
        let (s, k) = ((c * d).sin(), (c * d).cos());
        let (sa, ka) = ((a + d).sin(), (a + d).cos());
        let value = a * t + s - ka;
        let gradient = [t + sa, a * sec2, d * k, c * k + sa];
        let mut h = [[0.0; 4]; 4];
        h[0][0] = ka;
        h[0][1] = sec2;
        h[0][3] = ka;
        h[1][1] = 2.0 * a * sec2 * t;
        h[2][2] = -d * d * s;
        h[2][3] = k - c * d * s;
        h[3][3] = -c * c * s + ka;
        for (i, j) in PAIR {
            h[j][i] = h[i][j];
        }
        (value, gradient, h)
    }

    proptest! {
        #[test]
        fn jets_carry_exact_first_and_second_derivatives(x in proptest::array::uniform4(-1.2..1.2f64)) {
            let v: [Jet; 4] = std::array::from_fn(|i| Jet::variable(x[i], i));
            let (s, _) = (v[2] * v[3]).sin_cos();
            let (_, k) = (v[0] + v[3]).sin_cos();
            let jet = v[0] * v[1].tan() + s - k;
            let (value, gradient, hessian) = reference(x);
            prop_assert!((jet.value - value).abs() <= 1e-12);
            let (g, h) = (jet.gradient(), jet.hessian());
            for i in 0..4 {
                prop_assert!((g[i] - gradient[i]).abs() <= 1e-10 * (1.0 + gradient[i].abs()), "d/d{i}");
                for j in 0..4 {
                    prop_assert!((h[(i, j)] - hessian[i][j]).abs() <= 1e-10 * (1.0 + hessian[i][j].abs()), "d2/d{i}d{j}: {} against {}", h[(i, j)], hessian[i][j]);
                }
            }
        }
    }
}
