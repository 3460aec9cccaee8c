//! One environment, Gymnasium style: `reset(seed) -> obs`, `step(action) -> Step`.
//!
//! Order inside `step`: validate and clamp the action, add actuator noise, move the
//! obstacles, move the robot (exact unicycle arc), check collision at the new pose, scan
//! (marking explored cells), compute the reward, then termination (collision) and
//! truncation (`max_steps`). Two seeded streams derive from the episode seed: one for the
//! world (start pose, obstacles), one for perturbations, so changing a noise level keeps the
//! same start pose.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::explored::ExploredGrid;
use super::lidar::{Circle, Scan, MAX_RANGE, NUM_BEAMS};
use super::map::OccupancyMap;
use super::obstacles::{step_obstacles, MovingObstacle, ObstacleConfig};
use super::reward::RewardTerms;
use super::robot::{Pose, RobotConfig};
use super::robot_map::RobotMap;
use super::world::World;

/// Settings of an environment. `Default` is docs/design.md §1 without perturbations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    /// Steps after which the episode is truncated.
    pub max_steps: usize,
    /// Std (m) of Gaussian noise added to every returned range (clamped to [0, 5]).
    pub sensor_noise: f64,
    /// Std of Gaussian noise added to v (m/s) and w (rad/s) after clamping.
    pub actuator_noise: f64,
    /// Probability that a beam is masked to "no return" (5.0) in a step.
    pub occlusion: f64,
    /// Robot geometry and limits.
    pub robot: RobotConfig,
    /// Moving obstacles.
    pub obstacles: ObstacleConfig,
    /// Odometry drift: the relative error (std) of the odometry's distance and turn, drawn
    /// once per episode (a miscalibrated wheel), plus half as much white noise every step.
    /// 0 gives odometry that is the true pose in the start frame.
    pub odom_drift: f64,
    /// Run the robot's own mapper (the runtime's, `docs/mapper.md`) on every scan and
    /// odometry pose, for policies that read the map channels ([`Env::features`]).
    pub map_features: bool,
}

/// Episode length limit (steps of 0.1 s) of the paper's evaluations and of training, unless
/// a configuration or `--max-steps` says otherwise.
pub const MAX_STEPS: usize = 1000;

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            max_steps: MAX_STEPS,
            sensor_noise: 0.0,
            actuator_noise: 0.0,
            occlusion: 0.0,
            robot: RobotConfig::default(),
            obstacles: ObstacleConfig::default(),
            odom_drift: 0.0,
            map_features: false,
        }
    }
}

/// Clearance (m) the start pose keeps from anything blocked.
pub const START_CLEARANCE: f64 = 0.5;

/// Why a call failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    /// The action contains NaN or infinity.
    #[error("action [{0}, {1}] is not finite")]
    NonFiniteAction(f32, f32),
    /// `step` before the first `reset`.
    #[error("step called before reset")]
    NotReset,
    /// `step` after the episode ended, without a `reset`.
    #[error("step called after the episode ended; call reset")]
    EpisodeOver,
    /// No start pose with the required clearance was found.
    #[error("{0}: found no start pose with {START_CLEARANCE} m clearance")]
    NoStart(String),
    /// A batched step got a different number of actions than there are envs.
    #[error("got {got} actions for {expected} envs")]
    BatchSize {
        /// Number of envs.
        expected: usize,
        /// Number of actions given.
        got: usize,
    },
    /// The configuration is out of range.
    #[error("invalid env config: {0}")]
    BadConfig(String),
}

/// What a step reports besides obs and reward.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Info {
    /// Robot pose after the step.
    pub pose: Pose,
    /// The robot overlaps a wall or an obstacle.
    pub collision: bool,
    /// Smallest noise-free, unoccluded range (m) used by the proximity term.
    pub d_min: f64,
    /// Free area newly explored by this step's scan (m^2); 0 at reset by definition.
    pub d_area: f64,
    /// Reward terms (their sum is the reward).
    pub terms: RewardTerms,
    /// Explored free area so far, including the first scan (m^2).
    pub explored_m2: f64,
    /// `explored_m2` / free area of the map.
    pub coverage: f64,
    /// Steps taken in this episode.
    pub step: usize,
    /// The `[v, w]` actually applied (clamped, with actuator noise).
    pub applied: [f64; 2],
    /// The odometry pose: the robot's own estimate in the odom frame (REP 105: the start
    /// pose is the origin, heading +x), with the configured drift.
    pub odom: Pose,
}

/// Result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The scan after the step (metres, perturbed).
    pub obs: Scan,
    /// The reward.
    pub reward: f32,
    /// Ended by a collision.
    pub terminated: bool,
    /// Ended by the step limit.
    pub truncated: bool,
    /// Details.
    pub info: Info,
}

