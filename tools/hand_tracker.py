#!/usr/bin/env python3
"""MediaPipe Hands -> sinew landmark stream (JSON lines, one frame a line).

Each line: {"t": s, "width": px, "height": px, "hands": [{"handedness":
"Left"|"Right", "score": 0..1, "landmarks": [[x, y, z] x 21],
"world_landmarks": [[x, y, z] x 21]}]} with x, y normalized to the image and
z MediaPipe's relative depth; world landmarks in metres. A frame without a
hand has "hands": [].

Sources: --camera N (webcam), --video FILE, --image FILE [FILE ...].
Sinks: stdout (default) or --udp HOST:PORT (one datagram per frame).

    python tools/hand_tracker.py --video palm.mp4 > landmarks.jsonl
    sinew filter robot.toml landmarks.jsonl
"""
import argparse
import json
import socket
import sys
import time


def hands_of(result):
    out = []
    if not result.multi_hand_landmarks:
        return out
    worlds = result.multi_hand_world_landmarks or [None] * len(result.multi_hand_landmarks)
    for lm, world, handed in zip(result.multi_hand_landmarks, worlds, result.multi_handedness):
        c = handed.classification[0]
        hand = {
            "handedness": c.label,
            "score": float(c.score),
            "landmarks": [[p.x, p.y, p.z] for p in lm.landmark],
        }
        if world is not None:
            hand["world_landmarks"] = [[p.x, p.y, p.z] for p in world.landmark]
        out.append(hand)
    return out


def frames(args, cv2):
    """Yield (t, bgr image)."""
    if args.image:
        for i, path in enumerate(args.image):
            img = cv2.imread(path)
            if img is None:
                print(f"hand_tracker: cannot read image {path}", file=sys.stderr)
                continue
            yield i / args.fps, img
        return
    cap = cv2.VideoCapture(args.video if args.video else args.camera)
    if not cap.isOpened():
        raise SystemExit(f"hand_tracker: cannot open {'video ' + args.video if args.video else 'camera %d' % args.camera}")
    t0 = time.monotonic()
    while True:
        ok, img = cap.read()
        if not ok:
            break
        t = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0 if args.video else time.monotonic() - t0
        yield t, img
    cap.release()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--camera", type=int, default=0, help="webcam index (default 0)")
    src.add_argument("--video", help="video file")
    src.add_argument("--image", nargs="+", help="still images (t = index / --fps)")
    ap.add_argument("--fps", type=float, default=30.0, help="frame rate assumed for --image")
    ap.add_argument("--max-hands", type=int, default=2)
    ap.add_argument("--min-detection", type=float, default=0.5)
    ap.add_argument("--udp", help="send to HOST:PORT instead of stdout")
    args = ap.parse_args(argv)

    import cv2
    import mediapipe as mp

    sink = None
    if args.udp:
        host, port = args.udp.rsplit(":", 1)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink = (sock, (host, int(port)))
    last_t = -1.0
    with mp.solutions.hands.Hands(
        static_image_mode=bool(args.image),
        max_num_hands=args.max_hands,
        model_complexity=1,
        min_detection_confidence=args.min_detection,
    ) as hands:
        for t, img in frames(args, cv2):
            if t <= last_t:  # keep time stamps increasing (some drivers repeat them)
                t = last_t + 1e-6
            last_t = t
            h, w = img.shape[:2]
            result = hands.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
            line = json.dumps({"t": t, "width": w, "height": h, "hands": hands_of(result)})
            if sink:
                sink[0].sendto(line.encode(), sink[1])
            else:
                print(line, flush=True)


if __name__ == "__main__":
    main()
