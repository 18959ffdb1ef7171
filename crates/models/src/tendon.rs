//! Tendon layouts and the linear map between tendon length changes and the
//! bending vector of a PCC segment (paper Eq. 2–7, generalized to N tendons).
//!
//! A tendon at angle `α` (measured in the segment's base frame from the x axis
//! towards y) and radius `r` from the neutral axis changes length, when the
//! segment bends with bending vector `θ = L·(κx, κy)`, by (Eq. 4)
//!
//! `Δl = −r·(θx·cos α + θy·sin α)`   [m].
//!
//! The inverse is the least-squares solution of `Δl_j = δ − r_j(θx cos α_j +
//! θy sin α_j)` over all tendons, where `δ` absorbs a common (axial) length
//! change: for an inextensible segment this is exactly the paper's removal of
//! the mean (Eq. 2), and for the symmetric four-tendon layout it reduces to the
//! closed forms of Eq. 5–6.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// One tendon of a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tendon {
    /// Angular position in the segment's base frame, from x towards y [rad].
    pub angle: f64,
    /// Distance from the neutral axis [m].
    pub radius: f64,
}

/// `N` tendons evenly spaced from `offset`: `α_j = offset + (j−1)·2π/N`
/// (the paper's Eq. 1 is `N = 4`, `offset = π/4`).
pub fn evenly_spaced(count: usize, radius: f64, offset: f64) -> Vec<Tendon> {
    (0..count)
        .map(|j| Tendon {
            angle: offset + j as f64 * std::f64::consts::TAU / count as f64,
            radius,
        })
        .collect()
}

/// Length change of a tendon for a bending vector `theta` [m].
pub fn length_change(tendon: &Tendon, theta: [f64; 2]) -> f64 {
    let (s, c) = tendon.angle.sin_cos();
    -tendon.radius * (theta[0] * c + theta[1] * s)
}

/// Pseudo-inverse rows mapping tendon length changes to the bending vector.
#[derive(Debug, Clone)]
pub struct LengthInverse {
    /// Row k (k = 0: θx, 1: θy) holds one weight per tendon.
    rows: [Vec<f64>; 2],
}

/// Why a tendon layout cannot determine the bending vector.
#[derive(Debug, Clone, PartialEq)]
pub enum LayoutDefect {
    /// Fewer than three tendons.
    TooFew(usize),
    /// Two tendons at the same angle (indices, 0-based).
    Coincident(usize, usize),
    /// The tendons lie on one line in the cross-section: the bending vector
    /// and the axial length change cannot be told apart.
    Degenerate,
}

impl LengthInverse {
    /// Build the least-squares inverse for a layout, or say why it has none.
    pub fn new(tendons: &[Tendon]) -> Result<Self, LayoutDefect> {
        if tendons.len() < 3 {
            return Err(LayoutDefect::TooFew(tendons.len()));
        }
        for i in 0..tendons.len() {
            for j in i + 1..tendons.len() {
                let d = (tendons[i].angle - tendons[j].angle).rem_euclid(std::f64::consts::TAU);
                if d.min(std::f64::consts::TAU - d) < 1e-6 {
                    return Err(LayoutDefect::Coincident(i, j));
                }
            }
        }
        let scale = tendons.iter().map(|t| t.radius).sum::<f64>() / tendons.len() as f64;
        // Columns of M: [1, −r cos α, −r sin α], the last two scaled by 1/scale
        // so that the conditioning test does not depend on the units.
        let mut mtm = Matrix3::zeros();
        for t in tendons {
            let row = column(t, scale);
            mtm += row * row.transpose();
        }
        let eig = SymmetricEigen::new(mtm);
        let (lo, hi) = eig
            .eigenvalues
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        if !(lo > 1e-9 * hi) {
            return Err(LayoutDefect::Degenerate);
        }
        let inv = mtm.try_inverse().ok_or(LayoutDefect::Degenerate)?;
        let mut rows = [
            Vec::with_capacity(tendons.len()),
            Vec::with_capacity(tendons.len()),
        ];
        for t in tendons {
            let w = inv * column(t, scale);
            rows[0].push(w[1] / scale);
            rows[1].push(w[2] / scale);
        }
        Ok(LengthInverse { rows })
    }

    /// Bending vector from the tendons' length changes `dl` [m] (one per tendon).
    pub fn bending(&self, dl: &[f64]) -> [f64; 2] {
        let dot = |w: &[f64]| w.iter().zip(dl).map(|(w, d)| w * d).sum::<f64>();
        [dot(&self.rows[0]), dot(&self.rows[1])]
    }
}

fn column(t: &Tendon, scale: f64) -> Vector3<f64> {
    let (s, c) = t.angle.sin_cos();
    Vector3::new(1.0, -t.radius * c / scale, -t.radius * s / scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_4, PI};

    #[test]
    fn four_tendons_match_eq5_eq6() {
        let (r, l) = (0.01, 0.2);
        let tendons = evenly_spaced(4, r, FRAC_PI_4);
        let inv = LengthInverse::new(&tendons).unwrap();
        // Arbitrary tendon lengths, including an axial component.
        let dl = [0.0013, -0.0021, 0.0007, 0.0004];
        let mean = dl.iter().sum::<f64>() / 4.0;
        let d: Vec<f64> = dl.iter().map(|x| x - mean).collect();
        let k = 2f64.sqrt() / (4.0 * r * l);
        let kx = -k * (d[0] - d[1] - d[2] + d[3]);
        let ky = -k * (d[0] + d[1] - d[2] - d[3]);
        let [tx, ty] = inv.bending(&dl);
        assert!((tx / l - kx).abs() < 1e-12, "{} vs {}", tx / l, kx);
        assert!((ty / l - ky).abs() < 1e-12);
    }

    #[test]
    fn defects_are_named() {
        assert_eq!(
            LengthInverse::new(&evenly_spaced(2, 0.01, 0.0)).unwrap_err(),
            LayoutDefect::TooFew(2)
        );
        let mut t = evenly_spaced(4, 0.01, 0.0);
        t[2].angle = t[0].angle + 2.0 * PI;
        assert_eq!(
            LengthInverse::new(&t).unwrap_err(),
            LayoutDefect::Coincident(0, 2)
        );
        // Three tendons on the line x = 1 cm.
        let line = [
            Tendon {
                angle: FRAC_PI_4,
                radius: 0.01 * 2f64.sqrt(),
            },
            Tendon {
                angle: 0.0,
                radius: 0.01,
            },
            Tendon {
                angle: -FRAC_PI_4,
                radius: 0.01 * 2f64.sqrt(),
            },
        ];
        assert_eq!(
            LengthInverse::new(&line).unwrap_err(),
            LayoutDefect::Degenerate
        );
    }
}
