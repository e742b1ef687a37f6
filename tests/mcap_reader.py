"""A run's MCAP file as the independent Python `mcap` package reads it.

Usage: python mcap_reader.py FILE RUN_JSON TELEMETRY_NDJSON
Checks the channel list and schemas, the message counts against what the
run itself recorded — one /mwr/tick message carrying the run per telemetry
row of the run, the very same values in the same order; one pose and one
transform per recorded tick; every sample of the run's sequence except
those it lost — and the attachments; prints the figures. Nothing here
depends on how fast the host ran.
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
    "/mwr/tick": ("mwr.Tick", "jsonschema"),
    "/mwr/status": ("mwr.Status", "jsonschema"),
    "/mcu/sample": ("mwr.SampleJson", "jsonschema"),
    "/mcu/command": ("mwr.CommandJson", "jsonschema"),
    "/mwr/replay/start": ("mwr.ReplayStart", "jsonschema"),
    "/mwr/replay/end": ("mwr.RunEnd", "jsonschema"),
}
PER_TICK = ["/mwr/pose", "/tf"]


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
        run_ticks = []
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/mcu/sample":
                seqs.append(json.loads(message.data)["seq"])
            if channel.topic == "/mwr/tick":
                t = json.loads(message.data)
                if t.get("run_id") == run["id"]:
                    run_ticks.append(t)
        n = len(rows)
        if run_ticks != rows:
            fail(f"/mwr/tick holds {len(run_ticks)} ticks of run {run['id']}, not the run's {n} telemetry rows")
        ticks = counts.get("/mwr/tick", 0)
        for topic in PER_TICK:
            if counts.get(topic, 0) != ticks:
                fail(f"{topic}: {counts.get(topic, 0)} messages for the {ticks} recorded ticks")
        if any(b <= a for a, b in zip(seqs, seqs[1:])):
            fail("samples out of order")
        span = seqs[-1] - seqs[0] + 1 if seqs else 0
        lost = run["samples_lost"]
        if len(seqs) + lost != span:
            fail(f"/mcu/sample: {len(seqs)} samples + {lost} lost for a sequence of {span}")
        attachments = sorted(a.name for a in reader.iter_attachments())
        if attachments != ["calibration.json", "heading.json", "path.json", "robot.json", "run.json"]:
            fail(f"attachments {attachments}")
        robot = json.loads(next(a for a in reader.iter_attachments() if a.name == "robot.json").data)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        if "mwr.run" not in metadata:
            fail("no mwr.run metadata")
    print(f"mcap reader: {len(topics)} channels with schemas; run {run['id']}: {n} telemetry rows = its ticks "
          + "on /mwr/tick; " + ", ".join(f"{t} {counts[t]}" for t in ["/mwr/tick"] + PER_TICK + ["/mcu/sample"])
          + f" ({lost} samples lost)"
          + f"; attachments {', '.join(attachments)} (robot {robot['name']!r}); "
          + f"controller {metadata['mwr.run'].get('controller')}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