/// One simulated robot on one map.
#[derive(Debug, Clone)]
pub struct Env {
    world: Arc<World>,
    cfg: EnvConfig,
    explored: ExploredGrid,
    pose: Pose,
    obstacles: Vec<MovingObstacle>,
    circles: Vec<Circle>,
    world_rng: ChaCha8Rng,
    noise_rng: ChaCha8Rng,
    odom_rng: ChaCha8Rng,
    /// Per-episode odometry scale errors (distance, turn).
    odom_bias: [f64; 2],
    robot_map: Option<Box<RobotMap>>,
    steps: usize,
    state: State,
    ranges: [f64; NUM_BEAMS],
    skip: [bool; NUM_BEAMS],
    info: Info,
    obs: Scan,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Fresh,
    Running,
    Done,
}

impl Env {
    /// An environment on `world`; call [`Env::reset`] before stepping.
    pub fn new(world: Arc<World>, cfg: EnvConfig) -> Result<Self, EnvError> {
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !finite_nonneg(cfg.sensor_noise) || !finite_nonneg(cfg.actuator_noise) {
            return Err(EnvError::BadConfig(
                "noise std must be finite and >= 0".into(),
            ));
        }
        if !(0.0..=1.0).contains(&cfg.occlusion) {
            return Err(EnvError::BadConfig(format!(
                "occlusion must be in [0, 1], got {}",
                cfg.occlusion
            )));
        }
        if cfg.max_steps == 0 {
            return Err(EnvError::BadConfig("max_steps must be >= 1".into()));
        }
        if !(0.0..=0.5).contains(&cfg.odom_drift) {
            return Err(EnvError::BadConfig(format!(
                "odom_drift must be in [0, 0.5], got {}",
                cfg.odom_drift
            )));
        }
        let explored = world.new_explored();
        Ok(Self {
            world,
            cfg,
            explored,
            pose: Pose::default(),
            obstacles: Vec::new(),
            circles: Vec::new(),
            world_rng: ChaCha8Rng::seed_from_u64(0),
            noise_rng: ChaCha8Rng::seed_from_u64(0),
            odom_rng: ChaCha8Rng::seed_from_u64(0),
            odom_bias: [0.0; 2],
            robot_map: cfg.map_features.then(|| Box::new(RobotMap::new())),
            steps: 0,
            state: State::Fresh,
            ranges: [0.0; NUM_BEAMS],
            skip: [false; NUM_BEAMS],
            info: Info::default(),
            obs: [MAX_RANGE; NUM_BEAMS],
        })
    }

    /// Convenience: world + env for a map with the default start clearance.
    pub fn from_map(map: Arc<OccupancyMap>, cfg: EnvConfig) -> Result<Self, EnvError> {
        let world =
            World::new(map, START_CLEARANCE).map_err(|e| EnvError::NoStart(e.to_string()))?;
        Self::new(Arc::new(world), cfg)
    }

    /// Starts an episode: a random pose with 0.5 m clearance (and obstacles) drawn from
    /// `seed`, the first scan (its area earns no reward). Same seed, same episode.
    pub fn reset(&mut self, seed: u64) -> Result<Scan, EnvError> {
        self.world_rng = ChaCha8Rng::seed_from_u64(seed);
        self.world_rng.set_stream(1);
        self.noise_rng = ChaCha8Rng::seed_from_u64(seed);
        self.noise_rng.set_stream(2);
        // Odometry has a stream of its own so that drift leaves every other draw unchanged.
        self.odom_rng = ChaCha8Rng::seed_from_u64(seed);
        self.odom_rng.set_stream(3);
        let d = self.cfg.odom_drift;
        self.odom_bias = if d > 0.0 {
            let a: f64 = self.odom_rng.sample(StandardNormal);
            let b: f64 = self.odom_rng.sample(StandardNormal);
            [d * a, d * b]
        } else {
            [0.0; 2]
        };
        self.explored.clear();
        self.steps = 0;
        self.obstacles.clear();
        self.circles.clear();
        self.pose = self
            .sample_pose(START_CLEARANCE, &[])
            .ok_or_else(|| EnvError::NoStart(self.world.map().name().to_string()))?;
        let oc = self.cfg.obstacles;
        for _ in 0..oc.count {
            // Obstacles start >= 2 m from the robot and apart from each other.
            let mut keep_out: Vec<Circle> = self.circles.clone();
            keep_out.push(Circle {
                x: self.pose.x,
                y: self.pose.y,
                r: 2.0 - oc.radius,
            });
            let p = self
                .sample_pose(oc.radius + 0.05, &keep_out)
                .ok_or_else(|| EnvError::NoStart(self.world.map().name().to_string()))?;
            let speed = oc.max_speed * self.world_rng.random_range(0.5..=1.0);
            let c = Circle {
                x: p.x,
                y: p.y,
                r: oc.radius,
            };
            self.obstacles.push(MovingObstacle {
                circle: c,
                heading: p.theta,
                speed,
            });
            self.circles.push(c);
        }
        self.scan();
        let odom = Pose::default();
        if let Some(m) = self.robot_map.as_mut() {
            m.reset();
            m.observe(&self.obs, &odom);
        }
        let d_min = self.d_min();
        self.info = Info {
            pose: self.pose,
            collision: false,
            d_min,
            d_area: 0.0,
            terms: RewardTerms::default(),
            explored_m2: self.explored.explored_m2(),
            coverage: self.explored.coverage(),
            step: 0,
            applied: [0.0, 0.0],
            odom,
        };
        self.state = State::Running;
        Ok(self.obs)
    }

