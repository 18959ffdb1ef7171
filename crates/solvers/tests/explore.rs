mod common;
use common::*;
use nalgebra::Vector3;
use sinew_core::planner::{Planner, PlannerSettings};
use sinew_solvers::*;

#[test]
fn explore() {
    let r = paper_robot();
    let q0 = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];
    for (name, w) in [
        ("slow", moving_window(&r, &q0, 20, 0.05, Vector3::new(0.0, 0.05, 0.0))),
        ("far", fixed_target_window(&q0, 20, 0.05, Vector3::new(0.3, 0.3, 0.3))),
        ("unreach", fixed_target_window(&q0, 20, 0.05, Vector3::new(1.0, 0.0, 0.0))),
    ] {
        for s in ["clarabel", "osqp"] {
            let mut p = Planner::new(r.clone(), by_name(s).unwrap(), 20, PlannerSettings { globalization: std::env::var_os("NOLS").is_none(), ..PlannerSettings::default().with_max_iter(200) }).unwrap();
            let rep = p.plan(&w).unwrap().clone();
            eprintln!("{name} {s}: {:?} it {} qpit {} obj {:.6e} terms {:?} term_err {:.4} slack {:.4} viol {:?} kkt {:?} t {:?}", rep.status, rep.iterations, rep.qp_iterations, rep.objective, rep.objective_terms, rep.terminal_error, rep.terminal_slack, rep.max_violation, rep.kkt, rep.solve_time);
        }
    }
}

#[test]
fn explore_detail() {
    use sinew_core::KinematicModel;
    let r = paper_robot();
    let q0 = [0.6, 0.2, 0.5, -0.3, 0.4, 0.5];
    let w = moving_window(&r, &q0, 20, 0.05, Vector3::new(0.0, 0.05, 0.0));
    let mut p = Planner::new(r.clone(), by_name("clarabel").unwrap(), 20, PlannerSettings::default()).unwrap();
    let rep = p.plan(&w).unwrap().clone();
    eprintln!("{:?} slack {} err {}", rep.status, rep.terminal_slack, rep.terminal_error);
    for i in 0..=20 {
        let q = p.node(i);
        let tip = r.tip_pose(q).unwrap().translation.vector;
        let mut d = vec![0.0; 12];
        r.actuator_displacements(q, &mut d).unwrap();
        eprintln!("{i:2} q {:?} tip {:.4?} target {:.4?} maxdisp {:.4}", q.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>(), tip.as_slice(), w.targets[i].as_slice(), d.iter().fold(0.0f64, |m, v| m.max(v.abs())));
    }
}
