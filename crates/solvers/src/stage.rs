//! `StageIpm`: a primal-dual interior-point QP backend that exploits the
//! stage (optimal-control) structure the planner declares in
//! [`QpProblem::stages`].
//!
//! # Problem and structure
//!
//! `min ½xᵀPx + qᵀx  s.t.  Ax + s = b,  s ∈ K`, `K` a product of `Zero` and
//! `Nonnegative` cones; multipliers satisfy `Px + q + Aᵀz = 0`. The variables
//! are `N` stages of `nx` (node-major) followed by `g` globals. [`setup`]
//! checks that every entry of `P` (upper triangle) and every row of `A`
//! couples stages at most `reach` apart (globals anywhere) and returns a
//! [`QpError::Setup`] naming the offending entry or row otherwise; a
//! second-order cone is [`QpError::UnsupportedCone`].
//!
//! # Algorithm
//!
//! Mehrotra predictor-corrector on the normal equations: `s` and `z` are
//! eliminated, leaving `(P + AᵀDA + δI) dx = r` with `D = Z S⁻¹` on
//! inequality rows; one factorization per iteration serves the predictor
//! and the corrector.
//!
//! **Storage and factorization.** The normal matrix is assembled directly
//! into stage-banded row storage with a global border: row `i` stores
//! columns `first(i) … i` contiguously, `first(i)` the first structural
//! nonzero of row `i` of `P + AᵀA` (computed at setup from the patterns).
//! For a stage row `first(i)` lies at most `reach` stages back, so the stage
//! part lies inside the block band of half-bandwidth `reach` (blocks
//! `nx × nx`); structurally zero leading columns inside the band are not
//! stored. A global row is a border row reaching back to the first stage it
//! couples to (an arrowhead). A row-envelope (profile) Cholesky has no fill
//! outside this envelope, so the same storage holds the factor: the stage
//! band is factored as a banded Cholesky and the border rows become the rows
//! of the globals' Schur complement — the "factor the band, then a small
//! Schur complement" scheme, in one loop.
//!
//! Why the envelope rather than dense `nx × nx` blocks: the acceleration
//! stencil's off-diagonal blocks are diagonal, so the paper problem
//! (`T = 20`, `nx = 6`, reach 2) has element bandwidth `2·nx = 12`, not
//! `3·nx − 1 = 17`: the envelope factor costs about 9.4k multiply-adds per
//! iteration against about 15k for the dense block band, and its forward and
//! backward solves 1.6k each against 2.2k. (Measured, the factor is about
//! 72k instructions: the overhead per entry, not the flops, dominates;
//! dense fixed-size block kernels would be the way to cut it further.)
//!
//! **Assembly** exploits the row types found at setup: a row with one
//! nonzero (a bound) adds `d·a²` to one diagonal entry; a row with two
//! (rate limits, the linearized curvature polygon) adds three products at
//! precomputed storage positions; other rows add their `½k(k+1)` products
//! at precomputed positions. `P` is scattered into the storage once per
//! solve and copied each iteration. The products with `A` use the same row
//! classes; equality rows are ordered first internally so that every loop
//! over inequality rows runs over one contiguous slice.
//!
//! # Documented choices
//!
//! * **Equality rows** (`Zero` cones) are a regularized block: `s = 0`, `z`
//!   free, weight `D = 1/(δ_eq‖a_r‖²)` with `δ_eq = 1e-10·(1 + ‖P‖∞)`
//!   (relative to the row's norm, so badly scaled rows are held as firmly).
//!   The primal residual of these rows is recomputed exactly every
//!   iteration, so the regularization only perturbs the Newton step (an
//!   inexact Newton method), not the solution.
//! * **Regularization**: a static `δ = 1e-12·(1 + ‖P‖∞)` on every diagonal
//!   of the normal matrix before factoring (fixed for the solve, relative to
//!   the cost scale; a regularization relative to each diagonal entry was
//!   tried and rejected: on rows with huge weights `z/s` it perturbs the
//!   step in the free directions of the same variables). Where a pivot is
//!   not positive and finite, δ is raised a hundredfold and the weights
//!   `z/s` are capped at `1e14·(1 + ‖P‖∞)` (then ×1e-2 per retry), up to
//!   three times: late in a solve a few pairs can run off-centre (`s` near
//!   1e-14 with `z` near 1e6 while `μ` is 1e-2; seen on the terminal rows of
//!   fast closed-loop windows), and weights near 1e20 leave the normal
//!   matrix beyond double precision. Both only make the Newton step
//!   inexact: the residuals are recomputed exactly every iteration. A pivot
//!   that still breaks down ends the solve with
//!   [`QpStatus::NumericalError`] — or [`QpStatus::AlmostSolved`] when the
//!   present iterate meets the tolerances ×1e3 (at most 1e-6, and at least
//!   the tolerance itself); it is never replaced.
//! * **Centring**: Mehrotra's `σ = (μ_aff/μ)³`, with the target `σμ` kept
//!   above a tenth of the complementarity the tolerance asks for: driving
//!   `s∘z` further only inflates `z/s` and the rounding error of the step.
//!   Step `0.99·α_max` for primal and dual together.
//! * **Start**: cold — `x` from `(P + AᵀWA + δI)x = −q + AᵀWb` (`W = 1` on
//!   inequality rows), `s = b − Ax` and `z = −s` shifted into the interior
//!   (CVXOPT's rule). Warm — `x` and `z` given, `s = b − Ax`; used only
//!   when the warm point's relative primal infeasibility and dual residual
//!   are both ≤ 0.2 (`WARM_MAX_RESIDUAL`; otherwise the solve starts cold:
//!   a point far from the path costs more iterations than the cold start),
//!   and given up for the cold start, with δ reset, after `WARM_GIVE_UP` =
//!   15 iterations without convergence (the iterations count on). Then each
//!   pair is raised to `s·z ≥ μ₀` with
//!   `μ₀ = max(θ_s·θ_z, Σ|s₀|·z_w / m)`, `θ_s = 1e-6·(1 + ‖b‖∞)`,
//!   `θ_z = 1e-6·(1 + ‖q‖∞)/(1 + ‖b‖∞)`, by raising the relatively smaller
//!   of the two: active rows keep their multiplier and get a small slack,
//!   inactive rows keep their slack and get a small multiplier, so the path
//!   re-centres without losing the active set.
//! * **Termination** (`ε = tolerance`, default 1e-9; `max_iter` default 50;
//!   `time_limit` checked once per iteration):
//!   `‖Ax + s − b‖∞ ≤ ε(1 + max(‖b‖∞, ‖Ax‖∞, ‖s‖∞))`,
//!   `‖Px + q + Aᵀz‖∞ ≤ ε(1 + max(‖q‖∞, ‖Px‖∞, ‖Aᵀz‖∞))`,
//!   `sᵀz ≤ ε(1 + min(|f_p|, |f_d|))` and `|f_p − f_d| ≤ ε(1 + min(|f_p|, |f_d|))`
//!   — `Solved` only then.
//! * **Infeasibility** (certificates checked on the iterates and on the
//!   last step, `ε_inf = 1e-8` whatever the tolerance): primal infeasible when `y`
//!   (= `z` or `dz`) has `y ∈ K*`, `bᵀy < 0` and `‖Aᵀy‖∞ ≤ ε_inf·(−bᵀy)` —
//!   this proves no feasible point has `‖x‖₁ < 1/ε_inf`; dual infeasible
//!   (unbounded) when `v` (= `dx` or `x`) has `qᵀv < 0`,
//!   `‖Pv‖∞ ≤ ε_inf(−qᵀv)`, `(Av)ᵢ ≤ ε_inf(−qᵀv)` on inequality rows and
//!   `|(Av)ᵢ| ≤ ε_inf(−qᵀv)` on equality rows — this proves no optimal pair
//!   with `‖x‖₁ + ‖z‖₁ < 1/ε_inf` exists. The certificate is returned
//!   normalized to unit ∞-norm in `z` (primal) or `x` (dual).
//!
//! Every buffer is allocated in `setup`; `solve` allocates nothing (a
//! counting-allocator test checks it). The hot loops index through `u32`
//! index lists validated at setup without bounds checks (`unsafe`, with the
//! invariants stated at each block).
//!
//! [`setup`]: QpSolver::setup

// Index loops follow the maths (several arrays indexed by one row or column).
#![allow(clippy::needless_range_loop)]

use sinew_core::qp::{
    max_of, Cone, QpCapabilities, QpError, QpInfo, QpProblem, QpSettings, QpSolver, QpStatus,
};
use std::time::{Duration, Instant};

/// Row-kind tag: an inequality (`Nonnegative`) row.
const INEQ: u8 = 0;
/// Row-kind tag: an equality (`Zero`) row.
const EQ: u8 = 1;
/// A warm start whose relative primal infeasibility or dual residual exceeds
/// this is not used (the solve starts cold): a start far from the path
/// costs more iterations than the cold start. (0.05 until 2026-12-20: the
/// bench's loop on a target 10 m away, whose shifted multipliers leave a
/// relative dual residual of 0.1–0.85, then started 17–35-iteration cold
/// solves: 0.2 takes 41 % fewer instructions there, the reachable loops
/// and the closed loop unchanged; 0.5 and 1 also made the replayed
/// closed-loop QPs 15–30 % longer.)
const WARM_MAX_RESIDUAL: f64 = 0.2;
/// Interior-point iterations after which a warm-started solve that has not
/// converged starts again from the cold point: a warm point on the wrong
/// side of the central path can take longer than no warm start at all
/// (a closed-loop RTI window of `paper.toml`'s vertical-plane: 69
/// iterations warm, 12 cold, so it ended at the 50-iteration cap far from
/// feasible). A cold solve of the planner's QPs takes 4–21 iterations.
/// Replayed closed-loop windows (circle-yz seeds 1 and 3, circle-xy seed
/// 17, T_w = 30 circle-yz and vertical-plane), QP iterations without the
/// restart / with it after 25 / after 15: 16 543 / 16 663 / 16 068 in all,
/// QPs ending at the cap 17 / 3 / 1, the SQP iterations within ±7 of 6 359.
const WARM_GIVE_UP: u32 = 15;
/// Reduced tolerances (a multiple of the tolerance) for
/// [`QpStatus::AlmostSolved`] when the factorization breaks down late.
const REDUCED: f64 = 1e3;
/// Relative floor of warm-started slacks and multipliers (see the module docs).
const WARM_FLOOR: f64 = 1e-6;
/// Times the regularization is raised (×100 each) when a factorization
/// breaks down, before the solve ends with [`QpStatus::NumericalError`] (or
/// [`QpStatus::AlmostSolved`], see the module docs).
const DELTA_RAISES: usize = 3;
/// A warm multiplier above this (relative to `1 + ‖z_w‖∞`) marks its row
/// active for [`StageIpm::active_set_step`].
const ACTIVE_Z: f64 = 1e-9;
/// Factorizations (active-set rounds) of [`StageIpm::active_set_step`]
/// before it gives up and the interior-point iterations run. (On the bench
/// circle, 2000 steps: 3 rounds left 116 of 3098 QPs to the interior
/// point, 6 left 41; rounds 4–8 cost about one interior-point iteration
/// each, where the fallback took 4–28. Since 2026-12-21 a round changes
/// one row only once the count of wrong rows stops falling (see
/// `ACTIVE_PATIENCE`), so a run of rows settles in more rounds: callgrind,
/// the T_w = 40 bench loop, 300 RTI steps, 652.0M → 588.7M instructions
/// with 16 rounds (24: 606M), T_w = 20 and the converged loops within
/// 1 %.)
const ACTIVE_ROUNDS: usize = 16;
/// Active-set rounds without a new fewest count of rows on the wrong side
/// after which [`StageIpm::active_set_step`] changes one row per round
/// instead of all of them (see `active_set_rounds`). (T_w = 40 bench loop,
/// 300 RTI steps: 588.7M instructions with 1, 600.2M with 2, 603.2M with 3.)
const ACTIVE_PATIENCE: u32 = 1;
/// The active-set step gives up after its second round when more than this
/// fraction of the inequality rows (and more than [`ACTIVE_GIVE_UP_MIN`])
/// still has the wrong sign: block pivoting from so poor a guess (the first
/// QPs of a cold start, a jump of the targets) does not settle within
/// [`ACTIVE_ROUNDS`] on the planner's QPs, and the interior point then
/// started after up to 16 wasted factorizations. Measured in `step_timing`
/// (stage; wrong rows after the first and second round): the attempts that
/// settled had at most 21 → 5 of 628 (T_w = 20) and 57 → 26 of 1256
/// (T_w = 40, cold); every one with more than 62 / 125 wrong rows after
/// its first round failed, with 98–226 / 171–387 still wrong after its
/// second. (A separable QP's many wrong rows all flip right in one round:
/// the second round's count, not the first's, is the test.) Cold loop at
/// T_w = 20: 439.6M → 383.5M instructions per 40 steps, the plans
/// bit-identical.
const ACTIVE_GIVE_UP: f64 = 0.1;
/// ... and more than this many rows (a small QP's few wrong rows are a
/// large fraction, and settle in a round or two).
const ACTIVE_GIVE_UP_MIN: usize = 32;
/// Most method-of-multipliers sweeps of [`StageIpm::active_set_step`] per
/// round (each one back-solve with the same factor; the error falls by
/// about `δ_eq‖P‖` per sweep). A round stops sweeping once its active rows
/// are met to 1e-3 of the tolerance (their test is at the tolerance; the
/// dual residual after any sweep is `−δx`, see `active_set_rounds`): 801
/// sweeps in 447 rounds on the T_w = 20 RTI bench loop, 942 when they
/// went on to 1e-15.
const ACTIVE_SWEEPS: usize = 3;
/// Proximal sweeps of the active-set step (see `active_set_rounds`) when
/// its point misses the termination test.
const ACTIVE_REFINES: usize = 2;
/// Threshold of the infeasibility certificates (independent of the
/// tolerance, so a loose tolerance does not make them easier to claim).
const TOL_INF: f64 = 1e-8;

