//! A uniform bucket grid over the map for neighbour queries on planner nodes.
//!
//! Roadmaps and trees ask "which nodes lie within r" and "which node is nearest" once per new
//! node; a linear scan makes building n nodes O(n^2). Buckets of a fixed cell size make a radius
//! query touch only the cells overlapping its disc, and a nearest query grow rings of cells
//! outwards until no unvisited cell can hold a closer node.

use crate::sim::geometry::{Point, Real};

/// Largest number of buckets; the cell size is raised to stay below it on huge maps.
const MAX_CELLS: usize = 1 << 20;

/// Node indices bucketed by position. Positions live in the caller's `&[Point]`.
#[derive(Debug, Clone)]
pub(crate) struct PointGrid {
    cell: Real,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl PointGrid {
    /// An empty grid over `[0, width] x [0, height]` with cells of about `cell` metres.
    pub fn new(width: Real, height: Real, cell: Real) -> Self {
        let min_cell = (width * height / MAX_CELLS as Real).sqrt();
        let cell = if cell.is_finite() && cell > 0.0 { cell.max(min_cell) } else { width.max(height) };
        let nx = ((width / cell).ceil() as usize).clamp(1, MAX_CELLS);
        let ny = ((height / cell).ceil() as usize).clamp(1, MAX_CELLS / nx);
        Self { cell, nx, ny, cells: vec![Vec::new(); nx * ny] }
    }

    /// Bucket coordinates of `p`, clamped to the grid (points just outside land at the edge).
    fn cell_of(&self, p: &Point) -> (usize, usize) {
        let ix = (p.x / self.cell).floor().clamp(0.0, (self.nx - 1) as Real) as usize;
        let iy = (p.y / self.cell).floor().clamp(0.0, (self.ny - 1) as Real) as usize;
        (ix, iy)
    }

    /// Adds node `index` at `p`.
    pub fn insert(&mut self, index: u32, p: &Point) {
        let (ix, iy) = self.cell_of(p);
        self.cells[iy * self.nx + ix].push(index);
    }

    /// Appends to `out` every node within `r` of `p`.
    pub fn within(&self, points: &[Point], p: &Point, r: Real, out: &mut Vec<u32>) {
        let lo = self.cell_of(&Point::new(p.x - r, p.y - r));
        let hi = self.cell_of(&Point::new(p.x + r, p.y + r));
        let r2 = r * r;
        for iy in lo.1..=hi.1 {
            for ix in lo.0..=hi.0 {
                for &i in &self.cells[iy * self.nx + ix] {
                    if (points[i as usize] - p).norm_squared() <= r2 {
                        out.push(i);
                    }
                }
            }
        }
    }

    /// Visits the cells of Chebyshev ring `ring` around `(cx, cy)`.
    fn for_ring(&self, cx: usize, cy: usize, ring: usize, mut visit: impl FnMut(&[u32])) {
        let (cx, cy, ring) = (cx as isize, cy as isize, ring as isize);
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        for dy in -ring..=ring {
            let y = cy + dy;
            if y < 0 || y >= ny {
                continue;
            }
            let edge_row = dy.abs() == ring;
            let step = if edge_row || ring == 0 { 1 } else { 2 * ring };
            let mut dx = -ring;
            while dx <= ring {
                let x = cx + dx;
                if x >= 0 && x < nx {
                    visit(&self.cells[(y * nx + x) as usize]);
                }
                dx += step;
            }
        }
    }

    /// Rings needed to cover the whole grid from any cell.
    fn max_ring(&self) -> usize {
        self.nx.max(self.ny)
    }

    /// The nearest node to `p`, if the grid holds any.
    pub fn nearest(&self, points: &[Point], p: &Point) -> Option<u32> {
        let (cx, cy) = self.cell_of(p);
        let mut best: Option<(Real, u32)> = None;
        for ring in 0..=self.max_ring() {
            self.for_ring(cx, cy, ring, |bucket| {
                for &i in bucket {
                    let d = (points[i as usize] - p).norm_squared();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, i));
                    }
                }
            });
            // Every cell beyond this ring is at least `ring * cell` away from p.
            if let Some((bd, _)) = best
                && bd.sqrt() <= ring as Real * self.cell
            {
                break;
            }
        }
        best.map(|(_, i)| i)
    }

    /// The (up to) `k` nearest nodes within `r_max` of `p`, nearest first, written to `out`
    /// as `(distance, index)`.
    pub fn k_nearest(&self, points: &[Point], p: &Point, k: usize, r_max: Real, out: &mut Vec<(Real, u32)>) {
        out.clear();
        if k == 0 {
            return;
        }
        let (cx, cy) = self.cell_of(p);
        for ring in 0..=self.max_ring() {
            let reach = ring as Real * self.cell;
            self.for_ring(cx, cy, ring, |bucket| {
                for &i in bucket {
                    let d = (points[i as usize] - p).norm();
                    if d <= r_max {
                        out.push((d, i));
                    }
                }
            });
            if reach >= r_max {
                break;
            }
            if out.len() >= k {
                out.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
                if out[k - 1].0 <= reach {
                    break;
                }
            }
        }
        out.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        out.truncate(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn grid_queries_match_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<Point> =
            (0..500).map(|_| Point::new(rng.random::<Real>() * 20.0, rng.random::<Real>() * 15.0)).collect();
        let mut g = PointGrid::new(20.0, 15.0, 0.7);
        for (i, p) in pts.iter().enumerate() {
            g.insert(i as u32, p);
        }
        for _ in 0..200 {
            let q = Point::new(rng.random::<Real>() * 22.0 - 1.0, rng.random::<Real>() * 17.0 - 1.0);
            let mut brute: Vec<(Real, u32)> = pts.iter().enumerate().map(|(i, p)| ((p - q).norm(), i as u32)).collect();
            brute.sort_by(|a, b| a.0.total_cmp(&b.0));
            assert_eq!(g.nearest(&pts, &q), Some(brute[0].1));
            let mut near = Vec::new();
            g.within(&pts, &q, 2.0, &mut near);
            near.sort();
            let mut want: Vec<u32> = brute.iter().filter(|(d, _)| *d <= 2.0).map(|(_, i)| *i).collect();
            want.sort();
            assert_eq!(near, want);
            let mut knn = Vec::new();
            g.k_nearest(&pts, &q, 7, 5.0, &mut knn);
            let want: Vec<u32> = brute.iter().filter(|(d, _)| *d <= 5.0).take(7).map(|(_, i)| *i).collect();
            assert_eq!(knn.iter().map(|(_, i)| *i).collect::<Vec<_>>(), want);
        }
    }
}
