"""Steps a model through vxs.py on the seeded scans of tests/c/step.c and prints the same
lines (`step T status S v XXXXXXXX w XXXXXXXX`), then checks a few errors.

    python3 test_vxs.py LIBVXS.so MODEL.vxs SEED STEPS WITH_POSE

Run by tests/python.rs, which compares the lines with the Rust runtime's actions.
"""

import math
import os
import struct
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vxs  # noqa: E402


def f32(x):
    """Rounds to the nearest float32: one float32 operation on float32 operands, done in
    double and rounded once, gives the float32 result exactly."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def bits(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


class Rng:
    """xorshift32, as next_u32 in step.c."""

    def __init__(self, seed):
        self.x = seed or 1

    def next_u32(self):
        x = self.x
        x ^= (x << 13) & 0xFFFFFFFF
        x ^= x >> 17
        x ^= (x << 5) & 0xFFFFFFFF
        self.x = x
        return x

    def next_unit(self):
        return f32((self.next_u32() >> 8) * (1.0 / 16777216.0))


def make_scan(t, rng):
    n = 720 if t % 2 == 0 else 500
    ranges = []
    for i in range(n):
        r = f32(f32(0.2) + f32(6.0 * rng.next_unit()))
        if i % 37 == 5:
            r = math.nan
        if i % 53 == 7:
            r = math.inf
        if i % 71 == 11:
            r = -math.inf
        ranges.append(r)
    even = t % 2 == 0
    angle_min = f32(-3.14159265) if even else 3.0
    angle_increment = f32(0.00872664626) if even else f32(-0.0125663706)
    pose = (f32(f32(0.05) * t), f32(f32(-0.02) * t), f32(f32(0.03) * t))
    return ranges, angle_min, angle_increment, pose


def main():
    lib, model_path, seed, steps, with_pose = sys.argv[1:6]
    seed, steps, with_pose = int(seed), int(steps), with_pose == "1"
    vxs.load_library(lib)
    with open(model_path, "rb") as f:
        model = f.read()
    policy = vxs.Policy(model)
    print(f"workspace_bytes {policy.workspace_bytes}")
    rng = Rng(seed)
    for t in range(steps):
        ranges, angle_min, angle_increment, pose = make_scan(t, rng)
        try:
            v, w = policy.step(
                ranges,
                angle_min=angle_min,
                angle_increment=angle_increment,
                range_min=0.1,
                range_max=6.0,
                pose=pose if with_pose else None,
            )
            status = vxs.OK
        except vxs.VxsError as e:
            status, v, w = e.status, 0.0, 0.0
        print(f"step {t} status {status} v {bits(v):08x} w {bits(w):08x}")
    print(f"done steps={steps}")

    # Errors are exceptions carrying the status.
    # Half a file fails its CRC-32 (10); an empty one is truncated (7); zeros have no magic (8).
    for bad, want in [(model[: len(model) // 2], 10), (b"", 7), (b"\0" * 64, 8)]:
        try:
            vxs.Policy(bad)
        except vxs.VxsError as e:
            assert e.status == want, (e.status, want)
        else:
            raise AssertionError("a damaged model was accepted")
    for kwargs, want in [({"angle_increment": 0.0}, 20), ({"angle_increment": math.nan}, 20)]:
        try:
            policy.step([1.0] * 360, pose=(0.0, 0.0, 0.0), **kwargs)
        except vxs.VxsError as e:
            assert e.status == want, (e.status, want)
        else:
            raise AssertionError(f"{kwargs} accepted")
    try:
        policy.step([], pose=(0.0, 0.0, 0.0))
    except vxs.VxsError as e:
        assert e.status == 19, e.status
    else:
        raise AssertionError("an empty scan was accepted")
    assert vxs.status_str(0) == "ok"
    assert vxs.status_str(12345) == "unknown status"
    assert vxs.status_str(-1) == "unknown status"
    for name, value in vxs.STATUS.items():
        assert vxs.status_str(value) != "unknown status", name
    # The table covers every status the library knows.
    assert vxs.status_str(max(vxs.STATUS.values()) + 1) == "unknown status"
    policy.reset()
    print("python: ok")


if __name__ == "__main__":
    main()
