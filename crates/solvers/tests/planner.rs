//! The sliding-window SQP planner on the paper's robot: KKT conditions of the
//! returned plans, behaviour on reachable and unreachable targets, warm start.

mod common;
use common::*;
use nalgebra::Vector3;
use sinew_core::planner::{HessianMode, PlanStatus, Planner, PlannerSettings, WarmStart};
use sinew_core::qp::{Cone, QpSolver};
use sinew_core::window::Window;
use sinew_core::KinematicModel;
use sinew_models::TendonPccRobot;
use sinew_solvers::ClarabelQp;

pub const Q0: [f64; 6] = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];

fn planner<S: QpSolver>(
    solver: S,
    horizon: usize,
    settings: PlannerSettings,
) -> Planner<TendonPccRobot, S> {
    Planner::paper(paper_robot(), solver, horizon, settings, &weights(6)).unwrap()
}

/// Windows used across tests: (name, window).
pub fn windows() -> Vec<(&'static str, Window)> {
    let r = paper_robot();
    // A target that needs every segment bent to its limit in one plane.
    let curled = r
        .tip_pose(&[1.5, 0.0, 1.5, 0.0, 1.5, 0.0])
        .unwrap()
        .translation
        .vector;
    vec![
        (
            "slow",
            moving_window(&r, &Q0, 20, 0.05, Vector3::new(0.0, 0.05, 0.0)),
        ),
        (
            "far",
            fixed_target_window(&Q0, 20, 0.05, Vector3::new(0.3, 0.3, 0.3)),
        ),
        (
            "curled",
            fixed_target_window(
                &[1.2, 0.0, 1.2, 0.0, 1.2, 0.0],
                20,
                0.05,
                curled + Vector3::new(0.01, 0.0, -0.01),
            ),
        ),
        (
            "unreachable",
            fixed_target_window(&Q0, 20, 0.05, Vector3::new(1.0, 0.0, 0.0)),
        ),
    ]
}

fn settings() -> PlannerSettings {
    PlannerSettings::default()
        .with_max_iter(150)
        .with_warm_start(WarmStart::Cold)
}

/// Finite-difference gradient of the objective of Eq. 16 with respect to the
/// free nodes, computed through the planner's objective evaluation only.
fn fd_gradient<S: QpSolver>(p: &mut Planner<TendonPccRobot, S>, w: &Window) -> Vec<f64> {
    let nodes = p.trajectory().to_vec();
    let n = 6;
    let mut out = Vec::new();
    let mut grad = vec![0.0; nodes.len() - n + 1];
    for k in n..nodes.len() {
        let h = 1e-6;
        let (mut a, mut b) = (nodes.clone(), nodes.clone());
        a[k] += h;
        b[k] -= h;
        let fa = p.evaluate_objective(w, &a, &mut out).unwrap();
        let fb = p.evaluate_objective(w, &b, &mut out).unwrap();
        grad[k - n] = (fa - fb) / (2.0 * h);
    }
    grad
}

#[test]
fn returned_plans_satisfy_kkt() {
    for (name, w) in windows() {
        let mut p = planner(ClarabelQp::new(), 20, settings());
        let rep = p.plan(&w).unwrap().clone();
        assert!(
            matches!(
                rep.status,
                PlanStatus::Converged | PlanStatus::TerminalRelaxed
            ),
            "{name}: {:?}",
            rep.status
        );
        // Independent check: stationarity with a finite-difference gradient of
        // the objective, the QP's constraint Jacobian at the plan and its multipliers.
        let mut g = fd_gradient(&mut p, &w);
        let slack = g.len() - 1;
        g[slack] = p.settings().terminal_penalty;
        let qp = p.qp();
        let z = p.multipliers();
        qp.a.mul_transpose_add(z, &mut g);
        let stat = g.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let scale = p.settings().terminal_penalty;
        assert!(stat <= 2e-5 * scale, "{name}: stationarity {stat:e}");
        // Feasibility: b(plan) ∈ K; complementarity: z·s = 0 per cone; z ∈ K*.
        let mut row = 0;
        for cone in &qp.cones {
            let d = cone.dim();
            let (s, zc) = (&qp.b[row..row + d], &z[row..row + d]);
            assert!(
                cone.violation(s) <= 1e-7,
                "{name}: infeasible row {row}: {s:?}"
            );
            assert!(
                cone.violation(zc) <= 1e-6 * (1.0 + zc.iter().fold(0.0_f64, |m, v| m.max(v.abs()))),
                "{name}: dual not in cone at {row}"
            );
            let dot: f64 = s.iter().zip(zc).map(|(a, b)| a * b).sum();
            assert!(
                dot.abs() <= 1e-4,
                "{name}: complementarity {dot:e} at row {row} ({cone:?})"
            );
            if let Cone::Nonnegative(_) = cone {
                for (a, b) in s.iter().zip(zc) {
                    assert!(
                        (a * b).abs() <= 1e-4,
                        "{name}: complementarity at row {row}"
                    );
                }
            }
            row += d;
        }
        let kkt = rep.kkt.expect("a converged plan's KKT residuals");
        assert!(kkt.stationarity <= p.settings().tol_stationarity * kkt.scale);
    }
}

