//! Cost and constraint terms of the sliding-window problem.
//!
//! A cost term is a sum of squares `J_t(Q) = ‖r(Q)‖²`; for the Gauss-Newton
//! QP it supplies its value, gradient and `2 JᵣᵀJᵣ` on a Hessian pattern fixed
//! at setup. A constraint term supplies rows `A δ + s = b, s ∈ K` that
//! linearize it at the present trajectory, on a pattern fixed at setup, and
//! the violation of the exact constraint. Terms may keep scratch buffers
//! (allocated when built), so their methods take `&mut self`.

use crate::model::{CurvatureStructure, KinematicModel};
use crate::qp::Cone;
use crate::window::{Eval, Layout, Weights};
use nalgebra::Vector3;

/// A least-squares cost term.
pub trait CostTerm<M: KinematicModel + ?Sized> {
    /// Name used in reports (`smooth`, `align`, `cont`, …).
    fn name(&self) -> &'static str;
    /// Hessian entries `(row, col)` with `row ≤ col` (upper triangle), in the
    /// order [`linearize`](Self::linearize) writes them. Called once.
    fn hessian_pattern(&self, layout: &Layout, out: &mut Vec<(usize, usize)>);
    /// The term's value at `e`.
    fn value(&mut self, e: &Eval<M>) -> f64;
    /// Add the gradient to `grad` and write the Gauss-Newton Hessian entries
    /// (pattern order) into `hess`.
    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]);
}

/// What a constraint limits (for reports).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConstraintKind {
    /// Segment curvature `κ ≤ κmax` [1/m].
    Curvature,
    /// Actuator (tendon) travel [m].
    Travel,
    /// Configuration rate [rad/s].
    Rate,
    /// Terminal reach `‖f_FK(q_T) − p_T‖ ≤ ε + slack` [m].
    Terminal,
    /// Anything else.
    Other,
}

/// Violation of an exact constraint: the largest, and the sum of the parts
/// beyond a dead zone (for the exact-penalty merit function, so that rows met
/// only to the QP's tolerance add no noise to it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Violation {
    /// Largest violation, in the constraint's units.
    pub max: f64,
    /// Sum of `max(0, v − dead_zone)` over rows.
    pub sum: f64,
    /// Violations up to this size are left out of `sum`.
    pub dead_zone: f64,
}

impl Violation {
    /// An empty accumulator with the given dead zone.
    pub fn with_dead_zone(dead_zone: f64) -> Self {
        Violation {
            max: 0.0,
            sum: 0.0,
            dead_zone,
        }
    }

    /// Record the violation `v` of one row (`v ≤ 0`: satisfied).
    pub fn add(&mut self, v: f64) {
        let v = v.max(0.0);
        self.max = self.max.max(v);
        self.sum += (v - self.dead_zone).max(0.0);
    }
}

/// A constraint term.
pub trait ConstraintTerm<M: KinematicModel + ?Sized> {
    /// Name used in reports (unique among a planner's constraint terms).
    fn name(&self) -> &str;
    /// What it limits.
    fn kind(&self) -> ConstraintKind;
    /// Its cones in row order; `conic` says whether second-order cones may be
    /// used (otherwise only `Zero`/`Nonnegative`).
    fn cones(&self, layout: &Layout, conic: bool, out: &mut Vec<Cone>);
    /// Jacobian entries `(row within this term, variable)` in the order
    /// [`linearize`](Self::linearize) writes them.
    fn jacobian_pattern(&self, layout: &Layout, conic: bool, out: &mut Vec<(usize, usize)>);
    /// Write the linearization at `e`: `a` (pattern order) and `b` (rows).
    fn linearize(&mut self, e: &Eval<M>, conic: bool, a: &mut [f64], b: &mut [f64]);
    /// Record the violation of the exact constraint at `e` in `out`.
    fn violation(&mut self, e: &Eval<M>, out: &mut Violation);
    /// Entries `(row, col)`, `row ≤ col`, of this term's contribution to the
    /// Hessian of the Lagrangian (its curvature weighted by its multipliers),
    /// in the order [`add_hessian`](Self::add_hessian) writes them. Default:
    /// none (a linear constraint, or one exact in its cone).
    fn hessian_pattern(&self, layout: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        let _ = (layout, conic, out);
    }
    /// Write a positive-semidefinite approximation of `Σ z_r ∇²c_r` at `e`
    /// (pattern order) given this term's multipliers `z` (its rows of the
    /// last QP).
    fn add_hessian(&mut self, e: &Eval<M>, conic: bool, z: &[f64], hess: &mut [f64]) {
        let _ = (e, conic, z, hess);
    }
}

