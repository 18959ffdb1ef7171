"""Overhead of one `Planner.plan` call from Python over the same call in Rust.

The paper's robot, T_w = 20, the `banded` backend, one real-time iteration
per call, the same window every call (warm-started). The solve varies by
more than the overhead, so each call's reported solve time
(`report.solve_time_us`, measured inside the Rust planner) is subtracted
from its wall-clock time; the Rust figure is the same quantity for a call
made straight in Rust on the same planner and window
(`Planner._rust_overhead_ns`). Prints the medians.

    python python/bench_overhead.py [calls]
"""

import statistics
import sys
import time
from pathlib import Path

import numpy as np

# Import the installed package, not the source folder beside this script.
HERE = Path(__file__).resolve().parent
sys.path = [p for p in sys.path if Path(p or ".").resolve() != HERE]
import sinew  # noqa: E402

ROOT = HERE.parent


def main(calls: int = 5000) -> None:
    robot = sinew.Robot.from_toml(ROOT / "examples" / "paper.toml")
    T = 20
    planner = sinew.Planner(robot, horizon=T, solver="banded", rti_iterations=1,
                            weights={"accel": 1e-3, "lambda_align": 1e3, "lambda_vel": 0.1})
    q = np.array([0.6, 0.2, 0.5, -0.3, 0.4, 0.5])
    s = np.arange(T + 1) * 0.05
    targets = np.stack([np.full(T + 1, 0.25), 0.05 * np.cos(s), 0.40 + 0.05 * np.sin(s)], axis=1)
    for _ in range(200):  # warm up
        planner.plan(q, q, targets, 0.05)
    py, total = [], []
    clock = time.perf_counter_ns
    for _ in range(calls):
        t0 = clock()
        _, report = planner.plan(q, q, targets, 0.05)
        wall = clock() - t0
        total.append(wall)
        py.append(wall - report.solve_time_us * 1e3)
    rust = planner._rust_overhead_ns(calls)
    med = statistics.median
    print(f"{calls} calls, T_w = {T}, banded, 1 SQP iteration per call")
    print(f"  wall-clock per call from Python          {med(total) / 1e3:8.2f} us (median)")
    print(f"  outside the solve, from Python           {med(py) / 1e3:8.2f} us (median)")
    print(f"  outside the solve, straight in Rust      {med(rust) / 1e3:8.2f} us (median)")
    print(f"  Python overhead over Rust                {(med(py) - med(rust)) / 1e3:8.2f} us")
    # The lists and numpy arrays a caller may pass: lists cost a conversion.
    ql, tl = q.tolist(), targets.tolist()
    lists = []
    for _ in range(calls // 5):
        t0 = clock()
        _, report = planner.plan(ql, ql, tl, 0.05)
        lists.append(clock() - t0 - report.solve_time_us * 1e3)
    print(f"  Python overhead with lists, not arrays   {(med(lists) - med(rust)) / 1e3:8.2f} us")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5000)
