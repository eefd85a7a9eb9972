"""Reads a bag written by `swarm export --format mcap` with two readers nobody here wrote,
rosbags and mcap-ros2-support, and checks it against the run's rounds.jsonl.

    python3 check_bag.py RUN_DIR BAG.mcap

Prints one JSON object (what was read and checked) and exits 0, or names the first mismatch
on stderr and exits 1.
"""

import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from swarm_truth import header, positions, rounds

TOL = 1e-9


def fail(msg: str) -> None:
    print(f"check_bag: {msg}", file=sys.stderr)
    sys.exit(1)


def close(a, b) -> bool:
    return all(abs(x - y) <= TOL for x, y in zip(a, b, strict=True))


def main() -> None:
    run, bag = Path(sys.argv[1]), Path(sys.argv[2])
    truth = positions(run)
    recs = rounds(run)
    n = header(run)["followers"]
    jazzy = get_typestore(Stores.ROS2_JAZZY)

    # The container as rosbag2 writes it: profile, schema and message encodings, the channel
    # metadata rosbag2 keeps, each topic's type hash equal to ROS 2 Jazzy's.
    with bag.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        head = reader.get_header()
        summary = reader.get_summary()
        # Every chunk decompresses and matches its CRC; the statistics count every message.
        streamed = sum(1 for _ in reader.iter_messages())
    if summary.statistics is None or summary.statistics.message_count != streamed:
        fail(f"statistics count {summary.statistics and summary.statistics.message_count}, the file holds {streamed}")
    if head.profile != "ros2":
        fail(f"profile {head.profile!r}, expected 'ros2'")
    schemas = summary.schemas
    types = {}
    for ch in summary.channels.values():
        schema = schemas[ch.schema_id]
        if schema.encoding != "ros2msg" or ch.message_encoding != "cdr":
            fail(f"{ch.topic}: schema {schema.encoding!r}, messages {ch.message_encoding!r}")
        for key in ("offered_qos_profiles", "topic_type_hash"):
            if key not in ch.metadata:
                fail(f"{ch.topic}: channel metadata lacks {key}")
        want = jazzy.hash_rihs01(schema.name)
        if ch.metadata["topic_type_hash"] != want:
            fail(f"{ch.topic}: type hash {ch.metadata['topic_type_hash']}, Jazzy's is {want}")
        types[ch.topic] = schema.name

    expected_types = {"/tf": "tf2_msgs/msg/TFMessage", "/swarm/targets": "geometry_msgs/msg/PoseArray",
                      "/swarm/verdicts": "diagnostic_msgs/msg/DiagnosticArray"}
    for k in range(n + 1):
        expected_types[f"/swarm/agent_{k}/pose"] = "geometry_msgs/msg/PoseStamped"
    for topic, ty in expected_types.items():
        if types.get(topic) != ty:
            fail(f"topic {topic}: type {types.get(topic)!r}, expected {ty!r}")

    # rosbags: decode every message with the definitions the bag embeds.
    poses = {k: [] for k in range(n + 1)}
    estimates, tfs, verdicts, images = [], [], [], []
    with AnyReader([bag]) as r:
        for conn, t, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            if conn.topic.endswith("/pose"):
                k = int(conn.topic.split("/")[2].removeprefix("agent_"))
                if msg.header.frame_id != "world":
                    fail(f"{conn.topic}: frame {msg.header.frame_id!r}")
                poses[k].append((t, msg.pose.position.x, msg.pose.position.y, msg.pose.position.z))
            elif conn.topic.endswith("/estimate"):
                k = int(conn.topic.split("/")[2].removeprefix("agent_"))
                estimates.append((k, msg.header.frame_id, msg.pose.position.x, msg.pose.position.y))
            elif conn.topic == "/tf":
                tfs.append({tr.child_frame_id: (tr.transform.translation.x, tr.transform.translation.y)
                            for tr in msg.transforms})
            elif conn.topic == "/swarm/verdicts":
                verdicts.append(msg)
            elif conn.topic.endswith("/image/compressed"):
                if msg.format != "png" or bytes(msg.data[:8]) != b"\x89PNG\r\n\x1a\n":
                    fail(f"{conn.topic}: not a PNG")
                images.append((conn.topic, bytes(msg.data)))

    # Every pose is the true position of rounds.jsonl: initially, then after each round.
    for k in range(n + 1):
        if len(poses[k]) != len(truth):
            fail(f"agent {k}: {len(poses[k])} poses, expected {len(truth)} (rounds + 1)")
        for i, (t, x, y, z) in enumerate(poses[k]):
            if not close((x, y, z), (*truth[i][k], 0.0)):
                fail(f"agent {k} after round {i}: pose ({x}, {y}), true {truth[i][k]}")
            want_t = round(recs[i - 1]["sim_time_s"] * 1e9) if i else 0
            if t != want_t:
                fail(f"agent {k} after round {i}: log time {t} ns, sim_time_s says {want_t}")
    for i, tf in enumerate(tfs):
        for k in range(n + 1):
            if not close(tf[f"agent_{k}"], truth[i][k]):
                fail(f"/tf {i}: agent_{k} at {tf[f'agent_{k}']}, true {truth[i][k]}")
    # Every estimate is the mover's perceived ŷ, in its predecessor's frame.
    want_est = [(m["agent"], f"agent_{m['agent'] - 1}", *m["perceived"])
                for r in recs for m in r["movers"] if m["perceived"] is not None]
    if len(estimates) != len(want_est):
        fail(f"{len(estimates)} estimates, rounds.jsonl has {len(want_est)}")
    for got, want in zip(estimates, want_est):
        if got[:2] != want[:2] or not close(got[2:], want[2:]):
            fail(f"estimate {got}, rounds.jsonl {want}")
    # The verdicts: the swarm's level is ERROR exactly when a round was unsafe, a mover's
    # ERROR exactly when its contract failed.
    if len(verdicts) != len(recs):
        fail(f"{len(verdicts)} verdict arrays for {len(recs)} rounds")
    for v, r in zip(verdicts, recs):
        swarm = [s for s in v.status if s.name == "swarm"][0]
        if (swarm.level == 2) != (not r["safe"]):
            fail(f"round {r['round']}: swarm level {swarm.level}, safe {r['safe']}")
        for s, m in zip([s for s in v.status if s.name != "swarm"], r["movers"]):
            if s.name != f"agent_{m['agent']}" or (s.level == 2) != (m["contract_ok"] is False):
                fail(f"round {r['round']}: {s.name} level {s.level}, contract_ok {m['contract_ok']}")

    # Every kept camera frame is an image on its camera's topic, byte for byte the PNG.
    frames_file = run / "frames.jsonl"
    frames = [json.loads(l) for l in frames_file.read_text().splitlines()] if frames_file.exists() else []
    want_images = [(f"/swarm/agent_{pa}/image/compressed", (run / file).read_bytes())
                   for f in frames for pa, file in ((f["pair"][0], f["pred"]), (f["agent"], f["cur"]))]
    if [t for t, _ in images] != [t for t, _ in want_images] or any(a != b for (_, a), (_, b) in zip(images, want_images)):
        fail(f"{len(images)} images on {sorted(set(t for t, _ in images))}, frames.jsonl names {len(want_images)}")

    # mcap-ros2-support decodes the same poses.
    second = {k: [] for k in range(n + 1)}
    counted = 0
    with bag.open("rb") as f:
        for m in read_ros2_messages(f):
            counted += 1
            if m.channel.topic.endswith("/pose"):
                k = int(m.channel.topic.split("/")[2].removeprefix("agent_"))
                p = m.ros_msg.pose.position
                second[k].append((p.x, p.y))
    for k in range(n + 1):
        if len(second[k]) != len(truth) or not all(close(a, b[k]) for a, b in zip(second[k], truth)):
            fail(f"mcap-ros2-support: agent {k}'s poses differ from the truth")

    print(json.dumps({"messages": counted, "rounds": len(recs), "agents": n + 1,
                      "poses": sum(len(p) for p in poses.values()), "estimates": len(estimates),
                      "tf": len(tfs), "verdicts": len(verdicts), "images": len(images),
                      "topics": sorted(types)}))


if __name__ == "__main__":
    main()
