#!/usr/bin/env python3
"""What a better position filter could gain at 0.3 s camera latency (issue 14's
fault table): a 1-D study of the depth channel alone, offline.

A still hand at 0.7 m from a world camera, its depth measured from the hand
width with 3.48 % noise per frame (the 3 % width jitter of examples/paper.toml
and 2 px landmark noise on a ~160 px knuckle distance), 30 frames/s, forecast
0.3 s + one control step ahead (what the planner's node 1 sees). Prints, over
20 seeds of 260 frames, the worst and the mean of the maximum forecast errors
of a constant-velocity Kalman filter (white acceleration q, as sinew's EKF
without `velocity_time_constant`), of the Ornstein-Uhlenbeck velocity filter
(`velocity_time_constant` tau: dv = -v/tau dt + q dW, discretized exactly) and
of interacting-multiple-model filters over constant-velocity models.

    python3 tools/latency_depth_study.py      # needs numpy (requirements-dev.txt)
"""
import numpy as np

DT = 1 / 30
AHEAD = 0.3 + DT
F = np.array([[1, DT], [0, 1]])
F_AHEAD = np.array([[1, AHEAD], [0, 1]])


def q_matrix(q):
    return q * q * np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]])


def cv(z, r, q):
    x, p, out = np.array([z[0], 0.0]), np.diag([r, 0.25]), []
    for zk in z[1:]:
        x, p = F @ x, F @ p @ F.T + q_matrix(q)
        k = p[:, 0] / (p[0, 0] + r)
        x, p = x + k * (zk - x[0]), p - np.outer(k, p[0, :])
        out.append((F_AHEAD @ x)[0])
    return np.array(out)


def ou(z, r, q, tau):
    """The Ornstein-Uhlenbeck velocity filter (sinew's VelocityModel)."""
    def model(h):
        a = np.exp(-h / tau)
        f = np.array([[1, tau * (1 - a)], [0, a]])
        x = h / tau
        qm = q * q * np.array([
            [tau**3 * (x - 2 * (1 - a) + (1 - a * a) / 2), tau**2 * (1 - a) ** 2 / 2],
            [tau**2 * (1 - a) ** 2 / 2, tau * (1 - a * a) / 2],
        ])
        return f, qm
    f, qm = model(DT)
    f_ahead, _ = model(AHEAD)
    x, p, out = np.array([z[0], 0.0]), np.diag([r, 0.25]), []
    for zk in z[1:]:
        x, p = f @ x, f @ p @ f.T + qm
        k = p[:, 0] / (p[0, 0] + r)
        x, p = x + k * (zk - x[0]), p - np.outer(k, p[0, :])
        out.append((f_ahead @ x)[0])
    return np.array(out)


def imm(z, r, qs, stay=0.98):
    m = len(qs)
    xs = [np.array([z[0], 0.0]) for _ in qs]
    ps = [np.diag([r, 0.25]) for _ in qs]
    mu = np.ones(m) / m
    pi = np.full((m, m), (1 - stay) / (m - 1))
    np.fill_diagonal(pi, stay)
    out = []
    for zk in z[1:]:
        c = pi.T @ mu
        w = (pi * mu[:, None]) / c[None, :]
        x0 = [sum(w[i, j] * xs[i] for i in range(m)) for j in range(m)]
        p0 = [sum(w[i, j] * (ps[i] + np.outer(xs[i] - x0[j], xs[i] - x0[j])) for i in range(m))
              for j in range(m)]
        like = np.zeros(m)
        for j in range(m):
            x, p = F @ x0[j], F @ p0[j] @ F.T + q_matrix(qs[j])
            s, nu = p[0, 0] + r, zk - x[0]
            like[j] = np.exp(-0.5 * nu * nu / s) / np.sqrt(s)
            k = p[:, 0] / s
            xs[j], ps[j] = x + k * nu, p - np.outer(k, p[0, :])
        mu = c * like
        mu /= mu.sum()
        out.append((F_AHEAD @ sum(mu[j] * xs[j] for j in range(m)))[0])
    return np.array(out)


def main():
    rng = np.random.default_rng(1)
    sigma = 0.7 * 0.0348
    r = sigma * sigma
    filters = [
        ("constant velocity, q = 0.05", lambda z: cv(z, r, 0.05)),
        ("constant velocity, q = 0.03", lambda z: cv(z, r, 0.03)),
        ("Ornstein-Uhlenbeck, q = 0.06, tau = 1 s (examples/paper.toml)", lambda z: ou(z, r, 0.06, 1.0)),
        ("Ornstein-Uhlenbeck, q = 0.05, tau = 0.5 s", lambda z: ou(z, r, 0.05, 0.5)),
        ("IMM, q = {0.01, 0.3}", lambda z: imm(z, r, [0.01, 0.3])),
        ("IMM, q = {0.005, 0.05, 0.5}", lambda z: imm(z, r, [0.005, 0.05, 0.5])),
    ]
    maxima = {name: [] for name, _ in filters}
    for _ in range(20):
        z = sigma * rng.standard_normal(260)
        for name, run in filters:
            # (The first 15 forecasts are the filter settling in.)
            maxima[name].append(np.abs(run(z))[15:].max())
    print("| filter | worst max error [cm] | mean max error [cm] |\n| --- | --- | --- |")
    for name, v in maxima.items():
        print(f"| {name} | {100 * max(v):.2f} | {100 * np.mean(v):.2f} |")


if __name__ == "__main__":
    main()
