//! Seeding: every random stream of a run is derived from the one master seed in the config.
//!
//! Streams are named (`"scenario"`, `"noise"`, ...) and indexed (environment number), so adding
//! a stream or an environment never shifts the numbers another stream draws. The generator is
//! ChaCha8: fast, portable (same numbers on every machine) and serialisable for exact resume.

use rand::SeedableRng;

/// The generator used for every stream.
pub type StreamRng = rand_chacha::ChaCha8Rng;

/// SplitMix64 finaliser: a bijective mix so nearby inputs give unrelated outputs.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a hash of a stream name (stable across Rust versions, unlike `DefaultHasher`).
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The seed of stream `name`, number `index`, under `master`.
pub fn derive_seed(master: u64, name: &str, index: u64) -> u64 {
    mix(mix(master ^ name_hash(name)).wrapping_add(index))
}

/// A generator for stream `name`, number `index`, under `master`.
pub fn stream(master: u64, name: &str, index: u64) -> StreamRng {
    StreamRng::seed_from_u64(derive_seed(master, name, index))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(1, "scenario", 0).random();
        assert_eq!(a, stream(1, "scenario", 0).random::<u64>());
        assert_ne!(a, stream(1, "scenario", 1).random::<u64>());
        assert_ne!(a, stream(1, "noise", 0).random::<u64>());
        assert_ne!(a, stream(2, "scenario", 0).random::<u64>());
    }
}
