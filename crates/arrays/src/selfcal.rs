//! Positions of the units from moving data without a rate reference: self-calibration from the
//! accelerometers alone, by the prediction-error method on the state-space model of
//! `recon::kalman`.
//!
//! # Why the dynamics are needed
//! Per sample, with `σ_L`, `Ω̇` and `Ω` free, the geometry's scale is not observable: axis `j`
//! reads `p_j = s_j·σ_L + (r_j × s_j)·Ω̇ + Ωᵀ M_j(r_j) Ω`, linear in `r_j`, so `r → c r`,
//! `Ω̇ → Ω̇/c`, `Ω → Ω/√c` leaves every output unchanged. Only `Ω̇ = dΩ/dt` ties the two
//! scalings together (`dΩ/dt` scales as `1/√c`, `Ω̇` as `1/c`), so the positions must be
//! estimated through a model of the motion over time (Carlsson et al. 2021 estimate the
//! trajectory and the sensor parameters jointly, by block-coordinate descent between the two;
//! here the trajectory is integrated out by the Kalman filter instead, which keeps the
//! likelihood's volume term and so does not favour a larger array).
//!
//! # The model
//! With the directions `s_j`, gains and biases known (the static fit), the calibrated outputs
//! `p_n` (weights `w_j = k_j/σ_j`) are projected onto an orthonormal basis `Z` (`N × m`,
//! `m = N − 3`) of the left null space of `diag(w) S`, as in `recon::kalman::model`:
//!
//! ```text
//! z_n = Zᵀ diag(w) p_n = G(r) Ω̇_n + h(Ω_n; r) + v_n,     v_n ~ N(0, λ I_m),
//! G_ℓ(r) = Σ_j Z_jℓ w_j (r_j × s_j),   h_ℓ = Ωᵀ A_ℓ(r) Ω,   A_ℓ(r) = Σ_j Z_jℓ w_j M_j(r_j).
//! ```
//!
//! `σ_L` drops out exactly, and `z_n` does not depend on the positions (only `G`, `A` do, and
//! linearly). A common translation of all units changes neither `G` nor `A` (`Zᵀ diag(w) S =
//! 0`): **the gauge** is the centroid of the units, held at the nominal one (the fitted
//! changes `Δr_u` have zero mean, a zero-sum basis of `3(U − 1)` coordinates). The state
//! `x` is `Ω` and its first derivatives, `x_{n+1} = F x_n + w_n` (next section); with white
//! jerk (the process of `recon::kalman`) `x = (Ω, Ω̇)`, `F = [[I, Δt I], [0, I]]`,
//! `Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]] ⊗ I₃`.
//!
//! # The process model
//! [`Process::WhiteSnap`] (the default) has the state `(Ω, Ω̇, Ω̈)` driven by white `Ω⃛` of
//! density `q` (rad²/s⁷): `F` and `Q` are the exact discretisation of three integrations
//! (`transition`: `Q = q [[Δt⁵/20, Δt⁴/8, Δt³/6], [Δt⁴/8, Δt³/3, Δt²/2], [Δt³/6, Δt²/2, Δt]] ⊗ I₃`);
//! the outputs see `Ω` and `Ω̇` only. [`Process::WhiteJerk`] is the two-integration model above.
//! Why the order matters here and not in `recon::kalman`: the scale is read off the one-step
//! relation between `Ω` and `Ω̇` (the per-sample model leaves `r → cr`, `Ω → Ω/√c`,
//! `Ω̇ → Ω̇/c` free), so that relation's error on the motion at hand is a bias of the scale.
//! Given `Ω̇` at both ends of a step, white jerk's conditional mean of `Ω_{n+1} − Ω_n` is the
//! trapezoid `Δt (Ω̇_n + Ω̇_{n+1})/2`. On a smooth motion the exact increment is the trapezoid
//! minus `Δt³ Ω⃛/12`; on a sine of angular frequency `ω` (`Ω⃛ = −ω²Ω̇`) it is the trapezoid times
//! `κ = 1 + ω²Δt²/12`, and a geometry of scale `ĉ` (rates `Ω/√ĉ`, `Ω̇/ĉ`) makes the increments
//! agree with the trapezoid where `κ/√ĉ = 1/ĉ`: `ĉ = κ⁻² ≈ 1 − ω²Δt²/6`, low. On the simulated
//! tumbling motion (three sines a component, 0.4–2 Hz: mean `ω²` 65 rad²/s²) that predicts
//! −2.7·10⁻⁴ at 200 Hz; measured, the mean scale error is −4.5·10⁻⁴ on the exact sines and
//! −2.2·10⁻⁴ on the same sines with the rate integrated by the trapezoidal rule on the samples
//! (`sim::SelfCalMotion::TumblingTrapezoid`; 20 draws, the difference +2.4·10⁻⁴, the same on
//! every draw to ±0.7·10⁻⁴ of a 1-σ of 8.4·10⁻⁴). White snap's conditional mean given `Ω̇` and
//! `Ω̈` at both ends is the integral of the cubic Hermite interpolant,
//! `Δt (Ω̇_n + Ω̇_{n+1})/2 + Δt² (Ω̈_n − Ω̈_{n+1})/12`, whose error is `Δt⁵ Ω⁽⁵⁾/720`: on the sine
//! `ω⁴Δt⁴/720` relative (10⁻⁸ here). It also describes a smooth motion better between samples,
//! so the dynamics carry more of `Ω` from sample to sample: on the same draws the reported
//! 1-σ are about 40 % smaller (positions 3.9 against 6.6 µm RMS, the scale 4.9·10⁻⁴ against
//! 8.4·10⁻⁴), and they describe the scatter (section "Uncertainties"). White jerk stays
//! available: on the MIMU4444BT recording (62.5 Hz, hand motion above the Nyquist frequency)
//! its likelihood is the higher of the two, but its free scale is 24 % off where white
//! snap's is 1.1 % from the gyro-referenced fit's (0.7 % on the excerpt; docs/real-data.md).
//!
//! # Unit rotations
//! With [`SelfCalOptions::fit_unit_rotations`] axis `j` of unit `u` reads along
//! `s_j = exp([θ_u]×) s⁰_j` (`s⁰_j` the static fit's direction), as in module `dynamic`.
//! Then everything made of the directions moves with `θ`: `G` and `A` (`M_j` is bilinear in
//! `r_j` and `s_j`), and the projection itself, which must annihilate `diag(w) S(θ)` for
//! `σ_L` to drop out.
//!
//! **Gauges.** A rotation `Q` of every unit's axes and position (`s_j → Qs_j`, `r_j → Qr_j`)
//! with the body frame (`σ_L → Qσ_L`, `Ω → QΩ`, `Ω̇ → QΩ̇`) leaves every output unchanged:
//! `(Qs)·(Qσ_L) = s·σ_L`, `(Qr × Qs)·(QΩ̇) = (r × s)·Ω̇`, `M(Qr, Qs) = Q M(r, s) Qᵀ`. It
//! leaves the likelihood unchanged too: `S → SQᵀ` has the same column space, so `Z`, `z_n`
//! and `det(SᵀW²S)` are unchanged; `G_ℓ → QG_ℓ`, `A_ℓ → QA_ℓQᵀ` is the same model in the
//! turned state, and the white-jerk process (`F`, `Q ⊗ I₃`) is isotropic, so the turned
//! trajectory is as likely. With a reference the reference's rotation absorbs `Q` (module
//! `dynamic`); here the state does. To first order (`Q = I + [q]×`) the direction
//! `dθ_u = J_l(θ_u)⁻¹ q`, `dΔr_u = q × r_u` (`J_l` the left Jacobian of SO(3), module
//! `dynamic`) is a null direction of the cost for every `q`: three, on top of the three
//! translations. The filter's start state `x₀` does not turn with the frame, which breaks
//! the invariance only at the weight of the diffuse prior (test
//! `the_gauges_are_null_directions_of_the_cost_and_the_information`: 6·10⁻⁶ of a unit of
//! log-likelihood at 0.01 rad, against 0.17–6.5 for a tenth of that angle off the gauge).
//! So what is observable is the units' axes relative to one another and the positions
//! relative to the axes; not observable is a common rotation of the axes, which is the
//! opposite rotation of the positions about the centroid (`Δr_u → Δr_u − q × ρ_u`; the
//! translation `q × r̄` is the other gauge) with the body frame turned. Without the unit
//! rotations that rotation of the positions is among the `3(U − 1)` fitted shifts; with them
//! one of the two must be held. **The gauge** is `Σ_u θ_u = 0` (the rotations on the
//! zero-sum basis, like the positions): it is transversal to the null directions (their
//! `θ`-part sums to `U q (1 + O(θ))`), and it keeps the static fit's frame to first order
//! (module `dynamic`'s argument: the static fit's Procrustes gauge `Σ_j g_j × s⁰_j = 0` moves
//! by `−Σ_u K_u θ_u`, `K_u ≈ 2I` for near-orthonormal triads), so that the positions stay
//! comparable with those of the fit without rotations and of the dynamic fit, whose rotations
//! have the same gauge. The other choice, no rotation of the positions about the centroid
//! (`Σ_u ρ_u × Δr_u = 0`), would tie the frame to the positions and change the meaning of
//! the static fit's directions. The held scale (`Σ ρ_u·Δr_u = 0`) does not meet the gauge
//! (`ρ_u·(q × ρ_u) = 0`). No other null direction on the MIMU4444BT geometry: the
//! gauge-reduced Fisher information has full rank on the simulated draws, and the Monte
//! Carlo recovers all 42 coordinates within their reported covariance.
//!
//! **The projection and the volume of `σ_L`.** `z_n = Z(θ)ᵀ diag(w) p_n` depends on `θ`, so
//! the filter's likelihood of `z` is the density of a different statistic at every `θ` and
//! cannot by itself be compared across `θ`. The likelihood of the data `p_n` with `σ_L`
//! integrated out (flat; the restricted likelihood) can: with `B = diag(w) S` (`N × 3`),
//! `y = diag(w) p_n − f_n` (`f_n` the rotational terms) and `Z` any orthonormal basis of the
//! left null space of `B`, `‖y − Bσ‖² = ‖Zᵀy‖² + (σ − σ̂)ᵀBᵀB(σ − σ̂)`, so
//!
//! ```text
//! ∫ (2πλ)^{−N/2} exp(−‖y − Bσ‖²/(2λ)) dσ = (2πλ)^{−m/2} exp(−‖Zᵀy‖²/(2λ)) · det(BᵀB)^{−1/2},
//! −log L(β) = −log L_z(β) + ½ n log det(Sᵀ W² S)(θ),
//! ```
//!
//! `n` the samples counted. The first factor is the filter's (`Zᵀy` is the projected model);
//! the second must be included: it is what makes the sum a density of the same data at every
//! `θ`. Without the rotations it is a constant (left out); with them it is included relative
//! to the static directions (zero at `θ = 0`). It is small on near-orthonormal triads:
//! `SᵀW²S = Σ_u R_u C_u R_uᵀ` with `C_u = Σ_{j∈u} w_j² s⁰_j s⁰_jᵀ`, independent of the `R_u`
//! when every `C_u ∝ I`; its derivative `½ n tr((SᵀW²S)⁻¹ [[q]×, C_u])` is of the order of
//! the product of the two anisotropies (the 0.5 % gain errors): on the simulated arrays
//! (three draws of 300 samples, at the true rotations) its gradient moves the estimate by at
//! most 2·10⁻⁴ of a 1-σ (`I⁻¹∇`), so it is included for the likelihood's sake and matters
//! only for triads far from isotropic (unequal noise across a triad's axes, strongly
//! non-orthogonal axes). Its curvature is `O(n)` per rad², against the information
//! `O(n |σ_L|²/σ²)` (≈ 10⁵ n per rad² at 0.03 m/s² of noise), so it is left out of the
//! scoring matrix (the Fisher information of the innovations), not out of the cost or the
//! gradient. `L_z` is the same for every orthonormal `Z` (a rotation
//! `O` within the null space maps `z → Oᵀz`, `G, A` alike, and the noise `λI` to itself), but
//! the sensitivities `∂ν` compare the innovations of neighbouring `β`, so the basis must
//! move smoothly with `θ` (an eigenvector basis of the degenerate projector can jump): the
//! fit uses `Z(θ) = P(θ) Z₀ (Z₀ᵀ P(θ) Z₀)^{−1/2}` (`P(θ)` the projector onto the null space,
//! `Z₀` the basis at the static directions), the orthonormal basis nearest `Z₀`, analytic in
//! `θ` and `Z₀` at `θ = 0`.
//!
//! **Default: fitted.** On the simulated array (`cargo xtask mc-array --draws 0 --selfcal 30
//! --seed 101 --unit-rotations R --fit-rotations yes|no`, 500 samples at 200 Hz): with
//! rotations of 0.5° RMS fitted, the positions' χ²/ν is 1.003 and the rotations' 0.941 (630
//! degrees of freedom each; 1-σ about 0.007°); left out, the positions' χ²/ν is 351 and the
//! variance factor 40 (with 0.15° still 299, with 0.05° 107, 10 draws each). Fitted where
//! there are none they cost 6 % of the positions' 1-σ
//! (6.61 → 6.99 µm RMS) and about 2.5 times the CPU time (43 parameters instead of 22).
//!
//! # The estimator
//! The parameters `β = (η, ξ, log q̃)` (`η` the zero-sum coordinates of `Δr`, `ξ` those of the
//! unit rotations when fitted, `q̃ = q/λ`)
//! maximise the innovation likelihood of the iterated extended Kalman filter (prediction-error
//! method). With every covariance in units of `λ` (`P̃ = P/λ`, `S̃ = S/λ`, as
//! `recon::kalman` does when the noise is unknown) the filter does not depend on `λ`, which
//! is then concentrated out in closed form:
//!
//! ```text
//! −log L(β, λ) = ½ Σ_n [ν_nᵀ S̃_n⁻¹ ν_n / λ + m log λ + log det S̃_n] + const,
//! λ̂ = Σ_n ν_nᵀ S̃_n⁻¹ ν_n / (n m),   −log L_c(β) = ½ [n m (1 + log λ̂) + Σ_n log det S̃_n],
//! ν_n = z_n − h(x_n^i) − H_n (x_n⁻ − x_n^i),   S̃_n = H_n P̃_n⁻ H_nᵀ + I,
//! ```
//!
//! `H_n = [2(A_ℓΩ)ᵀ, G_ℓᵀ]` at the last iterate `x^i` of a fixed number of Gauss–Newton
//! updates ([`SelfCalOptions::filter_iterations`]; fixed so that `−log L_c` is a smooth
//! function of `β`), done in information form (6 × 6: `A = P̃⁻¹ + HᵀH`, `νᵀS̃⁻¹ν = νᵀν −
//! νᵀHA⁻¹Hᵀν`, `log det S̃ = log det P̃⁻ + log det A`). The filter starts diffuse on a given
//! rate trajectory (the default estimator's on the nominal layout: it gives the branch), at
//! the first sample from which that trajectory agrees with the dynamics (`settled_start`:
//! its changes are the integral of its `Ω̇` over a window, with either sign; the default
//! estimator's first samples can be on a wrong branch, and a filter started there follows a
//! wrong trajectory that the positions absorb), and the likelihood is conditioned
//! on the first [`SelfCalOptions::burn_in`] samples after it. It is minimised by Fisher
//! scoring with Levenberg–Marquardt damping: the gradient by central differences of
//! `−log L_c`, and the profile Fisher information of the Gaussian innovations — with `λ` as
//! a parameter (`S = λS̃`, `ν` independent of it)
//!
//! ```text
//! I_ab = Σ_n [∂_aνᵀ S̃⁻¹ ∂_bν / λ + ½ tr(S̃⁻¹ ∂_aS̃ S̃⁻¹ ∂_bS̃)],  I_aλ = ½ Σ_n tr(S̃⁻¹ ∂_aS̃),
//! I_λλ = n m / 2,   I_c = I_ββ − I_βλ I_λβ / I_λλ,
//! ```
//!
//! with the sensitivities `∂ν`, `∂S̃` by central differences of `2 dim β` filters run in
//! lockstep with the nominal one (derivatives of the model in `β` only, none of the data).
//! Concentrating `λ` matters: with `λ` a parameter, scoring moves `log λ` by at most one per
//! iteration from a far start (the misfit of the nominal positions is thousands of times the
//! noise on a fast simulated motion).
//!
//! # Uncertainties
//! `Cov(β) = I_c⁻¹` at the optimum, mapped to `Δr` and `θ`. The innovations are white and Gaussian only
//! when the process model holds; a smooth simulated motion is neither process exactly, and a
//! real array's misfit is correlated from sample to sample, so there the 1-σ are those of the
//! model, checked against a Monte Carlo on simulated arrays in the tests. On a smooth
//! motion (sums of sines, 0.03 m/s² noise, `cargo xtask mc-array --draws 0 --selfcal 60
//! --fit-rotations no`) white snap describes the scale: mean z −0.12 and +0.06, mean z²
//! 0.87 and 0.76 (seeds 101 and 1000, 60 draws each), the positions' χ²/ν 1.02 and 0.97.
//! With white jerk the scale is low by 0.55 ± 0.08 of its reported 1-σ (seed 101), which is
//! itself about 1.6 times the scatter (mean z² 0.68): half of it the trapezoid's error above,
//! the rest not identified. On white jerk's own process (`sim::white_jerk`, started on the
//! true rates; `--white-jerk 3000 --process jerk`) draws 301–330 are within every bound, but
//! a few of 331–360 are not (z of +3 to +6 with a variance factor near 1, one track lost),
//! with either model: records whose `|Ω|` reaches hundreds of rad/s while a component passes
//! through zero (docs/real-data.md). Not resolved.
//! [`SelfCalFit::scale`] summarises the weak direction: the least-squares scale factor of the
//! fitted geometry about the nominal one.
//!
//! # Limits
//! The model has no sampling-time offsets: `calibrate_array` self-calibrates first and then
//! estimates the units' clocks on the self-calibrated layout (as it does on the layout of a
//! first dynamic fit when there is a reference), so on a real array the timing misfit enters
//! the positions (and the unit rotations, when fitted). The scale is only as
//! well determined as the motion obeys the process model at the sampling rate: at 62.5 Hz
//! with hand motion above the Nyquist frequency it may be weak.

