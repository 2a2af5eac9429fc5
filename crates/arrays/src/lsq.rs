//! Linear least squares by Householder QR where the crate used nalgebra's SVD.
//!
//! # Why not the SVD
//! nalgebra's SVD (0.35) is an iterative bidiagonal QR; on some of the matrices this crate
//! sees it stops on factors that are orthogonal to rounding but do not recompose the matrix
//! (nalgebra issue #1172). Measured over the crate's tests (every call checked: `UᵀU − I`,
//! `VᵀV − I`, `|‖u_iᵀA‖ − σ_i|/σ_max`, `‖A − UΣVᵀ‖_max/‖A‖_max`, and for the solves the
//! residual's orthogonality `‖Aᵀr‖/(σ_max(σ_max‖x‖ + ‖r‖))`, which a backward-stable
//! solve keeps at the rounding level, 1e-16 here by QR):
//!
//! | use | calls | inaccurate (> 1e-10) | worst |
//! |---|---|---|---|
//! | `clocks`: the per-sample offsets `F⁺b` (8×8) | 11 640 | 4 | recomposition 6.7e-4, orthogonality 6.3e-7 |
//! | `dynamic`: a sample's `H` (24×6, 24×12) | 171 036 | 85 | recomposition 3.7e-6, orthogonality 3.4e-8, `x` 3.2e-4 off QR's |
//! | `timing`: the per-sample solve with offsets (24×6, 24×12) | 31 162 | 392 (`x` against QR) | orthogonality 5.2e-13, recomposition 6.9e-11 |
//! | `timing`: the column basis of `H` (24×6, 24×12) | 112 948 | 0 in its use | span `‖H − UUᵀH‖/‖H‖` 2.2e-15, `UᵀU − I` 3.1e-15 (the singular values themselves off by up to 8.6e-8 of the largest, which only the rank cut-off at 1e-9 sees) |
//! | `clocks`: `H`'s basis and solve (24×6) | 36 000 | 0 | 9e-15 |
//! | `statics`: the polar factor (3×3), the null space (≤ 78×78) | 804, 402 | 0 | 1.8e-15, 3.1e-16 |
//! | `selfcal`: the projected shifts' basis (24×21) | 32 | 0 | 1.3e-15 |
//! | `dynamic`: the zero-sum basis (8×8) | 16 | 0 | 1.3e-15 (now [`centred_basis`], below) |
//!
//! The inaccurate uses are replaced by [`LeastSquares`] (Householder QR; the SVD's
//! minimum-norm solution only where the triangular factor shows a rank deficiency, which the
//! crate's tests do not reach); the accurate ones stay. The worst matrices of the replaced
//! uses are this module's test cases (`tests/data/svd_cases.txt`): there the SVD's solutions
//! leave `‖Aᵀr‖/(‖A‖(‖A‖‖x‖ + ‖r‖))` (Frobenius norms) at 1.6e-7 (clocks), 1.2e-8
//! (dynamic) and 1.7e-13 (timing), QR's at 1e-16 or below.
//!
//! The dynamic fit's per-sample elimination uses the same factorisation (its column basis,
//! the solution from the basis' coordinates and `H⁺ᵀ`, [`LeastSquares`]), and the gauges of
//! the dynamic fit and of the self-calibration use [`centred_basis`], a closed-form
//! orthonormal basis of the zero-sum vectors, where each had computed one of its own by an
//! SVD or a symmetric eigendecomposition of the centring matrix (a different basis of the
//! same subspace: the fits' results move by their rounding, and their iterations, whose
//! damping is not invariant under a change of basis, by a little more).

use nalgebra::{DMatrix, DVector};

/// An orthonormal basis (`u×(u−1)`, Helmert's) of the vectors with zero sum.
pub(crate) fn centred_basis(u: usize) -> DMatrix<f64> {
    DMatrix::from_fn(u, u.saturating_sub(1), |i, k| {
        let m = (k + 1) as f64;
        let s = 1.0 / (m * (m + 1.0)).sqrt();
        match i.cmp(&(k + 1)) {
            std::cmp::Ordering::Less => s,
            std::cmp::Ordering::Equal => -m * s,
            std::cmp::Ordering::Greater => 0.0,
        }
    })
}

