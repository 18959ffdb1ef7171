#!/usr/bin/env python3
"""Independent optimality check of sinew's planner with CasADi + IPOPT.

The window NLP is built here from the project README's formulas alone
("Conventions" and "The problem solved at each step (exactly)"), not from
sinew's code:

    min  J(Q) + rho * sigma         over q_1 .. q_T and sigma >= 0
    J  = sum_{i=0}^{T-1} |(q_{i+1} - 2 q_i + q_{i-1}) / dt^2|^2_{W_a}      (q_{-1} = q_prev)
       + lambda1 * sum_{i=0}^{T} |f_FK(q_i) - p_i|^2_{W_p}
       + lambda2 * sum_{i=0}^{T-1} |q_{i+1} - q_i|^2_{W_v}
    s.t. for i = 1..T:   theta_x^2 + theta_y^2 <= (kappa_max L)^2   per segment
                         |dl_j(q_i)| <= tendon_travel                per tendon
         for i = 0..T-1: |q_{i+1,c} - q_{i,c}| <= max_bending_rate dt
         |f_FK(q_T) - p_T|^2 <= (eps + sigma)^2,  sigma >= 0

Modes:
  check ROBOT.toml WINDOW.json   sinew's plan vs IPOPT started from it (and cold)
  fixture FIXTURE.json           every case of a windows_ipopt.json-style fixture
  random N --seed S --out DIR    random windows of the paper robot for `check`

See tools/README.md.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

REPO = Path(__file__).resolve().parent.parent
DEFAULT_TERMINAL_PENALTY = 1e4  # README: rho = terminal_penalty, default 1e4
FEAS_TOL = 1e-7  # a plan violating a limit by more than this is infeasible
IPOPT_TOL = 1e-12


# --------------------------------------------------------------------------
# Robot description (README "Configuration (TOML)")


@dataclass
class Segment:
    length: float
    kappa_max: float
    tendon_travel: float
    max_bending_rate: float
    tendons: list[tuple[float, float]]  # (angle alpha_j, radius r_j)


@dataclass
class Robot:
    segments: list[Segment]
    convention: str = "torsion-free"
    base_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def dof(self) -> int:
        return 2 * len(self.segments)


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def robot_from_dict(doc: dict) -> Robot:
    r = doc["robot"]
    segs = []
    for s in r["segments"]:
        if "tendons" in s:
            tendons = [(float(t["angle"]), float(t["radius"])) for t in s["tendons"]]
        else:
            n = int(s.get("tendon_count", 4))
            off = float(s.get("tendon_angle_offset", math.pi / 4))
            rad = float(s["tendon_radius"])
            tendons = [(off + j * 2.0 * math.pi / n, rad) for j in range(n)]
        segs.append(
            Segment(
                length=float(s["length"]),
                kappa_max=float(s["kappa_max"]),
                tendon_travel=float(s["tendon_travel"]),
                max_bending_rate=float(s["max_bending_rate"]),
                tendons=tendons,
            )
        )
    conv = r.get("convention", "torsion-free")
    if conv not in ("torsion-free", "paper-eq10"):
        raise ValueError(f"robot.convention: unknown {conv!r}")
    return Robot(
        segments=segs,
        convention=conv,
        base_position=np.array(r.get("base_position", [0.0, 0.0, 0.0]), dtype=float),
        base_rotation=rpy_matrix(*r.get("base_rpy", [0.0, 0.0, 0.0])),
    )


def load_robot(path: str | Path) -> Robot:
    with open(path, "rb") as f:
        return robot_from_dict(tomllib.load(f))


# --------------------------------------------------------------------------
# Kinematics (README "Conventions"), symbolic in CasADi SX


def _sinc_of_square(s):
    """sin(x)/x as a smooth function of s = x^2 (series near 0, so that its
    derivatives are accurate at and near the straight pose)."""
    thr = 1e-2
    series = 1.0 - s / 6.0 + s**2 / 120.0 - s**3 / 5040.0 + s**4 / 362880.0
    s_safe = ca.if_else(s < thr, thr, s)
    x = ca.sqrt(s_safe)
    return ca.if_else(s < thr, series, ca.sin(x) / x)


def segment_transform(theta_x, theta_y, length: float, convention: str):
    """(R, p) of one PCC segment from its bending vector (README formulas).

    torsion-free: rotation by phi = |theta| about (-s_beta, c_beta, 0), i.e.
    rotation vector (-theta_y, theta_x, 0): R = I + a [k]x + b [k]x^2 with
    a = sin(phi)/phi, b = (1 - cos(phi))/phi^2 = (sin(phi/2)/(phi/2))^2 / 2;
    p = L [c_beta (1 - c_phi)/phi, s_beta (1 - c_phi)/phi, s_phi/phi]
      = L [theta_x b, theta_y b, a].
    paper-eq10: R = Rz(beta) Ry(phi) = R_torsion-free Rz(beta) (beta = 0 when
    straight), same p.
    """
    s = theta_x**2 + theta_y**2
    a = _sinc_of_square(s)
    b = 0.5 * _sinc_of_square(s / 4.0) ** 2
    tx, ty = theta_x, theta_y
    R = ca.vertcat(
        ca.horzcat(1 - b * tx * tx, -b * tx * ty, a * tx),
        ca.horzcat(-b * tx * ty, 1 - b * ty * ty, a * ty),
        ca.horzcat(-a * tx, -a * ty, 1 - b * s),
    )
    p = length * ca.vertcat(tx * b, ty * b, a)
    if convention == "paper-eq10":
        s_safe = ca.if_else(s > 0, s, 1.0)
        phi = ca.sqrt(s_safe)
        cb = ca.if_else(s > 0, tx / phi, 1.0)
        sb = ca.if_else(s > 0, ty / phi, 0.0)
        rz = ca.vertcat(ca.horzcat(cb, -sb, 0), ca.horzcat(sb, cb, 0), ca.horzcat(0, 0, 1))
        R = R @ rz
    return R, p


def fk_expr(robot: Robot, q):
    """World <- tip transform (R, p) of configuration q (an SX column)."""
    R = ca.SX(robot.base_rotation)
    p = ca.SX(robot.base_position)
    for k, seg in enumerate(robot.segments):
        Rs, ps = segment_transform(q[2 * k], q[2 * k + 1], seg.length, robot.convention)
        p = p + R @ ps
        R = R @ Rs
    return R, p


def tendon_matrix(robot: Robot):
    """D with dl = D q for every tendon (segment by segment, base first): a
    tendon of segment s at (alpha, r) runs through segments m <= s, so
    dl = -r sum_{m<=s} (theta_x,m cos alpha + theta_y,m sin alpha).
    Also the routed straight lengths sum_{m<=s} L_m and each row's travel."""
    rows, straight, travel = [], [], []
    acc_len = 0.0
    for s, seg in enumerate(robot.segments):
        acc_len += seg.length
        for alpha, r in seg.tendons:
            row = np.zeros(robot.dof)
            for m in range(s + 1):
                row[2 * m] = -r * math.cos(alpha)
                row[2 * m + 1] = -r * math.sin(alpha)
            rows.append(row)
            straight.append(acc_len)
            travel.append(seg.tendon_travel)
    return np.array(rows), np.array(straight), np.array(travel)


