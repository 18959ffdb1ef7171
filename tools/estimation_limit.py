#!/usr/bin/env python3
"""How close can any tuning of sinew's target filter bring the tip to the
true palm?  Issue 13 asks for <= 1.5 cm max and <= 0.6 cm RMS against the
true palm on every seed of `examples/paper.toml`.  The depth of a palm comes
from the hand width, with the file's 3 % frame-to-frame jitter (plus the
landmarks' 2 px): about 1 cm per frame at the tip camera's 0.3 m, 2 cm at the
world cameras' 0.6-0.7 m.  This script runs one scenario of the real closed
loop (`sinew simulate --json`) over seeds and a sweep of the filter's motion
model (the Ornstein-Uhlenbeck velocity of the file and the constant-velocity
model, each at several process-noise densities), and prints, per setting, the
error against the true palm: mean / smallest of the per-seed maxima, mean /
smallest of the per-seed RMS, and the worst error against the filtered target.

    cargo build --release
    python3 tools/estimation_limit.py [--scenario eight-direction] [--seeds 20]
    python3 tools/estimation_limit.py --sinusoid   # the one-axis filter alone

Nothing is asserted: it measures a limit, it is not a test.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


HEADER = re.compile(r"^[ \t]*\[[ \t]*estimator[ \t]*\][ \t]*(#.*)?$", re.M)
TABLE = re.compile(r"^[ \t]*\[", re.M)


def edit(text, key, value):
    """`key = value` in the [estimator] table (added, with the table if
    there is none; `None`: removed); only that table's lines are touched.
    Checked by parsing the result (a ValueError names what went wrong)."""
    text = text.replace("\r\n", "\n")
    if not text.endswith("\n"):
        text += "\n"
    h = HEADER.search(text)
    if h is None:
        text += "\n[estimator]\n"
        h = HEADER.search(text)
    start = h.end() + 1
    nxt = TABLE.search(text, start)
    end = nxt.start() if nxt else len(text)
    body = text[start:end]
    line = re.compile(rf"^[ \t]*{re.escape(key)}[ \t]*=.*\n?", re.M)
    body = line.sub("", body)
    if value is not None:
        body = f"{key} = {value}\n" + body
    out = text[:start] + body + text[end:]
    got = tomllib.loads(out).get("estimator", {}).get(key)
    if (value is None and got is not None) or (value is not None and got != value):
        raise ValueError(f"[estimator] {key}: wanted {value!r}, the edited file has {got!r}")
    return out


def run(binary, config, scenario, seed):
    """One `sinew simulate --json` run; its scenario's result (sinew's own
    message on a failure)."""
    p = subprocess.run(
        [binary, "simulate", config, "--json", "--scenario", scenario, "--seed", str(seed)],
        capture_output=True,
        text=True,
    )
    if p.returncode != 0:
        sys.exit(f"sinew simulate {config} --seed {seed} failed ({p.returncode}): {p.stderr.strip()}")
    return json.loads(p.stdout)["scenarios"][0]


def stat(rows, key, field):
    """The per-seed `key.field` values, or None where a run has none (no
    followed hand, no ground truth)."""
    return [(r.get(key) or {}).get(field) for r in rows]


def fmt(values, how, f):
    have = [v for v in values if v is not None]
    if len(have) < len(values):
        return f"{'missing':>9}"
    return f"{how(have):9.{f}f}"


def sinusoid_bound(sigma=0.0095, amplitude=0.04, period=3.0, rate=30.0, ahead=0.03 + 1 / 30,
                   seconds=32.0, runs=10):
    """One axis, the truth known: a constant-velocity Kalman filter on a
    sinusoid (eight-direction's stroke) under white noise `sigma` [m] per
    frame, forecast `ahead` [s] (latency and one control step), its noise
    density tuned over a grid for the least RMS. Returns (q, RMS, mean max)
    in m; the first second of each run is left out."""
    import math
    import random

    rng = random.Random(1)
    h = 1 / rate
    n = int(seconds * rate)
    w = 2 * math.pi / period
    best = None
    for q in (1e-4, 3e-4, 1e-3, 2e-3, 3e-3, 5e-3, 1e-2, 3e-2):
        sq, mx, cnt = 0.0, 0.0, 0
        for _ in range(runs):
            x, v = 0.0, 0.0
            pxx, pxv, pvv = sigma * sigma, 0.0, 0.01
            run_max = 0.0
            for k in range(n):
                t = k * h
                # predict (white acceleration of density q)
                x += v * h
                pxx += 2 * h * pxv + h * h * pvv + q * h ** 3 / 3
                pxv += h * pvv + q * h * h / 2
                pvv += q * h
                z = amplitude * math.sin(w * t) + rng.gauss(0.0, sigma)
                s = pxx + sigma * sigma
                kx, kv = pxx / s, pxv / s
                r = z - x
                x += kx * r
                v += kv * r
                pxx, pxv, pvv = (1 - kx) * pxx, (1 - kx) * pxv, pvv - kv * pxv
                if t >= 1.0:
                    e = x + v * ahead - amplitude * math.sin(w * (t + ahead))
                    sq += e * e
                    cnt += 1
                    run_max = max(run_max, abs(e))
            mx += run_max / runs
        rms = math.sqrt(sq / cnt)
        if best is None or rms < best[1]:
            best = (q, rms, mx)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=os.path.join(ROOT, "examples/paper.toml"))
    ap.add_argument("--scenario", default="eight-direction")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--binary", default=os.environ.get("SINEW_BIN", os.path.join(ROOT, "target/release/sinew")),
                    help="the sinew binary (default $SINEW_BIN, else target/release/sinew)")
    ap.add_argument("--ou", default="0.03,0.045,0.06,0.09,0.12,0.2",
                    help="accel_noise values of the Ornstein-Uhlenbeck rows (comma-separated)")
    ap.add_argument("--cv", default="0.03,0.06,0.1,0.2,0.3",
                    help="accel_noise values of the constant-velocity rows")
    ap.add_argument("--sinusoid", action="store_true",
                    help="only the one-axis Kalman filter on the known stroke (no binary needed)")
    a = ap.parse_args()
    if a.sinusoid:
        q, rms, mx = sinusoid_bound()
        print(f"one-axis constant-velocity Kalman filter, 4 cm / 3 s stroke, 0.95 cm noise, "
              f"best q = {q:g} m^2/s^3: RMS {rms * 100:.3f} cm, mean max over 32 s {mx * 100:.2f} cm")
        return 0
    if a.seeds < 1:
        ap.error("--seeds must be at least 1")
    if not os.path.exists(a.binary):
        ap.error(f"{a.binary}: no such binary (cargo build --release, or --binary / $SINEW_BIN)")
    base = open(a.config).read()
    ou = [float(q) for q in a.ou.split(",")] if a.ou else []
    cv = [float(q) for q in a.cv.split(",")] if a.cv else []
    settings = [("OU tau = 1 s", 1.0, q) for q in ou]
    settings += [("constant velocity", None, q) for q in cv]
    print(f"{a.scenario}, seeds 1-{a.seeds}, error against the true palm [cm]")
    print("model              accel_noise | max: mean  smallest | RMS: mean  smallest | vs filtered: worst max")
    # The edited file sits next to the original, so that paths in it (a
    # path scenario's CSV) resolve as they do there.
    with tempfile.TemporaryDirectory(dir=os.path.dirname(os.path.abspath(a.config))) as d:
        for label, tau, q in settings:
            text = edit(edit(base, "accel_noise", q), "velocity_time_constant", tau)
            cfg = os.path.join(d, os.path.basename(a.config))
            open(cfg, "w").write(text)
            rows = [run(a.binary, cfg, a.scenario, s) for s in range(1, a.seeds + 1)]
            mx = stat(rows, "true_error_cm", "max")
            rms = stat(rows, "true_error_cm", "rms")
            # A run that never followed a hand has no error against a
            # filtered target (null): reported as missing, not as 0.
            filt = stat(rows, "error_cm", "max")
            print(
                f"{label:18} {q:11} | {fmt(mx, statistics.mean, 2)} {fmt(mx, min, 2)} | "
                f"{fmt(rms, statistics.mean, 3)} {fmt(rms, min, 3)} | {fmt(filt, max, 2)}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
