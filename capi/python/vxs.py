"""Thin Python binding of the DREAMer-VXS C API (libvxs.so), with ctypes only.

    import vxs
    policy = vxs.Policy(open("policy.vxs", "rb").read())          # or vxs.Policy.load(path)
    v, w = policy.step(ranges, angle_min=-3.14159265, angle_increment=0.00872664626,
                       range_min=0.1, range_max=12.0, pose=(x, y, yaw))
    policy.reset()

The library is found at `library=` (a path), else at $VXS_LIBRARY, else by the system's
search for "vxs" (ctypes.util.find_library). Every failure raises `vxs.VxsError`, whose
`status` is the C `vxs_status` value and whose message is `vxs_status_str`. Ranges follow
REP 117 (NaN and infinities are valid input); `pose` is the odometry pose `(x, y, yaw)`
(metres, radians), needed by map-input models and ignored by scan-only ones.
"""

import ctypes
import ctypes.util
import os

__all__ = ["Policy", "VxsError", "load_library", "status_str", "OK"]

OK = 0
# The vxs_status values of include/vxs.h.
STATUS = {
    "VXS_OK": 0,
    "VXS_ERR_NULL": 1,
    "VXS_ERR_MISALIGNED_POINTER": 2,
    "VXS_ERR_MODEL_MISALIGNED": 3,
    "VXS_ERR_WORKSPACE_MISALIGNED": 4,
    "VXS_ERR_WORKSPACE_TOO_SMALL": 5,
    "VXS_ERR_OVERLAP": 6,
    "VXS_ERR_TRUNCATED": 7,
    "VXS_ERR_BAD_MAGIC": 8,
    "VXS_ERR_VERSION": 9,
    "VXS_ERR_CRC": 10,
    "VXS_ERR_HEADER": 11,
    "VXS_ERR_ARCH": 12,
    "VXS_ERR_MISSING_TENSOR": 13,
    "VXS_ERR_UNEXPECTED_TENSOR": 14,
    "VXS_ERR_TENSOR_SHAPE": 15,
    "VXS_ERR_TENSOR_PRECISION": 16,
    "VXS_ERR_TENSOR_BOUNDS": 17,
    "VXS_ERR_NON_FINITE_WEIGHT": 18,
    "VXS_ERR_EMPTY_SCAN": 19,
    "VXS_ERR_BAD_SCAN": 20,
    "VXS_ERR_POSE_REQUIRED": 21,
    "VXS_ERR_NON_FINITE_OUTPUT": 22,
    "VXS_ERR_BAD_POLICY": 23,
    "VXS_ERR_INTERNAL": 24,
}
STATUS_NAME = {v: k for k, v in STATUS.items()}


class LaserScan(ctypes.Structure):
    """struct vxs_laser_scan."""

    _fields_ = [
        ("ranges", ctypes.POINTER(ctypes.c_float)),
        ("len", ctypes.c_size_t),
        ("angle_min", ctypes.c_float),
        ("angle_increment", ctypes.c_float),
        ("range_min", ctypes.c_float),
        ("range_max", ctypes.c_float),
    ]


class Pose2d(ctypes.Structure):
    """struct vxs_pose2d."""

    _fields_ = [("x", ctypes.c_float), ("y", ctypes.c_float), ("yaw", ctypes.c_float)]


class Action(ctypes.Structure):
    """struct vxs_action."""

    _fields_ = [("v", ctypes.c_float), ("w", ctypes.c_float)]


_lib = None