class Kinematics:
    """Numeric FK and tendon lengths from the same symbolic model."""

    def __init__(self, robot: Robot):
        self.robot = robot
        q = ca.SX.sym("q", robot.dof)
        R, p = fk_expr(robot, q)
        self._pose = ca.Function("pose", [q], [R, p])
        self._tip = ca.Function("tip", [q], [p])
        self.D, self.straight, self.travel = tendon_matrix(robot)

    def tip_position(self, q) -> np.ndarray:
        return np.array(self._tip(np.asarray(q, dtype=float))).ravel()

    def tip_pose(self, q) -> np.ndarray:
        R, p = self._pose(np.asarray(q, dtype=float))
        T = np.eye(4)
        T[:3, :3] = np.array(R)
        T[:3, 3] = np.array(p).ravel()
        return T

    def tendon_displacements(self, q) -> np.ndarray:
        return self.D @ np.asarray(q, dtype=float)

    def tendon_lengths(self, q) -> list[list[float]]:
        """Per segment, per tendon: absolute length base -> segment tip."""
        l = self.straight + self.tendon_displacements(q)
        out, k = [], 0
        for seg in self.robot.segments:
            out.append(list(l[k : k + len(seg.tendons)]))
            k += len(seg.tendons)
        return out


# --------------------------------------------------------------------------
# The window (README "WINDOW.json")


def _weight(w, n: int, name: str) -> np.ndarray:
    if isinstance(w, (int, float)):
        return np.full(n, float(w))
    if len(w) != n:
        raise ValueError(f"weights.{name}: needs {n} values, got {len(w)}")
    return np.array(w, dtype=float)


@dataclass
class Window:
    dt: float
    q_prev: np.ndarray
    q_current: np.ndarray
    targets: np.ndarray  # (T+1, 3)
    w_accel: np.ndarray
    w_align: np.ndarray
    w_vel: np.ndarray
    lambda_align: float
    lambda_vel: float
    terminal_tolerance: float
    terminal_penalty: float

    @property
    def T(self) -> int:
        return len(self.targets) - 1


