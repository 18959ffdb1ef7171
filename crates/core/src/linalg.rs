//! Small dense and banded kernels shared by the planner and the terms, none
//! allocating: eigenvalue clipping of a symmetric block (cyclic Jacobi on a
//! caller-owned buffer) and a banded Cholesky (the inertia test).

/// Replace the symmetric `n × n` matrix `a` (row-major, full storage) by the
/// nearest positive-semidefinite one in the Frobenius norm: eigenvalues below
/// `floor` are raised to `floor`, eigenvectors kept. `work` needs `2·n²`
/// entries. A matrix that a Cholesky factorization shows to be positive
/// definite is left as it is (the common case near a good fit). Returns
/// whether anything was clipped.
pub(crate) fn clip_eigenvalues(a: &mut [f64], n: usize, floor: f64, work: &mut [f64]) -> bool {
    debug_assert!(a.len() >= n * n && work.len() >= 2 * n * n);
    let (l, v) = work.split_at_mut(n * n);
    if cholesky_ok(a, n, l) {
        return false;
    }
    // Cyclic Jacobi: a ← Vᵀ a V until off-diagonal mass is negligible.
    let m = l; // reuse as the working copy of `a`
    m[..n * n].copy_from_slice(&a[..n * n]);
    for (i, x) in v[..n * n].iter_mut().enumerate() {
        *x = if i / n == i % n { 1.0 } else { 0.0 };
    }
    let scale: f64 = m[..n * n]
        .iter()
        .map(|x| x * x)
        .sum::<f64>()
        .sqrt()
        .max(1e-300);
    for _sweep in 0..30 {
        let off: f64 = (0..n)
            .flat_map(|p| (0..n).filter(move |&q| q != p).map(move |q| (p, q)))
            .map(|(p, q)| m[p * n + q] * m[p * n + q])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-15 * scale {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = m[p * n + q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let (app, aqq) = (m[p * n + p], m[q * n + q]);
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (mkp, mkq) = (m[k * n + p], m[k * n + q]);
                    m[k * n + p] = c * mkp - s * mkq;
                    m[k * n + q] = s * mkp + c * mkq;
                }
                for k in 0..n {
                    let (mpk, mqk) = (m[p * n + k], m[q * n + k]);
                    m[p * n + k] = c * mpk - s * mqk;
                    m[q * n + k] = s * mpk + c * mqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    // a = V diag(max(λ, floor)) Vᵀ.
    for r in 0..n {
        for c in 0..n {
            let mut sum = 0.0;
            for k in 0..n {
                sum += v[r * n + k] * m[k * n + k].max(floor) * v[c * n + k];
            }
            a[r * n + c] = sum;
        }
    }
    true
}

/// Whether `a` is positive definite (a Cholesky factorization into `l`
/// succeeds with pivots above a relative threshold).
fn cholesky_ok(a: &[f64], n: usize, l: &mut [f64]) -> bool {
    let tr: f64 = (0..n).map(|i| a[i * n + i].abs()).sum::<f64>().max(1e-300);
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= l[j * n + k] * l[j * n + k];
        }
        if !(d > 1e-13 * tr) {
            return false;
        }
        let d = d.sqrt();
        l[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = s / d;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn mul_check(a: &[f64], n: usize) -> f64 {
        // smallest Rayleigh quotient over a few directions
        let mut min = f64::INFINITY;
        for s in 0..50u64 {
            let x: Vec<f64> = (0..n)
                .map(|i| (((s * 31 + i as u64 * 17) % 23) as f64) - 11.0)
                .collect();
            let mut q = 0.0;
            for r in 0..n {
                for c in 0..n {
                    q += x[r] * a[r * n + c] * x[c];
                }
            }
            let nn: f64 = x.iter().map(|v| v * v).sum();
            min = min.min(q / nn.max(1e-300));
        }
        min
    }

    proptest! {
        #[test]
        fn clipping_gives_a_psd_matrix_and_keeps_psd_ones(
            vals in proptest::collection::vec(-5.0f64..5.0, 36),
            shift in -3.0f64..6.0,
        ) {
            let n = 6;
            let mut a = vec![0.0; n * n];
            for r in 0..n {
                for c in 0..n {
                    a[r * n + c] = 0.5 * (vals[r * n + c] + vals[c * n + r]);
                }
                a[r * n + r] += shift;
            }
            let orig = a.clone();
            let mut work = vec![0.0; 2 * n * n];
            let clipped = clip_eigenvalues(&mut a, n, 0.0, &mut work);
            prop_assert!(mul_check(&a, n) >= -1e-9);
            for r in 0..n {
                for c in 0..n {
                    prop_assert!((a[r * n + c] - a[c * n + r]).abs() <= 1e-10);
                }
            }
            if !clipped {
                prop_assert_eq!(&a, &orig);
            }
            // Clipping is idempotent: a PSD result is unchanged again.
            let again = a.clone();
            let mut b = a.clone();
            clip_eigenvalues(&mut b, n, 0.0, &mut work);
            for (x, y) in b.iter().zip(&again) {
                prop_assert!((x - y).abs() <= 1e-8 * (1.0 + y.abs()));
            }
        }
    }

    #[test]
    fn a_known_indefinite_matrix_is_clipped_to_its_positive_part() {
        // diag(3, −2) rotated by 30°: the result is 3·v1 v1ᵀ.
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let a0 = [
            3.0 * c * c - 2.0 * s * s,
            (3.0 + 2.0) * c * s,
            (3.0 + 2.0) * c * s,
            3.0 * s * s - 2.0 * c * c,
        ];
        let mut a = a0;
        let mut work = [0.0; 8];
        assert!(clip_eigenvalues(&mut a, 2, 0.0, &mut work));
        let want = [3.0 * c * c, 3.0 * c * s, 3.0 * c * s, 3.0 * s * s];
        for (x, y) in a.iter().zip(&want) {
            assert!((x - y).abs() < 1e-12, "{a:?} vs {want:?}");
        }
    }

    /// The banded Cholesky reproduces `P + diag(shift)` as `L Lᵀ` on random
    /// banded positive-definite matrices, and names the first column that
    /// fails on indefinite ones (the same as a dense Cholesky's).
    #[test]
    fn band_cholesky_factors_exactly_and_finds_the_failing_column() {
        let mut st = 0x2545_f491_4f6c_dd1d_u64;
        let mut rnd = move || {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            (st >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for &(n, bw) in &[
            (1usize, 0usize),
            (5, 1),
            (9, 3),
            (30, 12),
            (13, 12),
            (8, 12),
            (60, 17),
            (40, 30),
        ] {
            for trial in 0..4 {
                // Dense symmetric band matrix, diagonal shifted per trial.
                let mut a = vec![0.0; n * n];
                for c in 0..n {
                    for r in c.saturating_sub(bw)..=c {
                        let v = if r == c { 0.0 } else { rnd() };
                        a[r * n + c] = v;
                        a[c * n + r] = v;
                    }
                }
                let shift = [2.0 * bw as f64, 0.6 * bw as f64, 0.0, -0.5][trial];
                for i in 0..n {
                    a[i * n + i] = shift + 0.5 + rnd().abs();
                }
                let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
                for c in 0..n {
                    for r in c.saturating_sub(bw)..=c {
                        rowval.push(r);
                        nzval.push(a[r * n + c]);
                    }
                    colptr.push(rowval.len());
                }
                let mut ch = BandCholesky::new(n, &colptr, &rowval);
                let got = ch.factors(&colptr, &rowval, &nzval, &vec![0.0; n]);
                // Dense reference (same pivot threshold).
                let mut l = a.clone();
                let dmax = (0..n).map(|i| a[i * n + i].abs()).fold(0.0, f64::max);
                let mut want = Ok(());
                'outer: for j in 0..n {
                    let mut d = l[j * n + j];
                    for k in 0..j {
                        d -= l[j * n + k] * l[j * n + k];
                    }
                    if !(d > 1e-14 * dmax) {
                        want = Err(j);
                        break 'outer;
                    }
                    l[j * n + j] = d.sqrt();
                    for i in j + 1..n {
                        let mut v = l[i * n + j];
                        for k in 0..j {
                            v -= l[i * n + k] * l[j * n + k];
                        }
                        l[i * n + j] = v / l[j * n + j];
                    }
                }
                assert_eq!(got, want, "n {n} bw {bw} trial {trial}");
                if want.is_ok() {
                    for i in 0..n {
                        for j in i.saturating_sub(bw)..=i {
                            let x = ch.band[ch.at(i, j)];
                            assert!((x - l[i * n + j]).abs() <= 1e-12 * (1.0 + x.abs()));
                        }
                    }
                }
            }
        }
    }
}

/// The pivots `0 … n − B − 1` (those whose band below is full) of the
/// right-looking banded Cholesky of [`BandCholesky::factors`] with the
/// bandwidth `B` as a constant; returns the next pivot, or `Err(j)` at a
/// pivot that is not above `tiny`.
fn band_pivots<const B: usize>(band: &mut [f64], n: usize, tiny: f64) -> Result<usize, usize> {
    let end = n.saturating_sub(B);
    assert!(band.len() >= n * (B + 1));
    let mut col = [0.0; B];
    for j in 0..end {
        band_pivot(band, B, j, B, &mut col, tiny)?;
    }
    Ok(end)
}

/// Pivot `j` of the right-looking banded Cholesky (bandwidth `bw`, entry
/// `(i, k)` at `(i + 1)·bw + k`): `L[j][j]`, the `top` entries of its column
/// below scaled (kept in `col`), then the rank-one update of the rows they
/// reach, each a contiguous axpy. `Err(j)` when the pivot is not above
/// `tiny`. (Inlined, so a constant `bw` and `top` unroll the loops.)
#[inline(always)]
fn band_pivot(
    band: &mut [f64],
    bw: usize,
    j: usize,
    top: usize,
    col: &mut [f64],
    tiny: f64,
) -> Result<(), usize> {
    let dj = (j + 1) * bw + j;
    let d = band[dj];
    if !(d > tiny) {
        return Err(j);
    }
    let l = d.sqrt();
    band[dj] = l;
    let r = 1.0 / l;
    for (k, c) in col[..top].iter_mut().enumerate() {
        let e = (j + k + 2) * bw + j;
        let v = band[e] * r;
        band[e] = v;
        *c = v;
    }
    for k in 0..top {
        let li = col[k];
        let start = (j + k + 2) * bw + j + 1;
        for (x, c) in band[start..=start + k].iter_mut().zip(&col[..=k]) {
            *x -= li * c;
        }
    }
    Ok(())
}

/// A banded Cholesky factorization used to test whether the QP Hessian is
/// positive definite (the inertia test of the exact-Hessian planner:
/// `P + τI` with the smallest τ of a growing sequence that factors, as
/// IPOPT's inertia correction does). Storage is allocated once for a
/// pattern.
#[derive(Debug, Clone)]
pub(crate) struct BandCholesky {
    n: usize,
    bw: usize,
    band: Vec<f64>,
    /// The pivot's column below the diagonal (`bw` entries).
    col: Vec<f64>,
}

impl BandCholesky {
    /// Storage for the upper-triangle CSC pattern `colptr`/`rowval` of an
    /// `n × n` matrix.
    pub(crate) fn new(n: usize, colptr: &[usize], rowval: &[usize]) -> Self {
        let mut bw = 0;
        for c in 0..n {
            for &r in &rowval[colptr[c]..colptr[c + 1]] {
                bw = bw.max(c.abs_diff(r));
            }
        }
        BandCholesky {
            n,
            bw,
            band: vec![0.0; n * (bw + 1)],
            col: vec![0.0; bw],
        }
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> usize {
        // j ≤ i ≤ j + bw
        i * (self.bw + 1) + (j + self.bw - i)
    }

    /// Whether `P + diag(shift)` (upper-triangle CSC values `nzval`,
    /// `shift` one entry per variable) factors with pivots above
    /// `1e-14·max diag`; `Err(i)` names the first column that does not.
    pub(crate) fn factors(
        &mut self,
        colptr: &[usize],
        rowval: &[usize],
        nzval: &[f64],
        shift: &[f64],
    ) -> Result<(), usize> {
        let (n, bw) = (self.n, self.bw);
        self.band.fill(0.0);
        let mut dmax: f64 = 0.0;
        for c in 0..n {
            for k in colptr[c]..colptr[c + 1] {
                let r = rowval[k];
                let (i, j) = if r >= c { (r, c) } else { (c, r) };
                let at = self.at(i, j);
                self.band[at] += nzval[k];
            }
            let d = self.at(c, c);
            self.band[d] += shift[c];
            dmax = dmax.max(self.band[d].abs());
        }
        let tiny = 1e-14 * dmax.max(1e-300);
        // Right-looking: pivot j, its column below scaled, then the rank-one
        // update of the rows it reaches, each a contiguous axpy (entry
        // (i, k) is at (i + 1)·bw + k). The pivots whose band is full run
        // in a kernel with the bandwidth as a constant (unrolled loops).
        macro_rules! kernels {
            ($($b:literal)*) => {
                match bw {
                    $($b => band_pivots::<$b>(&mut self.band, n, tiny)?,)*
                    _ => 0,
                }
            };
        }
        let j0 = kernels!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24);
        for j in j0..n {
            let top = bw.min(n - 1 - j);
            band_pivot(&mut self.band, bw, j, top, &mut self.col, tiny)?;
        }
        Ok(())
    }
}