use kinematics::{Mat3, Vec3, quadratic_form};
use nalgebra::{DMatrix, DVector, SMatrix, SVector, SymmetricEigen};

use crate::ArrayError;
use crate::layout::ArrayLayout;
use crate::lsq::centred_basis;
use crate::timing::ArrayModel;

/// Options of [`self_calibrate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfCalOptions {
    /// Fisher-scoring iterations at most.
    pub iterations: usize,
    /// Gauss–Newton updates per sample in the filter.
    pub filter_iterations: usize,
    /// 1-σ of the start state about the given first sample, in units of the variance factor
    /// (physical when the weights are the noise): `Ω` (rad/s), `Ω̇` (rad/s²). Diffuse by
    /// default: the first update is the per-sample solution nearest the start.
    pub start_sigma: (f64, f64),
    /// Samples at the start whose innovations do not enter the likelihood (it is
    /// conditioned on them: the diffuse start's transient). 60 by default: a filter started
    /// on a wrong trajectory of the start rates follows it for a while, and white snap, the
    /// smoother model, remembers longer (on tumbling draw 114, whose start rates are 7–11 rad/s
    /// off over the first 13 samples, the variance factor is 2.66 with 20, 1.31 with 30, 1.03
    /// with 40 and 1.00 with 60; white jerk had recovered within 20).
    pub burn_in: usize,
    /// Most samples used (the first ones of the record given).
    pub max_samples: usize,
    /// Hold the array's scale at the nominal one (`Σ ρ_u·Δr_u = 0`, `ρ_u` the nominal positions
    /// about their centroid): then only the shape is fitted, which the per-sample model
    /// determines without the dynamics.
    pub fix_scale: bool,
    /// Fit a small rotation `θ_u` of every unit's axes on top of the static gain rows, their
    /// mean held at zero (the gauge; module doc). Needs every unit to have two axes at least
    /// 0.1 rad apart (`dynamic::unit_without_rotation`). On by default (module doc: rotations
    /// of 0.5° left out ruin the positions; fitted where there are none they cost little).
    pub fit_unit_rotations: bool,
    /// The motion's process model (module doc, "The process model").
    pub process: Process,
}

/// The process model of the self-calibration's filter: `Ω` and its first derivatives as the
/// state, driven by white noise in the next derivative.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Process {
    /// State `(Ω, Ω̇)`, white jerk `Ω̈` (the model of `recon::kalman`): density in rad²/s⁵.
    WhiteJerk,
    /// State `(Ω, Ω̇, Ω̈)`, white snap `Ω⃛`: density in rad²/s⁷. Its one-step relation between
    /// `Ω` and `Ω̇` is exact to a higher order on a smooth motion (module doc, "The process
    /// model").
    WhiteSnap,
}

