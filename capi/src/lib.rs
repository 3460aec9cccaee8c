//! vxs-capi: the C API of the DREAMer-VXS runtime (`libvxs.a`, `libvxs.so`,
//! `include/vxs.h`).
//!
//! A thin layer over [`vxs_runtime::Policy`]: the caller owns all memory (the model bytes
//! and one workspace), nothing is allocated ([`vxs_runtime::Policy::without_heap`], with
//! the fastest kernels the CPU runs: on hosts the runtime's `std` feature asks the CPU at
//! run time), every failure is a [`vxs_status`], and no
//! input crashes the library, NULL pointers included. The policy itself (the parsed
//! [`vxs_runtime::Model`] and the [`vxs_runtime::Policy`] that borrows it) is placed at the
//! start of the caller's workspace, followed by the runtime's f32 working memory; the
//! model's weights stay borrowed from the caller's model bytes, which must therefore stay
//! alive and unchanged while the policy is used.
//!
//! `include/vxs.h` is generated from this file by cbindgen (`cbindgen.toml`);
//! `tests/header.rs` fails when the committed header differs from a fresh one, and
//! `VXS_BLESS=1 cargo test -p vxs-capi --test header` rewrites it.
//!
//! Panics and allocation. The crate is `#![no_std]` like the runtime and has no code path
//! that panics or allocates on any input. A static or dynamic library must still name a
//! panic handler (and, so that nothing linked with it can allocate, a global allocator):
//! - on a host (any target with an operating system) the library links `std` for exactly
//!   these two, and nothing else of `std` is used; a `#![no_std]` cdylib with its own panic
//!   handler does not link on a host, whose precompiled `core` expects unwinding;
//! - on bare metal (`target_os = "none"`, e.g. `thumbv7em-none-eabihf`) the crate defines
//!   a panic handler that executes a permanently undefined instruction (a fault the
//!   firmware's fault handler sees) and an allocator that refuses every request. A Rust
//!   firmware wanting its own handlers uses `vxs-runtime` directly instead of this crate.
#![no_std]
#![deny(missing_docs)]
#![deny(
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic
)]
// The C names are the API.
#![allow(non_camel_case_types)]

#[cfg(not(target_os = "none"))]
extern crate std;

use core::ffi::{c_char, c_void, CStr};
use core::mem::{align_of, size_of, MaybeUninit};
use core::ptr;
use vxs_runtime::{Error, Kernels, LaserScan, Model, Policy, Pose2};

/// Required alignment of the model bytes' first byte, in bytes: the runtime reads f32
/// weights in place and every block sits at a multiple of 16 from the file start.
/// (`malloc`, or a `uint32_t` array, gives at least this.)
pub const VXS_MODEL_ALIGN: usize = 4;

/// Required alignment of the workspace's first byte, in bytes (`malloc` on any 32- or
/// 64-bit C library gives at least this; for a static buffer use
/// `_Alignas(VXS_WORKSPACE_ALIGN)` or a `uint64_t` array).
pub const VXS_WORKSPACE_ALIGN: usize = 8;

