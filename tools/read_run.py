#!/usr/bin/env python3
"""Read a usm run (MCAP file) in Python.

    python3 -m pip install mcap numpy
    python3 tools/read_run.py outputs/usr60-rig-startup.mcap [--topic /rotor/state] [--csv OUT.csv]

Every usm message is one JSON object on a named topic; log_time is the
simulated time in nanoseconds. This script loads one topic's numeric fields
into numpy arrays, prints the channels of the file, the run's status and the
topic's fields with their mean over the last 20 % of the run, and can write
the topic as CSV. Import it to use `load_topic` from your own scripts.
"""

import argparse
import json
import sys

import numpy as np
from mcap.reader import make_reader


def load_topic(path, topic):
    """Return (time_s, {field: numpy array}) for the scalar numeric fields of a topic."""
    times, rows = [], []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, _channel, message in reader.iter_messages(topics=[topic]):
            times.append(message.log_time * 1e-9)
            rows.append(json.loads(message.data))
    fields = {}
    if rows:
        for key, value in rows[0].items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                fields[key] = np.array([float(r.get(key, np.nan)) for r in rows])
    return np.array(times), fields


def summary(path):
    """Channels with their message counts, and the run_status metadata."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary()
        channels = {}
        if stats is not None and stats.statistics is not None:
            for cid, count in stats.statistics.channel_message_counts.items():
                channels[stats.channels[cid].topic] = count
        status = {}
        for record in reader.iter_metadata():
            if record.name == "run_status":
                status = dict(record.metadata)
    return channels, status


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", help="an MCAP file written by usm run")
    parser.add_argument("--topic", default="/rotor/state")
    parser.add_argument("--csv", help="write the topic's numeric fields to this CSV file")
    args = parser.parse_args()

    channels, status = summary(args.file)
    print(f"{args.file}: status {status.get('status', 'unknown')}")
    for topic, count in sorted(channels.items()):
        print(f"  {topic:20s} {count:8d} messages")

    t, fields = load_topic(args.file, args.topic)
    if len(t) == 0:
        print(f"no messages on {args.topic}", file=sys.stderr)
        return 1
    tail = t >= t[0] + 0.8 * (t[-1] - t[0])
    print(f"{args.topic}: {len(t)} samples, {t[0] * 1e3:.4f} .. {t[-1] * 1e3:.4f} ms")
    print("  field (mean over the last 20 %)")
    for key, values in fields.items():
        print(f"  {key:28s} {np.nanmean(values[tail]): .6g}")

    if args.csv:
        names = list(fields)
        table = np.column_stack([t] + [fields[k] for k in names])
        np.savetxt(args.csv, table, delimiter=",", header=",".join(["time_s"] + names), comments="")
        print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
