//! The gaps by which the Stage 2 problem chooses its obstacle rows: how near each disc of a
//! motion comes to each obstacle at each node, within a window of nodes either side.

use crate::error::{Error, Result};

/// The gaps of `discs` disc centres (`centres`: disc by disc, a centre per node) from
/// `obstacles` obstacles (`positions`: obstacle by obstacle, a position per node), less what
/// the rows require (`required`: disc by disc, obstacle by obstacle, node by node): per node,
/// disc and obstacle (that order, row-major), the least over the disc's centres at the nodes up
/// to `window` before and after the node of its distance from the obstacle at the node.
pub fn node_gaps(
    [discs, obstacles, nodes]: [usize; 3],
    centres: &[[f64; 2]],
    positions: &[[f64; 2]],
    required: &[f64],
    window: usize,
) -> Result<Vec<f64>> {
    if centres.len() != discs * nodes || positions.len() != obstacles * nodes || required.len() != discs * obstacles * nodes {
        return Err(Error::invalid(
            "required",
            format!(
                "{discs} discs, {obstacles} obstacles and {nodes} nodes need {} centres, {} positions and {} requirements, got {}, {} and {}",
                discs * nodes,
                obstacles * nodes,
                discs * obstacles * nodes,
                centres.len(),
                positions.len(),
                required.len()
            ),
        ));
    }
    let mut gaps = vec![f64::INFINITY; nodes * discs * obstacles];
    for d in 0..discs {
        let centres = &centres[d * nodes..(d + 1) * nodes];
        for o in 0..obstacles {
            let positions = &positions[o * nodes..(o + 1) * nodes];
            let required = &required[(d * obstacles + o) * nodes..(d * obstacles + o + 1) * nodes];
            for k in 0..nodes {
                let p = positions[k];
                let near = &centres[k.saturating_sub(window)..(k + window + 1).min(nodes)];
                let squared =
                    near.iter().map(|c| (c[0] - p[0]) * (c[0] - p[0]) + (c[1] - p[1]) * (c[1] - p[1])).fold(f64::INFINITY, f64::min);
                gaps[(k * discs + d) * obstacles + o] = squared.sqrt() - required[k];
            }
        }
    }
    Ok(gaps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Each gap is the least over the window of the distances, computed pair by pair (to
        /// rounding: the kernel takes one root of the least square).
        #[test]
        fn a_gap_is_the_least_over_its_window(
            discs in 1usize..3, obstacles in 0usize..3, nodes in 1usize..12, window in 0usize..5,
            values in proptest::collection::vec(-20.0..20.0f64, 200),
        ) {
            let mut draw = values.iter().cycle().copied();
            let centres: Vec<[f64; 2]> = (0..discs * nodes).map(|_| [draw.next().unwrap(), draw.next().unwrap()]).collect();
            let positions: Vec<[f64; 2]> = (0..obstacles * nodes).map(|_| [draw.next().unwrap(), draw.next().unwrap()]).collect();
            let required: Vec<f64> = (0..discs * obstacles * nodes).map(|_| draw.next().unwrap().abs() / 10.0).collect();
            let gaps = node_gaps([discs, obstacles, nodes], &centres, &positions, &required, window).unwrap();
            prop_assert_eq!(gaps.len(), nodes * discs * obstacles);
            for k in 0..nodes {
                for d in 0..discs {
                    for o in 0..obstacles {
                        let p = positions[o * nodes + k];
                        let mut least = f64::INFINITY;
                        for j in 0..nodes {
                            if j + window >= k && j <= k + window {
                                let c = centres[d * nodes + j];
                                least = least.min((c[0] - p[0]).hypot(c[1] - p[1]));
                            }
                        }
                        let expected = least - required[(d * obstacles + o) * nodes + k];
                        prop_assert!((gaps[(k * discs + d) * obstacles + o] - expected).abs() <= 1e-12 * (1.0 + least), "{expected}");
                    }
                }
            }
        }
    }

    #[test]
    fn shapes_that_do_not_fit_are_an_error() {
        assert!(node_gaps([1, 2, 3], &[[0.0; 2]; 3], &[[0.0; 2]; 6], &[0.0; 5], 1).is_err());
        assert!(node_gaps([2, 1, 1], &[[0.0; 2]; 3], &[[0.0; 2]; 1], &[0.0; 2], 0).is_err());
        assert_eq!(node_gaps([1, 0, 3], &[[0.0; 2]; 3], &[], &[], 2).unwrap(), Vec::<f64>::new());
    }
}