def window_from_dict(d: dict, dof: int) -> Window:
    w = d["weights"]
    solver = d.get("solver", {}) or {}
    win = Window(
        dt=float(d["dt"]),
        q_prev=np.array(d["q_prev"], dtype=float),
        q_current=np.array(d["q_current"], dtype=float),
        targets=np.array(d["targets"], dtype=float),
        w_accel=_weight(w["accel"], dof, "accel"),
        w_align=_weight(w["align"], 3, "align"),
        w_vel=_weight(w["vel"], dof, "vel"),
        lambda_align=float(w["lambda_align"]),
        lambda_vel=float(w["lambda_vel"]),
        terminal_tolerance=float(d["terminal_tolerance"]),
        terminal_penalty=float(solver.get("terminal_penalty", DEFAULT_TERMINAL_PENALTY)),
    )
    if win.q_prev.shape != (dof,) or win.q_current.shape != (dof,):
        raise ValueError(f"q_prev / q_current: need {dof} values")
    if win.targets.ndim != 2 or win.targets.shape[1] != 3 or win.T < 1:
        raise ValueError("targets: need T_w + 1 >= 2 points [x, y, z]")
    return win


def load_window(path: str | Path, dof: int) -> Window:
    with open(path) as f:
        return window_from_dict(json.load(f), dof)


# --------------------------------------------------------------------------
# The NLP


def _robot_key(robot: Robot) -> tuple:
    return (
        robot.convention,
        tuple(robot.base_position),
        tuple(robot.base_rotation.ravel()),
        tuple((g.length, tuple(g.tendons)) for g in robot.segments),
    )


_IPOPT_OPTS = {
    "ipopt.tol": IPOPT_TOL,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.hessian_approximation": "exact",
    "ipopt.max_iter": 3000,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    # IPOPT relaxes every bound by 1e-8 (absolute, per row) by default. Off:
    # the optimum found is feasible, so a plan that beats it is infeasible.
    "ipopt.bound_relax_factor": 0.0,
    "ipopt.honor_original_bounds": "yes",
    "print_time": False,
}


