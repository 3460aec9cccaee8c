#!/usr/bin/env python3
"""An independent DDS peer for vxs-node (Eclipse Cyclone DDS, the PyPI `cyclonedds` package).

Run by scripts/node-test inside a network namespace with only loopback. It starts
`vxs-node`, plays a robot on the ROS 2 topics (DDS names rt/scan, rt/odom, rt/cmd_vel, types
sensor_msgs::msg::dds_::LaserScan_ and so on) and checks:

  1. before any scan, the watchdog publishes zero Twists and logs it;
  2. lockstep driving: each published scan (360, 720 and 1081 beams, 270-degree fields of
     view, NaN / +inf / -inf ranges) with its odometry gives one Twist, and the Twists equal
     the runtime's step on the same messages (the bytes sent are replayed through
     `step_cdr`, the runtime without DDS), bit for bit;
  3. garbage (bytes that are no LaserScan, an empty scan, a zero angle increment, a zero
     quaternion) is logged and skipped: the node keeps running and driving;
  4. when the scans stop, zero Twists come within the watchdog time (plus slack);
  5. SIGINT: the node exits 0 (its last zero Twist cannot be told from the watchdog's here).

usage: dds_peer.py --node BIN --step-cdr BIN --model FILE.vxs --work DIR [--map]
"""

import argparse
import math
import os
import random
import signal
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
import cyclonedds.idl.types as t
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: t.float32 = 0.0
    angle_max: t.float32 = 0.0
    angle_increment: t.float32 = 0.0
    time_increment: t.float32 = 0.0
    scan_time: t.float32 = 0.0
    range_min: t.float32 = 0.0
    range_max: t.float32 = 0.0
    ranges: t.sequence[t.float32] = field(default_factory=list)
    intensities: t.sequence[t.float32] = field(default_factory=list)


@dataclass
class Garbage(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    """Same type name as a LaserScan, other layout: the node receives bytes that are no scan."""
    junk: t.sequence[t.uint8] = field(default_factory=list)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


def log(msg):
    print(f"dds_peer: {msg}", file=sys.stderr, flush=True)


def fail(msg):
    log(f"FAIL: {msg}")
    raise SystemExit(1)


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def make_scan(k, rng):
    """Scan k: 360 (full circle), 720 or 1081 beams (270 degrees), with NaN and infinities."""
    n = (360, 720, 1081)[k % 3]
    if n == 360:
        amin, inc = 0.0, 2 * math.pi / 360
    else:
        fov = math.radians(270)
        amin, inc = -fov / 2, fov / (n - 1)
    ranges = [f32(0.3 + 4.0 * rng.random()) for _ in range(n)]
    for i in rng.sample(range(n), 12):
        ranges[i] = rng.choice([math.nan, math.inf, -math.inf, 40.0])
    sec = 100 + k
    return LaserScan(
        header=Header(stamp=Time(sec=sec, nanosec=0), frame_id="laser"),
        angle_min=f32(amin), angle_max=f32(amin + (n - 1) * inc), angle_increment=f32(inc),
        time_increment=0.0, scan_time=0.1, range_min=0.05, range_max=8.0,
        ranges=ranges, intensities=[],
    )


def make_odom(k):
    yaw = 0.15 * k
    return Odometry(
        header=Header(stamp=Time(sec=100 + k, nanosec=0), frame_id="odom"),
        child_frame_id="base_link",
        pose=PoseWithCovariance(pose=Pose(
            position=Point(x=0.05 * k, y=-0.02 * k, z=0.0),
            orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))),
    )


class Peer:
    def __init__(self, args):
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        self.dp = DomainParticipant(domain)
        # XCDR1, as ROS 2's RMWs use; sensor data best effort like a LiDAR driver.
        xcdr1 = Policy.DataRepresentation(use_cdrv0_representation=True)
        sensor = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), xcdr1)
        cmd = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
                  Policy.History.KeepLast(100), xcdr1)
        self.scan_w = DataWriter(self.dp, Topic(self.dp, "rt/scan", LaserScan), qos=sensor)
        self.odom_w = DataWriter(self.dp, Topic(self.dp, "rt/odom", Odometry), qos=sensor)
        self.cmd_r = DataReader(self.dp, Topic(self.dp, "rt/cmd_vel", Twist), qos=cmd)
        # Garbage comes from a second participant: one participant has one type per topic.
        self.dp2 = DomainParticipant(domain)
        self.junk_w = DataWriter(self.dp2, Topic(self.dp2, "rt/scan", Garbage), qos=sensor)

    def twists(self):
        return [(s.linear.x, s.angular.z) for s in self.cmd_r.take(N=1000)]

    def wait_twists(self, timeout, pred=lambda tw: True):
        """Twists until one satisfies pred (returned last) or the timeout."""
        got = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for tw in self.twists():
                got.append(tw)
                if pred(tw):
                    return got, True
            time.sleep(0.005)
        return got, False


