//! The linear algebra every solver shares: the matrix `H` of a layout, one scale-aware and
//! fallible SVD, one rank rule and one condition limit.
//!
//! # Scale
//! A layout in metres with outputs in m/s² gives matrices with entries of order 1, but nothing
//! stops a user from writing positions near 1e300 or noise levels near 1e-300 (weights near
//! 1e300). [`svd`] divides the matrix by its largest absolute entry before factorising and
//! multiplies the singular values back, so the factorisation itself never sees an overflow;
//! singular values that overflow on the way back come out infinite and the condition number,
//! a ratio, is computed from the normalised values. A non-finite entry or a failure of faer is
//! an error value ([`ReconError::NonFinite`], [`ReconError::Numerical`]), never a panic.
//!
//! # The rank rule
//! A singular value counts as zero when it is at most [`RANK_RTOL`] of the largest one
//! ([`numerical_rank`]). Rounding of an SVD is a few `n·ε` relative, so 1e-12 leaves
//! three orders of magnitude above rounding for matrices of up to a few hundred rows, and is far
//! below any physically meaningful ratio (a lever arm of 1 µm against 1 m is 1e-6).
//!
//! # The condition limit
//! [`MAX_CONDITION`] = 1e8: every back-substituted quantity carries the rounding and noise of the
//! outputs amplified by up to the condition number; above 1e8 a noise-free record loses more
//! than half of its sixteen digits, so such a matrix is refused as untrustworthy.

use kinematics::Layout;
use nalgebra::DMatrix;

use crate::error::ReconError;

/// Largest accepted 2-norm condition number of a matrix the solvers invert (`H`, weighted `H`,
/// `[H G]`).
pub const MAX_CONDITION: f64 = 1e8;

/// Singular values at most this fraction of the largest count as zero (the one rank rule).
pub const RANK_RTOL: f64 = 1e-12;

/// Most sensors a solver takes. The projections onto the null space of the directions (every
/// per-sample solver, the Cramér–Rao bound, the filter and smoother) are `N × N` matrices,
/// applied to every sample: 8 MB and 10⁶ multiplications a sample at 1 024 sensors, 3.2 GB at
/// 20 000, where a run would thrash for minutes instead of refusing (measured: a 20 000-sensor
/// layout held 6 GB and had not finished in 100 s; 2 000 took 23 s to set up). Beyond some tens
/// of sensors more of them only average the noise, so no array comes near this.
pub const MAX_SENSORS: usize = 1024;

/// Refuses a layout of more than [`MAX_SENSORS`] sensors, with the reason.
pub fn check_sensor_count(layout: &Layout) -> Result<(), ReconError> {
    let n = layout.len();
    if n > MAX_SENSORS {
        let bytes = (n as f64).powi(2) * 8.0;
        return Err(ReconError::TooManySensors {
            have: n,
            max: MAX_SENSORS,
            size: format!(
                "{}, {:.1e} multiplications a sample",
                if bytes >= 1e9 {
                    format!("{:.1} GB", bytes / 1e9)
                } else {
                    format!("{:.0} MB", bytes / 1e6)
                },
                (n as f64).powi(2)
            ),
        });
    }
    Ok(())
}

/// The N×6 matrix `H` with rows `[s_jᵀ, c_jᵀ]`: how `(σ_L, Ω̇)` enter the calibrated outputs.
pub fn h_matrix(layout: &Layout) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(layout.len(), 6);
    for (j, s) in layout.sensors().iter().enumerate() {
        let (d, c) = (s.direction(), s.lever());
        for k in 0..3 {
            h[(j, k)] = d[k];
            h[(j, 3 + k)] = c[k];
        }
    }
    h
}

/// A full SVD `m = U diag(s) Vᵀ` (U square, s nonincreasing).
#[derive(Clone, Debug, PartialEq)]
pub struct Svd {
    /// Left singular vectors, rows × rows.
    pub u: DMatrix<f64>,
    /// Singular values, nonincreasing, `min(rows, cols)` of them (may overflow to infinity for
    /// a matrix with entries near `f64::MAX`).
    pub s: Vec<f64>,
    /// Right singular vectors, cols × cols.
    pub v: DMatrix<f64>,
    /// The singular values divided by the largest absolute entry of the matrix (never overflow).
    pub s_normalised: Vec<f64>,
}

