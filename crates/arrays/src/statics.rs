//! Still intervals and the static calibration of every axis: a gain row and a bias per axis
//! (a 3×3 gain/misalignment matrix and a bias vector per triaxial unit) from the board held
//! still in several orientations.
//!
//! # The model
//! Held still, every point of a rigid body has the same specific force `f_k` (gravity in the
//! body frame, `|f_k| = g`), so axis `j` reads `y_jk = g_j·f_k + b_j` in pose `k`, with the gain
//! row `g_j = k_j s_j` (scale `k_j = |g_j|`, direction `s_j`) and the bias `b_j`. For a triad
//! the three rows are its 3×3 gain/misalignment matrix `G_u`. Unknowns: `4N` per-axis values
//! and one specific force per pose (two angles: its length is the known `g`).
//!
//! **Gauge.** `g_j ↦ Q g_j`, `f_k ↦ Q f_k` with any rotation `Q` leaves every reading
//! unchanged: the static data fix the array only up to a common rotation. It is fixed by
//! aligning the gain rows with the nominal directions: `Q` minimises `Σ_j |g_j − s_j⁰|²`
//! (orthogonal Procrustes), i.e. `Σ_j s_j⁰ g_jᵀ` is symmetric. Without a known `g` a common
//! scale would be free too; `g` is an input (default 9.80665 m/s²).
//!
//! **Solution.** Alternating least squares: for fixed poses each axis is a 4-unknown linear
//! fit; for fixed axes each pose is a linear fit on the sphere `|f| = g` (the secular equation
//! of the trust-region subproblem, solved by Newton on the multiplier). Then the gauge.
//!
//! **Uncertainty.** The Gauss–Newton covariance `s²·Z(ZᵀJᵀJZ)⁻¹Zᵀ`, with `Z` a basis of the
//! directions that keep the gauge condition (3 linear constraints) and `s²` the residual
//! variance of the pose means (`RSS/(m − p + 3)`), so the 1-σ includes what the model misses.
//!
//! **Identifiability.** Beyond the gauge, one transformation is common to the whole array:
//! `g_j ↦ (I + S)g_j`, `b_j ↦ b_j − g_j·w`, `f_k ↦ f_k + w − S f_k` with `S` symmetric leaves
//! every reading unchanged to first order, and it keeps `|f_k| = g` when `f_kᵀ S f_k = f_kᵀ w`
//! for every pose. That is one linear condition per pose on the 9 numbers `(S, w)` (the
//! quadric through the poses of a triad's classical ellipsoid fit): the poses determine every
//! gain and bias only if the `k×9` matrix of rows `[f_x², f_y², f_z², 2f_xf_y, 2f_xf_z,
//! 2f_yf_z, −g f_x, −g f_y, −g f_z]/g²` has rank 9 — at least 9 poses, on no common quadric of
//! that form. With fewer (4 to 8 spanning poses are accepted) `9 − rank` combinations of all
//! the gains and biases are free: the fit returns one member of a family that fits the data
//! equally well, [`StaticFit::unidentified`] counts them, and every gain and bias 1-σ is
//! reported infinite (each moves along them; the singular `ZᵀJᵀJZ` had given 1-σ anywhere
//! from 0 to 10⁴ on the 8 poses of the repository's excerpt).

use kinematics::{Mat3, Vec3};
use nalgebra::DMatrix;

use crate::ArrayError;

/// Thresholds of [`still_intervals`] (REALDATA.md's values are the defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StillOptions {
    /// Length of the centred window of the moving standard deviation, s.
    pub window: f64,
    /// Largest median (over the axes) moving standard deviation, m/s².
    pub accel_std: f64,
    /// Largest |mean rate| of the reference, rad/s (when a reference is given).
    pub rate: f64,
    /// Shortest run, s.
    pub min_run: f64,
    /// Trimmed at each end of a run, s.
    pub trim: f64,
}

impl Default for StillOptions {
    fn default() -> Self {
        Self {
            window: 1.0,
            accel_std: 0.06,
            rate: 0.08,
            min_run: 3.0,
            trim: 0.5,
        }
    }
}