/// Norms of an iterate's residuals and the scales of the termination test
/// (see the module docs), from [`StageIpm::residuals`].
#[derive(Debug, Clone, Copy)]
struct Residuals {
    /// `‖Ax + s − b‖∞`, `‖Px + q + Aᵀz‖∞`, `sᵀz` (inequality rows).
    pres: f64,
    dres: f64,
    gap: f64,
    /// Primal and dual objectives.
    f_p: f64,
    f_d: f64,
    /// `qᵀx`, `bᵀz`, `‖Aᵀz‖∞` (for the infeasibility certificates).
    qx: f64,
    bz: f64,
    atzn: f64,
    pscale: f64,
    dscale: f64,
    oscale: f64,
}

impl Residuals {
    /// The termination test at tolerance `tol`.
    fn meet(&self, tol: f64) -> bool {
        self.pres <= tol * self.pscale
            && self.dres <= tol * self.dscale
            && self.gap <= tol * self.oscale
            && (self.f_p - self.f_d).abs() <= tol * self.oscale
    }
}

/// Rows of `A` grouped by their number of nonzeros, in the solver's internal
/// row order (equality rows first, then inequality rows). Row indices are
/// internal; `src` indexes `A.nzval`; `tgt` are normal-matrix storage indices.
#[derive(Default, Debug, Clone)]
struct Rows {
    /// Dimensions the indices are bounded by: rows, columns, storage.
    nrows: usize,
    ncols: usize,
    hlen: usize,
    /// Rows without entries.
    empty: Vec<u32>,
    /// One nonzero (bounds): row, column, value, source, diagonal target.
    one_row: Vec<u32>,
    one_col: Vec<u32>,
    one_val: Vec<f64>,
    one_src: Vec<u32>,
    one_tgt: Vec<u32>,
    /// Two nonzeros (rate limits, linearized norms): targets are the two
    /// diagonals and the off-diagonal.
    two_row: Vec<u32>,
    two_col: Vec<[u32; 2]>,
    two_val: Vec<[f64; 2]>,
    two_src: Vec<[u32; 2]>,
    two_tgt: Vec<[u32; 3]>,
    /// More nonzeros: CSR, and `½k(k+1)` targets per row.
    gen_row: Vec<u32>,
    gen_ptr: Vec<u32>,
    gen_col: Vec<u32>,
    gen_val: Vec<f64>,
    gen_src: Vec<u32>,
    gen_tptr: Vec<u32>,
    gen_tgt: Vec<u32>,
    /// Where each row is: its group (`LOC_*`) in the top two bits, its
    /// index in the group below.
    loc: Vec<u32>,
}

/// One row's entries (see [`Rows::row`]): columns, values and, for the
/// normal matrix, storage targets (`½k(k+1)` for a general row, as in
/// `add_normal`).
enum RowRef<'a> {
    Empty,
    One {
        col: u32,
        val: f64,
        tgt: u32,
    },
    Two {
        col: [u32; 2],
        val: [f64; 2],
        tgt: [u32; 3],
    },
    Gen {
        col: &'a [u32],
        val: &'a [f64],
        tgt: &'a [u32],
    },
}

/// Row groups of [`Rows::loc`].
const LOC_EMPTY: u32 = 0;
const LOC_ONE: u32 = 1;
const LOC_TWO: u32 = 2;
const LOC_GEN: u32 = 3;
const LOC_SHIFT: u32 = 30;
const LOC_INDEX: u32 = (1 << LOC_SHIFT) - 1;

impl Rows {
    #[cfg(test)]
    fn load(&mut self, nz: &[f64]) {
        for (v, &k) in self.one_val.iter_mut().zip(&self.one_src) {
            *v = nz[k as usize];
        }
        for (v, k) in self.two_val.iter_mut().zip(&self.two_src) {
            *v = [nz[k[0] as usize], nz[k[1] as usize]];
        }
        for (v, &k) in self.gen_val.iter_mut().zip(&self.gen_src) {
            *v = nz[k as usize];
        }
    }

    /// `out = A x`.
    fn mul(&self, x: &[f64], out: &mut [f64]) {
        assert!(x.len() >= self.ncols && out.len() >= self.nrows);
        // SAFETY (all unchecked accesses of `Rows`): every row index is
        // < `nrows`, every column index < `ncols` and every storage target
        // < `hlen` by construction in `setup`; the asserts check the slices.
        unsafe {
            for &r in &self.empty {
                *out.get_unchecked_mut(r as usize) = 0.0;
            }
            for ((&r, &c), &v) in self.one_row.iter().zip(&self.one_col).zip(&self.one_val) {
                *out.get_unchecked_mut(r as usize) = v * *x.get_unchecked(c as usize);
            }
            for ((&r, c), v) in self.two_row.iter().zip(&self.two_col).zip(&self.two_val) {
                *out.get_unchecked_mut(r as usize) =
                    v[0] * *x.get_unchecked(c[0] as usize) + v[1] * *x.get_unchecked(c[1] as usize);
            }
            for (g, &r) in self.gen_row.iter().enumerate() {
                let (a, b) = (self.gen_ptr[g] as usize, self.gen_ptr[g + 1] as usize);
                let mut acc = 0.0;
                for (&c, &v) in self.gen_col[a..b].iter().zip(&self.gen_val[a..b]) {
                    acc += v * *x.get_unchecked(c as usize);
                }
                *out.get_unchecked_mut(r as usize) = acc;
            }
        }
    }

    /// [`load`](Self::load) the values and write `out[r] = ‖a_r‖²` for
    /// every row, in one pass.
    fn load_with_norms(&mut self, nz: &[f64], out: &mut [f64]) {
        assert!(out.len() >= self.nrows);
        for &r in &self.empty {
            out[r as usize] = 0.0;
        }
        // SAFETY: row indices < `nrows` (see `mul`).
        unsafe {
            for ((v, &k), &r) in self
                .one_val
                .iter_mut()
                .zip(&self.one_src)
                .zip(&self.one_row)
            {
                *v = nz[k as usize];
                *out.get_unchecked_mut(r as usize) = *v * *v;
            }
            for ((v, k), &r) in self
                .two_val
                .iter_mut()
                .zip(&self.two_src)
                .zip(&self.two_row)
            {
                *v = [nz[k[0] as usize], nz[k[1] as usize]];
                *out.get_unchecked_mut(r as usize) = v[0] * v[0] + v[1] * v[1];
            }
        }
        for (v, &k) in self.gen_val.iter_mut().zip(&self.gen_src) {
            *v = nz[k as usize];
        }
        for (g, &r) in self.gen_row.iter().enumerate() {
            let (a, b) = (self.gen_ptr[g] as usize, self.gen_ptr[g + 1] as usize);
            out[r as usize] = self.gen_val[a..b].iter().map(|v| v * v).sum();
        }
    }

    /// `out = Aᵀ y` where `y` is zero off a few rows (the active set's
    /// multipliers): the same sums, in the same order, as
    /// [`mul_t`](Self::mul_t), the zero rows skipped (up to the sign of a
    /// zero entry of `out`).
    fn mul_t_sparse(&self, y: &[f64], out: &mut [f64]) {
        assert!(y.len() >= self.nrows && out.len() >= self.ncols);
        out.fill(0.0);
        // SAFETY: see `mul`.
        unsafe {
            for ((&r, &c), &v) in self.one_row.iter().zip(&self.one_col).zip(&self.one_val) {
                let yr = *y.get_unchecked(r as usize);
                if yr != 0.0 {
                    *out.get_unchecked_mut(c as usize) += v * yr;
                }
            }
            for ((&r, c), v) in self.two_row.iter().zip(&self.two_col).zip(&self.two_val) {
                let yr = *y.get_unchecked(r as usize);
                if yr != 0.0 {
                    *out.get_unchecked_mut(c[0] as usize) += v[0] * yr;
                    *out.get_unchecked_mut(c[1] as usize) += v[1] * yr;
                }
            }
            for (g, &r) in self.gen_row.iter().enumerate() {
                let yr = *y.get_unchecked(r as usize);
                if yr == 0.0 {
                    continue;
                }
                let (a, b) = (self.gen_ptr[g] as usize, self.gen_ptr[g + 1] as usize);
                for (&c, &v) in self.gen_col[a..b].iter().zip(&self.gen_val[a..b]) {
                    *out.get_unchecked_mut(c as usize) += v * yr;
                }
            }
        }
    }

    /// `out = Aᵀ y`.
    fn mul_t(&self, y: &[f64], out: &mut [f64]) {
        assert!(y.len() >= self.nrows && out.len() >= self.ncols);
        out.fill(0.0);
        // SAFETY: see `mul`.
        unsafe {
            for ((&r, &c), &v) in self.one_row.iter().zip(&self.one_col).zip(&self.one_val) {
                *out.get_unchecked_mut(c as usize) += v * *y.get_unchecked(r as usize);
            }
            for ((&r, c), v) in self.two_row.iter().zip(&self.two_col).zip(&self.two_val) {
                let yr = *y.get_unchecked(r as usize);
                *out.get_unchecked_mut(c[0] as usize) += v[0] * yr;
                *out.get_unchecked_mut(c[1] as usize) += v[1] * yr;
            }
            for (g, &r) in self.gen_row.iter().enumerate() {
                let yr = *y.get_unchecked(r as usize);
                let (a, b) = (self.gen_ptr[g] as usize, self.gen_ptr[g + 1] as usize);
                for (&c, &v) in self.gen_col[a..b].iter().zip(&self.gen_val[a..b]) {
                    *out.get_unchecked_mut(c as usize) += v * yr;
                }
            }
        }
    }