impl Process {
    /// The derivatives of `Ω` in the state (2 or 3).
    fn order(self) -> usize {
        match self {
            Process::WhiteJerk => 2,
            Process::WhiteSnap => 3,
        }
    }

    /// The name of the driving noise and the unit of its density.
    pub fn density_name(self) -> (&'static str, &'static str) {
        match self {
            Process::WhiteJerk => ("jerk", "rad²/s⁵"),
            Process::WhiteSnap => ("snap", "rad²/s⁷"),
        }
    }
}

impl Default for SelfCalOptions {
    fn default() -> Self {
        Self {
            iterations: 50,
            filter_iterations: 3,
            start_sigma: (1e3, 1e5),
            burn_in: 60,
            max_samples: 4000,
            fix_scale: false,
            fit_unit_rotations: true,
            process: Process::WhiteSnap,
        }
    }
}

/// The result of [`self_calibrate`].
#[derive(Clone, Debug)]
pub struct SelfCalFit {
    /// Position change per unit (order of [`ArrayLayout::units`]), m; their mean is zero.
    pub shift: Vec<Vec3>,
    /// 1-σ of each component of [`SelfCalFit::shift`], m.
    pub shift_sigma: Vec<Vec3>,
    /// Covariance of `[Δr_1 … Δr_U]` (`3U` square, rank `3U − 3`: the gauge).
    pub covariance: DMatrix<f64>,
    /// Rotation vector `θ_u` of each unit's axes, rad: its directions are `exp([θ_u]×) s_j`
    /// (`s_j` the static fit's); their mean is zero (the gauge). Zero when not fitted.
    pub unit_rotation: Vec<Vec3>,
    /// 1-σ of each component of [`SelfCalFit::unit_rotation`], rad (zero when not fitted).
    pub unit_rotation_sigma: Vec<Vec3>,
    /// Covariance of `[Δr_1 … Δr_U, θ_1 … θ_U]` (`6U` square; rank `6U − 6` with the unit
    /// rotations fitted, `3U − 3` without: the gauges, and one fewer with the scale held).
    pub joint_covariance: DMatrix<f64>,
    /// The process model fitted ([`SelfCalOptions::process`]).
    pub process: Process,
    /// Fitted density `q` of the process's white noise: jerk (rad²/s⁵) or snap (rad²/s⁷),
    /// [`Process::density_name`].
    pub density: f64,
    /// Fitted variance factor `λ` of the projected outputs (1 when the weights are the noise
    /// and the model fits).
    pub variance_factor: f64,
    /// Scale of the fitted geometry about the nominal one (`1 + Σ ρ_u·Δr_u / Σ |ρ_u|²`, `ρ_u`
    /// the nominal positions about their centroid), and its 1-σ.
    pub scale: (f64, f64),
    /// `−log L` per sample at the start and at the end.
    pub cost: (f64, f64),
    /// Samples used (from [`SelfCalFit::first`] on).
    pub samples: usize,
    /// The first sample used: where the start rates have settled (`settled_start`).
    pub first: usize,
    /// Scoring iterations used.
    pub iterations: usize,
}

/// The projection and the geometry (fixed across `β`).
struct Geometry {
    /// `Z₀ᵀ diag(w)`, `m × N`, at the static directions.
    zw: DMatrix<f64>,
    /// `Z₀`, `N × m`: the orthonormal basis at the static directions.
    z0: DMatrix<f64>,
    weight: Vec<f64>,
    dir: Vec<Vec3>,
    base: Vec<Vec3>,
    unit: Vec<usize>,
    units: usize,
    /// Orthonormal basis of the allowed shifts `[Δr_1 … Δr_U]` (`3U × np`): zero mean per
    /// component, and no change of scale when the scale is held.
    map: DMatrix<f64>,
    /// Orthonormal basis of the allowed unit rotations `[θ_1 … θ_U]` (`3U × nr`, zero mean
    /// per component), `None` when they are not fitted.
    rot_map: Option<DMatrix<f64>>,
    /// The nominal unit positions about their centroid, `3U` (the scale direction).
    rho: DVector<f64>,
    /// `log det(SᵀW²S)` at the static directions.
    logdet0: f64,
}

/// The model at one `β`.
struct Params {
    g: Vec<Vec3>,
    a: Vec<Mat3>,
    /// The process density relative to the variance factor, `q̃ = q/λ`.
    q: f64,
    /// `Z(θ)ᵀ diag(w)` (`m × N`): the projection at the rotated directions.
    zw: DMatrix<f64>,
    /// `½ [log det(SᵀW²S)(θ) − log det(SᵀW²S)(0)]`: the per-sample volume term of `σ_L`
    /// integrated out (module doc), relative to the static directions.
    volume: f64,
}

/// `log det` of a symmetric positive definite matrix, by Cholesky (`None` if it is not).
fn logdet_spd(c: DMatrix<f64>) -> Option<f64> {
    let ch = c.cholesky()?;
    Some(2.0 * ch.l().diagonal().iter().map(|v| v.ln()).sum::<f64>())
}

/// `diag(w) S` (`N × 3`) for directions `dir`.
fn weighted_directions(weight: &[f64], dir: &[Vec3]) -> DMatrix<f64> {
    DMatrix::from_fn(dir.len(), 3, |j, i| weight[j] * dir[j][i])
}

/// The zero-sum basis of `3U` coordinates (per component), `3U × 3(U − 1)`; with `free`, the
/// identity (every coordinate, gauges included: the gauge test).
fn unit_vector_map(units: usize, free: bool) -> DMatrix<f64> {
    if free {
        return DMatrix::identity(3 * units, 3 * units);
    }
    let zb = centred_basis(units);
    let mut map = DMatrix::zeros(3 * units, 3 * (units - 1));
    for u in 0..units {
        for k in 0..units - 1 {
            for c in 0..3 {
                map[(3 * u + c, 3 * k + c)] = zb[(u, k)];
            }
        }
    }
    map
}

impl Geometry {
    /// With `free`, every position and rotation coordinate is a parameter (no gauge held, no
    /// scale held): the gauge test.
    fn new(
        model: &ArrayModel,
        base: Vec<Vec3>,
        fix_scale: bool,
        rotations: bool,
        free: bool,
    ) -> Result<Self, ArrayError> {
        let n = model.dir.len();
        let sw = weighted_directions(&model.weight, &model.dir);
        let sts = sw.transpose() * &sw;
        let logdet0 = logdet_spd(sts.clone());
        let inv = sts.try_inverse();
        let (Some(inv), Some(logdet0)) = (inv, logdet0) else {
            return Err(ArrayError::Degenerate(
                "the sensitive directions do not span space".into(),
            ));
        };
        let proj = DMatrix::identity(n, n) - &sw * inv * sw.transpose();
        let eig = SymmetricEigen::new(proj);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
        let m = n - 3;
        let z0 = DMatrix::from_fn(n, m, |j, l| eig.eigenvectors[(j, order[l])]);
        let zw = DMatrix::from_fn(m, n, |l, j| z0[(j, l)] * model.weight[j]);
        let units = model.units;
        let mut map = unit_vector_map(units, free);
        let mut rho = DVector::zeros(3 * units);
        for u in 0..units {
            let j = (0..model.unit.len())
                .find(|&j| model.unit[j] == u)
                .ok_or_else(|| ArrayError::Degenerate(format!("unit {u} has no sensor")))?;
            for c in 0..3 {
                rho[3 * u + c] = base[j][c];
            }
        }
        for c in 0..3 {
            let mean = (0..units).map(|u| rho[3 * u + c]).sum::<f64>() / units as f64;
            for u in 0..units {
                rho[3 * u + c] -= mean;
            }
        }
        if fix_scale && !free {
            // The zero-sum shifts orthogonal to ρ (ρ has zero sum, so it lies in their span).
            let r = &rho / rho.norm();
            let projected = &map - &r * (r.transpose() * &map);
            let svd = projected.svd(true, false);
            let u = svd.u.expect("requested");
            let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
            idx.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
            let k = 3 * (units - 1) - 1;
            map = DMatrix::from_fn(3 * units, k, |i, c| u[(i, idx[c])]);
        }
        Ok(Self {
            zw,
            z0,
            weight: model.weight.clone(),
            dir: model.dir.clone(),
            base,
            unit: model.unit.clone(),
            units,
            map,
            rot_map: rotations.then(|| unit_vector_map(units, free)),
            rho,
            logdet0,
        })
    }

    fn m(&self) -> usize {
        self.zw.nrows()
    }

    /// Number of position coordinates (`3(U − 1)`, one fewer with the scale held).
    fn np(&self) -> usize {
        self.map.ncols()
    }

    /// Number of rotation coordinates (`3(U − 1)`, 0 when not fitted).
    fn nr(&self) -> usize {
        self.rot_map.as_ref().map_or(0, DMatrix::ncols)
    }

    /// The unit vectors (`3U`) of coordinates `eta` on the basis `map`.
    fn vectors(&self, map: &DMatrix<f64>, eta: &[f64]) -> Vec<Vec3> {
        let d = map * DVector::from_column_slice(eta);
        (0..self.units)
            .map(|u| Vec3::new(d[3 * u], d[3 * u + 1], d[3 * u + 2]))
            .collect()
    }

    fn shifts(&self, eta: &[f64]) -> Vec<Vec3> {
        self.vectors(&self.map, eta)
    }

    /// The unit rotations of `β` (zero when not fitted).
    fn turns(&self, beta: &[f64]) -> Vec<Vec3> {
        let np = self.np();
        match &self.rot_map {
            Some(map) => self.vectors(map, &beta[np..np + self.nr()]),
            None => vec![Vec3::zeros(); self.units],
        }
    }

    fn params(&self, beta: &[f64]) -> Option<Params> {
        let np = self.np();
        let shift = self.shifts(&beta[..np]);
        let turn = self.rot_map.is_some().then(|| self.turns(beta));
        self.params_at(&shift, turn.as_deref(), beta[np + self.nr()])
    }

