//! Stage 1: the swept-circle occupancy of an x-y-t grid and the paper's 3D A* over it
//! (Algorithm 1).
//!
//! The parts: `grid` (the grid, its occupancy and the search cone), `raster` (obstacles swept
//! into the occupancy), `static_layer` (walls and maps, rasterized once per grid), `heuristic` (the cost-to-go bounds), `search` (the 3D A*) and `visits`
//! (the search's per-node state, a map that becomes arrays).

pub mod grid;
mod heuristic;
pub mod raster;
pub mod search;
pub mod static_layer;
mod visits;

pub use grid::{Axis, Cone, Grid, Occupancy, DEFAULT_MAX_MEMORY_BYTES};
pub use raster::{rasterize, Ego, Mode, Obstacles};
pub use search::{search, MoveSet, Outcome, SearchParams, Status};
pub use static_layer::StaticLayer;
