"""Reads an MCAP recording with Foxglove's own reader (the PyPI `mcap` package) and prints, as
JSON, per topic: its schema's name, its message encoding, its log times (ns) and, for JSON
channels, the decoded messages. The recording tests compare it with what egopat3d wrote."""
import json
import sys

from mcap.reader import make_reader

topics = {}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
        t = topics.setdefault(channel.topic, {
            "schema": schema.name if schema else None,
            "encoding": channel.message_encoding,
            "log_times": [],
            "json": [],
        })
        t["log_times"].append(message.log_time)
        if channel.message_encoding == "json":
            t["json"].append(json.loads(message.data))
print(json.dumps(topics))