/// A problem: cost and constraint terms, handed to the planner builder.
pub struct TermSet<M: ?Sized> {
    /// Cost terms.
    pub costs: Vec<Box<dyn CostTerm<M>>>,
    /// Constraint terms.
    pub constraints: Vec<Box<dyn ConstraintTerm<M>>>,
}

/// The paper's problem (Eq. 16–17) with the limits of a real robot:
/// smoothness, alignment and continuity costs with `weights`; curvature,
/// terminal (slack-relaxed), tendon-travel and rate constraints from the
/// model's limits. Errors if the weights do not fit the model.
pub fn paper<M: KinematicModel + 'static>(
    model: &M,
    weights: &Weights,
) -> Result<TermSet<M>, crate::window::WindowError> {
    weights.validate(model.dof())?;
    Ok(TermSet {
        costs: vec![
            Box::new(Stencil::Smooth {
                accel: weights.accel.clone(),
            }),
            Box::new(Alignment {
                align: weights.align,
                lambda_align: weights.lambda_align,
            }),
            Box::new(Stencil::Continuity {
                lambda_vel: weights.lambda_vel,
                vel: weights.vel.clone(),
            }),
        ],
        constraints: vec![
            Box::new(CurvatureLimit::new(model)),
            Box::new(Terminal),
            Box::new(TravelLimit::new(model)),
            Box::new(RateLimit::new(model)),
        ],
    })
}

/// Upper-triangle pattern of the dense `n × n` block of node `j`.
fn node_block(l: &Layout, j: isize, out: &mut Vec<(usize, usize)>) {
    for b in 0..l.n {
        for a in 0..=b {
            out.push((l.var(j, a).unwrap(), l.var(j, b).unwrap()));
        }
    }
}

// ---------------------------------------------------------------- costs

/// The linear finite-difference terms of Eq. 16: acceleration smoothness
/// `Σ_{i=0}^{T−1} ‖(q_{i+1} − 2q_i + q_{i−1})/dt²‖²_{W_a}` and velocity
/// continuity `λ2 Σ_{i=0}^{T−1} ‖q_{i+1} − q_i‖²_{W_v}`.
#[derive(Debug, Clone, PartialEq)]
pub enum Stencil {
    /// Acceleration smoothness (`smooth`) with `W_a` (one entry per
    /// coordinate).
    Smooth {
        /// `W_a` diagonal [1/(rad/s²)²].
        accel: Vec<f64>,
    },
    /// Velocity continuity (`cont`) with `λ2` and `W_v`.
    Continuity {
        /// `λ2`.
        lambda_vel: f64,
        /// `W_v` diagonal [1/rad²].
        vel: Vec<f64>,
    },
}

impl Stencil {
    /// (first node offset relative to i, coefficients) of residual i.
    fn coefs(&self) -> (isize, &'static [f64]) {
        match self {
            Stencil::Smooth { .. } => (-1, &[1.0, -2.0, 1.0]),
            Stencil::Continuity { .. } => (0, &[-1.0, 1.0]),
        }
    }

    /// Residual scale and weight of coordinate c: J = Σ weight·(scale·Σ coef q)².
    fn scale_weight<M: ?Sized>(&self, e: &Eval<M>, c: usize) -> (f64, f64) {
        match self {
            Stencil::Smooth { accel } => (1.0 / (e.window.dt * e.window.dt), accel[c]),
            Stencil::Continuity { lambda_vel, vel } => (1.0, lambda_vel * vel[c]),
        }
    }
}

