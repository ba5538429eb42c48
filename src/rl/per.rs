//! Priorities of prioritized experience replay (Schaul et al. 2016, proportional variant): a sum
//! tree over the replay buffer's rows, so a row is drawn with probability `p_i / sum p` in
//! `O(log n)`, and its priority changed in `O(log n)` after the update that measured its TD
//! error.
//!
//! Every inner node is recomputed from its two children (never adjusted by a difference), so
//! the tree is a function of its leaves alone: the checkpoint stores the leaves, and a resumed
//! run rebuilds the very same sums.

use std::path::Path;

use rand::Rng;

use crate::error::{Error, Result};

/// Version of the `train.priorities` part.
const PRIORITIES_VERSION: u32 = 1;

/// Row priorities (already raised to the exponent alpha) in a sum tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Priorities {
    /// Leaves start at `size`; node `k` holds the sum of nodes `2k` and `2k + 1`.
    tree: Vec<f64>,
    size: usize,
    capacity: usize,
    /// Largest priority seen, given to new rows so each is replayed at least once soon.
    max: f64,
}

impl Priorities {
    /// A tree for a buffer of `capacity` rows, all at priority 0 (never drawn).
    pub fn new(capacity: usize) -> Self {
        let size = capacity.max(1).next_power_of_two();
        Self { tree: vec![0.0; 2 * size], size, capacity, max: 1.0 }
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.tree[1]
    }

    /// Priority of `row`.
    pub fn get(&self, row: usize) -> f64 {
        self.tree[self.size + row]
    }

    /// Gives a newly written `row` the largest priority seen so far.
    pub fn push(&mut self, row: usize) {
        let max = self.max;
        self.set(row, max);
    }

    /// Sets `row`'s priority (non-negative and finite, already raised to alpha).
    pub fn set(&mut self, row: usize, p: f64) {
        let p = if p.is_finite() { p.max(0.0) } else { self.max };
        self.max = self.max.max(p);
        let mut k = self.size + row;
        self.tree[k] = p;
        while k > 1 {
            k /= 2;
            self.tree[k] = self.tree[2 * k] + self.tree[2 * k + 1];
        }
    }

    /// The row whose prefix-sum interval holds `mass` (in `[0, total)`).
    fn find(&self, mut mass: f64) -> usize {
        let mut k = 1;
        while k < self.size {
            let left = self.tree[2 * k];
            if mass < left || self.tree[2 * k + 1] <= 0.0 {
                k *= 2;
            } else {
                mass -= left;
                k = 2 * k + 1;
            }
        }
        (k - self.size).min(self.capacity - 1)
    }