/// Result of every call. `VXS_OK` is zero; every error is a distinct positive value.
///
/// Functions only ever return the values listed here; `vxs_status_str` accepts any
/// integer.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum vxs_status {
    /// Success.
    VXS_OK = 0,
    /// A pointer argument that must not be NULL is NULL (the model, the workspace, the
    /// policy, the scan, the scan's `ranges` when `len > 0`, or an output pointer).
    VXS_ERR_NULL = 1,
    /// A pointer argument (policy, scan, ranges, pose, output) is not aligned for its type.
    VXS_ERR_MISALIGNED_POINTER = 2,
    /// The model bytes do not start at a multiple of `VXS_MODEL_ALIGN`, or the file places
    /// an f32 block at an offset that is not a multiple of 4.
    VXS_ERR_MODEL_MISALIGNED = 3,
    /// The workspace does not start at a multiple of `VXS_WORKSPACE_ALIGN`.
    VXS_ERR_WORKSPACE_MISALIGNED = 4,
    /// The workspace is shorter than `vxs_workspace_bytes` says.
    VXS_ERR_WORKSPACE_TOO_SMALL = 5,
    /// The workspace overlaps the model bytes, or a step's scan, ranges, pose or output lies
    /// inside the policy's workspace.
    VXS_ERR_OVERLAP = 6,
    /// The model bytes end before the structure they must hold.
    VXS_ERR_TRUNCATED = 7,
    /// The model bytes do not start with the magic `VXSMODEL`.
    VXS_ERR_BAD_MAGIC = 8,
    /// The model file's format version is not one this library reads.
    VXS_ERR_VERSION = 9,
    /// The CRC-32 at the end of the model file does not match its contents (a damaged file).
    VXS_ERR_CRC = 10,
    /// The model file's header does not decode, or has bytes left over.
    VXS_ERR_HEADER = 11,
    /// The model's architecture is invalid or not supported by this library.
    VXS_ERR_ARCH = 12,
    /// A tensor the architecture needs is missing from the model file.
    VXS_ERR_MISSING_TENSOR = 13,
    /// The model file names a tensor the architecture does not have, or names one twice.
    VXS_ERR_UNEXPECTED_TENSOR = 14,
    /// A tensor's shape disagrees with the architecture.
    VXS_ERR_TENSOR_SHAPE = 15,
    /// A tensor's precision is not allowed for it or for the file's version.
    VXS_ERR_TENSOR_PRECISION = 16,
    /// A tensor's byte range lies outside the file or has the wrong length.
    VXS_ERR_TENSOR_BOUNDS = 17,
    /// A weight, bias or scale in the model file is NaN or infinite.
    VXS_ERR_NON_FINITE_WEIGHT = 18,
    /// The scan has no beams (`len == 0`).
    VXS_ERR_EMPTY_SCAN = 19,
    /// The scan's `angle_increment` is zero or not finite, its `angle_min` is not finite, or
    /// its `len` is too large to address.
    VXS_ERR_BAD_SCAN = 20,
    /// The model reads the robot's map and the step was given no pose (`pose == NULL`).
    VXS_ERR_POSE_REQUIRED = 21,
    /// The network produced a NaN or infinite action (only possible with extreme weights);
    /// the recurrent state was reset, the next step starts a new episode.
    VXS_ERR_NON_FINITE_OUTPUT = 22,
    /// The policy pointer does not point at a policy made by `vxs_policy_init` (for example a
    /// workspace that was never initialised, was overwritten, or was copied elsewhere).
    VXS_ERR_BAD_POLICY = 23,
    /// An error this version of the library has no specific status for (a bug: please
    /// report it).
    VXS_ERR_INTERNAL = 24,
    /// Not a status: makes the enum 32 bits wide under every C ABI, including those with
    /// short enums (arm-none-eabi-gcc's default), so it always matches the library.
    VXS_STATUS_MAX = 0x7fff_ffff,
}

use vxs_status::*;

/// The policy: opaque to C. It lives at the start of the caller's workspace (made by
/// `vxs_policy_init`) and owns nothing: when it is no longer needed, free or reuse the
/// workspace; there is no destroy function.
pub struct vxs_policy {
    magic: usize,
    /// First byte and length of the workspace this policy lives in (overlap checks).
    ws_start: usize,
    ws_bytes: usize,
    model: MaybeUninit<Model<'static>>,
    policy: MaybeUninit<Policy<'static>>,
}

/// A `sensor_msgs/LaserScan`-style scan, any beam count and angular coverage.
///
/// Each reading is put into the model's beam bin nearest its angle (the bin keeps its
/// smallest reading); `ranges` follow REP 117: `+inf` is no return within range (free space
/// out to the model's range), `-inf` too close to measure (counts as 0 m), NaN and finite
/// values outside `[range_min, range_max]` are invalid and ignored. A bin without any
/// reading (behind a scanner of less than 360 degrees, or only invalid ones) is unknown: it
/// reads as an invalid beam (0 m) and the map is left alone along it. None of these is an
/// error.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct vxs_laser_scan {
    /// `len` ranges in metres (4-byte aligned; must not lie inside the policy's workspace).
    pub ranges: *const f32,
    /// Number of ranges; at least 1.
    pub len: usize,
    /// Angle of `ranges[0]` in radians, counter-clockwise from the robot's heading.
    pub angle_min: f32,
    /// Angle between consecutive ranges in radians: finite and non-zero (negative for a
    /// clockwise scanner).
    pub angle_increment: f32,
    /// Smallest valid range in metres.
    pub range_min: f32,
    /// Largest valid range in metres.
    pub range_max: f32,
}

