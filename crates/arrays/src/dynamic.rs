//! Positions of the units, their rotations and the reference's frame from moving data, with a
//! rate reference.
//!
//! # The fit
//! With the rate known, every sample is linear in its own `σ_L` and `Ω̇`: axis `j` (unit `u`,
//! at `r_j = r⁰_j + Δr_u`, direction `s_j = R_u s⁰_j`, calibrated output `p_j`) reads
//!
//! ```text
//! p_j = s_j·σ_L + (r_j × s_j)·Ω̇ + ΩᵀM_j(r_j, s_j)Ω [+ δ_u (s_j·σ̇_L + (r_j × s_j)·Ω̈) + δ_u·2ΩᵀM_jΩ̇],
//! Ω   = R Ω_ref + τ Ω̇,
//! ```
//!
//! the bracket when per-sample offsets `δ_u` of the units are given (module `timing`). To
//! first order in `τ` and `δ` the delay and the second-order timing term are linear in the
//! sample's own `Ω̇`: with `g = RΩ_ref`, `ΩᵀM_jΩ ≈ gᵀM_jg + 2τ(M_jg)·Ω̇`, so `Ω̇`'s column of
//! `H` becomes `c_j + 2(τ + δ_u)M_j g` and the data `p_j − gᵀM_jg`. The per-sample nuisances
//! (`σ_L`, `Ω̇`, and `σ̇_L`, `Ω̈` with offsets) are then projected out of the weighted data
//! exactly: the residual of sample `n` is `e_n = (I − H_n H_n⁺) W (p_n − gᵀM g)`. No
//! derivative of the data is formed, and no fixed point in `Ω̇` is needed. With offsets the
//! fit starts from the one without them.
//!
//! The global parameters — the units' position changes `Δr_u`, the rotation `R = exp([θ]×)`
//! of the reference into the array frame, a common delay `τ` and (with
//! [`DynamicOptions::fit_unit_rotations`]) the units' rotations `R_u = exp([θ_u]×)` of their
//! axes on top of the static gain rows (`s⁰_j` the static fit's directions) — are fitted by
//! Levenberg–Marquardt with the exact Jacobian of the projected residual (Golub–Pereyra:
//! `∂e = P(∂d − ∂H x) − H⁺ᵀ ∂Hᵀ e`, `x = H⁺d`). The loss is Huber's on `‖e_n‖` (threshold
//! [`DynamicOptions::huber`] times the median `‖e_n‖` of the start), by iteratively reweighted
//! least squares: first the reference's rotation and delay alone, then everything.
//!
//! # Unit rotations
//! A unit's direction enters every column of its rows of `H` (`σ_L`'s `s_j`, the lever
//! `r_j × s_j`, `M_j`, which is linear in `s_j`, and the timing columns) and the data
//! (`gᵀM_jg`). The `θ_u` are additive parameters, so the Jacobian carries SO(3)'s left
//! Jacobian: `∂(exp([θ]×)s⁰)/∂θ = −[s]× J_l(θ)`, `J_l = I + (1 − cos t)/t² [θ]× +
//! (t − sin t)/t³ [θ]×²` (`t = |θ|`), so `∂s_j = (J_l e_α) × s_j` per component `α`; at
//! 0.5° `J_l` differs from `I` by 0.4 %, which the central-difference test sees. A unit
//! needs two axes at least 0.1 rad apart (else a rotation about its one line is not
//! observable: [`unit_without_rotation`], refused).
//!
//! # Gauges
//! - **Translation.** A common `Δr_u = t` adds `s_j·(Ω̇ × t + Ω×(Ω×t))` to every axis, which
//!   `σ_L` absorbs exactly: `Σ_u Δr_u = 0`.
//! - **Rotation.** Turning every unit's axes and position and the reference by one rotation
//!   `Q` (`s_j → Qs_j`, `r_j → Qr_j`, `R → QR`) changes no output once the free `σ_L`, `Ω̇`
//!   (and `σ̇_L`, `Ω̈`) turn with them: `(Qs)·(Qσ_L) = s·σ_L`, `(Qr × Qs)·(QΩ̇) = (r × s)·Ω̇`,
//!   `M(Qr, Qs) = QMQᵀ` with `Ω = QRΩ_ref`, and the delay and timing terms alike. To first
//!   order (`Q = I + [q]×`) the direction `dθ_u = J_l(θ_u)⁻¹q`, `dΔr_u = q × r_u`, `φ = q`
//!   (`φ` the left increment of `R`) is a null direction of the Jacobian, for every `q`
//!   (three; test `the_gauges_are_null_directions_of_the_jacobian`). It is fixed by
//!   `Σ_u θ_u = 0` (the unit rotations on the zero-sum basis, as the positions), which the
//!   null direction leaves (its `θ`-part sums to `U q (1 + O(θ))`). This is the static fit's
//!   frame: module `statics` fixes its common rotation by Procrustes, `Σ_j s⁰_j g_jᵀ`
//!   symmetric, i.e. `Σ_j g_j × s⁰_j = 0` (`s⁰` nominal, `g` the gain rows). Turning unit
//!   `u`'s rows by `θ_u` changes that sum by `Σ_{j∈u} (θ_u × g_j) × s⁰_j = −K_u θ_u`,
//!   `K_u = Σ_{j∈u} ((g_j·s⁰_j)I − s⁰_j g_jᵀ)`, and for a triad whose gain rows are near
//!   the nominal orthonormal ones `K_u ≈ 3I − I = 2I`: the mean `θ_u` at zero keeps the
//!   static gauge to first order (up to the gain errors times `θ`), so `R` remains the
//!   reference's rotation into the static frame.
//! - **Nothing else, on the MIMU4444BT geometry** (triads in pairs at the same `x, y`,
//!   `z = ±1 mm`). The candidate is the twist `θ_u = b(r_u − r̄)`: its gravity part is absorbed
//!   by `Ω̇` (`θ_u × σ_L = −(bσ_L) × (r_u − r̄)`, a lever term), so only the centripetal and
//!   tangential terms see it; per sample it moves the residual by 0.13–0.49 of what one
//!   unit's rotation of the same angle does (test). Over the simulated draws of `cargo xtask
//!   mc-array` (seeds 1 and 1000, 800 draws) the gauge-reduced normal matrix (46
//!   parameters) has full rank and condition numbers 45 – 3.2·10⁴ in correlation form
//!   ([`DynamicFit::condition`]; 24 on the real recording); its weakest directions mix
//!   position changes and unit rotations (correlations up to 0.999) and are
//!   described by the reported covariance (Monte Carlo, module `sim`).
//!
//! # Uncertainties
//! `Cov = s² (Σ w_n J_nᵀ J_n)⁻¹` with `s² = Σ w_n ‖e_n‖² / (m − P)` (`m` projected equations,
//! `P` parameters): with the sensor noise as weights `s² ≈ 1` when the model holds; on a real
//! array the misfit of the model sets `s²`. Consecutive samples' misfits are correlated on a
//! real record, so there the 1-σ are lower bounds; on simulated data with white noise they are
//! checked by Monte Carlo.