def wait_matched(writer, what, timeout=15.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if writer.get_matched_subscriptions():
            return
        time.sleep(0.02)
    fail(f"no subscriber matched {what} within {timeout} s (DDS discovery failed)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--node", required=True)
    ap.add_argument("--step-cdr", required=True)
    ap.add_argument("--model", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--map", action="store_true", help="the model reads the map: send odometry")
    ap.add_argument("--steps", type=int, default=12)
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    tag = "map" if args.map else "scan"
    node_log_path = os.path.join(args.work, f"node-{tag}.log")
    node_log = open(node_log_path, "w")
    watchdog = 0.5
    t0 = time.monotonic()

    peer = Peer(args)
    node = subprocess.Popen(
        [args.node, "--model", args.model, "--rate", "10", "--watchdog-s", str(watchdog)],
        stdout=node_log, stderr=subprocess.STDOUT)

    def node_text():
        node_log.flush()
        with open(node_log_path) as f:
            return f.read()

    def alive(when):
        if node.poll() is not None:
            fail(f"vxs-node exited ({node.returncode}) {when}:\n{node_text()}")

    try:
        # 1. Discovery, then the start-up watchdog: zero Twists before any scan.
        wait_matched(peer.scan_w, "rt/scan")
        if args.map:
            wait_matched(peer.odom_w, "rt/odom")
        got, ok = peer.wait_twists(5.0)
        if not ok:
            fail(f"no Twist within 5 s of discovery (watchdog):\n{node_text()}")
        if any(tw != (0.0, 0.0) for tw in got):
            fail(f"Twist before any scan is not zero: {got}")
        if "watchdog" not in node_text():
            fail(f"the node did not log its watchdog:\n{node_text()}")
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        if f"domain {domain};" not in node_text():
            fail(f"the node does not report DDS domain {domain} (ROS_DOMAIN_ID):\n{node_text()}")
        log(f"{time.monotonic() - t0:.2f} s: domain {domain}: discovery done, start-up "
            "watchdog zero Twist seen")

        # 2. Lockstep driving: one scan (and its odometry) per Twist.
        rng = random.Random(7)
        sent = []
        drove = []
        for k in range(args.steps):
            peer.twists()  # drop watchdog zeros still in flight
            if args.map:
                o = make_odom(k)
                peer.odom_w.write(o)
                sent.append(("odom", o.serialize(use_version_2=False)))
                time.sleep(0.02)
            s = make_scan(k, rng)
            peer.scan_w.write(s)
            sent.append(("scan", s.serialize(use_version_2=False)))
            got, ok = peer.wait_twists(2.0, lambda tw: tw != (0.0, 0.0))
            if not ok:
                fail(f"step {k}: no command within 2 s (got {got}):\n{node_text()}")
            drove.append(got[-1])
            time.sleep(0.12)  # past the 10 Hz slot, inside the watchdog
        with open(os.path.join(args.work, f"sent-{tag}.txt"), "w") as f:
            for kind, b in sent:
                f.write(f"{kind} {b.hex()}\n")
        ref = subprocess.run([args.step_cdr, args.model, os.path.join(args.work, f"sent-{tag}.txt")],
                             capture_output=True, text=True)
        if ref.returncode != 0:
            fail(f"step_cdr failed: {ref.stderr}")
        want = [tuple(struct.unpack(">f", bytes.fromhex(h))[0] for h in line.split())
                for line in ref.stdout.split("\n") if line]
        if len(want) != len(drove):
            fail(f"{len(drove)} commands, {len(want)} reference steps")
        for k, (d, w) in enumerate(zip(drove, want)):
            if d != w:
                fail(f"step {k}: node sent v, w = {d}, the runtime's step gives {w}")
        log(f"{time.monotonic() - t0:.2f} s: {len(drove)} Twists equal the runtime's steps "
            f"bit for bit, e.g. {drove[0]}")

        # 3. Garbage: the node logs it, skips it and keeps driving.
        peer.junk_w.write(Garbage(junk=[0xFF] * 7))
        peer.junk_w.write(Garbage(junk=list(os.urandom(13))))
        bad = make_scan(0, rng)
        bad.angle_increment = 0.0
        peer.scan_w.write(bad)
        peer.scan_w.write(LaserScan(angle_increment=0.01))
        if args.map:
            zero_q = make_odom(0)
            zero_q.pose.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
            peer.odom_w.write(zero_q)
        time.sleep(0.3)
        alive("after garbage")
        if args.map:
            peer.odom_w.write(make_odom(args.steps))
            time.sleep(0.02)
        peer.twists()
        peer.scan_w.write(make_scan(args.steps, rng))
        got, ok = peer.wait_twists(2.0, lambda tw: tw != (0.0, 0.0))
        if not ok:
            fail(f"no command after garbage:\n{node_text()}")
        text = node_text()
        needles = ("malformed LaserScan skipped", "LaserScan skipped: LaserScan has no ranges",
                   "LaserScan skipped: LaserScan angles unusable")
        for needle in needles + (("Odometry skipped",) if args.map else ()):
            if needle not in text:
                fail(f"the node did not log '{needle}':\n{text}")
        log(f"{time.monotonic() - t0:.2f} s: garbage logged and skipped, node still drives")

        # 4. Scans stop: zero Twists within the watchdog time (plus slack).
        stopped = time.monotonic()
        got, ok = peer.wait_twists(watchdog + 1.0, lambda tw: tw == (0.0, 0.0))
        if not ok:
            fail(f"no zero Twist within {watchdog + 1.0} s of the last scan: {got}")
        delay = time.monotonic() - stopped
        if delay < watchdog - 0.15:
            fail(f"zero Twist after only {delay:.2f} s (watchdog {watchdog} s)")
        log(f"{time.monotonic() - t0:.2f} s: watchdog zero Twist {delay:.2f} s after the last scan")

        # 5. SIGINT: exit 0.
        node.send_signal(signal.SIGINT)
        try:
            rc = node.wait(timeout=10)
        except subprocess.TimeoutExpired:
            fail("vxs-node did not exit within 10 s of SIGINT")
        if rc != 0:
            fail(f"vxs-node exited {rc} on SIGINT:\n{node_text()}")
        log(f"{time.monotonic() - t0:.2f} s: {tag} model: all checks passed")
    finally:
        if node.poll() is None:
            node.kill()
            node.wait()
        node_log.close()


if __name__ == "__main__":
    main()