/// The robot's odometry pose in the odom frame (REP 105).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct vxs_pose2d {
    /// Forward position in metres.
    pub x: f32,
    /// Left position in metres.
    pub y: f32,
    /// Heading in radians, counter-clockwise from +x.
    pub yaw: f32,
}

/// A command for the robot.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct vxs_action {
    /// Linear velocity in m/s, in `[0, v_max]` of the model.
    pub v: f32,
    /// Angular velocity in rad/s, in `[-w_max, w_max]` of the model.
    pub w: f32,
}

/// The integer type of a status at the ABI boundary: the header declares the parameter of
/// `vxs_status_str` as `vxs_status`, the library reads it as a 32-bit integer, so any value
/// (not just the enumerated ones) is safe. Rendered as `vxs_status` by cbindgen.
/// Not part of the C header.
pub type vxs_status_code = i32;

const MAGIC: usize = 0x5658_5331; // "VXS1"
/// Bytes of the workspace taken by the policy itself, before the runtime's f32 memory.
const HEADER: usize = size_of::<vxs_policy>().next_multiple_of(16);

const _: () = assert!(align_of::<vxs_policy>() <= VXS_WORKSPACE_ALIGN);
const _: () = assert!(HEADER.is_multiple_of(align_of::<f32>()));
const _: () = assert!(size_of::<vxs_status>() == 4);

const STATUS_STR: [(vxs_status, &CStr); 25] = [
    (VXS_OK, c"ok"),
    (VXS_ERR_NULL, c"a required pointer argument is NULL"),
    (
        VXS_ERR_MISALIGNED_POINTER,
        c"a pointer argument is not aligned for its type",
    ),
    (
        VXS_ERR_MODEL_MISALIGNED,
        c"the model bytes are not 4-byte aligned (VXS_MODEL_ALIGN)",
    ),
    (
        VXS_ERR_WORKSPACE_MISALIGNED,
        c"the workspace is not 8-byte aligned (VXS_WORKSPACE_ALIGN)",
    ),
    (
        VXS_ERR_WORKSPACE_TOO_SMALL,
        c"the workspace is smaller than vxs_workspace_bytes",
    ),
    (
        VXS_ERR_OVERLAP,
        c"the workspace overlaps the model bytes or a step argument",
    ),
    (VXS_ERR_TRUNCATED, c"the model file is truncated"),
    (VXS_ERR_BAD_MAGIC, c"not a model file (no VXSMODEL magic)"),
    (
        VXS_ERR_VERSION,
        c"the model file's format version is not supported",
    ),
    (VXS_ERR_CRC, c"the model file is damaged (CRC-32 mismatch)"),
    (VXS_ERR_HEADER, c"the model file's header does not decode"),
    (
        VXS_ERR_ARCH,
        c"the model's architecture is invalid or unsupported",
    ),
    (VXS_ERR_MISSING_TENSOR, c"the model file lacks a tensor"),
    (
        VXS_ERR_UNEXPECTED_TENSOR,
        c"the model file has an unexpected or repeated tensor",
    ),
    (VXS_ERR_TENSOR_SHAPE, c"a tensor has the wrong shape"),
    (
        VXS_ERR_TENSOR_PRECISION,
        c"a tensor has a precision not allowed for it",
    ),
    (
        VXS_ERR_TENSOR_BOUNDS,
        c"a tensor lies outside the model file",
    ),
    (
        VXS_ERR_NON_FINITE_WEIGHT,
        c"the model file holds a NaN or infinite weight",
    ),
    (VXS_ERR_EMPTY_SCAN, c"the scan has no beams"),
    (
        VXS_ERR_BAD_SCAN,
        c"the scan's angles are not finite or its angle increment is zero",
    ),
    (
        VXS_ERR_POSE_REQUIRED,
        c"the model reads the robot's map: the step needs the odometry pose",
    ),
    (
        VXS_ERR_NON_FINITE_OUTPUT,
        c"the network produced a non-finite action; its state was reset",
    ),
    (VXS_ERR_BAD_POLICY, c"not a policy made by vxs_policy_init"),
    (VXS_ERR_INTERNAL, c"internal error of the vxs library"),
];

