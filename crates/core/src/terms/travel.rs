//! Actuator (tendon) travel limits.

use super::{ConstraintKind, ConstraintTerm, Violation};
use crate::model::{CurvatureStructure, KinematicModel};
use crate::qp::Cone;
use crate::window::{Eval, Layout};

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
    /// The model's map is linear: `jac` (taken once in `new`) is exact at
    /// every node and is not re-evaluated, and the displacements the term
    /// needs are `d0 + jac·q`, row by row (a node's QP rows need 2 of the
    /// paper robot's 12 actuators; see [`linear_displacements`]).
    ///
    /// [`linear_displacements`]: Self::linear_displacements
    linear: bool,
    /// The violation's rows: the QP rows first, then every other actuator
    /// with a finite limit, including the rows dropped from the QP as
    /// duplicates or as implied by the curvature limits (the violation of a
    /// plan is measured on all of them: an unconverged or
    /// curvature-violating plan may exceed a dropped row's limit):
    /// (actuator, lo, hi), and with a linear map their Jacobian
    /// rows (`n` each, contiguous) and offsets, so that a node's
    /// displacements are one small matrix-vector product.
    checked: Vec<(usize, f64, f64)>,
    checked_jac: Vec<f64>,
    checked_d0: Vec<f64>,
    /// The model's norm-structured curvature blocks (offset, length) and
    /// the square of `(1 − 1e-9)·κmax/scale`, the largest `‖q_b‖` its
    /// curvature limit allows, less a margin: at a node within all of them,
    /// the rows of `checked` left out of the QP as implied by the curvature
    /// limits (flagged in `implied`) hold, with the margin far above the
    /// rounding of their evaluation, and are not evaluated (see
    /// `add_violations`).
    blocks: Vec<(usize, usize)>,
    cap2: Vec<f64>,
    implied: Vec<bool>,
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
        let jac_ok =
            model.actuator_jacobian(&q, &mut jac).is_ok() && jac.iter().all(|v| v.is_finite());
        let linear = model.actuators_linear();
        let row = |i: usize| &jac[i * n..(i + 1) * n];
        let same = |a: &[f64], b: &[f64], sign: f64| {
            a.iter()
                .zip(b)
                .all(|(x, y)| (x - sign * y).abs() <= 1e-12 * (1.0 + x.abs()))
        };
        let mut rows: Vec<(usize, f64, f64)> = Vec::new();
        let mut limited: Vec<(usize, f64, f64)> = Vec::new();
        for (i, &(lo, hi)) in lim.iter().enumerate() {
            if !(lo.is_finite() || hi.is_finite()) {
                continue;
            }
            limited.push((i, lo, hi));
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
        // The row-by-row evaluation `d0 + jac·q` only with a map that gave
        // a finite offset and Jacobian (otherwise every node asks the model,
        // which reports its own failures).
        let mut d0 = vec![0.0; m];
        let linear = linear
            && jac_ok
            && model.actuator_displacements(&vec![0.0; n], &mut d0).is_ok()
            && d0.iter().all(|v| v.is_finite());
        let checked: Vec<(usize, f64, f64)> = rows
            .iter()
            .copied()
            .chain(
                limited
                    .iter()
                    .copied()
                    .filter(|&(i, _, _)| rows.iter().all(|&(k, _, _)| k != i)),
            )
            .collect();
        let checked_jac = checked
            .iter()
            .flat_map(|&(i, _, _)| jac[i * n..(i + 1) * n].iter().copied())
            .collect();
        let checked_d0 = checked.iter().map(|&(i, _, _)| d0[i]).collect();
        let (mut blocks, mut caps) = (Vec::new(), Vec::new());
        for s in 0..model.segment_count() {
            if let CurvatureStructure::ScaledNorm { offset, len, scale } =
                model.curvature_structure(s)
            {
                blocks.push((offset, len));
                caps.push(model.curvature_limit(s) / scale);
            }
        }
        let blocks_ok = blocks.iter().all(|&(o, l)| o + l <= n)
            && caps.iter().all(|c: &f64| c.is_finite() && *c >= 0.0);
        // Implied at a node within the caps: `|g·q| ≤ Σ_b ‖g_b‖·cap_b = S`
        // there, so `S ≤ min(hi − d0, d0 − lo)` (and `|d0|` not so large
        // that its rounding matters against the 1e-9 margin) proves the row.
        let implied = checked[rows.len()..]
            .iter()
            .map(|&(i, lo, hi)| {
                let g = &jac[i * n..(i + 1) * n];
                let covered = (0..n)
                    .all(|c| g[c] == 0.0 || blocks.iter().any(|&(o, l)| (o..o + l).contains(&c)));
                let bound: f64 = blocks
                    .iter()
                    .zip(&caps)
                    .map(|(&(o, l), cap)| {
                        g[o..o + l].iter().map(|v| v * v).sum::<f64>().sqrt() * cap
                    })
                    .sum();
                let room = (hi - d0[i]).min(d0[i] - lo);
                linear
                    && !(lo.is_nan() || hi.is_nan())
                    && blocks_ok
                    && covered
                    && bound > 0.0
                    && bound * (1.0 + 1e-12) <= room
                    && d0[i].abs() <= 1e4 * bound
            })
            .collect();
        let cap2 = caps.iter().map(|c| (c * (1.0 - 1e-9)).powi(2)).collect();
        TravelLimit {
            rows,
            cols,
            disp: vec![0.0; m],
            jac,
            linear,
            checked,
            checked_jac,
            checked_d0,
            blocks,
            cap2,
            implied,
        }
    }

    /// The displacements at the node `q` of the actuators in the QP rows
    /// (the others in `disp` are left as they are); `false` if the model
    /// failed.
    fn displacements<M: KinematicModel + ?Sized>(&mut self, model: &M, q: &[f64]) -> bool {
        if !self.linear {
            return model.actuator_displacements(q, &mut self.disp).is_ok();
        }
        let ds = Self::linear_displacements(&self.checked_jac, &self.checked_d0, q);
        for (d, &(i, _, _)) in ds.zip(&self.rows) {
            self.disp[i] = d;
        }
        true
    }

    /// With a linear map: the displacements `d0 + G q` of the rows of
    /// `checked`, in order, at the node `q`.
    fn linear_displacements<'a>(
        jac: &'a [f64],
        d0: &'a [f64],
        q: &'a [f64],
    ) -> impl Iterator<Item = f64> + 'a {
        jac.chunks_exact(q.len())
            .zip(d0)
            .map(move |(row, &d0)| Self::displacement(row, d0, q))
    }

    /// With a linear map: one row's displacement `d0 + g·q`.
    #[inline]
    fn displacement(row: &[f64], d0: f64, q: &[f64]) -> f64 {
        d0 + row.iter().zip(q).map(|(a, b)| a * b).sum::<f64>()
    }

    /// Add every node's violations of the limits of `set`'s rows to `v`.
    fn add_violations<M: KinematicModel + ?Sized>(
        &mut self,
        e: &Eval<M>,
        set: RowSet,
        v: &mut Violation,
    ) {
        let (from, to) = match set {
            RowSet::Qp => (0, self.rows.len()),
            RowSet::Redundant => (self.rows.len(), self.checked.len()),
        };
        // (Without rows a linear map has nothing to evaluate; a non-linear
        // one is still asked for the QP rows' set, so that its failure at
        // a node counts as an unbounded violation.)
        if from == to && (self.linear || matches!(set, RowSet::Redundant)) {
            return;
        }
        let checked = &self.checked[from..to];
        let n = e.layout.n;
        for j in 1..=e.layout.horizon as isize {
            let q = e.node(j);
            if self.linear {
                let (jac, d0) = (
                    &self.checked_jac[from * n..to * n],
                    &self.checked_d0[from..to],
                );
                // At a node within every curvature cap, the implied rows
                // hold (see `implied`) and add nothing to `v`.
                // (A non-finite coordinate, even one the rows do not touch,
                // makes their evaluation NaN: not within.)
                let within = matches!(set, RowSet::Redundant)
                    && q.iter().all(|x| x.is_finite())
                    && self.blocks.iter().zip(&self.cap2).all(|(&(o, l), &cap2)| {
                        q[o..o + l].iter().map(|x| x * x).sum::<f64>() <= cap2
                    });
                if within {
                    for (r, &(_, lo, hi)) in checked.iter().enumerate() {
                        if self.implied[r] {
                            continue;
                        }
                        let d = Self::displacement(&jac[r * n..(r + 1) * n], d0[r], q);
                        v.add(d - hi);
                        v.add(lo - d);
                    }
                    continue;
                }
                let ds = Self::linear_displacements(jac, d0, q);
                for (d, &(_, lo, hi)) in ds.zip(checked) {
                    v.add(d - hi);
                    v.add(lo - d);
                }
                continue;
            }
            if e.model.actuator_displacements(q, &mut self.disp).is_err() {
                v.add(f64::INFINITY);
                continue;
            }
            for &(i, lo, hi) in checked {
                v.add(self.disp[i] - hi);
                v.add(lo - self.disp[i]);
            }
        }
    }
}

/// Which of a [`TravelLimit`]'s rows a violation is measured on.
#[derive(Debug, Clone, Copy)]
enum RowSet {
    /// The QP rows.
    Qp,
    /// The limited actuators left out of the QP.
    Redundant,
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
    fn rows_per_node(&self, _: &Layout, _: bool) -> Option<usize> {
        Some(2 * self.rows.len())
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
            let ok = if self.linear {
                self.displacements(e.model, q)
            } else {
                e.model.actuator_displacements(q, &mut self.disp).is_ok()
                    && e.model.actuator_jacobian(q, &mut self.jac).is_ok()
            };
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
        self.add_violations(e, RowSet::Qp, v);
    }
    fn redundant_violation(&mut self, e: &Eval<M>, v: &mut Violation) {
        self.add_violations(e, RowSet::Redundant, v);
    }
}