/// Still intervals `[start, end)` (sample indices) of a record with times `t` and rows of
/// outputs; `rate` (the reference's |Ω| per sample), when given, must be small too.
pub fn still_intervals(
    t: &[f64],
    rows: &[Vec<f64>],
    rate: Option<&[f64]>,
    opts: &StillOptions,
) -> Vec<(usize, usize)> {
    let n = t.len();
    if n < 3 {
        return Vec::new();
    }
    // The median step: a record may hold gaps (an excerpt), which must not stretch windows.
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps[steps.len() / 2];
    let half = ((opts.window / dt / 2.0).round() as usize).max(1);
    let m = rows[0].len();
    // Prefix sums per axis for the moving mean and variance.
    let mut s1 = vec![vec![0.0; m]; n + 1];
    let mut s2 = vec![vec![0.0; m]; n + 1];
    for i in 0..n {
        for j in 0..m {
            s1[i + 1][j] = s1[i][j] + rows[i][j];
            s2[i + 1][j] = s2[i][j] + rows[i][j] * rows[i][j];
        }
    }
    let still: Vec<bool> = (0..n)
        .map(|i| {
            if i < half || i + half >= n {
                return false;
            }
            let (a, b) = (i - half, i + half + 1);
            let w = (b - a) as f64;
            let mut sd: Vec<f64> = (0..m)
                .map(|j| {
                    let mean = (s1[b][j] - s1[a][j]) / w;
                    ((s2[b][j] - s2[a][j]) / w - mean * mean).max(0.0).sqrt()
                })
                .collect();
            sd.sort_by(f64::total_cmp);
            let ok = sd[m / 2] < opts.accel_std;
            ok && rate.is_none_or(|r| {
                let mean = r[a..b].iter().sum::<f64>() / w;
                mean < opts.rate
            })
        })
        .collect();
    let trim = (opts.trim / dt).round() as usize;
    let min_run = (opts.min_run / dt).round() as usize;
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if !still[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && still[i] {
            i += 1;
        }
        if i - start >= min_run && i - start > 2 * trim + 1 {
            out.push((start + trim, i - trim));
        }
    }
    out
}

/// The result of [`static_fit`].
#[derive(Clone, Debug)]
pub struct StaticFit {
    /// Gain row `g_j` per axis.
    pub gain: Vec<Vec3>,
    /// Bias per axis, m/s².
    pub bias: Vec<f64>,
    /// 1-σ of each gain row's components.
    pub gain_sigma: Vec<Vec3>,
    /// 1-σ of each bias.
    pub bias_sigma: Vec<f64>,
    /// Specific force per pose (gauge of the module doc), m/s².
    pub poses: Vec<Vec3>,
    /// RMS of the pose means against the nominal model (`s_j⁰·f̂_k`), m/s².
    pub rms_nominal: f64,
    /// RMS of the pose means against the fitted model, m/s².
    pub rms_fitted: f64,
    /// Alternating iterations used.
    pub iterations: usize,
    /// Combinations of the gains and biases the poses do not determine (module doc,
    /// "Identifiability"; 0 with at least 9 well-spread poses). Where non-zero, every gain and
    /// bias 1-σ is infinite.
    pub unidentified: usize,
}

/// The row of pose `f` in the conditions on `(S, w)` of the module doc ("Identifiability"):
/// `[f_x², f_y², f_z², 2f_xf_y, 2f_xf_z, 2f_yf_z, −g f_x, −g f_y, −g f_z]/g²`.
fn quadric_condition(f: &Vec3, g: f64) -> [f64; 9] {
    let f = f / g;
    [
        f.x * f.x,
        f.y * f.y,
        f.z * f.z,
        2.0 * f.x * f.y,
        2.0 * f.x * f.z,
        2.0 * f.y * f.z,
        -f.x,
        -f.y,
        -f.z,
    ]
}

