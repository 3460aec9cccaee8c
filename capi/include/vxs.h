/* vxs.h: C API of the DREAMer-VXS policy runtime (library libvxs: libvxs.a, libvxs.so).
 *
 * Generated from capi/src/lib.rs by cbindgen; do not edit by hand.
 *
 * Memory: the caller owns everything. Size a workspace with vxs_workspace_bytes, build a
 * policy inside it with vxs_policy_init, then call vxs_policy_step once per scan. Nothing
 * is allocated; there is no destroy function (free the workspace when done). The model
 * bytes are read in place: keep them allocated and unchanged while the policy is used.
 *
 * Alignment: model bytes at a multiple of VXS_MODEL_ALIGN (4), workspace at a multiple of
 * VXS_WORKSPACE_ALIGN (8); both are checked (VXS_ERR_MODEL_MISALIGNED,
 * VXS_ERR_WORKSPACE_MISALIGNED).
 *
 * Errors: every function returns a vxs_status (VXS_OK == 0); no input, NULL included,
 * crashes the library. vxs_status_str describes any value.
 */

#ifndef VXS_H
#define VXS_H

#include <stddef.h>
#include <stdint.h>

/**
 * Required alignment of the model bytes' first byte, in bytes: the runtime reads f32
 * weights in place and every block sits at a multiple of 16 from the file start.
 * (`malloc`, or a `uint32_t` array, gives at least this.)
 */
#define VXS_MODEL_ALIGN 4

/**
 * Required alignment of the workspace's first byte, in bytes (`malloc` on any 32- or
 * 64-bit C library gives at least this; for a static buffer use
 * `_Alignas(VXS_WORKSPACE_ALIGN)` or a `uint64_t` array).
 */
#define VXS_WORKSPACE_ALIGN 8

/**
 * Result of every call. `VXS_OK` is zero; every error is a distinct positive value.
 *
 * Functions only ever return the values listed here; `vxs_status_str` accepts any
 * integer.
 */
typedef enum vxs_status {
  /**
   * Success.
   */
  VXS_OK = 0,
  /**
   * A pointer argument that must not be NULL is NULL (the model, the workspace, the
   * policy, the scan, the scan's `ranges` when `len > 0`, or an output pointer).
   */
  VXS_ERR_NULL = 1,
  /**
   * A pointer argument (policy, scan, ranges, pose, output) is not aligned for its type.
   */
  VXS_ERR_MISALIGNED_POINTER = 2,
  /**
   * The model bytes do not start at a multiple of `VXS_MODEL_ALIGN`, or the file places
   * an f32 block at an offset that is not a multiple of 4.
   */
  VXS_ERR_MODEL_MISALIGNED = 3,
  /**
   * The workspace does not start at a multiple of `VXS_WORKSPACE_ALIGN`.
   */
  VXS_ERR_WORKSPACE_MISALIGNED = 4,
  /**
   * The workspace is shorter than `vxs_workspace_bytes` says.
   */
  VXS_ERR_WORKSPACE_TOO_SMALL = 5,
  /**
   * The workspace overlaps the model bytes, or a step's scan, ranges, pose or output lies
   * inside the policy's workspace.
   */
  VXS_ERR_OVERLAP = 6,
  /**
   * The model bytes end before the structure they must hold.
   */
  VXS_ERR_TRUNCATED = 7,
  /**
   * The model bytes do not start with the magic `VXSMODEL`.
   */
  VXS_ERR_BAD_MAGIC = 8,
  /**
   * The model file's format version is not one this library reads.
   */
  VXS_ERR_VERSION = 9,
  /**
   * The CRC-32 at the end of the model file does not match its contents (a damaged file).
   */
  VXS_ERR_CRC = 10,
  /**
   * The model file's header does not decode, or has bytes left over.
   */
  VXS_ERR_HEADER = 11,
  /**
   * The model's architecture is invalid or not supported by this library.
   */
  VXS_ERR_ARCH = 12,
  /**
   * A tensor the architecture needs is missing from the model file.
   */
  VXS_ERR_MISSING_TENSOR = 13,
  /**
   * The model file names a tensor the architecture does not have, or names one twice.
   */
  VXS_ERR_UNEXPECTED_TENSOR = 14,
  /**
   * A tensor's shape disagrees with the architecture.
   */
  VXS_ERR_TENSOR_SHAPE = 15,
  /**
   * A tensor's precision is not allowed for it or for the file's version.
   */
  VXS_ERR_TENSOR_PRECISION = 16,
  /**
   * A tensor's byte range lies outside the file or has the wrong length.
   */
  VXS_ERR_TENSOR_BOUNDS = 17,
  /**
   * A weight, bias or scale in the model file is NaN or infinite.
   */
  VXS_ERR_NON_FINITE_WEIGHT = 18,
  /**
   * The scan has no beams (`len == 0`).
   */
  VXS_ERR_EMPTY_SCAN = 19,
  /**
   * The scan's `angle_increment` is zero or not finite, its `angle_min` is not finite, or
   * its `len` is too large to address.
   */
  VXS_ERR_BAD_SCAN = 20,
  /**
   * The model reads the robot's map and the step was given no pose (`pose == NULL`).
   */
  VXS_ERR_POSE_REQUIRED = 21,
  /**
   * The network produced a NaN or infinite action (only possible with extreme weights);
   * the recurrent state was reset, the next step starts a new episode.
   */
  VXS_ERR_NON_FINITE_OUTPUT = 22,
  /**
   * The policy pointer does not point at a policy made by `vxs_policy_init` (for example a
   * workspace that was never initialised, was overwritten, or was copied elsewhere).
   */
  VXS_ERR_BAD_POLICY = 23,
  /**
   * An error this version of the library has no specific status for (a bug: please
   * report it).
   */
  VXS_ERR_INTERNAL = 24,
  /**
   * Not a status: makes the enum 32 bits wide under every C ABI, including those with
   * short enums (arm-none-eabi-gcc's default), so it always matches the library.
   */
  VXS_STATUS_MAX = 2147483647,
} vxs_status;

