//! The visibility cost on the paper's robot: its gradient against central
//! differences of its value, its Gauss-Newton Hessian positive
//! semidefinite, and its value zero exactly when the camera faces the point.

use nalgebra::{Isometry3, Vector3};
use proptest::prelude::*;
use sinew_core::terms::{CostTerm, LookOffset, NodeBlocks, Visibility};
use sinew_core::window::{Eval, Layout, Window};
use sinew_core::{Jacobian6, KinematicModel};
use sinew_models::{evenly_spaced, Convention, RobotSpec, SegmentSpec, TendonPccRobot};
use std::f64::consts::FRAC_PI_4;

fn paper() -> TendonPccRobot {
    let seg = SegmentSpec {
        length: 0.2,
        tendons: evenly_spaced(4, 0.012, FRAC_PI_4),
        kappa_max: 7.5,
        tendon_travel: 0.04,
        max_bending_rate: 1.5,
    };
    TendonPccRobot::new(RobotSpec {
        segments: vec![seg.clone(), seg.clone(), seg],
        base: Isometry3::identity(),
        convention: Convention::TorsionFree,
    })
    .unwrap()
}

struct Setup {
    robot: TendonPccRobot,
    layout: Layout,
    window: Window,
}

impl Setup {
    fn new(horizon: usize, target: Vector3<f64>) -> Self {
        let robot = paper();
        let n = robot.dof();
        Setup {
            layout: Layout { n, horizon },
            window: Window {
                dt: 1.0 / 30.0,
                q_prev: vec![0.0; n],
                q_current: vec![0.0; n],
                targets: (0..=horizon)
                    .map(|i| target + Vector3::new(0.0, 0.01 * i as f64, 0.0))
                    .collect(),
                terminal_tolerance: 0.03,
            },
            robot,
        }
    }

    /// The exact node blocks of `term` at `traj` (`None`: not given).
    fn node_blocks(&self, term: &mut Visibility, traj: &[f64]) -> Option<NodeBlocks> {
        let l = self.layout;
        self.with_eval(traj, |e| {
            let mut blocks = NodeBlocks::new(l.n, l.horizon);
            CostTerm::<TendonPccRobot>::node_hessian(term, e, &mut blocks).then_some(blocks)
        })
    }

    /// Run `f` on the evaluation context at `traj` (tips and Jacobians of
    /// every node).
    fn with_eval<R>(&self, traj: &[f64], f: impl FnOnce(&Eval<TendonPccRobot>) -> R) -> R {
        let l = self.layout;
        let mut tips = Vec::new();
        let mut poses = Vec::new();
        let mut jacs = Vec::new();
        for i in 0..=l.horizon {
            let s = l.store(i as isize);
            let mut j = Jacobian6::zeros(l.n);
            let p = self
                .robot
                .tip_pose_jacobian(&traj[s..s + l.n], &mut j)
                .unwrap();
            tips.push(p.translation.vector);
            poses.push(p);
            jacs.push(j);
        }
        f(&Eval {
            model: &self.robot,
            layout: l,
            window: &self.window,
            traj,
            slack: 0.0,
            tips: &tips,
            tip_poses: &poses,
            jacs: &jacs,
            tip_hessians: &[],
        })
    }

    /// Value, gradient and Gauss-Newton Hessian entries of `term` at `traj`.
    fn eval(&self, term: &mut Visibility, traj: &[f64]) -> (f64, Vec<f64>, Vec<f64>) {
        let l = self.layout;
        self.with_eval(traj, |e| {
            let mut pattern = Vec::new();
            CostTerm::<TendonPccRobot>::hessian_pattern(term, &l, &mut pattern);
            let mut grad = vec![0.0; l.nvar()];
            let mut hess = vec![f64::NAN; pattern.len()];
            let v = term.value(e);
            term.linearize(e, &mut grad, &mut hess);
            assert!(
                hess.iter().all(|h| h.is_finite()),
                "unwritten Hessian entry"
            );
            (v, grad, hess)
        })
    }
}

fn camera() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, 0.01)
}

