mod common;
use common::*;
use sinew_core::planner::{HessianMode, Planner, PlannerSettings, WarmStart};
use sinew_solvers::BandedIpm;

#[test]
fn scratch() {
    let d: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data/windows_ipopt.json")).unwrap()).unwrap();
    let c = &d["cases"][0]["window"];
    let v = |x: &serde_json::Value| -> Vec<f64> { x.as_array().unwrap().iter().map(|y| y.as_f64().unwrap()).collect() };
    let targets: Vec<nalgebra::Vector3<f64>> = c["targets"].as_array().unwrap().iter().map(|p| { let p = v(p); nalgebra::Vector3::new(p[0], p[1], p[2]) }).collect();
    let horizon = targets.len() - 1;
    let w = sinew_core::window::Window { dt: c["dt"].as_f64().unwrap(), q_prev: v(&c["q_prev"]), q_current: v(&c["q_current"]), targets, terminal_tolerance: 0.005 };
    let weights = sinew_core::window::Weights::uniform(6, 1e-6, 1.0, 1.0, 1000.0, 0.1);
    for mode in [HessianMode::GaussNewton, HessianMode::Exact] {
        let s = PlannerSettings::default().with_warm_start(WarmStart::Cold).with_max_iter(1).with_hessian(mode);
        let mut p = Planner::paper(paper_robot(), BandedIpm::new(), horizon, s, &weights).unwrap();
        p.plan(&w).unwrap();
        let pm = p.qp().p.clone();
        // dense P
        let nv = pm.ncols;
        let mut dense = vec![0.0; nv * nv];
        for col in 0..nv { for k in pm.colptr[col]..pm.colptr[col+1] { let r = pm.rowval[k]; dense[r*nv+col] = pm.nzval[k]; dense[col*nv+r] = pm.nzval[k]; } }
        // FD Hessian of J at the cold start (all nodes q_current)
        let n = 6;
        let base: Vec<f64> = (0..=horizon).flat_map(|_| w.q_current.clone()).collect();
        let mut out = Vec::new();
        let mut jf = |x: &[f64]| p.evaluate_objective(&w, x, &mut out).unwrap();
        let h = 1e-4;
        let mut maxerr: f64 = 0.0; let mut maxv: f64 = 0.0;
        for a in 0..12 { for b in 0..12 {
            let (ia, ib) = (n + a, n + b);
            let mut x = base.clone();
            x[ia] += h; x[ib] += h; let fpp = jf(&x);
            let mut x = base.clone(); x[ia] += h; x[ib] -= h; let fpm = jf(&x);
            let mut x = base.clone(); x[ia] -= h; x[ib] += h; let fmp = jf(&x);
            let mut x = base.clone(); x[ia] -= h; x[ib] -= h; let fmm = jf(&x);
            let fd = (fpp - fpm - fmp + fmm) / (4.0 * h * h);
            let pv = dense[a*nv+b] - if a == b { 1e-9 } else { 0.0 };
            if (fd-pv).abs() > 0.05 { println!("  ({a},{b}) fd {fd:.6} P {pv:.6}"); } maxerr = maxerr.max((fd - pv).abs()); maxv = maxv.max(fd.abs());
        }}
        println!("{mode:?}: max |P - FD| over first two nodes = {maxerr:.3e} (max |H| {maxv:.3e})");
    }
}