    /// The model at the shifts `shift`, the unit rotations `turn` (none: the static
    /// directions, exactly) and `log q̃`. With rotations the projection is the smooth basis
    /// `Z(θ) = P(θ) Z₀ (Z₀ᵀ P(θ) Z₀)^{−1/2}` of the left null space of `diag(w) S(θ)` (module
    /// doc); `None` when it degenerates (`Z₀ᵀPZ₀` nearly singular: rotations of a radian).
    fn params_at(&self, shift: &[Vec3], turn: Option<&[Vec3]>, log_q: f64) -> Option<Params> {
        let n = self.dir.len();
        let (dir, zw, volume) = match turn {
            None => (self.dir.clone(), self.zw.clone(), 0.0),
            Some(turn) => {
                let rot: Vec<Mat3> = turn.iter().map(crate::dynamic::exp_so3).collect();
                let dir: Vec<Vec3> = (0..n).map(|j| rot[self.unit[j]] * self.dir[j]).collect();
                let sw = weighted_directions(&self.weight, &dir);
                let c = sw.transpose() * &sw;
                let logdet = logdet_spd(c.clone())?;
                let proj = DMatrix::identity(n, n) - &sw * c.try_inverse()? * sw.transpose();
                let pz = proj * &self.z0;
                let eig = SymmetricEigen::new(self.z0.transpose() * &pz);
                if eig.eigenvalues.min() < 1e-6 {
                    return None;
                }
                let inv_sqrt = &eig.eigenvectors
                    * DMatrix::from_diagonal(&eig.eigenvalues.map(|v| 1.0 / v.sqrt()))
                    * eig.eigenvectors.transpose();
                let z = pz * inv_sqrt;
                let zw = DMatrix::from_fn(z.ncols(), n, |l, j| z[(j, l)] * self.weight[j]);
                (dir, zw, 0.5 * (logdet - self.logdet0))
            }
        };
        let m = self.m();
        let mut g = vec![Vec3::zeros(); m];
        let mut a = vec![Mat3::zeros(); m];
        for j in 0..n {
            let r = self.base[j] + shift[self.unit[j]];
            let c = r.cross(&dir[j]);
            let q = quadratic_form(&r, &dir[j]);
            for l in 0..m {
                let z = zw[(l, j)];
                g[l] += c * z;
                a[l] += q * z;
            }
        }
        Some(Params {
            g,
            a,
            q: log_q.exp(),
            zw,
            volume,
        })
    }
}

/// One filter's state: `D = 3 × order` (`Ω`, `Ω̇` and with white snap `Ω̈`, three each).
#[derive(Clone)]
struct Filter<const D: usize> {
    x: SVector<f64, D>,
    p: SMatrix<f64, D, D>,
}

/// The transition `F` and the process covariance `Q` over `dt` of `o = D/3` integrations of
/// white noise of density `q` per axis (state order: `Ω`, then each derivative, three
/// components each): `F_ij = dtʲ⁻ⁱ/(j − i)!` for `j ≥ i`, and
/// `Q_ij = q dt^(2o−1−i−j) / ((o−1−i)! (o−1−j)! (2o−1−i−j))` (the integral of the product of
/// the two kernels `s^(o−1−i)/(o−1−i)!` over the step). For `o = 2` this is white jerk,
/// `Q = q[[dt³/3, dt²/2], [dt²/2, dt]]`; for `o = 3` white snap,
/// `Q = q[[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]]`.
fn transition<const D: usize>(dt: f64, q: f64) -> (SMatrix<f64, D, D>, SMatrix<f64, D, D>) {
    let o = D / 3;
    let fact = |k: usize| (1..=k).map(|v| v as f64).product::<f64>();
    let mut f = SMatrix::<f64, D, D>::zeros();
    let mut qm = SMatrix::<f64, D, D>::zeros();
    for i in 0..o {
        for j in 0..o {
            let fij = if j >= i {
                dt.powi((j - i) as i32) / fact(j - i)
            } else {
                0.0
            };
            let e = 2 * o - 1 - i - j;
            let qij = q * dt.powi(e as i32) / (fact(o - 1 - i) * fact(o - 1 - j) * e as f64);
            for c in 0..3 {
                f[(3 * i + c, 3 * j + c)] = fij;
                qm[(3 * i + c, 3 * j + c)] = qij;
            }
        }
    }
    (f, qm)
}

/// `F` and `Q` of one step ([`transition`]).
type Transition<const D: usize> = (SMatrix<f64, D, D>, SMatrix<f64, D, D>);

/// The distinct host steps of a record, for the transitions of a filter run: [`transition`]
/// depends on the step and the density only, and a regular record has few distinct steps
/// (times `n·Δt` as doubles differ by a few distinct values), so each run computes `F` and `Q`
/// once per distinct step instead of once per sample. The steps are told apart by their bits,
/// so every sample gets the numbers it had computed for itself.
struct StepTable {
    /// The distinct steps, in increasing order.
    steps: Vec<f64>,
    /// Per sample, the index in `steps` of the step before it (`None` for the first sample).
    slot: Vec<Option<usize>>,
}

impl StepTable {
    fn new(t: &[f64]) -> Self {
        let dt: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let mut steps = dt.clone();
        steps.sort_by(f64::total_cmp);
        steps.dedup_by(|a, b| a.to_bits() == b.to_bits());
        let slot = std::iter::once(None)
            .chain(dt.iter().map(|d| {
                Some(
                    steps
                        .binary_search_by(|x| x.total_cmp(d))
                        .expect("each step is in the table"),
                )
            }))
            .collect();
        Self { steps, slot }
    }

    /// `F` and `Q` of every distinct step for the density `q`.
    fn transitions<const D: usize>(&self, q: f64) -> Vec<Transition<D>> {
        self.steps
            .iter()
            .map(|&dt| transition::<D>(dt, q))
            .collect()
    }
}

/// The innovation of one update (in units of the variance factor `λ`): `ν`, what `S̃ = H P̃⁻
/// Hᵀ + I` is made of, `νᵀS̃⁻¹ν` and `log det S̃`.
struct Innovation<const D: usize> {
    nu: DVector<f64>,
    h: DMatrix<f64>,
    prior_p: SMatrix<f64, D, D>,
    quad: f64,
    logdet: f64,
}

impl<const D: usize> Innovation<D> {
    /// `S̃ = H P̃⁻ Hᵀ + I`.
    fn s(&self) -> DMatrix<f64> {
        let hp = &self.h * DMatrix::from_fn(D, D, |i, k| self.prior_p[(i, k)]);
        let mut s = hp * self.h.transpose();
        for l in 0..s.nrows() {
            s[(l, l)] += 1.0;
        }
        s
    }
}

impl<const D: usize> Filter<D> {
    /// Predicts with the transition `step` (`F`, `Q` over the step before the sample, unless
    /// `None`: the first sample) and updates with `z` by
    /// `iterations` Gauss–Newton steps on the posterior, in information form (`D × D` only;
    /// covariances in units of `λ`): with `A = P̃⁻¹ + HᵀH`, the step is `A⁻¹Hᵀν`, `P̃⁺ = A⁻¹`,
    /// `νᵀS̃⁻¹ν = νᵀν − νᵀHA⁻¹Hᵀν` (Woodbury) and `log det S̃ = log det P̃⁻ + log det A`.
    fn step(
        &mut self,
        par: &Params,
        z: &DVector<f64>,
        step: Option<&Transition<D>>,
        iterations: usize,
    ) -> Option<Innovation<D>> {
        if let Some((f, q)) = step {
            self.x = f * self.x;
            self.p = f * self.p * f.transpose() + q;
            self.p = (self.p + self.p.transpose()) * 0.5;
        }
        let m = par.g.len();
        let pc = self.p.cholesky()?;
        let pinv = pc.inverse();
        let logdet_p: f64 = 2.0 * pc.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let prior = self.x;
        let mut xi = prior;
        let mut last = None;
        for _ in 0..iterations.max(1) {
            let w = Vec3::new(xi[0], xi[1], xi[2]);
            let wd = Vec3::new(xi[3], xi[4], xi[5]);
            let mut h = DMatrix::zeros(m, D);
            let mut nu = DVector::zeros(m);
            let dx = prior - xi;
            let mut hth = SMatrix::<f64, D, D>::zeros();
            let mut htn = SVector::<f64, D>::zeros();
            for l in 0..m {
                let aw = par.a[l] * w;
                // The outputs see `Ω` and `Ω̇` only (zero for `Ω̈`).
                let mut row = SVector::<f64, D>::zeros();
                for c in 0..3 {
                    row[c] = 2.0 * aw[c];
                    row[3 + c] = par.g[l][c];
                }
                let v = z[l] - w.dot(&aw) - par.g[l].dot(&wd) - row.dot(&dx);
                for c in 0..D {
                    h[(l, c)] = row[c];
                }
                nu[l] = v;
                hth += row * row.transpose();
                htn += row * v;
            }
            let a = pinv + hth;
            let ac = a.cholesky()?;
            let sol = ac.solve(&htn);
            xi = prior + sol;
            last = Some((h, nu, ac, htn, sol));
        }
        let (h, nu, ac, htn, sol) = last?;
        let logdet_a: f64 = 2.0 * ac.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let quad = nu.norm_squared() - htn.dot(&sol);
        let logdet = logdet_p + logdet_a;
        let prior_p = self.p;
        let mut p = ac.inverse();
        p = (p + p.transpose()) * 0.5;
        self.p = p;
        self.x = xi;
        if !(quad.is_finite() && logdet.is_finite() && self.x.iter().all(|v| v.is_finite())) {
            return None;
        }
        Some(Innovation {
            nu,
            h,
            prior_p,
            quad,
            logdet,
        })
    }
}

/// The data of the fit.
struct Problem<const D: usize> {
    geom: Geometry,
    /// The calibrated outputs per sample (projected per `β`: `z_n = Z(θ)ᵀ diag(w) p_n`).
    p: Vec<DVector<f64>>,
    /// The distinct steps of the record's times.
    steps: StepTable,
    /// The first sample of the record used (`settled_start`).
    first: usize,
    x0: SVector<f64, D>,
    p0: SMatrix<f64, D, D>,
    iterations: usize,
    burn_in: usize,
}