def load_library(library=None):
    """Loads libvxs.so (once) and declares its functions' types; returns the ctypes CDLL."""
    global _lib
    if _lib is not None and library is None:
        return _lib
    path = library or os.environ.get("VXS_LIBRARY") or ctypes.util.find_library("vxs")
    if not path:
        raise OSError("libvxs.so not found: pass library=PATH or set VXS_LIBRARY")
    lib = ctypes.CDLL(path)
    status = ctypes.c_int32
    lib.vxs_status_str.argtypes = [ctypes.c_int32]
    lib.vxs_status_str.restype = ctypes.c_char_p
    lib.vxs_workspace_bytes.argtypes = [
        ctypes.c_void_p,
        ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_size_t),
    ]
    lib.vxs_workspace_bytes.restype = status
    lib.vxs_policy_init.argtypes = [
        ctypes.c_void_p,
        ctypes.c_size_t,
        ctypes.c_void_p,
        ctypes.c_size_t,
        ctypes.POINTER(ctypes.c_void_p),
    ]
    lib.vxs_policy_init.restype = status
    lib.vxs_policy_step.argtypes = [
        ctypes.c_void_p,
        ctypes.POINTER(LaserScan),
        ctypes.POINTER(Pose2d),
        ctypes.POINTER(Action),
    ]
    lib.vxs_policy_step.restype = status
    lib.vxs_policy_reset.argtypes = [ctypes.c_void_p]
    lib.vxs_policy_reset.restype = None
    _lib = lib
    return lib


def status_str(status, library=None):
    """vxs_status_str: the library's text for any integer."""
    return load_library(library).vxs_status_str(int(status)).decode()


class VxsError(Exception):
    """A call returned a status other than VXS_OK."""

    def __init__(self, status, message):
        super().__init__(f"{STATUS_NAME.get(status, status)}: {message}")
        self.status = status


def _aligned_copy(data):
    """`data` in a buffer of 8-byte words (the alignment the library needs)."""
    n = len(data)
    buf = (ctypes.c_uint64 * max(1, (n + 7) // 8))()
    ctypes.memmove(buf, bytes(data), n)
    return buf, n


class Policy:
    """A policy over a private, aligned copy of the model bytes and its own workspace."""

    def __init__(self, model, library=None):
        lib = load_library(library)
        self._lib = lib
        # The library reads the weights in place: the copy lives as long as this object.
        self._model, self._model_len = _aligned_copy(model)
        need = ctypes.c_size_t(0)
        self._check(lib.vxs_workspace_bytes(self._model, self._model_len, ctypes.byref(need)))
        self.workspace_bytes = need.value
        self._ws = (ctypes.c_uint64 * max(1, (need.value + 7) // 8))()
        handle = ctypes.c_void_p()
        self._check(
            lib.vxs_policy_init(
                self._model, self._model_len, self._ws, need.value, ctypes.byref(handle)
            )
        )
        self._p = handle

    @classmethod
    def load(cls, path, library=None):
        """A policy from a model file."""
        with open(path, "rb") as f:
            return cls(f.read(), library)

    def _check(self, status):
        if status != OK:
            raise VxsError(status, self._lib.vxs_status_str(status).decode())

    def step(
        self,
        ranges,
        angle_min=0.0,
        angle_increment=None,
        range_min=0.0,
        range_max=float("inf"),
        pose=None,
    ):
        """One control step; returns `(v, w)` in m/s and rad/s.

        `ranges`: any sequence of floats (metres; REP 117). `angle_increment` defaults to a
        full circle over the beams. `pose`: `(x, y, yaw)` or None.
        """
        n = len(ranges)
        buf = (ctypes.c_float * max(1, n))(*ranges)
        if angle_increment is None:
            angle_increment = 6.283185307179586 / n if n else 0.0
        scan = LaserScan(
            ctypes.cast(buf, ctypes.POINTER(ctypes.c_float)),
            n,
            angle_min,
            angle_increment,
            range_min,
            range_max,
        )
        q = None if pose is None else ctypes.byref(Pose2d(*pose))
        a = Action()
        self._check(self._lib.vxs_policy_step(self._p, ctypes.byref(scan), q, ctypes.byref(a)))
        return a.v, a.w

    def reset(self):
        """Starts a new episode (recurrent state and map cleared)."""
        self._lib.vxs_policy_reset(self._p)
