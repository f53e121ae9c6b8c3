//! Stage 2: the optimal control problem of the paper (eqs. 1-6) solved by a primal-dual
//! interior-point method whose Newton steps come from a Riccati recursion over the elements.
//!
//! The problem is the one `fsto.ocp` builds for CasADi with distance collision rows: the kinematic
//! bicycle discretized by a [`Scheme`] (RK4 by default, the paper's explicit Euler as an option),
//! states `[x, y, theta, v, phi]`, controls `[a, omega]` plus, when elastic, one slack per stage
//! shared by its collision rows (and its map rows, where [`MapRows::slacked`]). The start fixes
//! `X_0`, `U_0` and so `X_1`; the decisions are `U_1 .. U_N-1` and `X_2 .. X_N`.
//!
//! Every row is an inequality `g(z) >= 0` with a slack `t > 0` and a multiplier; each Newton step
//! condenses the rows' barrier terms into their stage, takes the exact Hessian of the Lagrangian
//! (the dynamics' and the rows' curvature included) and solves the KKT system by a Riccati
//! recursion. Where a control block of the recursion is not positive definite, an inertia
//! correction damps the Hessian (as IPOPT's). A backtracking filter line search with second-order
//! corrections (Wachter and Biegler's) globalizes the steps.
//!
//! The parts, one concern each: `bicycle` (the model and its schemes) and `jet` (the dual numbers
//! its derivatives come from); `problem` (the rows and the cost); `layout` (where rows sit, the
//! iterate and its evaluation); `riccati` (the Newton step); `line_search` (filter and fraction to
//! the boundary); `convergence` (the KKT error and the barrier update); `start` (cold and warm
//! starts, and the duals kept for the latter);
//! [`Options`] (every tunable); `solver` (the iteration and its return flag, [`Status`]);
//! `screening` (the gaps by which a caller chooses the obstacle rows).

use nalgebra::{SMatrix, SVector};

pub mod bicycle;
mod convergence;
mod jet;
mod layout;
mod line_search;
mod options;
mod problem;
mod riccati;
pub mod screening;
mod solver;
mod start;

pub use bicycle::Scheme;
pub use options::Options;
pub use problem::{MapRows, Problem};
pub use solver::{solve, Solution, Status};
pub use start::{Duals, WarmStart};

pub const NX: usize = bicycle::NX;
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

use layout::Iterate;