use kinematics::{Mat3, Vec3, quadratic_form};
use nalgebra::{DMatrix, DVector};

use crate::ArrayError;
use crate::layout::ArrayLayout;
use crate::lsq::{LeastSquares, centred_basis};
use crate::timing::ArrayModel;

/// Options of [`fit_dynamic`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynamicOptions {
    /// Fit the rotation of the reference into the array frame.
    pub fit_rotation: bool,
    /// Fit a common delay of the accelerometers against the reference.
    pub fit_delay: bool,
    /// Fit a small rotation of every unit's axes on top of the static gain rows (their mean
    /// held at zero: the gauge; module doc). Needs every unit to have two non-parallel axes.
    pub fit_unit_rotations: bool,
    /// Huber threshold in multiples of the median `‖e_n‖` at the start.
    pub huber: f64,
    /// Levenberg–Marquardt iterations at most.
    pub iterations: usize,
}

impl Default for DynamicOptions {
    fn default() -> Self {
        Self {
            fit_rotation: true,
            fit_delay: true,
            fit_unit_rotations: true,
            huber: 2.0,
            iterations: 30,
        }
    }
}

/// The result of [`fit_dynamic`].
#[derive(Clone, Debug)]
pub struct DynamicFit {
    /// Position change per unit (order of [`ArrayLayout::units`]), m; their mean is zero.
    pub shift: Vec<Vec3>,
    /// 1-σ of each component of [`DynamicFit::shift`], m.
    pub shift_sigma: Vec<Vec3>,
    /// Rotation vector `θ_u` of each unit's axes, rad: its directions are `exp([θ_u]×) s_j`
    /// (the static gain rows' directions `s_j`); their mean is zero (the gauge). Zero when
    /// not fitted.
    pub unit_rotation: Vec<Vec3>,
    /// 1-σ of each component of [`DynamicFit::unit_rotation`], rad (zero when not fitted).
    pub unit_rotation_sigma: Vec<Vec3>,
    /// Rotation vector `θ` of the reference into the array frame, rad (`Ω = exp([θ]×) Ω_ref`).
    pub rotation: Vec3,
    /// 1-σ of `θ`'s components, rad (left increments).
    pub rotation_sigma: Vec3,
    /// Common delay `τ`, s: the accelerometers see `Ω_ref` advanced by `τ` (`+ τ Ω̇`).
    pub delay: f64,
    /// 1-σ of `τ`, s.
    pub delay_sigma: f64,
    /// Mean projected cost per sample at the start and at the end (weighted, squared).
    pub cost: (f64, f64),
    /// The variance factor `s²`.
    pub variance_factor: f64,
    /// Samples whose Huber weight is below 1 at the end.
    pub downweighted: usize,
    /// Samples used.
    pub samples: usize,
    /// Iterations used.
    pub iterations: usize,
    /// Condition number of the normal matrix of the fitted (gauge-reduced) parameters in
    /// correlation form (`D^{-1/2} A D^{-1/2}`, `D` its diagonal): how close the fit is to a
    /// direction the motion does not determine.
    pub condition: f64,
    /// Covariance of `[Δr_1 … Δr_U, φ, τ, θ_1 … θ_U]` (`6U + 4` square; `φ` the left
    /// increment of the reference's rotation; rank `3U + 1` without unit rotations,
    /// `6U − 2` with them: the gauges).
    pub covariance: DMatrix<f64>,
}

/// The state of the fit.
#[derive(Clone, Debug)]
struct State {
    shift: Vec<Vec3>,
    rot: Mat3,
    delay: f64,
    /// Unit rotation vectors `θ_u` (additive parameters, `R_u = exp([θ_u]×)`).
    turn: Vec<Vec3>,
}

