//! A* over a geometric graph (roadmap, visibility graph) and the min-heap entry it and the grid
//! search share.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::sim::geometry::{Point, Real};

/// Adjacency lists: for each node, `(neighbour, edge length in metres)`.
pub(crate) type Adjacency = Vec<Vec<(u32, Real)>>;

/// A heap entry ordered so that `BinaryHeap` pops the smallest `f` first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Open {
    /// Cost so far plus the heuristic, metres.
    pub f: Real,
    /// Node index.
    pub node: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Shortest path from `start` to `goal` by A* with the straight-line distance heuristic
/// (admissible and consistent, since every edge is at least as long as the straight line).
///
/// Returns the node sequence, or `None` if the goal is not reachable. Each node is expanded at
/// most once, so the loop is bounded by the node count.
pub(crate) fn astar(points: &[Point], adj: &Adjacency, start: usize, goal: usize) -> Option<Vec<usize>> {
    let n = points.len();
    let mut g = vec![Real::INFINITY; n];
    let mut parent = vec![u32::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    let h = |i: usize| (points[i] - points[goal]).norm();
    g[start] = 0.0;
    open.push(Open { f: h(start), node: start as u32 });
    while let Some(Open { node, .. }) = open.pop() {
        let u = node as usize;
        if closed[u] {
            continue;
        }
        if u == goal {
            let mut seq = vec![goal];
            let mut cur = goal;
            while cur != start {
                cur = parent[cur] as usize;
                seq.push(cur);
            }
            seq.reverse();
            return Some(seq);
        }
        closed[u] = true;
        for &(v, w) in &adj[u] {
            let v = v as usize;
            let cand = g[u] + w;
            if !closed[v] && cand < g[v] {
                g[v] = cand;
                parent[v] = u as u32;
                open.push(Open { f: cand + h(v), node: v as u32 });
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn astar_takes_the_short_way_round() {
        // A square 0-1-2-3 with a long diagonal 0-2 missing: two equal routes; plus a detour.
        let p = vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0), Point::new(1.0, 1.0), Point::new(0.0, 5.0)];
        let mut adj: Adjacency = vec![Vec::new(); 4];
        let mut edge = |a: usize, b: usize| {
            let d = (p[a] - p[b]).norm();
            adj[a].push((b as u32, d));
            adj[b].push((a as u32, d));
        };
        edge(0, 1);
        edge(1, 2);
        edge(0, 3);
        edge(3, 2);
        assert_eq!(astar(&p, &adj, 0, 2), Some(vec![0, 1, 2]));
        let lonely = vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0)];
        assert_eq!(astar(&lonely, &vec![Vec::new(); 2], 0, 1), None);
    }
}
