//! `StageIpm`: a primal-dual interior-point QP backend that exploits the
//! stage (optimal-control) structure the planner declares in
//! [`QpProblem::stages`].
//!
//! # Problem and structure
//!
//! `min ½xᵀPx + qᵀx  s.t.  Ax + s = b,  s ∈ K`, `K` a product of `Zero` and
//! `Nonnegative` cones; multipliers satisfy `Px + q + Aᵀz = 0`. The variables
//! are `N` stages of `nx` (node-major) followed by `g` globals. [`setup`]
//! checks that every entry of `P` and every row of `A` couples stages at most
//! `reach` apart (globals anywhere) and rejects the problem otherwise.
//!
//! # Algorithm
//!
//! Mehrotra predictor-corrector on the normal equations: `s` and `z` are
//! eliminated, leaving `(P + AᵀDA + δI) dx = r` with `D = Z S⁻¹` on
//! inequality rows. The normal matrix is assembled directly into
//! **stage-banded row storage with a global border**: row `i` of the matrix
//! stores columns `first(i) … i` contiguously, where `first(i)` is the first
//! structural nonzero of row `i` of `P + AᵀA`. For a stage row this lies at
//! most `reach` stages back (so the stage part is a block band of half
//! bandwidth `reach`, with the structurally zero leading columns of each row
//! inside the band skipped: the acceleration stencil's off-diagonal blocks
//! are diagonal, so the paper problem has element bandwidth `2·nx`, not
//! `3·nx − 1`); a global row is a border row spanning back to its first
//! coupled stage (an arrowhead). A row-envelope (profile) Cholesky
//! factorization has no fill outside this envelope, so the same storage holds
//! the factor: the stage band is factored as a banded Cholesky and the border
//! rows become the Schur-complement rows of the globals.
//!
//! Assembly exploits the row types found at setup: a row with a single
//! nonzero (a bound) adds `d·a²` to one diagonal entry; any other row adds its
//! `½k(k+1)` products to precomputed storage positions. `P` is scattered into
//! the storage once per solve and copied each iteration.
//!
//! # Documented choices
//!
//! * **Equality rows** (`Zero` cones) are a regularized block: `s = 0`, `z`
//!   free, weight `D = 1/δ_eq` with `δ_eq = 1e-10·(1 + ‖P‖∞)`. The primal
//!   residual of these rows is recomputed exactly every iteration, so the
//!   regularization only perturbs the Newton step (an inexact Newton method),
//!   not the solution.
//! * **Regularization**: a static `δ = 1e-12·(1 + ‖P‖∞)` on every diagonal
//!   of the normal matrix before factoring (fixed for the solve, relative to
//!   the cost scale). A pivot that is not positive and finite after it is reported
//!   as [`QpStatus::NumericalError`]; it is never replaced.
//! * **Start**: cold — `x` from `(P + AᵀA + δI)x = −q + Aᵀb`, `s = b − Ax`
//!   and `z = −s` shifted into the interior (CVXOPT's rule, scaled by
//!   `‖q‖/‖b‖`). Warm — `x` and `z` given, `s = b − Ax`; used only when
//!   the warm point's relative primal infeasibility and dual residual are
//!   both ≤ 0.05 (otherwise the solve starts cold). Then each pair is
//!   raised to `s·z ≥ μ₀` with `μ₀ = max(θ_s·θ_z, Σ|s₀|·z_w / m)`,
//!   `θ_s = 1e-6·(1 + ‖b‖∞)`, `θ_z = 1e-6·(1 + ‖q‖∞)/(1 + ‖b‖∞)`, by raising
//!   the relatively smaller of the two: active rows keep their multiplier
//!   and get a small slack, inactive rows keep their slack and get a small
//!   multiplier, so the path re-centres without losing the active set.
//! * **Termination** (`ε = tolerance`, default 1e-9):
//!   `‖Ax + s − b‖∞ ≤ ε(1 + max(‖b‖∞, ‖Ax‖∞, ‖s‖∞))`,
//!   `‖Px + q + Aᵀz‖∞ ≤ ε(1 + max(‖q‖∞, ‖Px‖∞, ‖Aᵀz‖∞))`,
//!   `sᵀz ≤ ε(1 + min(|f_p|, |f_d|))` and `|f_p − f_d| ≤ ε(1 + min(|f_p|, |f_d|))`.
//! * **Infeasibility** (certificates checked on the iterates and on the
//!   last step, `ε_inf = 1e-8` unless the tolerance is looser):
//!   primal infeasible when `y` (= `z` or `dz`) has `y ∈ K*`, `bᵀy < 0` and
//!   `‖Aᵀy‖∞ ≤ ε_inf·(−bᵀy)` — this proves no feasible point has
//!   `‖x‖₁ < 1/ε_inf`; dual infeasible (unbounded) when `v` (= `dx` or `x`)
//!   has `qᵀv < 0`, `‖Pv‖∞ ≤ ε_inf(−qᵀv)`, `(Av)ᵢ ≤ ε_inf(−qᵀv)` on
//!   inequality rows and `|(Av)ᵢ| ≤ ε_inf(−qᵀv)` on equality rows. The
//!   certificate is returned normalized to unit ∞-norm in `z` (primal) or
//!   `x` (dual).
//!
//! Every buffer is allocated in `setup`; `solve` allocates nothing.
//!
//! [`setup`]: QpSolver::setup