#[test]
fn curvature_limit_is_active_and_respected() {
    let (_, w) = windows().into_iter().find(|(n, _)| *n == "curled").unwrap();
    let mut p = planner(ClarabelQp::new(), 20, settings());
    let rep = p.plan(&w).unwrap().clone();
    assert!(rep.max_violation.curvature <= 1e-7, "{rep:?}");
    let r = paper_robot();
    let kmax = (1..=20)
        .flat_map(|i| (0..3).map(move |s| (i, s)))
        .map(|(i, s)| r.curvature(p.node(i), s).unwrap())
        .fold(0.0_f64, f64::max);
    assert!(
        (kmax - 7.5).abs() < 1e-6,
        "curvature limit not active: max κ = {kmax}"
    );
}

#[test]
fn slow_reachable_target_is_tracked() {
    let (_, w) = windows().into_iter().next().unwrap();
    let mut p = planner(ClarabelQp::new(), 20, settings());
    let rep = p.plan(&w).unwrap().clone();
    assert_eq!(rep.status, PlanStatus::Converged);
    assert!(rep.terminal_error <= w.terminal_tolerance + 1e-9, "{rep:?}");
    assert!(rep.terminal_slack <= 1e-9);
    // Alignment ≈ 0: the mean tip error over the window is below 1 mm.
    let mean_sq = rep.term("align").unwrap() / (weights(6).lambda_align * 21.0);
    assert!(mean_sq.sqrt() < 1e-3, "rms tip error {}", mean_sq.sqrt());
    let r = paper_robot();
    for i in 0..=20 {
        let e = (r.tip_pose(p.node(i)).unwrap().translation.vector - w.targets[i]).norm();
        assert!(e < 2e-3, "node {i}: tip error {e}");
    }
}

#[test]
fn unreachable_target_relaxes_the_terminal_constraint_within_limits() {
    let (_, w) = windows()
        .into_iter()
        .find(|(n, _)| *n == "unreachable")
        .unwrap();
    let mut p = planner(ClarabelQp::new(), 20, settings());
    let rep = p.plan(&w).unwrap().clone();
    assert_eq!(rep.status, PlanStatus::TerminalRelaxed, "{rep:?}");
    assert!(rep.terminal_slack > 0.4 && rep.terminal_slack.is_finite());
    assert!(p.trajectory().iter().all(|v| v.is_finite()));
    let mv = rep.max_violation;
    assert!(
        mv.curvature <= 1e-7 && mv.travel <= 1e-9 && mv.rate <= 1e-7,
        "{mv:?}"
    );
    // The tip still gets as close as it can: nearly stretched towards the target.
    let tip = paper_robot()
        .tip_pose(p.node(20))
        .unwrap()
        .translation
        .vector;
    assert!(tip.x > 0.5, "tip {tip:?}");
}

#[test]
fn a_target_beyond_the_rate_limits_is_relaxed_too() {
    // Reachable in space, but 0.5 m away within 0.2 s: the rate limits forbid it.
    let w = fixed_target_window(&Q0, 4, 0.05, Vector3::new(-0.3, 0.2, 0.3));
    let mut p = planner(ClarabelQp::new(), 4, settings());
    let rep = p.plan(&w).unwrap().clone();
    assert_eq!(rep.status, PlanStatus::TerminalRelaxed, "{rep:?}");
    assert!(rep.max_violation.rate <= 1e-7);
    // Every rate limit is used at some node: the plan goes flat out.
    let lim = 1.5 * 0.05;
    let max_step = (1..=4)
        .flat_map(|i| (0..6).map(move |c| (i, c)))
        .map(|(i, c)| (p.node(i)[c] - p.node(i - 1)[c]).abs())
        .fold(0.0_f64, f64::max);
    assert!(
        (max_step - lim).abs() < 1e-6,
        "max step {max_step} vs limit {lim}"
    );
}

#[test]
fn warm_start_by_shifting_converges_faster_than_cold() {
    let r = paper_robot();
    let w0 = moving_window(&r, &Q0, 20, 0.05, Vector3::new(0.0, 0.05, 0.02));
    let mut warm = planner(
        ClarabelQp::new(),
        20,
        PlannerSettings::default().with_warm_start(WarmStart::Shift),
    );
    warm.plan(&w0).unwrap();
    // Next window: the robot moved to node 1, targets slide by one node.
    let mut w1 = w0.clone();
    w1.q_prev = w0.q_current.clone();
    w1.q_current = warm.node(1).to_vec();
    w1.targets = (1..=21)
        .map(|i| w0.targets[0] + Vector3::new(0.0, 0.05, 0.02) * (i as f64 * 0.05))
        .collect();
    let warm_it = warm.plan(&w1).unwrap().iterations;
    let mut cold = planner(
        ClarabelQp::new(),
        20,
        PlannerSettings::default().with_warm_start(WarmStart::Cold),
    );
    let cold_rep = cold.plan(&w1).unwrap().clone();
    assert_eq!(cold_rep.status, PlanStatus::Converged);
    assert!(
        warm_it < cold_rep.iterations,
        "warm {warm_it} vs cold {}",
        cold_rep.iterations
    );
    eprintln!(
        "SQP iterations: warm {warm_it}, cold {}",
        cold_rep.iterations
    );
}

