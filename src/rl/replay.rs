//! Experience replay: preallocated flat `f32` arrays with ring overwrite.
//!
//! Row `i` of every array belongs to the same transition. `terminated` (the state is final:
//! collision, goal) and `truncated` (the episode was cut by the step limit) are stored apart:
//! the learner bootstraps through truncation and only `terminated` zeroes the future value.
//! Sampling is uniform with replacement over the filled rows (as MATLAB and Stable-Baselines3
//! do) and draws from the trainer's seeded RNG, so a run replays identically.
//!
//! [`ReplayBuffer::to_bytes`] writes the whole buffer for an exact resume. Layout, all little
//! endian: magic `PRMDDPG-REPLAY\0\0` (16 bytes), `u32` format version, `u32` obs_dim, `u32`
//! action_dim, `u32` padding, `u64` capacity, `u64` len, `u64` next (the ring's write
//! position), then the first `len` rows of obs, action, reward, next_obs, terminated,
//! truncated, each as consecutive `f32`s. Integrity (a checksum) is the job of the container
//! the trainer puts it in ([`crate::io::Bundle`]).

use std::path::Path;

use rand::Rng;

use crate::error::{Error, Result};

/// Magic bytes opening a serialised replay buffer.
const MAGIC: &[u8; 16] = b"PRMDDPG-REPLAY\0\0";
/// Version of the serialised layout.
const FORMAT_VERSION: u32 = 1;
/// Bytes of the header before the arrays.
const HEADER_LEN: usize = 16 + 4 * 4 + 8 * 3;

/// One transition, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    /// Observation before the action, `obs_dim` values.
    pub obs: &'a [f32],
    /// Action taken (in [-1, 1]), `action_dim` values.
    pub action: &'a [f32],
    /// Reward received.
    pub reward: f32,
    /// Observation after the action, `obs_dim` values.
    pub next_obs: &'a [f32],
    /// The next state is terminal (no future reward).
    pub terminated: bool,
    /// The episode was cut by a time limit after this step (the future still counts).
    pub truncated: bool,
}

/// A mini-batch, row-major: row `i` of every field is transition `i`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Number of transitions.
    pub len: usize,
    /// Observations, `[len, obs_dim]`.
    pub obs: Vec<f32>,
    /// Actions, `[len, action_dim]`.
    pub action: Vec<f32>,
    /// Rewards, `[len]`.
    pub reward: Vec<f32>,
    /// Next observations, `[len, obs_dim]`.
    pub next_obs: Vec<f32>,
    /// 1.0 where the next state is terminal, else 0.0, `[len]`.
    pub terminated: Vec<f32>,
    /// 1.0 where the episode was truncated, else 0.0, `[len]` (kept for logging; the target
    /// bootstraps through it).
    pub truncated: Vec<f32>,
}

/// A fixed-capacity ring of transitions.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    action_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    truncated: Vec<f32>,
}

/// Largest replay buffer a config may ask for, bytes (8 GiB): it is allocated up front, and an
/// allocation beyond the machine's memory would abort instead of failing with a message.
pub const MAX_REPLAY_BYTES: u64 = 8 << 30;

// A checkpoint holds the replay buffer plus the networks: the bundle reader must accept it.
const _: () = assert!(MAX_REPLAY_BYTES + (2 << 30) <= crate::io::MAX_BUNDLE_BYTES);

/// Bytes a buffer of `capacity` transitions takes: per row two observations, the action, the
/// reward and the two done flags, as `f32`; `None` on overflow. The one formula the buffer and
/// the config's memory check both use.
pub fn replay_bytes(capacity: usize, obs_dim: usize, action_dim: usize) -> Option<u64> {
    let floats_per_row = (obs_dim as u64).checked_mul(2)?.checked_add(action_dim as u64)?.checked_add(3)?;
    floats_per_row.checked_mul(4)?.checked_mul(capacity as u64)
}

