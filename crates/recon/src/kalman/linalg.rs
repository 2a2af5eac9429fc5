//! Hand-unrolled 6×6 symmetric positive definite algebra for the hot loop of the filter and
//! the smoother: `L D Lᵀ` factor, solve, inverse, log-determinant. nalgebra's generic
//! `Cholesky` spent most of a sample's time in loop and bounds overhead at this size; these
//! loops have constant bounds, so the compiler unrolls them, and nothing is allocated.
//!
//! Only the lower triangle of the input is read (the inputs are symmetric by construction).

use super::model::{Mat6, Vec6};

/// The square-root-free Cholesky factorisation `A = L D Lᵀ` of a 6×6 matrix (`L` unit lower,
/// row-major, strictly lower part stored; `D` by its reciprocals). Free of square roots, so
/// the dependency chain through the columns is one division per column.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Chol6 {
    l: [[f64; 6]; 6],
    d: [f64; 6],
    inv_d: [f64; 6],
}

impl Chol6 {
    /// A placeholder to factor into.
    pub(crate) const fn zero() -> Self {
        Self {
            l: [[0.0; 6]; 6],
            d: [0.0; 6],
            inv_d: [0.0; 6],
        }
    }

    /// Factors `a`; `None` when it is not (numerically) positive definite or not finite.
    #[inline]
    pub(crate) fn new(a: &Mat6) -> Option<Self> {
        let mut c = Self::zero();
        c.factor(a).then_some(c)
    }

    /// Factors `a` in place (no copy of the factor); `false` when it is not (numerically)
    /// positive definite or not finite (the factor is then unusable).
    #[inline]
    pub(crate) fn factor(&mut self, a: &Mat6) -> bool {
        // Every loop runs over the constant range 0..6 with the triangular bound as a
        // condition: fully unrolled, the conditions fold away (a loop `k in 0..j` is not
        // unrolled, and its counter costs as much as its arithmetic). The operations and their
        // order are those of the triangular loops.
        let l = &mut self.l;
        for j in 0..6 {
            // w_k = L_jk D_k.
            let mut w = [0.0; 6];
            let mut dj = a[(j, j)];
            for k in 0..6 {
                if k < j {
                    w[k] = l[j][k] * self.d[k];
                    dj -= l[j][k] * w[k];
                }
            }
            // Not `dj <= 0.0`: a NaN must fail too.
            if !(dj > 0.0 && dj.is_finite()) {
                return false;
            }
            let inv = 1.0 / dj;
            self.d[j] = dj;
            self.inv_d[j] = inv;
            for i in 0..6 {
                if i > j {
                    let mut s = a[(i, j)];
                    for k in 0..6 {
                        if k < j {
                            s -= l[i][k] * w[k];
                        }
                    }
                    l[i][j] = s * inv;
                }
            }
        }
        true
    }

    /// `log det A = log Π D_ii` (one logarithm of the product when it is in range).
    #[inline]
    pub(crate) fn log_det(&self) -> f64 {
        let p: f64 = self.d.iter().product();
        if p.is_normal() && p < 1e300 {
            p.ln()
        } else {
            self.d.iter().map(|v| v.ln()).sum::<f64>()
        }
    }

    /// `A⁻¹ b`.
    #[inline]
    pub(crate) fn solve(&self, b: &Vec6) -> Vec6 {
        let l = &self.l;
        let mut y = [0.0; 6];
        // Constant ranges with the triangular bounds as conditions (see `factor`).
        for i in 0..6 {
            let mut s = b[i];
            for k in 0..6 {
                if k < i {
                    s -= l[i][k] * y[k];
                }
            }
            y[i] = s;
        }
        for i in 0..6 {
            y[i] *= self.inv_d[i];
        }
        for i in (0..6).rev() {
            let mut s = y[i];
            for k in 0..6 {
                if k > i {
                    s -= l[k][i] * y[k];
                }
            }
            y[i] = s;
        }
        Vec6::from(y)
    }

    /// `A⁻¹` (exactly symmetric): `L⁻ᵀ D⁻¹ L⁻¹` from the inverse of the unit triangular factor.
    #[inline]
    pub(crate) fn inverse(&self) -> Mat6 {
        let mut out = Mat6::zeros();
        self.inverse_into(&mut out);
        out
    }

