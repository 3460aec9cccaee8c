#!/usr/bin/env python3
"""Writes trainer/tests/data/room.mcap, the ROS 2 bag the replay tests read.

An independent writer: the PyPI `mcap-ros2-support` package (`pip install
mcap-ros2-support`), which serialises from the .msg definitions below. Only this script
needs it; the tests read the committed file.

The bag: a robot drives 3 s through a 6 m x 4 m room (walls at x = -3, 3 and y = -2, 2),
recorded at 10 Hz of LaserScan on /scan and 20 Hz of Odometry on /odom, zstd-compressed
chunks as rosbag2 writes them when asked to compress:
  - scans 0-9: 360 beams over the full circle (angle_min -pi);
  - scans 10-19: 720 beams over 270 degrees;
  - scans 20-29: 1081 beams over 270 degrees (0.25 degree steps);
  every scan has beam 5 NaN, beam 6 +inf, beam 7 -inf and beam 8 below range_min;
  - 2 Twist messages on /cmd_vel (another type: replay ignores the topic);
  - 1 message on /scan whose bytes are no LaserScan (replay skips and counts it).
Ranges are exact ray casts against the walls (float32), so the map the replay builds
shows the room.

usage: python3 make_bag.py [OUT.mcap]
"""

import math
import os
import sys

from mcap_ros2.writer import Writer

HEADER = """
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

LASER_SCAN = """std_msgs/Header header
float32 angle_min
float32 angle_max
float32 angle_increment
float32 time_increment
float32 scan_time
float32 range_min
float32 range_max
float32[] ranges
float32[] intensities
================================================================================
MSG: std_msgs/Header""" + HEADER

GEOMETRY = """
================================================================================
MSG: geometry_msgs/PoseWithCovariance
Pose pose
float64[36] covariance
================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
================================================================================
MSG: geometry_msgs/TwistWithCovariance
Twist twist
float64[36] covariance
================================================================================
MSG: geometry_msgs/Twist
Vector3 linear
Vector3 angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""

ODOMETRY = """std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist""" + GEOMETRY + """
================================================================================
MSG: std_msgs/Header""" + HEADER

TWIST = """Vector3 linear
Vector3 angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""

T0 = 1_700_000_000  # s
ROOM = (-3.0, 3.0, -2.0, 2.0)
RANGE_MIN, RANGE_MAX = 0.05, 12.0


def pose_at(t):
    """The robot's pose at t seconds: forward along x while turning left slowly."""
    return -1.5 + 0.3 * t, -0.5 + 0.1 * t, 0.2 * t


def cast(x, y, a):
    """Distance from (x, y) along angle a to the room's walls."""
    c, s = math.cos(a), math.sin(a)
    best = math.inf
    x0, x1, y0, y1 = ROOM
    if c > 1e-12:
        best = min(best, (x1 - x) / c)
    if c < -1e-12:
        best = min(best, (x0 - x) / c)
    if s > 1e-12:
        best = min(best, (y1 - y) / s)
    if s < -1e-12:
        best = min(best, (y0 - y) / s)
    return best


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def scan_msg(k, ns):
    t = k * 0.1
    x, y, yaw = pose_at(t)
    if k < 10:
        n, amin, inc = 360, -math.pi, 2 * math.pi / 360
    elif k < 20:
        n, amin, inc = 720, -math.radians(135), math.radians(270) / 720
    else:
        n, amin, inc = 1081, -math.radians(135), math.radians(0.25)
    ranges = [cast(x, y, yaw + amin + i * inc) for i in range(n)]
    ranges[5], ranges[6], ranges[7], ranges[8] = math.nan, math.inf, -math.inf, 0.01
    return {
        "header": {"stamp": stamp(ns), "frame_id": "laser"},
        "angle_min": amin,
        "angle_max": amin + (n - 1) * inc,
        "angle_increment": inc,
        "time_increment": 0.0,
        "scan_time": 0.1,
        "range_min": RANGE_MIN,
        "range_max": RANGE_MAX,
        "ranges": ranges,
        "intensities": [],
    }


def odom_msg(j, ns):
    t = j * 0.05
    x, y, yaw = pose_at(t)
    return {
        "header": {"stamp": stamp(ns), "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
            },
            "covariance": [0.0] * 36,
        },
        "twist": {
            "twist": {"linear": {"x": 0.3, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.2}},
            "covariance": [0.0] * 36,
        },
    }


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "room.mcap")
    with open(out, "wb") as f:
        w = Writer(f)
        scan_schema = w.register_msgdef("sensor_msgs/msg/LaserScan", LASER_SCAN)
        odom_schema = w.register_msgdef("nav_msgs/msg/Odometry", ODOMETRY)
        twist_schema = w.register_msgdef("geometry_msgs/msg/Twist", TWIST)
        base = T0 * 1_000_000_000
        events = []
        for j in range(60):
            ns = base + j * 50_000_000
            events.append((ns, 0, "/odom", odom_schema, odom_msg(j, ns)))
        for k in range(30):
            # 1 ms after the odometry of the same instant, as a driver's scan would arrive.
            ns = base + k * 100_000_000 + 1_000_000
            events.append((ns, 1, "/scan", scan_schema, scan_msg(k, ns)))
        for k in (3, 17):
            ns = base + k * 100_000_000 + 2_000_000
            events.append((ns, 2, "/cmd_vel", twist_schema,
                           {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.5}}))
        events.sort(key=lambda e: (e[0], e[1]))
        for ns, _, topic, schema, msg in events:
            w.write_message(topic, schema, msg, log_time=ns, publish_time=ns)
        # Bytes that are no LaserScan, on /scan (through the underlying MCAP writer: the ROS 2
        # writer only writes valid messages). Encapsulation header, then 6 bytes.
        junk_ns = base + 3_050_000_000
        w._writer.add_message(channel_id=w._channel_ids["/scan"], log_time=junk_ns,
                              publish_time=junk_ns, sequence=0,
                              data=bytes([0, 1, 0, 0, 1, 2, 3, 4, 5, 6]))
        w.finish()
    print(f"wrote {out} ({os.path.getsize(out)} bytes)")


if __name__ == "__main__":
    main()
