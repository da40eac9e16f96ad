"""An independent ROS 2 peer for `mtgrasp ros2`'s wire test (crates/cli/tests/ros2_cli.rs),
on Cyclone DDS (PyPI `cyclonedds`, the DDS of ROS 2's rmw_cyclonedds_cpp), with the ROS 2
wire conventions written out here rather than taken from the node's code:

- a ROS topic `/a/b` is the DDS topic `rt/a/b`;
- a message `pkg/msg/Name` is the DDS type `pkg::msg::dds_::Name_`, a final struct whose
  members are the message definition's fields in order;
- samples are plain CDR (XCDR1, encapsulation CDR_LE), as rmw_cyclonedds writes them.

Run as `python ros2_peer.py MANIFEST.json` inside a network namespace of its own whose only
interface is `lo` (it refuses to run otherwise). It starts the node (the manifest's `node`
command line, stderr to `node_log`), waits for discovery, plays the manifest's steps
(camera info, target, image pairs, pauses), collects what the node publishes, stops the
node with SIGTERM, and writes what it saw to the manifest's `out` as JSON.
"""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
import cyclonedds.idl.annotations as annotate
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
@annotate.final
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
@annotate.final
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest


@dataclass
@annotate.final
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
@annotate.final
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
@annotate.final
class PoseArray(IdlStruct, typename="geometry_msgs::msg::dds_::PoseArray_"):
    header: Header
    poses: sequence[Pose]


@dataclass
@annotate.final
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
@annotate.final
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile,
             Policy.History.KeepLast(4), XCDR1)
RELIABLE = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
               Policy.History.KeepLast(16), XCDR1)
RESULTS = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
              Policy.History.KeepLast(64), XCDR1)