impl<const D: usize> Problem<D> {
    /// The transition before sample `n` out of `table` (`self.steps.transitions` of one
    /// density), `None` for the first sample.
    fn step<'t>(&self, table: &'t [Transition<D>], n: usize) -> Option<&'t Transition<D>> {
        self.steps.slot[n].map(|k| &table[k])
    }

    fn start(&self) -> Filter<D> {
        Filter {
            x: self.x0,
            p: self.p0,
        }
    }

    /// `(Σ νᵀS̃⁻¹ν, Σ log det S̃)` of the filter of the model `par`.
    fn sums(&self, par: &Params) -> Option<(f64, f64)> {
        let mut f = self.start();
        let (mut quad, mut logdet) = (0.0, 0.0);
        let table = self.steps.transitions::<D>(par.q);
        for (n, p) in self.p.iter().enumerate() {
            let z = &par.zw * p;
            let e = f.step(par, &z, self.step(&table, n), self.iterations)?;
            if n >= self.burn_in {
                quad += e.quad;
                logdet += e.logdet;
            }
        }
        Some((quad, logdet))
    }

    /// The concentrated `−log L` from the sums: `½[nm(1 + log λ̂) + Σ log det S̃]`, `λ̂ =
    /// Σ νᵀS̃⁻¹ν/(nm)`.
    /// With the unit rotations, plus the volume term `½ Σ_n log det(SᵀW²S)` of `σ_L`
    /// integrated out (relative to the static directions; module doc).
    fn concentrated(&self, par: &Params, (quad, logdet): (f64, f64)) -> f64 {
        let nm = self.counted() as f64;
        let samples = (self.p.len() - self.burn_in) as f64;
        0.5 * (nm * (1.0 + (quad / nm).ln()) + logdet) + samples * par.volume
    }

    /// The number of projected equations in the likelihood.
    fn counted(&self) -> usize {
        (self.p.len() - self.burn_in) * self.geom.m()
    }

    /// The concentrated `−log L(β)`.
    fn cost(&self, beta: &[f64]) -> Option<f64> {
        let par = self.geom.params(beta)?;
        self.sums(&par).map(|s| self.concentrated(&par, s))
    }

    /// The concentrated `−log L`, its gradient (central differences with steps `h`), the
    /// profile Fisher information of the innovations and `λ̂`, from `2 dim β + 1` filters run
    /// in lockstep. With `λ` as a parameter, `S = λS̃` and `ν` does not depend on it, so the
    /// Fisher information of `(β, log λ)` is `I_ab = Σ[∂νᵀS̃⁻¹∂ν/λ + ½tr(S̃⁻¹∂S̃ S̃⁻¹∂S̃)]`,
    /// `I_aλ = ½Σtr(S̃⁻¹∂_aS̃)`, `I_λλ = nm/2`; the profile information is its Schur
    /// complement `I_ab − I_aλI_bλ/I_λλ`.
    fn scored(&self, beta: &[f64], h: &[f64]) -> Option<(f64, DVector<f64>, DMatrix<f64>, f64)> {
        let k = beta.len();
        let mut pars = vec![self.geom.params(beta)?];
        for a in 0..k {
            for sign in [1.0, -1.0] {
                let mut b = beta.to_vec();
                b[a] += sign * h[a];
                pars.push(self.geom.params(&b)?);
            }
        }
        // One table of transitions per distinct density (the perturbations of the other
        // parameters share the nominal one's).
        let mut tables: Vec<(u64, Vec<Transition<D>>)> = Vec::new();
        let which: Vec<usize> = pars
            .iter()
            .map(|par| {
                let bits = par.q.to_bits();
                tables
                    .iter()
                    .position(|(b, _)| *b == bits)
                    .unwrap_or_else(|| {
                        tables.push((bits, self.steps.transitions::<D>(par.q)));
                        tables.len() - 1
                    })
            })
            .collect();
        let mut filters = vec![self.start(); pars.len()];
        let mut sums = vec![(0.0, 0.0); pars.len()];
        let mut info_nu: DMatrix<f64> = DMatrix::zeros(k, k);
        let mut info_s: DMatrix<f64> = DMatrix::zeros(k, k);
        let mut cross: DVector<f64> = DVector::zeros(k);
        for (n, p) in self.p.iter().enumerate() {
            let mut inn = Vec::with_capacity(pars.len());
            for (i, (f, par)) in filters.iter_mut().zip(&pars).enumerate() {
                let z = &par.zw * p;
                let e = f.step(par, &z, self.step(&tables[which[i]].1, n), self.iterations)?;
                if n >= self.burn_in {
                    sums[i].0 += e.quad;
                    sums[i].1 += e.logdet;
                }
                inn.push(e);
            }
            if n < self.burn_in {
                continue;
            }
            let ss: Vec<DMatrix<f64>> = inn.iter().map(Innovation::s).collect();
            // S̃⁻¹ = I − H P̃⁺ Hᵀ (Woodbury, P̃⁺ = A⁻¹ the nominal filter's posterior).
            let m = ss[0].nrows();
            let post = DMatrix::from_fn(D, D, |i, j| filters[0].p[(i, j)]);
            let hpost = &inn[0].h * post;
            let mut sinv = -(hpost * inn[0].h.transpose());
            for l in 0..m {
                sinv[(l, l)] += 1.0;
            }
            // The derivatives side by side: `∂ν` (m × k) and `∂S̃` (m × mk), so that
            // `X = S̃⁻¹ [∂_1S̃ … ∂_kS̃]` is one product and `tr(X_a X_b) = vec(X_a)·vec(X_bᵀ)`
            // another.
            let mut dnu = DMatrix::zeros(m, k);
            let mut ds = DMatrix::zeros(m, m * k);
            for a in 0..k {
                let (p, mi) = (&inn[1 + 2 * a], &inn[2 + 2 * a]);
                let s = 0.5 / h[a];
                dnu.set_column(a, &((&p.nu - &mi.nu) * s));
                ds.view_mut((0, a * m), (m, m))
                    .copy_from(&((&ss[1 + 2 * a] - &ss[2 + 2 * a]) * s));
            }
            let x = &sinv * ds;
            let vx = DMatrix::from_column_slice(m * m, k, x.as_slice());
            let vxt = DMatrix::from_fn(m * m, k, |r, a| x[(r / m, a * m + r % m)]);
            info_s += (vx.transpose() * vxt) * 0.5;
            info_nu += dnu.transpose() * (&sinv * &dnu);
            for a in 0..k {
                cross[a] += 0.5 * (0..m).map(|i| x[(i, a * m + i)]).sum::<f64>();
            }
        }
        let nm = self.counted() as f64;
        let lambda = sums[0].0 / nm;
        let info = info_nu / lambda + info_s - &cross * cross.transpose() / (0.5 * nm);
        let costs: Vec<f64> = sums
            .iter()
            .zip(&pars)
            .map(|(s, par)| self.concentrated(par, *s))
            .collect();
        let grad = DVector::from_fn(k, |a, _| (costs[1 + 2 * a] - costs[2 + 2 * a]) * 0.5 / h[a]);
        Some((costs[0], grad, info, lambda))
    }
}

/// Samples over which the start rates must agree with the model to start the filter.
const SETTLE_WINDOW: usize = 20;

/// The first sample `k` from which the start rates `start` (with `Ω̇` per sample by least
/// squares, `accel`, and the squared per-sample residual `res2` on the nominal geometry, median
/// `med`), or their mirror image `−start`, agree with the model over [`SETTLE_WINDOW`]
/// samples, and that sign: every residual below `25·med` (5 times the typical misfit), and
/// the changes of `±Ω` from sample `k` those of the trapezoidal integral `I_i` of `Ω̇` from
/// `k`, to `E = Σ_i |±(Ω_i − Ω_k) − I_i|² / Σ_i |I_i|² < 0.2` (changes from `k` rather than
/// sample-to-sample increments, so that the rates' noise does not swamp a slow `Ω̇`). On the
/// right branch `E` is the geometry's error squared (nominal positions: `Ω̇` scales as `1/c`,
/// `Ω` as `1/√c`, a few per cent) plus the noise: 0.002–0.03 on the simulated tumbling
/// draws; on the mirrored branch (`−Ω` reads the same, `Ω̇` is sign-free) it is 4; on the
/// wrong trajectories the default estimator gave over the first 7–23 samples of some draws
/// 0.30–1.7 (the lowest when only sample `k` itself was wrong; the per-sample residual there
/// was small: the motion was slow). The filter starts diffuse at `k`: its first update is the
/// per-sample solution nearest the start rate, so a start on the wrong branch makes it follow
/// a wrong trajectory that the positions then absorb (one simulated draw in twenty failed
/// so). Where no window passes in the first half of the record, the window and sign of the
/// smallest `E` among those whose residuals pass (or sample 0 with the sign given).
fn settled_start(
    t: &[f64],
    start: &[Vec3],
    accel: &[Vec3],
    res2: &[f64],
    med: f64,
) -> (usize, f64) {
    let n = start.len();
    let w = SETTLE_WINDOW;
    let score = |k: usize, sign: f64| -> Option<f64> {
        if (k..k + w).any(|i| res2[i] > 25.0 * med) {
            return None;
        }
        let (mut s, mut tt) = (0.0, 0.0);
        let mut integral = Vec3::zeros();
        for i in k + 1..k + w {
            integral += (accel[i - 1] + accel[i]) * (0.5 * (t[i] - t[i - 1]));
            s += ((start[i] - start[k]) * sign - integral).norm_squared();
            tt += integral.norm_squared();
        }
        (tt > 0.0).then(|| s / tt)
    };
    let mut best = (f64::INFINITY, 0, 1.0);
    for k in 0..(n / 2).saturating_sub(w) {
        for sign in [1.0, -1.0] {
            if let Some(e) = score(k, sign) {
                if e < 0.2 {
                    return (k, sign);
                }
                if e < best.0 {
                    best = (e, k, sign);
                }
            }
        }
    }
    (best.1, best.2)
}

fn filter_error() -> ArrayError {
    ArrayError::Degenerate(
        "the self-calibration filter failed (non-finite state or innovation covariance)".into(),
    )
}