    /// Advances 0.1 s with action `[v, w]` (clamped to the limits).
    pub fn step(&mut self, action: [f32; 2]) -> Result<Step, EnvError> {
        if !action[0].is_finite() || !action[1].is_finite() {
            return Err(EnvError::NonFiniteAction(action[0], action[1]));
        }
        match self.state {
            State::Fresh => return Err(EnvError::NotReset),
            State::Done => return Err(EnvError::EpisodeOver),
            State::Running => {}
        }
        let rc = self.cfg.robot;
        let (mut v, mut w) = rc.clamp(action[0] as f64, action[1] as f64);
        if self.cfg.actuator_noise > 0.0 {
            let nv: f64 = self.noise_rng.sample(StandardNormal);
            let nw: f64 = self.noise_rng.sample(StandardNormal);
            (v, w) = rc.clamp(
                v + self.cfg.actuator_noise * nv,
                w + self.cfg.actuator_noise * nw,
            );
        }
        if !self.obstacles.is_empty() {
            let oc = self.cfg.obstacles;
            step_obstacles(
                &mut self.obstacles,
                &mut self.circles,
                self.world.map(),
                &oc,
                rc.dt,
                &mut self.world_rng,
            );
        }
        self.pose = self.pose.integrate(v, w, rc.dt);
        self.steps += 1;
        let collision = self.collides(self.pose.x, self.pose.y, rc.radius);
        let d_area = self.scan();
        let odom = self.odometry(v, w);
        if let Some(m) = self.robot_map.as_mut() {
            m.observe(&self.obs, &odom);
        }
        let d_min = self.d_min();
        let terms = RewardTerms::new(d_area, collision, d_min);
        let terminated = collision;
        let truncated = !terminated && self.steps >= self.cfg.max_steps;
        if terminated || truncated {
            self.state = State::Done;
        }
        self.info = Info {
            pose: self.pose,
            collision,
            d_min,
            d_area,
            terms,
            explored_m2: self.explored.explored_m2(),
            coverage: self.explored.coverage(),
            step: self.steps,
            applied: [v, w],
            odom,
        };
        Ok(Step {
            obs: self.obs,
            reward: terms.total() as f32,
            terminated,
            truncated,
            info: self.info,
        })
    }

    /// Does a disk at (x, y) overlap the map or a moving obstacle? Touching is no collision.
    pub fn collides(&self, x: f64, y: f64, r: f64) -> bool {
        self.world.map().disk_collides(x, y, r)
            || self.circles.iter().any(|c| {
                let (dx, dy) = (c.x - x, c.y - y);
                dx * dx + dy * dy < (c.r + r) * (c.r + r)
            })
    }

