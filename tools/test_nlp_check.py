#!/usr/bin/env python3
"""Tests of tools/nlp_check.py itself: its model (written from the README)
must agree with sinew's numbers, else its verdicts on the planner mean
nothing. Needs a sinew binary (SINEW_BIN, else target/release/sinew, else
target/debug/sinew). Run: `python tools/test_nlp_check.py` or
`python -m pytest tools/test_nlp_check.py`."""
import json
import math
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import nlp_check as nc  # noqa: E402

REPO = HERE.parent
PAPER = REPO / "examples/paper.toml"
WINDOW = REPO / "examples/window.json"
FIXTURE = REPO / "tests/data/windows_ipopt.json"  # the project's copy of shared/fixtures/
SINEW = nc.find_sinew(None)

# a robot that uses every option of the TOML schema the model reads
ODD_ROBOT = """
[robot]
convention = "{convention}"
base_position = [0.1, -0.05, 0.3]
base_rpy = [0.3, -0.7, 2.1]

[[robot.segments]]
length = 0.2
kappa_max = 7.5
tendon_travel = 0.04
max_bending_rate = 1.5
tendon_radius = 0.012
tendon_count = 3
tendon_angle_offset = 0.4

[[robot.segments]]
length = 0.15
kappa_max = 9.0
tendon_travel = 0.04
max_bending_rate = 1.5
tendons = [
  {{ angle = 0.0, radius = 0.010 }},
  {{ angle = 2.2, radius = 0.012 }},
  {{ angle = 4.1, radius = 0.010 }},
]
"""

CONFIGS = [
    [0.0] * 6,
    [1e-9, 0.0, 0.0, -1e-9, 3e-10, 2e-10],
    [0.6, 0.2, 0.5, -0.3, 0.4, 0.5],
    [-1.06, 1.06, 1.5, 0.0, -0.2, -1.4],
    [-0.5, 0.2, 0.0, 0.0, 1e-9, 0.0],
    [3.0, -2.0, 0.05, 0.01, -2.5, 2.5],  # beyond the limits: the model is still defined
]


