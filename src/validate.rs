//! Range checks for configuration sections, and the [`Validate`] trait they implement.
//!
//! A leaf: every config section (robot, lidar, env, agent, planners, ...) imports these, and
//! these import only the error type, so no section depends on the experiment file that
//! composes them ([`crate::config`]).

use crate::error::FieldError;

/// A configuration section that can check its own ranges and cross-field rules.
pub trait Validate {
    /// Returns the first problem found, with its full dotted key.
    fn validate(&self) -> Result<(), FieldError>;
}

/// Fails unless `value` is finite and strictly positive.
pub fn positive(key: &str, value: f64) -> Result<(), FieldError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(key, value, "must be a finite number greater than 0"))
    }
}

/// Fails unless `value` is finite and at least 0.
pub fn non_negative(key: &str, value: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(key, value, "must be a finite number of at least 0"))
    }
}

/// Fails unless `lo <= value <= hi`.
pub fn in_range(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(FieldError::new(key, value, format!("must be between {lo} and {hi}")))
    }
}

/// Fails unless the integer `value` is within `lo..=hi`.
pub fn count_in_range(key: &str, value: usize, lo: usize, hi: usize) -> Result<(), FieldError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else if value < lo {
        Err(FieldError::new(key, value, format!("must be at least {lo}")))
    } else {
        Err(FieldError::new(key, value, format!("must be at most {hi}")))
    }
}