// Index loops follow the maths (several arrays indexed by one row or column).
#![allow(clippy::needless_range_loop)]

use sinew_core::qp::{
    Cone, QpCapabilities, QpError, QpInfo, QpProblem, QpSettings, QpSolver, QpStatus,
};
use std::time::{Duration, Instant};

/// Row-kind tag: an inequality (`Nonnegative`) row.
const INEQ: u8 = 0;
/// Row-kind tag: an equality (`Zero`) row.
const EQ: u8 = 1;
/// A warm start whose relative primal infeasibility or dual residual exceeds
/// this is not used (the solve starts cold): a start far from the path
/// costs more iterations than the cold start.
const WARM_MAX_RESIDUAL: f64 = 0.05;
/// Relative floor of warm-started slacks and multipliers (see the module docs).
const WARM_FLOOR: f64 = 1e-6;

/// A stage-structured primal-dual interior-point backend (see the module
/// documentation).
#[derive(Default, Debug, Clone)]
pub struct StageIpm {
    ready: bool,
    n: usize,
    m: usize,
    nnz_p: usize,
    nnz_a: usize,
    /// Per row of A: kind (`INEQ`/`EQ`).
    kind: Vec<u8>,
    /// CSR copy of A: row pointers, columns, source index into A's `nzval`.
    rptr: Vec<u32>,
    rcol: Vec<u32>,
    rsrc: Vec<u32>,
    rval: Vec<f64>,
    /// Rows with one nonzero: (row, storage index of its diagonal).
    bounds: Vec<(u32, u32)>,
    /// Other rows, and for each its `½k(k+1)` storage targets (`gptr` into `gtgt`).
    general: Vec<u32>,
    gptr: Vec<u32>,
    gtgt: Vec<u32>,
    /// Storage index of each P entry.
    ptgt: Vec<u32>,
    /// Envelope: first column of each matrix row, and its row start in `h`.
    first: Vec<u32>,
    hptr: Vec<u32>,
    /// `P` scattered into the envelope storage (once per solve).
    hp: Vec<f64>,
    /// Normal matrix, then its Cholesky factor.
    h: Vec<f64>,
    /// Reciprocal diagonal of the factor.
    inv_diag: Vec<f64>,
    // Iterates and work vectors.
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    dx: Vec<f64>,
    ds: Vec<f64>,
    dz: Vec<f64>,
    ds_aff: Vec<f64>,
    dz_aff: Vec<f64>,
    rd: Vec<f64>,
    rp: Vec<f64>,
    rc: Vec<f64>,
    w: Vec<f64>,
    rhs: Vec<f64>,
    tmp_m: Vec<f64>,
    px: Vec<f64>,
    atz: Vec<f64>,
    ax: Vec<f64>,
    tmp_n: Vec<f64>,
    // Settings.
    max_iter: u32,
    tol: f64,
    tol_inf: f64,
    time_limit: Option<Duration>,
    /// Number of inequality rows.
    m_ineq: usize,
    /// Static regularization of the normal matrix (this solve).
    delta: f64,
}

fn setup_err(msg: String) -> QpError {
    QpError::Setup(format!("StageIpm: {msg}"))
}

#[inline]
fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |a, x| a.max(x.abs()))
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four partial sums: independent chains the compiler can pipeline.
    let mut acc = [0.0; 4];
    let (ca, ra) = a.split_at(a.len() & !3);
    let (cb, rb) = b.split_at(ca.len());
    for (x, y) in ca.chunks_exact(4).zip(cb.chunks_exact(4)) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// Largest `α ≤ 1` with `v + α·dv ≥ 0` over inequality rows.
#[inline]
fn max_step(kind: &[u8], v: &[f64], dv: &[f64]) -> f64 {
    let mut a = 1.0_f64;
    for ((k, x), d) in kind.iter().zip(v).zip(dv) {
        if *k == INEQ && *d < 0.0 {
            a = a.min(-x / d);
        }
    }
    a
}