/// A static, NUL-terminated English description of `s`, for logs. Accepts any integer:
/// values that are not a status give `"unknown status"`. Never NULL.
#[no_mangle]
pub extern "C" fn vxs_status_str(s: vxs_status_code) -> *const c_char {
    STATUS_STR
        .iter()
        .find(|(v, _)| *v as i32 == s)
        .map_or(c"unknown status", |(_, t)| t)
        .as_ptr()
}

fn status_of(e: Error) -> vxs_status {
    match e {
        Error::Truncated => VXS_ERR_TRUNCATED,
        Error::BadMagic => VXS_ERR_BAD_MAGIC,
        Error::Version(_) => VXS_ERR_VERSION,
        Error::Crc => VXS_ERR_CRC,
        Error::Header => VXS_ERR_HEADER,
        Error::Arch(_) => VXS_ERR_ARCH,
        Error::MissingTensor => VXS_ERR_MISSING_TENSOR,
        Error::UnexpectedTensor => VXS_ERR_UNEXPECTED_TENSOR,
        Error::TensorShape => VXS_ERR_TENSOR_SHAPE,
        Error::TensorPrecision => VXS_ERR_TENSOR_PRECISION,
        Error::TensorBounds => VXS_ERR_TENSOR_BOUNDS,
        Error::Misaligned => VXS_ERR_MODEL_MISALIGNED,
        Error::NonFiniteWeight => VXS_ERR_NON_FINITE_WEIGHT,
        Error::WorkspaceTooSmall => VXS_ERR_WORKSPACE_TOO_SMALL,
        Error::ScanLength | Error::BadLaserScan => VXS_ERR_BAD_SCAN,
        Error::PoseRequired => VXS_ERR_POSE_REQUIRED,
        Error::NonFiniteOutput => VXS_ERR_NON_FINITE_OUTPUT,
        // A step never needs an optional head; future runtime errors land here too.
        _ => VXS_ERR_INTERNAL,
    }
}

fn aligned<T>(p: *const T) -> bool {
    (p as usize).is_multiple_of(align_of::<T>())
}

/// Do `[a, a + a_len)` and `[b, b + b_len)` share a byte?
fn overlaps(a: usize, a_len: usize, b: usize, b_len: usize) -> bool {
    a_len > 0 && b_len > 0 && a < b.saturating_add(b_len) && b < a.saturating_add(a_len)
}

/// The model bytes as a slice, after the NULL, alignment and size checks.
///
/// # Safety
/// When non-NULL, `model` must point at `len` readable bytes that stay unchanged for the
/// lifetime the caller picks.
unsafe fn model_slice<'a>(model: *const u8, len: usize) -> Result<&'a [u8], vxs_status> {
    if model.is_null() {
        return Err(VXS_ERR_NULL);
    }
    if !(model as usize).is_multiple_of(VXS_MODEL_ALIGN) {
        return Err(VXS_ERR_MODEL_MISALIGNED);
    }
    if len > isize::MAX as usize {
        return Err(VXS_ERR_TRUNCATED);
    }
    // SAFETY: non-NULL, at most isize::MAX bytes, readable and unchanged per the contract.
    Ok(unsafe { core::slice::from_raw_parts(model, len) })
}

/// Workspace bytes a policy of `model` needs: the policy's own header plus the runtime's
/// f32 working memory.
fn workspace_need(model: &Model<'_>) -> Result<usize, vxs_status> {
    model
        .workspace_len()
        .checked_mul(size_of::<f32>())
        .and_then(|b| b.checked_add(HEADER))
        .filter(|&b| b <= isize::MAX as usize)
        .ok_or(VXS_ERR_ARCH)
}