#[test]
fn real_time_iteration_mode_caps_iterations() {
    let (_, w) = windows().into_iter().find(|(n, _)| *n == "far").unwrap();
    let mut p = planner(
        ClarabelQp::new(),
        20,
        PlannerSettings::default().with_rti(2),
    );
    let rep = p.plan(&w).unwrap().clone();
    assert_eq!(rep.iterations, 2);
    assert_eq!(rep.status, PlanStatus::IterationLimit);
    assert!(rep.max_violation.rate <= 1e-7 && rep.max_violation.curvature <= 1e-6);
}

/// A real-time iteration's report describes the plan it returns: its
/// objective and limits are those of the returned trajectory (the last
/// QP's step, whose tips the line search evaluated), and its KKT residuals,
/// not evaluated there (the step ends without linearizing again), are
/// reported missing, never as zeros or as the previous iterate's.
#[test]
fn real_time_iteration_reports_its_own_plan_and_no_kkt_it_did_not_evaluate() {
    let dt = 1.0 / 30.0;
    let centre = Vector3::new(0.25, 0.0, 0.40);
    let mut p = planner(
        sinew_solvers::StageIpm::new(),
        20,
        PlannerSettings::default().with_rti(1),
    );
    let mut check = planner(sinew_solvers::StageIpm::new(), 20, settings());
    let mut w = fixed_target_window(&Q0, 20, dt, centre);
    let mut terms = Vec::new();
    let mut capped = 0;
    for k in 0..40 {
        for (i, t) in w.targets.iter_mut().enumerate() {
            let a = (k + i) as f64 * dt;
            *t = centre + Vector3::new(0.0, 0.08 * a.cos(), 0.08 * a.sin());
        }
        let rep = p.plan(&w).unwrap().clone();
        match rep.status {
            PlanStatus::IterationLimit => {
                assert_eq!(rep.iterations, 1, "step {k}");
                assert!(rep.kkt.is_none(), "step {k}: {:?}", rep.kkt);
                capped += 1;
            }
            // Converged at the start (the shifted plan passed the test):
            // its residuals were evaluated and hold.
            PlanStatus::Converged => {
                assert_eq!(rep.iterations, 0, "step {k}");
                let kkt = rep.kkt.expect("evaluated");
                assert!(kkt.stationarity <= 1e-8 * kkt.scale, "step {k}: {kkt:?}");
            }
            other => panic!("step {k}: {other:?}"),
        }
        let j = check
            .evaluate_objective(&w, p.trajectory(), &mut terms)
            .unwrap();
        assert!(
            (j - rep.objective).abs() <= 1e-12 * j.abs(),
            "step {k}: reported {} against {j} for the returned plan",
            rep.objective
        );
        let mv = rep.max_violation;
        assert!(
            mv.curvature <= 1e-6 && mv.rate <= 1e-6 && mv.travel <= 1e-9,
            "step {k}: {mv:?}"
        );
        w.q_prev.copy_from_slice(&w.q_current);
        w.q_current.copy_from_slice(p.node(1));
    }
    assert!(capped >= 20, "{capped} of 40 steps took their one QP");
}

/// A real-time iteration whose warm start breaks a limit repairs it in its
/// one QP. Here a fast target keeps the plan at its rate limits, then the
/// control rate doubles with the target's per-node steps unchanged (it now
/// moves twice as fast): the shifted plan's node steps are twice what the
/// limits allow at the new `dt`, and meeting them costs alignment. Until
/// the merit priced the start's violation on a step's first iteration (it
/// was priced at ν = 0 there), the line search rejected such steps and the
/// plan came back with its warm start's violation.
#[test]
fn a_real_time_iteration_repairs_a_warm_start_that_breaks_a_limit() {
    let centre = Vector3::new(0.25, 0.0, 0.40);
    let mut p = planner(
        sinew_solvers::StageIpm::new(),
        20,
        PlannerSettings::default().with_rti(1),
    );
    let mut w = fixed_target_window(&Q0, 20, 1.0 / 30.0, centre);
    for k in 0..40 {
        if k == 20 {
            w.dt = 1.0 / 60.0;
        }
        // 1/6 rad of the circle per node: 0.4 m/s at 30 Hz, 0.8 at 60.
        for (i, t) in w.targets.iter_mut().enumerate() {
            let a = (k + i) as f64 / 6.0;
            *t = centre + Vector3::new(0.0, 0.08 * a.cos(), 0.08 * a.sin());
        }
        let rep = p.plan(&w).unwrap().clone();
        let mv = rep.max_violation;
        // (Within the real-time QP tolerance, 1e-6: 3e-5 rad/s at 60 Hz is
        // 6e-7 rad per node. The old merit left 1.9 rad/s at step 20.)
        assert!(mv.rate <= 1e-4 && mv.curvature <= 1e-6, "step {k}: {mv:?}");
        w.q_prev.copy_from_slice(&w.q_current);
        w.q_current.copy_from_slice(p.node(1));
    }
}