impl Svd {
    /// Numerical rank by the rule of the module doc.
    pub fn rank(&self) -> usize {
        numerical_rank(&self.s_normalised)
    }

    /// `s_max / s_min` over all `min(rows, cols)` singular values (infinite when `s_min = 0`).
    pub fn condition(&self) -> f64 {
        condition(&self.s_normalised)
    }
}

/// Numerical rank of a list of nonincreasing singular values: those above [`RANK_RTOL`]` · s_max`.
pub fn numerical_rank(s: &[f64]) -> usize {
    let smax = s.first().copied().unwrap_or(0.0);
    s.iter().filter(|v| **v > RANK_RTOL * smax).count()
}

/// `s_max / s_min` of nonincreasing singular values (infinite when `s_min = 0` or none).
pub fn condition(s: &[f64]) -> f64 {
    match (s.first(), s.last()) {
        (Some(&a), Some(&b)) if b > 0.0 => a / b,
        _ => f64::INFINITY,
    }
}

/// `m` divided by its largest absolute entry, with that entry, as [`svd`] and [`conditioning`]
/// factorise it (module doc); `None` for a zero or empty matrix; an error for a non-finite
/// entry.
fn normalised(m: &DMatrix<f64>, what: &str) -> Result<Option<(f64, faer::Mat<f64>)>, ReconError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(ReconError::NonFinite {
            what: format!("an entry of {what}"),
        });
    }
    let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let (rows, cols) = m.shape();
    Ok((scale > 0.0 && rows > 0 && cols > 0).then(|| {
        (
            scale,
            faer::Mat::from_fn(rows, cols, |i, j| m[(i, j)] / scale),
        )
    }))
}

/// A failure of the factorisation of `what` (faer's error, or a singular value that is not
/// finite).
fn svd_failed(what: &str, reason: String) -> ReconError {
    ReconError::Numerical {
        what: format!("the SVD of {what}"),
        reason,
    }
}

/// `s`, the normalised singular values of `what`, unless one is not finite.
fn finite_values(s: Vec<f64>, what: &str) -> Result<Vec<f64>, ReconError> {
    if s.iter().all(|v| v.is_finite()) {
        Ok(s)
    } else {
        Err(svd_failed(what, "a singular value is not finite".into()))
    }
}

/// The full SVD of `m`, normalised before factorising (module doc); `what` names the matrix in
/// the error.
pub fn svd(m: &DMatrix<f64>, what: &str) -> Result<Svd, ReconError> {
    let (rows, cols) = m.shape();
    let k = rows.min(cols);
    let Some((scale, a)) = normalised(m, what)? else {
        return Ok(Svd {
            u: DMatrix::identity(rows, rows),
            s: vec![0.0; k],
            v: DMatrix::identity(cols, cols),
            s_normalised: vec![0.0; k],
        });
    };
    let f = a.svd().map_err(|e| svd_failed(what, format!("{e:?}")))?;
    let (u, v) = (f.U(), f.V());
    let sv = f.S().column_vector();
    let s_normalised = finite_values((0..k).map(|i| sv[i]).collect(), what)?;
    Ok(Svd {
        u: DMatrix::from_fn(u.nrows(), u.ncols(), |i, j| u[(i, j)]),
        s: s_normalised.iter().map(|v| v * scale).collect(),
        v: DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[(i, j)]),
        s_normalised,
    })
}

/// Rank and 2-norm condition number of a matrix, from its singular values.
#[derive(Clone, Debug, PartialEq)]
pub struct Conditioning {
    /// Numerical rank (the rule of the module doc).
    pub rank: usize,
    /// `s_max / s_min` over all `min(rows, cols)` singular values (infinite when `s_min = 0`).
    pub condition: f64,
    /// Singular values, nonincreasing.
    pub singular_values: Vec<f64>,
}