impl StageIpm {
    /// A backend; [`QpSolver::setup`] sizes it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of stored entries of the normal matrix (and of its factor).
    pub fn factor_entries(&self) -> usize {
        self.h.len()
    }

    /// Half-bandwidth of the stage part of the normal matrix, in variables
    /// (largest `i − first(i)` over stage rows), found at setup.
    pub fn stage_bandwidth(&self) -> usize {
        self.first
            .iter()
            .enumerate()
            .map(|(i, &f)| i - f as usize)
            .max()
            .unwrap_or(0)
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> usize {
        // j ≤ i, j ≥ first(i)
        self.hptr[i] as usize + (j - self.first[i] as usize)
    }

    /// `out = A x` (row copy).
    fn a_mul(&self, x: &[f64], out: &mut [f64]) {
        for (r, o) in out.iter_mut().enumerate() {
            let (a, b) = (self.rptr[r] as usize, self.rptr[r + 1] as usize);
            let mut v = 0.0;
            for k in a..b {
                v += self.rval[k] * x[self.rcol[k] as usize];
            }
            *o = v;
        }
    }

    /// `out = Aᵀ y`.
    fn at_mul(&self, y: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (r, &yr) in y.iter().enumerate() {
            if yr != 0.0 {
                let (a, b) = (self.rptr[r] as usize, self.rptr[r + 1] as usize);
                for k in a..b {
                    out[self.rcol[k] as usize] += self.rval[k] * yr;
                }
            }
        }
    }

    /// `h = P + Aᵀ diag(w) A + δI`.
    fn assemble(&mut self) {
        self.h.copy_from_slice(&self.hp);
        for &(r, d) in &self.bounds {
            let r = r as usize;
            let a = self.rval[self.rptr[r] as usize];
            let wr = self.w[r];
            self.h[d as usize] += wr * a * a;
        }
        for (gi, &r) in self.general.iter().enumerate() {
            let r = r as usize;
            let (a, b) = (self.rptr[r] as usize, self.rptr[r + 1] as usize);
            let vals = &self.rval[a..b];
            let wr = self.w[r];
            let tg = &self.gtgt[self.gptr[gi] as usize..self.gptr[gi + 1] as usize];
            let mut t = 0;
            for (k, &vk) in vals.iter().enumerate() {
                let wk = wr * vk;
                for &vl in &vals[..=k] {
                    self.h[tg[t] as usize] += wk * vl;
                    t += 1;
                }
            }
        }
        for i in 0..self.n {
            let k = self.at(i, i);
            self.h[k] += self.delta;
        }
    }

    /// Row-envelope Cholesky in place. False when a pivot is not positive
    /// and finite.
    fn factor(&mut self) -> bool {
        let n = self.n;
        for i in 0..n {
            let fi = self.first[i] as usize;
            let pi = self.hptr[i] as usize;
            for j in fi..i {
                let fj = self.first[j] as usize;
                let c0 = fi.max(fj);
                let pj = self.hptr[j] as usize;
                let (before, row_i) = self.h.split_at_mut(pi);
                let lj = &before[pj + (c0 - fj)..pj + (j - fj)];
                let li = &row_i[(c0 - fi)..(j - fi)];
                let v = row_i[j - fi] - dot(li, lj);
                row_i[j - fi] = v * self.inv_diag[j];
            }
            let row = &mut self.h[pi..pi + (i - fi) + 1];
            let (off, d) = row.split_at_mut(i - fi);
            let piv = d[0] - dot(off, off);
            if !(piv > 0.0 && piv.is_finite()) {
                return false;
            }
            let l = piv.sqrt();
            d[0] = l;
            self.inv_diag[i] = 1.0 / l;
        }
        true
    }

    /// Solve `L Lᵀ y = rhs` in place.
    fn back_solve(&self, y: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let fi = self.first[i] as usize;
            let pi = self.hptr[i] as usize;
            let v = y[i] - dot(&self.h[pi..pi + (i - fi)], &y[fi..i]);
            y[i] = v * self.inv_diag[i];
        }
        for i in (0..n).rev() {
            let fi = self.first[i] as usize;
            let pi = self.hptr[i] as usize;
            let yi = y[i] * self.inv_diag[i];
            y[i] = yi;
            if yi != 0.0 {
                for (yc, l) in y[fi..i].iter_mut().zip(&self.h[pi..pi + (i - fi)]) {
                    *yc -= l * yi;
                }
            }
        }
    }

