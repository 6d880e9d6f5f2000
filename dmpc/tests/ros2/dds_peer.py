#!/usr/bin/env python3
"""An independent ROS 2-over-DDS peer for dmpc's tests (tests/ros2_dds.rs).

It uses Eclipse Cyclone DDS (the Python binding, `cyclonedds==11.0.1`; ROS 2's
rmw_cyclonedds_cpp is the same DDS) with the IDL structs declared under ROS 2's DDS type
names (`geometry_msgs::msg::dds_::PoseStamped_`, ...) on the DDS topics `rt/<ROS topic>`,
QoS reliable, volatile, keep last 10, XCDR1 data representation (what ROS 2 writes and
RustDDS reads). No ROS installation is involved.

Modes (each prints `{"event": "ready"}` on stdout once its endpoints exist, then one JSON
object a line; every line is flushed):

  echo    --domain D --secs S [--pose TOPIC]... [--twist TOPIC]... [--twist-stamped TOPIC]...
          prints each received sample: {"topic": "/x", "type": "PoseStamped", ...fields}
          (the fields as the .msg nests them; floats as Python's repr, exact).
  publish --domain D --secs S --rate HZ --topic TOPIC --poses JSON [--qos Q]
          publishes PoseStamped samples on TOPIC at HZ, cycling through the list JSON of
          {"sec", "nanosec", "frame_id", "position": [x, y, z], "orientation": [x, y, z, w]}
          (a number may be given as a string, "nan" or "inf"); prints {"event": "done",
          "published": N} at the end; its ready line names the writer, {"event": "ready",
          "writer": HEX} (its GUID's 16 bytes). Q is "default" (the profile above) or
          "sensor-data" (ROS 2's rmw_qos_profile_sensor_data: best effort, volatile, keep
          last 5, what motion capture drivers commonly publish with). With --after N
          it first waits (up to S) until it has heard N samples of other publishers on
          TOPIC (with --after-twist T: N Twist samples on T), prints {"event":
          "intruding", "heard": N}, then publishes for S; with
          --now-stamps every sample is stamped with the system clock when published (a
          second motion capture publisher whose poses would pass a staleness check).
  nodes   --domain D --secs S
          reads ParticipantEntitiesInfo on `ros_discovery_info` as `ros2 node list` does
          (rmw_dds_common, Jazzy: 16-byte GIDs; reliable, transient local, keep last 1)
          and prints each: {"event": "participant", "gid": HEX, "nodes": [{"namespace",
          "name", "readers": [HEX], "writers": [HEX]}]}.

Networking comes from CYCLONEDDS_URI (the tests point it at a loopback-only config).
"""
import argparse
import json
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_ = field(default_factory=Time_)
    frame_id: str = ""