    /// Row `r`'s entries, located through `loc`.
    #[inline(always)]
    fn row(&self, r: u32) -> RowRef<'_> {
        let l = self.loc[r as usize];
        let g = (l & LOC_INDEX) as usize;
        match l >> LOC_SHIFT {
            LOC_ONE => RowRef::One {
                col: self.one_col[g],
                val: self.one_val[g],
                tgt: self.one_tgt[g],
            },
            LOC_TWO => RowRef::Two {
                col: self.two_col[g],
                val: self.two_val[g],
                tgt: self.two_tgt[g],
            },
            LOC_GEN => {
                let (a, b) = (self.gen_ptr[g] as usize, self.gen_ptr[g + 1] as usize);
                let (ta, tb) = (self.gen_tptr[g] as usize, self.gen_tptr[g + 1] as usize);
                RowRef::Gen {
                    col: &self.gen_col[a..b],
                    val: &self.gen_val[a..b],
                    tgt: &self.gen_tgt[ta..tb],
                }
            }
            _ => RowRef::Empty,
        }
    }

    /// `out[r] = a_r·x` for the rows `rows` only (others untouched).
    fn mul_subset(&self, rows: &[u32], x: &[f64], out: &mut [f64]) {
        for &r in rows {
            out[r as usize] = match self.row(r) {
                RowRef::Empty => 0.0,
                RowRef::One { col, val, .. } => val * x[col as usize],
                RowRef::Two { col, val, .. } => {
                    val[0] * x[col[0] as usize] + val[1] * x[col[1] as usize]
                }
                RowRef::Gen { col, val, .. } => {
                    col.iter().zip(val).map(|(&c, v)| v * x[c as usize]).sum()
                }
            };
        }
    }

    /// `out = Σ_{r ∈ rows} a_r y_r` (`Aᵀ y` with `y` zero off `rows`).
    fn mul_t_subset(&self, rows: &[u32], y: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for &r in rows {
            let yr = y[r as usize];
            match self.row(r) {
                RowRef::Empty => {}
                RowRef::One { col, val, .. } => out[col as usize] += val * yr,
                RowRef::Two { col, val, .. } => {
                    out[col[0] as usize] += val[0] * yr;
                    out[col[1] as usize] += val[1] * yr;
                }
                RowRef::Gen { col, val, .. } => {
                    for (&c, v) in col.iter().zip(val) {
                        out[c as usize] += v * yr;
                    }
                }
            }
        }
    }

    /// `h += Σ_{r ∈ rows} w_r a_r a_rᵀ` (`Aᵀ diag(w) A` with `w` zero off
    /// `rows`).
    fn add_normal_subset(&self, rows: &[u32], w: &[f64], h: &mut [f64]) {
        for &r in rows {
            let wr = w[r as usize];
            match self.row(r) {
                RowRef::Empty => {}
                RowRef::One { val, tgt, .. } => h[tgt as usize] += wr * val * val,
                RowRef::Two { val, tgt, .. } => {
                    let w0 = wr * val[0];
                    h[tgt[0] as usize] += w0 * val[0];
                    h[tgt[1] as usize] += wr * val[1] * val[1];
                    h[tgt[2] as usize] += w0 * val[1];
                }
                RowRef::Gen { val, tgt, .. } => {
                    let mut t = tgt.iter();
                    for (k, &vk) in val.iter().enumerate() {
                        let wk = wr * vk;
                        for (&vl, &tg) in val[..=k].iter().zip(&mut t) {
                            h[tg as usize] += wk * vl;
                        }
                    }
                }
            }
        }
    }

    /// `h += Aᵀ diag(w) A` at the precomputed storage positions.
    fn add_normal(&self, w: &[f64], h: &mut [f64]) {
        assert!(w.len() >= self.nrows && h.len() >= self.hlen);
        // SAFETY: see `mul`.
        unsafe {
            for ((&r, &t), &v) in self.one_row.iter().zip(&self.one_tgt).zip(&self.one_val) {
                *h.get_unchecked_mut(t as usize) += *w.get_unchecked(r as usize) * v * v;
            }
            for ((&r, t), v) in self.two_row.iter().zip(&self.two_tgt).zip(&self.two_val) {
                let wr = *w.get_unchecked(r as usize);
                let w0 = wr * v[0];
                *h.get_unchecked_mut(t[0] as usize) += w0 * v[0];
                *h.get_unchecked_mut(t[1] as usize) += wr * v[1] * v[1];
                *h.get_unchecked_mut(t[2] as usize) += w0 * v[1];
            }
            for (g, &r) in self.gen_row.iter().enumerate() {
                let (a, b) = (self.gen_ptr[g] as usize, self.gen_ptr[g + 1] as usize);
                let vals = &self.gen_val[a..b];
                let tg = &self.gen_tgt[self.gen_tptr[g] as usize..self.gen_tptr[g + 1] as usize];
                let wr = *w.get_unchecked(r as usize);
                let mut t = 0;
                for (k, &vk) in vals.iter().enumerate() {
                    let wk = wr * vk;
                    for &vl in &vals[..=k] {
                        *h.get_unchecked_mut(*tg.get_unchecked(t) as usize) += wk * vl;
                        t += 1;
                    }
                }
            }
        }
    }
}

/// A stage-structured primal-dual interior-point backend (see the module
/// documentation).
#[derive(Default, Debug, Clone)]
pub struct StageIpm {
    ready: bool,
    n: usize,
    m: usize,
    /// Equality rows come first internally: rows `0..me` are equalities.
    me: usize,
    nnz_p: usize,
    nnz_a: usize,
    /// Internal row → problem row.
    perm: Vec<u32>,
    rows: Rows,
    /// Storage index of each P entry.
    ptgt: Vec<u32>,
    /// `P` with both triangles, row-wise: pointers, columns, source entry
    /// in `P.nzval`, values (loaded per solve).
    psym_ptr: Vec<u32>,
    psym_col: Vec<u32>,
    psym_src: Vec<u32>,
    psym_val: Vec<f64>,
    /// Envelope: first column of each matrix row, and the storage base
    /// (so that entry `(i, j)` is at `base(i) + j`).
    first: Vec<u32>,
    base: Vec<usize>,
    /// Storage index of each diagonal.
    diag: Vec<u32>,
    /// `P` scattered into the envelope storage (once per solve).
    hp: Vec<f64>,
    /// Normal matrix, then its Cholesky factor.
    h: Vec<f64>,
    /// Reciprocal diagonal of the factor.
    inv_diag: Vec<f64>,
    /// Stage bandwidth `B` of the envelope (largest `i − first(i)` over the
    /// rows within it), the rows beyond it (border rows, ascending), and a
    /// gather buffer of `B + 1` entries for the right-looking factor.
    band: usize,
    /// Rows `0 … band_rows − 1` are stored as uniform band rows.
    band_rows: usize,
    border: Vec<u32>,
    col: Vec<f64>,
    // Iterates and work vectors (rows in internal order).
    b: Vec<f64>,
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
    dx: Vec<f64>,
    ds: Vec<f64>,
    dz: Vec<f64>,
    adx: Vec<f64>,
    rd: Vec<f64>,
    rp: Vec<f64>,
    w: Vec<f64>,
    inv_s: Vec<f64>,
    inv_z: Vec<f64>,
    /// `‖P‖∞` of the present solve.
    pnorm: f64,
    e: Vec<f64>,
    rhs: Vec<f64>,
    tmp_m: Vec<f64>,
    /// `‖a_r‖²` per row (this solve; the equality rows' and the active-set
    /// step's weights).
    row_norm2: Vec<f64>,
    /// The active-set step's rows (equality and active rows, internal
    /// indices; capacity `m`).
    act: Vec<u32>,
    px: Vec<f64>,
    atz: Vec<f64>,
    ax: Vec<f64>,
    tmp_n: Vec<f64>,
    // Settings.
    max_iter: u32,
    tol: f64,
    tol_inf: f64,
    time_limit: Option<Duration>,
    /// Factorizations of the last solve's active-set step, if it solved
    /// the QP (`None`: the interior-point iterations ran, or no solve yet).
    last_rounds: Option<u32>,
    /// Static regularization of the normal matrix (this solve).
    delta: f64,
    /// Weight of each equality row (this solve): `1/(δ_eq‖a_r‖²)`.
    w_eq: Vec<f64>,
}

fn setup_err(msg: String) -> QpError {
    QpError::Setup(format!("StageIpm: {msg}"))
}

/// `max(a, b)` as one instruction (a NaN `b` is dropped; callers test NaN
/// separately).
#[inline]
fn fmax(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// `‖v‖∞` (NaN entries dropped: callers test finiteness separately), in
/// four independent lanes (see [`max_of`]).
#[inline]
fn norm_inf(v: &[f64]) -> f64 {
    max_of(v, f64::abs)
}

/// Whether every entry is finite, without a branch per entry (`0·x` is ±0
/// for a finite `x` and NaN otherwise; four independent lanes).
#[inline]
fn all_finite(v: &[f64]) -> bool {
    let mut acc = [0.0_f64; 4];
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..4 {
            acc[k] += c[k] * 0.0;
        }
    }
    let mut t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for x in rest {
        t += x * 0.0;
    }
    t == 0.0
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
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

/// Pivots `j0 … j1 − 1` of the right-looking Cholesky on uniform band
/// storage with bandwidth `B` (entry `(i, k)` at `(i + 1)·B + k`, row `i`
/// holding columns `i − B … i`; slots left of a row's envelope hold zeros
/// and stay zero). Returns the next pivot, or `Err` at a pivot that is not
/// positive and finite.
///
/// # Safety
/// `h` holds at least `(j1 + B)·(B + 1)` entries in that layout and `inv`
/// at least `j1`.
#[inline(always)]
unsafe fn band_kernel<const B: usize>(
    h: *mut f64,
    inv: *mut f64,
    j0: usize,
    j1: usize,
    border: Border<'_>,
) -> Result<usize, ()> {
    let mut col = [0.0_f64; B];
    for j in j0..j1 {
        // p → (j, j); (j + off, j + c) is at p + off·B + c.
        let p = h.add((j + 1) * B + j);
        let piv = *p;
        if !(piv > 0.0 && piv.is_finite()) {
            return Err(());
        }
        let l = piv.sqrt();
        *p = l;
        let r = 1.0 / l;
        *inv.add(j) = r;
        // (Exclusive ranges: `a..=b` loops do not unroll as well.)
        for k in 0..B {
            let e = p.add((k + 1) * B);
            let v = *e * r;
            *e = v;
            col[k] = v;
        }
        for k in 0..B {
            let li = col[k];
            // Row j + k + 1, columns j + 1 … j + k + 1.
            let row = p.add((k + 1) * B + 1);
            for c in 0..k + 1 {
                *row.add(c) -= li * col[c];
            }
        }
        border.update(h, j, r, &col);
    }
    Ok(j1)
}

/// Forward substitution `y_i = (y_i − Σ_k L[i][i−k]·y_{i−k}) / L[i][i]` over
/// uniform band rows `i0 … i1 − 1` (`i0 ≥ B`; layout of [`band_kernel`]),
/// the dot product in four independent chains.
///
/// # Safety
/// Rows `i0 … i1 − 1` are uniform band rows of `h`; `y` and `inv` hold at
/// least `i1` entries.
#[inline(always)]
unsafe fn band_forward<const B: usize>(
    h: *const f64,
    inv: *const f64,
    y: *mut f64,
    i0: usize,
    i1: usize,
) {
    for i in i0..i1 {
        // Row i's columns i − B … i − 1 start at i·(B + 1).
        let row = h.add(i * (B + 1));
        let yb = y.add(i - B);
        let mut acc = [0.0_f64; 4];
        for k in 0..B {
            acc[k % 4] += *row.add(k) * *yb.add(k);
        }
        *y.add(i) = (*y.add(i) - ((acc[0] + acc[1]) + (acc[2] + acc[3]))) * *inv.add(i);
    }
}

/// Backward substitution over uniform band rows `i1 − 1 … i0`: `y_i /=
/// L[i][i]`, then `y_{i−B … i−1} −= L[i][i−B … i−1]·y_i` (an axpy).
///
/// # Safety
/// As for [`band_forward`].
#[inline(always)]
unsafe fn band_backward<const B: usize>(
    h: *const f64,
    inv: *const f64,
    y: *mut f64,
    i0: usize,
    i1: usize,
) {
    for i in (i0..i1).rev() {
        let row = h.add(i * (B + 1));
        let yi = *y.add(i) * *inv.add(i);
        *y.add(i) = yi;
        let yb = y.add(i - B);
        for k in 0..B {
            *yb.add(k) -= *row.add(k) * yi;
        }
    }
}

/// The border rows of the envelope (all after the pivots' band rows) and
/// the envelope's layout, for their part of a pivot's update.
#[derive(Clone, Copy)]
struct Border<'a> {
    rows: &'a [u32],
    first: &'a [u32],
    base: &'a [usize],
}

