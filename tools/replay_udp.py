#!/usr/bin/env python3
"""Replay a landmark stream (JSON lines, README schema) over UDP at its
recorded speed, as tools/hand_tracker.py --udp would send it live.

    python3 tools/replay_udp.py tests/data/circle_yz.jsonl 127.0.0.1:5005 [--loops N]

Each frame's `t` is restamped with this process's monotonic clock at send
time (the sidecar's convention), so `sinew run --camera udp:…` measures its
age; `--loops N` repeats the recording N times back to back (a 12 s file
with --loops 5 gives a 60 s stream). Standard library only.
"""
import argparse
import json
import socket
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stream")
    ap.add_argument("address", help="HOST:PORT")
    ap.add_argument("--loops", type=int, default=1)
    args = ap.parse_args()
    host, port = args.address.rsplit(":", 1)
    frames = []
    with open(args.stream) as f:
        for line in f:
            line = line.strip()
            if line:
                frames.append(json.loads(line))
    if not frames:
        print("no frames", file=sys.stderr)
        return 1
    t_first, t_last = frames[0]["t"], frames[-1]["t"]
    period = (t_last - t_first) / max(len(frames) - 1, 1)
    span = t_last - t_first + period
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    for k in range(args.loops):
        for fr in frames:
            due = t0 + k * span + (fr["t"] - t_first)
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            fr = dict(fr, t=time.monotonic() - t0)
            sock.sendto(json.dumps(fr).encode(), (host, int(port)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
