//! Convex polygons, the static geometry both stages keep clear of: the nearest feature of a point
//! (Stage 2's rows), a polygon's span on a row of the grid when grown by a radius (Stage 1), and
//! the least gaps of a motion from a scene's pieces, by which Stage 2 chooses its rows.

use crate::error::{Error, Result};

/// Relative tolerance of the convexity test, as in `fsto.geometry.CONVEX_TOLERANCE`.
const CONVEX_TOLERANCE: f64 = 1e-9;

/// A convex polygon with its vertices counter-clockwise and its edges' outward unit normals.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvexPolygon {
    vertices: Vec<[f64; 2]>,
    normals: Vec<[f64; 2]>,
}

/// What of a polygon is nearest to a point, and how far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Nearest {
    /// Outside, nearest to a vertex.
    Vertex([f64; 2]),
    /// Outside, nearest to an edge's interior, `distance` along its outward `normal`.
    Edge { normal: [f64; 2], distance: f64 },
    /// Inside: the edge whose line is nearest, `distance` (<= 0) along its outward `normal`.
    Inside { normal: [f64; 2], distance: f64 },
}

impl ConvexPolygon {
    /// Checks the vertices (at least 3, finite, distinct neighbours, a convex outline that encloses
    /// some area and winds once) and orders them counter-clockwise.
    pub fn new(mut vertices: Vec<[f64; 2]>) -> Result<ConvexPolygon> {
        let count = vertices.len();
        if count < 3 {
            return Err(Error::invalid("polygon", format!("needs at least 3 vertices, got {count}")));
        }
        if vertices.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::invalid("polygon", "every vertex must be finite"));
        }
        let edge = |v: &[[f64; 2]], i: usize| {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            [b[0] - a[0], b[1] - a[1]]
        };
        let scale = (0..count).map(|i| edge(&vertices, i)).map(|e| e[0].hypot(e[1])).fold(0.0, f64::max);
        if (0..count).any(|i| {
            let e = edge(&vertices, i);
            e[0].hypot(e[1]) <= CONVEX_TOLERANCE * scale
        }) {
            return Err(Error::invalid("polygon", "two neighbouring vertices coincide"));
        }
        let area: f64 = (0..count).map(|i| cross(vertices[i], vertices[(i + 1) % count])).sum::<f64>() / 2.0;
        if area.abs() <= CONVEX_TOLERANCE * scale * scale {
            return Err(Error::invalid("polygon", "the vertices enclose no area"));
        }
        if area < 0.0 {
            vertices.reverse();
        }
        let mut winding = 0.0;
        for i in 0..count {
            let (e, f) = (edge(&vertices, i), edge(&vertices, (i + 1) % count));
            if cross(e, f) < -CONVEX_TOLERANCE * scale * scale {
                return Err(Error::invalid("polygon", format!("the outline is not convex at vertex {}", (i + 1) % count)));
            }
            winding += (f[1].atan2(f[0]) - e[1].atan2(e[0])).rem_euclid(std::f64::consts::TAU);
        }
        if winding > std::f64::consts::TAU * (1.0 + 1e-6) {
            return Err(Error::invalid("polygon", "the outline winds round more than once"));
        }
        let normals = (0..count)
            .map(|i| {
                let e = edge(&vertices, i);
                let length = e[0].hypot(e[1]);
                [e[1] / length, -e[0] / length]
            })
            .collect();
        Ok(ConvexPolygon { vertices, normals })
    }

    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices
    }

    /// The nearest feature to `p`. Outside, the nearest point lies on the edge whose segment is
    /// nearest; inside, the distance to the boundary is that to the nearest edge line. Only the
    /// edges whose line `p` is past are measured: the nearest point of the boundary lies on one
    /// of them (at a vertex, `p` lies in the cone of the two edges' normals there, so past one).
    pub fn nearest(&self, p: [f64; 2]) -> Nearest {
        let count = self.vertices.len();
        let (mut line, mut line_edge) = (f64::NEG_INFINITY, 0);
        let mut best = (f64::INFINITY, Nearest::Vertex(self.vertices[0]));
        for (i, (a, n)) in self.vertices.iter().zip(&self.normals).enumerate() {
            let r = [p[0] - a[0], p[1] - a[1]];
            let h = n[0] * r[0] + n[1] * r[1];
            if h > line {
                (line, line_edge) = (h, i);
            }
            if h <= 0.0 {
                continue;
            }
            let b = self.vertices[if i + 1 == count { 0 } else { i + 1 }];
            let e = [b[0] - a[0], b[1] - a[1]];
            let share = (r[0] * e[0] + r[1] * e[1]) / (e[0] * e[0] + e[1] * e[1]);
            let (squared, feature) = if share <= 0.0 {
                (r[0] * r[0] + r[1] * r[1], Nearest::Vertex(*a))
            } else if share >= 1.0 {
                let s = [p[0] - b[0], p[1] - b[1]];
                (s[0] * s[0] + s[1] * s[1], Nearest::Vertex(b))
            } else {
                (h * h, Nearest::Edge { normal: *n, distance: h })
            };
            if squared < best.0 {
                best = (squared, feature);
            }
        }
        if line <= 0.0 {
            return Nearest::Inside { normal: self.normals[line_edge], distance: line };
        }
        best.1
    }

    /// The signed distance of `p`: positive outside, minus the distance to the boundary inside.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        match self.nearest(p) {
            Nearest::Vertex(v) => (p[0] - v[0]).hypot(p[1] - v[1]),
            Nearest::Edge { distance, .. } | Nearest::Inside { distance, .. } => distance,
        }
    }

    /// Where the row at height `y` meets the polygon grown by `radius` (the points within
    /// `radius` of it): the interval `[low, high]` of x, or `None`. The grown polygon is convex,
    /// the union of the polygon, each edge's band of half width `radius` and each vertex's disc,
    /// so its span runs from the least to the greatest of their spans.
    pub fn grown_span(&self, y: f64, radius: f64) -> Option<(f64, f64)> {
        let count = self.vertices.len();
        let mut span = (f64::INFINITY, f64::NEG_INFINITY);
        let mut widen = |piece: Option<(f64, f64)>| {
            if let Some((lo, hi)) = piece {
                span = (span.0.min(lo), span.1.max(hi));
            }
        };
        widen(convex_span(&self.vertices, y));
        for i in 0..count {
            let (a, b, n) = (self.vertices[i], self.vertices[(i + 1) % count], self.normals[i]);
            let shift = [n[0] * radius, n[1] * radius];
            let band = [[a[0] + shift[0], a[1] + shift[1]], [b[0] + shift[0], b[1] + shift[1]], b, a];
            widen(convex_span(&band, y));
            let gap = y - a[1];
            if gap.abs() <= radius {
                let half = (radius * radius - gap * gap).sqrt();
                widen(Some((a[0] - half, a[0] + half)));
            }
        }
        (span.0 <= span.1).then_some(span)
    }
}