/// A QP stopped at the backend's iteration cap is taken as an (inexact)
/// step, and the report says so: `inexact_qps` counts it; a step whose QPs
/// were all solved counts none.
#[test]
fn qps_stopped_at_their_cap_are_counted_in_the_report() {
    let (_, w) = windows().into_iter().find(|(n, _)| *n == "far").unwrap();
    let mut capped = settings();
    capped.qp.max_iter = Some(2);
    capped.max_iter = 3;
    for (s, want_inexact) in [(capped, true), (settings(), false)] {
        let mut p = planner(
            sinew_solvers::StageIpm::new(),
            20,
            s.with_warm_start(WarmStart::Cold),
        );
        let rep = p.plan(&w).unwrap().clone();
        assert!(rep.iterations >= 1, "{:?}", rep.status);
        if want_inexact {
            assert!(
                rep.inexact_qps >= 1 && rep.inexact_qps as usize <= rep.iterations,
                "{} inexact of {} QPs ({:?})",
                rep.inexact_qps,
                rep.iterations,
                rep.status
            );
        } else {
            assert_eq!(rep.inexact_qps, 0, "{:?}", rep.status);
        }
    }
}

#[test]
fn time_budget_is_respected_with_a_status() {
    let (_, w) = windows()
        .into_iter()
        .find(|(n, _)| *n == "unreachable")
        .unwrap();
    let mut p = planner(
        ClarabelQp::new(),
        20,
        settings().with_time_budget(std::time::Duration::from_micros(1)),
    );
    let rep = p.plan(&w).unwrap().clone();
    assert_eq!(rep.status, PlanStatus::TimeLimit);
    assert!(rep.iterations <= 1);
    assert!(p.trajectory().iter().all(|v| v.is_finite()));
}

#[test]
fn invalid_windows_are_errors_not_panics() {
    let (_, good) = windows().into_iter().next().unwrap();
    let mut p = planner(ClarabelQp::new(), 20, settings());
    let mut bad = good.clone();
    bad.targets.pop();
    assert_eq!(p.plan(&bad).unwrap_err().field, "targets");
    let mut bad = good.clone();
    bad.dt = 0.0;
    assert_eq!(p.plan(&bad).unwrap_err().field, "dt");
    let mut bad = good.clone();
    bad.q_current[2] = f64::NAN;
    assert_eq!(p.plan(&bad).unwrap_err().field, "q_current[2]");
    // The planner still works afterwards.
    assert_eq!(p.plan(&good).unwrap().status, PlanStatus::Converged);
}

fn agree_with_clarabel<S: QpSolver>(make: impl Fn() -> S) {
    for (name, w) in windows() {
        let mut a = planner(ClarabelQp::new(), 20, settings().with_max_iter(300));
        let mut b = planner(make(), 20, settings().with_max_iter(300));
        let ra = a.plan(&w).unwrap().clone();
        let rb = b.plan(&w).unwrap().clone();
        let rel = (ra.objective - rb.objective).abs() / ra.objective.abs().max(1e-12);
        eprintln!(
            "{name}: clarabel {:.9e} ({:?}, {} it), {} {:.9e} ({:?}, {} it), rel {rel:.2e}",
            ra.objective,
            ra.status,
            ra.iterations,
            b.solver_name(),
            rb.objective,
            rb.status,
            rb.iterations
        );
        assert!(rel <= 1e-4, "{name}: objectives differ by {rel:e}");
        assert!(
            rb.max_violation.curvature <= 1e-6
                && rb.max_violation.rate <= 1e-6
                && rb.max_violation.travel <= 1e-6,
            "{name}: {:?}",
            rb.max_violation
        );
        assert!(
            (ra.terminal_slack - rb.terminal_slack).abs() <= 1e-4,
            "{name}: slack"
        );
    }
}

