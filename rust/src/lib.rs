//! fsto's core: Stage 1 ([`stage1`], the occupancy of an x-y-t grid and the 3D A* over it) and
//! Stage 2 ([`stage2`], the optimal control problem and its interior-point solver) of first
//! search, then optimize; [`geometry`], the convex polygons of static geometry both stages use;
//! [`motion`], the motion of held controls that the verifier checks Stage 2's nodes against.
//!
//! The modules here know nothing of Python; `bindings` (behind the `python` feature) wraps them.

pub mod error;
pub mod geometry;
pub mod motion;
pub mod stage1;
pub mod stage2;

#[cfg(feature = "python")]
mod bindings;

pub use error::{Error, Result};
pub use stage1::{
    rasterize, search, Axis, Cone, Ego, Grid, Mode, MoveSet, Obstacles, Occupancy, Outcome, SearchParams, StaticLayer, Status,
    DEFAULT_MAX_MEMORY_BYTES,
};

#[cfg(test)]
mod fuzz;
