#!/usr/bin/env python3
"""An independent ROS 2 peer on rmw_zenoh's wire, for dmpc's interoperability tests.

Nothing here comes from dmpc: the key expressions, liveliness tokens and attachments are
written from ros2/rmw_zenoh's design and source (`liveliness_utils.cpp`,
`attachment_helpers.cpp`), the transport is zenoh's own Python binding (eclipse-zenoh),
the attachment is serialised by zenoh-ext's serializer (`zenoh.ext.z_serialize`), the
messages by rosbags' CDR serialiser and the type hashes by rosbags' RIHS01.

    rmw_zenoh_peer.py --connect tcp/127.0.0.1:7447 --domain 0 \
        --listen /lab/multirotor/pose:geometry_msgs/msg/PoseStamped \
        --relay /sim/carrier/pose=/mocap/carrier/pose:geometry_msgs/msg/PoseStamped

`--listen` prints one JSON line per sample on stdout (`{"kind": "sample", ...}`, its
attachment decoded), `--relay IN=OUT:TYPE` republishes each sample of IN on OUT as a node
`py_peer` of its own (decoded and re-encoded by rosbags, a new attachment), and with
`--forge OUT` also attacks OUT (a second publisher, no attachment, a far jump, a replay), every
liveliness token under `@ros2_lv/<domain>/**` is printed as `{"kind": "token", ...}`.
Runs until stdin closes or `--secs` pass.
"""

import argparse
import hashlib
import json
import os
import select
import sys
import threading
import time

import zenoh
import zenoh.ext as zext
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
DEFAULT_QOS = "::,:,:,:,,"  # rmw_zenoh's qos_to_keyexpr of the default profile
LOCK = threading.Lock()


def emit(obj):
    with LOCK:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def dds_name(ros_type):
    pkg, sub, name = ros_type.split("/")
    return f"{pkg}::{sub}::dds_::{name}_"


def data_key(domain, topic, ros_type):
    return f"{domain}/{topic.strip('/')}/{dds_name(ros_type)}/{TS.hash_rihs01(ros_type)}"


def to_plain(msg):
    """A rosbags message as JSON-able dicts and lists."""
    if hasattr(msg, "__dataclass_fields__"):
        return {k: to_plain(getattr(msg, k)) for k in msg.__dataclass_fields__ if k != "__msgtype__"}
    if hasattr(msg, "tolist"):
        return msg.tolist()
    return msg


def zero(ros_type):
    """A message of `ros_type` with every field zero (rosbags' classes take no defaults)."""
    T = TS.types
    time0 = lambda: T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)  # noqa: E731
    header = lambda: T["std_msgs/msg/Header"](stamp=time0(), frame_id="")  # noqa: E731
    v3 = lambda: T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)  # noqa: E731
    twist = lambda: T["geometry_msgs/msg/Twist"](linear=v3(), angular=v3())  # noqa: E731
    return {
        "geometry_msgs/msg/PoseStamped": lambda: T[ros_type](
            header=header(),
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        ),
        "geometry_msgs/msg/Twist": twist,
        "geometry_msgs/msg/TwistStamped": lambda: T[ros_type](header=header(), twist=twist()),
        "rosgraph_msgs/msg/Clock": lambda: T[ros_type](clock=time0()),
    }[ros_type]()


def warm(ros_type):
    """rosbags compiles a type's (de)serialiser on first use (~0.2 s): do it before ready."""
    if ros_type in ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Twist",
                    "geometry_msgs/msg/TwistStamped", "rosgraph_msgs/msg/Clock"):
        TS.deserialize_cdr(bytes(TS.serialize_cdr(zero(ros_type), ros_type)), ros_type)


class Peer:
    def __init__(self, session, domain, zid):
        self.session = session
        self.domain = domain
        self.zid = zid
        self.next_id = 1
        self.tokens = [session.liveliness().declare_token(
            f"@ros2_lv/{domain}/{zid}/0/0/NN/%/%/py_peer")]

    def token(self, kind, topic, ros_type):
        eid = self.next_id
        self.next_id += 1
        key = (f"@ros2_lv/{self.domain}/{self.zid}/0/{eid}/{kind}/%/%/py_peer/"
               f"{topic.replace('/', '%')}/{dds_name(ros_type)}/{TS.hash_rihs01(ros_type)}/"
               f"{DEFAULT_QOS}")
        self.tokens.append(self.session.liveliness().declare_token(key))
        return key


