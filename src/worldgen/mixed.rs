//! `mixed`: the office of [`super::rooms`] with forest clutter (furniture) inside its rooms.
//!
//! Reads what `rooms` reads plus `density`, the fraction of each room's floor the clutter
//! covers. Clutter keeps [`DOOR_CLEARANCE`] from every door centre, the start and the goal,
//! so doors are never plugged outright; whether a path remains is still checked, like every
//! kind.

use rand::Rng;

use crate::sim::geometry::Real;

use super::{Draft, GenParams, forest, rooms};

/// Free radius kept round each door centre, the start and the goal, metres (the forest's
/// clearing).
pub const DOOR_CLEARANCE: Real = forest::CLEARING_RADIUS;

/// An office with clutter.
pub fn build<R: Rng + ?Sized>(p: &GenParams, rng: &mut R) -> Draft {
    let layout = rooms::layout(p, rng);
    let mut draft = layout.draft;
    let mut keep_clear = layout.doors.clone();
    keep_clear.push(draft.start);
    keep_clear.push(draft.goal);
    for room in &layout.rooms {
        draft.obstacles.extend(forest::scatter(rng, *room, p.density, &keep_clear, DOOR_CLEARANCE));
    }
    draft
}