/// The fit's problem on the record and its start `β` (`free`: every position and rotation
/// coordinate a parameter, the gauge test).
fn setup<const D: usize>(
    a: &ArrayLayout,
    t: &[f64],
    p: &[Vec<f64>],
    start: &[Vec3],
    opts: &SelfCalOptions,
    free: bool,
) -> Result<(Problem<D>, Vec<f64>), ArrayError> {
    debug_assert_eq!(
        D,
        3 * opts.process.order(),
        "the state of the process model"
    );
    let model = ArrayModel::new(a, None)?;
    let units = model.units;
    if units < 3 {
        return Err(ArrayError::Degenerate(format!(
            "{units} units: the self-calibration needs at least three positions"
        )));
    }
    if opts.fit_unit_rotations
        && let Some(name) = crate::dynamic::unit_without_rotation(a)
    {
        return Err(ArrayError::Degenerate(format!(
            "unit '{name}' has no two axes 0.1 rad apart: its rotation is not determined \
             (self-calibrate without the unit rotations)"
        )));
    }
    if p.len() != t.len() || start.len() != t.len() {
        return Err(ArrayError::Input(
            "the self-calibration needs one time, output row and start state per sample".into(),
        ));
    }
    let ns = t.len().min(opts.max_samples);
    let geom = Geometry::new(
        &model,
        a.layout.sensors().iter().map(|s| s.position()).collect(),
        opts.fix_scale,
        opts.fit_unit_rotations,
        free,
    )?;
    let np = geom.np();
    let k = np + geom.nr() + 1;
    let m = geom.m();
    if ns * m < 20 * k || ns < 50 + opts.burn_in {
        return Err(ArrayError::Input(format!(
            "{ns} samples: too few for the self-calibration of {k} parameters"
        )));
    }
    if p[..ns]
        .iter()
        .any(|r| r.len() != model.len() || r.iter().any(|v| !v.is_finite()))
        || start[..ns].iter().any(|w| !w.iter().all(|v| v.is_finite()))
    {
        return Err(ArrayError::Input(
            "the self-calibration needs finite outputs (one per sensor) and start states".into(),
        ));
    }
    let t = &t[..ns];
    if t.windows(2)
        .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(ArrayError::Input(
            "the self-calibration needs increasing times".into(),
        ));
    }
    let p: Vec<DVector<f64>> = p[..ns]
        .iter()
        .map(|r| DVector::from_column_slice(r))
        .collect();
    let z: Vec<DVector<f64>> = p.iter().map(|r| &geom.zw * r).collect();
    // Start values, from the start rates `Ω_n` with `Ω̇_n` by least squares per sample
    // (nominal geometry): q = mean |ΔΩ̇|²/(3Δt) (white jerk: each axis's increment has
    // variance qΔt), λ = the median squared projected residual per equation (robust to the
    // start's wrong samples).
    let mut beta = vec![0.0; k];
    let par0 = geom.params(&beta).ok_or_else(filter_error)?;
    let gtg = par0
        .g
        .iter()
        .fold(Mat3::zeros(), |acc, g| acc + g * g.transpose());
    let gtg_inv = gtg.try_inverse().ok_or_else(|| {
        ArrayError::Degenerate("the lever arms do not determine Ω̇ (GᵀG singular)".into())
    })?;
    let mut res2 = Vec::with_capacity(ns);
    let accel: Vec<Vec3> = (0..ns)
        .map(|n| {
            let w = start[n];
            let rhs: Vec<f64> = (0..m).map(|l| z[n][l] - w.dot(&(par0.a[l] * w))).collect();
            let gr = (0..m).fold(Vec3::zeros(), |acc, l| acc + par0.g[l] * rhs[l]);
            let d = gtg_inv * gr;
            res2.push(
                (0..m)
                    .map(|l| (rhs[l] - par0.g[l].dot(&d)).powi(2))
                    .sum::<f64>(),
            );
            d
        })
        .collect();
    let mut sorted = res2.clone();
    sorted.sort_by(f64::total_cmp);
    let med = sorted[ns / 2];
    let (k0, sign) = settled_start(t, &start[..ns], &accel, &res2, med);
    let ns_used = ns - k0;
    if ns_used < 50 + opts.burn_in {
        return Err(ArrayError::Input(format!(
            "the start rates settle only at sample {k0} of {ns}: too few samples left for the \
             self-calibration"
        )));
    }
    let (t, p, accel) = (&t[k0..], p[k0..].to_vec(), &accel[k0..]);
    let dts: f64 = (t[ns_used - 1] - t[0]) / (ns_used - 1) as f64;
    // White snap: the second difference of `Ω̇` has variance `(2/3)qΔt³` per axis (the
    // triangle kernel of width `2Δt` squared and integrated).
    let q0 = match opts.process {
        Process::WhiteJerk => {
            accel
                .windows(2)
                .map(|w| (w[1] - w[0]).norm_squared())
                .sum::<f64>()
                / ((ns_used - 1) as f64 * 3.0 * dts)
        }
        Process::WhiteSnap => {
            accel
                .windows(3)
                .map(|w| (w[2] - 2.0 * w[1] + w[0]).norm_squared())
                .sum::<f64>()
                / ((ns_used - 2) as f64 * 2.0 * dts.powi(3))
        }
    };
    let lam0 = med / (m - 3) as f64;
    let lam0 = lam0.max(1e-12);
    beta[k - 1] = (q0 / lam0).max(1e-12).ln();
    let (s_w, s_d) = opts.start_sigma;
    let (w0, d0) = (start[k0] * sign, accel[0]);
    // `Ω̈` (white snap) starts at zero, as diffuse as `Ω̇` over one step.
    let sigma = [s_w, s_d, s_d / dts];
    let mut x0 = SVector::<f64, D>::zeros();
    let mut p0 = SMatrix::<f64, D, D>::zeros();
    for c in 0..3 {
        x0[c] = w0[c];
        x0[3 + c] = d0[c];
    }
    for i in 0..D {
        p0[(i, i)] = sigma[i / 3] * sigma[i / 3];
    }
    let prob = Problem {
        geom,
        p,
        steps: StepTable::new(t),
        first: k0,
        x0,
        p0,
        iterations: opts.filter_iterations,
        burn_in: opts.burn_in,
    };
    Ok((prob, beta))
}

/// Steps of the central differences: 1 µm for positions (the array spans tens of mm; the
/// 1-σ are tens of µm and more), 10⁻⁵ rad for the unit rotations (their 1-σ are 10⁻⁴ rad
/// and more on the simulated arrays), 10⁻⁴ in log q̃.
fn steps(geom: &Geometry) -> Vec<f64> {
    let (np, nr) = (geom.np(), geom.nr());
    let mut h = vec![1e-6; np + nr + 1];
    h[np..np + nr].fill(1e-5);
    h[np + nr] = 1e-4;
    h
}

/// Self-calibrates the units' positions of `a` (statics applied, positions nominal) and,
/// with [`SelfCalOptions::fit_unit_rotations`], the rotations of their axes, from the
/// calibrated outputs `p` (module `timing`'s `ArrayModel::calibrate`) of a contiguous moving
/// record at times `t`, with the start rates `start` (`Ω` per sample, e.g. the default
/// estimator's on the nominal layout; `Ω̇` follows by least squares): the first sample starts
/// the filter, all of them the process density and the variance factor. The model and the
/// estimator are in the module doc.
pub fn self_calibrate(
    a: &ArrayLayout,
    t: &[f64],
    p: &[Vec<f64>],
    start: &[Vec3],
    opts: &SelfCalOptions,
) -> Result<SelfCalFit, ArrayError> {
    match opts.process {
        Process::WhiteJerk => fit::<6>(a, t, p, start, opts),
        Process::WhiteSnap => fit::<9>(a, t, p, start, opts),
    }
}

