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

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def edit(text, key, value):
    """`key = value` in the [estimator] table (added when absent; None: removed)."""
    pat = re.compile(rf"^{key}\s*=.*$", re.M)
    if value is None:
        return pat.sub("", text)
    if pat.search(text):
        return pat.sub(f"{key} = {value}", text)
    return text.replace("[estimator]\n", f"[estimator]\n{key} = {value}\n", 1)


def run(binary, config, scenario, seed):
    out = subprocess.run(
        [binary, "simulate", config, "--json", "--scenario", scenario, "--seed", str(seed)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)["scenarios"][0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=os.path.join(ROOT, "examples/paper.toml"))
    ap.add_argument("--scenario", default="eight-direction")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--binary", default=os.path.join(ROOT, "target/release/sinew"))
    a = ap.parse_args()
    base = open(a.config).read()
    settings = [("OU tau = 1 s", 1.0, q) for q in (0.03, 0.045, 0.06, 0.09, 0.12, 0.2)]
    settings += [("constant velocity", None, q) for q in (0.03, 0.06, 0.1, 0.2, 0.3)]
    print(f"{a.scenario}, seeds 1-{a.seeds}, error against the true palm [cm]")
    print("model              accel_noise | max: mean  smallest | RMS: mean  smallest | vs filtered: worst max")
    with tempfile.TemporaryDirectory() as d:
        for label, tau, q in settings:
            text = edit(edit(base, "accel_noise", q), "velocity_time_constant", tau)
            cfg = os.path.join(d, "limit.toml")
            open(cfg, "w").write(text)
            rows = [run(a.binary, cfg, a.scenario, s) for s in range(1, a.seeds + 1)]
            mx = [r["true_error_cm"]["max"] for r in rows]
            rms = [r["true_error_cm"]["rms"] for r in rows]
            filt = max(r["error_cm"]["max"] for r in rows)
            print(
                f"{label:18} {q:11} | {statistics.mean(mx):9.2f} {min(mx):9.2f} | "
                f"{statistics.mean(rms):9.3f} {min(rms):9.3f} | {filt:8.2f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