/// The exact-Hessian SQP solves the QPs of its global (Gauss-Newton) phase to
/// `global_qp_tolerance` (1e-6) with a backend that can change its tolerance
/// (stage): cold windows then take fewer QP iterations over the set (within
/// 10 % per window) for the same SQP iterations and the same optimum.
#[test]
fn the_global_phase_qps_are_solved_looser_for_the_same_optimum() {
    for (name, w) in windows() {
        let mut a = planner(sinew_solvers::StageIpm::new(), 20, settings());
        let mut b = planner(
            sinew_solvers::StageIpm::new(),
            20,
            settings().with_global_qp_tolerance(None),
        );
        let ra = a.plan(&w).unwrap().clone();
        let rb = b.plan(&w).unwrap().clone();
        assert_eq!(ra.status, rb.status, "{name}");
        let rel = (ra.objective - rb.objective).abs() / ra.objective.abs().max(1e-12);
        assert!(rel <= 1e-9, "{name}: objectives differ by {rel:e}");
        assert_eq!(ra.iterations, rb.iterations, "{name}: SQP iterations");
        // Per window, within 10 %: the active-set step's rounds depend on
        // the QPs' path (since its single-row rounds, 2026-12-21, the
        // curled window takes 40 QP iterations either way, 30 and 54
        // before; with a patience of 2 rounds, 36 and 34).
        assert!(
            10 * ra.qp_iterations <= 11 * rb.qp_iterations,
            "{name}: {} QP iterations with the global tolerance, {} without",
            ra.qp_iterations,
            rb.qp_iterations
        );
    }
    // Over the set, strictly fewer.
    let total = |s: PlannerSettings| -> u32 {
        windows()
            .iter()
            .map(|(_, w)| {
                planner(sinew_solvers::StageIpm::new(), 20, s.clone())
                    .plan(w)
                    .unwrap()
                    .qp_iterations
            })
            .sum()
    };
    let (with, without) = (
        total(settings()),
        total(settings().with_global_qp_tolerance(None)),
    );
    assert!(with < without, "{with} vs {without} QP iterations");
}

/// A QP solved only to its tolerance leaves a floor under the stationarity
/// its multipliers show; where that floor is above the SQP's tolerance, the
/// later QPs of the step are solved more tightly, so the step converges
/// instead of repeating full steps at the floor until its cap (seen with
/// the default 1e-10 in a closed loop, fast.toml seed 2; here a looser QP
/// tolerance, 1e-5, puts the floors above 1e-8: without the tightening the
/// unreachable window ends at its cap of 150).
#[test]
fn a_qp_floor_above_the_sqp_tolerance_does_not_stall_it() {
    for (name, w) in windows() {
        let mut s = settings().with_global_qp_tolerance(None);
        s.qp.tolerance = Some(1e-5);
        let mut p = planner(sinew_solvers::StageIpm::new(), 20, s);
        let r = p.plan(&w).unwrap().clone();
        assert!(
            matches!(
                r.status,
                PlanStatus::Converged | PlanStatus::TerminalRelaxed
            ),
            "{name}: {:?} after {} iterations, stationarity {:?}",
            r.status,
            r.iterations,
            r.stationarity_history
        );
        assert!(r.iterations <= 40, "{name}: {} iterations", r.iterations);
    }
}

/// In Gauss-Newton mode a conic backend keeps the curvature limits as exact
/// second-order cones (with the exact Hessian every backend linearizes them):
/// Clarabel's plans then agree with the stage backend's (linearized) ones.
#[test]
fn gauss_newton_clarabel_keeps_exact_cones_and_agrees_with_stage() {
    let gn = || {
        settings()
            .with_hessian(HessianMode::GaussNewton)
            .with_max_iter(300)
    };
    for (name, w) in windows() {
        let mut a = planner(ClarabelQp::new(), 20, gn());
        let mut b = planner(sinew_solvers::StageIpm::new(), 20, gn());
        let ra = a.plan(&w).unwrap().clone();
        let rb = b.plan(&w).unwrap().clone();
        assert!(
            a.qp()
                .cones
                .iter()
                .any(|c| matches!(c, Cone::SecondOrder(_))),
            "{name}: no second-order cone in clarabel's QP"
        );
        assert!(
            !b.qp()
                .cones
                .iter()
                .any(|c| matches!(c, Cone::SecondOrder(_))),
            "{name}: a cone in stage's QP"
        );
        // The unreachable window does not converge in Gauss-Newton mode
        // (linear convergence with large residuals: the stage backend
        // stops at the 300-iteration cap), and clarabel's interior point
        // stalls on one of its QPs near iteration 70 (`NumericalError`,
        // reported as a QP failure). Two unconverged iterates are not
        // compared: until 2026-12-21 this test compared them, and passed
        // only while they happened to agree to 1e-4 (a last-ulp change in
        // the curvature norm moved clarabel's failure, and the objectives
        // then differed by 3.4e-4).
        if name == "unreachable" {
            assert!(
                rb.max_violation.curvature <= 1e-6 && rb.max_violation.rate <= 1e-6,
                "{name}: stage {:?}, {:?}",
                rb.status,
                rb.max_violation
            );
            continue;
        }
        assert!(
            matches!(ra.status, PlanStatus::Converged)
                && matches!(rb.status, PlanStatus::Converged),
            "{name}: clarabel {:?}, stage {:?}",
            ra.status,
            rb.status
        );
        let rel = (ra.objective - rb.objective).abs() / ra.objective.abs().max(1e-12);
        assert!(
            rel <= 1e-4 && ra.max_violation.curvature <= 1e-6,
            "{name}: clarabel {:.9e} ({:?}), stage {:.9e} ({:?}), rel {rel:.2e}, {:?}",
            ra.objective,
            ra.status,
            rb.objective,
            rb.status,
            ra.max_violation
        );
    }
    // With the exact Hessian (the default) clarabel's QP has no cone.
    let a = planner(ClarabelQp::new(), 20, settings());
    assert!(!a
        .qp()
        .cones
        .iter()
        .any(|c| matches!(c, Cone::SecondOrder(_))));
}