/**
 * The policy: opaque to C. It lives at the start of the caller's workspace (made by
 * `vxs_policy_init`) and owns nothing: when it is no longer needed, free or reuse the
 * workspace; there is no destroy function.
 */
typedef struct vxs_policy vxs_policy;

/**
 * A `sensor_msgs/LaserScan`-style scan, any beam count and angular coverage.
 *
 * Each reading is put into the model's beam bin nearest its angle (the bin keeps its
 * smallest reading); `ranges` follow REP 117: `+inf` is no return within range (free space
 * out to the model's range), `-inf` too close to measure (counts as 0 m), NaN and finite
 * values outside `[range_min, range_max]` are invalid and ignored. A bin without any
 * reading (behind a scanner of less than 360 degrees, or only invalid ones) is unknown: it
 * reads as an invalid beam (0 m) and the map is left alone along it. None of these is an
 * error.
 */
typedef struct vxs_laser_scan {
  /**
   * `len` ranges in metres (4-byte aligned; must not lie inside the policy's workspace).
   */
  const float *ranges;
  /**
   * Number of ranges; at least 1.
   */
  size_t len;
  /**
   * Angle of `ranges[0]` in radians, counter-clockwise from the robot's heading.
   */
  float angle_min;
  /**
   * Angle between consecutive ranges in radians: finite and non-zero (negative for a
   * clockwise scanner).
   */
  float angle_increment;
  /**
   * Smallest valid range in metres.
   */
  float range_min;
  /**
   * Largest valid range in metres.
   */
  float range_max;
} vxs_laser_scan;

/**
 * The robot's odometry pose in the odom frame (REP 105).
 */
typedef struct vxs_pose2d {
  /**
   * Forward position in metres.
   */
  float x;
  /**
   * Left position in metres.
   */
  float y;
  /**
   * Heading in radians, counter-clockwise from +x.
   */
  float yaw;
} vxs_pose2d;

/**
 * A command for the robot.
 */
typedef struct vxs_action {
  /**
   * Linear velocity in m/s, in `[0, v_max]` of the model.
   */
  float v;
  /**
   * Angular velocity in rad/s, in `[-w_max, w_max]` of the model.
   */
  float w;
} vxs_action;

