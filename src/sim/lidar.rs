//! A planar lidar: beams spread evenly around the heading, exact ray casts against the world.
//!
//! Defaults follow the paper (section V) and MathWorks' example behind it: 7 beams over
//! [-3*pi/8, 3*pi/8] (about +-1.178 rad, pi/8 apart), readings clipped to [0.2, 3.0] m, and a
//! beam that hits nothing reads the maximum range.
//!
//! A beam may read the nearest of several rays spread over its sector (`rays_per_beam`):
//! real lidars cast hundreds of rays and navigation stacks pool them into a few bins by their
//! minimum, so an obstacle narrower than the gap between two beams still shows. With one ray a
//! beam (the default) a 0.15 m post falls between beams 10 degrees apart beyond 0.9 m.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real};
use crate::sim::robot::Pose;
use crate::sim::world::World;
use crate::validate::{self, Validate};

/// A beam reading within this of the maximum range counts as "nothing hit", metres: a miss
/// reads exactly the maximum range.
pub const MISS_TOLERANCE: Real = 1e-9;

/// Most beams a scan may have: beyond this the observation would dwarf everything else.
pub const MAX_BEAMS: usize = 1_024;

/// Most rays one beam may pool: beyond this a scan costs more than the rest of a step.
pub const MAX_RAYS_PER_BEAM: usize = 64;

/// `[lidar]`: beam layout, range limits and noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    /// Number of beams (paper: 7).
    pub beams: usize,
    /// Beams span [-half_angle, +half_angle] around the heading, radians (paper: 1.178).
    pub half_angle: Real,
    /// Readings below this are reported as this, metres (paper: 0.2).
    pub min_range: Real,
    /// Maximum range; a beam that hits nothing reads this, metres (paper: 3.0).
    pub max_range: Real,
    /// Standard deviation of additive Gaussian range noise, metres (0 = exact).
    pub noise_std: Real,
    /// Seed of the noise stream, kept apart from every other random stream.
    pub noise_seed: u64,
    /// Rays cast per beam, spread evenly over the beam's sector (the angle between two
    /// neighbouring beams); the beam reads the nearest (paper: 1, the ray at its centre).
    pub rays_per_beam: usize,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            beams: 7,
            half_angle: 1.178,
            min_range: 0.2,
            max_range: 3.0,
            noise_std: 0.0,
            noise_seed: 0,
            rays_per_beam: 1,
        }
    }
}

impl Validate for LidarConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("lidar.beams", self.beams, 1, MAX_BEAMS)?;
        validate::in_range("lidar.half_angle", self.half_angle, 0.0, std::f64::consts::PI)?;
        validate::in_range("lidar.min_range", self.min_range, 0.0, 1e3)?;
        validate::in_range("lidar.max_range", self.max_range, 1e-3, 1e4)?;
        if self.max_range <= self.min_range {
            return Err(FieldError::new(
                "lidar.max_range",
                self.max_range,
                format!("must be greater than lidar.min_range ({})", self.min_range),
            ));
        }
        validate::in_range("lidar.noise_std", self.noise_std, 0.0, 10.0)?;
        validate::count_in_range("lidar.rays_per_beam", self.rays_per_beam, 1, MAX_RAYS_PER_BEAM)?;
        Ok(())
    }
}

/// The angles of the rays each beam pools: `per_beam` rays at the centres of equal slices of
/// the beam's sector, so sectors tile the field of view without overlap. One ray a beam is
/// the beam's own angle, exactly (the paper's scan, bit for bit).
fn ray_angles(angles: &[Real], half_angle: Real, per_beam: usize) -> Vec<Real> {
    if per_beam == 1 {
        return angles.to_vec();
    }
    let sector = if angles.len() > 1 { 2.0 * half_angle / (angles.len() - 1) as Real } else { 2.0 * half_angle };
    let slice = sector / per_beam as Real;
    angles.iter().flat_map(|a| (0..per_beam).map(move |k| a - 0.5 * sector + (k as Real + 0.5) * slice)).collect()
}

/// A lidar with its beam angles precomputed (relative to the heading, radians).
#[derive(Debug, Clone, PartialEq)]
pub struct Lidar {
    /// The configuration it was built from.
    pub config: LidarConfig,
    angles: Vec<Real>,
    /// `rays_per_beam` ray angles a beam, beam after beam (equal to `angles` with one ray).
    rays: Vec<Real>,
}

impl Lidar {
    /// A lidar from a (validated) configuration.
    pub fn new(config: LidarConfig) -> Self {
        let n = config.beams;
        let angles = if n == 1 {
            vec![0.0]
        } else {
            let step = 2.0 * config.half_angle / (n - 1) as Real;
            (0..n).map(|i| -config.half_angle + i as Real * step).collect()
        };
        let rays = ray_angles(&angles, config.half_angle, config.rays_per_beam.max(1));
        Self { config, angles, rays }
    }

    /// Beam angles relative to the heading, radians, from right (negative) to left.
    pub fn angles(&self) -> &[Real] {
        &self.angles
    }

    /// Number of beams.
    pub fn beams(&self) -> usize {
        self.angles.len()
    }

    /// Noise-free scan from `pose` into `out` (one range per beam, metres, clipped).
    ///
    /// # Panics
    /// If `out.len()` differs from the number of beams (a programming error, not user input).
    pub fn scan_into(&self, world: &World, pose: &Pose, out: &mut [Real]) {
        assert_eq!(out.len(), self.angles.len(), "scan buffer has the wrong length");
        let origin = pose.position();
        let (lo, hi) = (self.config.min_range, self.config.max_range);
        let per_beam = self.rays.len() / self.angles.len();
        for (r, rays) in out.iter_mut().zip(self.rays.chunks_exact(per_beam)) {
            let hit =
                rays.iter().map(|a| world.cast_ray(&origin, pose.theta + a, hi).unwrap_or(hi)).fold(hi, Real::min);
            *r = hit.clamp(lo, hi);
        }
    }

    /// Where the beams of `ranges`, a scan taken from `pose`, hit something: one point per
    /// beam that ended before the maximum range (within [`MISS_TOLERANCE`]; a non-finite range
    /// is no hit), in beam order. What DWA remembers and a replan adds to the map.
    pub fn hits<'a>(&'a self, pose: &'a Pose, ranges: &'a [Real]) -> impl Iterator<Item = Point> + 'a {
        let max = self.config.max_range - MISS_TOLERANCE;
        ranges.iter().zip(&self.angles).filter(move |(r, _)| r.is_finite() && **r < max).map(|(r, a)| {
            let (s, c) = (pose.theta + a).sin_cos();
            Point::new(pose.x + r * c, pose.y + r * s)
        })
    }

    /// Noise-free scan from `pose`.
    pub fn scan(&self, world: &World, pose: &Pose) -> Vec<Real> {
        let mut out = vec![0.0; self.angles.len()];
        self.scan_into(world, pose, &mut out);
        out
    }

    /// Adds the configured Gaussian noise to a scan and clips again; a no-op when
    /// `noise_std` is 0, so noise-free runs draw nothing from `rng`.
    pub fn add_noise<R: Rng + ?Sized>(&self, ranges: &mut [Real], rng: &mut R) {
        if self.config.noise_std <= 0.0 {
            return;
        }
        let Ok(normal) = Normal::new(0.0, self.config.noise_std) else { return };
        let (lo, hi) = (self.config.min_range, self.config.max_range);
        for r in ranges.iter_mut() {
            *r = (*r + normal.sample(rng)).clamp(lo, hi);
        }
    }
}
