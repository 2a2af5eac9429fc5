//! The measurement model of the filter: the outputs projected onto the left null space of the
//! sensitive directions, so that `σ_L` drops out exactly, and the Gauss–Newton update of the
//! state `(Ω, Ω̇)` against one projected sample.
//!
//! With calibrated outputs `p_j = (y_j − b_j)/k_j`, weights `w_j = |k_j|/σ_j` (1 when the noise
//! is unknown), `S_w = diag(w) S` (rows `w_j s_jᵀ`) and `Z` an orthonormal basis of the left
//! null space of `S_w` (N × (N−3)):
//!
//! ```text
//! z = Zᵀ diag(w) p = G Ω̇ + h(Ω) + v,   G = Zᵀ diag(w) C,   h_ℓ(Ω) = Ωᵀ A_ℓ Ω,
//! A_ℓ = Σ_j (Zᵀ diag(w))_ℓj M_j,       v ~ N(0, I) (N(0, λI) with λ unknown).
//! ```
//!
//! `σ_L` comes back by weighted least squares for a given `(Ω, Ω̇)`:
//! `σ_L = E (p − C Ω̇ − q(Ω))`, `E = (S_wᵀS_w)⁻¹ S_wᵀ diag(w)`.

use kinematics::{Layout, Mat3, Motion, Vec3};
use nalgebra::{DMatrix, Matrix6, SymmetricEigen, Vector6};

use crate::ReconError;
use crate::linalg::ColumnMap;

/// The filter state `(Ω, τ·Ω̇)` (the second half scaled by the filter's time unit `τ`).
pub type Vec6 = Vector6<f64>;
/// A 6×6 matrix (covariances and information matrices of the state).
pub type Mat6 = Matrix6<f64>;

/// Smallest ratio of the smallest to the largest singular value of the weighted directions
/// `S_w` accepted: below it `σ_L` cannot be separated from the data.
const MIN_DIRECTION_SPREAD: f64 = 1e-6;

/// A layout set up for the filter (per-layout work done once).
#[derive(Clone, Debug)]
pub struct Model {
    n: usize,
    m: usize,
    /// Rows `0..m`: `Zᵀ diag(w/k)`; rows `m..m+3`: `E diag(1/k)`, `(m+3) × N`.
    reduce: ColumnMap,
    /// Offsets subtracted after `reduce` (the bias terms), length `m + 3`.
    offset: Vec<f64>,
    /// Rows of `G`.
    g: Vec<Vec3>,
    /// `A_ℓ`.
    a: Vec<Mat3>,
    /// `E C`.
    ec: Mat3,
    /// `Σ_j E_ij M_j`, `i = 0..3`.
    em: [Mat3; 3],
    /// Whether the weights came from known noise levels (then the noise is unit).
    known_noise: bool,
}

/// One sample reduced for the filter: `z` (length `N − 3`) and `d = E p`.
#[derive(Clone, Debug, PartialEq)]
pub struct Reduced {
    /// Projected outputs `z`.
    pub z: Vec<f64>,
    /// `E p`, the data part of the least-squares `σ_L`.
    pub d: Vec3,
}