/// Validates the model and writes the number of workspace bytes a policy for it needs to
/// `*out_bytes` (0 on error).
///
/// The figure depends on the model and on the target (the policy's own part is smaller on
/// 32-bit targets): call this on the target itself, or size a static buffer generously and
/// let `vxs_policy_init` check it. The model goes through the same validation as in
/// `vxs_policy_init` (magic, version, CRC-32, header, every tensor), so its status tells
/// whether the file is usable.
///
/// Errors: `VXS_ERR_NULL` (`model` or `out_bytes`), `VXS_ERR_MISALIGNED_POINTER`
/// (`out_bytes`), `VXS_ERR_MODEL_MISALIGNED`, and any model-file status
/// (`VXS_ERR_TRUNCATED` ... `VXS_ERR_NON_FINITE_WEIGHT`).
///
/// # Safety
/// `model` must be NULL or point at `model_len` readable bytes; `out_bytes` must be NULL or
/// point at a writable `size_t`.
#[no_mangle]
pub unsafe extern "C" fn vxs_workspace_bytes(
    model: *const u8,
    model_len: usize,
    out_bytes: *mut usize,
) -> vxs_status {
    if out_bytes.is_null() {
        return VXS_ERR_NULL;
    }
    if !aligned(out_bytes) {
        return VXS_ERR_MISALIGNED_POINTER;
    }
    // SAFETY: non-NULL, aligned and writable per the contract.
    unsafe { out_bytes.write(0) };
    // SAFETY: per the contract; the slice does not outlive this call.
    let need = unsafe { model_slice(model, model_len) }
        .and_then(|b| Model::from_bytes(b).map_err(status_of))
        .and_then(|m| workspace_need(&m));
    match need {
        Ok(n) => {
            // SAFETY: as above.
            unsafe { out_bytes.write(n) };
            VXS_OK
        }
        Err(s) => s,
    }
}

/// Validates the model and builds a policy inside `workspace`; `*out` is set to the
/// policy (NULL on error). The recurrent state starts at zero (a new episode).
///
/// Memory: `workspace` must be at least `vxs_workspace_bytes` bytes, start at a multiple of
/// `VXS_WORKSPACE_ALIGN`, and must not overlap the model bytes; the policy lives inside it
/// (`*out` points into it), so the workspace must stay allocated, and must not be moved,
/// copied into or written to, for as long as the policy is used. Its previous contents do
/// not matter (they are overwritten). The model's weights are read in place: the model
/// bytes must stay allocated and unchanged for as long as the policy is used. One model's
/// bytes can back any number of policies, each with its own workspace.
///
/// Errors: `VXS_ERR_NULL` (`model`, `workspace` or `out`), `VXS_ERR_MISALIGNED_POINTER`
/// (`out`), `VXS_ERR_MODEL_MISALIGNED`, `VXS_ERR_WORKSPACE_MISALIGNED`,
/// `VXS_ERR_WORKSPACE_TOO_SMALL`, `VXS_ERR_OVERLAP`, and any model-file status. On error
/// the workspace's contents are unspecified (it holds no policy).
///
/// # Safety
/// `model` must be NULL or point at `model_len` readable bytes that stay allocated and
/// unchanged while the policy is used; `workspace` must be NULL or point at
/// `workspace_bytes` writable bytes that stay allocated (and are not otherwise accessed)
/// while the policy is used; `out` must be NULL or point at a writable `vxs_policy *`.
#[no_mangle]
pub unsafe extern "C" fn vxs_policy_init(
    model: *const u8,
    model_len: usize,
    workspace: *mut c_void,
    workspace_bytes: usize,
    out: *mut *mut vxs_policy,
) -> vxs_status {
    if out.is_null() {
        return VXS_ERR_NULL;
    }
    if !aligned(out) {
        return VXS_ERR_MISALIGNED_POINTER;
    }
    // SAFETY: non-NULL, aligned and writable per the contract.
    unsafe { out.write(ptr::null_mut()) };
    // SAFETY: the caller keeps the bytes alive and unchanged while the policy is used,
    // which is what the 'static lifetime stands for here (see the crate docs).
    let r = unsafe { init(model, model_len, workspace, workspace_bytes) };
    match r {
        Ok(p) => {
            // SAFETY: as above.
            unsafe { out.write(p) };
            VXS_OK
        }
        Err(s) => s,
    }
}