/// [`self_calibrate`] with the filter's state of dimension `D` (`3 × order`).
fn fit<const D: usize>(
    a: &ArrayLayout,
    t: &[f64],
    p: &[Vec<f64>],
    start: &[Vec3],
    opts: &SelfCalOptions,
) -> Result<SelfCalFit, ArrayError> {
    let (prob, mut beta) = setup::<D>(a, t, p, start, opts, false)?;
    let (ns_used, k0) = (prob.p.len(), prob.first);
    let h = steps(&prob.geom);
    let start_cost = prob.cost(&beta).ok_or_else(filter_error)?;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let (mut cost, mut grad, mut info, mut lam) =
        prob.scored(&beta, &h).ok_or_else(filter_error)?;
    for it in 0..opts.iterations {
        iterations = it + 1;
        let mut accepted = None;
        for _ in 0..12 {
            let mut a = info.clone();
            for i in 0..a.nrows() {
                a[(i, i)] += lambda * info[(i, i)].max(1e-300);
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-&grad))) else {
                lambda *= 10.0;
                continue;
            };
            let cand: Vec<f64> = beta.iter().zip(step.iter()).map(|(b, s)| b + s).collect();
            match prob.cost(&cand) {
                Some(c1) if c1 < cost => {
                    accepted = Some((cand, c1, step));
                    lambda = (lambda * 0.3).max(1e-9);
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        let Some((cand, c1, step)) = accepted else {
            break;
        };
        let decrease = cost - c1;
        beta = cand;
        // Converged when the decrease and the predicted one (½ stepᵀ I step) are far below
        // one unit of log-likelihood (the 1-σ of the parameters are at a change of ½: a
        // change of 10⁻³ is a step of 0.04σ).
        let predicted = 0.5 * step.dot(&(&info * &step));
        (cost, grad, info, lam) = prob.scored(&beta, &h).ok_or_else(filter_error)?;
        if predicted < 1e-3 && decrease < 1e-3 {
            break;
        }
    }
    let cov_b = info.clone().try_inverse().ok_or_else(|| {
        ArrayError::Degenerate(
            "the motion does not determine the positions (singular Fisher information)".into(),
        )
    })?;
    let geom = &prob.geom;
    let units = geom.units;
    let (np, nr) = (geom.np(), geom.nr());
    let shift = geom.shifts(&beta[..np]);
    let turn = geom.turns(&beta);
    // [Δr; θ] = blockdiag(B_r, B_θ) η: the covariance of all 6U coordinates.
    let mut map = DMatrix::zeros(6 * units, np + nr);
    map.view_mut((0, 0), (3 * units, np)).copy_from(&geom.map);
    if let Some(rm) = &geom.rot_map {
        map.view_mut((3 * units, np), (3 * units, nr)).copy_from(rm);
    }
    let cov_eta = cov_b.view((0, 0), (np + nr, np + nr)).into_owned();
    let joint = &map * cov_eta * map.transpose();
    let cov = joint.view((0, 0), (3 * units, 3 * units)).into_owned();
    let sd = |i: usize| joint[(i, i)].max(0.0).sqrt();
    let sd3 = |i: usize| Vec3::new(sd(i), sd(i + 1), sd(i + 2));
    // Scale: least-squares c − 1 = Σ ρ·Δr / Σ|ρ|² over the units (a linear functional).
    let l = &geom.rho / geom.rho.norm_squared();
    let d = DVector::from_fn(3 * units, |i, _| shift[i / 3][i % 3]);
    let scale = 1.0 + l.dot(&d);
    let scale_sd = (l.transpose() * &cov * &l)[0].max(0.0).sqrt();
    Ok(SelfCalFit {
        shift_sigma: (0..units).map(|u| sd3(3 * u)).collect(),
        shift,
        covariance: cov,
        unit_rotation: turn,
        unit_rotation_sigma: (0..units).map(|u| sd3(3 * units + 3 * u)).collect(),
        joint_covariance: joint,
        process: opts.process,
        density: beta[np + nr].exp() * lam,
        variance_factor: lam,
        scale: (scale, scale_sd),
        cost: (start_cost / ns_used as f64, cost / ns_used as f64),
        samples: ns_used,
        first: k0,
        iterations,
    })
}

/// The self-calibration of a record's moving part (the samples after the last still
/// interval of `still`, at most [`SelfCalOptions::max_samples`]) on the layout `a` (statics
/// applied): the start trajectory from the default estimator on `a` (module `estimator`),
/// then [`self_calibrate`]; returns the layout with the positions moved, and the fit.
pub fn self_calibration(
    a: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    still: &[(usize, usize)],
    opts: &SelfCalOptions,
) -> Result<(ArrayLayout, SelfCalFit), ArrayError> {
    use crate::estimator::{RecordOptions, Timing, reconstruct_record};
    let from = still.last().map_or(0, |&(_, b)| b).min(t.len());
    let to = t.len().min(from + opts.max_samples);
    if to - from < 100 {
        return Err(ArrayError::Input(format!(
            "{} moving samples after the last still pose: too few for the self-calibration",
            to - from
        )));
    }
    let (t, rows) = (&t[from..to], &rows[from..to]);
    let base = reconstruct_record(a, t, rows, &Timing::None, &RecordOptions::default())?;
    let start: Vec<Vec3> = base.motion.iter().map(|m| m.ang_rate).collect();
    let model = ArrayModel::new(a, None)?;
    let p: Vec<Vec<f64>> = rows.iter().map(|y| model.calibrate(y)).collect();
    let fit = self_calibrate(a, t, &p, &start, opts)?;
    Ok((apply_self_calibration(a, &fit)?, fit))
}

/// The layout with the self-calibrated position changes (and unit rotations, when fitted)
/// applied to every sensor of each unit.
pub fn apply_self_calibration(
    a: &ArrayLayout,
    fit: &SelfCalFit,
) -> Result<ArrayLayout, ArrayError> {
    let turned = fit.unit_rotation.iter().any(|t| *t != Vec3::zeros());
    crate::dynamic::move_units(a, &fit.shift, turned.then_some(&fit.unit_rotation[..]))
}

#[cfg(test)]
mod tests {
    use crate::sim::{self, SelfCalMotion};

    /// The fixed draws of the tests: seeds `1 ..= DRAWS` (the first ones, none left out).
    const DRAWS: u64 = 16;

    /// Pooled statistics of the self-calibration draws `1 ..= DRAWS` ([`sim::selfcal_draw`]:
    /// a MIMU4444BT-like array, true gains given, 1-mm position errors, no clocks, noise
    /// 0.03 m/s², 500 samples at 200 Hz, start rates from the default estimator).
    struct Pooled {
        chi2: f64,
        dof: usize,
        /// Largest χ² of one draw, and its seed.
        worst: (f64, u64),
        variance_factor: Vec<f64>,
        /// Each draw's scale error over its 1-σ (0 with the scale held).
        scale_z: Vec<f64>,
    }

    fn pooled(fix_scale: bool) -> Pooled {
        let mut out = Pooled {
            chi2: 0.0,
            dof: 0,
            worst: (0.0, 0),
            variance_factor: Vec::new(),
            scale_z: Vec::new(),
        };
        for seed in 1..=DRAWS {
            let opts = super::SelfCalOptions {
                fix_scale,
                fit_unit_rotations: false,
                ..super::SelfCalOptions::default()
            };
            let d =
                sim::selfcal_draw(seed, 500, 0.005, SelfCalMotion::Tumbling, 0.0, &opts).unwrap();
            eprintln!("seed {seed}: {d:?}");
            assert_eq!(d.chi2.1, if fix_scale { 20 } else { 21 }, "seed {seed}");
            out.chi2 += d.chi2.0;
            out.dof += d.chi2.1;
            if d.chi2.0 > out.worst.0 {
                out.worst = (d.chi2.0, seed);
            }
            out.variance_factor.push(d.variance_factor);
            out.scale_z.push(d.scale_z());
        }
        out
    }

    /// The checks of the positions. With the reported covariance right, a draw's χ² of its
    /// position errors is `χ²_k` (`k` = 21 gauge-free coordinates, 20 with the scale held)
    /// and the pooled χ² of the independent draws `χ²_{Dk}`: χ²/ν within [`bounds`], [0.689,
    /// 1.401] for 16 × 21 degrees of freedom, [0.684, 1.409] for 16 × 20. A draw that goes
    /// wrong (the filter on a wrong trajectory, a local minimum) has a χ² of hundreds to
    /// thousands: every draw's χ² must be below the one-sided 10⁻⁴ point of `χ²_k` (54.2 for
    /// 21, 52.7 for 20; over 16 draws a false alarm has probability 1.6·10⁻³). The variance
    /// factor of each draw within [0.8, 1.25] (the weights are the noise: its sampling 1-σ
    /// is `√(2/(440·21))` = 0.015, the process model's misfit adds to it; a lost track gave
    /// 15–120).
    fn check_positions(p: &Pooled, k: usize) {
        let r = p.chi2 / p.dof as f64;
        let (lo, hi) = sim::chi2_ratio_bounds(p.dof);
        assert!(
            (lo..=hi).contains(&r),
            "pooled χ²/ν {r} outside [{lo}, {hi}]"
        );
        let one = k as f64 * sim::chi2_ratio_quantile(k, 3.719);
        assert!(
            p.worst.0 < one,
            "χ² {} of seed {} above {one} ({k} degrees of freedom)",
            p.worst.0,
            p.worst.1
        );
        for (s, v) in p.variance_factor.iter().enumerate() {
            assert!(
                (0.8..1.25).contains(v),
                "seed {}: variance factor {v}",
                s + 1
            );
        }
    }

    /// The free fit on the smooth tumbling motion: positions (with the scale) within the
    /// reported covariance ([`check_positions`]), and the scale alone: its mean z² (a χ² of
    /// 16 degrees of freedom over 16) within [`bounds`], [0.193, 2.852], and its mean z within
    /// `±3.29/√16` = ±0.82 (a two-sided 10⁻³ of a standard normal mean). With white snap, the
    /// default, these draws give −0.11 and 1.19 (the 60 draws of `cargo xtask mc-array --draws
    /// 0 --selfcal 60 --fit-rotations no`, seeds 101 and 1000, module doc); white jerk's bias
    /// on sines, −0.55 of a 1-σ, is below what 16 draws resolve.
    #[test]
    fn positions_are_recovered_without_a_reference() {
        let p = pooled(false);
        check_positions(&p, 21);
        let n = p.scale_z.len() as f64;
        let mean = p.scale_z.iter().sum::<f64>() / n;
        let mean2 = p.scale_z.iter().map(|z| z * z).sum::<f64>() / n;
        let bound = 3.29 / n.sqrt();
        assert!(
            mean.abs() < bound,
            "the scale's mean z {mean} beyond ±{bound}"
        );
        let (lo, hi) = sim::chi2_ratio_bounds(p.scale_z.len());
        assert!(
            (lo..=hi).contains(&mean2),
            "the scale's mean z² {mean2} outside [{lo}, {hi}]"
        );
    }

    /// `transition` against two independent routes: for white jerk the matrices of
    /// `recon::kalman`'s model written out, and for both orders the semigroup of the exact
    /// discretisation, `F(a + b) = F(b) F(a)` and `Q(a + b) = F(b) Q(a) F(b)ᵀ + Q(b)` (the
    /// noise of two steps is the first step's carried through the second plus the second's),
    /// and `Q` against a quadrature of `∫₀^Δt Φ(s) e eᵀ Φ(s)ᵀ ds` (`Φ(s)` the transition over
    /// `s`, `e` the last derivative; composite Simpson on 2000 pieces, exact to about 10⁻¹⁴
    /// relative for these polynomials of degree ≤ 4).
    #[test]
    fn the_transition_is_the_exact_discretisation() {
        use super::transition;
        let (q, dt) = (3.7, 0.013);
        let (f, qm) = transition::<6>(dt, q);
        for c in 0..3 {
            assert_eq!(f[(c, 3 + c)], dt);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * b.abs();
            assert!(close(qm[(c, c)], q * dt.powi(3) / 3.0));
            assert!(close(qm[(c, 3 + c)], q * dt * dt / 2.0));
            assert!(close(qm[(3 + c, 3 + c)], q * dt));
        }
        fn check<const D: usize>(q: f64) {
            let (a, b) = (0.007, 0.011);
            let (fa, qa) = transition::<D>(a, q);
            let (fb, qb) = transition::<D>(b, q);
            let (fab, qab) = transition::<D>(a + b, q);
            assert!((fb * fa - fab).amax() <= 1e-15 * fab.amax());
            let two = fb * qa * fb.transpose() + qb;
            assert!(
                (two - qab).amax() <= 1e-13 * qab.amax(),
                "D = {D}: {}",
                (two - qab).amax() / qab.amax()
            );
            // Quadrature of the continuous-time covariance.
            let pieces = 2000;
            let h = (a + b) / pieces as f64;
            let mut sum = nalgebra::SMatrix::<f64, D, D>::zeros();
            for i in 0..=pieces {
                let w = if i == 0 || i == pieces {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                let (phi, _) = transition::<D>(i as f64 * h, q);
                let mut e = nalgebra::SVector::<f64, D>::zeros();
                // One axis: the noise enters the last derivative of component 0.
                e[D - 3] = 1.0;
                let col = phi * e;
                sum += col * col.transpose() * (w * h / 3.0 * q);
            }
            // `sum` holds component 0's block only; compare it there.
            for i in (0..D).step_by(3) {
                for j in (0..D).step_by(3) {
                    let (x, y) = (sum[(i, j)], qab[(i, j)]);
                    assert!(
                        (x - y).abs() <= 1e-12 * y.abs(),
                        "D = {D}: Q[{i}, {j}] {y} against the quadrature {x}"
                    );
                }
            }
        }
        check::<6>(q);
        check::<9>(q);
    }

    /// With the scale held (and the true array of the nominal scale) the shape is fitted: the
    /// 20 remaining coordinates per draw pass [`check_positions`].
    #[test]
    fn the_shape_is_recovered_with_the_scale_held() {
        check_positions(&pooled(true), 20);
    }

    /// The gauges of the module doc, on the free parametrisation (every position and rotation
    /// coordinate, none held) at a point away from zero (shifts of 0.1–0.3 mm, rotations of
    /// 0.7–1°): a common translation, and a common rotation `q` of the units' axes and
    /// positions (to first order `dθ_u = J_l(θ_u)⁻¹q`, `dΔr_u = q × r_u`; the body frame, i.e.
    /// the state, turns with them) are null directions of the Fisher information and leave
    /// the cost unchanged; the common rotation of the axes alone, and of the positions alone
    /// about the origin, are not.
    #[test]
    fn the_gauges_are_null_directions_of_the_cost_and_the_information() {
        gauges_are_null_directions::<9>(super::Process::WhiteSnap);
    }

    /// The same with white jerk.
    #[test]
    fn the_gauges_are_null_directions_with_white_jerk() {
        gauges_are_null_directions::<6>(super::Process::WhiteJerk);
    }

    /// The transitions of a filter run come from the table of the record's distinct steps
    /// (`StepTable`): a regular record at 200 Hz has a few distinct steps as doubles, and the
    /// filter reads bit for bit what it read with `F` and `Q` computed per sample.
    #[test]
    fn the_step_table_gives_the_per_sample_transitions_bit_for_bit() {
        step_table_is_exact::<6>(super::Process::WhiteJerk);
        step_table_is_exact::<9>(super::Process::WhiteSnap);
    }

    fn step_table_is_exact<const D: usize>(process: super::Process) {
        use super::*;
        let (_, a, t, p, start) =
            sim::selfcal_problem(3, 400, 0.005, false, SelfCalMotion::Tumbling, 0.0).unwrap();
        let opts = SelfCalOptions {
            process,
            ..SelfCalOptions::default()
        };
        let (prob, mut beta) = setup::<D>(&a, &t, &p, &start, &opts, false).unwrap();
        let n = prob.p.len();
        let t = &t[prob.first..prob.first + n];
        // Few distinct steps (times n·0.005 as doubles), every one of them used.
        let distinct = prob.steps.steps.len();
        assert!(
            (1..=n / 10).contains(&distinct),
            "{distinct} distinct steps of {n}"
        );
        beta[0] = 3e-4;
        let par = prob.geom.params(&beta).unwrap();
        let table = prob.steps.transitions::<D>(par.q);
        let (mut cached, mut direct) = (prob.start(), prob.start());
        for (k, pk) in prob.p.iter().enumerate() {
            let z = &par.zw * pk;
            let own = (k > 0).then(|| transition::<D>(t[k] - t[k - 1], par.q));
            let e1 = cached
                .step(&par, &z, prob.step(&table, k), prob.iterations)
                .unwrap();
            let e2 = direct
                .step(&par, &z, own.as_ref(), prob.iterations)
                .unwrap();
            assert_eq!(e1.quad.to_bits(), e2.quad.to_bits(), "sample {k}");
            assert_eq!(e1.logdet.to_bits(), e2.logdet.to_bits(), "sample {k}");
            assert!(
                cached
                    .x
                    .iter()
                    .zip(direct.x.iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits())
            );
            assert!(
                cached
                    .p
                    .iter()
                    .zip(direct.p.iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits())
            );
        }
    }

    /// The gauge test with the filter's state of dimension `D` (`process`).
    fn gauges_are_null_directions<const D: usize>(process: super::Process) {
        use super::*;
        use crate::dynamic::{exp_so3, left_jacobian};
        let (_, a, t, p, start) = sim::selfcal_problem(
            3,
            150,
            0.005,
            false,
            SelfCalMotion::Tumbling,
            sim::UNIT_ROTATION_SD,
        )
        .unwrap();
        let opts = SelfCalOptions {
            fit_unit_rotations: true,
            process,
            ..SelfCalOptions::default()
        };
        let (prob, mut beta) = setup::<D>(&a, &t, &p, &start, &opts, true).unwrap();
        let units = prob.geom.units;
        let k = 6 * units + 1;
        assert_eq!(beta.len(), k);
        let unit_pos: Vec<Vec3> = a
            .units()
            .iter()
            .map(|(_, m)| a.layout.sensors()[m[0]].position())
            .collect();
        let shift: Vec<Vec3> = (0..units)
            .map(|u| Vec3::new(2e-4, -1e-4 * u as f64, 3e-4 * (u % 2) as f64))
            .collect();
        let turn: Vec<Vec3> = (0..units)
            .map(|u| Vec3::new(-0.012 + 0.003 * u as f64, 0.008, -0.01))
            .collect();
        let put = |b: &mut [f64], shift: &[Vec3], turn: &[Vec3]| {
            for u in 0..units {
                for c in 0..3 {
                    b[3 * u + c] = shift[u][c];
                    b[3 * units + 3 * u + c] = turn[u][c];
                }
            }
        };
        put(&mut beta, &shift, &turn);
        let pos: Vec<Vec3> = (0..units).map(|u| unit_pos[u] + shift[u]).collect();
        let (cost, _, info, _) = prob.scored(&beta, &steps(&prob.geom)).unwrap();
        // The tangent: translation along e_c, rotation of the positions about e_c, rotation
        // of the axes about e_c.
        let tangent = |tr: Option<usize>, rp: Option<usize>, ra: Option<usize>| {
            let mut v = DVector::zeros(k);
            for u in 0..units {
                let mut d = Vec3::zeros();
                if let Some(c) = tr {
                    d[c] = 1.0;
                }
                if let Some(c) = rp {
                    d += Vec3::ith(c, 1.0).cross(&pos[u]);
                }
                let th = ra.map_or(Vec3::zeros(), |c| {
                    left_jacobian(&turn[u]).try_inverse().unwrap() * Vec3::ith(c, 1.0)
                });
                for c in 0..3 {
                    v[3 * u + c] = d[c];
                    v[3 * units + 3 * u + c] = th[c];
                }
            }
            v
        };
        // The information along v in correlation form (the coordinates are metres and
        // radians): vᵀIv / Σ v_i² I_ii, 1 for a single coordinate.
        let along = |v: &DVector<f64>| {
            let scale: f64 = (0..k).map(|i| v[i] * v[i] * info[(i, i)]).sum();
            (v.transpose() * &info * v)[0] / scale
        };
        let cost_at = |shift: &[Vec3], turn: &[Vec3]| {
            let mut b = beta.clone();
            put(&mut b, shift, turn);
            prob.cost(&b).unwrap() - cost
        };
        for c in 0..3 {
            // The gauges: 2·10⁻¹³ at most measured (the sensitivities by central
            // differences, the filters' rounding); the non-gauge directions 0.19–1.3.
            let (tr, rot) = (
                tangent(Some(c), None, None),
                tangent(None, Some(c), Some(c)),
            );
            let (axes, positions) = (tangent(None, None, Some(c)), tangent(None, Some(c), None));
            for (what, v) in [("translation", &tr), ("common rotation", &rot)] {
                assert!(along(v).abs() < 1e-9, "{what} {c}: {}", along(v));
            }
            for (what, v) in [("axes", &axes), ("positions", &positions)] {
                assert!(along(v) > 0.05, "{what} {c}: {}", along(v));
            }
            // The cost on the exact orbits: a translation of 0.1 mm moves it by rounding
            // (2·10⁻¹² measured, of a cost of 10⁴); a rotation of 0.01 rad (exact:
            // r_u → Q r_u, exp([θ_u]×) → Q exp([θ_u]×)) by at most 6·10⁻⁶ measured: the filter's
            // start state is not turned with the frame (its prior and first update). Turning
            // the axes alone by a tenth of that angle moves it by 0.17–6.5.
            let moved: Vec<Vec3> = shift.iter().map(|s| s + Vec3::ith(c, 1e-4)).collect();
            let d = cost_at(&moved, &turn);
            assert!(d.abs() < 1e-9, "translation {c}: cost moved {d}");
            let q = exp_so3(&Vec3::ith(c, 1e-2));
            let turned: Vec<Vec3> = turn
                .iter()
                .map(|t| nalgebra::Rotation3::from_matrix(&(q * exp_so3(t))).scaled_axis())
                .collect();
            let moved: Vec<Vec3> = (0..units).map(|u| q * pos[u] - unit_pos[u]).collect();
            let d = cost_at(&moved, &turned);
            assert!(d.abs() < 1e-4, "rotation {c}: cost moved {d}");
            let turned: Vec<Vec3> = turn
                .iter()
                .map(|t| {
                    nalgebra::Rotation3::from_matrix(&(exp_so3(&Vec3::ith(c, 1e-3)) * exp_so3(t)))
                        .scaled_axis()
                })
                .collect();
            let d = cost_at(&shift, &turned);
            assert!(d.abs() > 0.05, "axes alone {c}: cost moved {d}");
        }
    }

    /// A draw with the units' axes rotated by 0.5° RMS ([`sim::UNIT_ROTATION_SD`]: ten to a
    /// hundred of their 1-σ) and the rotations fitted, on 300 samples (the first seed; the
    /// Monte Carlo is `cargo xtask mc-array --draws 0 --selfcal N`): the χ² of the 21
    /// gauge-free position errors and of the 21 rotation errors each below the one-sided
    /// 10⁻⁴ point of `χ²_21` (54.2; a draw that goes wrong is at hundreds, and rotations left
    /// at zero at thousands), the variance factor within [0.8, 1.25] ([`check_positions`]).
    #[test]
    fn unit_rotations_are_recovered_without_a_reference() {
        let opts = super::SelfCalOptions {
            fit_unit_rotations: true,
            ..super::SelfCalOptions::default()
        };
        let d = sim::selfcal_draw(
            1,
            300,
            0.005,
            SelfCalMotion::Tumbling,
            sim::UNIT_ROTATION_SD,
            &opts,
        )
        .unwrap();
        eprintln!("{d:?}");
        let one = 21.0 * sim::chi2_ratio_quantile(21, 3.719);
        assert_eq!((d.chi2.1, d.rotation_chi2.1), (21, 21));
        assert!(d.chi2.0 < one, "positions: χ² {}", d.chi2.0);
        assert!(
            d.rotation_chi2.0 < one,
            "rotations: χ² {}",
            d.rotation_chi2.0
        );
        assert!(
            (0.8..1.25).contains(&d.variance_factor),
            "{}",
            d.variance_factor
        );
    }
}
