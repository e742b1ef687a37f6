"""A run's MCAP file as the independent Python `mcap` package reads it.

Usage: python mcap_reader.py FILE RUN_JSON TELEMETRY_NDJSON
Checks the channel list and schemas, the message counts against what the
run itself recorded — one pose, transform, wheels and tick row per
telemetry row of the run (the tick that ends it adds one pose), every
sample of the run's sequence except those it lost — and the attachments;
prints the figures. Nothing here depends on how fast the host ran.
"""
import json
import sys

from mcap.reader import make_reader

EXPECTED = {
    "/mwr/pose": ("foxglove.PoseInFrame", "protobuf"),
    "/tf": ("foxglove.FrameTransform", "protobuf"),
    "/mwr/scene/robot": ("foxglove.SceneUpdate", "protobuf"),
    "/mwr/scene/path": ("foxglove.SceneUpdate", "protobuf"),
    "/mwr/scene/trail": ("foxglove.SceneUpdate", "protobuf"),
    "/mwr/scene/reference": ("foxglove.SceneUpdate", "protobuf"),
    "/mwr/error": ("mwr.Error", "jsonschema"),
    "/mwr/wheels": ("mwr.Wheels", "jsonschema"),
    "/mwr/mice": ("mwr.Mice", "jsonschema"),
    "/mwr/link": ("mwr.Link", "jsonschema"),
    "/mwr/loop": ("mwr.Loop", "jsonschema"),
    "/mwr/run": ("mwr.RunState", "jsonschema"),
    "/mcu/sample": ("mwr.Sample", "jsonschema"),
    "/mcu/command": ("mwr.HostMsg", "jsonschema"),
    "/mwr/replay/start": ("mwr.RunStart", "jsonschema"),
    "/mwr/replay/tick": ("mwr.TickRow", "jsonschema"),
    "/mwr/replay/end": ("mwr.RunEnd", "jsonschema"),
}
PER_TICK = ["/mwr/pose", "/tf", "/mwr/wheels", "/mwr/error"]


def fail(why):
    print(f"mcap reader: FAIL: {why}")
    sys.exit(1)


def main(path, run_json, rows_ndjson):
    with open(run_json) as f:
        run = json.load(f)
    with open(rows_ndjson) as f:
        rows = [json.loads(line) for line in f if line.strip()]
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        topics = {}
        for ch in summary.channels.values():
            schema = summary.schemas.get(ch.schema_id)
            if schema is None or not schema.data:
                fail(f"{ch.topic} has no schema")
            topics[ch.topic] = (schema.name, schema.encoding, ch.id)
        for topic, (name, encoding) in EXPECTED.items():
            if topic not in topics:
                fail(f"{topic} missing (have {sorted(topics)})")
            if topics[topic][:2] != (name, encoding):
                fail(f"{topic}: schema {topics[topic][:2]}, expected {(name, encoding)}")
        # Count by reading every message, not from the summary's statistics.
        counts = {}
        seqs = []
        tick_times = []
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/mcu/sample":
                seqs.append(json.loads(message.data)["seq"])
            if channel.topic == "/mwr/replay/tick":
                tick_times.append(json.loads(message.data)["row"]["t_s"])
        n = len(rows)
        if counts.get("/mwr/replay/tick", 0) != n:
            fail(f"/mwr/replay/tick: {counts.get('/mwr/replay/tick', 0)} messages for the run's {n} telemetry rows")
        if tick_times != [r["t_s"] for r in rows]:
            fail("the recorded ticks are not the run's telemetry rows, in order")
        for topic in PER_TICK:
            if not n <= counts.get(topic, 0) <= n + 1:
                fail(f"{topic}: {counts.get(topic, 0)} messages for the run's {n} ticks (expected {n} or {n + 1})")
        if any(b <= a for a, b in zip(seqs, seqs[1:])):
            fail("samples out of order")
        span = seqs[-1] - seqs[0] + 1 if seqs else 0
        lost = run["samples_lost"]
        if len(seqs) + lost != span:
            fail(f"/mcu/sample: {len(seqs)} samples + {lost} lost for a sequence of {span}")
        attachments = sorted(a.name for a in reader.iter_attachments())
        if attachments != ["calibration.json", "path.json", "robot.json"]:
            fail(f"attachments {attachments}")
        robot = json.loads(next(a for a in reader.iter_attachments() if a.name == "robot.json").data)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        if "mwr.run" not in metadata:
            fail("no mwr.run metadata")
    print(f"mcap reader: {len(topics)} channels with schemas; run {run['id']}: {n} telemetry rows, "
          + ", ".join(f"{t} {counts[t]}" for t in PER_TICK + ["/mwr/replay/tick", "/mcu/sample"])
          + f" ({lost} samples lost)"
          + f"; attachments {', '.join(attachments)} (robot {robot['name']!r}); "
          + f"controller {metadata['mwr.run'].get('controller')}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