impl Model {
    /// Sets up `layout`, weighting by `noise` (1-σ per sensor in m/s² on the raw outputs) when
    /// given. Needs at least 4 sensors (one projected equation); refuses directions that do
    /// not span space.
    pub fn new(layout: &Layout, noise: Option<&[f64]>) -> Result<Self, ReconError> {
        let n = layout.len();
        crate::linalg::check_sensor_count(layout)?;
        if n < 4 {
            return Err(ReconError::TooFewSensors {
                solver: "filter".into(),
                need: 7,
                have: n,
            });
        }
        if let Some(sig) = noise {
            super::check_noise(layout, sig)?;
        }
        let sensors = layout.sensors();
        let w: Vec<f64> = sensors
            .iter()
            .enumerate()
            .map(|(j, s)| s.scale().abs() / noise.map_or(1.0, |v| v[j]))
            .collect();
        let sw = DMatrix::from_fn(n, 3, |j, i| w[j] * sensors[j].direction()[i]);
        let sts = sw.transpose() * &sw;
        let eig = SymmetricEigen::new(sts.clone());
        let (lo, hi) = eig
            .eigenvalues
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
                (lo.min(*v), hi.max(*v))
            });
        if !(lo > 0.0 && (lo / hi).sqrt() > MIN_DIRECTION_SPREAD) {
            return Err(ReconError::RankDeficient {
                matrix: "S (the sensitive directions)".into(),
                rank: eig.eigenvalues.iter().filter(|v| **v > 1e-12 * hi).count(),
                need: 3,
                reason: "the directions do not span space, so σ_L cannot be separated from the \
                         angular terms"
                    .into(),
            });
        }
        // Z: eigenvectors of the projector I − S_w (S_wᵀS_w)⁻¹ S_wᵀ with eigenvalue 1.
        let sts_inv = sts.try_inverse().expect("positive definite checked above");
        let proj = DMatrix::identity(n, n) - &sw * &sts_inv * sw.transpose();
        let pe = SymmetricEigen::new(proj);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&i, &j| pe.eigenvalues[j].total_cmp(&pe.eigenvalues[i]));
        let m = n - 3;
        let zt = DMatrix::from_fn(m, n, |l, j| pe.eigenvectors[(j, order[l])] * w[j]);
        let e = &sts_inv * sw.transpose() * DMatrix::from_diagonal(&nalgebra::DVector::from(w));
        let c: Vec<Vec3> = sensors.iter().map(|s| s.lever()).collect();
        let mm: Vec<Mat3> = sensors.iter().map(|s| s.quadratic_form()).collect();
        let g = (0..m)
            .map(|l| (0..n).fold(Vec3::zeros(), |acc, j| acc + c[j] * zt[(l, j)]))
            .collect();
        let a = (0..m)
            .map(|l| (0..n).fold(Mat3::zeros(), |acc, j| acc + mm[j] * zt[(l, j)]))
            .collect();
        let ec = Mat3::from_fn(|i, k| (0..n).map(|j| e[(i, j)] * c[j][k]).sum());
        let em = [0, 1, 2].map(|i| (0..n).fold(Mat3::zeros(), |acc, j| acc + mm[j] * e[(i, j)]));
        let coef = |r: usize, j: usize| {
            (if r < m { zt[(r, j)] } else { e[(r - m, j)] }) / sensors[j].scale()
        };
        let reduce = ColumnMap::new(m + 3, n, coef);
        let offset: Vec<f64> = (0..m + 3)
            .map(|r| (0..n).map(|j| coef(r, j) * sensors[j].bias()).sum())
            .collect();
        Ok(Self {
            n,
            m,
            reduce,
            offset,
            g,
            a,
            ec,
            em,
            known_noise: noise.is_some(),
        })
    }

    /// Number of sensors `N`.
    pub fn sensors(&self) -> usize {
        self.n
    }

    /// Number of projected equations `N − 3`.
    pub fn equations(&self) -> usize {
        self.m
    }

    /// Whether the weights come from known noise levels (the projected noise is then unit).
    pub fn known_noise(&self) -> bool {
        self.known_noise
    }

    /// Rows of `G` (the coefficients of `Ω̇`).
    pub fn g(&self) -> &[Vec3] {
        &self.g
    }

    /// The quadratic forms `A_ℓ`.
    pub fn forms(&self) -> &[Mat3] {
        &self.a
    }

    /// Reduces raw outputs `y` (layout order, finite) into `out` (no allocation when `out`
    /// has the right length and `N ≤ 64`).
    pub fn reduce_into(&self, y: &[f64], out: &mut Reduced) {
        // The map's result on the stack up to 64 rows (no allocation per sample).
        let k = self.m + 3;
        if k <= 16 {
            let mut acc = [0.0; 16];
            self.reduce.apply(y, &mut acc[..k]);
            self.finish_reduce(&acc[..k], out);
        } else if k <= 64 {
            let mut acc = [0.0; 64];
            self.reduce.apply(y, &mut acc[..k]);
            self.finish_reduce(&acc[..k], out);
        } else {
            let mut acc = vec![0.0; k];
            self.reduce.apply(y, &mut acc);
            self.finish_reduce(&acc, out);
        }
    }

    /// `z` and `d` from the reduction's rows `acc` (the offsets subtracted).
    #[inline]
    fn finish_reduce(&self, acc: &[f64], out: &mut Reduced) {
        let m = self.m;
        out.z.resize(m, 0.0);
        for (zr, (a, o)) in out.z.iter_mut().zip(acc.iter().zip(&self.offset)) {
            *zr = a - o;
        }
        out.d = Vec3::new(
            acc[m] - self.offset[m],
            acc[m + 1] - self.offset[m + 1],
            acc[m + 2] - self.offset[m + 2],
        );
    }

    /// [`Model::reduce_into`] into a new value.
    pub fn reduce(&self, y: &[f64]) -> Reduced {
        let mut r = Reduced {
            z: vec![0.0; self.m],
            d: Vec3::zeros(),
        };
        self.reduce_into(y, &mut r);
        r
    }

    /// The full motion for `(Ω, Ω̇)` with `σ_L` by weighted least squares from `d`.
    pub fn motion(&self, d: &Vec3, omega: &Vec3, omega_dot: &Vec3) -> Motion {
        let quad = Vec3::new(
            omega.dot(&(self.em[0] * omega)),
            omega.dot(&(self.em[1] * omega)),
            omega.dot(&(self.em[2] * omega)),
        );
        Motion::new(d - self.ec * omega_dot - quad, *omega_dot, *omega)
    }

    /// The residual `z − G Ω̇ − h(Ω)`'s squared norm at `(Ω, Ω̇)`.
    pub fn residual_norm2(&self, z: &[f64], omega: &Vec3, omega_dot: &Vec3) -> f64 {
        residual_norm2(&self.a, &self.g, z, omega, omega_dot)
    }

    /// Fisher information of one sample on `(Ω, Ω̇)` (unit noise, physical units): `JᵀJ` with
    /// rows `J_ℓ = [2(A_ℓΩ)ᵀ, G_ℓᵀ]`.
    pub fn information(&self, omega: &Vec3) -> Mat6 {
        let mut info = Mat6::zeros();
        for (a, g) in self.a.iter().zip(&self.g) {
            let aw = a * omega * 2.0;
            let j = Vec6::new(aw.x, aw.y, aw.z, g.x, g.y, g.z);
            info += j * j.transpose();
        }
        info
    }
}

