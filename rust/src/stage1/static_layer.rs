//! Static geometry rasterized once into one x-y layer, which every time layer of an occupancy then
//! takes in (`Occupancy::add_static`): a scene's walls and maps cost one rasterization per grid
//! and ego, not one per plan or per layer.
//!
//! A node is occupied when the ego circle, centred within `offset` of it and, in swept mode,
//! moving up to half a move's `reach` within the node's time window, can touch a polygon: when
//! the node lies within `radius + offset (+ reach / 2)` of it.

use crate::error::{finite, Error, Result};
use crate::geometry::ConvexPolygon;
use crate::stage1::grid::{Axis, Grid};
use crate::stage1::raster::{Ego, Mode};

/// Slack, in node spacings, by which a boundary node counts as covered, as in `raster`.
const SLACK: f64 = 1e-9;

/// One bit per x-y node, rows on word boundaries as in an [`crate::stage1::Occupancy`] layer.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticLayer {
    x: Axis,
    y: Axis,
    /// How far from a polygon a node is occupied.
    growth: f64,
    words_per_row: usize,
    bits: Vec<u64>,
}

impl StaticLayer {
    /// Rasterizes `polygons` for the x-y nodes of `grid`, grown for `ego` and, in swept mode,
    /// half of `reach`.
    pub fn new(grid: &Grid, polygons: &[ConvexPolygon], ego: Ego, reach: f64, mode: Mode) -> Result<StaticLayer> {
        if finite("reach", reach)? < 0.0 {
            return Err(Error::invalid("reach", format!("must be >= 0, got {reach}")));
        }
        let growth = Self::growth_for(ego, reach, mode);
        let (x, y) = (grid.x, grid.y);
        let words_per_row = x.count.div_ceil(64);
        let mut bits = vec![0u64; words_per_row * y.count];
        for polygon in polygons {
            let (low, high) =
                polygon.vertices().iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v[1]), hi.max(v[1])));
            let Some((first_row, last_row)) = nodes_within(y, low - growth, high + growth) else { continue };
            for j in first_row..=last_row {
                let Some((lo, hi)) = polygon.grown_span(y.coord(j), growth) else { continue };
                let Some((first, last)) = nodes_within(x, lo, hi) else { continue };
                let row = j * words_per_row;
                for word in first / 64..=last / 64 {
                    let from = if word == first / 64 { first % 64 } else { 0 };
                    let to = if word == last / 64 { last % 64 } else { 63 };
                    bits[row + word] |= (u64::MAX >> (63 - to)) & (u64::MAX << from);
                }
            }
        }
        Ok(StaticLayer { x, y, growth, words_per_row, bits })
    }

    /// How far from a polygon the nodes are occupied for this ego, reach and mode.
    pub fn growth_for(ego: Ego, reach: f64, mode: Mode) -> f64 {
        ego.radius + ego.offset + if mode == Mode::Swept { 0.5 * reach } else { 0.0 }
    }

    pub fn growth(&self) -> f64 {
        self.growth
    }

    /// Whether the layer was rasterized for the x-y nodes of `grid`.
    pub fn fits(&self, grid: &Grid) -> bool {
        self.x == grid.x && self.y == grid.y
    }

    /// The words of the layer, row after row: what every time layer ORs in.
    pub fn words(&self) -> &[u64] {
        &self.bits
    }

    pub fn is_occupied(&self, i: usize, j: usize) -> bool {
        self.bits[j * self.words_per_row + i / 64] >> (i % 64) & 1 == 1
    }

    pub fn count_occupied(&self) -> u64 {
        self.bits.iter().map(|w| u64::from(w.count_ones())).sum()
    }
}

/// The first and last node of `axis` within `[low, high]` (widened by the slack), or `None`.
fn nodes_within(axis: Axis, low: f64, high: f64) -> Option<(usize, usize)> {
    let a = ((low - axis.min) / axis.step - SLACK).ceil().max(0.0);
    let b = ((high - axis.min) / axis.step + SLACK).floor().min((axis.count - 1) as f64);
    (a <= b).then_some((a as usize, b as usize))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage1::grid::{Occupancy, DEFAULT_MAX_MEMORY_BYTES};
    use proptest::prelude::*;

    fn grid() -> Grid {
        Grid::new(0.0, 70.0, -3.0, 20.0, 4.0, 0.5, 0.5, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap()
    }

    proptest! {
        /// A node is occupied exactly when it lies within the growth of some polygon.
        #[test]
        fn nodes_are_occupied_within_the_growth(
            boxes in proptest::collection::vec((0.0..70.0f64, -3.0..20.0f64, 0.1..9.0f64, 0.1..4.0f64), 0..6),
            radius in 0.0..3.0f64, reach in 0.0..2.0f64,
        ) {
            let grid = grid();
            let polygons: Vec<ConvexPolygon> = boxes.iter()
                .map(|&(x, y, w, h)| ConvexPolygon::new(vec![[x, y], [x + w, y], [x + w, y + h], [x, y + h]]).unwrap())
                .collect();
            let ego = Ego::new(radius, 0.0).unwrap();
            let layer = StaticLayer::new(&grid, &polygons, ego, reach, Mode::Swept).unwrap();
            for j in 0..grid.y.count {
                for i in 0..grid.x.count {
                    let p = [grid.x.coord(i), grid.y.coord(j)];
                    let distance = polygons.iter().map(|q| q.distance(p)).fold(f64::INFINITY, f64::min);
                    let growth = radius + reach / 2.0;
                    let occupied = layer.is_occupied(i, j);
                    prop_assert!(occupied || distance > growth - 1e-9, "node {i} {j} free at distance {distance}");
                    prop_assert!(!occupied || distance <= growth + 1e-9, "node {i} {j} occupied at distance {distance}");
                }
            }
            let mut occupancy = Occupancy::empty(grid, Some(reach));
            occupancy.add_static(&layer).unwrap();
            prop_assert_eq!(occupancy.count_occupied(), layer.count_occupied() * grid.t.count as u64);
        }
    }

    #[test]
    fn a_layer_for_another_grid_is_refused() {
        let layer = StaticLayer::new(&grid(), &[], Ego::new(1.0, 0.0).unwrap(), 1.0, Mode::Point).unwrap();
        let other = Grid::new(0.0, 71.0, -3.0, 20.0, 4.0, 0.5, 0.5, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        assert!(Occupancy::empty(other, None).add_static(&layer).is_err());
    }
}