    /// Newton direction for the complementarity right-hand side in `rc`
    /// (residuals in `rd`, `rp`, weights in `w`): writes dx, ds, dz.
    fn direction(&mut self) {
        // rhs = −rd + Aᵀ t with t = S⁻¹(rc − Z rp) (inequality rows),
        // t = −w·rp (equality rows).
        for r in 0..self.m {
            self.tmp_m[r] = if self.kind[r] == INEQ {
                (self.rc[r] - self.z[r] * self.rp[r]) / self.s[r]
            } else {
                -self.w[r] * self.rp[r]
            };
        }
        let mut rhs = std::mem::take(&mut self.rhs);
        self.at_mul(&self.tmp_m, &mut rhs);
        for (r, d) in rhs.iter_mut().zip(&self.rd) {
            *r -= d;
        }
        self.back_solve(&mut rhs);
        self.dx.copy_from_slice(&rhs);
        self.rhs = rhs;
        // ds = −rp − A dx; dz = S⁻¹(−rc − Z ds) (inequality), w(A dx + rp) (equality).
        let mut adx = std::mem::take(&mut self.ds);
        self.a_mul(&self.dx, &mut adx);
        for r in 0..self.m {
            if self.kind[r] == INEQ {
                let ds = -self.rp[r] - adx[r];
                adx[r] = ds;
                self.dz[r] = (-self.rc[r] - self.z[r] * ds) / self.s[r];
            } else {
                self.dz[r] = self.w[r] * (adx[r] + self.rp[r]);
                adx[r] = 0.0;
            }
        }
        self.ds = adx;
    }

    /// Whether `y` certifies primal infeasibility (see the module docs).
    fn primal_certificate(&mut self, p: &QpProblem, y: &[f64]) -> bool {
        for (k, v) in self.kind.iter().zip(y) {
            if *k == INEQ && *v < 0.0 {
                return false;
            }
        }
        let by = dot(&p.b, y);
        if by.is_nan() || by >= 0.0 {
            return false;
        }
        let mut aty = std::mem::take(&mut self.tmp_n);
        self.at_mul(y, &mut aty);
        let ok = norm_inf(&aty) <= self.tol_inf * (-by);
        self.tmp_n = aty;
        ok
    }

    /// Whether `v` certifies dual infeasibility (see the module docs).
    fn dual_certificate(&mut self, p: &QpProblem, v: &[f64]) -> bool {
        let qv = dot(&p.q, v);
        if qv.is_nan() || qv >= 0.0 {
            return false;
        }
        let bound = self.tol_inf * (-qv);
        let mut av = std::mem::take(&mut self.tmp_m);
        self.a_mul(v, &mut av);
        let ok_a = av.iter().zip(&self.kind).all(|(a, k)| {
            if *k == INEQ {
                *a <= bound
            } else {
                a.abs() <= bound
            }
        });
        self.tmp_m = av;
        if !ok_a {
            return false;
        }
        let mut pv = std::mem::take(&mut self.tmp_n);
        pv.fill(0.0);
        p.p.sym_upper_mul_add(v, &mut pv);
        let ok = norm_inf(&pv) <= bound;
        self.tmp_n = pv;
        ok
    }
}

impl QpSolver for StageIpm {
    fn capabilities(&self) -> QpCapabilities {
        QpCapabilities {
            second_order_cones: false,
            warm_start: true,
        }
    }