/// # Safety
/// As [`vxs_policy_init`].
unsafe fn init(
    model: *const u8,
    model_len: usize,
    workspace: *mut c_void,
    workspace_bytes: usize,
) -> Result<*mut vxs_policy, vxs_status> {
    // SAFETY: per the contract, the bytes outlive every use of the policy.
    let bytes: &'static [u8] = unsafe { model_slice(model, model_len) }?;
    let parsed = Model::from_bytes(bytes).map_err(status_of)?;
    let need = workspace_need(&parsed)?;
    if workspace.is_null() {
        return Err(VXS_ERR_NULL);
    }
    let base = workspace.cast::<u8>();
    if !(base as usize).is_multiple_of(VXS_WORKSPACE_ALIGN) {
        return Err(VXS_ERR_WORKSPACE_MISALIGNED);
    }
    if workspace_bytes < need {
        return Err(VXS_ERR_WORKSPACE_TOO_SMALL);
    }
    if overlaps(model as usize, model_len, base as usize, need) {
        return Err(VXS_ERR_OVERLAP);
    }
    let floats = (need - HEADER) / size_of::<f32>();
    let p = base.cast::<vxs_policy>();
    // SAFETY: `base` points at `need` writable bytes (checked above) that nothing else
    // references; zeroing makes the f32 region initialised before a slice is formed over it.
    // `p` is aligned for vxs_policy (VXS_WORKSPACE_ALIGN, asserted at compile time) and
    // HEADER >= size_of::<vxs_policy>() bytes are available there; the f32 region starts
    // HEADER bytes in, a multiple of 4 from an 8-aligned base, and holds `floats` values.
    // The model is written to its final place before the policy borrows it, and neither
    // moves afterwards (the workspace must not move, per the contract).
    unsafe {
        ptr::write_bytes(base, 0, need);
        ptr::addr_of_mut!((*p).magic).write(0);
        ptr::addr_of_mut!((*p).ws_start).write(base as usize);
        ptr::addr_of_mut!((*p).ws_bytes).write(need);
        let model_slot = ptr::addr_of_mut!((*p).model).cast::<Model<'static>>();
        model_slot.write(parsed);
        let model_ref: &'static Model<'static> = &*model_slot;
        let ws = core::slice::from_raw_parts_mut(base.add(HEADER).cast::<f32>(), floats);
        // The fastest kernels this CPU runs, and nothing on the heap (the caller owns all
        // memory; `Policy::without_heap`).
        let policy = Policy::without_heap(model_ref, ws, Kernels::detect()).map_err(status_of)?;
        ptr::addr_of_mut!((*p).policy)
            .cast::<Policy<'static>>()
            .write(policy);
        ptr::addr_of_mut!((*p).magic).write(MAGIC);
    }
    Ok(p)
}

/// The policy behind `p` after the NULL, alignment and magic checks.
///
/// # Safety
/// `p` must be NULL or point at readable memory of `size_of::<vxs_policy>()` bytes; when it
/// holds the magic, it is a policy made by [`vxs_policy_init`] whose workspace and model
/// bytes are still valid.
unsafe fn policy_mut<'a>(p: *mut vxs_policy) -> Result<&'a mut vxs_policy, vxs_status> {
    if p.is_null() {
        return Err(VXS_ERR_NULL);
    }
    if !aligned(p) {
        return Err(VXS_ERR_MISALIGNED_POINTER);
    }
    // SAFETY: non-NULL, aligned, readable per the contract; `magic` and `ws_start` are
    // plain integers.
    let (magic, start) = unsafe {
        (
            ptr::addr_of!((*p).magic).read(),
            ptr::addr_of!((*p).ws_start).read(),
        )
    };
    // A policy copied or moved to another address still points into its old workspace.
    if magic != MAGIC || start != p as usize {
        return Err(VXS_ERR_BAD_POLICY);
    }
    // SAFETY: the magic is only written after both fields are initialised.
    Ok(unsafe { &mut *p })
}

