"""An independent Zenoh peer (eclipse-zenoh) that listens for a `swarm launch --ros2`, as a
ROS 2 machine running rmw_zenoh would see it, and checks what it got:

- the liveliness tokens have rmw_zenoh's format (`@ros2_lv/<domain>/<zid>/<nid>/<id>/<NN|MP>/
  <enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`, `/` in names as `%`), and each
  type hash is ROS 2 Jazzy's (rosbags' `hash_rihs01`);
- every data key is `<domain>/<topic>/<package::msg::dds_::Type_>/<hash>` of a declared
  publisher, its payload decodes with rosbags' CDR deserializer, its attachment with zenoh's own
  deserializer (i64 sequence number, i64 timestamp, 16-byte GID), sequence numbers count from 1;
- every pose received is the true position of the run (rounds.jsonl), and the final pose of
  every agent arrived.

    python3 ros2_peer.py LISTEN_ENDPOINT DOMAIN RUN_DIR TIMEOUT_S

Prints `ready` once listening, then one JSON object, and exits 0; or names the first mismatch
on stderr and exits 1.
"""

import json
import sys
import threading
import time
from pathlib import Path

import zenoh
from zenoh.ext import Int64, UInt8, z_deserialize
from rosbags.typesys import Stores, get_typestore

from swarm_truth import header, positions, rounds


def fail(msg: str) -> None:
    print(f"ros2_peer: {msg}", file=sys.stderr)
    sys.exit(1)


def ros_type(dds: str) -> str:
    # geometry_msgs::msg::dds_::PoseStamped_ -> geometry_msgs/msg/PoseStamped
    pkg, msg, dds_, ty = dds.split("::")
    if msg != "msg" or dds_ != "dds_" or not ty.endswith("_"):
        fail(f"type {dds!r} is not package::msg::dds_::Type_")
    return f"{pkg}/msg/{ty[:-1]}"


def main() -> None:
    endpoint, domain, run, timeout = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]), float(sys.argv[4])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    lock = threading.Lock()
    tokens, deleted, samples = [], [], []

    def on_token(s):
        with lock:
            (tokens if s.kind == zenoh.SampleKind.PUT else deleted).append(str(s.key_expr))

    def on_data(s):
        att = s.attachment.to_bytes() if s.attachment is not None else None
        with lock:
            samples.append((str(s.key_expr), s.payload.to_bytes(), att))

    ls = session.liveliness().declare_subscriber(f"@ros2_lv/{domain}/**", on_token, history=True)
    ds = session.declare_subscriber(f"{domain}/**", on_data)
    print("ready", flush=True)
    start = time.time()
    while time.time() - start < timeout:
        with lock:
            if any("/NN/" in t for t in deleted):
                break
        time.sleep(0.05)
    else:
        fail(f"no node token came and went within {timeout} s (tokens: {tokens[:3]})")
    time.sleep(0.2)
    ls.undeclare()
    ds.undeclare()
    session.close()

    jazzy = get_typestore(Stores.ROS2_JAZZY)
    publishers = {}
    nodes = 0
    for t in tokens:
        p = t.split("/")
        if p[0] != "@ros2_lv" or p[1] != str(domain) or not all(p):
            fail(f"token {t!r}: not @ros2_lv/{domain}/...")
        int(p[2], 16)
        if not (p[3].isdigit() and p[4].isdigit()):
            fail(f"token {t!r}: node and entity ids are not numbers")
        if p[6:9] != ["%", "%", "swarm"]:
            fail(f"token {t!r}: enclave, namespace, node {p[6:9]}")
        if p[5] == "NN":
            nodes += 1
            if len(p) != 9:
                fail(f"node token {t!r} has {len(p)} parts, expected 9")
        elif p[5] == "MP":
            if len(p) != 13:
                fail(f"publisher token {t!r} has {len(p)} parts, expected 13")
            topic, ty, h, qos = p[9].replace("%", "/"), p[10], p[11], p[12]
            if not topic.startswith("/"):
                fail(f"token {t!r}: topic {topic!r} is not absolute")
            want = jazzy.hash_rihs01(ros_type(ty))
            if h != want:
                fail(f"token {t!r}: hash {h}, Jazzy's {ros_type(ty)} is {want}")
            q = qos.split(":")
            if len(q) != 6 or [len(c.split(",")) for c in q] != [1, 1, 2, 2, 2, 3]:
                fail(f"token {t!r}: QoS {qos!r} is not rmw_zenoh's R:D:H,depth:DLs,ns:LSs,ns:LV,s,ns")
            publishers[f"{domain}/{topic[1:]}/{ty}/{h}"] = (topic, ros_type(ty))
        else:
            fail(f"token {t!r}: kind {p[5]!r}")
    if nodes != 1:
        fail(f"{nodes} node tokens, expected 1")

    truth = positions(run)
    recs = rounds(run)
    times = [0] + [round(r["sim_time_s"] * 1e9) for r in recs]
    n = header(run)["followers"]
    seqs, gids, poses, decoded = {}, {}, {k: [] for k in range(n + 1)}, 0
    for key, payload, att in samples:
        if key not in publishers:
            fail(f"data key {key!r} has no publisher token")
        topic, ty = publishers[key]
        msg = jazzy.deserialize_cdr(payload, ty)
        decoded += 1
        if att is None:
            fail(f"{key}: no attachment")
        seq, ts, gid = z_deserialize(tuple[Int64, Int64, list[UInt8]], zenoh.ZBytes(att))
        if seq != seqs.get(key, 0) + 1 or len(gid) != 16 or gids.setdefault(key, gid) != gid:
            fail(f"{key}: attachment seq {seq} after {seqs.get(key, 0)}, gid {gid}")
        if ts <= 0:
            fail(f"{key}: source timestamp {ts}")
        seqs[key] = seq
        if topic.endswith("/pose"):
            k = int(topic.split("/")[2].removeprefix("agent_"))
            t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            at = [i for i, x in enumerate(times) if abs(x - t) <= 1]
            p = (msg.pose.position.x, msg.pose.position.y)
            if not at or not any(max(abs(a - b) for a, b in zip(p, truth[i][k])) < 1e-9 for i in at):
                fail(f"agent {k} at {t} ns: pose {p}, not a true position then")
            poses[k].append(p)
    for k in range(n + 1):
        if not poses[k] or max(abs(a - b) for a, b in zip(poses[k][-1], truth[-1][k])) > 1e-9:
            fail(f"agent {k}: the final pose did not arrive (got {len(poses[k])})")
    print(json.dumps({"tokens": len(tokens), "publishers": len(publishers), "samples": len(samples),
                      "decoded": decoded, "poses": sum(len(v) for v in poses.values()),
                      "rounds": len(recs), "agents": n + 1,
                      "topics": sorted(t for t, _ in publishers.values()),
                      "example_key": next(iter(publishers)), "example_token": tokens[-1]}))


if __name__ == "__main__":
    main()
