#!/usr/bin/env python3
"""Streams a folder of frames to `egopat3d serve` and writes one JSON prediction per line.

    pip install websockets
    python examples/serve_client.py ws://127.0.0.1:8765/stream FRAMES_DIR [--fps 30] [--robot]

The frame message (PROTOCOL.md): a u32 little-endian header length, a JSON header
{"t": capture time in s, "index": frame number} (no "landmarks": the server runs MediaPipe
Hands), then the JPEG or PNG bytes. The token, if the server has one, is read from
$EGOPAT3D_SERVE_TOKEN and sent as a bearer token.
"""
import argparse
import json
import os
import struct
import sys
import threading
import time

from websockets.sync.client import connect


def frame_message(t, index, image):
    header = json.dumps({"t": t, "index": index}).encode()
    return struct.pack("<I", len(header)) + header + image


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("url", help="ws://HOST:PORT/stream")
    ap.add_argument("frames", help="a folder of .png / .jpg frames, streamed in name order")
    ap.add_argument("--fps", type=float, default=30.0, help="camera rate to stream at")
    ap.add_argument("--lockstep", action="store_true",
                    help="send each frame only after the previous one's reply (no drops)")
    ap.add_argument("--robot", action="store_true", help="this stream drives the server's robot")
    ap.add_argument("--out", help="JSON-lines file (default: standard output)")
    args = ap.parse_args()

    names = sorted(n for n in os.listdir(args.frames)
                   if n.lower().endswith((".png", ".jpg", ".jpeg")))
    if not names:
        sys.exit(f"{args.frames}: no .png or .jpg frames")
    url = args.url + ("?robot=1" if args.robot else "")
    token = os.environ.get("EGOPAT3D_SERVE_TOKEN")
    headers = {"Authorization": f"Bearer {token}"} if token else None
    out = open(args.out, "w") if args.out else sys.stdout
    last = len(names) - 1
    done = threading.Event()

    with connect(url, additional_headers=headers, max_size=None) as ws:
        print("server:", ws.recv(), file=sys.stderr)

        def read():
            # one reply per predicted frame; errors are printed and streaming goes on
            while not done.is_set():
                try:
                    reply = json.loads(ws.recv(timeout=10))
                except Exception as e:  # the server closed, or nothing came for 10 s
                    print("stopped reading:", e, file=sys.stderr)
                    break
                if reply["type"] == "prediction":
                    out.write(json.dumps(reply) + "\n")
                    if reply["index"] == last:
                        done.set()
                else:
                    print("server:", reply, file=sys.stderr)
                got.set()

        got = threading.Event()
        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        start = time.monotonic()
        for index, name in enumerate(names):
            with open(os.path.join(args.frames, name), "rb") as f:
                image = f.read()
            due = start + index / args.fps
            time.sleep(max(0.0, due - time.monotonic()))
            got.clear()
            ws.send(frame_message(time.monotonic() - start, index, image))
            if args.lockstep:
                got.wait(timeout=30)
        done.wait(timeout=10)
    out.flush()


if __name__ == "__main__":
    main()