/// Rank and condition number of `m` (`what` names it in the error); an error for a
/// non-finite entry or a failed SVD. From the singular values alone, normalised as in [`svd`]
/// (no singular vectors: for a layout of `N` sensors this is `O(N)` work and memory, where the
/// full `U` of [`svd`] is `N × N`).
pub fn conditioning(m: &DMatrix<f64>, what: &str) -> Result<Conditioning, ReconError> {
    let (scale, s_normalised) = match normalised(m, what)? {
        None => (0.0, vec![0.0; m.nrows().min(m.ncols())]),
        Some((scale, a)) => {
            let s = a
                .singular_values()
                .map_err(|e| svd_failed(what, format!("{e:?}")))?;
            (scale, finite_values(s, what)?)
        }
    };
    Ok(Conditioning {
        rank: numerical_rank(&s_normalised),
        condition: condition(&s_normalised),
        singular_values: s_normalised.iter().map(|v| v * scale).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The values-only route of [`conditioning`] against the full [`svd`]: the same rank and
    /// singular values to 1e-13 of the largest (two SVD routes of faer, rounding apart), on
    /// random matrices of full and deficient rank and on a 20 000 × 12 one (whose full `U`
    /// alone would be 3.2 GB).
    #[test]
    fn conditioning_matches_the_full_svd() {
        let mut seed = 7u64;
        let mut r = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (rows, cols, rank) in [(9, 12, 9), (15, 12, 12), (15, 12, 8), (6, 6, 3)] {
            let a = DMatrix::from_fn(rows, rank, |_, _| r());
            let b = DMatrix::from_fn(rank, cols, |_, _| r());
            let m = &a * &b * 1e3;
            let c = conditioning(&m, "m").unwrap();
            let f = svd(&m, "m").unwrap();
            assert_eq!((c.rank, f.rank()), (rank, rank));
            for (x, y) in c.singular_values.iter().zip(&f.s) {
                assert!((x - y).abs() <= 1e-13 * f.s[0], "{x} against {y}");
            }
        }
        let tall = DMatrix::from_fn(20_000, 12, |i, j| ((i * 7 + j * 13) % 17) as f64 + r());
        assert_eq!(conditioning(&tall, "tall").unwrap().rank, 12);
    }

    proptest! {
        /// Scaling a matrix by any power of two scales its singular values and leaves U, V, rank
        /// and condition unchanged (bit for bit: the normalisation divides by the largest entry).
        #[test]
        fn scale_invariant(
            entries in proptest::collection::vec(-1.0..1.0f64, 12 * 6),
            e in -1000i32..1000,
        ) {
            let m = DMatrix::from_vec(12, 6, entries);
            let base = svd(&m, "m").unwrap();
            let f = 2f64.powi(e);
            let scaled = svd(&(&m * f), "m").unwrap();
            prop_assert_eq!(&base.s_normalised, &scaled.s_normalised);
            prop_assert_eq!(base.rank(), scaled.rank());
            prop_assert_eq!(base.condition(), scaled.condition());
            // U Σ Vᵀ reproduces m (relative to its largest singular value).
            let mut sig = DMatrix::zeros(12, 6);
            for i in 0..6 { sig[(i, i)] = base.s[i]; }
            let back = &base.u * sig * base.v.transpose();
            prop_assert!((back - &m).norm() <= 1e-13 * base.s[0].max(1e-300));
        }
    }

    #[test]
    fn extremes_are_values_not_panics() {
        let m = DMatrix::from_element(3, 2, 1e300);
        let f = svd(&m, "m").unwrap();
        assert_eq!(f.rank(), 1);
        assert!(f.s[0].is_finite());
        let big = DMatrix::from_fn(4, 3, |i, j| f64::MAX * if i == j { 1.0 } else { 0.5 });
        let f = svd(&big, "m").unwrap();
        assert_eq!(f.rank(), 3);
        assert!(f.condition().is_finite());
        let tiny = DMatrix::from_fn(4, 3, |i, j| 1e-310 * if i == j { 1.0 } else { 0.0 });
        assert_eq!(svd(&tiny, "m").unwrap().rank(), 3);
        assert_eq!(svd(&DMatrix::zeros(4, 3), "m").unwrap().rank(), 0);
        let mut nan = DMatrix::zeros(2, 2);
        nan[(0, 1)] = f64::NAN;
        assert!(matches!(svd(&nan, "m"), Err(ReconError::NonFinite { .. })));
    }
}

/// A fixed linear map `x ↦ B x` applied once per sample (the reductions of the solvers: `Kᵀ`,
/// `Zᵀ diag(w)`, …), stored by columns so that every pass adds one input's column over
/// contiguous memory, each output's sum in the order of the inputs (the same sums as
/// `Σ_j B_ij x_j` from `j = 0`, bit for bit). Up to 16 rows the columns are padded with zeros
/// to 8, 12 or 16 rows: the loop over the rows then has a constant length, unrolls and runs on
/// packed operations instead of a loop of a handful of iterations with its set-up per column.
#[derive(Clone, Debug)]
pub(crate) struct ColumnMap {
    rows: usize,
    stride: usize,
    data: Vec<f64>,
}

impl ColumnMap {
    /// The map with `rows` rows and entries `b(i, j)` for `j < cols`.
    pub(crate) fn new(rows: usize, cols: usize, b: impl Fn(usize, usize) -> f64) -> Self {
        let stride = match rows {
            0..=8 => 8,
            9..=12 => 12,
            13..=16 => 16,
            _ => rows,
        };
        let mut data = vec![0.0; stride * cols];
        for j in 0..cols {
            for i in 0..rows {
                data[j * stride + i] = b(i, j);
            }
        }
        Self { rows, stride, data }
    }

    /// `out = B x` (`out.len()` is the number of rows, `x.len()` the number of columns).
    #[inline]
    pub(crate) fn apply(&self, x: &[f64], out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.rows);
        debug_assert_eq!(x.len() * self.stride, self.data.len());
        match self.stride {
            8 => self.fixed::<8>(x, out),
            12 => self.fixed::<12>(x, out),
            16 => self.fixed::<16>(x, out),
            _ => {
                out.fill(0.0);
                for (col, &xj) in self.data.chunks_exact(self.stride).zip(x) {
                    for (o, c) in out.iter_mut().zip(col) {
                        *o += c * xj;
                    }
                }
            }
        }
    }

    #[inline]
    fn fixed<const W: usize>(&self, x: &[f64], out: &mut [f64]) {
        let mut acc = [0.0; W];
        for (col, &xj) in self.data.chunks_exact(W).zip(x) {
            let col: &[f64; W] = col.try_into().expect("columns of the stride");
            for (a, c) in acc.iter_mut().zip(col) {
                *a += c * xj;
            }
        }
        out.copy_from_slice(&acc[..self.rows]);
    }
}

#[cfg(test)]
mod column_map_tests {
    use rand::RngExt;

    use super::ColumnMap;

    /// Every stride (8, 12, 16 and unpadded) against the sum written out, bit for bit.
    #[test]
    fn column_map_is_the_plain_product_bit_for_bit() {
        let mut rng = simgen::rng(17, simgen::Stream::Design);
        let mut next = || rng.random_range(-0.5f64..0.5);
        for rows in [1, 6, 8, 9, 12, 13, 16, 17, 30] {
            let cols = 11;
            let b: Vec<f64> = (0..rows * cols).map(|_| next()).collect();
            let x: Vec<f64> = (0..cols).map(|_| next() * 1e3).collect();
            let map = ColumnMap::new(rows, cols, |i, j| b[i * cols + j]);
            let mut out = vec![f64::NAN; rows];
            map.apply(&x, &mut out);
            for i in 0..rows {
                let mut s = 0.0;
                for j in 0..cols {
                    s += b[i * cols + j] * x[j];
                }
                assert_eq!(out[i].to_bits(), s.to_bits(), "rows {rows}, row {i}");
            }
        }
    }
}