    /// `n` rows drawn proportionally to priority, stratified (one from each of `n` equal slices
    /// of the total mass, as Schaul et al. do), with their probabilities. Fails when every
    /// priority is zero.
    pub fn sample(&self, rng: &mut impl Rng, n: usize, rows: &mut Vec<usize>, probs: &mut Vec<f64>) -> Result<()> {
        let total = self.total();
        if total.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::internal("cannot sample from prioritized replay with no priority"));
        }
        rows.clear();
        probs.clear();
        let slice = total / n as f64;
        for i in 0..n {
            let mass = (slice * (i as f64 + rng.random_range(0.0..1.0))).min(total * (1.0 - f64::EPSILON));
            let mut row = self.find(mass);
            // A row at priority 0 is only hit by rounding at a slice's edge: take the nearest
            // one before it, or after it when none before has any.
            while self.get(row) <= 0.0 && row > 0 {
                row -= 1;
            }
            while self.get(row) <= 0.0 && row + 1 < self.capacity {
                row += 1;
            }
            rows.push(row);
            probs.push(self.get(row) / total);
        }
        Ok(())
    }

    /// The leaves and the running maximum as bytes: version, capacity, max, leaves (little
    /// endian).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(20 + 8 * self.capacity);
        out.extend_from_slice(&PRIORITIES_VERSION.to_le_bytes());
        out.extend_from_slice(&(self.capacity as u64).to_le_bytes());
        out.extend_from_slice(&self.max.to_le_bytes());
        for row in 0..self.capacity {
            out.extend_from_slice(&self.get(row).to_le_bytes());
        }
        out
    }

    /// Reads [`to_bytes`](Self::to_bytes) for a buffer of `capacity` rows; `origin` names the
    /// file in errors.
    pub fn from_bytes(bytes: &[u8], capacity: usize, origin: &Path) -> Result<Self> {
        let bad = |m: String| Error::checkpoint(origin, format!("part `train.priorities`: {m}"));
        let word = |at: usize, n: usize| bytes.get(at..at + n).ok_or_else(|| bad("truncated".into()));
        let version = u32::from_le_bytes(word(0, 4)?.try_into().map_err(|_| bad("truncated".into()))?);
        if version != PRIORITIES_VERSION {
            return Err(bad(crate::io::version_problem("priorities format", u64::from(version), PRIORITIES_VERSION)));
        }
        let saved = u64::from_le_bytes(word(4, 8)?.try_into().map_err(|_| bad("truncated".into()))?);
        if saved != capacity as u64 {
            return Err(bad(format!("made for {saved} rows, the replay buffer has {capacity}")));
        }
        let max = f64::from_le_bytes(word(12, 8)?.try_into().map_err(|_| bad("truncated".into()))?);
        if bytes.len() != 20 + 8 * capacity {
            return Err(bad(format!("{} bytes, expected {}", bytes.len(), 20 + 8 * capacity)));
        }
        let mut p = Self::new(capacity);
        for row in 0..capacity {
            let v = f64::from_le_bytes(word(20 + 8 * row, 8)?.try_into().map_err(|_| bad("truncated".into()))?);
            if !v.is_finite() || v < 0.0 {
                return Err(bad(format!("row {row} has priority {v}")));
            }
            p.tree[p.size + row] = v;
        }
        for k in (1..p.size).rev() {
            p.tree[k] = p.tree[2 * k] + p.tree[2 * k + 1];
        }
        if !max.is_finite() || max <= 0.0 {
            return Err(bad(format!("the largest priority is {max}")));
        }
        p.max = max;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn rows_are_drawn_in_proportion_to_priority() {
        let mut p = Priorities::new(5);
        for (row, v) in [1.0, 0.0, 3.0, 6.0, 0.0].into_iter().enumerate() {
            p.set(row, v);
        }
        assert_eq!(p.total(), 10.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut rows, mut probs) = (Vec::new(), Vec::new());
        let mut counts = [0usize; 5];
        for _ in 0..1000 {
            p.sample(&mut rng, 10, &mut rows, &mut probs).unwrap();
            for &r in &rows {
                counts[r] += 1;
            }
        }
        assert_eq!((counts[1], counts[4]), (0, 0), "rows at priority 0 were drawn: {counts:?}");
        // Stratified: 10% of each batch is row 0, 30% row 2, 60% row 3 (exactly, up to the slice
        // that straddles two rows).
        assert!((900..1100).contains(&counts[0]) && (2900..3100).contains(&counts[2]), "{counts:?}");
        assert_eq!(probs[0], p.get(rows[0]) / 10.0);
    }

    #[test]
    fn bytes_round_trip_to_the_same_tree_and_damage_is_refused() {
        let mut p = Priorities::new(6);
        for row in 0..6 {
            p.set(row, 0.1 * row as f64 + 0.3);
        }
        p.push(2);
        let bytes = p.to_bytes();
        let back = Priorities::from_bytes(&bytes, 6, Path::new("c.bin")).unwrap();
        assert_eq!(back, p);
        let e = Priorities::from_bytes(&bytes, 7, Path::new("c.bin")).unwrap_err().to_string();
        assert!(e.contains("c.bin") && e.contains("6 rows"), "{e}");
        assert!(Priorities::from_bytes(&bytes[..30], 6, Path::new("c.bin")).is_err());
        let mut nan = bytes.clone();
        nan[20..28].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(Priorities::from_bytes(&nan, 6, Path::new("c.bin")).unwrap_err().to_string().contains("row 0"));
    }
}