#ifdef __cplusplus
extern "C" {
#endif // __cplusplus

/**
 * A static, NUL-terminated English description of `s`, for logs. Accepts any integer:
 * values that are not a status give `"unknown status"`. Never NULL.
 */
const char *vxs_status_str(vxs_status s);

/**
 * Validates the model and writes the number of workspace bytes a policy for it needs to
 * `*out_bytes` (0 on error).
 *
 * The figure depends on the model and on the target (the policy's own part is smaller on
 * 32-bit targets): call this on the target itself, or size a static buffer generously and
 * let `vxs_policy_init` check it. The model goes through the same validation as in
 * `vxs_policy_init` (magic, version, CRC-32, header, every tensor), so its status tells
 * whether the file is usable.
 *
 * Errors: `VXS_ERR_NULL` (`model` or `out_bytes`), `VXS_ERR_MISALIGNED_POINTER`
 * (`out_bytes`), `VXS_ERR_MODEL_MISALIGNED`, and any model-file status
 * (`VXS_ERR_TRUNCATED` ... `VXS_ERR_NON_FINITE_WEIGHT`).
 *
 * # Safety
 * `model` must be NULL or point at `model_len` readable bytes; `out_bytes` must be NULL or
 * point at a writable `size_t`.
 */
enum vxs_status vxs_workspace_bytes(const uint8_t *model, size_t model_len, size_t *out_bytes);

/**
 * Validates the model and builds a policy inside `workspace`; `*out` is set to the
 * policy (NULL on error). The recurrent state starts at zero (a new episode).
 *
 * Memory: `workspace` must be at least `vxs_workspace_bytes` bytes, start at a multiple of
 * `VXS_WORKSPACE_ALIGN`, and must not overlap the model bytes; the policy lives inside it
 * (`*out` points into it), so the workspace must stay allocated, and must not be moved,
 * copied into or written to, for as long as the policy is used. Its previous contents do
 * not matter (they are overwritten). The model's weights are read in place: the model
 * bytes must stay allocated and unchanged for as long as the policy is used. One model's
 * bytes can back any number of policies, each with its own workspace.
 *
 * Errors: `VXS_ERR_NULL` (`model`, `workspace` or `out`), `VXS_ERR_MISALIGNED_POINTER`
 * (`out`), `VXS_ERR_MODEL_MISALIGNED`, `VXS_ERR_WORKSPACE_MISALIGNED`,
 * `VXS_ERR_WORKSPACE_TOO_SMALL`, `VXS_ERR_OVERLAP`, and any model-file status. On error
 * the workspace's contents are unspecified (it holds no policy).
 *
 * # Safety
 * `model` must be NULL or point at `model_len` readable bytes that stay allocated and
 * unchanged while the policy is used; `workspace` must be NULL or point at
 * `workspace_bytes` writable bytes that stay allocated (and are not otherwise accessed)
 * while the policy is used; `out` must be NULL or point at a writable `vxs_policy *`.
 */
enum vxs_status vxs_policy_init(const uint8_t *model,
                                size_t model_len,
                                void *workspace,
                                size_t workspace_bytes,
                                struct vxs_policy **out);

/**
 * One control step: resamples `scan` to the model's beams, updates the map (map-input
 * models), runs the network and writes the command to `*out`.
 *
 * `pose` is the odometry pose at the scan's time: models that read the robot's map need
 * it (`VXS_ERR_POSE_REQUIRED` when NULL), scan-only models ignore it (pass NULL). A
 * non-finite pose adds nothing to the map. NaN and infinite ranges are valid input
 * (REP 117, see `vxs_laser_scan`).
 *
 * On any error except a NULL or misaligned `out`, `*out` is set to `{0, 0}` (stop), so a
 * caller may always send `*out` to the motors. A failed step leaves the recurrent state as
 * it was, except `VXS_ERR_NON_FINITE_OUTPUT`, which resets it.
 *
 * Errors: `VXS_ERR_NULL` (`p`, `scan`, `scan->ranges` or `out`),
 * `VXS_ERR_MISALIGNED_POINTER`, `VXS_ERR_BAD_POLICY`, `VXS_ERR_OVERLAP` (an argument lies
 * inside the workspace), `VXS_ERR_EMPTY_SCAN`, `VXS_ERR_BAD_SCAN`, `VXS_ERR_POSE_REQUIRED`,
 * `VXS_ERR_NON_FINITE_OUTPUT`.
 *
 * Not thread-safe for one policy; distinct policies may step concurrently.
 *
 * # Safety
 * `p` must be NULL or a policy from `vxs_policy_init` whose workspace and model bytes are
 * still valid (or at least point at readable memory of a policy's size); `scan` must be
 * NULL or point at a readable `vxs_laser_scan` whose `ranges` (when non-NULL) holds `len`
 * readable floats; `pose` must be NULL or point at a readable `vxs_pose2d`; `out` must be
 * NULL or point at a writable `vxs_action`.
 */
enum vxs_status vxs_policy_step(struct vxs_policy *p,
                                const struct vxs_laser_scan *scan,
                                const struct vxs_pose2d *pose,
                                struct vxs_action *out);

/**
 * Starts a new episode: recurrent state to zero and, for map-input models, an empty map
 * (a new odom frame). Does nothing when `p` is NULL or not a policy.
 *
 * # Safety
 * As `p` of `vxs_policy_step`.
 */
void vxs_policy_reset(struct vxs_policy *p);

#ifdef __cplusplus
}  // extern "C"
#endif  // __cplusplus

#endif  /* VXS_H */