impl<M: KinematicModel + ?Sized> CostTerm<M> for Stencil {
    fn name(&self) -> &'static str {
        match self {
            Stencil::Smooth { .. } => "smooth",
            Stencil::Continuity { .. } => "cont",
        }
    }

    fn hessian_pattern(&self, l: &Layout, out: &mut Vec<(usize, usize)>) {
        let (first, coefs) = self.coefs();
        for i in 0..l.horizon as isize {
            for c in 0..l.n {
                for a in 0..coefs.len() {
                    for b in a..coefs.len() {
                        if let (Some(va), Some(vb)) = (
                            l.var(i + first + a as isize, c),
                            l.var(i + first + b as isize, c),
                        ) {
                            out.push((va.min(vb), va.max(vb)));
                        }
                    }
                }
            }
        }
    }

    fn value(&mut self, e: &Eval<M>) -> f64 {
        let (first, coefs) = self.coefs();
        let mut sum = 0.0;
        for i in 0..e.layout.horizon as isize {
            for c in 0..e.layout.n {
                let (scale, w) = self.scale_weight(e, c);
                let r: f64 = coefs
                    .iter()
                    .enumerate()
                    .map(|(k, a)| a * e.node(i + first + k as isize)[c])
                    .sum::<f64>()
                    * scale;
                sum += w * r * r;
            }
        }
        sum
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let (first, coefs) = self.coefs();
        let l = e.layout;
        let mut k = 0;
        for i in 0..l.horizon as isize {
            for c in 0..l.n {
                let (scale, w) = self.scale_weight(e, c);
                let r: f64 = coefs
                    .iter()
                    .enumerate()
                    .map(|(j, a)| a * e.node(i + first + j as isize)[c])
                    .sum::<f64>()
                    * scale;
                for a in 0..coefs.len() {
                    let na = i + first + a as isize;
                    if let Some(va) = l.var(na, c) {
                        grad[va] += 2.0 * w * r * coefs[a] * scale;
                    }
                    for b in a..coefs.len() {
                        if l.var(na, c).is_some() && l.var(i + first + b as isize, c).is_some() {
                            hess[k] = 2.0 * w * coefs[a] * coefs[b] * scale * scale;
                            k += 1;
                        }
                    }
                }
            }
        }
    }
}

/// Tip alignment `λ1 Σ_{i=0}^{T} ‖f_FK(q_i) − p(t_i)‖²_{W_p}` (`align`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Alignment {
    /// `W_p` diagonal, per world axis [1/m²].
    pub align: [f64; 3],
    /// `λ1`.
    pub lambda_align: f64,
}

impl<M: KinematicModel + ?Sized> CostTerm<M> for Alignment {
    fn name(&self) -> &'static str {
        "align"
    }

    fn hessian_pattern(&self, l: &Layout, out: &mut Vec<(usize, usize)>) {
        for j in 1..=l.horizon as isize {
            node_block(l, j, out);
        }
    }

    fn value(&mut self, e: &Eval<M>) -> f64 {
        let w = *self;
        (0..=e.layout.horizon)
            .map(|i| {
                let d = e.tip_error(i);
                w.lambda_align
                    * (w.align[0] * d.x * d.x + w.align[1] * d.y * d.y + w.align[2] * d.z * d.z)
            })
            .sum()
    }

    fn linearize(&mut self, e: &Eval<M>, grad: &mut [f64], hess: &mut [f64]) {
        let l = e.layout;
        let w = *self;
        let wd = [
            w.lambda_align * w.align[0],
            w.lambda_align * w.align[1],
            w.lambda_align * w.align[2],
        ];
        let mut k = 0;
        for j in 1..=l.horizon {
            let d = e.tip_error(j);
            let jac = &e.jacs[j];
            for b in 0..l.n {
                let vb = l.var(j as isize, b).unwrap();
                grad[vb] += 2.0
                    * (wd[0] * d.x * jac[(0, b)]
                        + wd[1] * d.y * jac[(1, b)]
                        + wd[2] * d.z * jac[(2, b)]);
                for a in 0..=b {
                    hess[k] = 2.0
                        * (wd[0] * jac[(0, a)] * jac[(0, b)]
                            + wd[1] * jac[(1, a)] * jac[(1, b)]
                            + wd[2] * jac[(2, a)] * jac[(2, b)]);
                    k += 1;
                }
            }
        }
    }
}

// ---------------------------------------------------------- constraints

/// Rate limits `|q_{i+1,c} − q_{i,c}| ≤ q̇max_c·dt` for `i = 0 … T−1`.
#[derive(Debug, Clone)]
pub struct RateLimit {
    /// (coordinate, limit [unit/s]) for the coordinates that have a finite limit.
    limits: Vec<(usize, f64)>,
}