/// `Σ_ℓ (z_ℓ − g_ℓ·b − wᵀA_ℓw)²`: the residual of [`Model`] (`b = Ω̇`) and of [`Scaled`]
/// (rows `g/τ`, `b = τΩ̇`).
fn residual_norm2(a: &[Mat3], g: &[Vec3], z: &[f64], w: &Vec3, b: &Vec3) -> f64 {
    a.iter()
        .zip(g)
        .zip(z)
        .map(|((a, g), z)| (z - g.dot(b) - w.dot(&(a * w))).powi(2))
        .sum()
}

/// The measurement part of the model for a filter of time unit `τ`: the rows of `G/τ` (so the
/// state holds `τΩ̇`) and the constant block `(G/τ)ᵀ(G/τ)`.
#[derive(Clone, Debug)]
pub(crate) struct Scaled {
    pub(crate) g: Vec<Vec3>,
    pub(crate) gtg: Mat3,
    pub(crate) a: Vec<Mat3>,
}

impl Scaled {
    pub(crate) fn new(model: &Model, tau: f64) -> Self {
        let g: Vec<Vec3> = model.g.iter().map(|g| g / tau).collect();
        let gtg = g
            .iter()
            .fold(Mat3::zeros(), |acc, g| acc + g * g.transpose());
        Self {
            g,
            gtg,
            a: model.a.clone(),
        }
    }

    /// `‖z − h(x)‖²` at the scaled state `x` alone (what [`Scaled::linearise`] returns, without
    /// the derivatives).
    #[inline]
    pub(crate) fn residual(&self, z: &[f64], x: &Vec6) -> f64 {
        let w = Vec3::new(x[0], x[1], x[2]);
        let b = Vec3::new(x[3], x[4], x[5]);
        residual_norm2(&self.a, &self.g, z, &w, &b)
    }

