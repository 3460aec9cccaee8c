//! Scan input: preprocessing of a beam array and resampling of a ROS-style LaserScan.

use crate::error::Error;

/// A ROS `sensor_msgs/LaserScan`-style scan (angles in radians, ranges in metres).
///
/// REP 117 semantics: `+inf` = no return, `-inf` = too close to measure, NaN = invalid.
/// Finite values outside `[range_min, range_max]` are invalid too.
#[derive(Clone, Copy, Debug)]
pub struct LaserScan<'s> {
    /// Angle of the first range, counter-clockwise from the robot's heading.
    pub angle_min: f32,
    /// Angle between consecutive ranges (may be negative for clockwise scanners).
    pub angle_increment: f32,
    /// Measured ranges; any count, covering any angular span (less than 360 degrees is fine).
    pub ranges: &'s [f32],
    /// Smallest valid range.
    pub range_min: f32,
    /// Largest valid range.
    pub range_max: f32,
}

impl LaserScan<'_> {
    /// Resamples into `out.len()` equal bins over the full circle, bin `b` centred on
    /// `b * 360 / out.len()` degrees (beam `i` at `i` degrees for 360 bins).
    ///
    /// Each bin gets the minimum of its readings: a finite range inside `[range_min,
    /// range_max]`, `-inf` (a return at 0 m) or `+inf` (no return within range, which the
    /// policy maps to the maximum range and the mapper to free space out to it). NaN and
    /// finite ranges outside the limits are no reading. A bin without any reading (no beam
    /// points into it, as behind a 270-degree scanner, or all of its beams were invalid) gets
    /// NaN: unknown, which the policy reads as an invalid beam (scan channel 0, see
    /// [`observe`]) and the mapper skips (nothing cleared or marked along it). Errors when the
    /// angles are not finite, the increment is zero (every beam at one angle) or `out` is
    /// empty.
    pub fn resample(&self, out: &mut [f32]) -> Result<(), Error> {
        if !self.angle_min.is_finite()
            || !self.angle_increment.is_finite()
            || self.angle_increment == 0.0
            || out.is_empty()
        {
            return Err(Error::BadLaserScan);
        }
        out.fill(f32::NAN);
        let bins = out.len();
        let per_rad = bins as f32 / core::f32::consts::TAU;
        for (i, &r) in self.ranges.iter().enumerate() {
            let value = if r == f32::NEG_INFINITY {
                0.0
            } else if r == f32::INFINITY
                || (r.is_finite() && r >= self.range_min && r <= self.range_max)
            {
                r
            } else {
                continue;
            };
            let theta = self.angle_min + i as f32 * self.angle_increment;
            if !theta.is_finite() {
                continue;
            }
            // Position in bins, wrapped into [0, bins); `as` saturates so huge angles are safe.
            let pos = libm::roundf(libm::fmodf(theta * per_rad, bins as f32));
            let pos = if pos < 0.0 { pos + bins as f32 } else { pos };
            let b = (pos as usize) % bins;
            if let Some(o) = out.get_mut(b) {
                // NaN marks a bin without a reading yet.
                *o = if o.is_nan() { value } else { o.min(value) };
            }
        }
        Ok(())
    }
}

/// Observation of one beam: `clamp(r, 0, max_range) / max_range`, NaN and `-inf` -> 0,
/// `+inf` -> 1 (docs/design.md §4, REP 117).
#[inline]
pub fn observe(r: f32, max_range: f32) -> f32 {
    if r.is_nan() {
        0.0
    } else {
        r.max(0.0).min(max_range) / max_range
    }
}
