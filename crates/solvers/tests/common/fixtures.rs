//! QP fixtures recorded from the planner (`tests/data/*.json`): the problems
//! the sliding-window SQP hands its backend, with the warm start it passed.
//! Loading them keeps the QP tests and benchmarks independent of the planner
//! API.
//!
//! Format (one JSON object per file): `p`, `a` as CSC (`nrows`, `ncols`,
//! `colptr`, `rowval`, `nzval`; `p` its upper triangle), `q`, `b`, `cones`
//! (`{"zero": d}` / `{"nonnegative": d}` / `{"second_order": d}`), `stages`
//! (`stages`, `nx`, `globals`, `reach`) and `warm` (`null`, or `x` — `null`
//! for all zeros — and `z`). Values were rounded to 10 significant digits
//! (the warm `z` to 4) to keep the files small; the rounded problem is the
//! fixture.
#![allow(dead_code)]

use serde_json::Value;
use sinew_core::qp::{Cone, CscMatrix, QpProblem, StageStructure};

/// One recorded QP.
pub struct Fixture {
    /// File stem.
    pub name: String,
    /// What the QP is.
    pub description: String,
    /// The problem.
    pub problem: QpProblem,
    /// The warm start the planner passed, `(x, z)`.
    pub warm: Option<(Vec<f64>, Vec<f64>)>,
}

/// The fixture files, in a fixed order.
pub const NAMES: [&str; 5] = [
    "circle_t20_step20_it0",
    "circle_t20_step21_it0",
    "circle_t20_step0_it0",
    "curled_t20_active",
    "circle_t40_step5_it0",
];

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn ints(v: &Value) -> Vec<usize> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_u64().expect("integer") as usize)
        .collect()
}

fn csc(v: &Value) -> CscMatrix {
    CscMatrix {
        nrows: v["nrows"].as_u64().expect("nrows") as usize,
        ncols: v["ncols"].as_u64().expect("ncols") as usize,
        colptr: ints(&v["colptr"]),
        rowval: ints(&v["rowval"]),
        nzval: floats(&v["nzval"]),
    }
}

/// Parse one fixture from its JSON text.
pub fn parse(text: &str) -> Fixture {
    let v: Value = serde_json::from_str(text).expect("fixture JSON");
    let cones = v["cones"]
        .as_array()
        .expect("cones")
        .iter()
        .map(|c| {
            let (k, d) = c
                .as_object()
                .expect("cone")
                .iter()
                .next()
                .expect("cone kind");
            let d = d.as_u64().expect("cone dim") as usize;
            match k.as_str() {
                "zero" => Cone::Zero(d),
                "nonnegative" => Cone::Nonnegative(d),
                "second_order" => Cone::SecondOrder(d),
                other => panic!("unknown cone {other}"),
            }
        })
        .collect();
    let st = &v["stages"];
    let u = |k: &str| st[k].as_u64().expect("stage field") as usize;
    let q = floats(&v["q"]);
    let problem = QpProblem {
        p: csc(&v["p"]),
        q,
        a: csc(&v["a"]),
        b: floats(&v["b"]),
        cones,
        stages: Some(StageStructure {
            stages: u("stages"),
            nx: u("nx"),
            globals: u("globals"),
            reach: u("reach"),
        }),
    };
    let warm = if v["warm"].is_null() {
        None
    } else {
        let x = if v["warm"]["x"].is_null() {
            vec![0.0; problem.n()]
        } else {
            floats(&v["warm"]["x"])
        };
        Some((x, floats(&v["warm"]["z"])))
    };
    Fixture {
        name: v["name"].as_str().unwrap_or("").to_string(),
        description: v["description"].as_str().unwrap_or("").to_string(),
        problem,
        warm,
    }
}

/// Load a fixture by file stem.
pub fn load(name: &str) -> Fixture {
    let path = format!("{}/tests/data/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    parse(&text)
}

/// Every fixture, in [`NAMES`] order.
pub fn all() -> Vec<Fixture> {
    NAMES.iter().map(|n| load(n)).collect()
}
