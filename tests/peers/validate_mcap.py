#!/usr/bin/env python3
"""Independent check of a peghole MCAP log with the reference Python readers.

Usage: validate_mcap.py FILE [--expect-cycles N]

Opens FILE twice: with the seeking reader (chunk CRCs, summary, indexes) and with the
streaming reader (every record, data-section CRC). Decodes every message: CDR with
mcap_ros2, protobuf with mcap_protobuf, JSON by hand (there is no JSON decoder factory).
Checks that every channel has a schema, message counts match the summary statistics,
log times never decrease within a channel, cycle indices are contiguous, and the `run`
metadata and the `config.toml` attachment are present with zero drops.

Prints one line per channel and exits 0 if everything holds, 1 with the reasons otherwise.
"""

import argparse
import json
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

# What peghole writes: topic -> (message encoding, schema encoding, schema name).
EXPECTED = {
    "/ft/raw": ("cdr", "ros2msg", "geometry_msgs/msg/WrenchStamped"),
    "/ft/compensated": ("cdr", "ros2msg", "geometry_msgs/msg/WrenchStamped"),
    "/control/cycle": ("json", "jsonschema", "peghole.ControlCycle"),
    "/calib/sample": ("json", "jsonschema", "peghole.CalibSample"),
    "/tf": ("protobuf", "protobuf", "foxglove.FrameTransform"),
    "/scene": ("protobuf", "protobuf", "foxglove.SceneUpdate"),
    "/log": ("protobuf", "protobuf", "foxglove.Log"),
}


def check(path, expect_cycles):
    problems = []
    factories = [Ros2DecoderFactory(), ProtobufDecoderFactory()]
    decoders = {}

    # 1. Seeking reader: summary, chunk CRCs, every message decoded.
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=factories)
        header = reader.get_header()
        if not header.library.startswith("peghole/"):
            problems.append(f"header library {header.library!r} does not start with 'peghole/'")
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            return problems + ["no summary with statistics"]
        channels = summary.channels
        schemas = summary.schemas
        for cid, ch in channels.items():
            schema = schemas.get(ch.schema_id)
            if schema is None:
                problems.append(f"{ch.topic}: no schema (rosbag2 needs one)")
                continue
            want = EXPECTED.get(ch.topic)
            got = (ch.message_encoding, schema.encoding, schema.name)
            if want is None:
                problems.append(f"{ch.topic}: unexpected channel {got}")
            elif got != want:
                problems.append(f"{ch.topic}: {got}, expected {want}")
        missing = set(EXPECTED) - {c.topic for c in channels.values()}
        if missing:
            problems.append(f"missing channels: {sorted(missing)}")

        counts = Counter()
        last_time = {}
        cycles = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            counts[channel.id] += 1
            if message.log_time < last_time.get(channel.id, 0):
                problems.append(f"{topic}: log_time goes back at sequence {message.sequence}")
            last_time[channel.id] = message.log_time
            try:
                if channel.message_encoding == "json":
                    obj = json.loads(message.data)
                    if not isinstance(obj, dict):
                        raise ValueError("not a JSON object")
                    if topic == "/control/cycle":
                        cycles.append(obj["cycle"])
                        if len(obj["wrench_raw_in_sensor"]) != 6 or len(obj["base_from_flange"]) != 7:
                            raise ValueError("wrong array length")
                else:
                    key = channel.id
                    if key not in decoders:
                        for fac in factories:
                            dec = fac.decoder_for(channel.message_encoding, schema)
                            if dec is not None:
                                decoders[key] = dec
                                break
                        else:
                            raise ValueError(f"no decoder for {channel.message_encoding}")
                    msg = decoders[key](message.data)
                    if channel.message_encoding == "cdr":
                        if msg.header.frame_id != "ft_sensor":
                            raise ValueError(f"frame_id {msg.header.frame_id!r}")
                        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                        if stamp != message.log_time:
                            raise ValueError(f"header stamp {stamp} != log_time {message.log_time}")
                        _ = (msg.wrench.force.x, msg.wrench.torque.z)
            except Exception as e:  # noqa: BLE001 - report any decode failure
                problems.append(f"{topic}: message {message.sequence} does not decode: {e!r}")
                if len(problems) > 20:
                    return problems

        stats = summary.statistics
        for cid, ch in channels.items():
            want = stats.channel_message_counts.get(cid, 0)
            if counts[cid] != want:
                problems.append(f"{ch.topic}: read {counts[cid]} messages, summary says {want}")
        if sum(counts.values()) != stats.message_count:
            problems.append(f"read {sum(counts.values())} messages, summary says {stats.message_count}")

        for a, b in zip(cycles, cycles[1:]):
            if b != a + 1:
                problems.append(f"/control/cycle: index jumps from {a} to {b}")
                break
        if expect_cycles is not None and len(cycles) != expect_cycles:
            problems.append(f"/control/cycle: {len(cycles)} records, expected {expect_cycles}")

        run = None
        for m in reader.iter_metadata():
            if m.name == "run":
                run = m.metadata
        if run is None:
            problems.append("no `run` metadata record")
        else:
            for key in ("command", "version", "seed", "gains", "calibration", "dropped"):
                if key not in run:
                    problems.append(f"run metadata lacks {key!r}")
            if run.get("dropped") != "0" or run.get("dropped_events") != "0":
                problems.append(f"records dropped: {run.get('dropped')} cycles, {run.get('dropped_events')} events")
        names = [a.name for a in reader.iter_attachments()]
        if "config.toml" not in names:
            problems.append(f"no config.toml attachment (attachments: {names})")

        for cid, ch in sorted(channels.items(), key=lambda kv: kv[1].topic):
            s = schemas.get(ch.schema_id)
            print(f"{ch.topic:18} {ch.message_encoding:9} {s.name if s else '-':34} {counts[cid]}")

    # 2. Streaming reader: every record in order, data-section CRC included.
    with open(path, "rb") as f:
        kinds = Counter()
        for record in StreamReader(f, validate_crcs=True).records:
            kinds[type(record).__name__] += 1
        if kinds["Message"] != stats.message_count:
            problems.append(f"stream reader saw {kinds['Message']} messages, summary says {stats.message_count}")
        if kinds["Metadata"] < 1 or kinds["Attachment"] < 1:
            problems.append(f"stream reader: metadata/attachment records missing ({dict(kinds)})")
    return problems


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--expect-cycles", type=int, default=None)
    args = ap.parse_args()
    try:
        problems = check(args.file, args.expect_cycles)
    except Exception as e:  # noqa: BLE001 - a reader error is a failed check
        problems = [f"reader error: {e!r}"]
    if problems:
        for p in problems:
            print(f"FAIL: {p}", file=sys.stderr)
        sys.exit(1)
    print(f"OK: {args.file}")


if __name__ == "__main__":
    main()