impl RateLimit {
    /// From the model's rate limits.
    pub fn new<M: KinematicModel + ?Sized>(model: &M) -> Self {
        let mut r = vec![0.0; model.dof()];
        model.rate_limits(&mut r);
        RateLimit {
            limits: r
                .into_iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .collect(),
        }
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for RateLimit {
    fn name(&self) -> &'static str {
        "rate"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Rate
    }
    fn cones(&self, l: &Layout, _: bool, out: &mut Vec<Cone>) {
        out.push(Cone::Nonnegative(2 * l.horizon * self.limits.len()));
    }
    fn jacobian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        let mut row = 0;
        for i in 0..l.horizon as isize {
            for &(c, _) in &self.limits {
                for _sign in 0..2 {
                    out.push((row, l.var(i + 1, c).unwrap()));
                    if let Some(v) = l.var(i, c) {
                        out.push((row, v));
                    }
                    row += 1;
                }
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, _: bool, a: &mut [f64], b: &mut [f64]) {
        let (mut k, mut row) = (0, 0);
        for i in 0..e.layout.horizon as isize {
            for &(c, rate) in &self.limits {
                let dq = e.node(i + 1)[c] - e.node(i)[c];
                let lim = rate * e.window.dt;
                for sign in [1.0, -1.0] {
                    // sign·(δ_{i+1} − δ_i) ≤ lim − sign·dq
                    a[k] = sign;
                    k += 1;
                    if i >= 1 {
                        a[k] = -sign;
                        k += 1;
                    }
                    b[row] = lim - sign * dq;
                    row += 1;
                }
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for i in 0..e.layout.horizon as isize {
            for &(c, rate) in &self.limits {
                v.add((e.node(i + 1)[c] - e.node(i)[c]).abs() / e.window.dt - rate);
            }
        }
    }
}

/// Actuator travel limits `lo ≤ a(q_j) ≤ hi` at the free nodes, linearized
/// with the model's actuator Jacobian (exact for tendon-driven PCC, where the
/// map is linear).
#[derive(Debug, Clone)]
pub struct TravelLimit {
    /// Actuators with at least one finite limit: (index, lo, hi).
    rows: Vec<(usize, f64, f64)>,
    /// Structural nonzeros of the Jacobian: per kept actuator, coordinates.
    cols: Vec<Vec<usize>>,
    disp: Vec<f64>,
    jac: Vec<f64>,
}

impl TravelLimit {
    /// From the model's actuators (pattern taken from the Jacobian at a
    /// generic configuration, so structural zeros are dropped).
    pub fn new<M: KinematicModel + ?Sized>(model: &M) -> Self {
        let (m, n) = (model.actuator_count(), model.dof());
        let mut lim = vec![(f64::NEG_INFINITY, f64::INFINITY); m];
        model.actuator_limits(&mut lim);
        let mut jac = vec![0.0; m * n];
        let q: Vec<f64> = (0..n).map(|i| 0.1 + 0.037 * i as f64).collect();
        let _ = model.actuator_jacobian(&q, &mut jac);
        let linear = model.actuators_linear();
        let row = |i: usize| &jac[i * n..(i + 1) * n];
        let same = |a: &[f64], b: &[f64], sign: f64| {
            a.iter()
                .zip(b)
                .all(|(x, y)| (x - sign * y).abs() <= 1e-12 * (1.0 + x.abs()))
        };
        let mut rows: Vec<(usize, f64, f64)> = Vec::new();
        for (i, &(lo, hi)) in lim.iter().enumerate() {
            if !(lo.is_finite() || hi.is_finite()) {
                continue;
            }
            // With a linear map, a row equal to a kept one (or its negative
            // with mirrored limits) is the same constraint: keep one, so QP
            // backends see no duplicate rows.
            let duplicate = linear
                && rows.iter().any(|&(k, lk, hk)| {
                    (same(row(i), row(k), 1.0) && lo == lk && hi == hk)
                        || (same(row(i), row(k), -1.0) && lo == -hk && hi == -lk)
                });
            // With a linear map, a row the curvature limits already imply is
            // dropped: |a_i(q)| ≤ Σ_s ‖G_i,s‖·κmax_s/scale_s over the cone
            // blocks (when every coordinate it touches lies in one).
            let implied = linear
                && implied_by_curvature(model, row(i)).is_some_and(|bound| bound <= hi.min(-lo));
            if !duplicate && !implied {
                rows.push((i, lo, hi));
            }
        }
        let cols = rows
            .iter()
            .map(|&(i, _, _)| (0..n).filter(|&c| jac[i * n + c] != 0.0).collect())
            .collect();
        TravelLimit {
            rows,
            cols,
            disp: vec![0.0; m],
            jac,
        }
    }
}

/// Largest `|g·q|` over the curvature-feasible set, when `g` only touches
/// coordinates inside norm-structured curvature blocks.
fn implied_by_curvature<M: KinematicModel + ?Sized>(model: &M, g: &[f64]) -> Option<f64> {
    let mut covered = vec![false; g.len()];
    let mut bound = 0.0;
    for s in 0..model.segment_count() {
        if let CurvatureStructure::ScaledNorm { offset, len, scale } = model.curvature_structure(s)
        {
            let norm = g[offset..offset + len]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt();
            bound += norm * model.curvature_limit(s) / scale;
            covered[offset..offset + len]
                .iter_mut()
                .for_each(|c| *c = true);
        }
    }
    g.iter()
        .zip(&covered)
        .all(|(v, c)| *v == 0.0 || *c)
        .then_some(bound)
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for TravelLimit {
    fn name(&self) -> &'static str {
        "travel"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Travel
    }
    fn cones(&self, l: &Layout, _: bool, out: &mut Vec<Cone>) {
        out.push(Cone::Nonnegative(2 * l.horizon * self.rows.len()));
    }
    fn jacobian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        let mut row = 0;
        for j in 1..=l.horizon as isize {
            for cols in &self.cols {
                for _ in 0..2 {
                    out.extend(cols.iter().map(|&c| (row, l.var(j, c).unwrap())));
                    row += 1;
                }
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, _: bool, a: &mut [f64], b: &mut [f64]) {
        let n = e.layout.n;
        let (mut k, mut row) = (0, 0);
        for j in 1..=e.layout.horizon as isize {
            let q = e.node(j);
            let ok = e.model.actuator_displacements(q, &mut self.disp).is_ok()
                && e.model.actuator_jacobian(q, &mut self.jac).is_ok();
            for (r, &(i, lo, hi)) in self.rows.iter().enumerate() {
                let d = if ok { self.disp[i] } else { f64::NAN };
                for (sign, bound) in [(1.0, hi), (-1.0, -lo)] {
                    // sign·G δ ≤ bound − sign·a(q); an infinite bound becomes a large one.
                    for &c in &self.cols[r] {
                        a[k] = sign * self.jac[i * n + c];
                        k += 1;
                    }
                    b[row] = if bound.is_finite() {
                        bound - sign * d
                    } else {
                        1e20
                    };
                    row += 1;
                }
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for j in 1..=e.layout.horizon as isize {
            if e.model
                .actuator_displacements(e.node(j), &mut self.disp)
                .is_err()
            {
                v.add(f64::INFINITY);
                continue;
            }
            for &(i, lo, hi) in &self.rows {
                v.add(self.disp[i] - hi);
                v.add(lo - self.disp[i]);
            }
        }
    }
}

/// Sides of the polygon that bounds a linearized curvature disk (QP-only
/// backends): the circumscribed square, so it never cuts off feasible points.
const POLYGON: usize = 4;

/// Curvature limits `κ_s(q_j) ≤ κmax_s` at every free node and segment.
///
/// With a conic backend and the bending-vector structure this is the exact
/// cone `‖θ_s‖ ≤ κmax_s·L_s`. Otherwise the norm is linearized at the present
/// point (`θ̂ᵀ(θ + δ) ≤ κmax L`, exact at a converged point) and the
/// circumscribed square bounds the step.
#[derive(Debug, Clone)]
pub struct CurvatureLimit {
    segments: Vec<(CurvatureStructure, f64)>,
    grad: Vec<f64>,
}

impl CurvatureLimit {
    /// From the model's segments.
    pub fn new<M: KinematicModel + ?Sized>(model: &M) -> Self {
        CurvatureLimit {
            segments: (0..model.segment_count())
                .map(|s| (model.curvature_structure(s), model.curvature_limit(s)))
                .collect(),
            grad: vec![0.0; model.dof()],
        }
    }

    fn rows(structure: &CurvatureStructure, conic: bool) -> usize {
        match *structure {
            CurvatureStructure::ScaledNorm { len, .. } if conic => 1 + len,
            CurvatureStructure::ScaledNorm { len: 2, .. } => 1 + POLYGON,
            CurvatureStructure::ScaledNorm { len, .. } => 1 + 2 * len,
            CurvatureStructure::General => 1,
        }
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for CurvatureLimit {
    fn name(&self) -> &'static str {
        "curvature"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Curvature
    }
    fn cones(&self, l: &Layout, conic: bool, out: &mut Vec<Cone>) {
        for _ in 0..l.horizon {
            for (s, _) in &self.segments {
                let rows = Self::rows(s, conic);
                out.push(match s {
                    CurvatureStructure::ScaledNorm { .. } if conic => Cone::SecondOrder(rows),
                    _ => Cone::Nonnegative(rows),
                });
            }
        }
    }
    fn jacobian_pattern(&self, l: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        let mut row = 0;
        for j in 1..=l.horizon as isize {
            for (s, _) in &self.segments {
                match *s {
                    CurvatureStructure::ScaledNorm { offset, len, .. } if conic => {
                        out.extend((0..len).map(|k| (row + 1 + k, l.var(j, offset + k).unwrap())));
                    }
                    CurvatureStructure::ScaledNorm { offset, len, .. } => {
                        let rows = Self::rows(s, conic);
                        for r in 0..rows {
                            out.extend((0..len).map(|k| (row + r, l.var(j, offset + k).unwrap())));
                        }
                    }
                    CurvatureStructure::General => {
                        out.extend((0..l.n).map(|c| (row, l.var(j, c).unwrap())))
                    }
                }
                row += Self::rows(s, conic);
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, conic: bool, a: &mut [f64], b: &mut [f64]) {
        let (mut k, mut row) = (0, 0);
        for j in 1..=e.layout.horizon as isize {
            let q = e.node(j);
            for (seg, &(s, kmax)) in self.segments.iter().enumerate() {
                match s {
                    CurvatureStructure::ScaledNorm { offset, len, scale } => {
                        let radius = kmax / scale;
                        let blk = &q[offset..offset + len];
                        if conic {
                            // s = (R, θ + δ) ∈ SOC:  A = [0; −I], b = (R, θ).
                            b[row] = radius;
                            for (i, t) in blk.iter().enumerate() {
                                a[k] = -1.0;
                                k += 1;
                                b[row + 1 + i] = *t;
                            }
                        } else {
                            // Tangent row: θ̂ᵀ δ ≤ R − ‖θ‖ (an empty row at θ = 0,
                            // where the polygon alone bounds the step).
                            let norm = blk.iter().map(|t| t * t).sum::<f64>().sqrt();
                            for i in 0..len {
                                a[k] = if norm > 0.0 { blk[i] / norm } else { 0.0 };
                                k += 1;
                            }
                            b[row] = radius - norm;
                            // Outer polygon (len 2) or box: uᵀδ ≤ R − uᵀθ.
                            let mut r = row + 1;
                            if len == 2 {
                                for p in 0..POLYGON {
                                    let (sn, cs) = (std::f64::consts::TAU * p as f64
                                        / POLYGON as f64)
                                        .sin_cos();
                                    a[k] = cs;
                                    a[k + 1] = sn;
                                    k += 2;
                                    b[r] = radius - (cs * blk[0] + sn * blk[1]);
                                    r += 1;
                                }
                            } else {
                                for i in 0..len {
                                    for sign in [1.0, -1.0] {
                                        for m in 0..len {
                                            a[k] = if m == i { sign } else { 0.0 };
                                            k += 1;
                                        }
                                        b[r] = radius - sign * blk[i];
                                        r += 1;
                                    }
                                }
                            }
                        }
                    }
                    CurvatureStructure::General => {
                        let kappa = e.model.curvature(q, seg).unwrap_or(f64::NAN);
                        if e.model.curvature_gradient(q, seg, &mut self.grad).is_err() {
                            self.grad.fill(0.0);
                        }
                        for c in 0..e.layout.n {
                            a[k] = self.grad[c];
                            k += 1;
                        }
                        b[row] = kmax - kappa;
                    }
                }
                row += Self::rows(&s, conic);
            }
        }
    }
    fn hessian_pattern(&self, l: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        if conic {
            return;
        }
        for j in 1..=l.horizon as isize {
            for (s, _) in &self.segments {
                if let CurvatureStructure::ScaledNorm { offset, len, .. } = *s {
                    for b in 0..len {
                        for a in 0..=b {
                            out.push((
                                l.var(j, offset + a).unwrap(),
                                l.var(j, offset + b).unwrap(),
                            ));
                        }
                    }
                }
            }
        }
    }
    /// QP-only backends: `λ ∇²‖θ‖ = (λ/‖θ‖)(I − θ̂θ̂ᵀ)` for the linearized
    /// norm (λ the tangent row's multiplier), so the SQP converges as fast as
    /// with the exact cone.
    fn add_hessian(&mut self, e: &Eval<M>, conic: bool, z: &[f64], hess: &mut [f64]) {
        if conic {
            return;
        }
        let (mut k, mut row) = (0, 0);
        for j in 1..=e.layout.horizon as isize {
            let q = e.node(j);
            for (s, _) in &self.segments {
                if let CurvatureStructure::ScaledNorm { offset, len, .. } = *s {
                    let blk = &q[offset..offset + len];
                    let norm = blk.iter().map(|t| t * t).sum::<f64>().sqrt();
                    let w = if norm > 1e-9 {
                        z[row].max(0.0) / norm
                    } else {
                        0.0
                    };
                    for b in 0..len {
                        for a in 0..=b {
                            let delta = if a == b { 1.0 } else { 0.0 };
                            hess[k] = if norm > 1e-9 {
                                w * (delta - blk[a] * blk[b] / (norm * norm))
                            } else {
                                0.0
                            };
                            k += 1;
                        }
                    }
                }
                row += Self::rows(s, conic);
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for j in 1..=e.layout.horizon as isize {
            for (seg, &(_, kmax)) in self.segments.iter().enumerate() {
                v.add(e.model.curvature(e.node(j), seg).unwrap_or(f64::INFINITY) - kmax);
            }
        }
    }
}

/// The terminal constraint of Eq. 17 relaxed by a slack `σ`:
/// `‖f_FK(q_T) − p(t_T)‖ ≤ ε_terminal + σ`. The planner owns `σ`: it keeps
/// `σ ≥ 0` and adds `ρ·σ` to the cost (an exact L1 penalty), so `σ = 0`
/// whenever the target is reachable.
#[derive(Debug, Clone, Copy, Default)]
pub struct Terminal;

impl Terminal {
    fn rows(conic: bool) -> usize {
        if conic {
            4
        } else {
            1 + 6
        }
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for Terminal {
    fn name(&self) -> &'static str {
        "terminal"
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Terminal
    }
    fn cones(&self, _: &Layout, conic: bool, out: &mut Vec<Cone>) {
        out.push(if conic {
            Cone::SecondOrder(4)
        } else {
            Cone::Nonnegative(Self::rows(false))
        });
    }
    fn jacobian_pattern(&self, l: &Layout, conic: bool, out: &mut Vec<(usize, usize)>) {
        let t = l.horizon as isize;
        let sl = l.slack();
        if conic {
            out.push((0, sl));
            for d in 0..3 {
                out.extend((0..l.n).map(|c| (1 + d, l.var(t, c).unwrap())));
            }
        } else {
            for r in 0..Self::rows(false) {
                out.extend((0..l.n).map(|c| (r, l.var(t, c).unwrap())));
                out.push((r, sl));
            }
        }
    }
    fn linearize(&mut self, e: &Eval<M>, conic: bool, a: &mut [f64], b: &mut [f64]) {
        let l = e.layout;
        let t = l.horizon;
        let err = e.tip_error(t);
        let jac = &e.jacs[t];
        let eps = e.window.terminal_tolerance + e.slack;
        let mut k = 0;
        if conic {
            // s = (ε + σ + δσ, e + J δ) ∈ SOC.
            a[k] = -1.0;
            k += 1;
            b[0] = eps;
            for d in 0..3 {
                for c in 0..l.n {
                    a[k] = -jac[(d, c)];
                    k += 1;
                }
                b[1 + d] = err[d];
            }
        } else {
            // Rows uᵀ(e + J δ) ≤ ε + σ + δσ for u = ê (tangent) and ±axes (box).
            let norm = err.norm();
            let hat = if norm > 0.0 {
                err / norm
            } else {
                Vector3::zeros()
            };
            let dirs = [
                hat,
                Vector3::x(),
                -Vector3::x(),
                Vector3::y(),
                -Vector3::y(),
                Vector3::z(),
                -Vector3::z(),
            ];
            for (r, u) in dirs.iter().enumerate() {
                for c in 0..l.n {
                    a[k] = u.x * jac[(0, c)] + u.y * jac[(1, c)] + u.z * jac[(2, c)];
                    k += 1;
                }
                a[k] = -1.0;
                k += 1;
                b[r] = eps - u.dot(&err);
            }
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        v.add(e.tip_error(e.layout.horizon).norm() - e.window.terminal_tolerance - e.slack);
    }
    fn hessian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        node_block(l, l.horizon as isize, out);
    }
    /// `λ ∇²‖e‖ ≈ (λ/‖e‖)·Jᵀ(I − êêᵀ)J` (the Gauss-Newton part of the norm's
    /// Hessian), λ the multiplier of the norm constraint.
    fn add_hessian(&mut self, e: &Eval<M>, conic: bool, z: &[f64], hess: &mut [f64]) {
        let l = e.layout;
        let err = e.tip_error(l.horizon);
        let norm = err.norm().max(1e-9);
        let hat = err / norm;
        // Conic: z = (λ, −λ ê…) with λ = z₀; QP-only: the tangent row's multiplier.
        let lambda = z[0].max(0.0) / norm;
        let jac = &e.jacs[l.horizon];
        let _ = conic;
        let mut k = 0;
        for b in 0..l.n {
            let jb = Vector3::new(jac[(0, b)], jac[(1, b)], jac[(2, b)]);
            let pb = jb - hat * hat.dot(&jb);
            for a in 0..=b {
                let ja = Vector3::new(jac[(0, a)], jac[(1, a)], jac[(2, a)]);
                hess[k] = lambda * ja.dot(&pb);
                k += 1;
            }
        }
    }
}

/// The tip stays on one side of a plane at every free node:
/// `n̂ · (f_FK(q_j) − point) ≥ 0` for `j = 1 … T` (a table, a wall, the
/// person's side of the workspace), linearized with the tip Jacobian.
#[derive(Debug, Clone, PartialEq)]
pub struct TipHalfSpace {
    name: String,
    point: Vector3<f64>,
    normal: Vector3<f64>,
}

impl TipHalfSpace {
    /// The half-space `{p : normal · (p − point) ≥ 0}` [m, world]; `None` if
    /// `normal` is zero or not finite. `name` appears in reports.
    pub fn new(name: impl Into<String>, point: Vector3<f64>, normal: Vector3<f64>) -> Option<Self> {
        let normal = normal.try_normalize(1e-12)?;
        (point.iter().chain(normal.iter()).all(|v| v.is_finite())).then(|| TipHalfSpace {
            name: name.into(),
            point,
            normal,
        })
    }

    /// Signed distance of `p` from the plane (positive: inside) [m].
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(&(p - self.point))
    }
}

impl<M: KinematicModel + ?Sized> ConstraintTerm<M> for TipHalfSpace {
    fn name(&self) -> &str {
        &self.name
    }
    fn kind(&self) -> ConstraintKind {
        ConstraintKind::Other
    }
    fn cones(&self, l: &Layout, _: bool, out: &mut Vec<Cone>) {
        out.push(Cone::Nonnegative(l.horizon));
    }
    fn jacobian_pattern(&self, l: &Layout, _: bool, out: &mut Vec<(usize, usize)>) {
        for j in 1..=l.horizon {
            out.extend((0..l.n).map(|c| (j - 1, l.var(j as isize, c).unwrap())));
        }
    }
    fn linearize(&mut self, e: &Eval<M>, _: bool, a: &mut [f64], b: &mut [f64]) {
        // s = d(q) + n̂ᵀJ δ ≥ 0  ⇔  (−n̂ᵀJ) δ + s = d(q).
        let mut k = 0;
        for j in 1..=e.layout.horizon {
            let jac = &e.jacs[j];
            for c in 0..e.layout.n {
                a[k] = -(self.normal.x * jac[(0, c)]
                    + self.normal.y * jac[(1, c)]
                    + self.normal.z * jac[(2, c)]);
                k += 1;
            }
            b[j - 1] = self.distance(&e.tips[j]);
        }
    }
    fn violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        for j in 1..=e.layout.horizon {
            v.add(-self.distance(&e.tips[j]));
        }
    }
}
