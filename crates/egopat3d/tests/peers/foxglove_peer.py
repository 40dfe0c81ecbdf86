"""A Foxglove WebSocket peer (protocol foxglove.sdk.v1, as Foxglove's app speaks it): connects,
collects the advertised channels, subscribes to TOPIC and waits for one of its messages; prints
{"channels": [{"topic", "schemaName", "encoding"}...], "message": <the message, if JSON>}."""
import asyncio
import json
import struct
import sys

import websockets


async def main(url, topic):
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        channels = {}
        subscribed = None
        while True:
            raw = await asyncio.wait_for(ws.recv(), timeout=30)
            if isinstance(raw, str):
                op = json.loads(raw)
                if op.get("op") == "advertise":
                    for c in op["channels"]:
                        channels[c["id"]] = c
                    match = [c for c in channels.values() if c["topic"] == topic]
                    if match and subscribed is None:
                        subscribed = match[0]["id"]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 1, "channelId": subscribed}]}))
            elif raw[0] == 1:  # message data: opcode, subscription id, log time, payload
                (_, sub, _time) = struct.unpack_from("<BIQ", raw)
                if sub == 1:
                    payload = raw[13:]
                    listed = [{"topic": c["topic"], "schemaName": c.get("schemaName"),
                               "encoding": c["encoding"]} for c in channels.values()]
                    print(json.dumps({"channels": listed,
                                      "message": json.loads(payload) if payload[:1] == b"{" else None}))
                    return


asyncio.run(main(sys.argv[1], sys.argv[2]))