    fn name(&self) -> &'static str {
        "stage"
    }

    fn setup(&mut self, p: &QpProblem, settings: &QpSettings) -> Result<(), QpError> {
        self.ready = false;
        let st = p
            .stages
            .ok_or_else(|| setup_err("the problem declares no stage structure".into()))?;
        let (n, m) = (p.n(), p.m());
        if st.nx == 0 || st.stages == 0 {
            return Err(setup_err(format!(
                "stage structure {st:?} has no stage variables"
            )));
        }
        let ns = st.stages * st.nx;
        if ns + st.globals != n {
            return Err(setup_err(format!(
                "stage structure {st:?} describes {} variables, q has {n}",
                ns + st.globals
            )));
        }
        let stage_of = |v: usize| (v < ns).then(|| v / st.nx);
        // Cones.
        let mut kind = Vec::with_capacity(m);
        for c in &p.cones {
            let k = match c {
                Cone::Zero(_) => EQ,
                Cone::Nonnegative(_) => INEQ,
                Cone::SecondOrder(_) => return Err(QpError::UnsupportedCone(*c)),
            };
            kind.extend(std::iter::repeat_n(k, c.dim()));
        }
        if kind.len() != m {
            return Err(setup_err(format!(
                "cone dimensions add up to {}, b has {m} rows",
                kind.len()
            )));
        }
        // Matrix shapes.
        let check_csc = |name: &str, a: &sinew_core::qp::CscMatrix, rows: usize| {
            if a.nrows != rows || a.ncols != n {
                return Err(setup_err(format!(
                    "{name} is {}×{}, expected {rows}×{n}",
                    a.nrows, a.ncols
                )));
            }
            if a.colptr.len() != n + 1
                || a.colptr[0] != 0
                || a.colptr.windows(2).any(|w| w[0] > w[1])
                || a.colptr[n] != a.rowval.len()
                || a.rowval.len() != a.nzval.len()
            {
                return Err(setup_err(format!("{name} has inconsistent CSC arrays")));
            }
            for c in 0..n {
                let col = &a.rowval[a.colptr[c]..a.colptr[c + 1]];
                if col.iter().any(|&r| r >= rows) || col.windows(2).any(|w| w[0] >= w[1]) {
                    return Err(setup_err(format!(
                        "{name} column {c} has row indices out of range or unsorted"
                    )));
                }
            }
            Ok(())
        };
        check_csc("P", &p.p, n)?;
        check_csc("A", &p.a, m)?;
        // P: upper triangle, within reach.
        for c in 0..n {
            for k in p.p.colptr[c]..p.p.colptr[c + 1] {
                let r = p.p.rowval[k];
                if r > c {
                    return Err(setup_err(format!(
                        "P entry ({r}, {c}) is below the diagonal (P must be its upper triangle)"
                    )));
                }
                if let (Some(sr), Some(sc)) = (stage_of(r), stage_of(c)) {
                    if sr.abs_diff(sc) > st.reach {
                        return Err(setup_err(format!(
                            "P entry ({r}, {c}) couples stages {sr} and {sc}, more than reach {} apart",
                            st.reach
                        )));
                    }
                }
            }
        }
        // Row copy of A.
        let a = &p.a;
        let mut count = vec![0u32; m + 1];
        for &r in &a.rowval {
            count[r + 1] += 1;
        }
        for r in 0..m {
            count[r + 1] += count[r];
        }
        let mut fill: Vec<usize> = count.iter().map(|&c| c as usize).collect();
        let nnz = a.rowval.len();
        if nnz > u32::MAX as usize / 2 {
            return Err(setup_err("A has too many entries".into()));
        }
        let (mut rcol, mut rsrc) = (vec![0u32; nnz], vec![0u32; nnz]);
        for c in 0..n {
            for k in a.colptr[c]..a.colptr[c + 1] {
                let r = a.rowval[k];
                rcol[fill[r]] = c as u32;
                rsrc[fill[r]] = k as u32;
                fill[r] += 1;
            }
        }
        for r in 0..m {
            let cols = &rcol[count[r] as usize..count[r + 1] as usize];
            let mut lo = usize::MAX;
            let mut hi = 0;
            for &c in cols {
                if let Some(sc) = stage_of(c as usize) {
                    lo = lo.min(sc);
                    hi = hi.max(sc);
                }
            }
            if lo != usize::MAX && hi - lo > st.reach {
                return Err(setup_err(format!(
                    "row {r} of A touches stages {lo} and {hi}, more than reach {} apart",
                    st.reach
                )));
            }
        }
        // Envelope of P + AᵀA: first column of each row.
        let mut first: Vec<u32> = (0..n as u32).collect();
        for c in 0..n {
            for k in p.p.colptr[c]..p.p.colptr[c + 1] {
                let r = p.p.rowval[k]; // r ≤ c: entry (c, r) of the lower triangle
                first[c] = first[c].min(r as u32);
            }
        }
        for r in 0..m {
            let cols = &rcol[count[r] as usize..count[r + 1] as usize];
            if let Some(&lo) = cols.iter().min() {
                for &c in cols {
                    first[c as usize] = first[c as usize].min(lo);
                }
            }
        }
        let mut hptr = vec![0u32; n + 1];
        for i in 0..n {
            hptr[i + 1] = hptr[i] + (i as u32 - first[i]) + 1;
        }
        let hlen = hptr[n] as usize;
        let at = |i: usize, j: usize| -> u32 {
            let (i, j) = if j > i { (j, i) } else { (i, j) };
            hptr[i] + (j as u32 - first[i])
        };
        let ptgt: Vec<u32> = (0..n)
            .flat_map(|c| (p.p.colptr[c]..p.p.colptr[c + 1]).map(move |k| (k, c)))
            .map(|(k, c)| at(c, p.p.rowval[k]))
            .collect();
        let (mut bounds, mut general, mut gptr, mut gtgt) =
            (Vec::new(), Vec::new(), vec![0u32], Vec::new());
        for r in 0..m {
            let cols = &rcol[count[r] as usize..count[r + 1] as usize];
            match cols.len() {
                0 => {}
                1 => bounds.push((r as u32, at(cols[0] as usize, cols[0] as usize))),
                _ => {
                    general.push(r as u32);
                    for (k, &ck) in cols.iter().enumerate() {
                        for &cl in &cols[..=k] {
                            gtgt.push(at(ck as usize, cl as usize));
                        }
                    }
                    gptr.push(gtgt.len() as u32);
                }
            }
        }
        let tol = settings.tolerance.unwrap_or(1e-9);
        if !(tol > 0.0 && tol.is_finite()) {
            return Err(setup_err(format!("tolerance {tol} is not positive")));
        }
        let m_ineq = kind.iter().filter(|&&k| k == INEQ).count();
        *self = StageIpm {
            ready: true,
            n,
            m,
            nnz_p: p.p.nzval.len(),
            nnz_a: nnz,
            kind,
            rptr: count,
            rcol,
            rsrc,
            rval: vec![0.0; nnz],
            bounds,
            general,
            gptr,
            gtgt,
            ptgt,
            first,
            hptr,
            hp: vec![0.0; hlen],
            h: vec![0.0; hlen],
            inv_diag: vec![0.0; n],
            x: vec![0.0; n],
            s: vec![0.0; m],
            z: vec![0.0; m],
            dx: vec![0.0; n],
            ds: vec![0.0; m],
            dz: vec![0.0; m],
            ds_aff: vec![0.0; m],
            dz_aff: vec![0.0; m],
            rd: vec![0.0; n],
            rp: vec![0.0; m],
            rc: vec![0.0; m],
            w: vec![0.0; m],
            rhs: vec![0.0; n],
            tmp_m: vec![0.0; m],
            px: vec![0.0; n],
            atz: vec![0.0; n],
            ax: vec![0.0; m],
            tmp_n: vec![0.0; n],
            max_iter: settings.max_iter.unwrap_or(50),
            tol,
            tol_inf: tol.max(1e-8),
            time_limit: settings.time_limit,
            m_ineq,
            delta: 0.0,
        };
        Ok(())
    }

    fn solve(
        &mut self,
        p: &QpProblem,
        warm: Option<(&[f64], &[f64])>,
        x: &mut [f64],
        z: &mut [f64],
    ) -> Result<QpInfo, QpError> {
        if !self.ready
            || p.n() != self.n
            || p.m() != self.m
            || x.len() != self.n
            || z.len() != self.m
            || p.p.nzval.len() != self.nnz_p
            || p.a.nzval.len() != self.nnz_a
        {
            return Err(QpError::NotSetUp);
        }
        if let Some((wx, wz)) = warm {
            if wx.len() != self.n || wz.len() != self.m {
                return Err(QpError::NotSetUp);
            }
        }
        let start = Instant::now();
        let (n, m) = (self.n, self.m);
        for (v, &k) in self.rval.iter_mut().zip(&self.rsrc) {
            *v = p.a.nzval[k as usize];
        }
        self.hp.fill(0.0);
        for (&t, &v) in self.ptgt.iter().zip(&p.p.nzval) {
            self.hp[t as usize] += v;
        }
        let pnorm = norm_inf(&p.p.nzval);
        let bnorm = norm_inf(&p.b);
        let qnorm = norm_inf(&p.q);
        let w_eq = 1.0 / (1e-10 * (1.0 + pnorm));
        self.delta = 1e-12 * (1.0 + pnorm);
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(fin(&p.q) && fin(&p.b) && fin(&p.p.nzval) && fin(&p.a.nzval)) {
            x.fill(0.0);
            z.fill(0.0);
            return Ok(QpInfo {
                status: QpStatus::NumericalError,
                iterations: 0,
            });
        }
        let warm = warm.filter(|(wx, wz)| fin(wx) && fin(wz));

        // ---- Starting point.
        let mut cold = true;
        if let Some((wx, wz)) = warm {
            // Quality of the warm point: relative primal infeasibility of
            // x_w and relative dual residual of (x_w, z_w).
            self.x.copy_from_slice(wx);
            let mut ax = std::mem::take(&mut self.ax);
            self.a_mul(&self.x, &mut ax);
            self.ax = ax;
            let mut pinf = 0.0_f64;
            let mut comp = 0.0;
            for r in 0..m {
                let s0 = p.b[r] - self.ax[r];
                if self.kind[r] == INEQ {
                    pinf = pinf.max(-s0);
                    comp += s0.abs() * wz[r].max(0.0);
                } else {
                    pinf = pinf.max(s0.abs());
                }
            }
            self.px.fill(0.0);
            p.p.sym_upper_mul_add(&self.x, &mut self.px);
            let mut atz = std::mem::take(&mut self.atz);
            self.at_mul(wz, &mut atz);
            self.atz = atz;
            let mut dres = 0.0_f64;
            for i in 0..n {
                dres = dres.max((self.px[i] + p.q[i] + self.atz[i]).abs());
            }
            let dscale = 1.0 + qnorm.max(norm_inf(&self.px)).max(norm_inf(&self.atz));
            let quality = (pinf / (1.0 + bnorm)).max(dres / dscale);
            if quality <= WARM_MAX_RESIDUAL {
                cold = false;
                // Floors θ_s, θ_z and a target complementarity μ₀: every
                // pair (s, z) is raised so that s·z ≥ μ₀, raising the
                // relatively smaller of the two (active rows keep their
                // multiplier, inactive rows their slack).
                let theta_s = WARM_FLOOR * (1.0 + bnorm);
                let theta_z = WARM_FLOOR * (1.0 + qnorm) / (1.0 + bnorm);
                let mu0 = (theta_s * theta_z).max(comp / self.m_ineq.max(1) as f64);
                for r in 0..m {
                    if self.kind[r] == INEQ {
                        let s1 = (p.b[r] - self.ax[r]).max(1e-3 * theta_s);
                        let z1 = wz[r].max(1e-3 * theta_z);
                        if s1 * z1 >= mu0 {
                            self.s[r] = s1;
                            self.z[r] = z1;
                        } else if s1 / theta_s >= z1 / theta_z {
                            self.s[r] = s1;
                            self.z[r] = mu0 / s1;
                        } else {
                            self.z[r] = z1;
                            self.s[r] = mu0 / z1;
                        }
                    } else {
                        self.s[r] = 0.0;
                        self.z[r] = wz[r];
                    }
                }
            }
        }
        if cold {
            {
                for r in 0..m {
                    self.w[r] = if self.kind[r] == INEQ { 1.0 } else { w_eq };
                }
                self.assemble();
                if !self.factor() {
                    x.fill(0.0);
                    z.fill(0.0);
                    return Ok(QpInfo {
                        status: QpStatus::NumericalError,
                        iterations: 0,
                    });
                }
                for r in 0..m {
                    self.tmp_m[r] = self.w[r] * p.b[r];
                }
                let mut rhs = std::mem::take(&mut self.rhs);
                self.at_mul(&self.tmp_m, &mut rhs);
                for (r, q) in rhs.iter_mut().zip(&p.q) {
                    *r -= q;
                }
                self.back_solve(&mut rhs);
                self.x.copy_from_slice(&rhs);
                self.rhs = rhs;
                let mut ax = std::mem::take(&mut self.ax);
                self.a_mul(&self.x, &mut ax);
                let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
                for r in 0..m {
                    if self.kind[r] == INEQ {
                        let v = p.b[r] - ax[r];
                        self.s[r] = v;
                        smin = smin.min(v);
                        smax = smax.max(v);
                    }
                }
                self.ax = ax;
                let shift_s = if smin < 0.0 {
                    1.0 - smin
                } else if smin < 1e-8 {
                    1.0
                } else {
                    0.0
                };
                let shift_z = if smax > 0.0 { 1.0 + smax } else { 1.0 };
                let zscale = (1.0 + qnorm) / (1.0 + bnorm);
                for r in 0..m {
                    if self.kind[r] == INEQ {
                        let sh = self.s[r];
                        self.s[r] = sh + shift_s;
                        self.z[r] = (zscale * (-sh + shift_z)).max(1e-8);
                    } else {
                        self.s[r] = 0.0;
                        self.z[r] = 0.0;
                    }
                }
            }
        }

        let mut status = QpStatus::MaxIterations;
        let mut it = 0;
        let mut have_step = false;
        let m_ineq = self.m_ineq.max(1) as f64;
        loop {
            // ---- Residuals.
            self.px.fill(0.0);
            p.p.sym_upper_mul_add(&self.x, &mut self.px);
            let mut atz = std::mem::take(&mut self.atz);
            self.at_mul(&self.z, &mut atz);
            self.atz = atz;
            let mut ax = std::mem::take(&mut self.ax);
            self.a_mul(&self.x, &mut ax);
            self.ax = ax;
            let xpx = dot(&self.px, &self.x);
            let qx = dot(&p.q, &self.x);
            let bz = dot(&p.b, &self.z);
            let f_p = 0.5 * xpx + qx;
            let f_d = -0.5 * xpx - bz;
            for i in 0..n {
                self.rd[i] = self.px[i] + p.q[i] + self.atz[i];
            }
            let mut gap = 0.0;
            for r in 0..m {
                self.rp[r] = self.ax[r] + self.s[r] - p.b[r];
                if self.kind[r] == INEQ {
                    gap += self.s[r] * self.z[r];
                }
            }
            let mu = gap / m_ineq;
            let pres = norm_inf(&self.rp);
            let dres = norm_inf(&self.rd);
            let pscale = 1.0 + bnorm.max(norm_inf(&self.ax)).max(norm_inf(&self.s));
            let dscale = 1.0 + qnorm.max(norm_inf(&self.px)).max(norm_inf(&self.atz));
            let oscale = 1.0 + f_p.abs().min(f_d.abs());
            if !(pres.is_finite() && dres.is_finite() && gap.is_finite() && f_p.is_finite()) {
                status = QpStatus::NumericalError;
                break;
            }
            if pres <= self.tol * pscale
                && dres <= self.tol * dscale
                && gap <= self.tol * oscale
                && (f_p - f_d).abs() <= self.tol * oscale
            {
                status = QpStatus::Solved;
                break;
            }
            // ---- Infeasibility certificates: iterates and last step.
            let zc = std::mem::take(&mut self.z);
            let pinf = self.primal_certificate(p, &zc);
            self.z = zc;
            if pinf {
                status = QpStatus::PrimalInfeasible;
                break;
            }
            if have_step {
                let dz = std::mem::take(&mut self.dz);
                let pinf = self.primal_certificate(p, &dz);
                self.dz = dz;
                if pinf {
                    self.z.copy_from_slice(&self.dz);
                    status = QpStatus::PrimalInfeasible;
                    break;
                }
                let dx = std::mem::take(&mut self.dx);
                let dinf = self.dual_certificate(p, &dx);
                self.dx = dx;
                if dinf {
                    self.x.copy_from_slice(&self.dx);
                    status = QpStatus::DualInfeasible;
                    break;
                }
            }
            let xc = std::mem::take(&mut self.x);
            let dinf = self.dual_certificate(p, &xc);
            self.x = xc;
            if dinf {
                status = QpStatus::DualInfeasible;
                break;
            }
            if it >= self.max_iter {
                break;
            }
            if let Some(limit) = self.time_limit {
                if start.elapsed() >= limit {
                    status = QpStatus::TimeLimit;
                    break;
                }
            }
            // ---- Predictor.
            for r in 0..m {
                self.w[r] = if self.kind[r] == INEQ {
                    self.z[r] / self.s[r]
                } else {
                    w_eq
                };
            }
            self.assemble();
            if !self.factor() {
                status = QpStatus::NumericalError;
                break;
            }
            for r in 0..m {
                self.rc[r] = self.s[r] * self.z[r];
            }
            self.direction();
            let a_aff = max_step(&self.kind, &self.s, &self.ds)
                .min(max_step(&self.kind, &self.z, &self.dz));
            let mut mu_aff = 0.0;
            for r in 0..m {
                if self.kind[r] == INEQ {
                    mu_aff += (self.s[r] + a_aff * self.ds[r]) * (self.z[r] + a_aff * self.dz[r]);
                }
            }
            mu_aff /= m_ineq;
            let sigma = if mu > 0.0 {
                (mu_aff / mu).powi(3).clamp(0.0, 1.0)
            } else {
                0.0
            };
            std::mem::swap(&mut self.ds_aff, &mut self.ds);
            std::mem::swap(&mut self.dz_aff, &mut self.dz);
            // ---- Corrector.
            for r in 0..m {
                self.rc[r] = if self.kind[r] == INEQ {
                    self.s[r] * self.z[r] + self.ds_aff[r] * self.dz_aff[r] - sigma * mu
                } else {
                    0.0
                };
            }
            self.direction();
            let alpha = (0.99
                * max_step(&self.kind, &self.s, &self.ds)
                    .min(max_step(&self.kind, &self.z, &self.dz)))
            .min(1.0);
            for i in 0..n {
                self.x[i] += alpha * self.dx[i];
            }
            for r in 0..m {
                self.s[r] += alpha * self.ds[r];
                self.z[r] += alpha * self.dz[r];
                if self.kind[r] == INEQ {
                    self.s[r] = self.s[r].max(1e-300);
                    self.z[r] = self.z[r].max(1e-300);
                }
            }
            have_step = true;
            it += 1;
        }
        match status {
            QpStatus::PrimalInfeasible => {
                let s = norm_inf(&self.z);
                if s > 0.0 {
                    self.z.iter_mut().for_each(|v| *v /= s);
                }
            }
            QpStatus::DualInfeasible => {
                let s = norm_inf(&self.x);
                if s > 0.0 {
                    self.x.iter_mut().for_each(|v| *v /= s);
                }
            }
            _ => {}
        }
        x.copy_from_slice(&self.x);
        z.copy_from_slice(&self.z);
        Ok(QpInfo {
            status,
            iterations: it,
        })
    }
}