impl Border<'_> {
    /// Pivot `j` (reciprocal pivot `inv`, its band column below the
    /// diagonal in `col`: `col[c − 1] = L[j + c][j]`): scale the border rows'
    /// entries in column `j` and update them.
    ///
    /// Border rows within `j + col.len()` are band rows for this pivot
    /// (updated through `col` by the caller) and are skipped.
    ///
    /// # Safety
    /// Every border row's envelope `first(i) … i` is stored at `base(i) + k`
    /// in `h`.
    #[inline(always)]
    unsafe fn update(&self, h: *mut f64, j: usize, inv: f64, col: &[f64]) {
        let reach = j + col.len();
        for (a, &bi) in self.rows.iter().enumerate() {
            let i = bi as usize;
            if i <= reach || *self.first.get_unchecked(i) as usize > j {
                continue;
            }
            let ri = h.add(*self.base.get_unchecked(i));
            let li = *ri.add(j) * inv;
            *ri.add(j) = li;
            let seg = std::slice::from_raw_parts_mut(ri.add(j + 1), col.len());
            for (x, c) in seg.iter_mut().zip(col) {
                *x -= li * c;
            }
            // Earlier border rows k < i (already scaled for this pivot), then i.
            for &bk in &self.rows[..=a] {
                let k = bk as usize;
                if k <= reach || *self.first.get_unchecked(k) as usize > j {
                    continue;
                }
                let lk = *h.add(*self.base.get_unchecked(k) + j);
                *ri.add(k) -= li * lk;
            }
        }
    }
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

    /// How the last [`solve`](QpSolver::solve) ended: `Some(k)` if the
    /// warm start's active-set step solved it in `k` factorizations,
    /// `None` if the interior-point iterations ran (or nothing was solved
    /// yet). A diagnostic for benchmarks and tests.
    pub fn last_active_set_rounds(&self) -> Option<u32> {
        self.last_rounds
    }

    /// Half-bandwidth of the normal matrix' envelope over the stage rows,
    /// in variables (largest `i − first(i)`), found at setup.
    pub fn stage_bandwidth(&self) -> usize {
        self.first
            .iter()
            .enumerate()
            .take(self.n)
            .map(|(i, &f)| i - f as usize)
            .max()
            .unwrap_or(0)
    }

    /// `h = P + Aᵀ diag(w) A + δI`; `active_only`: over the rows in `act`
    /// alone (the others have weight 0: the active-set step).
    fn assemble(&mut self, active_only: bool) {
        self.h.copy_from_slice(&self.hp);
        if active_only {
            self.rows.add_normal_subset(&self.act, &self.w, &mut self.h);
        } else {
            self.rows.add_normal(&self.w, &mut self.h);
        }
        for &d in &self.diag {
            self.h[d as usize] += self.delta;
        }
    }

    /// [`assemble`](Self::assemble) and [`factor`](Self::factor); where a
    /// pivot breaks down, the regularization δ is raised a hundredfold and
    /// the inequality weights capped (see the module docs), and the matrix
    /// refactored, up to [`DELTA_RAISES`] times (δ stays raised for the rest
    /// of the solve). False when it still breaks down. (`active_only` as in
    /// `assemble`.)
    fn assemble_and_factor(&mut self, active_only: bool) -> bool {
        self.assemble(active_only);
        if self.factor() {
            return true;
        }
        let mut cap = 1e14 * (1.0 + self.pnorm);
        for _ in 0..DELTA_RAISES {
            self.delta *= 100.0;
            for w in &mut self.w[self.me..] {
                *w = w.min(cap);
            }
            cap *= 1e-2;
            self.assemble(active_only);
            if self.factor() {
                return true;
            }
        }
        false
    }

    /// Row-envelope Cholesky in place. False when a pivot is not positive
    /// and finite.
    ///
    /// Row by row: `L[i][j] = (H[i][j] − Σ_c L[i][c]·L[j][c]) / L[j][j]` over
    /// `c ∈ [max(first i, first j), j)`, a dot product of two contiguous
    /// row segments. The entry computed last, `L[i][j−1]`, is kept in a
    /// register and its term added separately: reading it back inside the
    /// (vectorized) dot right after the store would stall on store
    /// forwarding.
    #[cfg(test)]
    fn factor_left(&mut self) -> bool {
        let n = self.n;
        assert!(self.first.len() == n && self.base.len() == n && self.inv_diag.len() == n);
        let h = self.h.as_mut_ptr();
        let inv = self.inv_diag.as_mut_ptr();
        // SAFETY: row i occupies h[base(i) + first(i) ..= base(i) + i], all
        // within `h` (its length is the envelope size computed at setup), and
        // rows are stored in order, so every index below is in bounds.
        unsafe {
            for i in 0..n {
                let fi = *self.first.get_unchecked(i) as usize;
                let ri = h.add(*self.base.get_unchecked(i)); // ri[c] = L[i][c]
                let mut prev = 0.0; // L[i][j − 1]
                for j in fi..i {
                    let fj = *self.first.get_unchecked(j) as usize;
                    let rj = h.add(*self.base.get_unchecked(j)) as *const f64;
                    let c0 = fi.max(fj);
                    let mut v = *ri.add(j);
                    if c0 < j {
                        // Σ_{c0 ≤ c < j−1} L[i][c] L[j][c], two chains.
                        let (mut a0, mut a1) = (0.0, 0.0);
                        let mut c = c0;
                        while c + 2 < j {
                            a0 += *ri.add(c) * *rj.add(c);
                            a1 += *ri.add(c + 1) * *rj.add(c + 1);
                            c += 2;
                        }
                        if c + 1 < j {
                            a0 += *ri.add(c) * *rj.add(c);
                        }
                        v -= prev * *rj.add(j - 1) + (a0 + a1);
                    }
                    let l = v * *inv.add(j);
                    *ri.add(j) = l;
                    prev = l;
                }
                let (mut a0, mut a1) = (*ri.add(i), 0.0);
                let mut c = fi;
                while c + 1 < i {
                    a0 -= *ri.add(c) * *ri.add(c);
                    a1 -= *ri.add(c + 1) * *ri.add(c + 1);
                    c += 2;
                }
                if c < i {
                    a0 -= *ri.add(c) * *ri.add(c);
                }
                let piv = a0 + a1;
                if !(piv > 0.0 && piv.is_finite()) {
                    return false;
                }
                let l = piv.sqrt();
                *ri.add(i) = l;
                *inv.add(i) = 1.0 / l;
            }
        }
        true
    }

    /// Right-looking envelope Cholesky in place. False when a pivot is not
    /// positive and finite.
    ///
    /// Pivot by pivot: `L[j][j] = √H[j][j]`, the column below it scaled,
    /// then the rank-one update `H[i][k] −= L[i][j]·L[k][j]` of the rows it
    /// reaches. Band rows (`i ≤ j + B`, `B` the stage bandwidth) gather
    /// their column entries into `col` (zero where the row's envelope starts
    /// after `j`), so each row's update is one contiguous `axpy` of length
    /// `i − j`: independent multiply-adds, no dependency chain (the
    /// left-looking dot-product form was latency-bound). Border rows (the
    /// globals' rows that reach further back) are updated entry by entry.
    fn factor(&mut self) -> bool {
        let n = self.n;
        assert!(self.first.len() == n && self.base.len() == n && self.inv_diag.len() == n);
        assert!(self.h.len() >= self.band_rows * (self.band + 1));
        // The leading pivots whose band rows are all uniform band rows: a
        // kernel with the bandwidth as a constant (straight-line code).
        let j_kernel = if self.band > 0 {
            self.band_rows.saturating_sub(self.band)
        } else {
            0
        };
        let h = self.h.as_mut_ptr();
        let inv = self.inv_diag.as_mut_ptr();
        let border = Border {
            rows: &self.border,
            first: &self.first,
            base: &self.base,
        };
        macro_rules! kernel {
            ($($b:literal)*) => {
                match self.band {
                    // SAFETY: rows 0 … band_rows − 1 are stored uniformly,
                    // B + 1 slots each, entry (i, k) at (i + 1)·B + k
                    // (`setup`), and the kernel only touches rows j … j + B <
                    // band_rows at columns j … i (see `band_kernel`).
                    $($b => unsafe { band_kernel::<$b>(h, inv, 0, j_kernel, border) },)*
                    _ => Ok(0),
                }
            };
        }
        let done = match kernel!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24) {
            Ok(j) => j,
            Err(()) => return false,
        };
        self.factor_generic(done)
    }

    /// The right-looking factor's pivots `j0 … n − 1` (see [`factor`]),
    /// for any envelope.
    ///
    /// [`factor`]: Self::factor
    fn factor_generic(&mut self, j0: usize) -> bool {
        let n = self.n;
        let bw = self.band;
        assert!(self.first.len() == n && self.base.len() == n && self.inv_diag.len() == n);
        assert!(self.col.len() > bw);
        let h = self.h.as_mut_ptr();
        let col = self.col.as_mut_ptr();
        let border = Border {
            rows: &self.border,
            first: &self.first,
            base: &self.base,
        };
        // SAFETY: entry (i, k) with first(i) ≤ k ≤ i is at base(i) + k < h.len()
        // (envelope built at setup). Band rows i ≤ j + B are touched only at
        // columns k ∈ (j, i] when first(i) ≤ j; border rows are touched at
        // columns in (j, j + B] (first(i) ≤ j) and at other border rows'
        // indices, all inside row i's envelope. `col` has B + 1 entries.
        unsafe {
            for j in j0..n {
                let d = h.add(*self.base.get_unchecked(j) + j);
                let piv = *d;
                if !(piv > 0.0 && piv.is_finite()) {
                    return false;
                }
                let l = piv.sqrt();
                *d = l;
                let inv = 1.0 / l;
                *self.inv_diag.get_unchecked_mut(j) = inv;
                let top = bw.min(n - 1 - j);
                for off in 1..=top {
                    let i = j + off;
                    let v = if (*self.first.get_unchecked(i) as usize) <= j {
                        let e = h.add(*self.base.get_unchecked(i) + j);
                        let v = *e * inv;
                        *e = v;
                        v
                    } else {
                        0.0
                    };
                    *col.add(off) = v;
                }
                // (Slices, so the compiler knows the row and `col` do not
                // overlap and vectorizes the axpy.)
                let cs: &[f64] = std::slice::from_raw_parts(col, bw + 1);
                for off in 1..=top {
                    let li = cs[off];
                    if li != 0.0 {
                        // H[i][j + c] −= L[i][j]·L[j + c][j], c = 1 … off.
                        let ri = std::slice::from_raw_parts_mut(
                            h.add(*self.base.get_unchecked(j + off) + j + 1),
                            off,
                        );
                        for (x, c) in ri.iter_mut().zip(&cs[1..=off]) {
                            *x -= li * c;
                        }
                    }
                }
                border.update(h, j, inv, &cs[1..=top]);
            }
        }
        true
    }

    /// Solve `L Lᵀ y = rhs` in place.
    fn back_solve(&self, y: &mut [f64]) {
        let n = self.n;
        assert!(y.len() == n && self.first.len() == n && self.base.len() == n);
        assert!(self.inv_diag.len() == n && self.band_rows <= n);
        let h = self.h.as_ptr();
        let yp = y.as_mut_ptr();
        // Rows lo … hi − 1 are uniform band rows with a full band before
        // them: a kernel with the bandwidth as a constant.
        let b = self.band;
        let (lo, hi) = (b.min(self.band_rows), self.band_rows);
        let kernel = b > 0 && lo < hi;
        let inv = self.inv_diag.as_ptr();
        // SAFETY: as in `factor`; y has length n and first(i) ≤ i < n. The
        // kernels touch rows lo … hi − 1 (≥ B) at columns i − B … i.
        unsafe {
            let fwd_row = |i: usize| {
                let fi = *self.first.get_unchecked(i) as usize;
                let ri = h.add(*self.base.get_unchecked(i));
                let (mut a0, mut a1) = (0.0, 0.0);
                let mut c = fi;
                while c + 1 < i {
                    a0 += *ri.add(c) * *yp.add(c);
                    a1 += *ri.add(c + 1) * *yp.add(c + 1);
                    c += 2;
                }
                if c < i {
                    a0 += *ri.add(c) * *yp.add(c);
                }
                *yp.add(i) = (*yp.add(i) - (a0 + a1)) * *inv.add(i);
            };
            let bwd_row = |i: usize| {
                let fi = *self.first.get_unchecked(i) as usize;
                let ri = h.add(*self.base.get_unchecked(i));
                let yi = *yp.add(i) * *inv.add(i);
                *yp.add(i) = yi;
                for c in fi..i {
                    *yp.add(c) -= *ri.add(c) * yi;
                }
            };
            let (k0, k1) = if kernel { (lo, hi) } else { (n, n) };
            for i in 0..k0.min(n) {
                fwd_row(i);
            }
            macro_rules! kernels {
                ($($bw:literal)*) => {
                    match b {
                        $($bw => {
                            band_forward::<$bw>(h, inv, yp, k0, k1);
                            for i in k1..n {
                                fwd_row(i);
                            }
                            for i in (k1..n).rev() {
                                bwd_row(i);
                            }
                            band_backward::<$bw>(h, inv, yp, k0, k1);
                        })*
                        _ => {
                            for i in k0..n {
                                fwd_row(i);
                            }
                            for i in (k0..n).rev() {
                                bwd_row(i);
                            }
                        }
                    }
                };
            }
            // (Without a kernel range k0 = k1 = n and the kernels do nothing.)
            kernels!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24);
            for i in (0..k0.min(n)).rev() {
                bwd_row(i);
            }
        }
    }

    /// Newton direction. Residuals in `rd`, `rp`; weights `w = z/s`,
    /// `inv_s`, `inv_z`. `centring = Some(σμ)` makes it the corrector: its
    /// second-order/centring term `e = (ds∘dz − σμ)/s` is formed from the
    /// predictor's `ds`, `dz` (and kept in `e`). Writes dx, ds, dz and
    /// `adx = A dx`; returns the largest step `α ≤ 1` keeping `s` and `z`
    /// nonnegative.
    fn direction(&mut self, centring: Option<f64>) -> f64 {
        let me = self.me;
        // rhs = −rd + Aᵀ t,  t = z + e − w∘rp (inequality), −w·rp (equality).
        {
            let (t_eq, t_in) = self.tmp_m.split_at_mut(me);
            for ((t, w), rp) in t_eq.iter_mut().zip(&self.w).zip(&self.rp) {
                *t = -w * rp;
            }
            let it = t_in
                .iter_mut()
                .zip(&self.z[me..])
                .zip(&self.w[me..])
                .zip(&self.rp[me..]);
            if let Some(smu) = centring {
                for (((((t, z), w), rp), e), ((ds, dz), is)) in it.zip(&mut self.e[me..]).zip(
                    self.ds[me..]
                        .iter()
                        .zip(&self.dz[me..])
                        .zip(&self.inv_s[me..]),
                ) {
                    let ev = (ds * dz - smu) * is;
                    *e = ev;
                    *t = z + ev - w * rp;
                }
            } else {
                for (((t, z), w), rp) in it {
                    *t = z - w * rp;
                }
            }
        }
        self.rows.mul_t(&self.tmp_m, &mut self.dx);
        for (r, d) in self.dx.iter_mut().zip(&self.rd) {
            *r -= d;
        }
        let mut dx = std::mem::take(&mut self.dx);
        self.back_solve(&mut dx);
        self.dx = dx;
        // ds = −rp − A dx, dz = −z − e − w∘ds (inequality); ds = 0,
        // dz = w(A dx + rp) (equality).
        self.rows.mul(&self.dx, &mut self.adx);
        let (ds_eq, ds_in) = self.ds.split_at_mut(me);
        let (dz_eq, dz_in) = self.dz.split_at_mut(me);
        ds_eq.fill(0.0);
        for (((dz, w), adx), rp) in dz_eq.iter_mut().zip(&self.w).zip(&self.adx).zip(&self.rp) {
            *dz = w * (adx + rp);
        }
        let it = ds_in
            .iter_mut()
            .zip(dz_in.iter_mut())
            .zip(&self.z[me..])
            .zip(&self.w[me..])
            .zip(&self.adx[me..])
            .zip(&self.rp[me..])
            .zip(self.inv_s[me..].iter().zip(&self.inv_z[me..]));
        // Largest step: max of −ds/s, −dz/z, at least 1 (α ≤ 1).
        let mut worst = 1.0_f64;
        if centring.is_some() {
            for (((((((ds, dz), z), w), adx), rp), (is, iz)), e) in it.zip(&self.e[me..]) {
                let d = -rp - adx;
                let dzv = -z - e - w * d;
                *ds = d;
                *dz = dzv;
                worst = fmax(worst, fmax(-d * is, -dzv * iz));
            }
        } else {
            for ((((((ds, dz), z), w), adx), rp), (is, iz)) in it {
                let d = -rp - adx;
                let dzv = -z - w * d;
                *ds = d;
                *dz = dzv;
                worst = fmax(worst, fmax(-d * is, -dzv * iz));
            }
        }
        1.0 / worst
    }

    /// The QP solved on the active set its warm multipliers predict, in
    /// place of the interior-point iterations; `Some(factorizations)` when
    /// the result meets the termination test (then `x`, `z`, `s` hold it;
    /// the solve reports the factorizations as its iterations), `None`
    /// otherwise
    /// (the solve goes on from the warm start as before: every iterate is
    /// set again there, and δ is restored).
    ///
    /// Active at first: equality rows, and the inequality rows whose warm
    /// multiplier exceeds `ACTIVE_Z`·(1 + ‖z_w‖∞). The equality-constrained
    /// QP on them is solved by the method of multipliers on the normal
    /// equations (`(P + A_Wᵀ W A_W + δI) x = −q − A_Wᵀ(z − W b)`, then
    /// `z ← z + W(A_W x − b)`, with the equality rows' weights
    /// `W = 1/(δ_eq‖a_r‖²)`): one factorization, a few solves. Rows whose
    /// multiplier comes out negative leave the set and violated rows join
    /// it (a primal-dual active-set step), up to [`ACTIVE_ROUNDS`]
    /// factorizations, never more than `max_iter`, and none once the time
    /// limit has passed; without a positive warm multiplier nothing is
    /// tried. The point is accepted only if it is a KKT point to
    /// the tolerance: every inactive row feasible (`s = b − a·x ≥ 0`),
    /// every active inequality multiplier ≥ 0, and the residuals, the gap
    /// and the objective gap within the same test as the interior-point
    /// iterations (`sᵀz` is zero by construction). In a receding-horizon
    /// loop the active set rarely changes between steps or SQP iterations,
    /// so most QPs end here.
    fn active_set_step(
        &mut self,
        p: &QpProblem,
        wz: &[f64],
        pnorm: f64,
        bnorm: f64,
        qnorm: f64,
        start: Instant,
    ) -> Option<u32> {
        let delta = self.delta;
        let rounds = self.active_set_rounds(p, wz, pnorm, bnorm, qnorm, start);
        self.delta = delta;
        rounds
    }

    fn active_set_rounds(
        &mut self,
        p: &QpProblem,
        wz: &[f64],
        pnorm: f64,
        bnorm: f64,
        qnorm: f64,
        start: Instant,
    ) -> Option<u32> {
        let (m, me) = (self.m, self.me);
        let zmax = wz.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        if zmax == 0.0 && m > me {
            // No multipliers to predict an active set from.
            return None;
        }
        let thr = ACTIVE_Z * (1.0 + zmax);
        // Activity flags in `e` (1 or 0); z starts at the warm multipliers
        // (0 on the inactive rows, which stays so: rows leave with
        // multiplier 0, and enter from 0). An empty row constrains
        // nothing: inactive. The active rows' list `act` is compacted in
        // the same pass (branch-free: the activity pattern is irregular,
        // and a branch per row mispredicts).
        self.act.clear();
        self.act.extend(0..me as u32);
        for r in 0..me {
            self.e[r] = 1.0;
            self.z[r] = wz[self.perm[r] as usize];
        }
        // (Room for every row: setup reserves it; a clone of the solver
        // has only its length, and reserves here once.)
        self.act.reserve(m - me);
        {
            let act = self.act.spare_capacity_mut();
            let mut k = 0;
            for r in me..m {
                let zw = wz[self.perm[r] as usize];
                let active = zw > thr && self.row_norm2[r] != 0.0;
                self.e[r] = if active { 1.0 } else { 0.0 };
                self.z[r] = if active { zw } else { 0.0 };
                act[k].write(r as u32);
                k += usize::from(active);
            }
            // SAFETY: `act` has room for m rows (reserved above), and its
            // entries me … me + k − 1 were written above.
            unsafe { self.act.set_len(me + k) };
        }
        let w_act = 1.0 / (1e-10 * (1.0 + pnorm));
        let ztol = self.tol * (1.0 + zmax);
        let mut settled = None;
        let (mut fewest, mut patience) = (usize::MAX, ACTIVE_PATIENCE);
        let rounds_max = (ACTIVE_ROUNDS as u32).min(self.max_iter);
        // Whether `act` is behind `e` (after a single pivot).
        let mut stale = false;
        for round in 1..=rounds_max {
            if self
                .time_limit
                .is_some_and(|limit| start.elapsed() >= limit)
            {
                break;
            }
            if stale {
                self.compact_active_rows();
            }
            // (The weights of the active rows alone: a division per row.)
            self.w[..me].copy_from_slice(&self.w_eq);
            self.w[me..].fill(0.0);
            for &r in &self.act[me..] {
                let r = r as usize;
                self.w[r] = w_act / self.row_norm2[r];
            }
            // (Only the active rows have a weight: the normal matrix, the
            // sweeps' products are over them alone.)
            if !self.assemble_and_factor(true) {
                break;
            }
            for _ in 0..ACTIVE_SWEEPS {
                if self.active_sweep(&p.q, 0.0) <= 1e-3 * self.tol {
                    break;
                }
            }
            self.rows.mul(&self.x, &mut self.ax);
            // Signs: active inequality multipliers ≥ 0, inactive rows
            // feasible; otherwise the offending rows change sides: all of
            // them (block pivoting) while their count keeps falling, and
            // only the most offending one per round once the count has not
            // reached a new low for `ACTIVE_PATIENCE` rounds, until it does
            // (the hybrid of Júdice and Pires, with the largest offence in
            // place of Murty's last index). Block pivoting alone cycles on
            // runs of consecutive nodes' rows (T_w = 40 bench loop: 15 of
            // 300 QPs left to the interior point after 8 rounds).
            let single = patience == 0;
            let tol = self.tol;
            // An active row is wrong with a multiplier below −tol
            // (absolute: with `ztol`, relative to the largest multiplier —
            // the terminal row's, ~1e4 with ρ — a row at −5e-3 stayed
            // active and was clamped at 0 by `active_point_holds`, leaving
            // a dual residual no refinement removes: 14 of 2000 RTI QPs of
            // the bench loop then fell back to the interior point, 4 now).
            // An inactive row is wrong when infeasible beyond the tolerance
            // in its own scale (a large `b` of an infinite bound would
            // otherwise make any violation of the other rows look small):
            // `(A x − b)/scale > tol`, tested without the division.
            let offends = |active: bool, z: f64, ax: f64, b: f64| {
                let scale = 1.0 + fmax(b.abs(), ax.abs());
                let v = ax - b;
                let nan = if active { z.is_nan() } else { v.is_nan() };
                let off = if active {
                    -z - tol > 0.0
                } else {
                    v - tol * scale > 0.0
                };
                (off, nan, v, scale)
            };
            let mut wrong = 0;
            let mut nan = false;
            let mut worst: Option<(usize, f64)> = None;
            let rows = self.e[me..]
                .iter_mut()
                .zip(&mut self.z[me..])
                .zip(&self.ax[me..])
                .zip(&self.b[me..]);
            if single {
                for (r, (((e, z), &ax), &b)) in rows.enumerate() {
                    let active = *e > 0.0;
                    let (off, n, v, scale) = offends(active, *z, ax, b);
                    nan |= n;
                    wrong += usize::from(off);
                    if off {
                        // (In the multipliers' scale `1 + ‖z_w‖∞`, to
                        // compare an inactive row's offence with an active
                        // one's.)
                        let offence = if active {
                            -*z - tol
                        } else {
                            (v / scale - tol) * (1.0 + zmax)
                        };
                        if worst.is_none_or(|(_, o)| offence > o) {
                            worst = Some((me + r, offence));
                        }
                    }
                }
            } else {
                // (One loop without the single pivot's bookkeeping, so that
                // it has no branch; it compacts the next round's `act` as
                // it flips. Without a flip that is this round's again.)
                self.act.truncate(me);
                self.act.reserve(m - me);
                let act = self.act.spare_capacity_mut();
                let mut k = 0;
                for (r, ((((e, z), &ax), &b), &n2)) in rows.zip(&self.row_norm2[me..]).enumerate() {
                    let active = *e > 0.0;
                    let (off, n, _, _) = offends(active, *z, ax, b);
                    nan |= n;
                    wrong += usize::from(off);
                    // Flip: an active row leaves (multiplier 0), an
                    // inactive one enters (an empty one does not).
                    let next = off != active && n2 != 0.0;
                    *e = if next { 1.0 } else { 0.0 };
                    *z = if off && active { 0.0 } else { *z };
                    act[k].write((me + r) as u32);
                    k += usize::from(next);
                }
                // SAFETY: as for the first `act` above.
                unsafe { self.act.set_len(me + k) };
            }
            if nan {
                return None;
            }
            // A guess this far off is left to the interior point (see
            // `ACTIVE_GIVE_UP`).
            if round == 2
                && wrong > ACTIVE_GIVE_UP_MIN
                && wrong as f64 > ACTIVE_GIVE_UP * (m - me) as f64
            {
                return None;
            }
            if wrong == 0 {
                settled = Some(round);
                break;
            }
            stale = single;
            if let Some((r, _)) = worst {
                self.flip(r);
            }
            if wrong < fewest {
                fewest = wrong;
                patience = ACTIVE_PATIENCE;
            } else {
                patience = patience.saturating_sub(1);
            }
        }
        let rounds = settled?;
        let accept = |res: &Residuals, tol: f64| {
            res.pres.is_finite()
                && res.dres.is_finite()
                && res.f_p.is_finite()
                && res.f_d.is_finite()
                && res.meet(tol)
        };
        for refine in 0..=ACTIVE_REFINES {
            if refine > 0 {
                // The normal matrix' regularization δ leaves the dual
                // residual `P x + q + Aᵀz = −δx` (δ is relative to ‖P‖∞,
                // which the terminal slack's damping ρ makes large), which
                // the objective-gap test sees as `xᵀ·δx`: a proximal sweep
                // (`+ δ·x` on the right-hand side, the same factorization)
                // takes it to `−δ(x − x_prev)`.
                self.active_sweep(&p.q, self.delta);
                self.rows.mul(&self.x, &mut self.ax);
            }
            if !self.active_point_holds(ztol) {
                return None;
            }
            // (Only the active rows have multipliers here.)
            let res = self.residuals(p, bnorm, qnorm, true);
            if accept(&res, self.tol) {
                return Some(rounds);
            }
            if !(res.pres.is_finite() && res.dres.is_finite()) {
                break;
            }
        }
        None
    }

    /// `act` from the activity flags `e`: the equality rows, then the
    /// active inequality rows in order (an empty row is made inactive).
    fn compact_active_rows(&mut self) {
        let me = self.me;
        self.act.truncate(me);
        for r in me..self.m {
            if self.e[r] > 0.0 && self.row_norm2[r] != 0.0 {
                self.act.push(r as u32);
            } else {
                self.e[r] = 0.0;
                self.z[r] = 0.0;
            }
        }
    }

    /// Move inequality row `r` to the other side of the active set.
    fn flip(&mut self, r: usize) {
        if self.e[r] > 0.0 {
            self.e[r] = 0.0;
            self.z[r] = 0.0;
        } else {
            self.e[r] = 1.0;
        }
    }

    /// One sweep of the method of multipliers on the rows in `act`
    /// (equality and active rows) with the factored normal matrix: `x` from
    /// `H x = −q + Aᵀ(W b − z) + prox·x_old` (`prox` = 0: no proximal term),
    /// then `z ← z + W(A x − b)` on those rows (`ax` is written for them
    /// only). Returns the largest violation of an active row in its own
    /// scale.
    fn active_sweep(&mut self, q: &[f64], prox: f64) -> f64 {
        // t = W b − z on active rows; rhs = −q + Aᵀ t (+ prox·x).
        for &r in &self.act {
            let r = r as usize;
            self.tmp_m[r] = self.w[r] * self.b[r] - self.z[r];
        }
        let mut rhs = std::mem::take(&mut self.rhs);
        self.rows.mul_t_subset(&self.act, &self.tmp_m, &mut rhs);
        if prox != 0.0 {
            for ((r, q), x) in rhs.iter_mut().zip(q).zip(&self.x) {
                *r += prox * x - q;
            }
        } else {
            for (r, q) in rhs.iter_mut().zip(q) {
                *r -= q;
            }
        }
        self.back_solve(&mut rhs);
        self.x.copy_from_slice(&rhs);
        self.rhs = rhs;
        self.rows.mul_subset(&self.act, &self.x, &mut self.ax);
        // (The violation in each row's own scale: a 1e20 row of an
        // infinite bound must not end the sweeps.)
        let mut worst = 0.0_f64;
        for &r in &self.act {
            let r = r as usize;
            let v = self.ax[r] - self.b[r];
            self.z[r] += self.w[r] * v;
            worst = fmax(
                worst,
                v.abs() / (1.0 + self.b[r].abs().max(self.ax[r].abs())),
            );
        }
        worst
    }

    /// Whether the active-set point is primal-dual feasible to the
    /// tolerance, every row in its own scale: active rows met, active
    /// inequality multipliers ≥ −`ztol`, inactive rows feasible. Then sets
    /// the slacks (inactive rows: `b − A x`, at least 0; active rows: 0) and
    /// clamps the active multipliers at 0.
    fn active_point_holds(&mut self, ztol: f64) -> bool {
        let (m, me) = (self.m, self.me);
        // (Branch-free over the rows: the activity pattern is irregular.)
        let mut ok = true;
        for (r, (((&e, &z), &ax), &b)) in self.e[..m]
            .iter()
            .zip(&self.z)
            .zip(&self.ax)
            .zip(&self.b)
            .enumerate()
        {
            let scale = self.tol * (1.0 + fmax(b.abs(), ax.abs()));
            let residual = ax - b;
            let holds = if e > 0.0 {
                residual.abs() <= scale && (r < me || z >= -ztol)
            } else {
                residual <= scale
            };
            ok &= holds;
        }
        if !ok {
            return false;
        }
        // (An active row's slack is 0: its residual `A x − b`, within the
        // tolerance, counts in the primal residual, and `sᵀz` is 0.)
        for ((((s, z), &e), &ax), &b) in self.s[me..m]
            .iter_mut()
            .zip(&mut self.z[me..])
            .zip(&self.e[me..])
            .zip(&self.ax[me..])
            .zip(&self.b[me..])
        {
            let active = e > 0.0;
            *s = if active { 0.0 } else { (b - ax).max(0.0) };
            *z = if active { z.max(0.0) } else { *z };
        }
        self.s[..me].fill(0.0);
        true
    }

    /// The cold starting point: x from (P + AᵀWA + δI) x = −q + AᵀWb,
    /// W = 1 (inequality) or w_eq (equality); s = b − Ax and z = −s shifted
    /// into the interior. `false`: the factorization failed.
    fn cold_start(&mut self, p: &QpProblem) -> bool {
        let (m, me) = (self.m, self.me);
        self.w[..me].copy_from_slice(&self.w_eq);
        self.w[me..].fill(1.0);
        if !self.assemble_and_factor(false) {
            return false;
        }
        for r in 0..m {
            self.tmp_m[r] = self.w[r] * self.b[r];
        }
        self.solve_x(&p.q);
        let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in me..m {
            let v = self.b[r] - self.ax[r];
            self.s[r] = v;
            smin = smin.min(v);
            smax = smax.max(v);
        }
        let (shift_s, shift_z) = crate::interior_shifts(smin, smax);

        self.s[..me].fill(0.0);
        self.z[..me].fill(0.0);
        // z = A x − b (= −s) shifted: with the unit weights of the
        // least-squares start, the multipliers that make its dual
        // residual vanish (before the shift). (Scaled by
        // ‖q‖∞/‖b‖∞ until 2026-12-20: the terminal slack's ρ = 1e4 in
        // q made every z ~1e4 and μ₀ ~2e4, 11 orders of magnitude above
        // the end; the planner's cold QPs took 12–21 iterations, 20 %
        // more in all.)
        for r in me..m {
            let sh = self.s[r];
            self.s[r] = sh + shift_s;
            self.z[r] = (-sh + shift_z).max(1e-8);
        }
        true
    }

    /// `x` from the factored normal matrix: `H x = −q + Aᵀ t` with `t` in
    /// `tmp_m`; then `ax = A x`.
    fn solve_x(&mut self, q: &[f64]) {
        let mut rhs = std::mem::take(&mut self.rhs);
        self.rows.mul_t(&self.tmp_m, &mut rhs);
        for (r, q) in rhs.iter_mut().zip(q) {
            *r -= q;
        }
        self.back_solve(&mut rhs);
        self.x.copy_from_slice(&rhs);
        self.rhs = rhs;
        self.rows.mul(&self.x, &mut self.ax);
    }

    /// Residuals of the present iterate (`x`, `s`, `z`, with `ax = A x`):
    /// writes `px`, `atz`, `rd = Px + q + Aᵀz` and `rp = Ax + s − b`, and
    /// returns their norms and the scales of the termination test
    /// (`sparse_z`: most multipliers are zero, see [`Rows::mul_t_sparse`]).
    fn residuals(&mut self, p: &QpProblem, bnorm: f64, qnorm: f64, sparse_z: bool) -> Residuals {
        let me = self.me;
        let mut px = std::mem::take(&mut self.px);
        self.p_mul(&self.x, &mut px);
        self.px = px;
        if sparse_z {
            self.rows.mul_t_sparse(&self.z, &mut self.atz);
        } else {
            self.rows.mul_t(&self.z, &mut self.atz);
        }
        let xpx = dot(&self.px, &self.x);
        let qx = dot(&p.q, &self.x);
        let bz = dot(&self.b, &self.z);
        let f_p = 0.5 * xpx + qx;
        let f_d = -0.5 * xpx - bz;
        // (NaN in any of these shows in f_p or the gap.)
        // (Residual vectors in one elementwise pass each, then their norms
        // lane-wise: running maxima and sums over every row are chains of
        // dependent instructions.)
        for (((rd, px), q), atz) in self.rd.iter_mut().zip(&self.px).zip(&p.q).zip(&self.atz) {
            *rd = px + q + atz;
        }
        let (dres, pxn, atzn) = (norm_inf(&self.rd), norm_inf(&self.px), norm_inf(&self.atz));
        // (The equality rows' slacks are 0: `Ax + s − b` is their residual
        // too, and they add nothing to the gap.)
        for (((rp, ax), b), s) in self.rp.iter_mut().zip(&self.ax).zip(&self.b).zip(&self.s) {
            *rp = ax + s - b;
        }
        let (pres, axn) = (norm_inf(&self.rp), norm_inf(&self.ax));
        let sn = norm_inf(&self.s[me..]);
        // (The gap summed in row order, as before the lanes: a four-lane
        // sum rounds differently, and the recorded QP
        // `t30_warm_raised_regularization` then stopped its warm path on
        // the tolerance at iteration 4 with the raised regularization,
        // 1.4e-6 from the cold solution, instead of restarting cold.)
        let gap: f64 = self.s[me..]
            .iter()
            .zip(&self.z[me..])
            .map(|(a, b)| a * b)
            .sum();
        Residuals {
            pres,
            dres,
            gap,
            f_p,
            f_d,
            qx,
            bz,
            atzn,
            pscale: 1.0 + bnorm.max(axn).max(sn),
            dscale: 1.0 + qnorm.max(pxn).max(atzn),
            oscale: 1.0 + f_p.abs().min(f_d.abs()),
        }
    }

    /// `out = P x`, row by row from the full symmetric copy of `P`.
    fn p_mul(&self, x: &[f64], out: &mut [f64]) {
        let n = self.n;
        assert!(x.len() == n && out.len() == n);
        for (i, o) in out.iter_mut().enumerate() {
            let (a, b) = (self.psym_ptr[i] as usize, self.psym_ptr[i + 1] as usize);
            let mut acc = 0.0;
            for (&c, &v) in self.psym_col[a..b].iter().zip(&self.psym_val[a..b]) {
                // SAFETY: columns < n by construction in `setup`.
                acc += v * unsafe { *x.get_unchecked(c as usize) };
            }
            *o = acc;
        }
    }

    /// Whether `y` (internal row order) certifies primal infeasibility, given
    /// `aty = Aᵀy` (see the module docs).
    fn primal_certificate(&self, y: &[f64], aty: &[f64]) -> bool {
        if y[self.me..].iter().any(|v| *v < 0.0) {
            return false;
        }
        let by = dot(&self.b, y);
        if by.is_nan() || by >= 0.0 {
            return false;
        }
        norm_inf(aty) <= self.tol_inf * (-by)
    }

    /// Whether `v` certifies dual infeasibility, given `av = A v` and
    /// `pv = P v` (`None`: computed here, only if the other tests pass).
    fn dual_certificate(
        &mut self,
        p: &QpProblem,
        v: &[f64],
        av: &[f64],
        pv: Option<&[f64]>,
    ) -> bool {
        let qv = dot(&p.q, v);
        if qv.is_nan() || qv >= 0.0 {
            return false;
        }
        let bound = self.tol_inf * (-qv);
        if av[..self.me].iter().any(|a| a.abs() > bound) || av[self.me..].iter().any(|a| *a > bound)
        {
            return false;
        }
        match pv {
            Some(pv) => norm_inf(pv) <= bound,
            None => {
                let mut pv = std::mem::take(&mut self.tmp_n);
                pv.fill(0.0);
                p.p.sym_upper_mul_add(v, &mut pv);
                let ok = norm_inf(&pv) <= bound;
                self.tmp_n = pv;
                ok
            }
        }
    }
}

