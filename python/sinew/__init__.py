"""sinew: real-time trajectory optimization for tendon-driven continuum robots.

Python bindings of the Rust library (the same planner, kinematics and
estimator as the ``sinew`` command line, with the same error messages)::

    import sinew
    robot = sinew.Robot.from_toml("examples/paper.toml")
    planner = sinew.Planner(robot, horizon=20, solver="banded",
                            weights={"accel": 1e-3, "lambda_align": 1e3})
    trajectory, report = planner.plan(q_prev, q_current, targets, dt=0.05)
    print(report.status, report.objective, trajectory[1])   # command node 1

Arrays are numpy float64 arrays; inputs may be numpy arrays or sequences.
Errors are subclasses of :class:`SinewError` (``ConfigError``,
``WindowError``, ``LengthError``, …) whose ``code`` is the C API's
``SINEW_ERROR_*`` code.
"""

from ._sinew import (  # noqa: F401
    ConfigError,
    Estimator,
    FrameError,
    InvalidArgumentError,
    LengthError,
    ModelError,
    NoEstimateError,
    Planner,
    PlanReport,
    Robot,
    SettingsError,
    SinewError,
    Target,
    UnknownSolverError,
    WindowError,
    __version__,
    solvers,
)

__all__ = [
    "Robot",
    "Planner",
    "PlanReport",
    "Estimator",
    "Target",
    "solvers",
    "SinewError",
    "ConfigError",
    "WindowError",
    "LengthError",
    "InvalidArgumentError",
    "SettingsError",
    "UnknownSolverError",
    "ModelError",
    "FrameError",
    "NoEstimateError",
    "__version__",
]
