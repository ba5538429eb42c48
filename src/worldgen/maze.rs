//! `maze`: a perfect maze (one way between any two cells) filling the map: long walls, dead
//! ends and U-turns.
//!
//! Reads `width`, `height` and `passage`. The map is cut into the most square cells of at
//! least `passage + WALL_THICKNESS` a side, so every passage is at least `passage` wide; a
//! depth-first search with backtracking (the "recursive backtracker", iterative here) opens
//! walls between cells, which gives long corridors and many dead ends. Collinear wall pieces are
//! merged into one rectangle. The start is the centre of the lower-left cell, the goal of the
//! upper-right one, so the path winds through the whole maze.

use rand::Rng;

use crate::sim::geometry::Real;

use super::{Draft, GenParams, WALL_THICKNESS, rect, round};

/// A maze.
pub fn build<R: Rng + ?Sized>(p: &GenParams, rng: &mut R) -> Draft {
    let t = WALL_THICKNESS;
    let nx = ((p.width / (p.passage + t)).floor() as usize).max(1);
    let ny = ((p.height / (p.passage + t)).floor() as usize).max(1);
    let (cx, cy) = (p.width / nx as Real, p.height / ny as Real);
    // open_e[x][y]: the wall east of cell (x, y) is open; open_n[y][x]: the wall north of it.
    let mut open_e = vec![vec![false; ny]; nx];
    let mut open_n = vec![vec![false; nx]; ny];
    let mut seen = vec![vec![false; ny]; nx];
    let first = (rng.random_range(0..nx), rng.random_range(0..ny));
    let mut stack = vec![first];
    seen[first.0][first.1] = true;
    while let Some(&(x, y)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if x > 0 && !seen[x - 1][y] {
            next.push((x - 1, y));
        }
        if x + 1 < nx && !seen[x + 1][y] {
            next.push((x + 1, y));
        }
        if y > 0 && !seen[x][y - 1] {
            next.push((x, y - 1));
        }
        if y + 1 < ny && !seen[x][y + 1] {
            next.push((x, y + 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (a, b) = next[rng.random_range(0..next.len())];
        match (a.cmp(&x), b.cmp(&y)) {
            (std::cmp::Ordering::Less, _) => open_e[a][b] = true,
            (std::cmp::Ordering::Greater, _) => open_e[x][y] = true,
            (_, std::cmp::Ordering::Less) => open_n[b][a] = true,
            _ => open_n[y][x] = true,
        }
        seen[a][b] = true;
        stack.push((a, b));
    }
    let mut obstacles = Vec::new();
    // Vertical walls east of column x, merged along y.
    for (x, column) in open_e.iter().enumerate().take(nx.saturating_sub(1)) {
        let wx = (x + 1) as Real * cx;
        let mut y = 0;
        while y < ny {
            if column[y] {
                y += 1;
                continue;
            }
            let from = y;
            while y < ny && !column[y] {
                y += 1;
            }
            let (y0, y1) = ((from as Real * cy - t / 2.0).max(0.0), (y as Real * cy + t / 2.0).min(p.height));
            obstacles.push(rect(wx - t / 2.0, y0, wx + t / 2.0, y1));
        }
    }
    // Horizontal walls north of row y, merged along x.
    for (y, row) in open_n.iter().enumerate().take(ny.saturating_sub(1)) {
        let wy = (y + 1) as Real * cy;
        let open = |x: usize| row[x];
        let mut x = 0;
        while x < nx {
            if open(x) {
                x += 1;
                continue;
            }
            let from = x;
            while x < nx && !open(x) {
                x += 1;
            }
            let (x0, x1) = ((from as Real * cx - t / 2.0).max(0.0), (x as Real * cx + t / 2.0).min(p.width));
            obstacles.push(rect(x0, wy - t / 2.0, x1, wy + t / 2.0));
        }
    }
    let centre = |x: usize, y: usize| [round((x as Real + 0.5) * cx), round((y as Real + 0.5) * cy)];
    Draft { obstacles, start: centre(0, 0), goal: centre(nx - 1, ny - 1) }
}