@dataclass
class Vector3_(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Twist_(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3_ = field(default_factory=Vector3_)
    angular: Vector3_ = field(default_factory=Vector3_)


@dataclass
class TwistStamped_(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header_ = field(default_factory=Header_)
    twist: Twist_ = field(default_factory=Twist_)


@dataclass
class Point_(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion_(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose_(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point_ = field(default_factory=Point_)
    orientation: Quaternion_ = field(default_factory=Quaternion_)


@dataclass
class PoseStamped_(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header_ = field(default_factory=Header_)
    pose: Pose_ = field(default_factory=Pose_)


TYPES = {"PoseStamped": PoseStamped_, "Twist": Twist_, "TwistStamped": TwistStamped_}


@dataclass
class Gid_(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeEntitiesInfo_(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str = ""
    node_name: str = ""
    reader_gid_seq: sequence[Gid_] = field(default_factory=list)
    writer_gid_seq: sequence[Gid_] = field(default_factory=list)


@dataclass
class ParticipantEntitiesInfo_(
        IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid_ = field(default_factory=Gid_)
    node_entities_info_seq: sequence[NodeEntitiesInfo_] = field(default_factory=list)

# ROS 2's default profile; XCDR1 because that is what ROS 2 and RustDDS speak.
QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)
# rmw_qos_profile_sensor_data.
SENSOR_DATA_QOS = Qos(
    Policy.Reliability.BestEffort,
    Policy.Durability.Volatile,
    Policy.History.KeepLast(5),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)
PROFILES = {"default": QOS, "sensor-data": SENSOR_DATA_QOS}
# What rmw_dds_common's graph cache reads `ros_discovery_info` with.
DISCOVERY_QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)


def dds_topic(ros_topic):
    """`/husky/cmd_vel` -> `rt/husky/cmd_vel` (ROS 2's mapping of absolute names)."""
    return "rt/" + ros_topic.lstrip("/")


def emit(obj):
    print(json.dumps(obj), flush=True)


def as_dict(sample):
    """A sample as nested dicts of its fields (dataclass fields, in .msg order)."""
    out = {}
    for name in sample.__dataclass_fields__:
        v = getattr(sample, name)
        out[name] = as_dict(v) if hasattr(v, "__dataclass_fields__") else v
    return out


def echo(args, dp):
    readers = []
    for kind, topics in (("PoseStamped", args.pose), ("Twist", args.twist),
                         ("TwistStamped", args.twist_stamped)):
        for t in topics:
            topic = Topic(dp, dds_topic(t), TYPES[kind], qos=QOS)
            readers.append((t, kind, DataReader(dp, topic, qos=QOS)))
    emit({"event": "ready"})
    t0 = time.time()
    while time.time() - t0 < args.secs:
        for t, kind, reader in readers:
            for s in reader.take(N=100):
                if not isinstance(s, TYPES[kind]):  # an InvalidSample (dispose, unregister)
                    continue
                emit({"topic": t, "type": kind, **as_dict(s)})
        time.sleep(0.005)


def number(v):
    return float(v)


def publish(args, dp):
    poses = []
    for p in json.loads(args.poses):
        pos = [number(v) for v in p["position"]]
        q = [number(v) for v in p["orientation"]]
        poses.append(PoseStamped_(
            header=Header_(stamp=Time_(sec=int(p["sec"]), nanosec=int(p["nanosec"])),
                           frame_id=p["frame_id"]),
            pose=Pose_(position=Point_(*pos), orientation=Quaternion_(*q)),
        ))
    qos = PROFILES[args.qos]
    topic = Topic(dp, dds_topic(args.topic), PoseStamped_, qos=qos)
    writer = DataWriter(dp, topic, qos=qos)
    reader = None
    if args.after:
        kind = Twist_ if args.after_twist else PoseStamped_
        heard_on = Topic(dp, dds_topic(args.after_twist), Twist_, qos=QOS) \
            if args.after_twist else topic
        reader = DataReader(dp, heard_on, qos=SENSOR_DATA_QOS)
    emit({"event": "ready", "writer": writer.guid.bytes.hex()})
    if reader is not None:
        heard = 0
        t0 = time.time()
        while heard < args.after and time.time() - t0 < args.secs:
            heard += sum(isinstance(x, kind) for x in reader.take(N=100))
            time.sleep(0.005)
        emit({"event": "intruding", "heard": heard, "at": time.time()})
    t0 = time.time()
    n = 0
    next_at = t0
    while time.time() - t0 < args.secs:
        now = time.time()
        if now >= next_at:
            pose = poses[n % len(poses)]
            if args.now_stamps:
                ns = time.time_ns()
                pose.header.stamp = Time_(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            writer.write(pose)
            n += 1
            next_at += 1.0 / args.rate
        time.sleep(min(0.005, max(0.0, next_at - time.time())))
    emit({"event": "done", "published": n})


def hexes(gids):
    return [bytes(g.data).hex() for g in gids]


def nodes(args, dp):
    topic = Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo_, qos=DISCOVERY_QOS)
    reader = DataReader(dp, topic, qos=DISCOVERY_QOS)
    emit({"event": "ready"})
    t0 = time.time()
    while time.time() - t0 < args.secs:
        for s in reader.take(N=100):
            if not isinstance(s, ParticipantEntitiesInfo_):
                continue
            emit({"event": "participant", "gid": bytes(s.gid.data).hex(), "nodes": [
                {"namespace": n.node_namespace, "name": n.node_name,
                 "readers": hexes(n.reader_gid_seq), "writers": hexes(n.writer_gid_seq)}
                for n in s.node_entities_info_seq]})
        time.sleep(0.005)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=["echo", "publish", "nodes"])
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--secs", type=float, default=10.0)
    ap.add_argument("--pose", action="append", default=[])
    ap.add_argument("--twist", action="append", default=[])
    ap.add_argument("--twist-stamped", action="append", default=[])
    ap.add_argument("--topic")
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--poses")
    ap.add_argument("--qos", choices=sorted(PROFILES), default="default")
    ap.add_argument("--after", type=int, default=0)
    ap.add_argument("--after-twist")
    ap.add_argument("--now-stamps", action="store_true")
    args = ap.parse_args()
    dp = DomainParticipant(args.domain)
    if args.mode == "echo":
        echo(args, dp)
    elif args.mode == "nodes":
        nodes(args, dp)
    else:
        if not args.topic or not args.poses:
            ap.error("publish needs --topic and --poses")
        publish(args, dp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