def decode_attachment(sample):
    att = sample.attachment
    if att is None:
        return None
    seq, ts_ns, gid = zext.z_deserialize(tuple[zext.Int64, zext.Int64, bytes], att)
    return {"seq": seq, "ts_ns": ts_ns, "gid": gid.hex(), "len": len(att.to_bytes())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--listen-endpoint", action="append", default=[])
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--listen", action="append", default=[], help="TOPIC:TYPE")
    ap.add_argument("--relay", action="append", default=[], help="IN=OUT:TYPE")
    ap.add_argument("--forge", action="append", default=[],
                    help="a relayed topic to attack (see on_relay)")
    ap.add_argument("--secs", type=float, default=120.0)
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    conf.insert_json5("listen/endpoints", json.dumps(args.listen_endpoint))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    peer = Peer(session, args.domain, str(session.zid()))

    def on_token(sample):
        emit({"kind": "token", "key": str(sample.key_expr), "op": str(sample.kind)})

    keep = [session.liveliness().declare_subscriber(
        f"@ros2_lv/{args.domain}/**", on_token, history=True)]

    for spec in args.listen:
        topic, ros_type = spec.rsplit(":", 1)
        key = data_key(args.domain, topic, ros_type)
        peer.token("MS", topic, ros_type)

        def on_sample(sample, topic=topic, ros_type=ros_type):
            payload = sample.payload.to_bytes()
            try:
                msg = to_plain(TS.deserialize_cdr(payload, ros_type))
            except Exception as e:  # noqa: BLE001 - report, do not die
                msg = {"error": str(e)}
            emit({"kind": "sample", "topic": topic, "key": str(sample.key_expr),
                  "attachment": decode_attachment(sample), "msg": msg,
                  "received_ns": time.time_ns()})

        keep.append(session.declare_subscriber(key, on_sample))

    for spec in args.relay:
        pair, ros_type = spec.rsplit(":", 1)
        src, dst = pair.split("=")
        peer.token("MS", src, ros_type)
        gid = hashlib.blake2b(peer.token("MP", dst, ros_type).encode(), digest_size=16).digest()
        pub = session.declare_publisher(data_key(args.domain, dst, ros_type))
        state = {"seq": 0}

        def on_relay(sample, ros_type=ros_type, pub=pub, state=state, gid=gid, dst=dst):
            if decode_attachment(sample) is None:
                return  # rmw_zenoh drops samples without an attachment
            msg = TS.deserialize_cdr(sample.payload.to_bytes(), ros_type)
            state["seq"] += 1
            seq = state["seq"]
            att = lambda s, g=gid: zext.z_serialize(  # noqa: E731
                (zext.Int64(s), zext.Int64(time.time_ns()), g))
            good = bytes(TS.serialize_cdr(msg, ros_type))
            pub.put(good, attachment=att(seq))
            if seq == 1:
                emit({"kind": "relayed", "to": dst})
            if dst in args.forge and seq > 100 and seq % 10 == 0:
                # An attacker on the topic, once the subscriber has locked onto the relay:
                # the pose teleported 3 m, from a second publisher, without an
                # attachment, with the relay's GID and a sequence number far ahead, and
                # the relay's last sample replayed.
                msg.pose.position.x += 3.0
                bad = bytes(TS.serialize_cdr(msg, ros_type))
                pub.put(bad, attachment=att(1, bytes(16)))
                pub.put(bad)
                pub.put(bad, attachment=att(seq + 10**6))
                pub.put(good, attachment=att(seq))
                emit({"kind": "forged", "topic": dst, "seq": seq})

        keep.append(session.declare_subscriber(data_key(args.domain, src, ros_type), on_relay))
        keep.append(pub)

    for spec in args.listen + args.relay:
        warm(spec.rsplit(":", 1)[1])
    emit({"kind": "ready", "zid": str(session.zid())})
    deadline = time.time() + args.secs
    while time.time() < deadline:
        r, _, _ = select.select([sys.stdin], [], [], 0.1)
        if r and not os.read(sys.stdin.fileno(), 4096):
            break
    session.close()


if __name__ == "__main__":
    main()
