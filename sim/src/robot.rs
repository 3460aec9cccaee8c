//! The robot: a disk with unicycle kinematics (docs/design.md §1).

/// Position (m) and heading (rad, CCW from +x) in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Pose {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, wrapped to (-pi, pi].
    pub theta: f64,
}

/// Physical limits of the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotConfig {
    /// Disk radius (m).
    pub radius: f64,
    /// Largest forward speed (m/s); the smallest is 0.
    pub v_max: f64,
    /// Largest turn rate magnitude (rad/s).
    pub w_max: f64,
    /// Control period (s).
    pub dt: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            radius: 0.3,
            v_max: 0.5,
            w_max: 1.0,
            dt: 0.1,
        }
    }
}

impl RobotConfig {
    /// Clamps `[v, w]` into the limits (inputs must be finite).
    pub fn clamp(&self, v: f64, w: f64) -> (f64, f64) {
        (v.clamp(0.0, self.v_max), w.clamp(-self.w_max, self.w_max))
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = a % t;
    if r > std::f64::consts::PI {
        r -= t;
    } else if r <= -std::f64::consts::PI {
        r += t;
    }
    r
}

impl Pose {
    /// Exact unicycle motion for `dt` at constant `(v, w)` (an arc, or a line when w = 0).
    pub fn integrate(&self, v: f64, w: f64, dt: f64) -> Pose {
        let th1 = self.theta + w * dt;
        let (x, y) = if w.abs() < 1e-9 {
            (
                self.x + v * dt * self.theta.cos(),
                self.y + v * dt * self.theta.sin(),
            )
        } else {
            (
                self.x + v / w * (th1.sin() - self.theta.sin()),
                self.y - v / w * (th1.cos() - self.theta.cos()),
            )
        };
        Pose {
            x,
            y,
            theta: wrap_angle(th1),
        }
    }
}