    /// The scaled `τΩ̇` of least residual at the rate `w`: `(GᵀG)⁻¹ Gᵀ(z − wᵀA w)` over the
    /// scaled rows (the outputs are linear in `Ω̇`); `None` when `GᵀG` is not positive definite.
    pub(crate) fn best_rate_change(&self, z: &[f64], w: &Vec3) -> Option<Vec3> {
        let rhs = self
            .a
            .iter()
            .zip(&self.g)
            .zip(z)
            .fold(Vec3::zeros(), |acc, ((a, g), z)| {
                acc + g * (z - w.dot(&(a * w)))
            });
        self.gtg.cholesky().map(|c| c.solve(&rhs))
    }

    /// Residual `r = z − h(x)`, `JᵀJ` and `Jᵀr` at the scaled state `x`; returns `‖r‖²`.
    #[inline]
    pub(crate) fn linearise(&self, z: &[f64], x: &Vec6, jtj: &mut Mat6, jtr: &mut Vec6) -> f64 {
        // Written out on plain arrays: `A_ℓ w` in nalgebra's order (column by column), the
        // symmetric `Σ (2A_ℓw)(2A_ℓw)ᵀ` by its lower triangle, the same sums term by term as
        // the matrix expressions `ww += aw awᵀ`, `wb += aw gᵀ`.
        let w = [x[0], x[1], x[2]];
        let b = [x[3], x[4], x[5]];
        let mut ww = [[0.0; 3]; 3];
        let mut wb = [[0.0; 3]; 3];
        let mut rw = [0.0; 3];
        let mut rb = [0.0; 3];
        let mut rr = 0.0;
        for ((a, g), z) in self.a.iter().zip(&self.g).zip(z) {
            let mut aw = [0.0; 3];
            for (i, v) in aw.iter_mut().enumerate() {
                *v = (a[(i, 0)] * w[0] + a[(i, 1)] * w[1] + a[(i, 2)] * w[2]) * 2.0;
            }
            let gb = g[0] * b[0] + g[1] * b[1] + g[2] * b[2];
            let waw = w[0] * aw[0] + w[1] * aw[1] + w[2] * aw[2];
            let r = z - gb - 0.5 * waw;
            rr += r * r;
            for i in 0..3 {
                for j in 0..3 {
                    if j <= i {
                        ww[i][j] += aw[i] * aw[j];
                    }
                    wb[i][j] += aw[i] * g[j];
                }
                rw[i] += aw[i] * r;
                rb[i] += g[i] * r;
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                let v = if j <= i { ww[i][j] } else { ww[j][i] };
                jtj[(i, j)] = v;
                jtj[(i, j + 3)] = wb[i][j];
                jtj[(j + 3, i)] = wb[i][j];
                jtj[(i + 3, j + 3)] = self.gtg[(i, j)];
            }
            jtr[i] = rw[i];
            jtr[i + 3] = rb[i];
        }
        rr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projected_model_reproduces_the_outputs_and_sigma_l() {
        // 8 sensors take the padded columns of the reduction, 20 the plain ones on the stack,
        // 70 the plain ones in an allocated buffer.
        for n in [8, 20, 70] {
            projected_model_case(n);
        }
    }

    fn projected_model_case(n: usize) {
        let layout = simgen::random_layout(n, 0.3, 11);
        let truth = Motion::new(
            Vec3::new(1.0, -2.0, 9.8),
            Vec3::new(3.0, 0.5, -1.0),
            Vec3::new(2.0, -1.0, 0.7),
        );
        let model = Model::new(&layout, None).unwrap();
        let r = model.reduce(&layout.outputs(&truth));
        // Exact data: the residual vanishes to rounding of outputs of size ~10 m/s².
        let res = model.residual_norm2(&r.z, &truth.ang_rate, &truth.ang_accel);
        assert!(res.sqrt() < 1e-12, "{res}");
        let back = model.motion(&r.d, &truth.ang_rate, &truth.ang_accel);
        assert!((back.accel - truth.accel).norm() < 1e-12);
    }
}
