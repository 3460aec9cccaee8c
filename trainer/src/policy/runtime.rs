//! `--policy runtime:FILE`: an exported model file run by vxs-runtime through the calls a
//! robot makes: read the file into an aligned buffer, `Model::from_bytes` (which validates
//! it), one workspace of `Model::workspace_len` values, then one `Policy::step` per scan.
//! When the model does not take the simulator's 360 one-degree beams (or [`RuntimePolicy::laser`]
//! asks for it), the scan goes through `Policy::step_laser`, the LaserScan resampler a ROS
//! node uses.
//!
//! The runtime's `Policy` borrows its model and workspace (no allocation on the robot); this
//! wrapper owns both so the CLI can hold it as a `Box<dyn Policy>`.

use super::{Policy, PolicyContext, PolicyError};
use crate::sim::{Pose, Scan, MAX_RANGE};
use std::mem::ManuallyDrop;
use std::path::Path;
use std::ptr::NonNull;
use vxs_runtime::{
    AlignedBytes, Arch, Heads, Imagined, LaserScan, Model, Pose2, Precision, StepReport,
};

/// An exported model run by vxs-runtime.
pub struct RuntimePolicy {
    name: String,
    arch: Arch,
    heads: Heads,
    precision: Precision,
    file_len: usize,
    laser: bool,
    // `policy` borrows `*model` and `*workspace`, and `*model` borrows `*bytes`. They are raw
    // pointers (not boxes) because moving a `Box` asserts it is unaliased, which these
    // borrows would violate; `Drop` frees them in reverse order of borrowing.
    policy: ManuallyDrop<vxs_runtime::Policy<'static>>,
    model: NonNull<Model<'static>>,
    workspace: NonNull<[f32]>,
    bytes: NonNull<AlignedBytes>,
}

// SAFETY: every pointer is owned exclusively by this struct (nothing else can reach the
// allocations), and the pointees (bytes, f32 slices, `Model` and `Policy`, which hold only
// references into them) have no thread affinity, so moving the whole set to another thread
// is sound.
unsafe impl Send for RuntimePolicy {}

fn failed(what: &str, e: impl std::fmt::Display) -> PolicyError {
    PolicyError::Failed(format!("{what}: {e}"))
}