/// The number of the common transformations `(S, w)` of the module doc ("Identifiability")
/// the poses `f_k` (`|f_k| = g`) leave free: `9 −` the rank of the `k×9` matrix of the
/// conditions, counted with singular values above `1e-3` of the largest (the threshold of the
/// span test of [`static_fit`]).
pub fn unidentified_combinations(poses: &[Vec3], g: f64) -> usize {
    let k = poses.len();
    if k == 0 {
        return 9;
    }
    let m = DMatrix::from_fn(k, 9, |i, c| quadric_condition(&poses[i], g)[c]);
    // The singular values as the square roots of the eigenvalues of the 9×9 Gram matrix
    // (squaring halves the digits, which a decision at 1e-3 does not need).
    let eig = (m.transpose() * &m).symmetric_eigen();
    let max = eig.eigenvalues.max().max(0.0);
    let rank = eig
        .eigenvalues
        .iter()
        .filter(|&&l| l > 0.0 && l.sqrt() > 1e-3 * max.sqrt())
        .count();
    9 - rank.min(9)
}

fn solve_on_sphere(a: &nalgebra::Matrix3<f64>, b: &Vec3, radius: f64) -> Vec3 {
    // min |A f − c|² with |f| = radius, given AᵀA = a and Aᵀc = b: f(μ) = (a + μI)⁻¹ b, with μ
    // from |f(μ)| = radius. Eigen-decomposition of the 3×3 normal matrix.
    let eig = a.symmetric_eigen();
    let beta = eig.eigenvectors.transpose() * b;
    let f = |mu: f64| -> f64 {
        (0..3)
            .map(|i| (beta[i] / (eig.eigenvalues[i] + mu)).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let lmin = eig.eigenvalues.min();
    // |f(μ)| decreases for μ > −λ_min; bracket and bisect (robust, 3×3).
    let mut lo = -lmin + 1e-12 * (1.0 + lmin.abs());
    let mut hi = b.norm() / radius - lmin + 1.0;
    if f(lo) < radius {
        // The unconstrained minimum lies inside the sphere: take its direction.
        let x = eig.eigenvectors * Vec3::from_fn(|i, _| beta[i] / eig.eigenvalues[i]);
        return x.normalize() * radius;
    }
    while f(hi) > radius {
        hi = 2.0 * hi + 1.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > radius {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mu = 0.5 * (lo + hi);
    eig.eigenvectors * Vec3::from_fn(|i, _| beta[i] / (eig.eigenvalues[i] + mu))
}

/// Fits gain rows, biases and pose forces to the pose means `means[k][j]` (pose `k`, axis `j`)
/// given the nominal directions `nominal[j]` and the gravity `g` (m/s²).
///
/// Needs at least 4 poses whose specific forces span space (fewer cannot separate a gain row
/// from the bias); a set that does not is refused with the reason. Every gain and bias is
/// determined only from 9 well-spread poses on (module doc, "Identifiability"); with 4 to 8
/// the fit is one of a family that fits equally, flagged by [`StaticFit::unidentified`] and
/// infinite 1-σ.
pub fn static_fit(nominal: &[Vec3], means: &[Vec<f64>], g: f64) -> Result<StaticFit, ArrayError> {
    let (n, k) = (nominal.len(), means.len());
    if k < 4 {
        return Err(ArrayError::Degenerate(format!(
            "{k} still pose{}: at least 4 orientations are needed for a gain matrix and a bias \
             (9 to determine every gain and bias)",
            if k == 1 { "" } else { "s" }
        )));
    }
    if means.iter().any(|m| m.len() != n) {
        return Err(ArrayError::Input(
            "every pose needs one mean per axis".into(),
        ));
    }
    // Start: the nominal model, poses from the nominal directions.
    let mut gain: Vec<Vec3> = nominal.to_vec();
    let mut bias = vec![0.0; n];
    let pose_fit = |gain: &[Vec3], bias: &[f64], m: &[f64]| -> Vec3 {
        let mut a = nalgebra::Matrix3::zeros();
        let mut b = Vec3::zeros();
        for j in 0..n {
            a += gain[j] * gain[j].transpose();
            b += gain[j] * (m[j] - bias[j]);
        }
        solve_on_sphere(&a, &b, g)
    };
    let mut poses: Vec<Vec3> = means.iter().map(|m| pose_fit(&gain, &bias, m)).collect();
    // The poses must span space, or a gain row and the bias mix.
    {
        let mut s = DMatrix::zeros(k, 4);
        for (i, f) in poses.iter().enumerate() {
            s[(i, 0)] = f.x / g;
            s[(i, 1)] = f.y / g;
            s[(i, 2)] = f.z / g;
            s[(i, 3)] = 1.0;
        }
        let sv = s.singular_values();
        let ratio = sv.min() / sv.max();
        if ratio < 1e-3 {
            return Err(ArrayError::Degenerate(format!(
                "the {k} still poses do not span the orientations needed (smallest/largest \
                 singular value of [f/g 1] is {ratio:.1e}): hold the array still in more \
                 distinct orientations"
            )));
        }
    }
    let rss = |gain: &[Vec3], bias: &[f64], poses: &[Vec3]| -> f64 {
        let mut s = 0.0;
        for (m, f) in means.iter().zip(poses) {
            for j in 0..n {
                s += (m[j] - gain[j].dot(f) - bias[j]).powi(2);
            }
        }
        s
    };
    let rms_nominal = (rss(nominal, &vec![0.0; n], &poses) / (n * k) as f64).sqrt();
    let mut iterations = 0;
    let mut last = f64::INFINITY;
    for it in 0..2000 {
        iterations = it + 1;
        // Axes for fixed poses: [g_j; b_j] by least squares over the poses.
        let mut ata = nalgebra::Matrix4::<f64>::zeros();
        for f in &poses {
            let x = nalgebra::Vector4::new(f.x, f.y, f.z, 1.0);
            ata += x * x.transpose();
        }
        let Some(inv) = ata.try_inverse() else {
            return Err(ArrayError::Degenerate(
                "the still poses do not separate gains from biases".into(),
            ));
        };
        for j in 0..n {
            let mut atb = nalgebra::Vector4::<f64>::zeros();
            for (m, f) in means.iter().zip(&poses) {
                atb += nalgebra::Vector4::new(f.x, f.y, f.z, 1.0) * m[j];
            }
            let x = inv * atb;
            gain[j] = Vec3::new(x[0], x[1], x[2]);
            bias[j] = x[3];
        }
        for (p, m) in poses.iter_mut().zip(means) {
            *p = pose_fit(&gain, &bias, m);
        }
        let r = rss(&gain, &bias, &poses);
        if (last - r).abs() <= 1e-13 * r.max(1e-300) || r < 1e-28 {
            break;
        }
        last = r;
    }
    // Gauge: rotate so that Σ s⁰ gᵀ is symmetric (Procrustes onto the nominal directions).
    let mut c = Mat3::zeros();
    for j in 0..n {
        c += nominal[j] * gain[j].transpose();
    }
    // Q maximising trace(Q Σ g s⁰ᵀ)... with g ↦ Q g: Q = polar factor of Σ s⁰ gᵀ.
    let svd = c.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Mat3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let q = u * d * vt;
    for gj in &mut gain {
        *gj = q * *gj;
    }
    for p in &mut poses {
        *p = q * *p;
    }
    let r = rss(&gain, &bias, &poses);
    let rms_fitted = (r / (n * k) as f64).sqrt();

    // Covariance: parameters [g_j (3), b_j] per axis, then two tangent angles per pose.
    let np = 4 * n + 2 * k;
    let m = n * k;
    let mut jac = DMatrix::zeros(m, np);
    let tangents: Vec<(Vec3, Vec3)> = poses
        .iter()
        .map(|f| {
            let u = f.normalize();
            let a = if u.x.abs() < 0.9 {
                Vec3::x()
            } else {
                Vec3::y()
            };
            let e1 = u.cross(&a).normalize();
            (e1, u.cross(&e1))
        })
        .collect();
    for (kk, f) in poses.iter().enumerate() {
        for j in 0..n {
            let row = kk * n + j;
            for c in 0..3 {
                jac[(row, 4 * j + c)] = f[c];
            }
            jac[(row, 4 * j + 3)] = 1.0;
            let (e1, e2) = tangents[kk];
            jac[(row, 4 * n + 2 * kk)] = g * gain[j].dot(&e1);
            jac[(row, 4 * n + 2 * kk + 1)] = g * gain[j].dot(&e2);
        }
    }
    // Gauge constraints: the antisymmetric part of Σ s⁰ δgᵀ is zero.
    let mut cons = DMatrix::zeros(3, np);
    for j in 0..n {
        let s = nominal[j];
        for (ci, (a, b)) in [(1usize, 2usize), (2, 0), (0, 1)].iter().enumerate() {
            // (s δgᵀ − δg sᵀ)_{ab} = s_a δg_b − δg_a s_b
            cons[(ci, 4 * j + b)] += s[*a];
            cons[(ci, 4 * j + a)] -= s[*b];
        }
    }
    let z = null_space(&cons, np);
    let jz = &jac * &z;
    let info = jz.transpose() * &jz;
    let dof = (m as f64 - np as f64 + 3.0).max(1.0);
    let s2 = r / dof;
    let cov = match info.clone().try_inverse() {
        Some(inv) => &z * inv * z.transpose() * s2,
        None => {
            return Err(ArrayError::Degenerate(
                "the static problem is singular beyond its gauge (too few distinct poses)".into(),
            ));
        }
    };
    let unidentified = unidentified_combinations(&poses, g);
    let sd = |i: usize| {
        if unidentified > 0 {
            f64::INFINITY
        } else {
            cov[(i, i)].max(0.0).sqrt()
        }
    };
    Ok(StaticFit {
        gain_sigma: (0..n)
            .map(|j| Vec3::new(sd(4 * j), sd(4 * j + 1), sd(4 * j + 2)))
            .collect(),
        bias_sigma: (0..n).map(|j| sd(4 * j + 3)).collect(),
        gain,
        bias,
        poses,
        rms_nominal,
        rms_fitted,
        iterations,
        unidentified,
    })
}

/// An orthonormal basis (columns) of the null space of `c` (rows × `np`).
pub(crate) fn null_space(c: &DMatrix<f64>, np: usize) -> DMatrix<f64> {
    // Complete the row space of c by the SVD of cᵀ padded to square.
    let mut a = DMatrix::zeros(np, np);
    for i in 0..c.nrows() {
        for j in 0..np {
            a[(j, i)] = c[(i, j)];
        }
    }
    let svd = a.svd(true, false);
    let u = svd.u.unwrap();
    let s = svd.singular_values;
    let tol = 1e-12 * s.max().max(1e-300);
    let mut order: Vec<usize> = (0..np).collect();
    order.sort_by(|&x, &y| s[y].total_cmp(&s[x]));
    let rank = s.iter().filter(|v| **v > tol).count();
    let cols: Vec<usize> = order[rank..].to_vec();
    DMatrix::from_fn(np, cols.len(), |i, k| u[(i, cols[k])])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_unit(rng: &mut ChaCha8Rng) -> Vec3 {
        loop {
            let v = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm() > 0.2 && v.norm() < 1.0 {
                return v.normalize();
            }
        }
    }

    /// Exact data: the fit reproduces the readings to rounding, and gains and biases up to the
    /// gauge rotation (which is then checked against the Procrustes rule).
    #[test]
    fn exact_poses_are_fitted_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let nominal: Vec<Vec3> = (0..12).map(|j| Vec3::ith(j % 3, 1.0)).collect();
        let gain: Vec<Vec3> = nominal
            .iter()
            .map(|s| {
                s * rng.random_range(0.97..1.03)
                    + Vec3::new(
                        rng.random_range(-0.02..0.02),
                        rng.random_range(-0.02..0.02),
                        rng.random_range(-0.02..0.02),
                    )
            })
            .collect();
        let bias: Vec<f64> = (0..12).map(|_| rng.random_range(-0.5..0.5)).collect();
        let g = 9.81;
        let means: Vec<Vec<f64>> = (0..15)
            .map(|_| {
                let f = random_unit(&mut rng) * g;
                (0..12).map(|j| gain[j].dot(&f) + bias[j]).collect()
            })
            .collect();
        let fit = static_fit(&nominal, &means, g).unwrap();
        // Scale of the readings is g ≈ 10 m/s²: 1e-9 of it is far below any noise.
        assert!(fit.rms_fitted < 1e-8, "{}", fit.rms_fitted);
        assert!(fit.rms_nominal > 0.05);
        for j in 0..12 {
            // The gauge may rotate the gains by the Procrustes rotation; the gain norms and the
            // biases are gauge-free.
            assert!((fit.gain[j].norm() - gain[j].norm()).abs() < 1e-8);
            assert!((fit.bias[j] - bias[j]).abs() < 1e-8, "{j}");
        }
        for p in &fit.poses {
            assert!((p.norm() - g).abs() < 1e-9);
        }
        // Gauge condition: Σ s⁰ gᵀ symmetric.
        let c = (0..12).fold(Mat3::zeros(), |c, j| {
            c + nominal[j] * fit.gain[j].transpose()
        });
        assert!((c - c.transpose()).norm() < 1e-9);
    }

    /// Monte Carlo (200 draws): the reported 1-σ of gains and biases matches the scatter of
    /// the estimates about the truth (expressed in the fit's gauge). With 96 + 24 parameters
    /// per draw, the mean of z² over 200 draws has a sampling error of about 1 %; the window
    /// [0.8, 1.25] allows for the linearisation and the estimated residual variance.
    #[test]
    fn reported_sigmas_match_the_monte_carlo_scatter() {
        use rand_distr::{Distribution, Normal};
        let n = 12;
        let nominal: Vec<Vec3> = (0..n).map(|j| Vec3::ith(j % 3, 1.0)).collect();
        let noise = Normal::new(0.0, 0.01).unwrap();
        let (mut z2_gain, mut z2_bias, mut count_g, mut count_b) = (0.0, 0.0, 0usize, 0usize);
        for draw in 0..200u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + draw);
            let gain: Vec<Vec3> = nominal
                .iter()
                .map(|s| {
                    s * rng.random_range(0.98..1.02)
                        + Vec3::new(
                            rng.random_range(-0.02..0.02),
                            rng.random_range(-0.02..0.02),
                            rng.random_range(-0.02..0.02),
                        )
                })
                .collect();
            let bias: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
            let g = 9.81;
            let means: Vec<Vec<f64>> = (0..12)
                .map(|_| {
                    let f = random_unit(&mut rng) * g;
                    (0..n)
                        .map(|j| gain[j].dot(&f) + bias[j] + noise.sample(&mut rng))
                        .collect()
                })
                .collect();
            let fit = static_fit(&nominal, &means, g).unwrap();
            // The truth in the fit's gauge: rotated so that Σ s⁰ gᵀ is symmetric.
            let c = (0..n).fold(Mat3::zeros(), |c, j| c + nominal[j] * gain[j].transpose());
            let svd = c.svd(true, true);
            let q = svd.u.unwrap() * svd.v_t.unwrap();
            for j in 0..n {
                let truth = q * gain[j];
                for k in 0..3 {
                    z2_gain += ((fit.gain[j][k] - truth[k]) / fit.gain_sigma[j][k]).powi(2);
                    count_g += 1;
                }
                z2_bias += ((fit.bias[j] - bias[j]) / fit.bias_sigma[j]).powi(2);
                count_b += 1;
            }
        }
        let (zg, zb) = (z2_gain / count_g as f64, z2_bias / count_b as f64);
        assert!((0.8..1.25).contains(&zg), "mean z² of the gains {zg}");
        assert!((0.8..1.25).contains(&zb), "mean z² of the biases {zb}");
    }

    /// Exact readings of 12 axes in `poses` random poses (seed 9).
    fn exact_problem(poses: usize) -> (Vec<Vec3>, Vec<Vec<f64>>, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let nominal: Vec<Vec3> = (0..12).map(|j| Vec3::ith(j % 3, 1.0)).collect();
        let gain: Vec<Vec3> = nominal
            .iter()
            .map(|s| s * rng.random_range(0.97..1.03))
            .collect();
        let bias: Vec<f64> = (0..12).map(|_| rng.random_range(-0.5..0.5)).collect();
        let g = 9.81;
        let means = (0..poses)
            .map(|_| {
                let f = random_unit(&mut rng) * g;
                (0..12).map(|j| gain[j].dot(&f) + bias[j]).collect()
            })
            .collect();
        (nominal, means, g)
    }

    /// The identifiability of the module doc: 8 poses leave one combination free (flagged,
    /// every 1-σ infinite), 9 and 12 none (finite 1-σ). Independent route for the free
    /// combination: the null vector `(S, w)` of the 8×9 conditions, applied to the fitted
    /// solution by `ε = 1e-3` (`g ↦ (I + εS)g`, `b ↦ b − εg·w`, `f ↦ f + ε(w − Sf)` put back
    /// on the sphere), must leave the RMS residual of the exact data at the second order in
    /// `ε`, below a hundredth of what the change of the same size along the most determined
    /// combination does at the first order (measured: 3.7e-6 against 4.5e-3 m/s²; a free
    /// combination that were not free would move it at the first order like the other).
    #[test]
    fn too_few_poses_leave_a_common_combination_free_and_say_so() {
        for (k, free) in [(8, 1), (9, 0), (12, 0)] {
            let (nominal, means, g) = exact_problem(k);
            let fit = static_fit(&nominal, &means, g).unwrap();
            assert_eq!(fit.unidentified, free, "{k} poses");
            let finite = fit
                .gain_sigma
                .iter()
                .all(|s| s.iter().all(|v| v.is_finite()))
                && fit.bias_sigma.iter().all(|v| v.is_finite());
            assert_eq!(finite, free == 0, "{k} poses: 1-σ {:?}", fit.bias_sigma);
            if free == 0 {
                continue;
            }
            // Padded with zero rows to 9×9, so that the SVD's V is complete.
            let m = DMatrix::from_fn(k.max(9), 9, |i, c| {
                if i >= k {
                    0.0
                } else {
                    quadric_condition(&fit.poses[i], g)[c]
                }
            });
            let svd = m.svd(false, true);
            let vt = svd.v_t.unwrap();
            let i0 = (0..9)
                .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
                .unwrap();
            let i1 = (0..9)
                .max_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
                .unwrap();
            let rms_after = |v: &[f64]| -> f64 {
                let sm = Mat3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
                // `w` in units of g (the columns were scaled by 1/g).
                let w = Vec3::new(v[6], v[7], v[8]) * g;
                let eps = 1e-3;
                let gain: Vec<Vec3> = fit.gain.iter().map(|gj| gj + eps * sm * gj).collect();
                let bias: Vec<f64> = (0..12)
                    .map(|j| fit.bias[j] - eps * fit.gain[j].dot(&w))
                    .collect();
                let mut s2 = 0.0;
                for (mk, f) in means.iter().zip(&fit.poses) {
                    let f2 = (f + eps * (w - sm * f)).normalize() * g;
                    for j in 0..12 {
                        s2 += (mk[j] - gain[j].dot(&f2) - bias[j]).powi(2);
                    }
                }
                (s2 / (12 * k) as f64).sqrt()
            };
            let null: Vec<f64> = (0..9).map(|c| vt[(i0, c)]).collect();
            let other: Vec<f64> = (0..9).map(|c| vt[(i1, c)]).collect();
            let (along, across) = (rms_after(&null), rms_after(&other));
            assert!(
                along < 1e-2 * across && across > 1e-3,
                "{k} poses: along the free combination {along:e}, across {across:e}"
            );
        }
    }

    #[test]
    fn too_few_or_degenerate_poses_are_refused_with_the_reason() {
        let nominal: Vec<Vec3> = (0..6).map(|j| Vec3::ith(j % 3, 1.0)).collect();
        let same: Vec<Vec<f64>> = (0..6)
            .map(|_| vec![0.0, 0.0, 9.81, 0.0, 0.0, 9.81])
            .collect();
        let e = static_fit(&nominal, &same, 9.81).unwrap_err().to_string();
        assert!(e.contains("do not span"), "{e}");
        let e = static_fit(&nominal, &same[..3], 9.81)
            .unwrap_err()
            .to_string();
        assert!(e.contains("at least 4"), "{e}");
    }

    #[test]
    fn still_intervals_find_the_still_runs() {
        // 10 s still, 2 s shaking, 6 s still at 50 Hz.
        let dt = 0.02;
        let t: Vec<f64> = (0..900).map(|i| i as f64 * dt).collect();
        let rows: Vec<Vec<f64>> = t
            .iter()
            .map(|&ti| {
                let shake = if (10.0..12.0).contains(&ti) {
                    (ti * 40.0).sin() * 3.0
                } else {
                    0.0
                };
                vec![9.81 + shake, shake, -shake]
            })
            .collect();
        let iv = still_intervals(&t, &rows, None, &StillOptions::default());
        assert_eq!(iv.len(), 2, "{iv:?}");
        assert!(t[iv[0].1] < 10.0 && t[iv[1].0] > 12.0);
    }
}
