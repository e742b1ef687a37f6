"""A run's MCAP file as the independent Python `mcap` package reads it.

Usage: python mcap_reader.py FILE DURATION_S MISSED_TICKS
Checks the channel list and schemas, message counts against the run's
duration (one pose per 15 ms tick, less the control periods the loop
missed; one sample per 5 ms; within 2 %), and the attachments; prints the
figures.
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
PERIODS = {"/mwr/pose": 0.015, "/tf": 0.015, "/mwr/wheels": 0.015, "/mwr/replay/tick": 0.015, "/mcu/sample": 0.005}


def fail(why):
    print(f"mcap reader: FAIL: {why}")
    sys.exit(1)


def main(path, duration_s, missed):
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
        last_sample = None
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/mcu/sample":
                s = json.loads(message.data)
                if last_sample is not None and s["seq"] <= last_sample:
                    fail(f"samples out of order: {s['seq']} after {last_sample}")
                last_sample = s["seq"]
        for topic, period in PERIODS.items():
            expected = duration_s / period - (missed if period == 0.015 else 0)
            if abs(counts.get(topic, 0) / expected - 1) > 0.02:
                fail(f"{topic}: {counts.get(topic, 0)} messages, expected {expected:.0f} ± 2 %")
        attachments = sorted(a.name for a in reader.iter_attachments())
        if attachments != ["calibration.json", "path.json", "robot.json"]:
            fail(f"attachments {attachments}")
        robot = json.loads(next(a for a in reader.iter_attachments() if a.name == "robot.json").data)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        if "mwr.run" not in metadata:
            fail("no mwr.run metadata")
    print(f"mcap reader: {len(topics)} channels with schemas; over {duration_s:.2f} s ({missed} periods missed): "
          + ", ".join(f"{t} {counts[t]}" for t in PERIODS)
          + f"; attachments {', '.join(attachments)} (robot {robot['name']!r}); "
          + f"controller {metadata['mwr.run'].get('controller')}")


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]))