impl vxs_policy {
    fn inside(&self, at: usize, len: usize) -> bool {
        overlaps(at, len, self.ws_start, self.ws_bytes)
    }

    fn policy(&mut self) -> &mut Policy<'static> {
        // SAFETY: only reachable through `policy_mut`, which checked the magic that
        // `init` writes after the policy.
        unsafe { self.policy.assume_init_mut() }
    }
}

/// One control step: resamples `scan` to the model's beams, updates the map (map-input
/// models), runs the network and writes the command to `*out`.
///
/// `pose` is the odometry pose at the scan's time: models that read the robot's map need
/// it (`VXS_ERR_POSE_REQUIRED` when NULL), scan-only models ignore it (pass NULL). A
/// non-finite pose adds nothing to the map. NaN and infinite ranges are valid input
/// (REP 117, see `vxs_laser_scan`).
///
/// On any error except a NULL or misaligned `out`, `*out` is set to `{0, 0}` (stop), so a
/// caller may always send `*out` to the motors. A failed step leaves the recurrent state as
/// it was, except `VXS_ERR_NON_FINITE_OUTPUT`, which resets it.
///
/// Errors: `VXS_ERR_NULL` (`p`, `scan`, `scan->ranges` or `out`),
/// `VXS_ERR_MISALIGNED_POINTER`, `VXS_ERR_BAD_POLICY`, `VXS_ERR_OVERLAP` (an argument lies
/// inside the workspace), `VXS_ERR_EMPTY_SCAN`, `VXS_ERR_BAD_SCAN`, `VXS_ERR_POSE_REQUIRED`,
/// `VXS_ERR_NON_FINITE_OUTPUT`.
///
/// Not thread-safe for one policy; distinct policies may step concurrently.
///
/// # Safety
/// `p` must be NULL or a policy from `vxs_policy_init` whose workspace and model bytes are
/// still valid (or at least point at readable memory of a policy's size); `scan` must be
/// NULL or point at a readable `vxs_laser_scan` whose `ranges` (when non-NULL) holds `len`
/// readable floats; `pose` must be NULL or point at a readable `vxs_pose2d`; `out` must be
/// NULL or point at a writable `vxs_action`.
#[no_mangle]
pub unsafe extern "C" fn vxs_policy_step(
    p: *mut vxs_policy,
    scan: *const vxs_laser_scan,
    pose: *const vxs_pose2d,
    out: *mut vxs_action,
) -> vxs_status {
    if out.is_null() {
        return VXS_ERR_NULL;
    }
    if !aligned(out) {
        return VXS_ERR_MISALIGNED_POINTER;
    }
    // Before the overlap check: an `out` inside the workspace must not be written.
    // SAFETY: `p` per the contract.
    let policy = match unsafe { policy_mut(p) } {
        Ok(policy) => policy,
        Err(s) => {
            // SAFETY: non-NULL, aligned and writable per the contract, and `p` holds no
            // policy whose workspace it could lie in.
            unsafe { out.write(vxs_action { v: 0.0, w: 0.0 }) };
            return s;
        }
    };
    if policy.inside(out as usize, size_of::<vxs_action>()) {
        return VXS_ERR_OVERLAP;
    }
    // SAFETY: non-NULL, aligned, writable and outside the workspace.
    unsafe { out.write(vxs_action { v: 0.0, w: 0.0 }) };
    // SAFETY: `scan` and `pose` per the contract.
    match unsafe { step(policy, scan, pose) } {
        Ok(a) => {
            // SAFETY: as above.
            unsafe { out.write(a) };
            VXS_OK
        }
        Err(s) => s,
    }
}