/// The left Jacobian of SO(3): `exp([θ + ε]×) = exp([J_l(θ) ε]×) exp([θ]×) + O(ε²)`, so
/// `∂(exp([θ]×) v)/∂θ = −[exp([θ]×) v]× J_l(θ)`. `J_l = I + a[θ]× + b[θ]×²` with
/// `a = (1 − cos t)/t²`, `b = (t − sin t)/t³`, `t = |θ|` (their Taylor series below 10⁻⁴,
/// where the closed forms lose digits: the series' first omitted terms are `t⁴/720` and
/// `t⁴/5040`, below 10⁻¹⁸ there).
pub(crate) fn left_jacobian(theta: &Vec3) -> Mat3 {
    let t2 = theta.norm_squared();
    let t = t2.sqrt();
    let (a, b) = if t < 1e-4 {
        (0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        ((1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    };
    let k = kinematics::skew(theta);
    Mat3::identity() + k * a + k * k * b
}

pub(crate) fn exp_so3(theta: &Vec3) -> Mat3 {
    *nalgebra::Rotation3::from_scaled_axis(*theta).matrix()
}

/// One sample's projected residual, its nuisance solution and (optionally) the Jacobian with
/// respect to `[Δr (3U), φ (3), τ (1), θ_u (3U)]`.
struct SampleEval {
    e: DVector<f64>,
    #[allow(dead_code)]
    ang_accel: Vec3,
    rank: usize,
    jac: Option<DMatrix<f64>>,
}

struct Problem<'a> {
    model: &'a ArrayModel,
    base: Vec<Vec3>,
    p: &'a [Vec<f64>],
    reference: &'a [Vec3],
    offsets: Option<&'a [Vec<f64>]>,
}

/// The number of full parameters `[Δr (3U), φ, τ, θ_u (3U)]`.
fn full_len(units: usize) -> usize {
    6 * units + 4
}

impl<'a> Problem<'a> {
    /// The problem of layout `a` (its sensors' positions as the base the shifts move).
    fn new(
        model: &'a ArrayModel,
        a: &ArrayLayout,
        p: &'a [Vec<f64>],
        reference: &'a [Vec3],
        offsets: Option<&'a [Vec<f64>]>,
    ) -> Self {
        Problem {
            model,
            base: a.layout.sensors().iter().map(|s| s.position()).collect(),
            p,
            reference,
            offsets,
        }
    }

    fn without_offsets(&self) -> Self {
        Problem {
            model: self.model,
            base: self.base.clone(),
            p: self.p,
            reference: self.reference,
            offsets: None,
        }
    }

    /// The projected residual of sample `n` at `st` (and its Jacobian). The delay and the
    /// second-order timing term are linear in the sample's `Ω̇` (to first order in `τ`, `δ`):
    /// `(g + τΩ̇)ᵀM(g + τΩ̇) ≈ gᵀMg + 2τ(Mg)·Ω̇` with `g = RΩ_ref`, so they join `Ω̇`'s column
    /// of `H` as `c_j + 2(τ + δ_u)M_j g`, and the elimination stays exact and linear. The
    /// direction of axis `j` is `R_u s⁰_j` (`R_u = exp([θ_u]×)`), which every column of its row
    /// of `H` and its data carry.
    fn eval(&self, st: &State, n: usize, jacobian: bool) -> Option<SampleEval> {
        let m = self.model;
        let nj = m.len();
        let delta = self.offsets.map(|o| o[n].as_slice());
        let k = if delta.is_some() { 12 } else { 6 };
        let g = st.rot * self.reference[n];
        let turns: Vec<Mat3> = st.turn.iter().map(exp_so3).collect();
        let mut h = DMatrix::zeros(nj, k);
        let mut d = DVector::zeros(nj);
        let mut rows = Vec::with_capacity(nj);
        for j in 0..nj {
            let r = self.base[j] + st.shift[m.unit[j]];
            let s = turns[m.unit[j]] * m.dir[j];
            let q = quadratic_form(&r, &s);
            let w = m.weight[j];
            let du = delta.map_or(0.0, |d| d[m.unit[j]]);
            let c = r.cross(&s) + q * g * (2.0 * (st.delay + du));
            let cl = r.cross(&s);
            for a in 0..3 {
                h[(j, a)] = w * s[a];
                h[(j, 3 + a)] = w * c[a];
                if k == 12 {
                    h[(j, 6 + a)] = w * du * s[a];
                    h[(j, 9 + a)] = w * du * cl[a];
                }
            }
            d[j] = w * (self.p[n][j] - g.dot(&(q * g)));
            rows.push((r, s, q, du));
        }
        // x = H⁺d, e = d − HH⁺d and, for the Jacobian, H⁺ᵀ: by Householder QR where H has full
        // column rank (H = QR, H⁺ = R⁻¹Qᵀ, H⁺ᵀ = QR⁻ᵀ), else by the SVD with the singular
        // values below 1e-9 of the largest dropped (module `lsq`; nalgebra's SVD alone
        // recomposed some samples' H only to 3.7e-6 and put their x 3.2e-4 off).
        let range = LeastSquares::new(&h, 1e-9);
        if range.rank() < 6 {
            return None;
        }
        let uk = range.basis();
        let r = uk.ncols();
        let utd = uk.transpose() * &d;
        let x = range.coefficients(&utd);
        let e = &d - uk * &utd;
        let ang_accel = Vec3::new(x[3], x[4], x[5]);
        let jac = jacobian.then(|| {
            let units = m.units;
            let np = full_len(units);
            // Per parameter: ∂d − ∂H x (N) and ∂Hᵀ e (k).
            let mut jm = DMatrix::zeros(nj, np);
            let mut extra = DMatrix::zeros(k, np);
            let sk = -kinematics::skew(&g); // ∂g/∂φ (left increment)
            let jl: Vec<Mat3> = st.turn.iter().map(left_jacobian).collect();
            let u0 = 3 * units;
            let t0 = 3 * units + 4;
            for j in 0..nj {
                let (rj, s, q, du) = rows[j];
                let w = m.weight[j];
                let tt = 2.0 * (st.delay + du);
                let qg = q * g;
                let ej = e[j];
                // A change of row j: ∂d_j = dd, ∂H_j = dh (k entries).
                let mut put = |col: usize, dd: f64, dh: &[f64]| {
                    let mut acc = dd;
                    for (b, v) in dh.iter().enumerate() {
                        acc -= v * x[b];
                        extra[(b, col)] += v * ej;
                    }
                    jm[(j, col)] += acc;
                };
                let omega_only = |dc: Vec3| -> [f64; 6] { [0.0, 0.0, 0.0, dc.x, dc.y, dc.z] };
                // Rotation: ∂d = −2W (Mg)·∂g, ∂c = 2(τ+δ) W M ∂g.
                for a in 0..3 {
                    let dg = sk.column(a).into_owned();
                    put(
                        u0 + a,
                        -2.0 * w * qg.dot(&dg),
                        &omega_only(q * dg * (tt * w)),
                    );
                }
                // Delay: ∂c = 2 W M g.
                put(u0 + 3, 0.0, &omega_only(qg * (2.0 * w)));
                // Positions: ∂d = −W gᵀ M_α g, ∂c = W (e_α × s + 2(τ+δ) M_α g), and the
                // timing lever column δ_u (r × s) moves too.
                let ub = 3 * m.unit[j];
                for a in 0..3 {
                    let ea = Vec3::ith(a, 1.0);
                    let qa = quadratic_form(&ea, &s);
                    let qag = qa * g;
                    let dc = (ea.cross(&s) + qag * tt) * w;
                    let dl = ea.cross(&s) * (w * du);
                    let dh = [
                        0.0, 0.0, 0.0, dc.x, dc.y, dc.z, 0.0, 0.0, 0.0, dl.x, dl.y, dl.z,
                    ];
                    put(ub + a, -w * g.dot(&qag), &dh[..k]);
                }
                // Unit rotations: ∂s = (J_l e_α) × s; M is linear in s, so
                // ∂d = −W gᵀ M(r, ∂s) g, ∂c = W (r × ∂s + 2(τ+δ) M(r, ∂s) g), and the
                // σ_L column W s and the timing columns W δ_u s, W δ_u (r × s) move with s.
                let jt = jl[m.unit[j]];
                for a in 0..3 {
                    let ds = jt.column(a).into_owned().cross(&s);
                    let qs = quadratic_form(&rj, &ds);
                    let qsg = qs * g;
                    let dsw = ds * w;
                    let dc = (rj.cross(&ds) + qsg * tt) * w;
                    let dl = rj.cross(&ds) * (w * du);
                    let dt = ds * (w * du);
                    let dh = [
                        dsw.x, dsw.y, dsw.z, dc.x, dc.y, dc.z, dt.x, dt.y, dt.z, dl.x, dl.y, dl.z,
                    ];
                    put(t0 + ub + a, -w * g.dot(&qsg), &dh[..k]);
                }
            }
            let pj = &jm - uk * (uk.transpose() * &jm);
            pj - uk * range.pinv_t(&extra)
        });
        Some(SampleEval {
            e,
            ang_accel,
            rank: r,
            jac,
        })
    }
}

fn huber(x: f64, k: f64) -> (f64, f64) {
    if x <= k {
        (0.5 * x * x, 1.0)
    } else {
        (k * x - 0.5 * k * k, k / x)
    }
}

fn rank_error() -> ArrayError {
    ArrayError::Degenerate("a sample's H is rank-deficient in the dynamic fit".into())
}

/// Huber's threshold: `factor` times the median `‖e_n‖`.
fn huber_threshold(evs: &[SampleEval], factor: f64) -> f64 {
    let mut norms: Vec<f64> = evs.iter().map(|e| e.e.norm()).collect();
    norms.sort_by(f64::total_cmp);
    factor * norms[norms.len() / 2]
}

fn apply_step(map: &DMatrix<f64>, units: usize, st: &State, step: &DVector<f64>) -> State {
    let d = map * step;
    let mut s = st.clone();
    let t0 = 3 * units + 4;
    for u in 0..units {
        s.shift[u] += Vec3::new(d[3 * u], d[3 * u + 1], d[3 * u + 2]);
        s.turn[u] += Vec3::new(d[t0 + 3 * u], d[t0 + 3 * u + 1], d[t0 + 3 * u + 2]);
    }
    let phi = Vec3::new(d[3 * units], d[3 * units + 1], d[3 * units + 2]);
    s.rot = exp_so3(&phi) * st.rot;
    s.delay += d[3 * units + 3];
    s
}

/// Levenberg–Marquardt with Huber weights from `st`: the state, `Ω̇` per sample, the
/// iterations and the mean squared residual per sample at the start.
fn solve(
    prob: &Problem,
    map: &DMatrix<f64>,
    mut st: State,
    opts: &DynamicOptions,
) -> Result<(State, usize, f64), ArrayError> {
    let ns = prob.p.len();
    let units = prob.model.units;
    let np = map.ncols();
    let evaluate_all = |st: &State, jac: bool| -> Option<Vec<SampleEval>> {
        (0..ns).map(|n| prob.eval(st, n, jac)).collect()
    };
    let first = evaluate_all(&st, false).ok_or_else(rank_error)?;
    let start_cost = first.iter().map(|e| e.e.norm_squared()).sum::<f64>() / ns as f64;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for it in 0..opts.iterations {
        iterations = it + 1;
        let evs = evaluate_all(&st, true).ok_or_else(rank_error)?;
        // The threshold follows the residuals (a far start would make every sample an inlier).
        let k_huber = huber_threshold(&evs, opts.huber);
        let robust =
            |evs: &[SampleEval]| -> f64 { evs.iter().map(|e| huber(e.e.norm(), k_huber).0).sum() };
        let cost0 = robust(&evs);
        let mut a = DMatrix::zeros(np, np);
        let mut g = DVector::zeros(np);
        for ev in &evs {
            let (_, w) = huber(ev.e.norm(), k_huber);
            let j = ev.jac.as_ref().expect("requested") * map;
            a += (j.transpose() * &j) * w;
            g += (j.transpose() * &ev.e) * w;
        }
        let mut accepted = None;
        for _ in 0..12 {
            let mut m = a.clone();
            for i in 0..np {
                m[(i, i)] += lambda * a[(i, i)].max(1e-300);
            }
            let Some(step) = m.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let cand = apply_step(map, units, &st, &step);
            let Some(ce) = evaluate_all(&cand, false) else {
                lambda *= 10.0;
                continue;
            };
            let c1 = robust(&ce);
            if c1 < cost0 {
                lambda = (lambda * 0.3).max(1e-9);
                accepted = Some((cand, c1, step));
                break;
            }
            lambda *= 10.0;
        }
        let Some((cand, c1, step)) = accepted else {
            break;
        };
        st = cand;
        // Converged when the cost no longer falls (relative 1e-10) or the step is tiny
        // against the curvature.
        let small = (0..np).all(|i| step[i].abs() * a[(i, i)].sqrt() < 1e-6 * cost0.sqrt());
        if cost0 - c1 < 1e-10 * cost0 || small {
            break;
        }
    }
    Ok((st, iterations, start_cost))
}

/// The first unit (name) whose axes do not determine a rotation: all of them within 0.1 rad
/// (5.7°) of one line, so that a rotation about it barely moves them. `None` when every unit
/// has two axes at least that far apart.
pub fn unit_without_rotation(a: &ArrayLayout) -> Option<String> {
    let sensors = a.layout.sensors();
    a.units().into_iter().find_map(|(name, members)| {
        let spread = members
            .iter()
            .flat_map(|&i| members.iter().map(move |&j| (i, j)))
            .map(|(i, j)| sensors[i].direction().cross(&sensors[j].direction()).norm())
            .fold(0.0f64, f64::max);
        (spread < 0.1).then_some(name)
    })
}

/// Fits the units' positions, the reference's rotation, a common delay and (with
/// [`DynamicOptions::fit_unit_rotations`]) the units' rotations (module doc) on calibrated
/// outputs `p` (the static fit applied: module `timing`'s `ArrayModel::calibrate`) of the
/// layout `a` with the reference rate `reference` per sample (array frame up to the fitted
/// rotation) and optional per-sample offsets of the units (s).
pub fn fit_dynamic(
    a: &ArrayLayout,
    p: &[Vec<f64>],
    reference: &[Vec3],
    offsets: Option<&[Vec<f64>]>,
    opts: &DynamicOptions,
) -> Result<DynamicFit, ArrayError> {
    let model = ArrayModel::new(a, None)?;
    let units = model.units;
    if units < 2 {
        return Err(ArrayError::Degenerate(
            "one unit: its position is absorbed by σ_L (a common translation)".into(),
        ));
    }
    if p.len() != reference.len() || offsets.is_some_and(|o| o.len() != p.len()) {
        return Err(ArrayError::Input(
            "the dynamic fit needs one reference rate (and offset row) per sample".into(),
        ));
    }
    if offsets.is_some_and(|o| o.iter().any(|r| r.len() != units)) {
        return Err(ArrayError::Input(format!(
            "the offsets need one value per unit ({units})"
        )));
    }
    if opts.fit_unit_rotations
        && let Some(name) = unit_without_rotation(a)
    {
        return Err(ArrayError::Input(format!(
            "unit '{name}' has no two axes 0.1 rad apart: its rotation is not observable \
             (fit without unit rotations)"
        )));
    }
    let np_pos = 3 * (units - 1);
    let nr = if opts.fit_rotation { 3 } else { 0 };
    let nd = usize::from(opts.fit_delay);
    let nt = if opts.fit_unit_rotations { np_pos } else { 0 };
    let np = np_pos + nr + nd + nt;
    // Equations left per sample after the per-sample nuisances (6, or 12 with offsets).
    let per_sample = model
        .len()
        .saturating_sub(if offsets.is_some() { 12 } else { 6 });
    if p.len() * per_sample < 4 * np {
        return Err(ArrayError::Input(format!(
            "{} moving samples: too few for the dynamic fit of {np} parameters",
            p.len()
        )));
    }
    let prob = Problem::new(&model, a, p, reference, offsets);
    // Map from the reduced parameters to [Δr (3U), φ, τ, θ_u (3U)]: positions and unit
    // rotations each on the zero-sum basis (the gauges).
    let zb = centred_basis(units);
    let full = full_len(units);
    let t0 = 3 * units + 4;
    let mut map = DMatrix::zeros(full, np);
    for u in 0..units {
        for k in 0..units - 1 {
            for a in 0..3 {
                map[(3 * u + a, 3 * k + a)] = zb[(u, k)];
                if nt > 0 {
                    map[(t0 + 3 * u + a, np_pos + nr + nd + 3 * k + a)] = zb[(u, k)];
                }
            }
        }
    }
    for i in 0..nr {
        map[(3 * units + i, np_pos + i)] = 1.0;
    }
    if nd == 1 {
        map[(3 * units + 3, np_pos + nr)] = 1.0;
    }
    let start = State {
        shift: vec![Vec3::zeros(); units],
        rot: Mat3::identity(),
        delay: 0.0,
        turn: vec![Vec3::zeros(); units],
    };
    let ns = p.len();
    // With offsets, the fit starts from the one without (the timing nuisances make the cost
    // of a far start multimodal: measured on simulated arrays with 1-mm position errors).
    // The reference's rotation and delay first, positions held (from a far start the joint
    // cost can have a local minimum: seen on simulated draws whose rate keeps one direction).
    let plain = prob.without_offsets();
    let (start, it_a, start_cost) = if nr + nd > 0 {
        let sub = map.columns(np_pos, nr + nd).into_owned();
        solve(&plain, &sub, start, opts)?
    } else {
        (start, 0, f64::NAN)
    };
    let (st0, it0, cost_b) = solve(&plain, &map, start, opts)?;
    let start_cost = if start_cost.is_nan() {
        cost_b
    } else {
        start_cost
    };
    let it0 = it0 + it_a;
    let (st, iterations) = if offsets.is_some() {
        let (st, it, _) = solve(&prob, &map, st0, opts)?;
        (st, it0 + it)
    } else {
        (st0, it0)
    };
    let evaluate_all = |st: &State, jac: bool| -> Option<Vec<SampleEval>> {
        (0..ns).map(|n| prob.eval(st, n, jac)).collect()
    };
    let k_huber = huber_threshold(
        &evaluate_all(&st, false).ok_or_else(rank_error)?,
        opts.huber,
    );
    let evs = evaluate_all(&st, true).ok_or_else(|| {
        ArrayError::Degenerate("a sample's H became rank-deficient in the fit".into())
    })?;
    let (mut sum, mut m_eq, mut down) = (0.0, 0usize, 0usize);
    let mut a = DMatrix::zeros(np, np);
    for ev in &evs {
        let (_, w) = huber(ev.e.norm(), k_huber);
        if w < 1.0 {
            down += 1;
        }
        sum += w * ev.e.norm_squared();
        m_eq += model.len() - ev.rank;
        let j = ev.jac.as_ref().expect("requested") * &map;
        a += (j.transpose() * &j) * w;
    }
    let s2 = sum / (m_eq.saturating_sub(np)).max(1) as f64;
    let condition = correlation_condition(&a);
    let cov_r = a.clone().try_inverse().ok_or_else(|| {
        ArrayError::Degenerate(
            "the motion does not determine the positions (singular normal matrix)".into(),
        )
    })? * s2;
    let cov = &map * cov_r * map.transpose();
    let sd = |i: usize| cov[(i, i)].max(0.0).sqrt();
    let end_cost = evs.iter().map(|e| e.e.norm_squared()).sum::<f64>() / ns as f64;
    Ok(DynamicFit {
        shift: st.shift.clone(),
        shift_sigma: (0..units)
            .map(|u| Vec3::new(sd(3 * u), sd(3 * u + 1), sd(3 * u + 2)))
            .collect(),
        unit_rotation: st.turn.clone(),
        unit_rotation_sigma: (0..units)
            .map(|u| Vec3::new(sd(t0 + 3 * u), sd(t0 + 3 * u + 1), sd(t0 + 3 * u + 2)))
            .collect(),
        rotation: nalgebra::Rotation3::from_matrix(&st.rot).scaled_axis(),
        rotation_sigma: Vec3::new(sd(3 * units), sd(3 * units + 1), sd(3 * units + 2)),
        delay: st.delay,
        delay_sigma: sd(3 * units + 3),
        cost: (start_cost, end_cost),
        variance_factor: s2,
        downweighted: down,
        samples: ns,
        iterations,
        condition,
        covariance: cov,
    })
}

/// `λ_max/λ_min` of `D^{-1/2} A D^{-1/2}` (`D` the diagonal of the symmetric `A`; infinite
/// when `A` has a zero diagonal or is singular).
fn correlation_condition(a: &DMatrix<f64>) -> f64 {
    let n = a.nrows();
    if (0..n).any(|i| a[(i, i)].is_nan() || a[(i, i)] <= 0.0) {
        return f64::INFINITY;
    }
    let d: Vec<f64> = (0..n).map(|i| 1.0 / a[(i, i)].sqrt()).collect();
    let c = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[i] * d[j]);
    let ev = c.symmetric_eigenvalues();
    let (lo, hi) = (ev.min(), ev.max());
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// The layout with the fitted position changes and unit rotations applied to every sensor
/// of each unit (directions `exp([θ_u]×) s_j`).
pub fn apply_dynamic(a: &ArrayLayout, fit: &DynamicFit) -> Result<ArrayLayout, ArrayError> {
    move_units(a, &fit.shift, Some(&fit.unit_rotation))
}

/// The layout with `shift[u]` added to the position of every sensor of unit `u` (units in the
/// order of [`ArrayLayout::units`]); directions, biases and scales kept.
pub fn shift_units(a: &ArrayLayout, shift: &[Vec3]) -> Result<ArrayLayout, ArrayError> {
    move_units(a, shift, None)
}

/// The layout with `shift[u]` added to the position of every sensor of unit `u` and, when
/// given, its direction rotated by `exp([rotation[u]]×)`; biases and scales kept.
pub fn move_units(
    a: &ArrayLayout,
    shift: &[Vec3],
    rotation: Option<&[Vec3]>,
) -> Result<ArrayLayout, ArrayError> {
    let unit = a.unit_index();
    let units = a.units().len();
    if shift.len() != units || rotation.is_some_and(|r| r.len() != units) {
        return Err(ArrayError::Input(format!(
            "{} position changes{} for a layout of {units} units",
            shift.len(),
            rotation.map_or(String::new(), |r| format!(" and {} rotations", r.len()))
        )));
    }
    let turns: Vec<Mat3> = (0..units)
        .map(|u| rotation.map_or(Mat3::identity(), |r| exp_so3(&r[u])))
        .collect();
    let sensors: Vec<kinematics::Sensor> = a
        .layout
        .sensors()
        .iter()
        .enumerate()
        .map(|(j, s)| {
            kinematics::Sensor::with_errors(
                s.name(),
                s.position() + shift[unit[j]],
                turns[unit[j]] * s.direction(),
                s.bias(),
                s.scale(),
            )
            .map_err(|e| ArrayError::Degenerate(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let mut out = a.clone();
    out.layout =
        kinematics::Layout::new(sensors).map_err(|e| ArrayError::Degenerate(e.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim;

    #[test]
    fn the_jacobian_is_the_derivative_of_the_projected_residual() {
        // Independent route: central differences of the residual in every parameter, at a
        // state away from zero (unit rotations of 0.6–1.2°, where the left Jacobian differs
        // from the identity by 0.5–1 %), with and without timing offsets.
        for clocks in [false, true] {
            let (_, a, p, reference, offsets) = sim::dynamic_problem(3, 20, clocks);
            let model = ArrayModel::new(&a, None).unwrap();
            let prob = Problem::new(&model, &a, &p, &reference, offsets.as_deref());
            let units = model.units;
            let st = State {
                shift: (0..units)
                    .map(|u| Vec3::new(1e-4 * u as f64, -2e-4, 3e-4 * (u % 3) as f64))
                    .collect(),
                rot: exp_so3(&Vec3::new(0.01, -0.005, 0.02)),
                delay: -1e-3,
                turn: (0..units)
                    .map(|u| Vec3::new(0.01, -0.004 * u as f64, 0.015 - 0.002 * u as f64))
                    .collect(),
            };
            let t0 = 3 * units + 4;
            for n in [0, 7, 19] {
                let ev = prob.eval(&st, n, true).unwrap();
                let jac = ev.jac.unwrap();
                for c in 0..full_len(units) {
                    // Steps: 1 µm for positions, 1 µrad for rotations, 10 ns (the residual is
                    // smooth at these scales; central differences err by O(h²)).
                    let h = if c == 3 * units + 3 { 1e-8 } else { 1e-6 };
                    let shifted = |sign: f64| {
                        let mut s = st.clone();
                        if c < 3 * units {
                            s.shift[c / 3][c % 3] += sign * h;
                        } else if c < 3 * units + 3 {
                            let phi = Vec3::ith(c - 3 * units, sign * h);
                            s.rot = exp_so3(&phi) * st.rot;
                        } else if c == 3 * units + 3 {
                            s.delay += sign * h;
                        } else {
                            s.turn[(c - t0) / 3][(c - t0) % 3] += sign * h;
                        }
                        prob.eval(&s, n, false).unwrap().e
                    };
                    let fd = (shifted(1.0) - shifted(-1.0)) / (2.0 * h);
                    let col = jac.column(c);
                    let scale = fd.norm().max(col.norm()).max(1e-3);
                    assert!(
                        (&fd - col).norm() < 1e-5 * scale,
                        "clocks {clocks}, sample {n}, column {c}: {} vs {}",
                        fd.norm(),
                        col.norm()
                    );
                }
            }
        }
    }

    #[test]
    fn the_gauges_are_null_directions_of_the_jacobian() {
        // The module doc's gauges, checked on the exact Jacobian (itself checked against
        // central differences above) at a state away from zero: a common translation of the
        // units, and a common rotation q of the units' axes, their positions and the
        // reference (dθ_u = J_l(θ_u)⁻¹ q, dr_u = q × r_u, φ = q) leave every projected
        // residual unchanged, to rounding (relative 10⁻¹¹ of the columns' scale); a single
        // unit's rotation, and the twist θ_u ∝ r_u − r̄ (σ_L's part of it is absorbed by Ω̇)
        // do not.
        for clocks in [false, true] {
            let (_, a, p, reference, offsets) = sim::dynamic_problem(5, 20, clocks);
            let model = ArrayModel::new(&a, None).unwrap();
            let prob = Problem::new(&model, &a, &p, &reference, offsets.as_deref());
            let units = model.units;
            let st = State {
                shift: (0..units)
                    .map(|u| Vec3::new(2e-4, -1e-4 * u as f64, 3e-4 * (u % 2) as f64))
                    .collect(),
                rot: exp_so3(&Vec3::new(-0.01, 0.02, 0.005)),
                delay: -1.2e-3,
                turn: (0..units)
                    .map(|u| Vec3::new(-0.012 + 0.003 * u as f64, 0.008, -0.01))
                    .collect(),
            };
            let nf = full_len(units);
            let t0 = 3 * units + 4;
            let unit_pos: Vec<Vec3> = a
                .units()
                .iter()
                .enumerate()
                .map(|(u, (_, m))| prob.base[m[0]] + st.shift[u])
                .collect();
            let mut nulls = Vec::new();
            for c in 0..3 {
                let mut v = DVector::zeros(nf);
                for u in 0..units {
                    v[3 * u + c] = 1.0;
                }
                nulls.push(v);
                let q = Vec3::ith(c, 1.0);
                let mut v = DVector::zeros(nf);
                for u in 0..units {
                    let dr = q.cross(&unit_pos[u]);
                    let dt = left_jacobian(&st.turn[u]).try_inverse().unwrap() * q;
                    for k in 0..3 {
                        v[3 * u + k] = dr[k];
                        v[t0 + 3 * u + k] = dt[k];
                    }
                }
                for k in 0..3 {
                    v[3 * units + k] = q[k];
                }
                nulls.push(v);
            }
            let mean = unit_pos.iter().sum::<Vec3>() / units as f64;
            let mut twist = DVector::zeros(nf);
            let mut single = DVector::zeros(nf);
            for u in 0..units {
                // Per unit about 1 rad, as the single unit's rotation.
                let d = (unit_pos[u] - mean) / (unit_pos[u] - mean).norm();
                for k in 0..3 {
                    twist[t0 + 3 * u + k] = d[k];
                }
                single[t0 + 3 * u] = f64::from(u8::from(u == 0)) - 1.0 / units as f64;
            }
            for n in [0, 9, 19] {
                let jac = prob.eval(&st, n, true).unwrap().jac.unwrap();
                let scale = |v: &DVector<f64>| -> f64 {
                    (0..nf).map(|i| (jac.column(i) * v[i]).norm()).sum()
                };
                for (i, v) in nulls.iter().enumerate() {
                    let r = (&jac * v).norm() / scale(v);
                    assert!(r < 1e-11, "clocks {clocks}, sample {n}, gauge {i}: {r:e}");
                }
                let rs = (&jac * &single).norm() / scale(&single);
                assert!(rs > 0.1, "clocks {clocks}, sample {n}, one unit: {rs:e}");
                // Per unit of angle the twist moves the residual by 0.13–0.49 of what one
                // unit's rotation does on these samples (measured): weaker, far from null.
                let rt = (&jac * &twist).norm()
                    / twist.norm()
                    / ((&jac * &single).norm() / single.norm());
                assert!(rt > 0.05, "clocks {clocks}, sample {n}, twist: {rt:e}");
            }
        }
    }

    #[test]
    fn units_without_two_axes_are_refused_for_rotations() {
        let (_, a, p, reference, _) = sim::dynamic_problem(2, 200, false);
        assert_eq!(unit_without_rotation(&a), None);
        // Every axis its own unit: no rotation is observable about an axis.
        let plain = ArrayLayout::plain(a.layout.clone(), a.noise.clone());
        assert_eq!(unit_without_rotation(&plain), Some(plain.unit[0].clone()));
        let err = fit_dynamic(&plain, &p, &reference, None, &DynamicOptions::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("rotation is not observable"), "{err}");
    }

    #[test]
    fn the_left_jacobian_is_the_derivative_of_the_exponential() {
        // ∂(exp([θ]×) v)/∂θ = −[exp([θ]×) v]× J_l(θ), against central differences, at angles
        // on both sides of the series' switch (10⁻⁴) and up to 1 rad.
        let v = Vec3::new(0.3, -0.8, 0.5);
        for t in [0.0, 3e-5, 2e-4, 0.01, 0.3, 1.0] {
            let theta = Vec3::new(0.6, -0.48, 0.64) * t;
            let an = -kinematics::skew(&(exp_so3(&theta) * v)) * left_jacobian(&theta);
            let h = 1e-6;
            for a in 0..3 {
                let dh = Vec3::ith(a, h);
                let fd = (exp_so3(&(theta + dh)) * v - exp_so3(&(theta - dh)) * v) / (2.0 * h);
                // Central differences err by h²|v| ≈ 10⁻¹², rounding by 10⁻¹⁶/h = 10⁻¹⁰.
                assert!(
                    (fd - an.column(a)).norm() < 1e-8,
                    "t {t}, column {a}: {fd} vs {}",
                    an.column(a)
                );
            }
        }
    }

    /// The simulated MIMU4444BT-like array (8 triads, true gains given, their axes turned by
    /// 0.5° RMS per triad on top of them, 1-mm position errors, reference rotated by 0.5° and
    /// delayed by −0.5 ms, units on their own 1-kHz clocks read every 16 ms, noise
    /// 0.03 m/s²) is recovered within the reported covariance. Eight draws of 400 samples:
    /// the errors' χ² with the full covariance has 8 × 46 degrees of freedom (21 positions,
    /// 3 + 1 for the reference, 21 unit rotations), and per group with its block of the
    /// covariance 8 × 21 for the positions and for the unit rotations; whatever the
    /// correlations, the pooled χ²/ν must lie in `[0.9 q_ν(−3.29), 1.1 q_ν(+3.29)]` (the
    /// bound of `cargo xtask mc-array`: the 1-σ right to 10 % in variance, up to a two-sided
    /// 10⁻³ sampling allowance; [0.70, 1.39] for 368, [0.61, 1.54] for 168). A failed
    /// convergence shows as a draw's χ² beyond 100 (46 degrees of freedom: probability
    /// 8·10⁻⁶; a local minimum gave thousands). Draws whose fit flags the rotation as poorly
    /// determined ([`sim::WELL_DETERMINED`]) are left out and counted: at most one of eight;
    /// a draw the fit refuses fails the test. The draws are the fixed seeds 1 ..= 8 (the
    /// first ones, none left out); the 200-draw run with the statistics per group is `cargo
    /// xtask mc-array`.
    #[test]
    fn positions_rotation_and_delay_are_recovered_within_their_sigmas() {
        let mc = sim::dynamic_monte_carlo(1, 8, 400, true);
        eprintln!("{mc:?}");
        assert!(mc.failed.is_empty(), "draws refused: {:?}", mc.failed);
        assert!(mc.flagged.len() <= 1, "draws flagged: {:?}", mc.flagged);
        let mut pooled = vec![("all", mc.chi2)];
        for k in [0, 3] {
            pooled.push((
                sim::DYNAMIC_GROUPS[k],
                (mc.groups[k].chi2, mc.groups[k].dof),
            ));
        }
        for (name, (chi2, nu)) in pooled {
            let (lo, hi) = sim::chi2_ratio_bounds(nu);
            let r = chi2 / nu as f64;
            assert!(
                (lo..hi).contains(&r),
                "{name}: χ²/ν {r} outside [{lo}, {hi}] (ν {nu})"
            );
        }
        assert!(
            mc.worst.0 < 100.0,
            "largest χ² of a draw {} (seed {})",
            mc.worst.0,
            mc.worst.1
        );
    }
}