/// Linear least squares `min |M x − b|` by Householder QR: a fixed sequence of reflections,
/// backward stable, so the solution is a continuous function of `M` and `b` wherever `M` has
/// full column rank. (nalgebra's iterative SVD occasionally stops on an inaccurate
/// decomposition: on the window patterns' `P D_δ H`, singular values 0.07–33, it returned
/// factors that recompose `M` only to 8e-4 where a rounding-sized change of the input gave
/// 6e-14, and a solution off by 0.13 of its norm of 80: a jump of the pattern on a change
/// of the data at 1e-16.) Where the triangular factor's diagonal falls below `rcond` of its
/// largest entry (`M` numerically rank deficient), the solution is the SVD's minimum-norm one
/// with the singular values below `rcond` of the largest dropped (not reached on the crate's
/// tests).
///
/// Besides the solution, the factorisation gives an orthonormal basis `B` of `M`'s column
/// space ([`LeastSquares::basis`]: `Q`, or `U_k` of the kept singular values), the solution
/// from the coordinates `Bᵀb` ([`LeastSquares::coefficients`]) and `M⁺ᵀ` applied to a matrix
/// in the basis' coordinates ([`LeastSquares::pinv_t`]), which the dynamic fit's
/// elimination of the per-sample nuisances and its Jacobian use.
pub(crate) struct LeastSquares {
    factor: Factor,
}

/// `Q` (thin) and `R`, or, where `M` is rank deficient, `U_k`, `V_k` and `1/σ_i` of the
/// singular values kept.
enum Factor {
    Qr(DMatrix<f64>, DMatrix<f64>),
    Svd(DMatrix<f64>, DMatrix<f64>, Vec<f64>),
}

impl LeastSquares {
    pub(crate) fn new(m: &DMatrix<f64>, rcond: f64) -> Self {
        let cols = m.ncols();
        let qr = m.clone().qr();
        let r = qr.r();
        let diag: Vec<f64> = (0..r.nrows().min(cols)).map(|i| r[(i, i)].abs()).collect();
        let max = diag.iter().copied().fold(0.0, f64::max);
        let factor = if m.nrows() >= cols && diag.iter().all(|&d| d > rcond * max) && max > 0.0 {
            Factor::Qr(qr.q(), r)
        } else {
            let rows = m.nrows();
            let svd = m.clone().svd(true, true);
            let sv = &svd.singular_values;
            let eps = rcond * sv.max();
            let keep: Vec<usize> = (0..sv.len()).filter(|&i| sv[i] > eps).collect();
            let (u, vt) = (
                svd.u.as_ref().expect("requested"),
                svd.v_t.as_ref().expect("requested"),
            );
            Factor::Svd(
                DMatrix::from_fn(rows, keep.len(), |i, c| u[(i, keep[c])]),
                DMatrix::from_fn(cols, keep.len(), |i, c| vt[(keep[c], i)]),
                keep.iter().map(|&i| 1.0 / sv[i]).collect(),
            )
        };
        Self { factor }
    }

    /// The thin `Q` and `R` (`M = QR`) where `M` has full column rank (else `None`: the SVD).
    #[cfg(test)]
    pub(crate) fn qr(&self) -> Option<(&DMatrix<f64>, &DMatrix<f64>)> {
        match &self.factor {
            Factor::Qr(q, r) => Some((q, r)),
            Factor::Svd(..) => None,
        }
    }

    /// The numerical rank: the columns of `M`, or the singular values kept.
    pub(crate) fn rank(&self) -> usize {
        self.basis().ncols()
    }

    /// An orthonormal basis `B` of the column space (`Q`, or `U_k`).
    pub(crate) fn basis(&self) -> &DMatrix<f64> {
        match &self.factor {
            Factor::Qr(q, _) | Factor::Svd(q, _, _) => q,
        }
    }

    /// `x = M⁺b` from the basis' coordinates `Bᵀb`: `R⁻¹Qᵀb` or `V_k Σ⁻¹ U_kᵀb` (zeros if the
    /// triangular solve fails, which the rank test excludes).
    pub(crate) fn coefficients(&self, btb: &DVector<f64>) -> DVector<f64> {
        match &self.factor {
            Factor::Qr(_, r) => r
                .solve_upper_triangular(btb)
                .unwrap_or_else(|| DVector::zeros(r.ncols())),
            Factor::Svd(_, v, inv) => v * DVector::from_fn(inv.len(), |i, _| btb[i] * inv[i]),
        }
    }