/// A scene's convex pieces, each with a circle that holds it (about the centre of its vertices'
/// box, through its farthest vertex): a point's distance from the circle bounds its distance from
/// the piece from below, and spares measuring pieces that are far.
#[derive(Debug, Clone)]
pub struct Pieces {
    polygons: Vec<ConvexPolygon>,
    circles: Vec<([f64; 2], f64)>,
}

impl Pieces {
    pub fn new(polygons: Vec<ConvexPolygon>) -> Self {
        let circles = polygons
            .iter()
            .map(|polygon| {
                let v = polygon.vertices();
                let (low, high) = v.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(low, high), p| {
                    ([low[0].min(p[0]), low[1].min(p[1])], [high[0].max(p[0]), high[1].max(p[1])])
                });
                let centre = [(low[0] + high[0]) / 2.0, (low[1] + high[1]) / 2.0];
                (centre, v.iter().map(|p| (p[0] - centre[0]).hypot(p[1] - centre[1])).fold(0.0, f64::max))
            })
            .collect();
        Pieces { polygons, circles }
    }

    pub fn len(&self) -> usize {
        self.polygons.len()
    }

    pub fn is_empty(&self) -> bool {
        self.polygons.is_empty()
    }

    /// Per piece, the least over the `points` of its signed distance less the point's `required`
    /// distance; infinite for the pieces whose circle keeps them `limit` farther than that from
    /// every point, which are left unmeasured.
    pub fn least_gaps(&self, points: &[[f64; 2]], required: &[f64], limit: f64) -> Vec<f64> {
        debug_assert_eq!(points.len(), required.len());
        self.polygons
            .iter()
            .zip(&self.circles)
            .map(|(polygon, (centre, radius))| {
                let near = points.iter().zip(required).any(|(p, d)| (p[0] - centre[0]).hypot(p[1] - centre[1]) - radius - d < limit);
                if near {
                    points.iter().zip(required).map(|(p, d)| polygon.distance(*p) - d).fold(f64::INFINITY, f64::min)
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Where the row at height `y` meets the convex polygon `points` (either orientation, a segment
/// or a point allowed): the least and greatest x of its edges' crossings, or `None`.
fn convex_span(points: &[[f64; 2]], y: f64) -> Option<(f64, f64)> {
    let mut span = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..points.len() {
        let (a, b) = (points[i], points[(i + 1) % points.len()]);
        let (low, high) = if a[1] <= b[1] { (a, b) } else { (b, a) };
        if y < low[1] || y > high[1] {
            continue;
        }
        if high[1] == low[1] {
            span = (span.0.min(low[0].min(high[0])), span.1.max(low[0].max(high[0])));
        } else {
            let x = low[0] + (high[0] - low[0]) * ((y - low[1]) / (high[1] - low[1]));
            span = (span.0.min(x), span.1.max(x));
        }
    }
    (span.0 <= span.1).then_some(span)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The distance from `p` to the polygon's boundary, by dense sampling of its edges: an oracle
    /// sharing nothing with the closed forms, within `step` of the truth.
    fn sampled_boundary_distance(polygon: &ConvexPolygon, p: [f64; 2], samples: usize) -> f64 {
        let v = polygon.vertices();
        let mut least = f64::INFINITY;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            for s in 0..=samples {
                let u = s as f64 / samples as f64;
                let q = [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
                least = least.min((p[0] - q[0]).hypot(p[1] - q[1]));
            }
        }
        least
    }

    /// A random convex polygon: points on an ellipse at sorted angles.
    fn polygon() -> impl Strategy<Value = ConvexPolygon> {
        (proptest::collection::vec(0.0..std::f64::consts::TAU, 3..9), 0.5..4.0f64, 0.5..4.0f64, -5.0..5.0f64, -5.0..5.0f64).prop_filter_map(
            "distinct angles",
            |(mut angles, rx, ry, cx, cy)| {
                angles.sort_by(f64::total_cmp);
                angles.dedup_by(|a, b| (*a - *b).abs() < 0.05);
                let points = angles.iter().map(|t| [cx + rx * t.cos(), cy + ry * t.sin()]).collect();
                ConvexPolygon::new(points).ok()
            },
        )
    }

    fn inside(polygon: &ConvexPolygon, p: [f64; 2]) -> bool {
        let v = polygon.vertices();
        (0..v.len())
            .all(|i| cross([v[(i + 1) % v.len()][0] - v[i][0], v[(i + 1) % v.len()][1] - v[i][1]], [p[0] - v[i][0], p[1] - v[i][1]]) >= 0.0)
    }

    /// The nearest feature over every edge's segment, the first of the nearest in edge order:
    /// what [`ConvexPolygon::nearest`] finds from the edges `p` is past alone (up to exact ties
    /// of two features at one point, which random points do not meet).
    fn nearest_over_every_edge(polygon: &ConvexPolygon, p: [f64; 2]) -> Nearest {
        let (v, normals) = (&polygon.vertices, &polygon.normals);
        let line = (0..v.len()).map(|i| (normals[i][0] * (p[0] - v[i][0]) + normals[i][1] * (p[1] - v[i][1]), i));
        let (distance, edge) = line.fold((f64::NEG_INFINITY, 0), |best, (h, i)| if h > best.0 { (h, i) } else { best });
        if distance <= 0.0 {
            return Nearest::Inside { normal: normals[edge], distance };
        }
        let mut best = (f64::INFINITY, Nearest::Vertex(v[0]));
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let (e, r) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
            let share = (r[0] * e[0] + r[1] * e[1]) / (e[0] * e[0] + e[1] * e[1]);
            let (squared, feature) = if share <= 0.0 {
                (r[0] * r[0] + r[1] * r[1], Nearest::Vertex(a))
            } else if share >= 1.0 {
                ((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2), Nearest::Vertex(b))
            } else {
                let h = normals[i][0] * r[0] + normals[i][1] * r[1];
                (h * h, Nearest::Edge { normal: normals[i], distance: h })
            };
            if squared < best.0 {
                best = (squared, feature);
            }
        }
        best.1
    }

    proptest! {
        #[test]
        fn the_nearest_feature_is_that_over_every_edge(polygon in polygon(), x in -10.0..10.0f64, y in -10.0..10.0f64) {
            prop_assert_eq!(polygon.nearest([x, y]), nearest_over_every_edge(&polygon, [x, y]));
        }

        #[test]
        fn the_distance_is_the_sampled_boundary_distance_signed(polygon in polygon(), x in -10.0..10.0f64, y in -10.0..10.0f64) {
            let p = [x, y];
            let exact = polygon.distance(p);
            let sampled = sampled_boundary_distance(&polygon, p, 2000);
            let sign = if inside(&polygon, p) { -1.0 } else { 1.0 };
            // Sampling overestimates the distance by at most half a sample spacing (< 0.005 m here).
            prop_assert!(exact * sign <= sampled + 1e-9 && sampled <= exact * sign + 0.01, "{exact} against sampled {sampled}, sign {sign}");
        }

        #[test]
        fn the_grown_span_holds_exactly_the_points_within_the_radius(polygon in polygon(), y in -10.0..10.0f64, radius in 0.0..3.0f64) {
            let span = polygon.grown_span(y, radius);
            for s in 0..=400 {
                let x = -12.0 + 24.0 * s as f64 / 400.0;
                let distance = polygon.distance([x, y]);
                let within = span.is_some_and(|(lo, hi)| x >= lo && x <= hi);
                // Both ways, up to rounding at the span's ends.
                prop_assert!(within || distance > radius - 1e-9, "x {} at distance {} outside the span {:?}", x, distance, span);
                prop_assert!(!within || distance <= radius + 1e-9, "x {} at distance {} inside the span {:?}", x, distance, span);
            }
        }
    }

    #[test]
    fn bad_polygons_are_refused() {
        assert!(ConvexPolygon::new(vec![[0.0, 0.0], [1.0, 0.0]]).is_err());
        assert!(ConvexPolygon::new(vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]).is_err());
        assert!(ConvexPolygon::new(vec![[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]]).is_err());
        assert!(ConvexPolygon::new(vec![[0.0, 0.0], [f64::NAN, 0.0], [1.0, 1.0]]).is_err());
        let clockwise = ConvexPolygon::new(vec![[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]).unwrap();
        assert_eq!(clockwise.distance([0.5, 0.5]), -0.5);
        assert_eq!(clockwise.distance([3.0, 0.5]), 2.0);
    }

    proptest! {
        /// The least gaps are those of measuring every piece at every point, where they are below
        /// the limit; above it a piece may be left unmeasured, never below.
        #[test]
        fn least_gaps_measure_every_piece_that_comes_within_the_limit(
            polygons in proptest::collection::vec(polygon(), 1..5),
            points in proptest::collection::vec((-12.0..12.0f64, -12.0..12.0f64, 0.0..2.0f64), 1..8),
            limit in prop_oneof![Just(f64::INFINITY), 0.0..4.0f64],
        ) {
            let pieces = Pieces::new(polygons.clone());
            let (centres, required): (Vec<[f64; 2]>, Vec<f64>) = points.iter().map(|&(x, y, d)| ([x, y], d)).unzip();
            let gaps = pieces.least_gaps(&centres, &required, limit);
            for (polygon, gap) in polygons.iter().zip(&gaps) {
                let every = centres.iter().zip(&required).map(|(p, d)| polygon.distance(*p) - d).fold(f64::INFINITY, f64::min);
                if every < limit {
                    prop_assert_eq!(*gap, every);
                } else {
                    prop_assert!(*gap == every || *gap == f64::INFINITY, "{gap} against {every}");
                }
            }
        }
    }
}
