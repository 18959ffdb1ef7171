//! QP-solve benchmarks on the recorded planner QPs (`tests/data/*.json`):
//! `stage`, `banded` and `clarabel`, each cold (no starting point) and warm
//! (the warm start the planner passed; backends without warm start ignore
//! it). Setup happens outside the timed loop; each iteration is one `solve`.

#[path = "../tests/common/fixtures.rs"]
mod fixtures;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use sinew_core::qp::{QpSettings, QpSolver};
use std::hint::black_box;

/// A backend constructor.
type Make = fn() -> Box<dyn QpSolver>;

fn backends() -> Vec<(&'static str, Make)> {
    vec![
        ("stage", || Box::new(sinew_solvers::StageIpm::new())),
        ("banded", || Box::new(sinew_solvers::BandedIpm::new())),
        ("clarabel", || Box::new(sinew_solvers::ClarabelQp::new())),
    ]
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("qp");
    g.sample_size(50);
    for f in fixtures::all() {
        let p = &f.problem;
        for (name, make) in backends() {
            for mode in ["cold", "warm"] {
                if mode == "warm" && f.warm.is_none() {
                    continue;
                }
                let mut s = make();
                s.setup(p, &QpSettings::default()).unwrap();
                let (mut x, mut z) = (vec![0.0; p.n()], vec![0.0; p.m()]);
                let warm = if mode == "warm" {
                    f.warm.as_ref().map(|(x, z)| (&x[..], &z[..]))
                } else {
                    None
                };
                let info = s.solve(p, warm, &mut x, &mut z).unwrap();
                eprintln!(
                    "{}/{mode}/{name}: {:?} in {} iterations",
                    f.name, info.status, info.iterations
                );
                g.bench_with_input(
                    BenchmarkId::new(format!("{mode}/{name}"), &f.name),
                    &(),
                    |b, _| b.iter(|| black_box(s.solve(p, warm, &mut x, &mut z).unwrap())),
                );
            }
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