impl QpSolver for StageIpm {
    fn capabilities(&self) -> QpCapabilities {
        QpCapabilities {
            second_order_cones: false,
            warm_start: true,
            accurate_multipliers: true,
        }
    }

    fn name(&self) -> &'static str {
        "stage"
    }

    fn set_tolerance(&mut self, tolerance: f64) -> bool {
        if !(tolerance > 0.0 && tolerance.is_finite()) {
            return false;
        }
        self.tol = tolerance;
        true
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
        // Internal row order: equality rows first.
        let perm: Vec<u32> = (0..m as u32)
            .filter(|&r| kind[r as usize] == EQ)
            .chain((0..m as u32).filter(|&r| kind[r as usize] == INEQ))
            .collect();
        let me = kind.iter().filter(|&&k| k == EQ).count();
        let mut inv_perm = vec![0u32; m];
        for (i, &r) in perm.iter().enumerate() {
            inv_perm[r as usize] = i as u32;
        }
        // Row-wise pattern of A (internal rows): columns and source indices.
        let a = &p.a;
        let nnz = a.rowval.len();
        if nnz >= u32::MAX as usize || n >= u32::MAX as usize || m >= u32::MAX as usize {
            return Err(setup_err("problem too large for 32-bit indices".into()));
        }
        let mut count = vec![0usize; m + 1];
        for &r in &a.rowval {
            count[inv_perm[r] as usize + 1] += 1;
        }
        for r in 0..m {
            count[r + 1] += count[r];
        }
        let mut fill = count.clone();
        let (mut rcol, mut rsrc) = (vec![0u32; nnz], vec![0u32; nnz]);
        for c in 0..n {
            for k in a.colptr[c]..a.colptr[c + 1] {
                let r = inv_perm[a.rowval[k]] as usize;
                rcol[fill[r]] = c as u32;
                rsrc[fill[r]] = k as u32;
                fill[r] += 1;
            }
        }
        let row_cols = |r: usize| &rcol[count[r]..count[r + 1]];
        for r in 0..m {
            let mut lo = usize::MAX;
            let mut hi = 0;
            for &c in row_cols(r) {
                if let Some(sc) = stage_of(c as usize) {
                    lo = lo.min(sc);
                    hi = hi.max(sc);
                }
            }
            if lo != usize::MAX && hi - lo > st.reach {
                return Err(setup_err(format!(
                    "row {} of A touches stages {lo} and {hi}, more than reach {} apart",
                    perm[r], st.reach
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
            let cols = row_cols(r);
            if let Some(&lo) = cols.iter().min() {
                for &c in cols {
                    first[c as usize] = first[c as usize].min(lo);
                }
            }
        }
        // Stage bandwidth B and border rows (rows reaching further back: the
        // globals'), for the right-looking factor.
        let band = (0..ns).map(|i| i - first[i] as usize).max().unwrap_or(0);
        let border: Vec<u32> = (0..n)
            .filter(|&i| i - first[i] as usize > band)
            .map(|i| i as u32)
            .collect();
        // Storage: the leading rows before the first border row are band
        // rows of B + 1 slots each (columns i − B … i, zeros left of the
        // envelope), so entry (i, k) is at (i + 1)·B + k; each later row
        // holds its envelope first(i) … i. Entry (i, k) is at base(i) + k.
        let band_rows = border.first().map_or(n, |&b| b as usize);
        let mut base = vec![0usize; n];
        let mut hlen = 0usize;
        for i in 0..n {
            if i < band_rows {
                base[i] = (i + 1) * band;
                hlen = (i + 1) * (band + 1);
            } else {
                base[i] = hlen - first[i] as usize;
                hlen += i - first[i] as usize + 1;
            }
        }
        if hlen >= u32::MAX as usize {
            return Err(setup_err(
                "normal matrix too large for 32-bit indices".into(),
            ));
        }
        let at = |i: u32, j: u32| -> u32 {
            let (i, j) = if j > i { (j, i) } else { (i, j) };
            (base[i as usize] + j as usize) as u32
        };
        let diag: Vec<u32> = (0..n as u32).map(|i| at(i, i)).collect();
        let ptgt: Vec<u32> = (0..n)
            .flat_map(|c| (p.p.colptr[c]..p.p.colptr[c + 1]).map(move |k| (k, c)))
            .map(|(k, c)| at(c as u32, p.p.rowval[k] as u32))
            .collect();
        // Full symmetric row-wise copy of P for products.
        let (psym_ptr, psym_col, psym_src) = {
            let mut cnt = vec![0usize; n + 1];
            for c in 0..n {
                for k in p.p.colptr[c]..p.p.colptr[c + 1] {
                    let r = p.p.rowval[k];
                    cnt[r + 1] += 1;
                    if r != c {
                        cnt[c + 1] += 1;
                    }
                }
            }
            for i in 0..n {
                cnt[i + 1] += cnt[i];
            }
            let mut fill = cnt.clone();
            let (mut col, mut src) = (vec![0u32; cnt[n]], vec![0u32; cnt[n]]);
            for c in 0..n {
                for k in p.p.colptr[c]..p.p.colptr[c + 1] {
                    let r = p.p.rowval[k];
                    col[fill[r]] = c as u32;
                    src[fill[r]] = k as u32;
                    fill[r] += 1;
                    if r != c {
                        col[fill[c]] = r as u32;
                        src[fill[c]] = k as u32;
                        fill[c] += 1;
                    }
                }
            }
            let ptr: Vec<u32> = cnt.iter().map(|&v| v as u32).collect();
            (ptr, col, src)
        };
        let mut rows = Rows {
            nrows: m,
            ncols: n,
            hlen,
            gen_ptr: vec![0],
            gen_tptr: vec![0],
            ..Rows::default()
        };
        if m > LOC_INDEX as usize {
            return Err(setup_err(format!("{m} rows are more than {LOC_INDEX}")));
        }
        for r in 0..m {
            let cols = row_cols(r);
            let src = &rsrc[count[r]..count[r + 1]];
            let ri = r as u32;
            let group = match cols.len() {
                0 => (LOC_EMPTY, rows.empty.len()),
                1 => (LOC_ONE, rows.one_row.len()),
                2 => (LOC_TWO, rows.two_row.len()),
                _ => (LOC_GEN, rows.gen_row.len()),
            };
            rows.loc.push((group.0 << LOC_SHIFT) | group.1 as u32);
            match cols.len() {
                0 => rows.empty.push(ri),
                1 => {
                    rows.one_row.push(ri);
                    rows.one_col.push(cols[0]);
                    rows.one_src.push(src[0]);
                    rows.one_tgt.push(at(cols[0], cols[0]));
                }
                2 => {
                    rows.two_row.push(ri);
                    rows.two_col.push([cols[0], cols[1]]);
                    rows.two_src.push([src[0], src[1]]);
                    rows.two_tgt.push([
                        at(cols[0], cols[0]),
                        at(cols[1], cols[1]),
                        at(cols[1], cols[0]),
                    ]);
                }
                _ => {
                    rows.gen_row.push(ri);
                    rows.gen_col.extend_from_slice(cols);
                    rows.gen_src.extend_from_slice(src);
                    rows.gen_ptr.push(rows.gen_col.len() as u32);
                    for (k, &ck) in cols.iter().enumerate() {
                        for &cl in &cols[..=k] {
                            rows.gen_tgt.push(at(ck, cl));
                        }
                    }
                    rows.gen_tptr.push(rows.gen_tgt.len() as u32);
                }
            }
        }
        rows.one_val = vec![0.0; rows.one_row.len()];
        rows.two_val = vec![[0.0; 2]; rows.two_row.len()];
        rows.gen_val = vec![0.0; rows.gen_col.len()];
        let tol = settings.tolerance.unwrap_or(1e-9);
        if !(tol > 0.0 && tol.is_finite()) {
            return Err(setup_err(format!("tolerance {tol} is not positive")));
        }
        *self = StageIpm {
            ready: true,
            n,
            m,
            me,
            nnz_p: p.p.nzval.len(),
            nnz_a: nnz,
            perm,
            rows,
            ptgt,
            psym_val: vec![0.0; psym_col.len()],
            psym_ptr,
            psym_col,
            psym_src,
            first,
            base,
            diag,
            hp: vec![0.0; hlen],
            h: vec![0.0; hlen],
            inv_diag: vec![0.0; n],
            band,
            band_rows,
            border,
            col: vec![0.0; band + 1],
            b: vec![0.0; m],
            x: vec![0.0; n],
            s: vec![0.0; m],
            z: vec![0.0; m],
            dx: vec![0.0; n],
            ds: vec![0.0; m],
            dz: vec![0.0; m],
            adx: vec![0.0; m],
            rd: vec![0.0; n],
            rp: vec![0.0; m],
            w: vec![0.0; m],
            inv_s: vec![0.0; m],
            inv_z: vec![0.0; m],
            pnorm: 0.0,
            e: vec![0.0; m],
            rhs: vec![0.0; n],
            tmp_m: vec![0.0; m],
            row_norm2: vec![0.0; m],
            act: Vec::with_capacity(m),
            px: vec![0.0; n],
            atz: vec![0.0; n],
            ax: vec![0.0; m],
            tmp_n: vec![0.0; n],
            max_iter: settings.max_iter.unwrap_or(50),
            tol,
            tol_inf: TOL_INF,
            time_limit: settings.time_limit,
            last_rounds: None,
            delta: 0.0,
            w_eq: vec![0.0; me],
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
        self.last_rounds = None;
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
        let (n, m, me) = (self.n, self.m, self.me);
        let fin = all_finite;
        if !(fin(&p.q) && fin(&p.b) && fin(&p.p.nzval) && fin(&p.a.nzval)) {
            x.fill(0.0);
            z.fill(0.0);
            return Ok(QpInfo {
                status: QpStatus::NumericalError,
                iterations: 0,
            });
        }
        self.rows.load_with_norms(&p.a.nzval, &mut self.row_norm2);
        for (bi, &r) in self.b.iter_mut().zip(&self.perm) {
            *bi = p.b[r as usize];
        }
        for (v, &k) in self.psym_val.iter_mut().zip(&self.psym_src) {
            *v = p.p.nzval[k as usize];
        }
        self.hp.fill(0.0);
        for (&t, &v) in self.ptgt.iter().zip(&p.p.nzval) {
            self.hp[t as usize] += v;
        }
        let pnorm = norm_inf(&p.p.nzval);
        let bnorm = norm_inf(&p.b);
        let qnorm = norm_inf(&p.q);
        // Equality weights relative to each row's norm, so that badly scaled
        // rows are enforced as strongly as the others.
        // (`row_norm2` also weights the active-set step's rows.)
        let w_eq = 1.0 / (1e-10 * (1.0 + pnorm));
        for r in 0..me {
            let norm2 = self.row_norm2[r];
            self.w_eq[r] = if norm2 > 0.0 { w_eq / norm2 } else { w_eq };
        }
        self.delta = 1e-12 * (1.0 + pnorm);
        self.pnorm = pnorm;
        let warm = warm.filter(|(wx, wz)| fin(wx) && fin(wz));
        let numerical_error = |x: &mut [f64], z: &mut [f64]| {
            x.fill(0.0);
            z.fill(0.0);
            Ok(QpInfo {
                status: QpStatus::NumericalError,
                iterations: 0,
            })
        };

        // ---- The warm start's active set, solved directly (see
        // `active_set_step`): a QP whose active set did not change is solved
        // by one factorization instead of several interior-point iterations.
        if let Some((_, wz)) = warm {
            if let Some(rounds) = self.active_set_step(p, wz, pnorm, bnorm, qnorm, start) {
                self.last_rounds = Some(rounds);
                x.copy_from_slice(&self.x);
                for (zi, &r) in self.z.iter().zip(&self.perm) {
                    z[r as usize] = *zi;
                }
                return Ok(QpInfo {
                    status: QpStatus::Solved,
                    iterations: rounds,
                });
            }
        }
        // ---- Starting point.
        let mut cold = true;
        if let Some((wx, wz)) = warm {
            // Quality of the warm point: relative primal infeasibility of
            // x_w and relative dual residual of (x_w, z_w).
            self.x.copy_from_slice(wx);
            for (zi, &r) in self.z.iter_mut().zip(&self.perm) {
                *zi = wz[r as usize];
            }
            self.rows.mul(&self.x, &mut self.ax);
            let mut pinf = 0.0_f64;
            let mut comp = 0.0;
            for r in 0..me {
                pinf = pinf.max((self.b[r] - self.ax[r]).abs());
            }
            for r in me..m {
                let s0 = self.b[r] - self.ax[r];
                pinf = pinf.max(-s0);
                comp += s0.abs() * self.z[r].max(0.0);
            }
            let mut px = std::mem::take(&mut self.px);
            self.p_mul(&self.x, &mut px);
            self.px = px;
            self.rows.mul_t(&self.z, &mut self.atz);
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
                let mu0 = (theta_s * theta_z).max(comp / (m - me).max(1) as f64);
                for r in 0..me {
                    self.s[r] = 0.0;
                }
                for r in me..m {
                    let s1 = (self.b[r] - self.ax[r]).max(1e-3 * theta_s);
                    let z1 = self.z[r].max(1e-3 * theta_z);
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
                }
            }
        }
        if cold && !self.cold_start(p) {
            return numerical_error(x, z);
        }
        let mut status = QpStatus::MaxIterations;
        let mut it = 0;
        let mut have_step = false;
        let m_ineq = (m - me).max(1) as f64;
        // A x is carried along (updated with the step), P x and Aᵀz recomputed.
        loop {
            // ---- Residuals.
            let res = self.residuals(p, bnorm, qnorm, false);
            let Residuals {
                pres,
                dres,
                gap,
                f_p,
                qx,
                bz,
                atzn,
                ..
            } = res;
            let mu = gap / m_ineq;
            let oscale = res.oscale;
            let (pscale, dscale) = (res.pscale, res.dscale);
            if !(pres.is_finite() && dres.is_finite() && gap.is_finite() && f_p.is_finite()) {
                status = QpStatus::NumericalError;
                break;
            }
            if res.meet(self.tol) {
                status = QpStatus::Solved;
                break;
            }
            // ---- Infeasibility certificates: the iterates, and the last step.
            // The iterate z is in K* (z > 0 on inequality rows) and bᵀz, Aᵀz,
            // qᵀx, Ax and Px are at hand: these tests cost nothing unless
            // bᵀz < 0 or qᵀx < 0.
            if bz < 0.0 && atzn <= self.tol_inf * (-bz) {
                status = QpStatus::PrimalInfeasible;
                break;
            }
            if qx < 0.0 {
                let (xv, axv, pxv) = (
                    std::mem::take(&mut self.x),
                    std::mem::take(&mut self.ax),
                    std::mem::take(&mut self.px),
                );
                let dinf = self.dual_certificate(p, &xv, &axv, Some(&pxv));
                (self.x, self.ax, self.px) = (xv, axv, pxv);
                if dinf {
                    status = QpStatus::DualInfeasible;
                    break;
                }
            }
            if have_step {
                if self.dz[me..].iter().all(|v| *v >= 0.0) && dot(&self.b, &self.dz) < 0.0 {
                    let mut atdz = std::mem::take(&mut self.tmp_n);
                    self.rows.mul_t(&self.dz, &mut atdz);
                    let pinf = self.primal_certificate(&self.dz, &atdz);
                    self.tmp_n = atdz;
                    if pinf {
                        self.z.copy_from_slice(&self.dz);
                        status = QpStatus::PrimalInfeasible;
                        break;
                    }
                }
                let (dxv, adxv) = (std::mem::take(&mut self.dx), std::mem::take(&mut self.adx));
                let dinf = self.dual_certificate(p, &dxv, &adxv, None);
                (self.dx, self.adx) = (dxv, adxv);
                if dinf {
                    self.x.copy_from_slice(&self.dx);
                    status = QpStatus::DualInfeasible;
                    break;
                }
            }
            if !cold && it == WARM_GIVE_UP && it < self.max_iter {
                // A warm start this slow is worse than none: start again
                // from the cold point (the iterations count on), with the
                // regularization as at the start of the solve (a breakdown
                // on the warm path may have raised it).
                self.delta = 1e-12 * (1.0 + pnorm);
                if !self.cold_start(p) {
                    status = QpStatus::NumericalError;
                    break;
                }
                cold = true;
                have_step = false;
                continue;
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
            self.w[..me].copy_from_slice(&self.w_eq);
            // 1/s and 1/z from one division: 1/(s·z).
            for ((((w, is), iz), s), z) in self.w[me..]
                .iter_mut()
                .zip(&mut self.inv_s[me..])
                .zip(&mut self.inv_z[me..])
                .zip(&self.s[me..])
                .zip(&self.z[me..])
            {
                let isz = 1.0 / (s * z);
                if isz.is_finite() {
                    *is = z * isz;
                    *iz = s * isz;
                    *w = z * z * isz;
                } else {
                    // s·z underflowed.
                    *is = 1.0 / s;
                    *iz = 1.0 / z;
                    *w = z / s;
                }
            }
            if !self.assemble_and_factor(false) {
                // The present iterate may still meet reduced tolerances.
                // (×1e3, but never looser than 1e-6: with a loose
                // tolerance, e.g. real-time iteration's 1e-6, only the
                // tolerance itself.)
                let red = (REDUCED * self.tol).min(1e-6).max(self.tol);
                status = if pres <= red * pscale && dres <= red * dscale && gap <= red * oscale {
                    QpStatus::AlmostSolved
                } else {
                    QpStatus::NumericalError
                };
                break;
            }
            let a_aff = self.direction(None);
            let mut mu_aff = 0.0;
            for (((s, ds), z), dz) in self.s[me..]
                .iter()
                .zip(&self.ds[me..])
                .zip(&self.z[me..])
                .zip(&self.dz[me..])
            {
                mu_aff += (s + a_aff * ds) * (z + a_aff * dz);
            }
            mu_aff /= m_ineq;
            // Mehrotra's centring σ = (μ_aff/μ)³, but the target σμ is kept
            // above a tenth of the complementarity the tolerance asks for:
            // driving s∘z further only inflates the weights z/s (and the
            // rounding error of the step) without helping termination.
            let mu_floor = 0.1 * self.tol * oscale / m_ineq;
            let sigma = if mu > 0.0 {
                (mu_aff / mu).powi(3).max(mu_floor / mu).clamp(0.0, 1.0)
            } else {
                0.0
            };
            // ---- Corrector.
            let a_max = self.direction(Some(sigma * mu));
            let alpha = (0.99 * a_max).min(1.0);
            for (x, dx) in self.x.iter_mut().zip(&self.dx) {
                *x += alpha * dx;
            }
            for (ax, adx) in self.ax.iter_mut().zip(&self.adx) {
                *ax += alpha * adx;
            }
            for (z, dz) in self.z[..me].iter_mut().zip(&self.dz) {
                *z += alpha * dz;
            }
            for (((s, ds), z), dz) in self.s[me..]
                .iter_mut()
                .zip(&self.ds[me..])
                .zip(self.z[me..].iter_mut())
                .zip(&self.dz[me..])
            {
                *s = fmax(*s + alpha * ds, 1e-300);
                *z = fmax(*z + alpha * dz, 1e-300);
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
        for (zi, &r) in self.z.iter().zip(&self.perm) {
            z[r as usize] = *zi;
        }
        Ok(QpInfo {
            status,
            iterations: it,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_core::qp::{CscMatrix, StageStructure};

    #[test]
    fn lane_wise_norm_and_finiteness_test_every_entry() {
        for len in 0..11 {
            let v: Vec<f64> = (0..len).map(|i| (i as f64 - 4.5) * 1e3).collect();
            let want = v.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
            assert_eq!(norm_inf(&v), want, "len {len}");
            assert!(all_finite(&v), "len {len}");
            for k in 0..len {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut w = v.clone();
                    w[k] = bad;
                    assert!(!all_finite(&w), "len {len}, entry {k} = {bad}");
                }
                let mut w = v.clone();
                w[k] = f64::MAX;
                assert!(all_finite(&w) && norm_inf(&w) == f64::MAX);
            }
        }
    }

    /// `Aᵀy` over the nonzero rows of `y` equals the full product, entry
    /// for entry, for rows of one, two and more nonzeros.
    #[test]
    fn sparse_transpose_product_equals_the_full_one() {
        let n = 6;
        let mut ae = Vec::new();
        let mut m = 0;
        for c in 0..n {
            ae.push((m, c, 0.5 + c as f64));
            m += 1;
        }
        for c in 0..n - 1 {
            ae.push((m, c, -1.25));
            ae.push((m, c + 1, 0.75 + 0.1 * c as f64));
            m += 1;
        }
        for k in 0..3 {
            for c in 0..4 {
                ae.push((m, (c + k) % n, 0.3 * (c as f64 - 1.5) + 0.01 * k as f64));
            }
            m += 1;
        }
        let pe = (0..n).map(|c| (c, c, 2.0)).collect();
        let stages = StageStructure {
            stages: 3,
            nx: 2,
            globals: 0,
            reach: 2,
        };
        let p = nonnegative_qp(n, m, pe, ae, stages);
        let mut ipm = StageIpm::new();
        ipm.setup(&p, &QpSettings::default()).unwrap();
        ipm.rows.load(&p.a.nzval);
        for pattern in 0..16_u32 {
            let y: Vec<f64> = (0..m)
                .map(|r| {
                    if (r as u32 * 7 + pattern).is_multiple_of(3) {
                        1.0 + 0.37 * r as f64 - 0.11 * pattern as f64
                    } else {
                        0.0
                    }
                })
                .collect();
            let (mut full, mut sparse) = (vec![f64::NAN; n], vec![f64::NAN; n]);
            ipm.rows.mul_t(&y, &mut full);
            ipm.rows.mul_t_sparse(&y, &mut sparse);
            assert_eq!(full, sparse, "pattern {pattern}");
        }
    }

    /// `min ½xᵀPx` s.t. `A x ≤ 1` (every row a nonnegative cone), from
    /// (row, col, value) entries of the upper triangle of `P` and of `A`.
    fn nonnegative_qp(
        n: usize,
        m: usize,
        pe: Vec<(usize, usize, f64)>,
        ae: Vec<(usize, usize, f64)>,
        stages: StageStructure,
    ) -> QpProblem {
        QpProblem {
            p: csc(n, n, pe),
            q: vec![0.0; n],
            a: csc(m, n, ae),
            b: vec![1.0; m],
            cones: vec![Cone::Nonnegative(m)],
            stages: Some(stages),
        }
    }

    /// CSC from (row, col, value) entries sorted by column then row.
    fn csc(nrows: usize, ncols: usize, mut e: Vec<(usize, usize, f64)>) -> CscMatrix {
        e.sort_by_key(|&(r, c, _)| (c, r));
        let mut colptr = vec![0; ncols + 1];
        for &(_, c, _) in &e {
            colptr[c + 1] += 1;
        }
        for c in 0..ncols {
            colptr[c + 1] += colptr[c];
        }
        CscMatrix {
            nrows,
            ncols,
            colptr,
            rowval: e.iter().map(|t| t.0).collect(),
            nzval: e.iter().map(|t| t.2).collect(),
        }
    }

    /// The right-looking factor equals the left-looking one, on envelopes
    /// with stage rows of varying start, band globals and border globals.
    #[test]
    fn right_looking_factor_matches_left_looking_and_solves() {
        let mut st = 0x9e37_79b9_7f4a_7c15_u64;
        let mut rnd = move || {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            (st >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for &(t, nx, reach, globals) in &[(6, 3, 2, 0), (5, 2, 1, 2), (7, 4, 2, 1), (4, 6, 2, 3)] {
            let ns = t * nx;
            let n = ns + globals;
            let mut pe = Vec::new();
            for c in 0..n {
                for r in 0..=c {
                    let near = if c < ns {
                        c / nx - r / nx <= reach
                    } else {
                        r % 3 != 1
                    };
                    // Sparse off-diagonals (diagonal-only couplings in
                    // places), a dominant diagonal.
                    if r == c {
                        pe.push((r, c, 4.0 * n as f64));
                    } else if near && (r + c) % 2 == 0 {
                        pe.push((r, c, rnd()));
                    }
                }
            }
            // A few rows coupling neighbouring stages and a global.
            let mut ae = Vec::new();
            for k in 0..t - 1 {
                ae.push((k, k * nx, rnd()));
                ae.push((k, (k + 1) * nx + 1 % nx, rnd()));
                if globals > 0 {
                    ae.push((k, ns + k % globals, rnd()));
                }
            }
            let m = t - 1;
            let stages = StageStructure {
                stages: t,
                nx,
                globals,
                reach,
            };
            let p = nonnegative_qp(n, m, pe, ae, stages);
            let mut ipm = StageIpm::new();
            ipm.setup(&p, &QpSettings::default()).unwrap();
            ipm.rows.load(&p.a.nzval);
            for (&tg, &v) in ipm.ptgt.iter().zip(&p.p.nzval) {
                ipm.hp[tg as usize] += v;
            }
            for w in ipm.w.iter_mut() {
                *w = 1.0 + rnd();
            }
            ipm.assemble(false);
            let h0 = ipm.h.clone();
            assert!(ipm.factor_left());
            let (left, left_inv) = (ipm.h.clone(), ipm.inv_diag.clone());
            ipm.h.copy_from_slice(&h0);
            assert!(ipm.factor());
            for (k, (a, b)) in ipm.h.iter().zip(&left).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                    "{t} {nx} {reach} {globals}: entry {k}: {a} vs {b}"
                );
            }
            for (a, b) in ipm.inv_diag.iter().zip(&left_inv) {
                assert!((a - b).abs() <= 1e-12 * b.abs());
            }
            if globals > 0 && reach == 2 {
                assert!(!ipm.border.is_empty(), "the case has border rows");
            }
            // The solve with the factor: H y = r for the assembled H.
            let r: Vec<f64> = (0..n).map(|_| rnd()).collect();
            let mut y = r.clone();
            ipm.back_solve(&mut y);
            for i in 0..n {
                let mut hy = 0.0;
                for j in 0..n {
                    let (a, b) = if i >= j { (i, j) } else { (j, i) };
                    if b >= ipm.first[a] as usize {
                        hy += h0[ipm.base[a] + b] * y[j];
                    }
                }
                assert!(
                    (hy - r[i]).abs() <= 1e-10,
                    "{t} {nx} {reach} {globals}: row {i}: {hy} vs {}",
                    r[i]
                );
            }
        }
    }
}