/// # Safety
/// As [`vxs_policy_step`].
unsafe fn step(
    policy: &mut vxs_policy,
    scan: *const vxs_laser_scan,
    pose: *const vxs_pose2d,
) -> Result<vxs_action, vxs_status> {
    if scan.is_null() {
        return Err(VXS_ERR_NULL);
    }
    if !aligned(scan) {
        return Err(VXS_ERR_MISALIGNED_POINTER);
    }
    if policy.inside(scan as usize, size_of::<vxs_laser_scan>()) {
        return Err(VXS_ERR_OVERLAP);
    }
    // SAFETY: non-NULL, aligned, readable per the contract; a plain-data copy.
    let s = unsafe { scan.read() };
    let pose = if pose.is_null() {
        None
    } else {
        if !aligned(pose) {
            return Err(VXS_ERR_MISALIGNED_POINTER);
        }
        if policy.inside(pose as usize, size_of::<vxs_pose2d>()) {
            return Err(VXS_ERR_OVERLAP);
        }
        // SAFETY: non-NULL, aligned, readable per the contract; a plain-data copy.
        let q = unsafe { pose.read() };
        Some(Pose2 {
            x: q.x,
            y: q.y,
            yaw: q.yaw,
        })
    };
    if s.ranges.is_null() {
        return Err(if s.len == 0 {
            VXS_ERR_EMPTY_SCAN
        } else {
            VXS_ERR_NULL
        });
    }
    if s.len == 0 {
        return Err(VXS_ERR_EMPTY_SCAN);
    }
    if !aligned(s.ranges) {
        return Err(VXS_ERR_MISALIGNED_POINTER);
    }
    let bytes = s
        .len
        .checked_mul(size_of::<f32>())
        .filter(|&b| b <= isize::MAX as usize)
        .ok_or(VXS_ERR_BAD_SCAN)?;
    if policy.inside(s.ranges as usize, bytes) {
        return Err(VXS_ERR_OVERLAP);
    }
    if !s.angle_increment.is_finite() || s.angle_increment == 0.0 || !s.angle_min.is_finite() {
        return Err(VXS_ERR_BAD_SCAN);
    }
    // SAFETY: non-NULL, aligned, `len` readable floats outside the workspace, per the
    // contract; the slice does not outlive this call.
    let ranges = unsafe { core::slice::from_raw_parts(s.ranges, s.len) };
    let laser = LaserScan {
        angle_min: s.angle_min,
        angle_increment: s.angle_increment,
        ranges,
        range_min: s.range_min,
        range_max: s.range_max,
    };
    let a = policy
        .policy()
        .step_laser(&laser, pose.as_ref())
        .map_err(status_of)?;
    Ok(vxs_action { v: a.v, w: a.w })
}

/// Starts a new episode: recurrent state to zero and, for map-input models, an empty map
/// (a new odom frame). Does nothing when `p` is NULL or not a policy.
///
/// # Safety
/// As `p` of `vxs_policy_step`.
#[no_mangle]
pub unsafe extern "C" fn vxs_policy_reset(p: *mut vxs_policy) {
    // SAFETY: per the contract.
    if let Ok(policy) = unsafe { policy_mut(p) } {
        policy.policy().reset();
    }
}

/// Bare metal: a panic (unreachable by design) executes a permanently undefined
/// instruction, a fault the firmware's fault handler sees.
#[cfg(target_os = "none")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {
        #[cfg(target_arch = "arm")]
        // SAFETY: `udf` only raises the UsageFault/HardFault exception.
        unsafe {
            core::arch::asm!("udf #0")
        };
    }
}

/// Bare metal: an allocator that refuses every request, so that nothing linked into the
/// library can allocate (the runtime, built without `std`, never does).
#[cfg(target_os = "none")]
struct NoAlloc;

// SAFETY: `alloc` always returns null, which the GlobalAlloc contract allows (allocation
// failure); `dealloc` can only be reached with a pointer from `alloc`, which cannot exist.
#[cfg(target_os = "none")]
unsafe impl core::alloc::GlobalAlloc for NoAlloc {
    unsafe fn alloc(&self, _: core::alloc::Layout) -> *mut u8 {
        ptr::null_mut()
    }
    unsafe fn dealloc(&self, _: *mut u8, _: core::alloc::Layout) {}
}

#[cfg(target_os = "none")]
#[global_allocator]
static ALLOCATOR: NoAlloc = NoAlloc;
