#!/usr/bin/env python3
"""A Foxglove WebSocket client that subscribes to every channel and then
reads nothing: for measuring that a stalled viewer does not slow `sinew run
--view` (README, "Live view"). Standard library only.

    python3 tools/stalled_viewer.py 127.0.0.1:8765 [--seconds 120]

Waits for the server, handshakes (subprotocol foxglove.sdk.v1), reads the
advertised channels, subscribes to all of them, then sleeps with a 2 KiB
receive buffer until the server closes the connection or the time is up.
"""
import argparse
import json
import os
import socket
import struct
import sys
import time


def read_frame(s):
    def exact(n):
        b = b""
        while len(b) < n:
            c = s.recv(n - len(b))
            if not c:
                raise EOFError
            b += c
        return b

    h = exact(2)
    n = h[1] & 0x7F
    if n == 126:
        n = struct.unpack(">H", exact(2))[0]
    elif n == 127:
        n = struct.unpack(">Q", exact(8))[0]
    return h[0] & 0x0F, exact(n)


def send_text(s, text):
    b = text.encode()
    key = os.urandom(4)
    n = len(b)
    head = bytes([0x81])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack(">H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack(">Q", n)
    s.sendall(head + key + bytes(x ^ key[i % 4] for i, x in enumerate(b)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("addr", help="HOST:PORT of `sinew run --view`")
    ap.add_argument("--seconds", type=float, default=120.0)
    a = ap.parse_args()
    host, port = a.addr.rsplit(":", 1)
    deadline = time.time() + 30
    while True:
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
        try:
            s.connect((host, int(port)))
            break
        except OSError:
            s.close()
            if time.time() > deadline:
                sys.exit(f"no server at {a.addr}")
            time.sleep(0.2)
    s.sendall(
        (
            f"GET / HTTP/1.1\r\nHost: {a.addr}\r\nUpgrade: websocket\r\n"
            "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        ).encode()
    )
    head = b""
    while not head.endswith(b"\r\n\r\n"):
        head += s.recv(1)
    if not head.startswith(b"HTTP/1.1 101"):
        sys.exit(f"handshake refused: {head!r}")
    channels = []
    s.settimeout(2.0)
    try:
        while True:
            op, payload = read_frame(s)
            if op == 1:
                m = json.loads(payload)
                if m.get("op") == "advertise":
                    channels += [c["id"] for c in m["channels"]]
    except socket.timeout:
        pass
    subs = [{"id": i, "channelId": c} for i, c in enumerate(channels)]
    send_text(s, json.dumps({"op": "subscribe", "subscriptions": subs}))
    print(f"subscribed to {len(channels)} channels; reading nothing now", file=sys.stderr)
    time.sleep(a.seconds)


if __name__ == "__main__":
    main()