#[cfg(feature = "osqp")]
#[test]
fn clarabel_and_osqp_agree_on_the_objective() {
    agree_with_clarabel(sinew_solvers::OsqpQp::new);
}

#[test]
fn clarabel_and_banded_agree_on_the_objective() {
    agree_with_clarabel(sinew_solvers::BandedIpm::new);
}

#[test]
fn banded_plans_satisfy_kkt_and_limits() {
    for (name, w) in windows() {
        let mut p = planner(sinew_solvers::BandedIpm::new(), 20, settings());
        let rep = p.plan(&w).unwrap().clone();
        assert!(
            matches!(
                rep.status,
                PlanStatus::Converged | PlanStatus::TerminalRelaxed
            ),
            "{name}: {:?}",
            rep.status
        );
        assert!(
            rep.kkt
                .is_some_and(|k| k.stationarity <= p.settings().tol_stationarity * k.scale),
            "{name}: {:?}",
            rep.kkt
        );
        // Rows are met to 1e-7 rad; in curvature units (÷ L = 0.2 m) that is 5e-7 1/m.
        assert!(
            rep.max_violation.curvature <= 5e-7
                && rep.max_violation.rate <= 1e-6
                && rep.max_violation.travel <= 1e-9,
            "{name}: {:?}",
            rep.max_violation
        );
    }
}

/// Newton-type convergence: on a reachable window the relative stationarity
/// falls quadratically over the last SQP iterations (each residual at most
/// a constant times the square of the one before), while Gauss-Newton
/// needs more iterations on the same window.
#[test]
fn convergence_is_quadratic_with_the_exact_hessian() {
    use sinew_core::planner::HessianMode;
    let (_, w) = windows().into_iter().find(|(n, _)| *n == "slow").unwrap();
    let mut exact = planner(
        sinew_solvers::StageIpm::new(),
        20,
        settings().with_tolerances(1e-11, 1e-9, 1e-8),
    );
    let r = exact.plan(&w).unwrap().clone();
    let h = &r.stationarity_history;
    eprintln!(
        "exact: {:?} in {} iterations: {h:?}",
        r.status, r.iterations
    );
    assert_eq!(r.status, PlanStatus::Converged);
    // Every step taken from the local phase (r ≤ 1e-4) is quadratic:
    // r_{k+1} ≤ C·r_k² + floor (C = 1e5, rounding floor 1e-11). A linear
    // rate ρ would give r_{k+1} ≈ ρ·r_k, far above that near the end.
    let local: Vec<(f64, f64)> = h
        .windows(2)
        .filter(|w| w[0] <= 1e-4)
        .map(|w| (w[0], w[1]))
        .collect();
    assert!(local.len() >= 2, "too few local steps: {h:?}");
    for (a, b) in &local {
        assert!(
            *b <= 1e5 * a * a + 1e-11,
            "not quadratic: {a:e} → {b:e} in {h:?}"
        );
    }
    let mut gn = planner(
        sinew_solvers::StageIpm::new(),
        20,
        settings()
            .with_tolerances(1e-11, 1e-9, 1e-8)
            .with_hessian(HessianMode::GaussNewton),
    );
    let rg = gn.plan(&w).unwrap().clone();
    eprintln!(
        "gauss-newton: {:?} in {} iterations: {:?}",
        rg.status, rg.iterations, rg.stationarity_history
    );
    assert!(
        rg.iterations > r.iterations,
        "GN {} vs exact {}",
        rg.iterations,
        r.iterations
    );
}

/// The default-backend planner of the closed-loop window dumps below: the
/// weights of `examples/paper.toml` and `examples/fast.toml` (accel 1e-7;
/// their visibility term is for tip cameras only), T_w = 20, default
/// settings (warm-started).
fn closed_loop_planner() -> Planner<TendonPccRobot, sinew_solvers::StageIpm> {
    let weights = sinew_core::window::Weights::uniform(6, 1e-7, 1.0, 1.0, 1e3, 1e-1);
    Planner::paper(
        paper_robot(),
        sinew_solvers::StageIpm::new(),
        20,
        PlannerSettings::default(),
        &weights,
    )
    .unwrap()
}

