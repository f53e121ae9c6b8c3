//! Stage 1 of fsto: swept-circle occupancy of an x-y-t grid and the 3D A* over it.
//!
//! The modules here know nothing of Python; `bindings` (behind the `python` feature) wraps them.

pub mod error;
pub mod grid;
mod heuristic;
pub mod bicycle;
pub mod interior_point;
mod jet;
pub mod raster;
pub mod search;
mod visits;

#[cfg(feature = "python")]
mod bindings;

pub use error::{Error, Result};
pub use grid::{Axis, Cone, Grid, Occupancy, DEFAULT_MAX_MEMORY_BYTES};
pub use raster::{rasterize, Ego, Mode, Obstacles};
pub use search::{search, MoveSet, Outcome, SearchParams, Status};

#[cfg(test)]
mod fuzz;