    /// Places the robot at `pose` (tests, demos); keeps explored cells, rescans, no reward.
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        self.scan();
        self.info.pose = pose;
        self.info.d_min = self.d_min();
        self.info.explored_m2 = self.explored.explored_m2();
        self.info.coverage = self.explored.coverage();
    }

    /// The robot map's per-beam features of the latest observation (`[unknown; frontier]`,
    /// `2 * NUM_BEAMS` values, `docs/mapper.md`); empty unless `map_features` is set.
    pub fn features(&self) -> &[f32] {
        self.robot_map.as_ref().map_or(&[], |m| m.features())
    }

    /// The robot's own map, when `map_features` is set.
    pub fn robot_map(&self) -> Option<&RobotMap> {
        self.robot_map.as_deref()
    }

    /// Moves the environment to another world (a map pool switching maps between
    /// episodes). The explored grid is rebuilt for the new map and a [`Env::reset`] is
    /// needed before stepping; the same world (same `Arc`) changes nothing.
    pub fn set_world(&mut self, world: Arc<World>) {
        if Arc::ptr_eq(&self.world, &world) {
            return;
        }
        self.explored = world.new_explored();
        self.world = world;
        self.obstacles.clear();
        self.circles.clear();
        self.state = State::Fresh;
    }

    /// Moving-obstacle settings of the following episodes (from the next [`Env::reset`]).
    pub fn set_obstacles(&mut self, obstacles: ObstacleConfig) {
        self.cfg.obstacles = obstacles;
    }

    /// Current pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }
    /// The latest observation.
    pub fn obs(&self) -> &Scan {
        &self.obs
    }
    /// Info of the latest reset or step.
    pub fn info(&self) -> &Info {
        &self.info
    }
    /// The explored grid.
    pub fn explored(&self) -> &ExploredGrid {
        &self.explored
    }
    /// Current moving-obstacle disks.
    pub fn obstacles(&self) -> &[Circle] {
        &self.circles
    }
    /// The shared per-map data.
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }
    /// The map.
    pub fn map(&self) -> &OccupancyMap {
        self.world.map()
    }
    /// Settings.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }
    /// Has the episode ended (a reset is needed)?
    pub fn is_done(&self) -> bool {
        self.state != State::Running
    }

    /// The odometry pose after the robot applied `(v, w)` (actuator noise included) for one
    /// step: the last odometry pose moved by that arc with this episode's scale errors and
    /// per-step noise.
    fn odometry(&mut self, v: f64, w: f64) -> Pose {
        let d = self.cfg.odom_drift;
        let last = self.info.odom;
        if d == 0.0 {
            return last.integrate(v, w, self.cfg.robot.dt);
        }
        let nv: f64 = self.odom_rng.sample(StandardNormal);
        let nw: f64 = self.odom_rng.sample(StandardNormal);
        let v = v * (1.0 + self.odom_bias[0] + 0.5 * d * nv);
        let w = w * (1.0 + self.odom_bias[1] + 0.5 * d * nw);
        last.integrate(v, w, self.cfg.robot.dt)
    }

    fn d_min(&self) -> f64 {
        self.ranges.iter().copied().fold(MAX_RANGE as f64, f64::min)
    }

    /// Casts all beams (true ranges in `ranges`), marks explored cells, fills `obs` with
    /// the perturbed scan; returns the newly explored area.
    fn scan(&mut self) -> f64 {
        let p = self.cfg.occlusion;
        if p > 0.0 {
            for s in self.skip.iter_mut() {
                *s = self.noise_rng.random_bool(p);
            }
        }
        let d_area = self.world.lidar().scan_explore(
            &self.pose,
            &self.circles,
            &self.skip,
            &mut self.explored,
            &mut self.ranges,
        );
        let std = self.cfg.sensor_noise;
        for i in 0..NUM_BEAMS {
            let r = self.ranges[i];
            self.obs[i] = if self.skip[i] {
                MAX_RANGE
            } else if std > 0.0 && r < MAX_RANGE as f64 {
                let n: f64 = self.noise_rng.sample(StandardNormal);
                (r + std * n).clamp(0.0, MAX_RANGE as f64) as f32
            } else {
                r as f32
            };
        }
        d_area
    }

    /// A uniformly drawn pose with `clearance` from the map and from `keep_out` disks.
    fn sample_pose(&mut self, clearance: f64, keep_out: &[Circle]) -> Option<Pose> {
        let world = Arc::clone(&self.world);
        let map = world.map();
        let cells = world.start_cells();
        let res = map.resolution();
        let [ox, oy] = map.origin();
        for _ in 0..10_000 {
            let c = cells[self.world_rng.random_range(0..cells.len())] as usize;
            let (ix, iy) = (c % map.width(), c / map.width());
            let x = ox + (ix as f64 + self.world_rng.random::<f64>()) * res;
            let y = oy + (iy as f64 + self.world_rng.random::<f64>()) * res;
            let theta = self
                .world_rng
                .random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let free = map.clearance_within(x, y, clearance) >= clearance
                && keep_out.iter().all(|k| {
                    let (dx, dy) = (k.x - x, k.y - y);
                    dx * dx + dy * dy >= (k.r + clearance).powi(2)
                })
                && self.circles.iter().all(|k| {
                    let (dx, dy) = (k.x - x, k.y - y);
                    dx * dx + dy * dy >= (k.r + clearance).powi(2)
                });
            if free {
                return Some(Pose { x, y, theta });
            }
        }
        // Cell centres have the clearance from the map by construction; only moving
        // obstacles can rule them all out.
        let c = cells[self.world_rng.random_range(0..cells.len())] as usize;
        let x = ox + (c % map.width()) as f64 * res + 0.5 * res;
        let y = oy + (c / map.width()) as f64 * res + 0.5 * res;
        let ok = keep_out
            .iter()
            .chain(&self.circles)
            .all(|k| (k.x - x).hypot(k.y - y) >= k.r + clearance);
        ok.then_some(Pose { x, y, theta: 0.0 })
    }
}