/// Closed-loop windows of `examples/fast.toml`'s circle-yz-fast (0.3 m/s,
/// seed 1, accel_noise 0.3: steps 0–40, dumped from `sinew simulate`): the
/// target 2/3 s ahead is often beyond the bending-rate limits, so the
/// terminal ball is relaxed. Replayed through one warm-started planner,
/// every step converges or ends `terminal-relaxed` within the tolerances.
/// Before, 8 of the 41 ended at the 30-iteration cap: the line search
/// halved each step until the price the QP paid for meeting rows violated
/// below φ's dead zone fell under φ's rounding noise (1/128 of a step per
/// iteration), and the relaxed terminal curvature was clipped (linear
/// convergence).
#[test]
fn relaxed_closed_loop_windows_converge_within_the_cap() {
    let text = include_str!("data/fast_circle_windows.jsonl");
    let mut p = closed_loop_planner();
    let (mut total, mut relaxed) = (0, 0);
    for (k, line) in text.lines().enumerate() {
        let w = window_lines::parse_window_line(line);
        let r = p.plan(&w).unwrap();
        assert!(
            matches!(
                r.status,
                PlanStatus::Converged | PlanStatus::TerminalRelaxed
            ),
            "window {k}: {:?} after {} iterations, stationarity {:?}",
            r.status,
            r.iterations,
            r.stationarity_history
        );
        total += r.iterations;
        relaxed += (r.status == PlanStatus::TerminalRelaxed) as usize;
    }
    assert!(
        relaxed >= 3,
        "the windows exercise the relaxed case ({relaxed})"
    );
    // 265 SQP iterations here (439 before, 240 of them in the 8 capped steps).
    assert!(total <= 330, "{total} SQP iterations for 41 windows");
}

/// Closed-loop windows of `examples/fast.toml`'s figure8-depth-0.4 (a palm
/// at 0.4 m/s along a world camera's axis, seed 1, steps 0–109, dumped from
/// `sinew simulate`): the depth noise moves the forecast by centimetres
/// from frame to frame, and the target 2/3 s ahead is often beyond the
/// bending-rate limits, so the terminal ball is relaxed in many steps, with
/// the terminal multiplier at ρ = 1e4 weighing the tip's curvature.
/// Replayed through one warm-started planner, no relaxed step reaches the
/// 30-iteration cap. With the active rows' augmentation capped at the mean
/// diagonal (before 2026-12-21), the exact Hessian of such windows did not
/// factor, its node blocks were clipped, and Newton's method converged
/// linearly (a 0.37 ratio per iteration): steps 40 and 93 ended at the cap
/// with the ball relaxed. Two steps whose ball is not relaxed, 36 and 48,
/// still reach the cap: the line search of their global phase halves the
/// step every other iteration (the forecast jumps there), a known limit.
#[test]
fn fast_depth_windows_converge_within_the_cap() {
    let text = include_str!("data/fast_figure8_depth_windows.jsonl");
    let mut p = closed_loop_planner();
    let (mut total, mut relaxed, mut capped, mut capped_relaxed) = (0, 0, 0, Vec::new());
    for (k, line) in text.lines().enumerate() {
        let w = window_lines::parse_window_line(line);
        let r = p.plan(&w).unwrap();
        match r.status {
            PlanStatus::Converged => {}
            PlanStatus::TerminalRelaxed => relaxed += 1,
            PlanStatus::IterationLimit => {
                capped += 1;
                // Relaxed as the closed loop counts it: a slack, or a tip
                // beyond ε + σ.
                if r.terminal_slack > 1e-9 || r.max_violation.terminal > 1e-9 {
                    capped_relaxed.push((k, r.terminal_slack));
                }
            }
            s => panic!("window {k}: {s:?}"),
        }
        total += r.iterations;
    }
    eprintln!("fast depth windows: {total} SQP iterations, {relaxed} relaxed, {capped} capped");
    assert!(
        relaxed >= 10,
        "the windows exercise the relaxed case ({relaxed})"
    );
    assert!(
        capped_relaxed.is_empty(),
        "relaxed steps at the cap: {capped_relaxed:?}"
    );
    assert!(capped <= 2, "{capped} steps at the cap");
    // 858 SQP iterations here (885 with the old cap).
    assert!(total <= 880, "{total} SQP iterations for 110 windows");
}

/// Closed-loop windows of `examples/paper.toml`'s circle-yz (seed 1, steps
/// 60–119, dumped from `sinew simulate`): the filter's forecast moves along
/// the whole window from one frame to the next (2–17 mm per node, mostly
/// the depth noise of the hand width). The warm start moves every node's
/// tip with its target's change; moving only the last node, these 60 steps
/// took 383 SQP iterations (most shifted plans began with an indefinite
/// Hessian and fell back to Gauss-Newton iterations), now 302.
#[test]
fn warm_steps_follow_a_moving_forecast() {
    let text = include_str!("data/paper_circle_yz_windows.jsonl");
    let mut p = closed_loop_planner();
    let mut total = 0;
    for (k, line) in text.lines().enumerate() {
        let w = window_lines::parse_window_line(line);
        let r = p.plan(&w).unwrap();
        assert_eq!(
            r.status,
            PlanStatus::Converged,
            "window {k}: {:?} after {} iterations",
            r.status,
            r.iterations
        );
        total += r.iterations;
    }
    assert!(total <= 340, "{total} SQP iterations for 60 windows");
}

