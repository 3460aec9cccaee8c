//! Synthetic experience for tests and benchmarks without the simulator: a unicycle robot in
//! an empty rectangular room, its 360-beam scan computed in closed form (ray against the four
//! walls), driven by a random smooth policy; the episode terminates when it gets within the
//! robot radius of a wall.

use super::batch::normalise_action;
use super::train::TransitionSource;
use crate::replay::Episode;
use crate::rng::Rng;
use rand::Rng as _;
use vxs_runtime::Arch;

/// An empty `width x height` metre room.
#[derive(Clone, Debug)]
pub struct SyntheticRoom {
    arch: Arch,
    width: f32,
    height: f32,
    /// Episode length before truncation.
    pub max_steps: usize,
    state: Option<(Episode, [f32; 3], usize)>,
}

impl SyntheticRoom {
    /// A room of `width x height` metres for scans of `arch.beams` beams.
    pub fn new(arch: Arch, width: f32, height: f32) -> Self {
        Self {
            arch,
            width,
            height,
            max_steps: 200,
            state: None,
        }
    }

    /// The scan (metres) from pose `(x, y, heading)`; beam `i` at `i * 360 / beams` degrees
    /// counter-clockwise from the heading, `max_range` when no wall is that close.
    pub fn scan(&self, pose: [f32; 3]) -> Vec<f32> {
        let n = self.arch.beams as usize;
        (0..n)
            .map(|i| {
                let a = pose[2] + i as f32 * std::f32::consts::TAU / n as f32;
                let (dx, dy) = (a.cos(), a.sin());
                let mut t = f32::INFINITY;
                if dx > 1e-6 {
                    t = t.min((self.width - pose[0]) / dx);
                } else if dx < -1e-6 {
                    t = t.min(-pose[0] / dx);
                }
                if dy > 1e-6 {
                    t = t.min((self.height - pose[1]) / dy);
                } else if dy < -1e-6 {
                    t = t.min(-pose[1] / dy);
                }
                t.min(self.arch.max_range)
            })
            .collect()
    }

    /// Plays one whole episode from a random pose.
    pub fn episode(&mut self, rng: &mut Rng) -> Episode {
        loop {
            let (eps, _) = self
                .collect(1, rng)
                .expect("synthetic collection cannot fail");
            if let Some(e) = eps.into_iter().next() {
                return e;
            }
        }
    }
}

impl TransitionSource for SyntheticRoom {
    fn collect(&mut self, steps: usize, rng: &mut Rng) -> Result<(Vec<Episode>, usize), String> {
        let mut done = Vec::new();
        for _ in 0..steps {
            let (mut ep, mut pose, mut k) = match self.state.take() {
                Some(s) => s,
                None => {
                    let pose = [
                        rng.random_range(0.5..self.width - 0.5),
                        rng.random_range(0.5..self.height - 0.5),
                        rng.random_range(0.0..std::f32::consts::TAU),
                    ];
                    (Episode::new(&self.scan(pose)), pose, 0)
                }
            };
            let v = rng.random_range(0.0..self.arch.v_max);
            let w = rng.random_range(-self.arch.w_max..self.arch.w_max);
            pose[2] += w * 0.1;
            pose[0] += v * pose[2].cos() * 0.1;
            pose[1] += v * pose[2].sin() * 0.1;
            let scan = self.scan(pose);
            let d_min = scan.iter().cloned().fold(f32::INFINITY, f32::min);
            let collided = d_min < 0.3;
            let reward = v - 0.01 - if collided { 50.0 } else { 0.0 };
            ep.push(normalise_action([v, w], &self.arch), reward, &scan)
                .map_err(|e| e.to_string())?;
            k += 1;
            if collided || k >= self.max_steps {
                ep.set_terminated(collided);
                done.push(ep);
            } else {
                self.state = Some((ep, pose, k));
            }
        }
        Ok((done, steps))
    }
}