impl RuntimePolicy {
    /// Reads and validates the model file at `path` (CRC, header, every tensor).
    pub fn load(path: &Path) -> Result<Self, PolicyError> {
        let bytes = std::fs::read(path).map_err(|e| failed(&path.display().to_string(), e))?;
        let name = format!(
            "runtime:{}",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
        Self::from_bytes(bytes, name).map_err(|e| {
            failed(
                &path.display().to_string(),
                format!("not a valid model: {e}"),
            )
        })
    }

    /// Validates a model file held in memory; `name` labels the policy in tables.
    pub fn from_bytes(bytes: Vec<u8>, name: String) -> Result<Self, vxs_runtime::Error> {
        let bytes = NonNull::from(Box::leak(Box::new(AlignedBytes::from(bytes))));
        // SAFETY: `bytes` came from `Box::leak` just above; it stays allocated until `Drop`
        // (or the error paths below) and is never mutated, so a shared 'static view is sound
        // for as long as this struct lives, and `policy`/`model` (its only borrowers) are
        // dropped before it.
        let view: &'static [u8] = unsafe { bytes.as_ref() }.as_bytes();
        let model = match Model::from_bytes(view) {
            Ok(m) => m,
            Err(e) => {
                // SAFETY: nothing borrows `bytes` any more (the failed load kept no view).
                drop(unsafe { Box::from_raw(bytes.as_ptr()) });
                return Err(e);
            }
        };
        let ws_len = model.workspace_len();
        let model = NonNull::from(Box::leak(Box::new(model)));
        let workspace = NonNull::from(Box::leak(vec![0.0f32; ws_len].into_boxed_slice()));
        // SAFETY: `model` and `workspace` were leaked just above and are freed only in
        // `Drop`, after `policy`; the workspace is reached only through this one exclusive
        // reference, the model only through shared ones.
        let (m, ws) = unsafe { (&*model.as_ptr(), &mut *workspace.as_ptr()) };
        let policy = match vxs_runtime::Policy::new(m, ws) {
            Ok(p) => p,
            Err(e) => {
                // SAFETY: the failed constructor kept no borrow; free in reverse order.
                unsafe {
                    drop(Box::from_raw(workspace.as_ptr()));
                    drop(Box::from_raw(model.as_ptr()));
                    drop(Box::from_raw(bytes.as_ptr()));
                }
                return Err(e);
            }
        };
        Ok(Self {
            name,
            arch: *m.arch(),
            heads: m.heads(),
            precision: m.precision(),
            file_len: view.len(),
            laser: false,
            policy: ManuallyDrop::new(policy),
            model,
            workspace,
            bytes,
        })
    }

    /// Sends every scan through the LaserScan resampler (`Policy::step_laser`) even when the
    /// model takes 360 one-degree beams, as a ROS node would.
    pub fn laser(mut self, on: bool) -> Self {
        self.laser = on;
        self
    }

    /// The architecture in the file.
    pub fn arch(&self) -> &Arch {
        &self.arch
    }

    /// The optional heads in the file.
    pub fn heads(&self) -> Heads {
        self.heads
    }

    /// Precision of the largest weight matrix (`enc.fc`).
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Size of the model file in bytes.
    pub fn file_len(&self) -> usize {
        self.file_len
    }

    // No accessor hands out the inner `Policy<'static>`: its `model()` would return a
    // `&'static Model` that outlives this struct. The runtime's other entry points are
    // wrapped one by one instead.

    /// `Policy::step_report` on 360 one-degree beams (surprise, reward, continue per head).
    pub fn step_report(
        &mut self,
        obs: &[f32],
        odom: Option<&Pose>,
    ) -> Result<StepReport, PolicyError> {
        let pose = odom.map(pose2);
        self.policy
            .step_report(obs, pose.as_ref())
            .map_err(|e| failed(&self.name, e))
    }

    /// `Policy::imagine`: a look-ahead of `out.len()` steps (needs prior, reward, continue).
    pub fn imagine(&mut self, out: &mut [Imagined]) -> Result<(), PolicyError> {
        self.policy.imagine(out).map_err(|e| failed(&self.name, e))
    }

    /// The recurrent state `h` the next step starts from.
    pub fn deter(&self) -> &[f32] {
        self.policy.deter()
    }

    /// The last step's posterior mean `z`.
    pub fn latent(&self) -> &[f32] {
        self.policy.latent()
    }

    /// One step on a LaserScan (any beam count and angular layout) seen from the odometry
    /// pose `odom` (needed by models that read the map).
    pub fn step_laser(
        &mut self,
        scan: &LaserScan<'_>,
        odom: Option<&Pose>,
    ) -> Result<vxs_runtime::Action, PolicyError> {
        let pose = odom.map(pose2);
        self.policy
            .step_laser(scan, pose.as_ref())
            .map_err(|e| failed(&self.name, e))
    }

    /// One step on a simulator scan: `Policy::step` when the model takes the simulator's
    /// 360 one-degree beams, otherwise the scan as a LaserScan (REP 117: the simulator's
    /// 5 m "no return" is a valid maximum range).
    pub fn step_scan(
        &mut self,
        obs: &[f32],
        odom: Option<&Pose>,
    ) -> Result<vxs_runtime::Action, PolicyError> {
        if !self.laser && obs.len() == self.arch.beams as usize {
            let pose = odom.map(pose2);
            return self
                .policy
                .step(obs, pose.as_ref())
                .map_err(|e| failed(&self.name, e));
        }
        let scan = LaserScan {
            angle_min: 0.0,
            angle_increment: std::f32::consts::TAU / obs.len().max(1) as f32,
            ranges: obs,
            range_min: 0.0,
            range_max: MAX_RANGE,
        };
        self.step_laser(&scan, odom)
    }
}

/// The simulator's odometry pose as the runtime's.
pub fn pose2(p: &Pose) -> Pose2 {
    Pose2 {
        x: p.x as f32,
        y: p.y as f32,
        yaw: p.theta as f32,
    }
}

impl Drop for RuntimePolicy {
    fn drop(&mut self) {
        // SAFETY: reverse order of borrowing: the policy (borrows model and workspace) goes
        // first, then the model (borrows bytes), then the workspace and bytes. Each pointer
        // came from `Box::leak` in `from_bytes` and is freed exactly once, here.
        unsafe {
            ManuallyDrop::drop(&mut self.policy);
            drop(Box::from_raw(self.model.as_ptr()));
            drop(Box::from_raw(self.workspace.as_ptr()));
            drop(Box::from_raw(self.bytes.as_ptr()));
        }
    }
}

impl Policy for RuntimePolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, _seed: u64) {
        self.policy.reset();
    }

    fn act(&mut self, obs: &Scan, ctx: &PolicyContext<'_>) -> Result<[f32; 2], PolicyError> {
        let a = self.step_scan(&obs[..], Some(&ctx.odom))?;
        Ok([a.v, a.w])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vxs_runtime::ModelWriter;

    fn file(precision: Precision) -> Vec<u8> {
        let mut w = ModelWriter::random(Arch::TINY, Heads::NONE, 3).unwrap();
        w.set_precision(precision);
        w.to_bytes().unwrap()
    }

    fn scans() -> Vec<Vec<f32>> {
        (0..6)
            .map(|k| {
                (0..360)
                    .map(|i| 0.3 + ((i * 11 + k * 17) % 47) as f32 * 0.1)
                    .collect()
            })
            .collect()
    }

    #[test]
    fn matches_the_runtime_called_directly_and_the_laser_path_agrees() {
        let bytes = file(Precision::Int8);
        let aligned = AlignedBytes::from(bytes.clone());
        let model = Model::from_bytes(&aligned).unwrap();
        let mut ws = vec![0.0; model.workspace_len()];
        let mut direct = vxs_runtime::Policy::new(&model, &mut ws).unwrap();
        let mut ours = RuntimePolicy::from_bytes(bytes.clone(), "t".into()).unwrap();
        let mut laser = RuntimePolicy::from_bytes(bytes, "t".into())
            .unwrap()
            .laser(true);
        for s in scans() {
            let a = direct.step(&s, None).unwrap();
            let b = ours.step_scan(&s, None).unwrap();
            let c = laser.step_scan(&s, None).unwrap();
            assert_eq!(a, b);
            // 360 one-degree beams land one per bin: the resampler changes nothing.
            assert_eq!(a, c);
        }
        assert_eq!(ours.deter(), direct.deter());
        assert_eq!(ours.latent(), direct.latent());
        // This file has no optional heads: the look-ahead is refused with an error.
        let mut ahead = [Imagined::default(); 3];
        assert!(ours.imagine(&mut ahead).is_err());
        assert!(ours
            .step_report(&scans()[0], None)
            .unwrap()
            .surprise
            .is_none());
        // Reset starts the episode again; a moved policy keeps working (no dangling borrow).
        ours.reset(0);
        let moved = Box::new(ours);
        let mut moved = *moved;
        direct.reset();
        let s = &scans()[0];
        assert_eq!(
            direct.step(s, None).unwrap(),
            moved.step_scan(s, None).unwrap()
        );
    }

    #[test]
    fn a_non_360_scan_goes_through_the_laserscan_resampler() {
        let bytes = file(Precision::F32);
        let mut a = RuntimePolicy::from_bytes(bytes.clone(), "a".into()).unwrap();
        let mut b = RuntimePolicy::from_bytes(bytes, "b".into()).unwrap();
        for s in scans() {
            // 720 half-degree beams whose odd beams saw no return (+inf, ignored by the
            // resampler): every one-degree bin gets exactly the 360-beam value.
            let half: Vec<f32> = s.iter().flat_map(|&r| [r, f32::INFINITY]).collect();
            assert_eq!(
                a.step_scan(&s, None).unwrap(),
                b.step_scan(&half, None).unwrap()
            );
        }
        // A 720-beam scan with real returns in between differs (min per bin).
        let s = &scans()[1];
        let half: Vec<f32> = s.iter().flat_map(|&r| [r, 0.4]).collect();
        a.reset(0);
        b.reset(0);
        assert_ne!(
            a.step_scan(s, None).unwrap(),
            b.step_scan(&half, None).unwrap()
        );
    }

    #[test]
    fn rejects_damaged_files_with_an_error() {
        let mut bytes = file(Precision::F32);
        let n = bytes.len();
        bytes[n / 2] ^= 0x40;
        assert_eq!(
            RuntimePolicy::from_bytes(bytes, "t".into()).err(),
            Some(vxs_runtime::Error::Crc)
        );
        let bytes = file(Precision::F32);
        assert!(RuntimePolicy::from_bytes(bytes[..100].to_vec(), "t".into()).is_err());
        let dir = std::env::temp_dir().join(format!("vxs-rtpol-{}", std::process::id()));
        let err = RuntimePolicy::load(&dir.join("missing.vxs")).err().unwrap();
        assert!(err.to_string().contains("missing.vxs"), "{err}");
    }
}