/// Targets far outside the workspace (1–10 m away, six directions), planned
/// cold with the default backend and settings: every window ends in
/// `terminal-relaxed` within the default iteration cap, every limit met.
/// (Before the node blocks were convexified by eigenvalue clipping where the
/// inertia correction needed a large shift, 7 of these 24 ended at the
/// iteration limit and 1 in a QP failure.)
#[test]
fn far_unreachable_targets_end_relaxed_within_the_cap() {
    let dirs = [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(-1.0, 0.0, 0.0),
        Vector3::new(0.6, 0.6, 0.5),
        Vector3::new(0.0, -0.7, -0.7),
    ];
    let mut failures = Vec::new();
    for d in [10.0, 3.0, 1.5, 1.0] {
        for u in dirs {
            let w = fixed_target_window(&Q0, 20, 0.05, u.normalize() * d);
            let settings = PlannerSettings::default().with_warm_start(WarmStart::Cold);
            let mut p = planner(sinew_solvers::StageIpm::new(), 20, settings);
            let rep = p.plan(&w).unwrap().clone();
            let mv = rep.max_violation;
            let ok = rep.status == PlanStatus::TerminalRelaxed
                && mv.curvature <= 1e-7
                && mv.travel <= 1e-9
                && mv.rate <= 1e-7
                && rep.terminal_slack > 0.0;
            if !ok {
                failures.push(format!(
                    "{d} m along {u:?}: {:?} after {} iterations, {mv:?}",
                    rep.status, rep.iterations
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A receding-horizon loop (warm starts, default settings and backend)
/// following a target circle out of reach, 1.5 m and 10 m from the base:
/// every step ends `terminal-relaxed` within the cap, every limit met (the
/// loop of the `warm-unreachable-*` benchmarks).
#[test]
fn receding_horizon_on_an_unreachable_circle_stays_relaxed() {
    for centre in [Vector3::new(0.0, 1.06, 1.06), Vector3::new(10.0, 0.0, 0.4)] {
        let dt = 1.0 / 30.0;
        let mut p = planner(
            sinew_solvers::StageIpm::new(),
            20,
            PlannerSettings::default(),
        );
        let mut w = fixed_target_window(&Q0, 20, dt, centre);
        for k in 0..60 {
            for (i, t) in w.targets.iter_mut().enumerate() {
                let a = (k + i) as f64 * dt;
                *t = centre + Vector3::new(0.0, 0.08 * a.cos(), 0.08 * a.sin());
            }
            let rep = p.plan(&w).unwrap().clone();
            let mv = rep.max_violation;
            assert!(
                rep.status == PlanStatus::TerminalRelaxed
                    && mv.curvature <= 1e-7
                    && mv.travel <= 1e-9
                    && mv.rate <= 1e-7,
                "centre {centre:?}, step {k}: {:?} after {} iterations, {mv:?}",
                rep.status,
                rep.iterations
            );
            w.q_prev.copy_from_slice(&w.q_current);
            w.q_current.copy_from_slice(p.node(1));
        }
    }
}

/// The bench's receding-horizon loop (T_w = 20, dt = 1/30 s, a 0.08 m circle
/// at 0.08 m/s around (0.25, 0, 0.40) m, default settings and backend): after
/// the first 30 steps every step converges to the KKT tolerances (1e-8),
/// in at most 2 SQP iterations on average (1.5 measured; 2.7 before the
/// warm start added the predicted correction). Then, from the same state,
/// the forecast is jittered by 0.1 mm each step: the prediction is not
/// used, and the plans still converge.
#[test]
fn warm_steps_on_a_known_circle_average_at_most_two_sqp_iterations() {
    let dt = 1.0 / 30.0;
    let centre = Vector3::new(0.25, 0.0, 0.40);
    let mut p = planner(
        sinew_solvers::StageIpm::new(),
        20,
        PlannerSettings::default(),
    );
    let mut w = fixed_target_window(&Q0, 20, dt, centre);
    let (mut total, mut counted) = (0, 0);
    for k in 0..150 {
        for (i, t) in w.targets.iter_mut().enumerate() {
            let a = (k + i) as f64 * dt;
            *t = centre + Vector3::new(0.0, 0.08 * a.cos(), 0.08 * a.sin());
        }
        if k >= 120 {
            // A forecast that moved: ±0.1 mm, alternating.
            let jitter = if k % 2 == 0 { 1e-4 } else { -1e-4 };
            for t in w.targets.iter_mut() {
                t.x += jitter;
            }
        }
        let rep = p.plan(&w).unwrap().clone();
        if k >= 30 {
            assert_eq!(
                rep.status,
                PlanStatus::Converged,
                "step {k}: {:?}",
                rep.stationarity_history
            );
            assert!(rep.kkt.is_some_and(|k| k.stationarity <= 1e-8 * k.scale));
        }
        if (30..120).contains(&k) {
            total += rep.iterations;
            counted += 1;
        }
        w.q_prev.copy_from_slice(&w.q_current);
        w.q_current.copy_from_slice(p.node(1));
    }
    let mean = total as f64 / counted as f64;
    assert!(mean <= 2.0, "{mean} SQP iterations per warm step");
}