impl ReplayBuffer {
    /// An empty buffer holding up to `capacity` transitions. Memory is allocated up front
    /// (zeroed pages, so the OS commits it as rows are written).
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize) -> Result<Self> {
        if capacity == 0 || obs_dim == 0 || action_dim == 0 {
            return Err(Error::Usage(format!(
                "replay buffer needs a positive capacity, obs_dim and action_dim (got {capacity}, \
                 {obs_dim}, {action_dim})"
            )));
        }
        let bytes = replay_bytes(capacity, obs_dim, action_dim).filter(|&b| b <= MAX_REPLAY_BYTES);
        if bytes.is_none() {
            return Err(Error::Usage(format!(
                "a replay buffer of {capacity} transitions of obs_dim {obs_dim} needs more than the {} GiB \
                 allowed (rl::replay::MAX_REPLAY_BYTES)",
                MAX_REPLAY_BYTES >> 30
            )));
        }
        Ok(Self {
            obs_dim,
            action_dim,
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            action: vec![0.0; capacity * action_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![0.0; capacity],
            truncated: vec![0.0; capacity],
        })
    }

    /// Stored transitions (at most the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Largest number of transitions kept.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action length.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Stores `t`, overwriting the oldest transition once full. Fails if a slice has the
    /// wrong length.
    pub fn push(&mut self, t: &Transition<'_>) -> Result<()> {
        if t.obs.len() != self.obs_dim || t.next_obs.len() != self.obs_dim || t.action.len() != self.action_dim {
            return Err(Error::Usage(format!(
                "transition of obs {} / next_obs {} / action {} values pushed into a replay buffer \
                 of obs_dim {} and action_dim {}",
                t.obs.len(),
                t.next_obs.len(),
                t.action.len(),
                self.obs_dim,
                self.action_dim
            )));
        }
        let i = self.next;
        let (o, a) = (self.obs_dim, self.action_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(t.obs);
        self.action[i * a..(i + 1) * a].copy_from_slice(t.action);
        self.reward[i] = t.reward;
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(t.next_obs);
        self.terminated[i] = f32::from(u8::from(t.terminated));
        self.truncated[i] = f32::from(u8::from(t.truncated));
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// The row the next [`push`](Self::push) writes.
    pub fn next_row(&self) -> usize {
        self.next
    }

    /// The row written `stride` pushes after `row`, if it is written yet. With `n` environments
    /// pushing one transition each per step in a fixed order, `stride = n` is the same
    /// environment's next transition (n-step returns read it).
    pub fn later_row(&self, row: usize, stride: usize) -> Option<usize> {
        if row >= self.len || stride >= self.capacity {
            return None;
        }
        // Pushes since `row` was written, less one.
        let age = (self.next + self.capacity - 1 - row) % self.capacity;
        (age >= stride).then(|| (row + stride) % self.capacity)
    }

    /// The transition in row `i` (row order, not age order), or `None` past `len`.
    pub fn get(&self, i: usize) -> Option<Transition<'_>> {
        if i >= self.len {
            return None;
        }
        let (o, a) = (self.obs_dim, self.action_dim);
        Some(Transition {
            obs: &self.obs[i * o..(i + 1) * o],
            action: &self.action[i * a..(i + 1) * a],
            reward: self.reward[i],
            next_obs: &self.next_obs[i * o..(i + 1) * o],
            terminated: self.terminated[i] != 0.0,
            truncated: self.truncated[i] != 0.0,
        })
    }

    /// `batch` transitions drawn uniformly with replacement. Fails on an empty buffer.
    pub fn sample(&self, rng: &mut impl Rng, batch: usize) -> Result<Batch> {
        let mut out = Batch::default();
        self.sample_into(rng, batch, &mut out)?;
        Ok(out)
    }

    /// Like [`sample`](Self::sample), reusing `out`'s allocations.
    pub fn sample_into(&self, rng: &mut impl Rng, batch: usize, out: &mut Batch) -> Result<()> {
        if self.len == 0 {
            return Err(Error::internal("cannot sample from an empty replay buffer"));
        }
        let (o, a) = (self.obs_dim, self.action_dim);
        out.len = batch;
        for v in
            [&mut out.obs, &mut out.action, &mut out.reward, &mut out.next_obs, &mut out.terminated, &mut out.truncated]
        {
            v.clear();
        }
        for _ in 0..batch {
            let i = rng.random_range(0..self.len);
            out.obs.extend_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.action.extend_from_slice(&self.action[i * a..(i + 1) * a]);
            out.reward.push(self.reward[i]);
            out.next_obs.extend_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.terminated.push(self.terminated[i]);
            out.truncated.push(self.truncated[i]);
        }
        Ok(())
    }

    /// The whole buffer as bytes (layout in the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let (o, a, n) = (self.obs_dim, self.action_dim, self.len);
        let floats = n * (2 * o + a + 3);
        let mut out = Vec::with_capacity(HEADER_LEN + 4 * floats);
        out.extend_from_slice(MAGIC);
        for v in [FORMAT_VERSION, o as u32, a as u32, 0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [self.capacity, self.len, self.next] {
            out.extend_from_slice(&(v as u64).to_le_bytes());
        }
        let arrays: [&[f32]; 6] = [
            &self.obs[..n * o],
            &self.action[..n * a],
            &self.reward[..n],
            &self.next_obs[..n * o],
            &self.terminated[..n],
            &self.truncated[..n],
        ];
        for arr in arrays {
            for v in arr {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    /// Rebuilds a buffer written by [`to_bytes`](Self::to_bytes). `origin` names the file in
    /// errors. Every length is checked against the header before anything is allocated.
    pub fn from_bytes(bytes: &[u8], origin: &Path) -> Result<Self> {
        let bad = |msg: String| Error::checkpoint(origin, format!("replay buffer: {msg}"));
        if bytes.len() < HEADER_LEN || &bytes[..16] != MAGIC {
            return Err(bad("not a replay buffer (bad magic or shorter than its header)".into()));
        }
        let u32_at = |k: usize| u32::from_le_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
        let u64_at = |k: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[k..k + 8]);
            u64::from_le_bytes(b)
        };
        let version = u32_at(16);
        if version != FORMAT_VERSION {
            return Err(bad(format!("format version {version}, this build reads {FORMAT_VERSION}")));
        }
        let (o, a) = (u32_at(20) as usize, u32_at(24) as usize);
        let (cap, len, next) = (u64_at(32), u64_at(40), u64_at(48));
        let (cap, len, next) = (
            usize::try_from(cap).map_err(|_| bad(format!("capacity {cap} too large")))?,
            usize::try_from(len).map_err(|_| bad(format!("len {len} too large")))?,
            usize::try_from(next).map_err(|_| bad(format!("position {next} too large")))?,
        );
        if o == 0 || a == 0 || cap == 0 || len > cap || next >= cap || (len < cap && next != len) {
            return Err(bad(format!(
                "inconsistent header: obs_dim {o}, action_dim {a}, capacity {cap}, len {len}, \
                 position {next}"
            )));
        }
        let floats = len.checked_mul(2 * o + a + 3).ok_or_else(|| bad("sizes overflow".into()))?;
        if replay_bytes(cap, o, a).is_none_or(|b| b > MAX_REPLAY_BYTES) {
            return Err(bad(format!(
                "capacity {cap} of obs_dim {o} would need more than the {} GiB allowed (rl::replay::MAX_REPLAY_BYTES)",
                MAX_REPLAY_BYTES >> 30
            )));
        }
        let expected = HEADER_LEN + 4 * floats;
        if bytes.len() != expected {
            return Err(bad(format!(
                "{} bytes, but its header (len {len}, obs_dim {o}, action_dim {a}) needs \
                 {expected}: the part is truncated or damaged",
                bytes.len()
            )));
        }
        let mut buf = Self::new(cap, o, a).map_err(|e| bad(e.to_string()))?;
        let mut cursor = HEADER_LEN;
        let mut fill = |dst: &mut [f32]| {
            let n = dst.len();
            for (d, chunk) in dst.iter_mut().zip(bytes[cursor..cursor + 4 * n].chunks_exact(4)) {
                *d = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
            }
            cursor += 4 * n;
        };
        fill(&mut buf.obs[..len * o]);
        fill(&mut buf.action[..len * a]);
        fill(&mut buf.reward[..len]);
        fill(&mut buf.next_obs[..len * o]);
        fill(&mut buf.terminated[..len]);
        fill(&mut buf.truncated[..len]);
        buf.len = len;
        buf.next = next;
        Ok(buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Pushes a transition whose every value encodes `k`, so rows can be identified.
    fn push_k(buf: &mut ReplayBuffer, k: usize) {
        let v = k as f32;
        let obs = [v, v];
        let next = [v + 0.5, v + 0.5];
        let action = [v / 100.0, -v / 100.0];
        buf.push(&Transition {
            obs: &obs,
            action: &action,
            reward: v,
            next_obs: &next,
            terminated: k.is_multiple_of(3),
            truncated: k % 3 == 1,
        })
        .unwrap();
    }

    #[test]
    fn ring_wraps_around_and_overwrites_the_oldest() {
        let mut buf = ReplayBuffer::new(4, 2, 2).unwrap();
        for k in 0..6 {
            push_k(&mut buf, k);
        }
        assert_eq!(buf.len(), 4);
        // Rows 0 and 1 were overwritten by transitions 4 and 5; rows 2, 3 still hold 2, 3.
        let rewards: Vec<f32> = (0..4).map(|i| buf.get(i).unwrap().reward).collect();
        assert_eq!(rewards, [4.0, 5.0, 2.0, 3.0]);
        assert_eq!(buf.get(0).unwrap().next_obs, [4.5, 4.5]);
        assert!(buf.get(4).is_none());
    }

    #[test]
    fn samples_only_filled_rows_and_keeps_flags_apart() {
        let mut buf = ReplayBuffer::new(100, 2, 2).unwrap();
        for k in 1..=7 {
            push_k(&mut buf, k);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let b = buf.sample(&mut rng, 500).unwrap();
        assert_eq!((b.len, b.obs.len(), b.action.len(), b.reward.len()), (500, 1000, 1000, 500));
        for i in 0..b.len {
            let k = b.reward[i] as usize;
            assert!((1..=7).contains(&k), "sampled an unfilled row (reward {k})");
            assert_eq!(b.obs[2 * i], k as f32);
            assert_eq!(b.next_obs[2 * i + 1], k as f32 + 0.5);
            assert_eq!(b.terminated[i], f32::from(u8::from(k.is_multiple_of(3))));
            assert_eq!(b.truncated[i], f32::from(u8::from(k % 3 == 1)));
        }
        // Both kinds of ending occur, never in the same row.
        assert!(b.terminated.iter().zip(&b.truncated).all(|(t, u)| t * u == 0.0));
        assert!(b.terminated.contains(&1.0) && b.truncated.contains(&1.0));
        // Seeded: the same RNG state gives the same batch.
        assert_eq!(b, buf.sample(&mut ChaCha8Rng::seed_from_u64(3), 500).unwrap());
        assert!(ReplayBuffer::new(5, 2, 2).unwrap().sample(&mut rng, 1).is_err());
        let t = Transition {
            obs: &[0.0],
            action: &[0.0, 0.0],
            reward: 0.0,
            next_obs: &[0.0, 0.0],
            terminated: false,
            truncated: false,
        };
        assert!(buf.push(&t).is_err());
    }

    #[test]
    fn bytes_round_trip_and_refuse_damage() {
        let origin = Path::new("run/replay.bin");
        for n in [0, 3, 9] {
            let mut buf = ReplayBuffer::new(5, 2, 2).unwrap();
            for k in 0..n {
                push_k(&mut buf, k);
            }
            let bytes = buf.to_bytes();
            let back = ReplayBuffer::from_bytes(&bytes, origin).unwrap();
            assert_eq!(back, buf);
            let err = ReplayBuffer::from_bytes(&bytes[..bytes.len() - 1], origin).unwrap_err();
            assert!(matches!(err, Error::Checkpoint { .. }), "{err}");
            assert!(err.to_string().contains("run/replay.bin"), "{err}");
        }
        assert!(ReplayBuffer::from_bytes(b"short", origin).is_err());
    }

    /// Regression: a header claiming a capacity whose arrays overflow `usize` (or exceed the
    /// memory limit) made `new` allocate a wrapped, tiny size and the fill panic on a slice.
    #[test]
    fn huge_capacity_in_a_header_is_refused_not_allocated() {
        let origin = Path::new("run/replay.bin");
        let mut buf = ReplayBuffer::new(4, 2, 2).unwrap();
        push_k(&mut buf, 1);
        let bytes = buf.to_bytes();
        for cap in [1u64 << 62, 1 << 40, u64::MAX] {
            let mut crafted = bytes.clone();
            crafted[32..40].copy_from_slice(&cap.to_le_bytes());
            let err = ReplayBuffer::from_bytes(&crafted, origin).unwrap_err().to_string();
            assert!(err.contains("run/replay.bin") && err.contains(&format!("capacity {cap}")), "{err}");
        }
        assert!(ReplayBuffer::new(usize::MAX / 2, 11, 2).is_err());
    }
}