    /// [`Chol6::inverse`] into `out`.
    #[inline]
    pub(crate) fn inverse_into(&self, out: &mut Mat6) {
        let l = &self.l;
        // M = L⁻¹ (unit lower), column by column of the identity; only k ≥ j is read below.
        let mut m = [[0.0; 6]; 6];
        // Constant ranges with the triangular bounds as conditions (see `factor`).
        for j in 0..6 {
            m[j][j] = 1.0;
            for i in 0..6 {
                if i > j {
                    let mut s = 0.0;
                    for k in 0..6 {
                        if k >= j && k < i {
                            s -= l[i][k] * m[k][j];
                        }
                    }
                    m[i][j] = s;
                }
            }
        }
        // (A⁻¹)_ij = Σ_k M_ki D⁻¹_k M_kj over k ≥ max(i, j).
        for i in 0..6 {
            for j in 0..6 {
                if j <= i {
                    let mut s = 0.0;
                    for k in 0..6 {
                        if k >= i {
                            s += m[k][i] * self.inv_d[k] * m[k][j];
                        }
                    }
                    out[(i, j)] = s;
                    out[(j, i)] = s;
                }
            }
        }
    }
}

/// `A B` (a plain 6×6 product without the generic kernel's overhead).
#[inline]
pub(crate) fn mul(a: &Mat6, b: &Mat6) -> Mat6 {
    let mut out = Mat6::zeros();
    for j in 0..6 {
        for k in 0..6 {
            let bkj = b[(k, j)];
            for i in 0..6 {
                out[(i, j)] += a[(i, k)] * bkj;
            }
        }
    }
    out
}

/// `A B Aᵀ` for a general `A` and symmetric `B` (exactly symmetric result).
#[inline]
pub(crate) fn sandwich(a: &Mat6, b: &Mat6) -> Mat6 {
    let ab = mul(a, b);
    let mut out = Mat6::zeros();
    for i in 0..6 {
        for j in 0..6 {
            if j <= i {
                let mut s = 0.0;
                for k in 0..6 {
                    s += ab[(i, k)] * a[(j, k)];
                }
                out[(i, j)] = s;
                out[(j, i)] = s;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(seed: u64) -> Mat6 {
        // A deterministic, well-scaled SPD matrix with a spread of magnitudes (as the scaled
        // filter covariances have).
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let b = Mat6::from_fn(|_, _| next());
        let d = Mat6::from_diagonal(&Vec6::new(1.0, 3.0, 1e-2, 10.0, 1e3, 0.5));
        b * d * b.transpose() + Mat6::identity() * 1e-3
    }

    /// Against nalgebra's own Cholesky (an independent implementation): factors, solves,
    /// inverses and determinants agree to rounding, ≈ 1e-12 relative for matrices of this
    /// condition number (≤ 1e8: 1e-16 × condition, with margin).
    #[test]
    fn agrees_with_nalgebra() {
        for seed in 0..50 {
            let a = spd(seed);
            let c = Chol6::new(&a).unwrap();
            let r = a.cholesky().unwrap();
            let b = Vec6::new(1.0, -2.0, 0.5, 3.0, -1.0, 0.25);
            let x = c.solve(&b);
            let xr = r.solve(&b);
            assert!((x - xr).norm() <= 1e-8 * xr.norm(), "{seed}");
            let inv = c.inverse();
            let ir = r.inverse();
            assert!((inv - ir).norm() <= 1e-8 * ir.norm(), "{seed}");
            assert_eq!(inv, inv.transpose());
            let ld = r
                .l_dirty()
                .diagonal()
                .iter()
                .map(|v| 2.0 * v.ln())
                .sum::<f64>();
            assert!(
                (c.log_det() - ld).abs() <= 1e-10 * (1.0 + ld.abs()),
                "{seed}"
            );
            // The residual of the solve itself, independent of nalgebra.
            assert!((a * x - b).norm() <= 1e-8 * b.norm() * a.norm() * inv.norm());
            let m = mul(&a, &inv);
            assert!((m - Mat6::identity()).norm() < 1e-6, "{seed}");
            let s = sandwich(&b_mat(seed), &a);
            let sr = b_mat(seed) * a * b_mat(seed).transpose();
            assert!((s - sr).norm() <= 1e-12 * sr.norm());
        }
    }

    fn b_mat(seed: u64) -> Mat6 {
        Mat6::from_fn(|i, j| ((i * 7 + j * 3 + seed as usize) % 11) as f64 - 5.0)
    }

    #[test]
    fn refuses_indefinite_and_nan() {
        let mut a = Mat6::identity();
        a[(4, 4)] = -1.0;
        assert!(Chol6::new(&a).is_none());
        a[(4, 4)] = f64::NAN;
        assert!(Chol6::new(&a).is_none());
        assert!(Chol6::new(&Mat6::zeros()).is_none());
    }
}