# Cyclone DDS on loopback only: the one interface, multicast on it, the local peer listed.
CYCLONE_LOOPBACK = """<CycloneDDS><Domain id="any">
<General><Interfaces><NetworkInterface name="lo" multicast="true"/></Interfaces>
<AllowMulticast>true</AllowMulticast></General>
<Discovery><ParticipantIndex>auto</ParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""


def only_loopback():
    # this network namespace's interfaces (/proc/self/net is the reader's namespace;
    # /sys/class/net would be the host's, sysfs being the mounting namespace's)
    with open("/proc/self/net/dev") as f:
        names = sorted(line.split(":")[0].strip() for line in f.readlines()[2:])
    if names != ["lo"]:
        sys.exit(f"refusing to run DDS: network interfaces {names}, only lo allowed "
                 "(run inside `unshare --net`)")


def stamp_id(sec, nanosec):
    return f"{sec}.{nanosec:09d}"


def image_msg(spec):
    with open(spec["file"], "rb") as f:
        data = f.read()
    sec, nsec = spec["stamp"]
    return Image(
        header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=spec.get("frame_id", "camera_color_optical_frame")),
        height=spec["height"], width=spec["width"], encoding=spec["encoding"],
        is_bigendian=0, step=spec["step"], data=data)


def info_msg(spec):
    k = [float(v) for v in spec["k"]]
    if spec.get("nan_fx"):
        k[0] = float("nan")
    return CameraInfo(
        header=Header(stamp=Time(sec=0, nanosec=0), frame_id="camera_color_optical_frame"),
        height=spec["height"], width=spec["width"], distortion_model="plumb_bob",
        d=[0.0] * 5, k=k,
        r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        p=[float(spec["k"][0]), 0, float(spec["k"][2]), 0, 0, float(spec["k"][4]), float(spec["k"][5]), 0, 0, 0, 1.0, 0],
        binning_x=0, binning_y=0,
        roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def pose_json(p):
    return [[p.position.x, p.position.y, p.position.z],
            [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]]


def main():
    only_loopback()
    with open(sys.argv[1]) as f:
        m = json.load(f)
    os.environ["CYCLONEDDS_URI"] = CYCLONE_LOOPBACK
    log = open(m["node_log"], "wb")
    node = subprocess.Popen(m["node"], stdout=log, stderr=subprocess.STDOUT)
    out = {"answers": {}, "poses": {}, "next_picks": {}, "latency_ms": {}, "errors": []}
    try:
        dp = DomainParticipant(0)
        t = m["topics"]
        w_colour = DataWriter(dp, Topic(dp, "rt" + t["color"], Image), qos=SENSOR)
        w_depth = DataWriter(dp, Topic(dp, "rt" + t["depth"], Image), qos=SENSOR)
        w_info = DataWriter(dp, Topic(dp, "rt" + t["camera_info"], CameraInfo), qos=SENSOR)
        w_target = DataWriter(dp, Topic(dp, "rt" + t["target"], String), qos=RELIABLE)
        r_grasps = DataReader(dp, Topic(dp, "rt" + t["grasps"], PoseArray), qos=RESULTS)
        r_next = DataReader(dp, Topic(dp, "rt" + t["next_pick"], PoseStamped), qos=RESULTS)
        r_json = DataReader(dp, Topic(dp, "rt" + t["detections"], String), qos=RESULTS)

        deadline = time.time() + m.get("discovery_timeout_s", 60)
        ends = [w_colour, w_depth, w_info, w_target]
        readers = [r_grasps, r_next, r_json]
        while True:
            if node.poll() is not None:
                raise RuntimeError(f"the node exited with {node.returncode} before discovery")
            pub_ok = all(w.get_publication_matched_status().current_count > 0 for w in ends)
            sub_ok = all(r.get_subscription_matched_status().current_count > 0 for r in readers)
            if pub_ok and sub_ok:
                break
            if time.time() > deadline:
                raise RuntimeError(f"no discovery within the timeout (writers matched {pub_ok}, readers {sub_ok})")
            time.sleep(0.05)
        out["discovered_s"] = round(time.time() - (deadline - m.get("discovery_timeout_s", 60)), 3)
        time.sleep(0.5)  # the reliable channels settle (ACKNACK/HEARTBEAT) before the first sample

        published = {}

        def drain():
            now = time.time()
            for s in r_grasps.take(N=64):
                i = stamp_id(s.header.stamp.sec, s.header.stamp.nanosec)
                out["poses"][i] = {"frame_id": s.header.frame_id, "poses": [pose_json(p) for p in s.poses]}
                if i in published and i not in out["latency_ms"]:
                    out["latency_ms"][i] = round((now - published[i]) * 1000.0, 2)
            for s in r_next.take(N=64):
                i = stamp_id(s.header.stamp.sec, s.header.stamp.nanosec)
                out["next_picks"][i] = {"frame_id": s.header.frame_id, "pose": pose_json(s.pose)}
            for s in r_json.take(N=64):
                a = json.loads(s.data)
                out["answers"][a["image"]] = a

        for step in m["steps"]:
            kind = step["kind"]
            if kind == "info":
                w_info.write(info_msg(step))
                time.sleep(0.2)
            elif kind == "target":
                w_target.write(String(data=step["data"]))
                time.sleep(0.3)
            elif kind == "sleep":
                time.sleep(step["s"])
            elif kind == "frame":
                c = image_msg(step["colour"])
                d = image_msg(step["depth"]) if step.get("depth") else None
                i = stamp_id(*step["colour"]["stamp"])
                if d is not None:
                    w_depth.write(d)
                published[i] = time.time()
                w_colour.write(c)
                wait = step.get("wait_s", 60.0)
                end = time.time() + wait
                while time.time() < end:
                    drain()
                    if step["expect"] == "answer" and i in out["answers"] and i in out["poses"]:
                        break
                    time.sleep(0.001)
                if step["expect"] == "answer" and i not in out["answers"]:
                    out["errors"].append(f"no answer to frame {i} within {wait} s")
            else:
                raise RuntimeError(f"unknown step {kind}")
        time.sleep(0.3)
        drain()
    except Exception as e:  # written out for the Rust test to report
        out["errors"].append(f"peer: {e!r}")
    finally:
        if node.poll() is None:
            node.send_signal(signal.SIGTERM)
            try:
                node.wait(timeout=30)
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait()
                out["errors"].append("the node did not stop within 30 s of SIGTERM")
        out["node_exit"] = node.returncode
        log.close()
        with open(m["out"], "w") as f:
            json.dump(out, f)


if __name__ == "__main__":
    main()
