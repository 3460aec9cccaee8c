//! Moving circular obstacles (the Dynamic map): random walks at constant speed that bounce
//! off walls and each other. They do not avoid the robot, so they can hit it.

use rand::Rng;
use rand_distr::StandardNormal;

use super::lidar::Circle;
use super::map::OccupancyMap;

/// Settings of the moving obstacles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleConfig {
    /// How many.
    pub count: usize,
    /// Radius (m).
    pub radius: f64,
    /// Largest speed (m/s); each obstacle draws its speed from [0.5, 1] x this.
    pub max_speed: f64,
    /// Std of the heading change per step (rad).
    pub turn_std: f64,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            count: 0,
            radius: 0.3,
            max_speed: 0.3,
            turn_std: 0.3,
        }
    }
}

/// One moving obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingObstacle {
    /// Its current disk.
    pub circle: Circle,
    /// Heading (rad).
    pub heading: f64,
    /// Speed (m/s).
    pub speed: f64,
}

/// Advances every obstacle by `dt`; a move into a wall or another obstacle is refused and
/// the obstacle picks a fresh random heading instead.
pub fn step_obstacles<R: Rng>(
    obs: &mut [MovingObstacle],
    circles: &mut [Circle],
    map: &OccupancyMap,
    cfg: &ObstacleConfig,
    dt: f64,
    rng: &mut R,
) {
    for i in 0..obs.len() {
        let n: f64 = rng.sample(StandardNormal);
        obs[i].heading += cfg.turn_std * n;
        let o = obs[i];
        let nx = o.circle.x + o.speed * dt * o.heading.cos();
        let ny = o.circle.y + o.speed * dt * o.heading.sin();
        let hits_wall = map.disk_collides(nx, ny, o.circle.r);
        let hits_other = obs.iter().enumerate().any(|(j, p)| {
            j != i && {
                let (ex, ey) = (p.circle.x - nx, p.circle.y - ny);
                ex * ex + ey * ey < (p.circle.r + o.circle.r).powi(2)
            }
        });
        if hits_wall || hits_other {
            obs[i].heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        } else {
            obs[i].circle.x = nx;
            obs[i].circle.y = ny;
        }
        circles[i] = obs[i].circle;
    }
}
