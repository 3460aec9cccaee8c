//! The collision shield: caps the forward speed so that the robot's disk stops short of
//! anything in the straight lane it sweeps ahead. It reads the scan exactly as the encoder
//! does (channel 0, `clamp(r, 0, max_range) / max_range`, NaN and `-inf` as 0 m: an
//! invalid beam in the lane counts as an obstacle) and only ever lowers `v`; `w` is left
//! alone, so the robot can always turn away on the spot.
//!
//! With `free` the distance ahead (along the heading) to the nearest return whose lateral
//! offset is below [`LANE`], the speed limit is `v_max * clamp((free - STOP) / (SLOW -
//! STOP), 0, 1)`. Models with [`crate::Arch::shield`] apply it inside every step, before the
//! GRU reads the action, and the trainer applies the same function to every action it
//! collects, so the world model learns the dynamics the robot has.

use crate::arch::Arch;

/// Half-width (m) of the lane checked ahead: the robot's radius (0.3 m) plus a margin.
pub const LANE: f32 = 0.34;
/// Free length (m) of the lane at which the forward speed is capped to 0.
pub const STOP: f32 = 0.4;
/// Free length (m) of the lane from which the forward speed is not capped.
pub const SLOW: f32 = 1.0;

/// Distance (m) ahead to the nearest return inside the lane, `f32::INFINITY` when the lane
/// is empty. `obs` holds the normalised scan (beam `i` at `i * 2 pi / len` CCW).
pub fn lane_free(obs: &[f32], max_range: f32) -> f32 {
    let n = obs.len();
    let mut free = f32::INFINITY;
    for (i, &o) in obs.iter().enumerate() {
        // Beams behind the robot cannot be in the lane ahead.
        let a = i as f32 * (core::f32::consts::TAU / n as f32);
        let (s, c) = (libm::sinf(a), libm::cosf(a));
        if c <= 0.0 {
            continue;
        }
        let r = o * max_range;
        let (x, y) = (r * c, r * s);
        if libm::fabsf(y) < LANE && x < free {
            free = x;
        }
    }
    free
}

/// `a` (the actor's normalised `[v, w]` in `[-1, 1]^2`) with the forward speed capped by
/// the shield; `obs` is the normalised scan the step read.
pub fn apply(obs: &[f32], a: [f32; 2], arch: &Arch) -> [f32; 2] {
    let free = lane_free(obs, arch.max_range);
    let cap = ((free - STOP) / (SLOW - STOP)).clamp(0.0, 1.0);
    // v = (a0 + 1) / 2 * v_max, capped at cap * v_max: a0 <= 2 cap - 1.
    let a0 = a[0].min(2.0 * cap - 1.0);
    [a0, a[1]]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan_with(front: f32) -> [f32; 360] {
        let mut o = [1.0f32; 360];
        for d in 0..10 {
            o[d] = front / 5.0;
            o[359 - d] = front / 5.0;
        }
        o
    }

    #[test]
    fn caps_forward_speed_only_near_obstacles_ahead() {
        let a = Arch::PAPER;
        assert_eq!(apply(&[1.0; 360], [1.0, 0.3], &a), [1.0, 0.3]);
        assert_eq!(apply(&scan_with(0.3), [1.0, 0.3], &a), [-1.0, 0.3]);
        let mid = apply(&scan_with(0.7), [1.0, -0.2], &a);
        // The nearest in-lane return is the -10-degree beam (359 - 9): x = 0.7 cos 10 deg.
        let want = 2.0 * (0.7 * 10f32.to_radians().cos() - STOP) / (SLOW - STOP) - 1.0;
        assert!((mid[0] - want).abs() < 1e-4, "{mid:?} vs {want}");
        assert_eq!(mid[1], -0.2);
        // A wall beside the robot (90 degrees, 0.35 m) is outside the lane.
        let mut side = [1.0f32; 360];
        side[90] = 0.35 / 5.0;
        assert_eq!(apply(&side, [1.0, 0.0], &a), [1.0, 0.0]);
        // Never raises the speed.
        assert_eq!(apply(&[1.0; 360], [-0.5, 0.0], &a), [-0.5, 0.0]);
        // An invalid beam ahead (read as 0 m) stops the robot.
        let mut nan = [1.0f32; 360];
        nan[0] = 0.0;
        assert_eq!(apply(&nan, [1.0, 0.0], &a)[0], -1.0);
    }
}