    /// `C` with `M⁺ᵀ E = B C` for `E` (one row per column of `M`): `R⁻ᵀE` or `Σ⁻¹ V_kᵀ E`
    /// (zeros if the triangular solve fails, which the rank test excludes).
    pub(crate) fn pinv_t(&self, e: &DMatrix<f64>) -> DMatrix<f64> {
        match &self.factor {
            Factor::Qr(_, r) => r
                .tr_solve_upper_triangular(e)
                .unwrap_or_else(|| DMatrix::zeros(e.nrows(), e.ncols())),
            Factor::Svd(_, v, inv) => {
                let vte = v.transpose() * e;
                DMatrix::from_fn(inv.len(), e.ncols(), |i, c| vte[(i, c)] * inv[i])
            }
        }
    }

    /// The least-squares solution for `b` (minimum-norm where `M` is rank deficient).
    pub(crate) fn solve(&self, b: &DVector<f64>) -> DVector<f64> {
        self.coefficients(&(self.basis().transpose() * b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cases of `tests/data/svd_cases.txt`: name, matrix, right-hand side.
    fn cases() -> Vec<(String, DMatrix<f64>, Option<DVector<f64>>)> {
        let text = include_str!("../tests/data/svd_cases.txt");
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let mut out = Vec::new();
        while let Some(head) = lines.next() {
            let mut w = head.split_whitespace();
            let name = w.next().unwrap().to_string();
            let r: usize = w.next().unwrap().parse().unwrap();
            let c: usize = w.next().unwrap().parse().unwrap();
            let vals: Vec<f64> = (0..c)
                .flat_map(|_| {
                    lines
                        .next()
                        .unwrap()
                        .split_whitespace()
                        .map(|v| v.parse::<f64>().unwrap())
                        .collect::<Vec<_>>()
                })
                .collect();
            let m = DMatrix::from_column_slice(r, c, &vals);
            let rhs = lines.next().unwrap();
            let b = (rhs != "rhs -").then(|| {
                DVector::from_vec(
                    rhs.split_whitespace()
                        .skip(1)
                        .map(|v| v.parse::<f64>().unwrap())
                        .collect(),
                )
            });
            out.push((name, m, b));
        }
        out
    }

    fn case(name: &str) -> (DMatrix<f64>, Option<DVector<f64>>) {
        let (_, m, b) = cases().into_iter().find(|c| c.0 == name).unwrap();
        (m, b)
    }

    /// `‖Aᵀr‖ / (‖A‖(‖A‖‖x‖ + ‖r‖))` (Frobenius norms): zero for the exact least-squares
    /// solution, a small multiple of the unit roundoff for a backward-stable one.
    fn orthogonality(a: &DMatrix<f64>, b: &DVector<f64>, x: &DVector<f64>) -> f64 {
        let r = b - a * x;
        let an = a.norm();
        (a.transpose() * &r).norm() / (an * (an * x.norm() + r.norm()))
    }

    /// The bound of the tests: a backward-stable solve of a 24×6 problem is exact for a
    /// matrix perturbed by a few `n·ε ≈ 24 · 1.1e-16` relative; 1e-14 leaves a factor of
    /// about four over that. Measured by QR on these cases: 5e-18–1.1e-16; by nalgebra's SVD
    /// on the same matrices: 1.6e-7 (clocks), 1.2e-8 (dynamic), 1.7e-13 (timing), each of
    /// which fails it.
    const STABLE: f64 = 1e-14;

    #[test]
    fn the_solves_that_replace_the_svd_are_backward_stable_on_its_failures() {
        // `dynamic` and `timing`'s per-sample solves: full rank, QR.
        for name in ["dynamic_h", "timing_finish"] {
            let (a, b) = case(name);
            let b = b.unwrap();
            let ls = LeastSquares::new(&a, 1e-9);
            assert!(ls.qr().is_some(), "{name}: full rank");
            let x = ls.solve(&b);
            let o = orthogonality(&a, &b, &x);
            assert!(o < STABLE, "{name}: {o:e}");
        }
        // `clocks`' `F⁺b`: F = C F_n C has the null vector 1; solved on the centred subspace.
        let (f, b) = case("clocks_f");
        let b = b.unwrap();
        let c = centred_basis(f.nrows());
        let x = &c * LeastSquares::new(&(&f * &c), 1e-9).solve(&b);
        let o = orthogonality(&f, &b, &x);
        assert!(o < STABLE, "clocks_f: {o:e}");
        assert!(
            x.sum().abs() < STABLE * x.norm(),
            "the offsets have zero sum"
        );
    }
}