def sinew_fk(robot: Path, q):
    arg = ",".join(repr(float(x)) for x in q)
    out = subprocess.run([SINEW, "fk", str(robot), f"--q={arg}", "--json"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


class ModelMatchesSinew(unittest.TestCase):
    def test_objective_of_sinews_plan(self):
        """J recomputed from the README equals sinew's `objective` (1e-10)."""
        robot = nc.load_robot(PAPER)
        win = nc.load_window(WINDOW, robot.dof)
        nlp = nc.WindowNlp(robot, win)
        for backend in ("clarabel", "banded"):
            plan = nc.run_sinew_plan(SINEW, PAPER, WINDOW, backend)
            Q = np.array(plan["q"])
            self.assertEqual(Q.shape, (win.T + 1, robot.dof))
            J = nlp.objective(Q)
            self.assertLess(abs(J - plan["objective"]), 1e-10 * abs(plan["objective"]),
                            f"{backend}: python {J!r} vs sinew {plan['objective']!r}")
            terms = nlp.terms(Q)
            for name, v in plan["objective_terms"].items():
                self.assertLess(abs(terms[name] - v), 1e-10 * abs(plan["objective"]), name)
            self.assertLess(abs(nlp.terminal_error(Q) - plan["terminal_error"]), 1e-12)

    def test_objective_q_prev_and_weight_lists(self):
        """The same with q_prev != q_current and per-coordinate weights."""
        w = json.loads(WINDOW.read_text())
        w["q_prev"] = [x - 0.02 * (i + 1) for i, x in enumerate(w["q_current"])]
        w["weights"] = {"accel": [1e-3, 2e-3, 5e-4, 1e-3, 3e-3, 1e-4],
                        "align": [1.0, 2.0, 0.5], "vel": [1.0, 0.5, 2.0, 1.0, 1.5, 0.2],
                        "lambda_align": 800.0, "lambda_vel": 0.3}
        robot = nc.load_robot(PAPER)
        with tempfile.TemporaryDirectory() as d:
            wp = Path(d) / "w.json"
            wp.write_text(json.dumps(w))
            nlp = nc.WindowNlp(robot, nc.load_window(wp, robot.dof))
            plan = nc.run_sinew_plan(SINEW, PAPER, wp, "banded")
        J = nlp.objective(np.array(plan["q"]))
        self.assertLess(abs(J - plan["objective"]), 1e-10 * abs(plan["objective"]))

    def _check_fk(self, robot_path: Path):
        robot = nc.load_robot(robot_path)
        kin = nc.Kinematics(robot)
        for q in (c[: robot.dof] for c in CONFIGS):
            s = sinew_fk(robot_path, q)
            p = kin.tip_position(q)
            err = np.max(np.abs(p - np.array(s["tip_position"])))
            self.assertLess(err, 1e-12, f"{robot_path.name} q={q}: tip off by {err:.1e} m")
            T = kin.tip_pose(q)
            errR = np.max(np.abs(T - np.array(s["tip_pose"])))
            self.assertLess(errR, 1e-12, f"{robot_path.name} q={q}: pose off by {errR:.1e}")
            for mine, theirs in zip(kin.tendon_lengths(q), s["tendon_lengths"]):
                self.assertEqual(len(mine), len(theirs))
                self.assertLess(np.max(np.abs(np.array(mine) - theirs)), 1e-12,
                                f"{robot_path.name} q={q}: tendon lengths")

    def test_fk_paper_robot(self):
        self._check_fk(PAPER)

    def test_fk_base_transform_explicit_tendons_both_conventions(self):
        with tempfile.TemporaryDirectory() as d:
            for conv in ("torsion-free", "paper-eq10"):
                p = Path(d) / f"odd-{conv}.toml"
                p.write_text(ODD_ROBOT.format(convention=conv))
                self._check_fk(p)


class NlpMatchesFixture(unittest.TestCase):
    """IPOPT on the script's NLP, started from the fixture's optimum, stays at
    the fixture's objective where no limit is active (the fixture was solved
    with IPOPT's default bound relaxation, so where limits bind its objective
    is low by up to ~1e-6 relative; the script does not relax bounds)."""

    @unittest.skipUnless(FIXTURE.is_file(), f"{FIXTURE} not present")
    def test_fixture_optima(self):
        import tomllib

        fx = json.loads(FIXTURE.read_text())
        robot = nc.robot_from_dict(tomllib.loads(nc.fixture_robot_toml(fx["robot"])))
        checked = 0
        for k, case in enumerate(fx["cases"]):
            if case["objective"] is None:
                continue
            win = nc.window_from_dict(case["window"], robot.dof)
            nlp = nc.WindowNlp(robot, win)
            Q = np.array(case["q"])
            self.assertLess(abs(nlp.objective(Q) - case["objective"]), 1e-12 * case["objective"])
            sol = nlp.solve(Q)
            self.assertTrue(sol["success"], f"case {k}: {sol['status']}")
            self.assertLess(max(sol["violation"].values()), 1e-9, f"case {k}")
            gap = (sol["objective"] - case["objective"]) / case["objective"]
            limits_active = max(nlp.violations(Q).values()) > 0.0
            self.assertLess(abs(gap), 2e-6 if limits_active else 1e-9, f"case {k}: gap {gap:.1e}")
            checked += 1
        self.assertGreater(checked, 20)


class CheckMode(unittest.TestCase):
    def test_check_json_and_exit_code(self):
        out = subprocess.run(
            [sys.executable, str(HERE / "nlp_check.py"), "check", str(PAPER), str(WINDOW),
             "--sinew", SINEW, "--json", "--tol", "1e-3"],
            capture_output=True, text=True)
        r = json.loads(out.stdout)
        self.assertEqual(out.returncode, 0 if r["pass"] else 1, out.stderr)
        self.assertTrue(r["sinew"]["feasible"])
        self.assertLess(abs(r["sinew"]["objective_rel_diff"]), 1e-10)
        self.assertLess(r["ipopt_from_sinew"]["time_s"], 1.0)
        # IPOPT cannot end above the feasible plan it started from
        self.assertGreaterEqual(r["improvement"], -1e-9)

    def test_random_windows_are_valid(self):
        with tempfile.TemporaryDirectory() as d:
            paths = nc.random_windows(3, 7, Path(d), PAPER)
            self.assertEqual(len(paths), 4)
            robot = nc.load_robot(PAPER)
            for p in paths:
                win = nc.load_window(p, robot.dof)
                self.assertEqual(win.T, 20)
                self.assertTrue(math.isclose(win.dt, 1 / 30))
                plan = nc.run_sinew_plan(SINEW, PAPER, p, "banded")  # sinew accepts it
                self.assertIn("objective", plan)


if __name__ == "__main__":
    unittest.main(verbosity=2)
