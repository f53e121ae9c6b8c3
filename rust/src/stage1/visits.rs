//! What the search remembers of each node it reaches: how it got there and the cost so far.
//!
//! A search on a large grid reaches few of its nodes, and arrays spanning the grid then cost a
//! page fault for nearly every node touched, serialized between threads by the kernel. Large grids
//! therefore start with a hash map, which moves into the arrays once it holds a 64th of the nodes,
//! so that memory stays within [`crate::stage1::grid::SEARCH_BYTES_PER_NODE`] per node.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;

use rustc_hash::FxHasher;

/// Grids up to this many nodes (9 MiB of arrays) use the arrays from the start.
pub(crate) const ARRAYS_UP_TO: usize = 1 << 20;

/// A node's state byte (0: not reached) and cost so far, as the search reads and writes them.
pub(crate) trait Visits {
    /// The node's state byte, 0 when it has not been reached.
    fn state(&self, node: usize) -> u8;
    /// The cost so far of a node that has been reached.
    fn cost(&self, node: usize) -> f64;
    fn set(&mut self, node: usize, state: u8, cost: f64);
    /// Sets `flag` in the state byte of a node that has been reached.
    fn mark(&mut self, node: usize, flag: u8);
}

/// One byte and one cost per grid node.
pub(crate) struct Arrays {
    state: Vec<u8>,
    cost: Vec<f64>,
}

impl Arrays {
    pub(crate) fn new(nodes: usize) -> Arrays {
        Arrays { state: vec![0; nodes], cost: vec![0.0; nodes] }
    }
}

impl Visits for Arrays {
    #[inline]
    fn state(&self, node: usize) -> u8 {
        self.state[node]
    }

    #[inline]
    fn cost(&self, node: usize) -> f64 {
        self.cost[node]
    }

    #[inline]
    fn set(&mut self, node: usize, state: u8, cost: f64) {
        self.state[node] = state;
        self.cost[node] = cost;
    }

    #[inline]
    fn mark(&mut self, node: usize, flag: u8) {
        self.state[node] |= flag;
    }
}

/// A hash map of the nodes reached, until it holds a 64th of the grid's nodes; then [`Arrays`].
pub(crate) enum MapThenArrays {
    Map { records: HashMap<u32, (u8, f64), BuildHasherDefault<FxHasher>>, nodes: usize },
    Arrays(Arrays),
}

impl MapThenArrays {
    pub(crate) fn new(nodes: usize) -> MapThenArrays {
        MapThenArrays::Map { records: HashMap::default(), nodes }
    }
}

impl Visits for MapThenArrays {
    #[inline]
    fn state(&self, node: usize) -> u8 {
        match self {
            MapThenArrays::Map { records, .. } => records.get(&(node as u32)).map_or(0, |record| record.0),
            MapThenArrays::Arrays(arrays) => arrays.state(node),
        }
    }

    #[inline]
    fn cost(&self, node: usize) -> f64 {
        match self {
            MapThenArrays::Map { records, .. } => records.get(&(node as u32)).map_or(f64::INFINITY, |record| record.1),
            MapThenArrays::Arrays(arrays) => arrays.cost(node),
        }
    }

    #[inline]
    fn set(&mut self, node: usize, state: u8, cost: f64) {
        match self {
            MapThenArrays::Map { records, nodes } => {
                records.insert(node as u32, (state, cost));
                if records.len() > *nodes / 64 {
                    let mut arrays = Arrays::new(*nodes);
                    for (&node, &(state, cost)) in records.iter() {
                        arrays.set(node as usize, state, cost);
                    }
                    *self = MapThenArrays::Arrays(arrays);
                }
            }
            MapThenArrays::Arrays(arrays) => arrays.set(node, state, cost),
        }
    }

    #[inline]
    fn mark(&mut self, node: usize, flag: u8) {
        match self {
            MapThenArrays::Map { records, .. } => {
                if let Some(record) = records.get_mut(&(node as u32)) {
                    record.0 |= flag;
                }
            }
            MapThenArrays::Arrays(arrays) => arrays.mark(node, flag),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_moves_into_arrays_with_every_record() {
        let nodes = ARRAYS_UP_TO * 2;
        let mut visits = MapThenArrays::new(nodes);
        let written: Vec<usize> = (0..=nodes / 64).map(|n| n * 61 % nodes).collect();
        for (n, &node) in written.iter().enumerate() {
            assert!(matches!(visits, MapThenArrays::Map { .. }), "moved after {n} records");
            visits.set(node, 1 + (n % 100) as u8, n as f64);
        }
        assert!(matches!(visits, MapThenArrays::Arrays(_)));
        for (n, &node) in written.iter().enumerate() {
            assert_eq!((visits.state(node), visits.cost(node)), (1 + (n % 100) as u8, n as f64));
        }
        assert_eq!(visits.state(1), 0);
        visits.mark(written[3], 0x80);
        assert_eq!(visits.state(written[3]), 0x80 | 4);
    }

    #[test]
    fn map_and_arrays_answer_alike() {
        let nodes = ARRAYS_UP_TO + 1;
        let (mut map, mut arrays) = (MapThenArrays::new(nodes), Arrays::new(nodes));
        for node in [0, 7, nodes - 1, 7] {
            map.set(node, 3, node as f64 * 0.5);
            map.mark(node, 0x80);
            arrays.set(node, 3, node as f64 * 0.5);
            arrays.mark(node, 0x80);
        }
        for node in [0, 1, 7, nodes - 1] {
            assert_eq!(map.state(node), arrays.state(node), "node {node}");
            if map.state(node) != 0 {
                assert_eq!(map.cost(node), arrays.cost(node));
            }
        }
    }
}