/// Nodes −1 … T at `q + i·step` (node i), in the planner's storage order.
fn ramp(l: Layout, q: &[f64], step: &[f64]) -> Vec<f64> {
    let mut traj = vec![0.0; l.traj_len()];
    for i in -1..=l.horizon as isize {
        let st = l.store(i);
        for c in 0..l.n {
            traj[st + c] = q[c] + i as f64 * step[c];
        }
    }
    traj
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// The exact node blocks (`node_hessian`, analytic) against central
    /// differences of the gradient `linearize` returns (h = 1e-5, truncation
    /// about 1e-10): relative 1e-8; the blocks are symmetric.
    #[test]
    fn the_exact_node_blocks_match_differences_of_the_gradient(
        q in proptest::collection::vec(-2.0f64..2.0, 6),
        tx in -0.3f64..0.3, ty in -0.3f64..0.3,
    ) {
        let s = Setup::new(2, Vector3::new(tx, ty, 0.9));
        let off = LookOffset::default();
        off.set(Vector3::new(0.02, -0.01, 0.05));
        let mut term = Visibility::new(2.0, camera(), off).unwrap();
        let l = s.layout;
        let traj = ramp(l, &q, &[0.05; 6]);
        let blocks = s.node_blocks(&mut term, &traj).expect("blocks");
        let h = 1e-5;
        let n = l.n;
        for j in 1..=l.horizon as isize {
            let b = blocks.block(j as usize);
            let scale = b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            for c in 0..n {
                let st = l.store(j) + c;
                let (mut xp, mut xm) = (traj.clone(), traj.clone());
                xp[st] += h;
                xm[st] -= h;
                let (gp, gm) = (s.eval(&mut term, &xp).1, s.eval(&mut term, &xm).1);
                for r in 0..n {
                    let v = l.var(j, r).unwrap();
                    let fd = (gp[v] - gm[v]) / (2.0 * h);
                    let got = b[r * n + c];
                    prop_assert!((got - fd).abs() < 1e-8 * scale, "node {j} ({r},{c}): {got} vs fd {fd}");
                    prop_assert!((got - b[c * n + r]).abs() <= 1e-12 * scale);
                }
            }
        }
    }

    /// ∂J/∂q against central differences (h = 1e-6): relative 1e-6.
    #[test]
    fn the_gradient_matches_finite_differences(
        q in proptest::collection::vec(-4.0f64..4.0, 6),
        dq in proptest::collection::vec(-0.5f64..0.5, 6),
        tx in -0.3f64..0.3, ty in -0.3f64..0.3,
    ) {
        let s = Setup::new(3, Vector3::new(tx, ty, 0.9));
        let off = LookOffset::default();
        off.set(Vector3::new(0.02, -0.01, 0.05));
        let mut term = Visibility::new(2.0, camera(), off).unwrap();
        let l = s.layout;
        let step: Vec<f64> = dq.iter().map(|d| 0.1 * d).collect();
        let traj = ramp(l, &q, &step);
        let (_, grad, hess) = s.eval(&mut term, &traj);
        let h = 1e-6;
        for j in 1..=l.horizon as isize {
            for c in 0..l.n {
                let st = l.store(j) + c;
                let (mut xp, mut xm) = (traj.clone(), traj.clone());
                xp[st] += h;
                xm[st] -= h;
                let fd = (s.eval(&mut term, &xp).0 - s.eval(&mut term, &xm).0) / (2.0 * h);
                let g = grad[l.var(j, c).unwrap()];
                prop_assert!((fd - g).abs() < 1e-6 * (1.0 + fd.abs()), "node {j} coord {c}: {g} vs fd {fd}");
            }
        }
        // Each node block is a Gram matrix: its diagonal is ≥ 0.
        let mut k = 0;
        for _ in 1..=l.horizon {
            for b in 0..l.n {
                for a in 0..=b {
                    if a == b {
                        prop_assert!(hess[k] >= 0.0);
                    }
                    k += 1;
                }
            }
        }
    }
}

#[test]
fn the_cost_is_zero_when_the_camera_faces_the_point_and_grows_with_the_angle() {
    // Straight robot: the tip (and camera) at (0, 0, 0.61) looking along +z.
    let s = Setup::new(1, Vector3::new(0.0, 0.0, 0.9));
    let l = s.layout;
    let traj = vec![0.0; l.traj_len()];
    let mut term = Visibility::new(1.0, camera(), LookOffset::default()).unwrap();
    let (v, _, _) = s.eval(&mut term, &traj);
    // Node 1's point is 1 cm off the axis at 0.29 m: 2(1 − cos α).
    let alpha = (0.01f64 / 0.29).atan();
    assert!((v - 2.0 * (1.0 - alpha.cos())).abs() < 1e-12, "{v}");
    let off = LookOffset::default();
    off.set(Vector3::new(0.0, -0.01, 0.0));
    let mut term = Visibility::new(1.0, camera(), off).unwrap();
    assert!(s.eval(&mut term, &traj).0 < 1e-20, "facing the point");
    // Behind the camera is the worst: 2(1 − cos π) = 4.
    let s = Setup::new(1, Vector3::new(0.0, 0.0, 0.2));
    assert!((s.eval(&mut term, &traj).0 - 4.0).abs() < 1e-9);
    assert!(Visibility::new(0.0, camera(), LookOffset::default()).is_none());
    assert!(Visibility::new(f64::NAN, camera(), LookOffset::default()).is_none());
}

/// Paused (no hand followed, the targets the tip itself) the term costs
/// nothing and adds nothing to the gradient, the Gauss-Newton Hessian or the
/// exact node blocks; set again, it is back.
#[test]
fn a_paused_term_adds_nothing() {
    let s = Setup::new(3, Vector3::new(0.05, 0.02, 0.9));
    let l = s.layout;
    let traj = ramp(l, &[0.1, -0.05, 0.2, 0.1, -0.1, 0.05], &[0.01; 6]);
    let off = LookOffset::default();
    off.set(Vector3::new(0.0, 0.03, 0.0));
    let mut term = Visibility::new(2.0, camera(), off.clone()).unwrap();
    let (v_on, g_on, h_on) = s.eval(&mut term, &traj);
    assert!(v_on > 1e-4 && g_on.iter().any(|g| *g != 0.0) && h_on.iter().any(|h| *h != 0.0));
    off.pause(true);
    assert!(off.paused());
    let (v, g, h) = s.eval(&mut term, &traj);
    assert_eq!(v, 0.0);
    assert!(g.iter().all(|g| *g == 0.0) && h.iter().all(|h| *h == 0.0));
    let blocks = s.node_blocks(&mut term, &traj).unwrap();
    assert!((1..=l.horizon).all(|j| blocks.block(j).iter().all(|b| *b == 0.0)));
    off.set(Vector3::new(0.0, 0.03, 0.0));
    assert!(!off.paused());
    assert_eq!(s.eval(&mut term, &traj), (v_on, g_on, h_on));
}