class _NlpTemplate:
    """The window NLP of one robot geometry and horizon T, symbolic in the
    window's data (a CasADi parameter vector), so that one IPOPT instance
    serves every window of that shape.

    Parameters: q_prev (n), q_current (n), targets (3 (T+1)), W_a (n),
    W_p (3), W_v (n), lambda1, lambda2, 1/dt^2, eps, rho. Limits enter as
    numeric bounds on g (lbg/ubg) per window."""

    _cache: dict = {}

    @classmethod
    def get(cls, robot: Robot, T: int) -> "_NlpTemplate":
        key = (_robot_key(robot), T)
        if key not in cls._cache:
            cls._cache[key] = cls(robot, T)
        return cls._cache[key]

    def __init__(self, robot: Robot, T: int):
        n = robot.dof
        self.n, self.T = n, T
        qsym = ca.SX.sym("q", n)
        _, ptip = fk_expr(robot, qsym)
        fk = ca.Function("fk", [qsym], [ptip])
        self.fk = fk

        P = ca.SX.sym("P", 2 * n + 3 * (T + 1) + 2 * n + 3 + 5)
        k = 0

        def take(m):
            nonlocal k
            v = P[k : k + m]
            k += m
            return v

        q_prev, q_cur = take(n), take(n)
        targets = [take(3) for _ in range(T + 1)]
        Wa, Wp, Wv = take(n), take(3), take(n)
        lam1, lam2, inv_dt2, eps, rho = (take(1) for _ in range(5))
        assert k == P.shape[0]

        Qfree = ca.SX.sym("Q", n * T)
        sigma = ca.SX.sym("sigma")
        nodes = [q_cur] + [Qfree[i * n : (i + 1) * n] for i in range(T)]

        smooth = 0
        for i in range(T):
            qm1 = q_prev if i == 0 else nodes[i - 1]
            acc = (nodes[i + 1] - 2 * nodes[i] + qm1) * inv_dt2
            smooth += ca.dot(Wa, acc**2)
        align = 0
        for i in range(T + 1):
            e = fk(nodes[i]) - targets[i]
            align += ca.dot(Wp, e**2)
        cont = 0
        for i in range(T):
            dq = nodes[i + 1] - nodes[i]
            cont += ca.dot(Wv, dq**2)
        J = smooth + lam1 * align + lam2 * cont
        self.J_terms = ca.Function("J_terms", [Qfree, P], [smooth, lam1 * align, lam2 * cont])
        self.J = ca.Function("J", [Qfree, P], [J])

        # constraint rows (their bounds are set per window)
        g = []
        self.rows: list[tuple[str, int, int]] = []  # (family, node, index)
        D, _, _ = tendon_matrix(robot)
        for i in range(1, T + 1):
            q = nodes[i]
            for s in range(len(robot.segments)):
                g.append(q[2 * s] ** 2 + q[2 * s + 1] ** 2)
                self.rows.append(("curvature", i, s))
            dl = ca.mtimes(ca.DM(D), q)
            for j in range(D.shape[0]):
                g.append(dl[j])
                self.rows.append(("travel", i, j))
        for i in range(T):
            dq = nodes[i + 1] - nodes[i]
            for c in range(n):
                g.append(dq[c])
                self.rows.append(("rate", i, c))
        eT = fk(nodes[T]) - targets[T]
        g.append(ca.dot(eT, eT) - (eps + sigma) ** 2)
        self.rows.append(("terminal", T, 0))

        self.P = P
        nlp = {"x": ca.vertcat(Qfree, sigma), "p": P, "f": J + rho * sigma, "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("window", "ipopt", nlp, _IPOPT_OPTS)


class WindowNlp:
    """Eq. 16-17 of the README for one window; decision x = [q_1..q_T, sigma]."""

    def __init__(self, robot: Robot, win: Window):
        self.robot, self.win = robot, win
        n, T, dt = robot.dof, win.T, win.dt
        self.n, self.T = n, T
        self.tpl = tpl = _NlpTemplate.get(robot, T)
        self.fk = tpl.fk
        self.p = np.concatenate([
            win.q_prev, win.q_current, win.targets.ravel(), win.w_accel, win.w_align,
            win.w_vel, [win.lambda_align, win.lambda_vel, 1.0 / dt**2,
                        win.terminal_tolerance, win.terminal_penalty],
        ])
        _, _, travel = tendon_matrix(robot)
        lbg, ubg = [], []
        for fam, _, k in tpl.rows:
            if fam == "curvature":
                seg = robot.segments[k]
                lbg.append(-ca.inf)
                ubg.append((seg.kappa_max * seg.length) ** 2)
            elif fam == "travel":
                lbg.append(-travel[k])
                ubg.append(travel[k])
            elif fam == "rate":
                lim = robot.segments[k // 2].max_bending_rate * dt
                lbg.append(-lim)
                ubg.append(lim)
            else:  # terminal: |e|^2 - (eps + sigma)^2 <= 0
                lbg.append(-ca.inf)
                ubg.append(0.0)
        self.lbg, self.ubg = lbg, ubg
        self.lbx = [-ca.inf] * (n * T) + [0.0]
        self.ubx = [ca.inf] * (n * T + 1)

    # ---- evaluation of a plan (nodes 0..T) ----

    def objective(self, Q: np.ndarray) -> float:
        return float(self.tpl.J(Q[1:].ravel(), self.p))

    def terms(self, Q: np.ndarray) -> dict:
        s, a, c = self.tpl.J_terms(Q[1:].ravel(), self.p)
        return {"smooth": float(s), "align": float(a), "cont": float(c)}

    def terminal_error(self, Q: np.ndarray) -> float:
        return float(np.linalg.norm(np.array(self.fk(Q[-1])).ravel() - self.win.targets[-1]))

    def needed_slack(self, Q: np.ndarray) -> float:
        return max(0.0, self.terminal_error(Q) - self.win.terminal_tolerance)

    def penalized(self, Q: np.ndarray) -> float:
        """J + rho sigma with the smallest feasible sigma."""
        return self.objective(Q) + self.win.terminal_penalty * self.needed_slack(Q)

    def violations(self, Q: np.ndarray) -> dict:
        """Largest excess over each limit, in the units of the README's
        inequalities as written: curvature kappa - kappa_max [1/m], travel
        |dl| - tendon_travel [m], rate |q_{i+1,c} - q_{i,c}| - rate dt [rad]
        (sinew's `max_violation.rate` is this / dt, in rad/s); node0 is
        |q_0 - q_current| [rad]."""
        robot, win = self.robot, self.win
        D, _, travel = tendon_matrix(robot)
        curv = trav = rate = 0.0
        for i in range(1, self.T + 1):
            for s, seg in enumerate(robot.segments):
                k = math.hypot(Q[i, 2 * s], Q[i, 2 * s + 1]) / seg.length
                curv = max(curv, k - seg.kappa_max)
            trav = max(trav, float(np.max(np.abs(D @ Q[i]) - travel)))
        for i in range(self.T):
            for c in range(self.n):
                lim = robot.segments[c // 2].max_bending_rate
                rate = max(rate, abs(Q[i + 1, c] - Q[i, c]) - lim * win.dt)
        return {
            "curvature": max(curv, 0.0),
            "travel": max(trav, 0.0),
            "rate": max(rate, 0.0),
            "node0": float(np.max(np.abs(Q[0] - win.q_current))),
        }

    # ---- IPOPT ----

    def solve(self, Q0: np.ndarray) -> dict:
        """IPOPT from nodes Q0 (0..T), sigma started at the slack they need."""
        x0 = np.concatenate([Q0[1:].ravel(), [self.needed_slack(Q0)]])
        S = self.tpl.solver
        t0 = time.perf_counter()
        r = S(x0=x0, p=self.p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        wall = time.perf_counter() - t0
        st = S.stats()
        x = np.array(r["x"]).ravel()
        Q = np.vstack([self.win.q_current, x[:-1].reshape(self.T, self.n)])
        return {
            "status": st.get("return_status"),
            "success": bool(st.get("success")),
            "iterations": int(st.get("iter_count", -1)),
            "time_s": wall,
            "q": Q,
            "sigma": float(x[-1]),
            "objective": self.objective(Q),
            "penalized": self.penalized(Q),
            "terminal_error": self.terminal_error(Q),
            "violation": self.violations(Q),
        }


# --------------------------------------------------------------------------
# sinew


def find_sinew(explicit: str | None) -> str:
    cands = [explicit, os.environ.get("SINEW_BIN"), REPO / "target/release/sinew",
             REPO / "target/debug/sinew"]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return str(c)
    raise SystemExit(
        "nlp_check: no sinew binary (build it with `cargo build --release`, or pass "
        "--sinew PATH / set SINEW_BIN)"
    )


def run_sinew_plan(binary: str, robot_path, window_path, backend: str | None) -> dict:
    cmd = [binary, "plan", str(robot_path), str(window_path), "--json"]
    if backend:
        cmd += ["--solver", backend]
    p = subprocess.run(cmd, capture_output=True, text=True)
    try:
        return json.loads(p.stdout)
    except json.JSONDecodeError:
        raise SystemExit(
            f"nlp_check: `{' '.join(cmd)}` exited {p.returncode} without JSON:\n{p.stderr}"
        )


def rel_gap(value: float, reference: float) -> float:
    return (value - reference) / max(abs(reference), 1e-12)


# --------------------------------------------------------------------------
# check


def check(robot_path, window_path, sinew_bin: str, backend: str | None, tol: float,
          cold: bool = True, reference_q=None) -> dict:
    """sinew's plan of one window against IPOPT. `improvement` (the verdict)
    is (Phi_sinew - Phi_ipopt) / max(|Phi_ipopt|, 1e-12) with IPOPT started
    from sinew's plan and Phi = J + rho * max(0, |f_FK(q_T) - p_T| - eps),
    the cost actually minimized (= J when no slack is needed). `reference_q`
    (nodes 0..T, e.g. a fixture's optimum) adds a third IPOPT start."""
    robot = load_robot(robot_path)
    win = load_window(window_path, robot.dof)
    nlp = WindowNlp(robot, win)
    plan = run_sinew_plan(sinew_bin, robot_path, window_path, backend)
    Q = np.array(plan["q"], dtype=float)
    if Q.shape != (win.T + 1, robot.dof):
        raise SystemExit(f"nlp_check: sinew's q has shape {Q.shape}, expected {(win.T + 1, robot.dof)}")

    J_py = nlp.objective(Q)
    J_sinew = float(plan["objective"])
    viol = nlp.violations(Q)
    feasible = all(v <= FEAS_TOL for v in viol.values())
    phi_sinew = nlp.penalized(Q)

    warm = nlp.solve(Q)
    out = {
        "robot": str(robot_path),
        "window": str(window_path),
        "sinew": {
            "solver": plan.get("solver"),
            "status": plan.get("status"),
            "iterations": plan.get("iterations"),
            "kkt": plan.get("kkt"),
            "objective": J_sinew,
            "objective_python": J_py,
            "objective_rel_diff": (J_py - J_sinew) / max(abs(J_sinew), 1e-300),
            "terms_python": nlp.terms(Q),
            "terms_sinew": plan.get("objective_terms"),
            "terminal_error": nlp.terminal_error(Q),
            "terminal_slack_needed": nlp.needed_slack(Q),
            "terminal_slack_reported": plan.get("terminal_slack"),
            "penalized": phi_sinew,
            "violation": viol,
            "violation_reported": plan.get("max_violation"),
            "feasible": feasible,
        },
        "ipopt_from_sinew": {k: v for k, v in warm.items() if k != "q"},
    }
    # the minimized cost is J + rho*sigma; it equals J when neither needs a slack
    out["improvement"] = rel_gap(phi_sinew, warm["penalized"])
    out["improvement_J"] = rel_gap(J_sinew, warm["objective"])
    if cold:
        Qc = np.tile(win.q_current, (win.T + 1, 1))
        c = nlp.solve(Qc)
        out["ipopt_cold"] = {k: v for k, v in c.items() if k != "q"}
        out["improvement_vs_cold"] = rel_gap(phi_sinew, c["penalized"])
    if reference_q is not None:
        rq = nlp.solve(np.asarray(reference_q, dtype=float))
        out["ipopt_from_reference"] = {k: v for k, v in rq.items() if k != "q"}
    out["tol"] = tol
    out["pass"] = bool(feasible and out["improvement"] <= tol)
    return out


def print_check(r: dict) -> None:
    s, w = r["sinew"], r["ipopt_from_sinew"]
    v = s["violation"]
    print(f"sinew plan ({s['solver']}): status {s['status']}, {s['iterations']} SQP iterations")
    if s.get("kkt"):
        k = s["kkt"]
        print(f"  sinew's KKT       stationarity {k.get('stationarity', float('nan')):.2e}, "
              f"feasibility {k.get('feasibility', float('nan')):.2e}, "
              f"complementarity {k.get('complementarity', float('nan')):.2e}")
    print(f"  J sinew           {s['objective']:.15e}")
    print(f"  J python (README) {s['objective_python']:.15e}   rel diff {s['objective_rel_diff']:.2e}")
    print(f"  terminal error    {s['terminal_error']:.3e} m, slack needed {s['terminal_slack_needed']:.3e}"
          f" (sinew reports {s['terminal_slack_reported']})")
    print(f"  violation         curvature {v['curvature']:.2e} 1/m, travel {v['travel']:.2e} m, "
          f"rate {v['rate']:.2e} rad/step, node0 {v['node0']:.2e} rad -> "
          f"{'feasible' if s['feasible'] else 'INFEASIBLE'} (tol {FEAS_TOL:g})")
    print(f"IPOPT from sinew's plan: {w['status']}, {w['iterations']} it, {w['time_s'] * 1e3:.1f} ms")
    print(f"  J ipopt           {w['objective']:.15e}   sigma {w['sigma']:.3e}")
    print(f"  improvement       {r['improvement']:.3e} (J + rho sigma; J alone {r['improvement_J']:.3e})")
    if "ipopt_cold" in r:
        c = r["ipopt_cold"]
        print(f"IPOPT cold (q = q_current): {c['status']}, {c['iterations']} it, {c['time_s'] * 1e3:.1f} ms")
        print(f"  J ipopt cold      {c['objective']:.15e}   sigma {c['sigma']:.3e}   "
              f"sinew vs cold {r['improvement_vs_cold']:.3e}")
    print(f"{'PASS' if r['pass'] else 'FAIL'} (tol {r['tol']:g})")


# --------------------------------------------------------------------------
# fixture


def fixture_robot_toml(spec: dict) -> str:
    """The robot of a windows_ipopt.json fixture. Tendon travel 1 m: at most
    r * sum |theta| = 0.012 * 3 * 1.5 = 0.054 m is ever asked, so it never binds."""
    lines = ["[robot]", f'convention = "{spec.get("convention", "torsion-free")}"', ""]
    for _ in range(int(spec["segments"])):
        lines += [
            "[[robot.segments]]",
            f"length = {float(spec['length'])!r}",
            f"kappa_max = {float(spec['kappa_max'])!r}",
            "tendon_travel = 1.0",
            f"max_bending_rate = {float(spec['max_bending_rate'])!r}",
            "tendon_radius = 0.012",
            "tendon_count = 4",
            "",
        ]
    return "\n".join(lines)


def fixture(path, sinew_bin: str, backend: str | None, tol: float, as_json: bool) -> int:
    """Every case of a windows_ipopt.json-style fixture through `check`.

    The verdict per case is the gap of sinew's cost to the best exactly
    feasible optimum known: IPOPT (bounds not relaxed) started from sinew's
    plan and from the fixture's q. The raw gap to the fixture's objective is
    shown too; it is biased where limits are active, since the fixture was
    solved with IPOPT's default bound_relax_factor (1e-8 per row), so its q
    exceeds active limits by ~1e-8 and its objective is low by up to ~1e-6
    relative (column `fixture bias`)."""
    with open(path) as f:
        fx = json.load(f)
    rows = []
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="nlp_check_") as tmp:
        robot_path = Path(tmp) / "robot.toml"
        robot_path.write_text(fixture_robot_toml(fx["robot"]))
        for k, case in enumerate(fx["cases"]):
            wp = Path(tmp) / f"window_{k:02d}.json"
            wp.write_text(json.dumps(case["window"]))
            r = check(robot_path, wp, sinew_bin, backend, tol, cold=False,
                      reference_q=case.get("q"))
            J_fix = case.get("objective")
            s, w = r["sinew"], r["ipopt_from_sinew"]
            best = w["penalized"]
            bias = None
            if "ipopt_from_reference" in r:
                ref = r["ipopt_from_reference"]
                best = min(best, ref["penalized"])
                if J_fix is not None:
                    bias = rel_gap(ref["penalized"], J_fix)
            rows.append({
                "case": k,
                "expect": case["expect"],
                "curvature_active": bool(case.get("curvature_active")),
                "status": s["status"],
                "J_sinew": s["objective"],
                "J_fixture": J_fix,
                "J_ipopt": w["objective"],
                "sigma_sinew": s["terminal_slack_needed"],
                "sigma_ipopt": w["sigma"],
                "gap_fixture": None if J_fix is None else rel_gap(s["objective"], J_fix),
                "gap_ipopt": r["improvement"],
                "gap_best": rel_gap(s["penalized"], best),
                "fixture_bias": bias,
                "model_rel_diff": s["objective_rel_diff"],
                "violation": s["violation"],
                "feasible": s["feasible"],
                "ipopt_status": w["status"],
                "ipopt_ms": w["time_s"] * 1e3,
            })
    elapsed = time.perf_counter() - t_start

    judged = [r for r in rows if r["expect"] == "converged"]
    over = [r for r in judged if r["gap_best"] > tol or not r["feasible"]]
    worst = max(judged, key=lambda r: r["gap_best"]) if judged else None
    mismatch = [r["case"] for r in rows if r["status"] != r["expect"]]
    summary = {
        "cases": len(rows),
        "judged": len(judged),
        "over_tolerance": len(over),
        "over_cases": [r["case"] for r in over],
        "infeasible_cases": [r["case"] for r in rows if not r["feasible"]],
        "status_mismatch_cases": mismatch,
        "worst_gap": worst["gap_best"] if worst else 0.0,
        "worst_case": worst["case"] if worst else None,
        "max_model_rel_diff": max(abs(r["model_rel_diff"]) for r in rows),
        "ipopt_ms_max": max(r["ipopt_ms"] for r in rows),
        "ipopt_ms_mean": sum(r["ipopt_ms"] for r in rows) / len(rows),
        "elapsed_s": elapsed,
        "tol": tol,
        "backend": backend,
    }
    if as_json:
        print(json.dumps({"rows": rows, "summary": summary}, indent=1))
        return 1 if over else 0
    fmt = lambda g: "—" if g is None else f"{g:+.2e}"
    print(f"{'case':>4} {'expect':<16} {'curv':<4} {'sinew status':<16} {'J sinew':>12} "
          f"{'J fixture':>12} {'J ipopt':>12} {'gap fixture':>11} {'gap ipopt':>10} "
          f"{'gap best':>10} {'fix. bias':>10}")
    for r in rows:
        jf = "—" if r["J_fixture"] is None else f"{r['J_fixture']:.6e}"
        note = ""
        if not r["feasible"]:
            v = r["violation"]
            note = " INFEASIBLE " + ",".join(f"{k} {x:.1e}" for k, x in v.items() if x > FEAS_TOL)
        elif r in over:
            note = " *"
        print(f"{r['case']:>4} {r['expect']:<16} {'yes' if r['curvature_active'] else 'no':<4} "
              f"{r['status']:<16} {r['J_sinew']:>12.6e} {jf:>12} {r['J_ipopt']:>12.6e} "
              f"{fmt(r['gap_fixture']):>11} {fmt(r['gap_ipopt']):>10} {fmt(r['gap_best']):>10} "
              f"{fmt(r['fixture_bias']):>10}{note}")
    print(
        f"backend {backend or '(window / default)'}: worst gap {summary['worst_gap']:.2e} "
        f"(case {summary['worst_case']}); {summary['over_tolerance']} of {summary['judged']} "
        f"converged cases over tol {tol:g}; status differs from expect in cases "
        f"{mismatch or 'none'}; max |J python − J sinew|/J {summary['max_model_rel_diff']:.1e}; "
        f"IPOPT from sinew's plan {summary['ipopt_ms_mean']:.0f} ms mean, "
        f"{summary['ipopt_ms_max']:.0f} ms max; {elapsed:.1f} s in all"
    )
    return 1 if over else 0


# --------------------------------------------------------------------------
# random windows


def _random_feasible_q(rng, robot: Robot, kin: Kinematics, frac: float) -> np.ndarray:
    """A configuration with every segment's bend at most frac * kappa_max L and
    every tendon inside its travel."""
    for _ in range(1000):
        q = np.zeros(robot.dof)
        for s, seg in enumerate(robot.segments):
            phi = frac * seg.kappa_max * seg.length * math.sqrt(rng.uniform())
            beta = rng.uniform(-math.pi, math.pi)
            q[2 * s : 2 * s + 2] = phi * math.cos(beta), phi * math.sin(beta)
        if np.all(np.abs(kin.tendon_displacements(q)) <= 0.95 * kin.travel):
            return q
    raise RuntimeError("no configuration inside the travel limits found")


def random_window(rng, robot: Robot, kin: Kinematics, curvature_active: bool,
                  T: int = 20, dt: float = 1.0 / 30.0) -> dict:
    n = robot.dof
    rate = np.repeat([s.max_bending_rate for s in robot.segments], 2)
    bend_max = np.array([s.kappa_max * s.length for s in robot.segments])
    if curvature_active:
        # the targets come from a path that bends past kappa_max: the planner
        # must sit on the curvature limit (terminal tolerance 8 cm)
        q_c = _random_feasible_q(rng, robot, kin, 0.9)
        # push every segment to 1.15-1.35 x its limit along its bending plane
        q_a = q_c.copy()
        for s in range(len(robot.segments)):
            th = q_c[2 * s : 2 * s + 2]
            nrm = np.linalg.norm(th)
            d = th / nrm if nrm > 1e-9 else np.array([1.0, 0.0])
            q_a[2 * s : 2 * s + 2] = d * bend_max[s] * rng.uniform(1.15, 1.35)
        eps = 0.08
    else:
        q_a = _random_feasible_q(rng, robot, kin, 0.8)
        q_c = q_a + rng.normal(0.0, 0.03, n)
        eps = 0.005
    # the target path: the tip along a straight line in configuration space
    # from q_a, at about a third of the rate limits, plus ~2 mm noise
    vel = rng.uniform(-0.3, 0.3, n) * rate
    targets = []
    for i in range(T + 1):
        q_i = q_a + vel * i * dt
        if not curvature_active:
            for s in range(len(robot.segments)):  # keep the reference reachable
                th = q_i[2 * s : 2 * s + 2]
                lim = 0.95 * bend_max[s]
                if np.linalg.norm(th) > lim:
                    q_i[2 * s : 2 * s + 2] = th * lim / np.linalg.norm(th)
        targets.append(kin.tip_position(q_i) + rng.normal(0.0, 0.002, 3))
    q_prev = q_c - rng.uniform(-0.2, 0.2, n) * rate * dt
    if curvature_active:  # q_prev inside the limits too
        for s in range(len(robot.segments)):
            th = q_prev[2 * s : 2 * s + 2]
            if np.linalg.norm(th) > bend_max[s]:
                q_prev[2 * s : 2 * s + 2] = th * bend_max[s] / np.linalg.norm(th)
    return {
        "dt": dt,
        "q_prev": [float(x) for x in q_prev],
        "q_current": [float(x) for x in q_c],
        "targets": [[float(x) for x in p] for p in targets],
        "weights": {"accel": 1e-6, "align": 1.0, "vel": 1.0,
                    "lambda_align": 1000.0, "lambda_vel": 0.1},
        "terminal_tolerance": eps,
    }


def _curvature_ratio(robot: Robot, Q: np.ndarray) -> float:
    """Largest kappa / kappa_max over the free nodes."""
    return max(
        math.hypot(Q[i, 2 * s], Q[i, 2 * s + 1]) / (seg.length * seg.kappa_max)
        for i in range(1, len(Q))
        for s, seg in enumerate(robot.segments)
    )


def random_windows(n: int, seed: int, out: Path, robot_path: Path) -> list[Path]:
    """n reachable windows and n // 3 curvature-active ones. Each candidate is
    solved by IPOPT from a cold start and kept only when the terminal target
    is met without slack (and, for the curvature-active ones, the optimum
    sits on a curvature limit)."""
    robot = load_robot(robot_path)
    kin = Kinematics(robot)
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n + n // 3):
        active = k >= n
        for _attempt in range(50):
            w = random_window(rng, robot, kin, active)
            win = window_from_dict(w, robot.dof)
            nlp = WindowNlp(robot, win)
            sol = nlp.solve(np.tile(win.q_current, (win.T + 1, 1)))
            if not sol["success"] or nlp.needed_slack(sol["q"]) > 0.0:
                continue
            if active and _curvature_ratio(robot, sol["q"]) < 1.0 - 1e-9:
                continue
            break
        else:
            raise RuntimeError("no reachable random window in 50 attempts")
        p = out / (f"window_{k:03d}{'_curvature' if active else ''}.json")
        p.write_text(json.dumps(w, indent=1) + "\n")
        paths.append(p)
    return paths


# --------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="mode", required=True)

    c = sub.add_parser("check", help="sinew's plan of one window vs IPOPT")
    c.add_argument("robot")
    c.add_argument("window")
    c.add_argument("--sinew", help="sinew binary (default: SINEW_BIN or target/release/sinew)")
    c.add_argument("--backend", help="passed to `sinew plan --solver`")
    c.add_argument("--tol", type=float, default=1e-8)
    c.add_argument("--no-cold", action="store_true", help="skip the cold-start second opinion")
    c.add_argument("--json", action="store_true")

    f = sub.add_parser("fixture", help="every case of a windows_ipopt.json-style fixture")
    f.add_argument("fixture")
    f.add_argument("--sinew")
    f.add_argument("--backend")
    f.add_argument("--tol", type=float, default=1e-8)
    f.add_argument("--json", action="store_true")

    r = sub.add_parser("random", help="write N (+ N/3 curvature-active) random windows")
    r.add_argument("n", type=int)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", required=True)
    r.add_argument("--robot", default=str(REPO / "examples/paper.toml"))

    a = ap.parse_args(argv)
    if a.mode == "check":
        res = check(a.robot, a.window, find_sinew(a.sinew), a.backend, a.tol, cold=not a.no_cold)
        if a.json:
            print(json.dumps(res, indent=1))
        else:
            print_check(res)
        return 0 if res["pass"] else 1
    if a.mode == "fixture":
        return fixture(a.fixture, find_sinew(a.sinew), a.backend, a.tol, a.json)
    if a.mode == "random":
        for p in random_windows(a.n, a.seed, Path(a.out), Path(a.robot)):
            print(p)
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
