//! Recursive estimation over time: the causal iterated extended Kalman filter (`filter`) and
//! the Rauch–Tung–Striebel smoother over the whole record (`smoother`) on the state `(Ω, Ω̇)`,
//! and the posterior Cramér–Rao bound of that problem ([`PosteriorCrb`]).
//!
//! # The model
//! - **Measurement** ([`Model`]): the outputs projected onto the left null space `Z` of the
//!   weighted directions, `z = Zᵀ W^{1/2} p = G Ω̇ + h(Ω) + v`, `h_ℓ(Ω) = ΩᵀA_ℓΩ`: `σ_L` drops
//!   out exactly, and `v` is white with unit variance (variance `λ` when the noise is not given);
//!   `σ_L` comes back by weighted least squares at the estimate. Bias and scale of the layout
//!   are removed first.
//! - **Process**: integrated white jerk of spectral density `q` (rad²/s⁵):
//!   `F = [[I, dt I], [0, I]]`, `Q = q [[dt³/3, dt²/2], [dt²/2, dt]] ⊗ I₃`.
//! - **Update**: Gauss–Newton on the posterior to convergence (at most
//!   `MAX_ITERATIONS`), hand-unrolled 6×6 `L D Lᵀ` algebra in a scratch
//!   space: no allocation and no large copy per sample.
//!
//! # What is chosen from the data, and how
//! - **Noise weights**: from `noise` (the layout's column or `--noise-sigma`); without them all
//!   sensors are weighted alike and the common variance `λ` is estimated by maximum likelihood
//!   from the innovations: scaling `R`, `Q` and `P₀` by `λ` leaves the estimates unchanged, so
//!   for each jerk-to-noise ratio `q̃ = q/λ` the likelihood is maximal at `λ̂ = Σ c_k / (n m)`
//!   (`c_k` the normalised innovation squared of the iterated update, `m = N − 3`), but never
//!   above a bound from the record itself (`noise_bound`: four times the median squared fourth
//!   difference of the projected outputs over its white-noise value): a ratio whose filter
//!   cannot follow the motion inflates `λ̂` (by 200× on an impact pulse at N = 9, where the
//!   likelihood then preferred such a ratio), and there the likelihood is taken at the bound.
//!   Once `q` is chosen, a `λ̂` more than 4 times the bulk's (`bulk_lambda`:
//!   the median accepted cost over the median of χ²_m) gives way to it: the mean is then
//!   inflated by a minority of samples the process model does not fit (on exact outputs of
//!   the paper's motion its one-sample pulses of `Ω̇`, 1000× the bulk's cost), and only the
//!   gate and the reported 1-σ depend on `λ` (`q̃` is per unit variance).
//! - **Jerk density `q`**: `jerk` when given; otherwise the maximum of the (Laplace) innovation
//!   likelihood `Σ [c_k/λ + m log λ + log det S_k]` in the dimensionless ratio
//!   `ρ = q̃ τ tr(GᵀG)/3`, `log10 ρ ∈ [−14, 16]`: a coarse grid (steps of 10²) with both signs on
//!   the first [`SHORT_SAMPLES`], then on the first [`TUNING_SAMPLES_SMOOTHER`] (smoother) or
//!   [`TUNING_SAMPLES_FILTER`] (filter, which holds back only these) a walk in steps of one
//!   decade from the coarse optimum to a local minimum and one parabolic step.
//! - **Start**: from `initial_rate` when given (then `Ω̇` by least squares on the first
//!   sample). Otherwise hypotheses run side by side and the larger likelihood is kept: for N ≥ 9
//!   every per-sample branch of the first sample (the pencil, polished by weighted least
//!   squares; `±Ω` always among them); for N = 7, 8 the best local minima of a batch
//!   Gauss–Newton over the first 24 samples (constant jerk, 78 starts), each and its mirror
//!   `−Ω` smoothed over the first [`BATCH_SAMPLES`] (`acquire::batch_start`), the best
//!   four and the mirror `−Ω` of each. More than one pair is ranked on the short window; the
//!   sign is decided on the coarse grid there, and both signs go on to the refinement when the
//!   margin is below 25. Where the two runs of the pair reach one state within the short window
//!   (the mirror's track pulled or re-acquired onto the other's), the margin counts only the
//!   samples up to that join (`joined_margin`): after it both explain the samples alike, and
//!   their difference is which of them happened to lose the track somewhere at that ratio.
//!   The decision and its log-likelihood margin are reported. N ≤ 6 is
//!   refused without an initial rate (only `Ω̇` is measured: Ω by integration alone). With
//!   `jerk`, the noise and the start all given, no sample is held back.
//! - **Robustness**: an innovation gate (`c_k/λ > m + 10√(2m) + 20` rejects the sample: the
//!   prediction is kept); for N ≥ 9 a rejected sample that fits a rigid motion on its own and
//!   moves the state as a step of `Ω̇` within the interval does (`ΔΩ ≈ u·dt·ΔΩ̇`, `u ∈ [0, 1]`,
//!   within the errors) is followed instead: the state restarts from that branch with the
//!   sample's own covariance (`Runner::jump`; the paper's motion has such steps and one-sample
//!   pulses, and a prediction kept there was wrong by up to 2.7 rad/s on exact data); a run of
//!   [`REJECT_RUN`] rejected samples, a time gap of more than
//!   [`GAP`] intervals or a runaway state (non-finite, `|Ω| >` 10⁵ rad/s) re-acquires: for N ≥ 9
//!   from the per-sample branch nearest the prediction, for N = 7, 8 by widening the covariance
//!   to the start's. Both are counted and reported; the RTS recursion is cut at a re-acquisition.
//! - **The sample's own fit** (module `exact`): for N ≥ 10 the noise of the per-sample
//!   least-squares fit (`m − 6` degrees of freedom a sample, no process model) is measured on
//!   the tuning window; an estimate whose residual on its own sample fails the gate at that
//!   noise is replaced by the sample's minimum nearest it, when that minimum fits and is not a
//!   choice of sign. On noise-free outputs `λ` measures the process model's misfit, and this
//!   makes the estimates exact where a coarse step (0.1 s on the paper's motion) and `Ω = 0`
//!   left them 2·10⁻⁵ off. For N = 9 (no residual) only on noise-free outputs.
//! - **Memory**: the smoother keeps 33 numbers per sample (state, covariance, the `σ_L` data,
//!   flags), and for N ≥ 9 the `N − 3` projected outputs, in memory up to 2²⁰ samples and in an
//!   anonymous temporary file beyond; the filter holds only its tuning window.
//!
//! # Output
//! Every [`Output`] carries the posterior 1-σ of each component of `Ω` and `Ω̇`, the normalised
//! innovation squared per equation (`c_k/(mλ)`, ≈ 1 when the model fits) and a flag (0 updated,
//! 1 rejected by the gate, 2 re-acquired or a step of `Ω̇` followed, 3 updated and then set to
//! the sample's own least-squares fit because the estimate contradicted the sample beyond its
//! noise: module `exact`, N ≥ 10, and N = 9 on noise-free outputs).
//!
//! # Example
//! ```
//! use kinematics::Vec3;
//! use recon::kalman::{KalmanOptions, Smoother};
//! use recon::{Estimator, Output};
//!
//! let layout = simgen::random_layout(10, 0.3, 4);
//! let profile = simgen::MotionProfile::random_sines(2, 3, 1.0, 5.0, 2.0);
//! let opts = simgen::MotionOptions {
//!     samples: 400,
//!     dt: 0.002,
//!     initial_rate: Vec3::new(2.0, -1.0, 3.0),
//!     ..simgen::MotionOptions::paper()
//! };
//! let rec = simgen::generate_motion(&profile, &opts).unwrap();
//! let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
//! let mut out: Vec<Output> = Vec::new();
//! for (t, m) in rec.t.iter().zip(&rec.motion) {
//!     s.push(*t, &layout.outputs(m), &mut out).unwrap();
//! }
//! s.finish(&mut out).unwrap();
//! let err = (out[200].motion.ang_rate - rec.motion[200].ang_rate).norm();
//! assert!(err < 1e-6, "{err}");
//! ```

mod acquire;
mod ahead;
mod core;
mod exact;
mod linalg;
pub mod model;
pub mod pcrb;
mod store;

use kinematics::{Layout, Mat3, Motion, Vec3};

pub use model::{Mat6, Model, Reduced, Vec6};
pub use pcrb::PosteriorCrb;

use self::acquire::{Branches, batch_start};
use self::ahead::{Ahead, GAIN, JOB};
use self::core::{Core, Outcome};
use self::model::Scaled;
use self::store::{CHUNK, Store};
use crate::sequence::{Estimator, MAX_DIAG, Output};
use crate::{Options, ReconError};

/// Samples the smoother uses to choose `q` and the start.
pub const TUNING_SAMPLES_SMOOTHER: usize = 10_000;
/// Samples the filter holds back to choose `q` and the start.
pub const TUNING_SAMPLES_FILTER: usize = 2_000;
/// Samples of the batch start for N = 7, 8 (the constant-jerk fit over the first 24 of them
/// smoothed over all: `acquire::batch_start`).
pub const BATCH_SAMPLES: usize = 500;
/// Distinct minima of the batch fit kept as hypotheses (each with its mirror).
const BATCH_MINIMA: usize = 4;
/// A time step longer than this many first intervals is a gap (re-acquisition).
pub const GAP: f64 = 20.0;
/// Rejected samples in a row that trigger a re-acquisition.
pub const REJECT_RUN: usize = 3;
/// The start covariance is this multiple of the inverse information of the start.
const START_INFLATION: f64 = 100.0;
/// Samples of the short window: the start hypotheses are ranked and the coarse grid of `q`
/// is run on it (both signs); the whole tuning window refines `q` from there.
pub const SHORT_SAMPLES: usize = 1000;
/// A sign margin (log-likelihood) on the short window beyond which the mirror is dropped
/// before the refinement on the whole tuning window (a likelihood ratio of e²⁵).
const SIGN_SETTLED: f64 = 25.0;
/// Coarse grid of `log10 ρ`.
const GRID: [f64; 16] = [
    -14.0, -12.0, -10.0, -8.0, -6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0,
];
/// The diagnostic columns of both estimators.
pub const COLUMNS: [&str; 8] = [
    "sd_ang_rate_x",
    "sd_ang_rate_y",
    "sd_ang_rate_z",
    "sd_ang_accel_x",
    "sd_ang_accel_y",
    "sd_ang_accel_z",
    "nis",
    "flag",
];

/// A known Gaussian prior of `(Ω, Ω̇)` at the first sample (physical units), for experiments
/// on motions drawn from the process model.
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    /// Mean `(Ω, Ω̇)`.
    pub mean: Vec6,
    /// Covariance.
    pub cov: Mat6,
}

/// Options of [`Filter`] and [`Smoother`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KalmanOptions {
    /// `Ω` at the first sample (rad/s).
    pub initial_rate: Option<Vec3>,
    /// Per-sensor 1-σ noise (m/s², layout order); `None`: estimated from the data.
    pub noise: Option<Vec<f64>>,
    /// Jerk spectral density `q` (rad²/s⁵); `None`: chosen from the record.
    pub jerk: Option<f64>,
    /// A known prior at the first sample (overrides `initial_rate`).
    pub prior: Option<Prior>,
    /// Run on the calling thread alone (by default, when the machine has two cores, the
    /// tuning's independent runs are split over two threads and the smoother's gains are
    /// computed on a second thread during the forward pass): for a caller that keeps every
    /// core busy already. The estimates are the same either way, bit for bit.
    pub serial: bool,
}

/// A start the likelihood does not settle: the best of the other pairs of start hypotheses
/// (not the kept start's mirror), run at the chosen `q`, within a log-likelihood margin of 25
/// of the kept one. At N = 9 a sample has finitely many exact fits, and near a direction of
/// `Ω` where the per-sample Jacobian is singular two of them lie close together; the process
/// model separates them only as well as it fits the motion (docs/filtering.md, "What is chosen
/// from the data": on one exact record two pairs 0.0056 rad/s apart were 0.02 apart in
/// likelihood at the coarse ratios and 247 at the chosen `q`, where the motion's pair is then
/// taken). What stays within 25 is reported: the estimate keeps the more likely start, and
/// until the runs from the two starts agree the reported 1-σ of `Ω` include the other run as a
/// mixture component of weight `1/(1 + e^margin)` (the two starts equally likely a priori).
#[derive(Clone, Debug, PartialEq)]
pub struct StartAmbiguity {
    /// Log-likelihood margin of the kept start over the other: half the difference of their
    /// runs' `−2 log L` over the short window at the chosen `q`.
    pub margin: f64,
    /// `Ω` of the other start (rad/s), the sign aligned with the kept one.
    pub other: Vec3,
    /// The time from which the runs from the two starts agree (to 1e-6 of max(|Ω|, 1) at
    /// every later sample of the short window); `None` when they do not within it.
    pub agree_from: Option<f64>,
    /// The other run's `Ω` minus the kept one's at each sample before `agree_from` (all of the
    /// short window when they do not agree), with its time.
    deltas: Vec<(f64, Vec3)>,
}

impl StartAmbiguity {
    /// Weight of the other start's run in the posterior mixture.
    fn weight(&self) -> f64 {
        1.0 / (1.0 + self.margin.exp())
    }

    /// The other run's `Ω` minus the kept one's at time `t` (zero where they agree).
    fn delta_at(&self, t: f64) -> Vec3 {
        match self.deltas.binary_search_by(|d| d.0.total_cmp(&t)) {
            Ok(k) => self.deltas[k].1,
            Err(_) => Vec3::zeros(),
        }
    }
}

impl From<&Options> for KalmanOptions {
    fn from(o: &Options) -> Self {
        Self {
            initial_rate: o.initial_rate,
            noise: o.noise.clone(),
            jerk: o.jerk,
            prior: None,
            serial: o.serial,
        }
    }
}

pub(crate) fn check_noise(layout: &Layout, sigma: &[f64]) -> Result<(), ReconError> {
    crate::solver::check_noise(layout, sigma)
}

/// A start hypothesis: state and covariance (physical units, per unit noise variance) at the
/// first sample.
#[derive(Clone, Debug, PartialEq)]
struct Hypothesis {
    x: Vec6,
    p: Mat6,
    what: String,
}

/// Per-layout setup shared by the hypotheses.
#[derive(Clone, Debug)]
struct Setup {
    name: &'static str,
    model: Model,
    branches: Option<Branches>,
    opts: KalmanOptions,
    /// Largest given noise level (m/s²), for the branch tolerance.
    sigma_max: Option<f64>,
    /// Upper bound on the noise variance `λ` from the data's differences ([`noise_bound`]),
    /// set by the tuning when the noise is not given.
    lambda_bound: Option<f64>,
}

impl Setup {
    fn new(name: &'static str, layout: &Layout, opts: &KalmanOptions) -> Result<Self, ReconError> {
        // The independent sensors (rank of `[H G]`, `crate::class`): a sensor listed twice
        // averages the noise but adds no equation, so it counts once here.
        let rows = layout.len();
        let n = crate::class::independent_sensors(layout)?;
        let can_start = opts.initial_rate.is_some() || opts.prior.is_some();
        if let Some(w) = opts.initial_rate
            && !w.iter().all(|v| v.is_finite())
        {
            return Err(ReconError::NonFinite {
                what: "the initial rate".into(),
            });
        }
        if let Some(q) = opts.jerk
            && !(q.is_finite() && q > 0.0)
        {
            return Err(ReconError::bad_option(
                "the jerk spectral density",
                q,
                "it must be a positive number (rad²/s⁵)",
            ));
        }
        // Too few sensors by the rows (before the geometry is looked at, as ever), then too
        // few independent ones, once the geometry is known not to be degenerate itself (every
        // sensor at one point is named by the rank of H or G below, not by the count).
        let too_few = |n: usize| {
            let reason = format!(
                "the {name} needs at least 7 independent sensors without an initial rate (6 with \
                 one): with {n} the outputs leave {} equations after σ_L is removed, so Ω is \
                 known only by integrating Ω̇ from a known start{}",
                n.saturating_sub(3),
                if n == 6 {
                    "; give --initial-rate"
                } else {
                    ", and fewer than 6 do not even determine Ω̇"
                }
            );
            (n < 6 || (n == 6 && !can_start)).then(|| ReconError::BadOption {
                what: "the layout".into(),
                value: crate::class::count_sensors(rows, n),
                reason,
            })
        };
        if let Some(e) = too_few(rows) {
            return Err(e);
        }
        let model = Model::new(layout, opts.noise.as_deref())?;
        let gtg = model
            .g()
            .iter()
            .fold(Mat3::zeros(), |acc, g| acc + g * g.transpose());
        let ev = gtg.symmetric_eigenvalues();
        let separable = ev.min() > 1e-12 * ev.max();
        if !separable {
            return Err(ReconError::RankDeficient {
                matrix: "G = Zᵀ C (the lever arms after σ_L is removed)".into(),
                rank: ev.iter().filter(|v| **v > 1e-12 * ev.max()).count(),
                need: 3,
                reason: "Ω̇ cannot be separated from σ_L with these lever arms".into(),
            });
        }
        if let Some(e) = too_few(n) {
            return Err(e);
        }
        let branches = if n >= 9 {
            Some(Branches::new(layout, opts.noise.as_deref())?)
        } else {
            None
        };
        Ok(Self {
            name,
            model,
            branches,
            opts: opts.clone(),
            sigma_max: opts
                .noise
                .as_ref()
                .map(|v| v.iter().copied().fold(0.0, f64::max)),
            lambda_bound: None,
        })
    }

    /// Start covariance from an information matrix (regularised so it is always invertible).
    ///
    /// The rate block is bounded: a start is taken to be within `3 max(|Ω₀|, 1 rad/s)` of the
    /// hypothesis (information `λ₀/s²` added, `λ₀` the noise variance or 10⁻⁴ (m/s²)² when it
    /// is unknown), so a near-singular sample (Ω ≈ 0) cannot send the first updates to a far
    /// branch.
    fn start_cov(&self, info: &Mat6, omega: &Vec3) -> Mat6 {
        let tr = info.trace().max(f64::MIN_POSITIVE);
        let s = 3.0 * omega.norm().max(1.0);
        let mut reg = info + Mat6::identity() * (1e-9 * tr);
        for i in 0..3 {
            reg[(i, i)] += self.nominal_lambda() / (s * s);
        }
        reg.cholesky()
            .map_or(Mat6::identity() * (START_INFLATION / tr), |c| {
                c.inverse() * START_INFLATION
            })
    }

    /// Noise variance used to convert absolute uncertainties when it is not known.
    fn nominal_lambda(&self) -> f64 {
        if self.model.known_noise() { 1.0 } else { 1e-4 }
    }

    /// The start hypotheses at the first of `prefix`.
    fn hypotheses(&mut self, prefix: &[Sample]) -> Vec<Hypothesis> {
        let first = &prefix[0];
        if let Some(pr) = &self.opts.prior {
            return vec![Hypothesis {
                x: pr.mean,
                p: pr.cov / self.nominal_lambda(),
                what: "the given prior".into(),
            }];
        }
        if let Some(w) = self.opts.initial_rate {
            let b = omega_dot_ls(&self.model, &first.red.z, &w);
            let info = self.model.information(&w);
            let sd = 1e-3 * (1.0 + w.norm());
            let mut p = self.start_cov(&info, &w);
            // The rate block: the given rate to 1e-3 relative.
            for i in 0..3 {
                for j in 0..6 {
                    p[(i, j)] = 0.0;
                    p[(j, i)] = 0.0;
                }
                p[(i, i)] = sd * sd / self.nominal_lambda();
            }
            return vec![Hypothesis {
                x: join(&w, &b),
                p,
                what: "the initial rate".into(),
            }];
        }
        if let Some(br) = &mut self.branches {
            let tol =
                4.0 * self.sigma_max.unwrap_or(0.0) * ((self.model.sensors() - 6) as f64).sqrt();
            let found = br.all(&first.y, &[], tol, true);
            let mut hyps: Vec<Hypothesis> = Vec::new();
            for (w, b, _) in found {
                for (sw, sign) in [(w, "+"), (-w, "−")] {
                    if hyps
                        .iter()
                        .any(|h| (h.x.fixed_rows::<3>(0) - sw).norm() <= 1e-6 * (1.0 + sw.norm()))
                    {
                        continue;
                    }
                    let _ = sign;
                    let info = self.model.information(&sw);
                    hyps.push(Hypothesis {
                        x: join(&sw, &b),
                        p: self.start_cov(&info, &sw),
                        what: format!(
                            "Ω = ({:.4}, {:.4}, {:.4}) rad/s of the first sample's per-sample \
                             solution",
                            sw.x, sw.y, sw.z
                        ),
                    });
                }
            }
            return hyps;
        }
        // N = 7, 8: batch start.
        let k = prefix.len().min(BATCH_SAMPLES);
        let window: Vec<(f64, &[f64])> = prefix[..k]
            .iter()
            .map(|s| (s.t, s.red.z.as_slice()))
            .collect();
        let minima = batch_start(&self.model, &window);
        let mut hyps: Vec<Hypothesis> = Vec::new();
        // The best few distinct minima and the mirror −Ω of each (polished from there): the
        // window alone does not always rank the true start first, the filter's likelihood
        // over the tuning samples does.
        for (x, _, info) in minima.iter().take(BATCH_MINIMA) {
            let w = Vec3::new(x[0], x[1], x[2]);
            let b = Vec3::new(x[3], x[4], x[5]);
            let (xm, _, im) = acquire::polish(&self.model, &window, join(&-w, &b));
            let raw = join(&-w, &b);
            for (xh, ih, what) in [
                (x, info, "a batch fit"),
                (&xm, &im, "the polished mirror of a batch fit"),
                (&raw, info, "the mirror of a batch fit"),
            ] {
                let wh = Vec3::new(xh[0], xh[1], xh[2]);
                if hyps
                    .iter()
                    .any(|h| (h.x.fixed_rows::<3>(0) - wh).norm() <= 1e-4 * (1.0 + wh.norm()))
                {
                    continue;
                }
                hyps.push(Hypothesis {
                    x: *xh,
                    p: self.start_cov(ih, &wh),
                    what: format!(
                        "Ω = ({:.4}, {:.4}, {:.4}) rad/s, {what} to the first {k} samples",
                        wh.x, wh.y, wh.z
                    ),
                });
            }
        }
        hyps
    }
}

fn join(a: &Vec3, b: &Vec3) -> Vec6 {
    Vec6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// Least-squares `Ω̇` of one projected sample for a given `Ω`.
fn omega_dot_ls(model: &Model, z: &[f64], w: &Vec3) -> Vec3 {
    let mut n = Mat3::zeros();
    let mut r = Vec3::zeros();
    for ((a, g), z) in model.forms().iter().zip(model.g()).zip(z) {
        n += g * g.transpose();
        r += g * (z - w.dot(&(a * w)));
    }
    n.try_inverse().map_or(Vec3::zeros(), |ni| ni * r)
}

/// A held sample of the tuning window.
#[derive(Clone, Debug)]
struct Sample {
    t: f64,
    y: Vec<f64>,
    red: Reduced,
    /// The driver reported a gap before this sample.
    gap: bool,
}

/// Why re-acquisitions happened.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Counts {
    gaps: usize,
    rejected_runs: usize,
    runaways: usize,
    /// Rejected samples followed as a step of `Ω̇` ([`Runner::jump`]).
    jumps: usize,
}

impl Counts {
    fn total(&self) -> usize {
        self.gaps + self.rejected_runs + self.runaways + self.jumps
    }
}

/// One hypothesis run with its re-acquisitions.
#[derive(Clone, Debug)]
struct Runner {
    core: Core,
    p_start: Mat6,
    counts: Counts,
    /// Samples stepped.
    steps: usize,
    /// The first re-acquisition the data forced (a runaway or a run of rejected samples; a
    /// time gap is not the start's fault): its sample (from 0) and time.
    forced: Option<(usize, f64)>,
}

/// `diag(1, 1, 1, τ, τ, τ)` as a vector.
fn scale(tau: f64) -> Vec6 {
    Vec6::new(1.0, 1.0, 1.0, tau, tau, tau)
}

impl Runner {
    fn new(setup: &Setup, hyp: &Hypothesis, t0: f64, tau: f64, q: f64, fixed: Option<f64>) -> Self {
        let s = scale(tau);
        let x = hyp.x.component_mul(&s);
        let p = Mat6::from_fn(|i, j| hyp.p[(i, j)] * s[i] * s[j]);
        Self {
            core: Core::new(Scaled::new(&setup.model, tau), tau, q, fixed, t0, x, p),
            p_start: p,
            counts: Counts::default(),
            steps: 0,
            forced: None,
        }
    }

    /// Steps one sample; returns the flag (0 updated, 1 rejected, 2 re-acquired or a step of
    /// `Ω̇` followed) and the normalised innovation squared.
    fn step(&mut self, setup: &mut Setup, t: f64, y: &[f64], z: &[f64], gap: bool) -> (u8, f64) {
        let sample = self.steps;
        self.steps += 1;
        if gap || t - self.core.t > GAP * self.core.tau {
            let (xbar, pbar) = self.core.predict(t);
            self.counts.gaps += 1;
            if self.reacquire(setup, t, y, xbar) {
                return (2, 0.0);
            }
            // No per-sample branch: widen the prediction and update as usual.
            self.core.reset(self.core.t, self.core.x, self.core.p);
            let _ = pbar;
            self.core.p += self.p_start;
            let (_, cost) = self.plain_step(t, z);
            return (2, cost);
        }
        let t_prev = self.core.t;
        let (flag, cost) = self.plain_step(t, z);
        if flag == 1 && self.jump(setup, t - t_prev, y, z) {
            self.counts.jumps += 1;
            return (2, cost);
        }
        let runaway = !self.core.healthy();
        if runaway || self.core.rejected_run >= REJECT_RUN {
            self.forced.get_or_insert((sample, t));
            if runaway {
                self.counts.runaways += 1;
            } else {
                self.counts.rejected_runs += 1;
            }
            let xbar = if runaway {
                self.p_start.fill(self.p_start[(0, 0)]);
                Vec6::zeros()
            } else {
                self.core.x
            };
            if !self.reacquire(setup, t, y, xbar) {
                let x = if runaway { Vec6::zeros() } else { self.core.x };
                let p = if runaway {
                    self.p_start
                } else {
                    self.core.p + self.p_start
                };
                self.core.reset(t, x, p);
            }
            return (2, cost);
        }
        (flag, cost)
    }

    fn plain_step(&mut self, t: f64, z: &[f64]) -> (u8, f64) {
        match self.core.step(t, z) {
            Outcome::Accepted { cost } => (0, cost),
            Outcome::Rejected { cost } => (1, cost),
        }
    }

    /// Re-acquires at `t` from the per-sample branch nearest the predicted state `xbar`
    /// (scaled); `false` when the layout has none (N < 9) or the sample has none.
    fn reacquire(&mut self, setup: &mut Setup, t: f64, y: &[f64], xbar: Vec6) -> bool {
        let Some((w, b, _)) = self.nearest_branch(setup, y, &xbar) else {
            return false;
        };
        let s = scale(self.core.tau);
        let p = setup.start_cov(&setup.model.information(&w), &w);
        let x = join(&w, &b).component_mul(&s);
        let p = Mat6::from_fn(|i, j| p[(i, j)] * s[i] * s[j]);
        self.core.reset(t, x, p);
        true
    }

    /// The per-sample branch `(Ω, Ω̇, cost)` of the raw sample `y` nearest the scaled state
    /// `xbar` in `Ω` (`None` below 9 independent sensors or when the sample has none).
    fn nearest_branch(
        &self,
        setup: &mut Setup,
        y: &[f64],
        xbar: &Vec6,
    ) -> Option<(Vec3, Vec3, f64)> {
        let wbar = Vec3::new(xbar[0], xbar[1], xbar[2]);
        self.branches_near(setup, y, xbar)
            .into_iter()
            .min_by(|a, b| (a.0 - wbar).norm().total_cmp(&(b.0 - wbar).norm()))
    }

    /// Every per-sample branch `(Ω, Ω̇, cost)` of the raw sample `y`, the scaled state `xbar`'s
    /// `±Ω` among the starts (none below 9 independent sensors).
    fn branches_near(&self, setup: &mut Setup, y: &[f64], xbar: &Vec6) -> Vec<(Vec3, Vec3, f64)> {
        let Some(br) = setup.branches.as_mut() else {
            return Vec::new();
        };
        let wbar = Vec3::new(xbar[0], xbar[1], xbar[2]);
        let sigma = setup
            .sigma_max
            .or_else(|| self.core.lambda().map(f64::sqrt))
            .unwrap_or(0.0);
        let tol = 4.0 * sigma * ((setup.model.sensors() - 6) as f64).sqrt();
        br.all(y, &[wbar, -wbar], tol, false)
    }

    /// Follows a sample the gate rejected (the state now its prediction over the step `dt`)
    /// when the sample is a step of `Ω̇` between two samples: the motion the process model
    /// cannot follow (a torque switched on or off, a one-sample pulse of the paper's motion),
    /// not a sensor fault (`true`, the state then the update below).
    ///
    /// A step `J` of `Ω̇` at a fraction `1 − u` of the interval before the sample moves `Ω̇`
    /// by `J` and `Ω` by `u·dt·J` against the prediction (`u = ½` for the trapezoid over a
    /// one-sample pulse). Each per-sample branch `(Ω_b, Ω̇_b)` of the sample proposes
    /// `J = Ω̇_b − Ω̄̇` and the `u` in `[0, 1]` that best explains its `Ω_b − Ω̄` (with `0`, `½`,
    /// `1` besides, for a branch whose `Ω` the sample resolves poorly); the iterated update of
    /// the sample from the prediction moved by that step, with the prediction's covariance
    /// plus the step's (the branch's covariance of `Ω̇` carried along `(u·dt, 1)`), must then
    /// pass the gate. The branches are first the one minimum reached from the predicted rate
    /// alone, taken when its update costs at most `m λ` (on a noisy record full of steps a
    /// full branch search every time took twice as long); else every branch of the sample,
    /// and the cheapest passing update is taken. A reading the motion
    /// cannot explain fails: at a dropout to zero the only branch is the array at rest, whose
    /// `J = −Ω̄̇` leaves `Ω` near the prediction where the zeros need `Ω = 0`; a shock read as
    /// a wild rate proposes a step whose `Ω` and `Ω̇` the sample's other equations contradict
    /// (at N ≥ 10), or that the prediction's covariance in `Ω` does not allow.
    fn jump(&mut self, setup: &mut Setup, dt: f64, y: &[f64], z: &[f64]) -> bool {
        let Some(lambda) = self.core.lambda() else {
            return false;
        };
        let xbar = self.core.x;
        let wbar = Vec3::new(xbar[0], xbar[1], xbar[2]);
        // First the minimum reached from the predicted rate alone (`Ω` is continuous, so a
        // step leaves the true branch next to the prediction), taken when its update costs no
        // more than the `m` equations' expected `m λ`; else every branch of the sample, the
        // cheapest (at long steps a branch near the prediction can pass the gate and be wrong).
        let seeded = match setup.branches.as_mut() {
            Some(br) => br.seeded(y, &[wbar]),
            None => return false,
        };
        let first = self.best_step(setup, dt, z, lambda, &seeded);
        let expected = setup.model.equations() as f64 * lambda;
        let best = match first {
            Some(f) if f.0 <= expected => Some(f),
            _ => {
                let all = self.branches_near(setup, y, &xbar);
                let rest = self.best_step(setup, dt, z, lambda, &all);
                match (first, rest) {
                    (Some(f), Some(r)) => Some(if f.0 <= r.0 { f } else { r }),
                    (f, r) => f.or(r),
                }
            }
        };
        let Some((_, x, p)) = best else {
            return false;
        };
        self.core.follow(x, p);
        true
    }

    /// The cheapest update of [`Runner::jump`] that passes the gate among the steps the
    /// `branches` propose, as `(cost, x, P)`.
    fn best_step(
        &mut self,
        setup: &Setup,
        dt: f64,
        z: &[f64],
        lambda: f64,
        branches: &[(Vec3, Vec3, f64)],
    ) -> Option<(f64, Vec6, Mat6)> {
        let xbar = self.core.x;
        let tau = self.core.tau;
        let wbar = Vec3::new(xbar[0], xbar[1], xbar[2]);
        let bbar = Vec3::new(xbar[3], xbar[4], xbar[5]) / tau;
        let mut best: Option<(f64, Vec6, Mat6)> = None;
        for &(w, b, _) in branches {
            // The step's uncertainty: the branch's own in `Ω̇` (its regularised inverse
            // information, unit noise as the state's covariance).
            let cb = setup.start_cov(&setup.model.information(&w), &w) / START_INFLATION;
            let cj = cb.fixed_view::<3, 3>(3, 3).into_owned();
            let j = b - bbar;
            let jj = j.norm_squared() * dt * dt;
            let fit = if jj > 0.0 {
                ((w - wbar).dot(&j) * dt / jj).clamp(0.0, 1.0)
            } else {
                0.5
            };
            for u in [fit, 0.0, 0.5, 1.0] {
                let shift = join(&(j * (u * dt)), &(j * tau));
                let d = [u * dt, tau];
                let widen = Mat6::from_fn(|r, c| d[r / 3] * d[c / 3] * cj[(r % 3, c % 3)]);
                let Some((cost, x, p)) = self.core.retry(z, &shift, &widen) else {
                    continue;
                };
                if !self.core.gates(cost, lambda) && best.as_ref().is_none_or(|b| cost < b.0) {
                    best = Some((cost, x, p));
                }
            }
        }
        best
    }
}

/// The result of tuning.
#[derive(Clone, Debug)]
struct Tuned {
    hyp: Hypothesis,
    tau: f64,
    q: f64,
    lambda: f64,
    lines: Vec<String>,
    /// The tuning's run over the whole window with the chosen start and `q`, with its steps.
    kept: Option<Kept>,
    /// A rival start the short window did not rule out.
    ambiguity: Option<StartAmbiguity>,
    /// `−2 log L` of the chosen run over the window at the chosen `q` (NaN when `q` is given)
    /// and the noise variance it was taken at (before the bulk's replaced it).
    score: f64,
    score_lambda: f64,
}

/// A tuning run over the whole window with its steps. The chosen run replays the window with
/// the same start and `q` but with the noise variance fixed at the estimate, where the tuning
/// run had it estimated on the way; the two differ only where one of them gates a sample and
/// the other does not ([`Kept::is_the_replay`]), and otherwise the chosen run takes this one
/// over instead of replaying the window (a tenth of the forward pass on a 100 000-sample
/// record).
#[derive(Clone, Debug)]
struct Kept {
    runner: Runner,
    steps: Vec<Step>,
}

impl Kept {
    /// Whether the run with the noise variance fixed at `lambda` takes every step this run
    /// took: the update of a sample does not depend on the noise variance (`q` is per unit
    /// variance), only the gate does, so the runs are the same when each sample was gated
    /// here exactly when the gate at `lambda` gates it (a failed update, of infinite cost,
    /// fails in both), and no sample re-acquired (whose tolerance depends on the variance).
    fn is_the_replay(&self, lambda: f64) -> bool {
        self.steps.iter().all(|s| match s.flag {
            0 => !self.runner.core.gates(s.nis, lambda),
            1 => self.runner.core.gates(s.nis, lambda),
            _ => false,
        })
    }
}

/// `−2 log L` of a run over the window, with the noise variance (fixed or concentrated).
fn score(
    setup: &mut Setup,
    window: &[Sample],
    hyp: &Hypothesis,
    tau: f64,
    q: f64,
    fixed: Option<f64>,
) -> (f64, f64) {
    let (s, l, _, _) = score_traced(setup, window, hyp, tau, q, fixed, false, false);
    (s, l)
}

/// One sample of a traced tuning run ([`score_traced`]): the state after the sample, the
/// `Ω` block of its covariance and the variances of its scaled `Ω̇`, and the run's `−2 log L`
/// terms up to and with the sample.
#[derive(Clone, Copy, Debug)]
struct TracePoint {
    x: Vec6,
    p_rate: Mat3,
    var_accel: Vec3,
    cost: f64,
    logdet: f64,
}

/// [`score`], with `keep` the run itself with its steps, and with `trace` the run's
/// [`TracePoint`]s.
#[allow(clippy::too_many_arguments)]
fn score_traced(
    setup: &mut Setup,
    window: &[Sample],
    hyp: &Hypothesis,
    tau: f64,
    q: f64,
    fixed: Option<f64>,
    keep: bool,
    trace: bool,
) -> (f64, f64, Option<Kept>, Option<Vec<TracePoint>>) {
    let mut r = Runner::new(setup, hyp, window[0].t, tau, q, fixed);
    let mut steps = Vec::with_capacity(if keep { window.len() } else { 0 });
    let mut points = Vec::with_capacity(if trace { window.len() } else { 0 });
    for s in window {
        let (flag, cost) = r.step(setup, s.t, &s.y, &s.red.z, s.gap);
        if keep {
            steps.push(make_step(&r, s.t, s.red.d, flag, cost));
        }
        if trace {
            let p = &r.core.p;
            points.push(TracePoint {
                x: r.core.x,
                p_rate: p.fixed_view::<3, 3>(0, 0).into_owned(),
                var_accel: Vec3::new(p[(3, 3)], p[(4, 4)], p[(5, 5)]),
                cost: r.core.ll_cost,
                logdet: r.core.ll_logdet,
            });
        }
    }
    let (s, l) = run_score(setup, &r, fixed);
    (
        s,
        l,
        keep.then_some(Kept { runner: r, steps }),
        trace.then_some(points),
    )
}

/// Two runs of a start pair have joined at a sample when their states differ by at most this
/// many standard deviations of the two covariances summed: in `Ω` by the Mahalanobis distance
/// (three degrees of freedom: 4² is beyond the 99.8 % point of χ²₃, 14.8), in each component of
/// `Ω̇` alone. (A bound on the whole state's distance by the trace of the covariance joined the
/// mirror pair at the first sample, where `Ω̇` is known to tenths of its size and `Ω` to
/// thousandths.)
const JOIN_SPREAD: f64 = 4.0;
/// ... and stay joined for this many samples after it (or to the end of the window).
const JOIN_SAMPLES: usize = 5;

/// The sign evidence of a start pair before its two runs joined: where the runs from `Ω₀` and
/// from its mirror reach one state (the mirror run's track was pulled or re-acquired onto the
/// other's), the samples after that are explained alike by both, and the difference of their
/// likelihoods there is how the two runs happened to lose and regain the track (a run that
/// loses it for a stretch at some `q` far from the start loses hundreds in `log L`), not
/// evidence about the start. Returns the margin of `a` over `b` (half the difference of
/// `−2 log L` at the noise variance `lambda`, which also scales the runs' covariances, kept
/// per unit variance) over the samples up to and with the join, and
/// their count; `None` when the runs do not join in the window (their whole margin stands).
fn joined_margin(a: &[TracePoint], b: &[TracePoint], lambda: f64) -> Option<(f64, usize)> {
    let n = a.len().min(b.len());
    let joined = |k: usize| {
        let (pa, pb) = (&a[k], &b[k]);
        let d = pa.x - pb.x;
        // Rounding of states that are one: 1e-9 of their size on every variance.
        let floor = (1e-9 * (pa.x.norm() + pb.x.norm())).powi(2);
        let dw = Vec3::new(d[0], d[1], d[2]);
        // The runs' covariances are per unit noise variance.
        let s = (pa.p_rate + pb.p_rate) * lambda + Mat3::identity() * floor;
        let rate = s
            .cholesky()
            .is_some_and(|c| dw.dot(&c.solve(&dw)) <= JOIN_SPREAD * JOIN_SPREAD);
        rate && (0..3).all(|i| {
            d[i + 3] * d[i + 3]
                <= JOIN_SPREAD
                    * JOIN_SPREAD
                    * ((pa.var_accel[i] + pb.var_accel[i]) * lambda + floor)
        })
    };
    let mut run = 0;
    for k in 0..n {
        if joined(k) {
            run += 1;
            if run > JOIN_SAMPLES || k + 1 == n {
                let j = k + 1 - run;
                let d = (b[j].cost - a[j].cost) / lambda + (b[j].logdet - a[j].logdet);
                return d.is_finite().then_some((0.5 * d, j + 1));
            }
        } else {
            run = 0;
        }
    }
    None
}

/// `−2 log L` of the run `r` over its samples, with the noise variance.
fn run_score(setup: &Setup, r: &Runner, fixed: Option<f64>) -> (f64, f64) {
    let c = &r.core;
    let nm = (c.ll_n * setup.model.equations()) as f64;
    match fixed {
        Some(l) => (c.ll_cost / l + nm * l.ln() + c.ll_logdet, l),
        None => {
            // The likelihood's maximum over λ ≤ the bound of the data's differences: at a
            // ratio whose filter cannot follow the motion the concentrated λ̂ grows past what
            // the noise can be, and its score is then taken at the bound (continuous where
            // λ̂ meets it; never lower than the concentrated score).
            let l = (c.ll_cost / nm).max(f64::MIN_POSITIVE);
            match setup.lambda_bound {
                Some(b) if l > b => (c.ll_cost / b + nm * b.ln() + c.ll_logdet, b),
                _ => (nm * l.ln() + c.ll_logdet + nm, l),
            }
        }
    }
}

/// A tuning run: `(setup, hypothesis, log10 ratio)` to its score, noise variance and (when
/// kept) the run itself.
type TuningRun<'a, T> = dyn Fn(&mut Setup, usize, f64) -> T + Sync + 'a;

/// `run` of each `(hypothesis, log10 ratio)` of `jobs`, in order. Each score
/// is a function of its inputs alone (the setup's per-sample branches keep nothing between
/// calls), so on a machine with two cores the second half runs on a second thread with a copy
/// of the setup: the same numbers, in about half the time (the tuning is a third of the
/// smoother's forward pass on a 100 000-sample record).
fn scores<T: Send>(setup: &mut Setup, jobs: &[(usize, f64)], one: &TuningRun<'_, T>) -> Vec<T> {
    let run = |setup: &mut Setup, part: &[(usize, f64)]| -> Vec<T> {
        part.iter().map(|&(k, e)| one(setup, k, e)).collect()
    };
    let two =
        !setup.opts.serial && std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2);
    if !two || jobs.len() < 2 {
        return run(setup, jobs);
    }
    let (mine, theirs) = jobs.split_at(jobs.len().div_ceil(2));
    let mut copy = setup.clone();
    std::thread::scope(|s| {
        let other = s.spawn(|| run(&mut copy, theirs));
        let mut out = run(setup, mine);
        match other.join() {
            Ok(rest) => out.extend(rest),
            // A panic in the copy (a bug) is the caller's as it would have been serially.
            Err(p) => std::panic::resume_unwind(p),
        }
        out
    })
}

/// The likelihood's `λ̂` gives way to the bulk's (`bulk_lambda`) when it is more than this
/// many times that: Gaussian innovations put the two within a few percent of each other.
const BULK_FACTOR: f64 = 4.0;

/// The noise variance of the bulk of a run's samples: the median cost of the accepted updates
/// over the median of χ² with `m` degrees of freedom (Wilson–Hilferty, `m (1 − 2/(9m))³`, to
/// 0.3 % at m = 4); `None` with fewer than 20 accepted samples.
fn bulk_lambda(steps: &[Step], m: usize) -> Option<f64> {
    let mut c: Vec<f64> = steps
        .iter()
        .filter(|s| s.flag == 0 && s.nis.is_finite())
        .map(|s| s.nis)
        .collect();
    if c.len() < 20 {
        return None;
    }
    let mid = c.len() / 2;
    let (_, med, _) = c.select_nth_unstable_by(mid, f64::total_cmp);
    Some((*med / exact::chi2_median(m)).max(f64::MIN_POSITIVE))
}

/// The fourth-difference stencil of [`noise_bound`] (the sum of its squares is 70).
const DIFF4: [f64; 5] = [1.0, -4.0, 6.0, -4.0, 1.0];
/// The median of χ² with one degree of freedom.
const MEDIAN_CHI2_1: f64 = 0.454_936_423_119_572_8;
/// The likelihood's `λ` may be at most this multiple of [`noise_bound`]'s estimate (a noise
/// level twice the differences'): far above the estimate's own scatter, far below the
/// inflation of a filter that cannot follow the motion (tens to hundreds).
const BOUND_FACTOR: f64 = 4.0;
/// The bound is never below this fraction of the mean squared projected output: a noise
/// amplitude below 10⁻⁶ of the data's RMS is, for the bound, none at all. On exact data the
/// filter's misfit at the top of the grid (2·10⁻¹⁵ of the mean square on the test records)
/// exceeds the motion's own fourth differences, and a bound there would pull `q` off the top
/// of the grid, where the smoother is exact.
const NOISE_FREE: f64 = 1e-12;

/// An upper bound on the noise variance `λ` of the projected outputs, from the record alone:
/// the median over the projected outputs and the samples of the squared fourth difference
/// `z_k − 4z_{k−1} + 6z_{k−2} − 4z_{k−3} + z_{k−4}` (five evenly spaced samples with no gap
/// between them), divided by `70 · 0.4549` (the stencil's sum of squares times the median of
/// χ²₁). White noise of variance `λ` gives `λ`; motion adds its own fourth difference, so the
/// estimate errs upward unless the record is sampled well above its bandwidth, where it is
/// `λ` itself (a 10-ms haversine at 10 kHz: the motion's fourth difference is below 0.2 of
/// the noise's; 500 Hz smooth motion: far below), and the median ignores the few samples of
/// a shock. The bound is [`BOUND_FACTOR`] times that estimate, at least [`NOISE_FREE`] of the
/// mean squared output. `None` with fewer than 50 differences.
fn noise_bound(window: &[Sample]) -> Option<f64> {
    let m = window.first()?.red.z.len();
    let mut sq = Vec::with_capacity(window.len() * m);
    for w in window.windows(DIFF4.len()) {
        let h = w[1].t - w[0].t;
        let even = h > 0.0
            && w.windows(2)
                .all(|p| ((p[1].t - p[0].t) - h).abs() <= 1e-3 * h)
            && !w[1..].iter().any(|s| s.gap);
        if !even {
            continue;
        }
        for l in 0..m {
            let d: f64 = w.iter().zip(DIFF4).map(|(s, c)| c * s.red.z[l]).sum();
            sq.push(d * d);
        }
    }
    if sq.len() < 50 {
        return None;
    }
    let mid = sq.len() / 2;
    let (_, med, _) = sq.select_nth_unstable_by(mid, f64::total_cmp);
    let norm: f64 = DIFF4.iter().map(|c| c * c).sum();
    let l = *med / (norm * MEDIAN_CHI2_1);
    let mean_sq = window
        .iter()
        .map(|s| s.red.z.iter().map(|v| v * v).sum::<f64>())
        .sum::<f64>()
        / (window.len() * m) as f64;
    let b = (BOUND_FACTOR * l).max(NOISE_FREE * mean_sq);
    (b.is_finite() && b > 0.0).then_some(b)
}

/// The index of the hypothesis nearest `−w` among `hyps`, within half of `|w|`.
fn mirror_index(hyps: &[Hypothesis], w: &Vec3) -> Option<usize> {
    let off = |k: usize| (hyps[k].x.fixed_rows::<3>(0) + w).norm();
    (0..hyps.len())
        .filter(|&k| off(k) <= 0.5 * w.norm())
        .min_by(|&a, &b| off(a).total_cmp(&off(b)))
}

/// The mirror of `h` among `hyps` ([`mirror_index`]), or `h` with `Ω` negated.
fn mirror_hypothesis(hyps: &[Hypothesis], h: &Hypothesis) -> Hypothesis {
    let w = h.x.fixed_rows::<3>(0).into_owned();
    mirror_index(hyps, &w).map_or_else(
        || Hypothesis {
            x: join(&-w, &h.x.fixed_rows::<3>(3).into_owned()),
            p: h.p,
            what: format!("{} (negated)", h.what),
        },
        |k| hyps[k].clone(),
    )
}

/// `h` with the sign of its `Ω` nearer to `reference`'s.
fn aligned(h: &Hypothesis, reference: &Hypothesis) -> Hypothesis {
    let (w, wr) = (h.x.fixed_rows::<3>(0), reference.x.fixed_rows::<3>(0));
    let mut h = h.clone();
    if (w + wr).norm() < (w - wr).norm() {
        for i in 0..3 {
            h.x[i] = -h.x[i];
        }
        h.what = format!("{} (negated)", h.what);
    }
    h
}

/// The sign, the jerk density and the noise variance chosen for one start pair.
struct Selected {
    q: f64,
    lambda: f64,
    choice: String,
    idx: usize,
    kept: Option<Kept>,
    /// The sign margin (half the difference of `−2 log L`) and the samples it was measured on.
    margin: Option<(f64, usize)>,
    /// `−2 log L` of the chosen run over the tuning window (NaN with `--jerk`).
    total: f64,
}

/// What the tuning of a window holds while it selects, for each start pair it is given, the
/// sign, the jerk density and the noise variance ([`Tuning::select`]).
struct Tuning<'a> {
    /// The tuning window and its first [`SHORT_SAMPLES`].
    window: &'a [Sample],
    short: &'a [Sample],
    /// The time unit of the scaled state (the first step).
    tau: f64,
    /// `tr(GᵀG)/3`, which with `τ` turns a jerk-to-noise ratio into `q` ([`Tuning::q_of`]).
    s_a: f64,
    /// The noise variance per unit when the layout gives the noise (`Some(1)`), else `None`.
    fixed: Option<f64>,
    known: bool,
}

impl Tuning<'_> {
    /// The jerk density of `log10` ratio `e`.
    fn q_of(&self, e: f64) -> f64 {
        10f64.powf(e) / (self.tau * self.s_a)
    }

    /// The sign, the jerk density and the noise variance for a start pair.
    fn select(&self, setup: &mut Setup, pair: &[Hypothesis]) -> Selected {
        let (window, short, tau, fixed, known) =
            (self.window, self.short, self.tau, self.fixed, self.known);
        let q_of = |e: f64| self.q_of(e);
        // The sign margin (half the difference of −2 log L) and the samples it was measured on.
        let mut margin: Option<(f64, usize)> = None;
        // The jerk density and the noise variance.
        let (q, lambda, choice, idx, kept, total) = if let Some(qa) = setup.opts.jerk {
            let (lambda, idx) = if known && pair.len() == 1 {
                (1.0, 0)
            } else if known {
                let scores: Vec<f64> = pair
                    .iter()
                    .map(|h| score(setup, window, h, tau, qa, fixed).0)
                    .collect();
                let idx = argmin(&scores);
                if scores.len() == 2 {
                    margin = Some((0.5 * (scores[1 - idx] - scores[idx]), window.len()));
                }
                (1.0, idx)
            } else {
                // q fixed in absolute units: λ by fixed-point iteration of the concentrated
                // estimate at q̃ = q/λ; the sign from the short window when it is clear there.
                let mut lambda = 1e-4;
                let mut idx = 0;
                let mut cand: Vec<usize> = (0..pair.len()).collect();
                let mut over = short;
                for it in 0..5 {
                    let res: Vec<(usize, f64, f64)> = cand
                        .iter()
                        .map(|&k| {
                            let (s, l) = score(setup, over, &pair[k], tau, qa / lambda, None);
                            (k, s, l)
                        })
                        .collect();
                    let b = res
                        .iter()
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .expect("a hypothesis");
                    idx = b.0;
                    lambda = b.2;
                    if res.len() == 2 {
                        let other = res.iter().find(|r| r.0 != idx).expect("two");
                        margin = Some((0.5 * (other.1 - b.1), over.len()));
                    }
                    if it == 0 {
                        if margin.is_none_or(|m| m.0 >= SIGN_SETTLED) {
                            cand = vec![idx];
                        }
                        over = window;
                    }
                }
                (lambda, idx)
            };
            (
                qa / lambda,
                lambda,
                "given (--jerk)".to_string(),
                idx,
                None,
                f64::NAN,
            )
        } else {
            // The coarse grid on the short window with both signs; then, on the whole window, a
            // walk in steps of one decade from the short window's optimum to a local minimum and
            // one parabolic step (for the winner alone when the short window settled the sign).
            let mut cache = Cache::default();
            // Scores not yet known, computed together (on two threads when there are two). The
            // runs over the whole window are kept with their steps (the best one so far).
            let prefetch =
                |setup: &mut Setup, cache: &mut Cache, jobs: &[(usize, f64)], over: &[Sample]| {
                    let todo: Vec<(usize, f64)> = jobs
                        .iter()
                        .copied()
                        .filter(|&(k, e)| cache.get(k, e, over.len()).is_none())
                        .collect();
                    let keep = over.len() == window.len();
                    // The short window's runs of a pair are traced for `joined_margin`.
                    let trace = pair.len() == 2 && over.len() == short.len();
                    let got = scores(setup, &todo, &|setup, k, e| {
                        score_traced(setup, over, &pair[k], tau, q_of(e), fixed, keep, trace)
                    });
                    for (&(k, e), (s, l, kept, points)) in todo.iter().zip(got) {
                        cache.add(k, e, over.len(), s, l, kept);
                        if let Some(points) = points {
                            cache.traces.push((k, e, points));
                        }
                    }
                };
            let grid_jobs: Vec<(usize, f64)> = GRID
                .iter()
                .flat_map(|&e| (0..pair.len()).map(move |k| (k, e)))
                .collect();
            prefetch(setup, &mut cache, &grid_jobs, short);
            let eval = |setup: &mut Setup,
                        cache: &mut Cache,
                        k: usize,
                        e: f64,
                        over: &[Sample]|
             -> (f64, f64) {
                if let Some(c) = cache.get(k, e, over.len()) {
                    return c;
                }
                let keep = over.len() == window.len();
                let (s, l, kept, _) =
                    score_traced(setup, over, &pair[k], tau, q_of(e), fixed, keep, false);
                cache.add(k, e, over.len(), s, l, kept);
                (s, l)
            };
            let mut best = (f64::INFINITY, GRID[0], 0usize);
            for &(k, e) in &grid_jobs {
                let (s, _) = eval(setup, &mut cache, k, e, short);
                if s < best.0 {
                    best = (s, e, k);
                }
            }
            let (e1, mut k1) = (best.1, best.2);
            if pair.len() == 2 {
                let other = eval(setup, &mut cache, 1 - k1, e1, short).0;
                margin = Some((0.5 * (other - best.0), short.len()));
                // Where the two runs joined, only the samples before count.
                let lambda = cache.get(k1, e1, short.len()).map_or(f64::NAN, |c| c.1);
                if let (Some(a), Some(b)) = (cache.trace(k1, e1), cache.trace(1 - k1, e1))
                    && let Some((m, over)) = joined_margin(a, b, lambda)
                {
                    if m < 0.0 {
                        k1 = 1 - k1;
                    }
                    margin = Some((m.abs(), over));
                }
            }
            let cands: Vec<usize> = if margin.is_some_and(|m| m.0 < SIGN_SETTLED) {
                vec![0, 1]
            } else {
                vec![k1]
            };
            let (lo, hi) = (GRID[0], GRID[GRID.len() - 1]);
            let mut results: Vec<(usize, f64, f64, f64)> = Vec::new(); // (hyp, e, s, λ)
            // The first points of every walk, computed together.
            let first: Vec<(usize, f64)> = cands
                .iter()
                .flat_map(|&k| {
                    [e1, e1 - 1.0, e1 + 1.0]
                        .into_iter()
                        .filter(|e| (lo..=hi).contains(e))
                        .map(move |e| (k, e))
                })
                .collect();
            prefetch(setup, &mut cache, &first, window);
            for &k in &cands {
                let mut pts: Vec<(f64, f64, f64)> = Vec::new(); // (e, s, λ), sorted by e
                let mut at = |setup: &mut Setup, e: f64, pts: &mut Vec<(f64, f64, f64)>| {
                    if pts.iter().any(|p| p.0 == e) {
                        return;
                    }
                    let (s, l) = eval(setup, &mut cache, k, e, window);
                    pts.push((e, s, l));
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                };
                for e in [e1, e1 - 1.0, e1 + 1.0] {
                    if (lo..=hi).contains(&e) {
                        at(setup, e, &mut pts);
                    }
                }
                loop {
                    let b = (0..pts.len())
                        .min_by(|&i, &j| pts[i].1.total_cmp(&pts[j].1))
                        .expect("evaluated");
                    let e = pts[b].0;
                    if b == 0 && e > lo {
                        at(setup, (e - 1.0).max(lo), &mut pts);
                    } else if b + 1 == pts.len() && e < hi {
                        at(setup, (e + 1.0).min(hi), &mut pts);
                    } else {
                        // A parabola through the minimum and its neighbours.
                        if b > 0 && b + 1 < pts.len() {
                            let (a, m0, c) = (pts[b - 1], pts[b], pts[b + 1]);
                            let (da, dc) = (a.0 - m0.0, c.0 - m0.0);
                            let (fa, fc) = (a.1 - m0.1, c.1 - m0.1);
                            // Vertex of the parabola through (da, fa), (0, 0), (dc, fc).
                            let den = fa * dc - fc * da;
                            if den.abs() > 0.0 {
                                let v = 0.5 * (fa * dc * dc - fc * da * da) / den;
                                let v = m0.0 + v.clamp(da, dc);
                                if (v - m0.0).abs() > 0.05
                                    && (v - a.0).abs() > 0.05
                                    && (c.0 - v).abs() > 0.05
                                {
                                    at(setup, v, &mut pts);
                                }
                            }
                        }
                        break;
                    }
                }
                let b = pts
                    .iter()
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .expect("evaluated");
                results.push((k, b.0, b.1, b.2));
            }
            let best = *results
                .iter()
                .min_by(|a, b| a.2.total_cmp(&b.2))
                .expect("a candidate");
            if results.len() == 2 {
                let other = results.iter().find(|r| r.0 != best.0).expect("two");
                margin = Some((0.5 * (other.2 - best.2), window.len()));
            }
            let e_best = best.1;
            let edge = if e_best <= lo || e_best >= hi {
                " (at the edge of the grid)"
            } else {
                ""
            };
            (
                q_of(e_best),
                best.3,
                format!(
                    "the maximum of the innovation likelihood over log10 of q·τ·tr(GᵀG)/3 in \
                     [{lo}, {hi}] at {e_best:.2}{edge} (coarse grid on the first {} samples, \
                     refined on the first {})",
                    short.len(),
                    window.len()
                ),
                best.0,
                cache.take_kept(best.0, e_best),
                best.2,
            )
        };
        Selected {
            q,
            lambda,
            choice,
            idx,
            kept,
            margin,
            total,
        }
    }
}

fn tune(setup: &mut Setup, window: &[Sample]) -> Result<Tuned, ReconError> {
    let name = setup.name;
    let tau = if window.len() > 1 {
        window[1].t - window[0].t
    } else {
        1e-3
    };
    let hyps = setup.hypotheses(window);
    if hyps.is_empty() {
        return Err(ReconError::NotConverged {
            solver: name.into(),
            t: window[0].t,
            reason: "no start: the first sample has no real per-sample solution".into(),
        });
    }
    let m = setup.model.equations();
    let s_a = setup
        .model
        .g()
        .iter()
        .map(|g| g.norm_squared())
        .sum::<f64>()
        / 3.0;
    let known = setup.model.known_noise();
    let fixed = if known { Some(1.0) } else { None };
    setup.lambda_bound = if known { None } else { noise_bound(window) };
    let mut lines = Vec::new();
    let short = &window[..window.len().min(SHORT_SAMPLES)];
    let tuning = Tuning {
        window,
        short,
        tau,
        s_a,
        fixed,
        known,
    };
    // Several hypotheses (more than one pair of branches, or the batch minima for N = 7, 8):
    // keep the best pair by runs over the short window at three ratios.
    let mut pair: Vec<Hypothesis> = hyps.clone();
    // The best start of the other pairs, when its log-likelihood margin is small.
    let mut rival: Option<Hypothesis> = None;
    if hyps.len() > 2 {
        let best_of: Vec<f64> = hyps
            .iter()
            .map(|h| {
                [-3.0, 0.0, 3.0]
                    .into_iter()
                    .map(|e| score(setup, short, h, tau, tuning.q_of(e), fixed).0)
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let kb = argmin(&best_of);
        let h = hyps[kb].clone();
        let w = h.x.fixed_rows::<3>(0).into_owned();
        let km = mirror_index(&hyps, &w);
        let mirror = mirror_hypothesis(&hyps, &h);
        let kr = (0..hyps.len())
            .filter(|&k| k != kb && Some(k) != km && best_of[k].is_finite())
            .min_by(|&a, &b| best_of[a].total_cmp(&best_of[b]));
        let mut said = String::new();
        if let Some(kr) = kr {
            let margin = 0.5 * (best_of[kr] - best_of[kb]);
            let wr = hyps[kr].x.fixed_rows::<3>(0).into_owned();
            said = format!(
                ", over ±({:.4}, {:.4}, {:.4}) rad/s (log-likelihood margin {margin:.2} at three coarse ratios)",
                wr.x, wr.y, wr.z
            );
            if margin < SIGN_SETTLED {
                rival = Some(hyps[kr].clone());
            }
        }
        lines.push(format!(
            "{name}: {} start hypotheses; the pair kept by the likelihood of a short run: \
             ±({:.4}, {:.4}, {:.4}) rad/s{said}",
            hyps.len(),
            w.x,
            w.y,
            w.z
        ));
        pair = vec![h, mirror];
    }
    let mut sel = tuning.select(setup, &pair);
    // A rival pair the coarse ratios did not rule out is run at the chosen q: the likelihood
    // there, not at the coarse ratios, decides between the pairs (on the N = 9 record of
    // `StartAmbiguity` the rival, the motion, was 247 better at the chosen q, 0.02 worse at
    // the coarse ones); it is taken when its own selection scores better over the window, and
    // the pair it displaced is then the rival at the new q.
    let mut ambiguity = rival
        .as_ref()
        .and_then(|r| start_ambiguity(setup, short, &pair[sel.idx], r, tau, sel.q, fixed));
    if sel.total.is_finite()
        && let Some(a) = ambiguity.as_ref().filter(|a| a.margin < 0.0)
    {
        let r = aligned(
            rival.as_ref().expect("an ambiguity has a rival"),
            &pair[sel.idx],
        );
        debug_assert_eq!(r.x.fixed_rows::<3>(0).into_owned(), a.other);
        let rpair = vec![r.clone(), mirror_hypothesis(&hyps, &r)];
        let other = tuning.select(setup, &rpair);
        if other.total < sel.total {
            lines.push(format!(
                "{name}: the pair ±({:.4}, {:.4}, {:.4}) rad/s taken instead: over the tuning \
                 window at its chosen q its −2 log L is {:.2} below the first pair's",
                r.x[0],
                r.x[1],
                r.x[2],
                sel.total - other.total
            ));
            let displaced = pair[sel.idx].clone();
            pair = rpair;
            sel = other;
            ambiguity =
                start_ambiguity(setup, short, &pair[sel.idx], &displaced, tau, sel.q, fixed);
        }
    }
    let Selected {
        q,
        lambda,
        choice,
        idx,
        kept,
        margin,
        total,
    } = sel;
    // The noise level of the bulk of the samples when a minority the process model does not
    // fit (steps and pulses of Ω̇) inflates the likelihood's mean: only with q chosen here and
    // the noise not given (q is per unit variance, so the estimates do not change: the gate
    // and the reported 1-σ do).
    let ml_lambda = lambda;
    let bulk = (!known && setup.opts.jerk.is_none())
        .then(|| kept.as_ref().and_then(|k| bulk_lambda(&k.steps, m)))
        .flatten()
        .filter(|b| BULK_FACTOR * b < lambda);
    let lambda = bulk.unwrap_or(lambda);
    lines.push(format!(
        "{name}: jerk spectral density q = {:.3e} rad²/s⁵, {choice}",
        q * lambda
    ));
    if known {
        lines.push(format!(
            "{name}: noise weights from the given per-sensor noise levels"
        ));
    } else {
        lines.push(format!(
            "{name}: noise σ = {:.4e} m/s² (every sensor alike), estimated by maximum likelihood \
             from the innovations{} (no --noise-sigma, no noise column in the layout)",
            lambda.sqrt(),
            match setup.lambda_bound {
                _ if bulk.is_some() => format!(
                    " of the bulk of the samples: the median innovation's (the mean gives {:.4e} \
                     m/s², more than {BULK_FACTOR} times the median's variance: samples the \
                     process model does not fit, such as steps of Ω̇, inflate it)",
                    ml_lambda.sqrt()
                ),
                Some(b) if lambda >= b => format!(
                    ", at its bound of {:.4e} m/s² from the record's fourth differences (the \
                     chosen q does not explain the data to the noise level)",
                    b.sqrt()
                ),
                Some(b) => format!(
                    ", below its bound of {:.4e} m/s² from the record's fourth differences",
                    b.sqrt()
                ),
                None => String::new(),
            }
        ));
    }
    if let Some((margin, over)) = margin {
        lines.push(format!(
            "{name}: sign: started from {}; kept over its mirror by a log-likelihood margin of \
             {margin:.1} on the first {over} samples{}",
            pair[idx].what,
            if margin < 5.0 {
                " (small: the sign is uncertain; give --initial-rate)"
            } else {
                ""
            }
        ));
    } else {
        lines.push(format!("{name}: started from {}", pair[idx].what));
    }
    if let Some(a) = &ambiguity {
        lines.push(format!(
            "{name}: the start is ambiguous: a run from the other pair of per-sample branches, \
             ±({:.4}, {:.4}, {:.4}) rad/s, is within a log-likelihood margin of {:.2} of the \
             kept one's at the chosen q (below {SIGN_SETTLED}); {}; the 1-σ of Ω include the \
             other run until then (weight {:.3})",
            a.other.x,
            a.other.y,
            a.other.z,
            a.margin,
            match a.agree_from {
                Some(t) => format!(
                    "the runs from the two agree from t = {t} s on ({} samples before it)",
                    a.deltas.len()
                ),
                None => format!(
                    "the runs from the two do not agree within the first {} samples",
                    short.len()
                ),
            },
            a.weight()
        ));
    }
    let _ = m;
    Ok(Tuned {
        hyp: pair[idx].clone(),
        tau,
        q,
        lambda,
        lines,
        kept,
        ambiguity,
        score: total,
        score_lambda: ml_lambda,
    })
}

/// The runs from the kept start `kept` and from the rival start `rival` (its sign aligned
/// with the kept one's) over `window` at the chosen `q` (per unit noise variance; the
/// variance `fixed` or concentrated, as in the tuning): `None` when the rival's run is worse by
/// [`SIGN_SETTLED`] or more, else where the two agree and how far apart they are before that.
#[allow(clippy::too_many_arguments)]
fn start_ambiguity(
    setup: &mut Setup,
    window: &[Sample],
    kept: &Hypothesis,
    rival: &Hypothesis,
    tau: f64,
    q: f64,
    fixed: Option<f64>,
) -> Option<StartAmbiguity> {
    let rival = aligned(rival, kept);
    let track = |setup: &mut Setup, h: &Hypothesis| -> (f64, Vec<(f64, Vec3)>) {
        let (s, _, run, _) = score_traced(setup, window, h, tau, q, fixed, true, false);
        let x = run.map_or_else(Vec::new, |k| {
            k.steps
                .iter()
                .map(|s| (s.t, Vec3::new(s.x[0], s.x[1], s.x[2])))
                .collect()
        });
        (s, x)
    };
    let ((sa, a), (sb, b)) = (track(setup, kept), track(setup, &rival));
    let margin = 0.5 * (sb - sa);
    // A NaN margin (a failed run) is no evidence of ambiguity.
    if margin.is_nan() || margin >= SIGN_SETTLED {
        return None;
    }
    let deltas: Vec<(f64, Vec3)> = a.iter().zip(&b).map(|(x, y)| (x.0, y.1 - x.1)).collect();
    // The last sample where the runs differ beyond the "exact" of the noise-free solvers.
    let last = a
        .iter()
        .zip(&deltas)
        .rposition(|(x, d)| d.1.norm().is_nan() || d.1.norm() > 1e-6 * x.1.norm().max(1.0));
    let (agree_from, deltas) = match last {
        None => (window.first().map(|s| s.t), Vec::new()),
        Some(k) if k + 1 < deltas.len() => (Some(deltas[k + 1].0), deltas[..=k].to_vec()),
        Some(_) => (None, deltas),
    };
    Some(StartAmbiguity {
        margin,
        other: rival.x.fixed_rows::<3>(0).into_owned(),
        agree_from,
        deltas,
    })
}

/// The tuning's scores by `(hypothesis, log10 ratio, samples)`, and the best run over the
/// whole window kept so far with its score, hypothesis and ratio.
#[derive(Default)]
struct Cache {
    scores: Vec<(usize, f64, usize, f64, f64)>,
    kept: Option<(f64, usize, f64, Kept)>,
    /// The traced runs over the short window by `(hypothesis, log10 ratio)`.
    traces: Vec<(usize, f64, Vec<TracePoint>)>,
}

impl Cache {
    /// The score and noise variance of a run, if known.
    fn get(&self, k: usize, e: f64, len: usize) -> Option<(f64, f64)> {
        self.scores
            .iter()
            .find(|c| c.0 == k && c.1 == e && c.2 == len)
            .map(|c| (c.3, c.4))
    }

    fn add(&mut self, k: usize, e: f64, len: usize, s: f64, l: f64, kept: Option<Kept>) {
        self.scores.push((k, e, len, s, l));
        if let Some(run) = kept
            && self.kept.as_ref().is_none_or(|b| s < b.0)
        {
            self.kept = Some((s, k, e, run));
        }
    }

    /// The traced run of hypothesis `k` at ratio `e` over the short window, if traced.
    fn trace(&self, k: usize, e: f64) -> Option<&[TracePoint]> {
        self.traces
            .iter()
            .find(|c| c.0 == k && c.1 == e)
            .map(|c| c.2.as_slice())
    }

    /// The kept run of hypothesis `k` at ratio `e`, if it is the one kept.
    fn take_kept(&mut self, k: usize, e: f64) -> Option<Kept> {
        match self.kept.take() {
            Some((_, kk, ee, run)) if kk == k && ee == e => Some(run),
            _ => None,
        }
    }
}

fn argmin(v: &[f64]) -> usize {
    v.iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(k, _)| k)
}

/// The shared machinery of the two estimators: the tuning window, the chosen run.
#[derive(Debug)]
struct Engine {
    setup: Setup,
    window_len: usize,
    /// The tuning window when not everything is given (`window_len` is 2 when it is).
    full_window: usize,
    /// A given initial rate that the first samples contradicted: the rate, the sample and
    /// the time of the re-acquisition (reported with the tuning that replaced it).
    dropped: Option<(Vec3, usize, f64)>,
    window: Vec<Sample>,
    run: Option<(Runner, Tuned)>,
    reduced: Reduced,
    rejected: usize,
    /// The driver reported a gap before the next sample.
    gap: bool,
    /// The noise variance of the per-sample fit (`exact`), once started, where it exists.
    fit_lambda: Option<f64>,
    /// The median output size (`exact::output_size`) of the samples `fit_lambda` was
    /// measured on, on noise-free outputs; 0 otherwise (`λ_fit` then the same for every
    /// sample).
    fit_size: f64,
    /// Whether rule 4 (`exact`) acts: only on noise-free outputs (`fit_lambda` below
    /// `exact::NOISE_FREE_RATIO` of the filter's variance).
    fit_settles: bool,
    /// Outputs set to their sample's own fit (`exact`).
    settled: std::cell::Cell<usize>,
    /// A direction of `Ω` the outputs do not see beyond what `Ω̇` absorbs
    /// (`exact::rate_line`), found at the start where rule 4 acts: samples near it have lines
    /// of exact fits.
    rate_line: Option<Vec3>,
}

/// The output next to a sample in the order the outputs are made (the one before for the
/// filter, the one after for the smoother's backward pass): time, `Ω`, `Ω̇`.
type Neighbour = (f64, Vec3, Vec3);

/// Where the engine hands each processed sample, with its projected outputs.
type Emit<'a> = dyn FnMut(&Step, &[f64]) -> Result<(), ReconError> + 'a;

/// One processed sample as the estimators keep it.
#[derive(Clone, Copy, Debug)]
struct Step {
    t: f64,
    x: Vec6,
    p: Mat6,
    d: Vec3,
    flag: u8,
    nis: f64,
}

impl Engine {
    fn new(
        name: &'static str,
        layout: &Layout,
        opts: &KalmanOptions,
        window_len: usize,
    ) -> Result<Self, ReconError> {
        let setup = Setup::new(name, layout, opts)?;
        // With q, the noise and the start all given nothing is chosen from the data: two
        // samples (for the time unit) are enough to start.
        let given = opts.jerk.is_some()
            && setup.model.known_noise()
            && (opts.initial_rate.is_some() || opts.prior.is_some());
        let full_window = window_len;
        let window_len = if given { 2 } else { window_len };
        let reduced = setup.model.reduce(&vec![0.0; layout.len()]);
        Ok(Self {
            setup,
            window_len,
            full_window,
            dropped: None,
            window: Vec::new(),
            run: None,
            reduced,
            rejected: 0,
            gap: false,
            fit_lambda: None,
            fit_size: 0.0,
            fit_settles: false,
            settled: std::cell::Cell::new(0),
            rate_line: None,
        })
    }

    /// Takes a sample; calls `emit` for every sample processed by the chosen run.
    fn push(&mut self, t: f64, y: &[f64], emit: &mut Emit<'_>) -> Result<(), ReconError> {
        if self.run.is_none() {
            let red = self.setup.model.reduce(y);
            self.window.push(Sample {
                t,
                y: y.to_vec(),
                red,
                gap: std::mem::take(&mut self.gap),
            });
            if self.window.len() >= self.window_len {
                self.start(emit)?;
            }
            return Ok(());
        }
        self.setup.model.reduce_into(y, &mut self.reduced);
        let (run, _) = self.run.as_mut().expect("checked");
        let gap = std::mem::take(&mut self.gap);
        let (flag, cost) = run.step(&mut self.setup, t, y, &self.reduced.z, gap);
        let step = make_step(run, t, self.reduced.d, flag, cost);
        if flag == 1 {
            self.rejected += 1;
        }
        emit(&step, &self.reduced.z)
    }

    /// Tunes on the window and replays it through the chosen run. A given initial rate that
    /// the first samples contradict (the chosen run forced to re-acquire, by a runaway or a
    /// run of rejected samples, within the first [`REJECT_RUN`] samples: a rate off by far
    /// more than its 1e-3 relative prior; a time gap there says nothing of the rate) is
    /// dropped, and the record started as if none had been given (the sign then decided by
    /// the likelihood; where everything else was given too and the window was two samples,
    /// after collecting the full window first), with a line in the report; otherwise, and in
    /// every step before the check, the same as without it.
    fn start(&mut self, emit: &mut Emit<'_>) -> Result<(), ReconError> {
        if self.window.is_empty() {
            return Ok(());
        }
        // From `push` (the window full), not from `finish` (the record shorter than it).
        let from_push = self.window.len() >= self.window_len;
        let window = std::mem::take(&mut self.window);
        let (mut run, mut tuned, mut steps) = self.tuned_run(&window)?;
        let contradicted = run.forced.filter(|f| f.0 <= REJECT_RUN);
        if let (None, Some(w), Some((k, t))) = (
            &self.setup.opts.prior,
            self.setup.opts.initial_rate,
            contradicted,
        ) {
            self.setup.opts.initial_rate = None;
            self.dropped = Some((w, k, t));
            if from_push && window.len() < self.full_window {
                self.window = window;
                self.window_len = self.full_window;
                return Ok(());
            }
            (run, tuned, steps) = self.tuned_run(&window)?;
        }
        if let Some((w, k, t)) = self.dropped.take() {
            tuned.lines.insert(
                0,
                format!(
                    "{}: the given initial rate ({}, {}, {}) rad/s does not fit the first \
                     samples (the track started from it was re-acquired at sample {k}, t = {t} \
                     s): started without it",
                    self.setup.name, w.x, w.y, w.z
                ),
            );
        }
        debug_assert_eq!(steps.len(), window.len());
        let m = self.setup.model.equations();
        let accepted: Vec<usize> = (0..steps.len()).filter(|&k| steps[k].flag == 0).collect();
        let every = accepted.len().div_ceil(exact::FIT_SAMPLES).max(1);
        self.fit_lambda = exact::fit_lambda(
            &run.core.sc,
            m,
            tuned.lambda,
            accepted
                .iter()
                .step_by(every)
                .map(|&k| (window[k].red.z.as_slice(), steps[k].x)),
        );
        let mut sizes: Vec<f64> = accepted
            .iter()
            .step_by(every)
            .map(|&k| exact::output_size(&window[k].red.z, &window[k].red.d))
            .collect();
        // Only noise-free outputs (the fit's noise far below the filter's) have a noise that
        // scales with the outputs: under noise the scaling would hand small samples to their
        // own, noisier, fit (it did: smooth N = 10 went from 1.6e-4 to 9.7e-4 of the CRB).
        // Six equations: the filtered states' residuals did not show noise-free outputs; the
        // likelihood may (`vanishing_noise`).
        let mut by_likelihood = false;
        let untested = m == 6 && self.fit_lambda.is_none();
        let line = if untested {
            exact::rate_line(&run.core.sc)
        } else {
            None
        };
        if let Some(v) = line {
            tuned.lines.push(format!(
                "{}: the outputs are not tested for noise by their likelihood: rates along \
                 ({:.4}, {:.4}, {:.4}) are not seen by the outputs beyond what Ω̇ absorbs, so \
                 a sample near that line has a line of exact fits, not one",
                self.setup.name, v.x, v.y, v.z
            ));
        }
        if untested
            && line.is_none()
            && let Some((lambda0, margin)) = self.vanishing_noise(&window, &steps, &run, &tuned)
        {
            self.fit_lambda = Some(lambda0);
            by_likelihood = true;
            tuned.lines.push(format!(
                "{}: the outputs are taken as noise-free: with six equations every sample fits \
                 some state exactly, noisy or not, and in the limit of vanishing noise (each \
                 sample at its exact fit nearest the filtered state, the jerk density at its \
                 maximum) the log-likelihood of the tuning window is {margin:.1} above the \
                 tuned model's",
                self.setup.name
            ));
        }
        let noise_free = by_likelihood
            || self
                .fit_lambda
                .is_some_and(|lf| lf <= exact::NOISE_FREE_RATIO * tuned.lambda);
        self.fit_settles = noise_free;
        // The rate line matters where rule 4 acts (`output`); found above where it was tested
        // for (a line there, or none that let the likelihood decide).
        self.rate_line = match (noise_free, untested) {
            (false, _) => None,
            (true, true) => line,
            (true, false) => exact::rate_line(&run.core.sc),
        };
        self.fit_size = if sizes.is_empty() || !noise_free {
            0.0
        } else {
            let mid = sizes.len() / 2;
            *sizes.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        for (s, w) in steps.iter().zip(&window) {
            if s.flag == 1 {
                self.rejected += 1;
            }
            emit(s, &w.red.z)?;
        }
        self.run = Some((run, tuned));
        Ok(())
    }

    /// With six equations (N = 9), whether the outputs of `window` are noise-free by their
    /// likelihood: `Some((λ₀, margin))` (the rounding level of the outputs and the
    /// log-likelihood margin) when every sample has an exact fit near its filtered state in
    /// `steps` (`exact::exact_fit`; else among the sample's per-sample branches) and the
    /// window's `−2 log L` in the limit of vanishing noise (`exact::vanishing_noise_score`) is
    /// below the tuned model's, both given the first sample (the tuning's start prior is in
    /// units of the noise and has no such limit).
    ///
    /// Why: a sample's residual cannot tell noise-free outputs from noisy ones when six
    /// equations fit any state near a branch, and on noise-free outputs of a motion the
    /// white-jerk model does not describe (the paper's blocks of `Ω̇` sampled at 1 s) the
    /// tuning's `λ` is the model's misfit, 10⁻⁸–10⁻⁵ (m/s²)², which the filtered states' residuals
    /// share. The limit `λ → 0` is the boundary of the tuning's grid, where the iterated
    /// filter's Laplace approximation does not reach: there its updates from a prediction an
    /// unknown step of `Ω̇` away land off the fits. Noisy outputs fail either test: 1–16 % of
    /// their samples have no real exact fit near the state (the fit's minimum leaves a
    /// residual; σ = 10⁻² m/s² on the paper's motion at 1 s to 10 ms), and where
    /// all have one the fits scatter by the noise and the jerk they imply costs more than the
    /// noise the tuned model allows.
    fn vanishing_noise(
        &mut self,
        window: &[Sample],
        steps: &[Step],
        run: &Runner,
        tuned: &Tuned,
    ) -> Option<(f64, f64)> {
        if !tuned.score.is_finite() || window.len() < 2 || window.len() != steps.len() {
            return None;
        }
        let sc = &run.core.sc;
        let tau = tuned.tau;
        let zz: f64 = window
            .iter()
            .map(|w| w.red.z.iter().map(|v| v * v).sum::<f64>())
            .sum();
        let lambda0 =
            (exact::ROUNDING_FLOOR * zz / (6 * window.len()) as f64).max(f64::MIN_POSITIVE);
        let mut fits = Vec::with_capacity(window.len());
        for (w, s) in window.iter().zip(steps) {
            let z = w.red.z.as_slice();
            let fit = exact::exact_fit(sc, z, &s.x, lambda0).or_else(|| {
                // A filtered state far from the sample's fits (after a step of Ω̇): the
                // exact branch nearest it in Ω.
                let br = self.setup.branches.as_mut()?;
                let ws = Vec3::new(s.x[0], s.x[1], s.x[2]);
                br.all(&w.y, &[ws, -ws], 0.0, false)
                    .into_iter()
                    .filter_map(|(wb, bb, _)| {
                        let xb = join(&wb, &bb).component_mul(&scale(tau));
                        exact::exact_fit(sc, z, &xb, lambda0)
                    })
                    .min_by(|a, b| {
                        let d = |x: &Vec6| (Vec3::new(x[0], x[1], x[2]) - ws).norm();
                        d(&a.0).total_cmp(&d(&b.0))
                    })
            })?;
            fits.push((w.t, fit.0, fit.1));
        }
        let limit = exact::vanishing_noise_score(tau, lambda0, &fits)?;
        // The tuned model's score given the first sample: its score over the window less the
        // first sample's alone, at the same noise variance.
        let first = score(
            &mut self.setup,
            &window[..1],
            &tuned.hyp,
            tau,
            tuned.q,
            Some(tuned.score_lambda),
        )
        .0;
        let tuned_score = tuned.score - first;
        (limit < tuned_score).then_some((lambda0, 0.5 * (tuned_score - limit)))
    }

    /// The tuning on `window` and the chosen run over it with its steps (the tuning's own
    /// run when it is the replay's, `Kept`).
    fn tuned_run(&mut self, window: &[Sample]) -> Result<(Runner, Tuned, Vec<Step>), ReconError> {
        let mut tuned = tune(&mut self.setup, window)?;
        if let Some(kept) = tuned.kept.take().filter(|k| k.is_the_replay(tuned.lambda)) {
            let mut run = kept.runner;
            run.core.fix_noise(tuned.lambda);
            return Ok((run, tuned, kept.steps));
        }
        let fixed = Some(tuned.lambda);
        let mut run = Runner::new(
            &self.setup,
            &tuned.hyp,
            window[0].t,
            tuned.tau,
            tuned.q,
            fixed,
        );
        let mut steps = Vec::with_capacity(window.len());
        for s in window {
            let (flag, cost) = run.step(&mut self.setup, s.t, &s.y, &s.red.z, s.gap);
            steps.push(make_step(&run, s.t, s.red.d, flag, cost));
        }
        Ok((run, tuned, steps))
    }

    fn finish(&mut self, emit: &mut Emit<'_>) -> Result<(), ReconError> {
        if self.run.is_none() {
            self.start(emit)?;
        }
        Ok(())
    }

    fn lambda(&self) -> f64 {
        self.run.as_ref().map_or(1.0, |r| r.1.lambda)
    }

    fn ambiguity(&self) -> Option<&StartAmbiguity> {
        self.run.as_ref().and_then(|r| r.1.ambiguity.as_ref())
    }

    /// The output of the (filtered or smoothed) state `x`, `p` of the sample with projected
    /// outputs `z` (the sample's own fit when it settles it: module `exact`, flag 3).
    #[allow(clippy::too_many_arguments)]
    fn output(
        &self,
        t: f64,
        x: &Vec6,
        p: &Mat6,
        d: &Vec3,
        z: &[f64],
        flag: u8,
        nis: f64,
        neighbour: Option<&Neighbour>,
    ) -> Output {
        let tau = self.run.as_ref().map_or(1.0, |r| r.1.tau);
        let lambda = self.lambda();
        let settled = match (&self.run, self.fit_lambda) {
            (Some((run, _)), Some(lf)) if flag != 1 && self.fit_settles => {
                let m = self.setup.model.equations();
                let size = exact::output_size(z, d);
                let lf = exact::sample_lambda(lf, self.fit_size, size, m);
                let sc = &run.core.sc;
                // The fit in place, or the estimate itself where it fits its sample already
                // (at the top of the tuning's grid the filter's updates reach exact fits, not
                // always the motion's), checked against the neighbour's track; not where
                // fits lie on lines (a rate line), which the trapezoid does not decide.
                let (fit, base) = match exact::rule(sc, z, x, lf) {
                    exact::Rule::Settled(xs) => (Some(xs), Some(xs)),
                    exact::Rule::Fits => (None, Some(*x)),
                    exact::Rule::Kept => (None, None),
                };
                match (base, neighbour.filter(|_| self.rate_line.is_none())) {
                    (Some(b), Some(nb)) => {
                        let nb_x = join(&nb.1, &(nb.2 * tau));
                        let other =
                            exact::nearer_the_neighbour(sc, z, &b, lf, (nb.0 - t) / tau, &nb_x);
                        if other == b { fit } else { Some(other) }
                    }
                    _ => fit,
                }
            }
            _ => None,
        };
        // A re-acquisition or a followed step keeps its flag 2 (the RTS recursion was cut
        // there); an update set to its sample's own fit is flagged 3.
        let (x, flag) = match &settled {
            Some(xs) => {
                self.settled.set(self.settled.get() + 1);
                (xs, if flag == 2 { 2 } else { 3 })
            }
            None => (x, flag),
        };
        let w = Vec3::new(x[0], x[1], x[2]);
        let b = Vec3::new(x[3], x[4], x[5]) / tau;
        let motion: Motion = self.setup.model.motion(d, &w, &b);
        let mut diag = [0.0; MAX_DIAG];
        // The rival start's run as a mixture component (`StartAmbiguity`).
        let (wr, dr) = match self.run.as_ref().and_then(|r| r.1.ambiguity.as_ref()) {
            Some(a) => (a.weight(), a.delta_at(t)),
            None => (0.0, Vec3::zeros()),
        };
        for i in 0..3 {
            diag[i] = (p[(i, i)] * lambda + wr * dr[i] * dr[i]).max(0.0).sqrt();
            diag[3 + i] = (p[(i + 3, i + 3)] * lambda).max(0.0).sqrt() / tau;
        }
        diag[6] = nis / (lambda * self.setup.model.equations() as f64);
        diag[7] = f64::from(flag);
        Output { t, motion, diag }
    }

    fn report(&self) -> Vec<String> {
        let name = self.setup.name;
        let Some((run, tuned)) = &self.run else {
            return Vec::new();
        };
        let mut lines = tuned.lines.clone();
        let c = run.counts;
        lines.push(format!(
            "{name}: {} re-acquisitions ({} after time gaps, {} after {REJECT_RUN} rejected \
             samples in a row, {} after a runaway, {} at a rejected sample that fits a step of \
             Ω̇){}; {} rejected by the innovation gate",
            c.total(),
            c.gaps,
            c.rejected_runs,
            c.runaways,
            c.jumps,
            if self.setup.branches.is_some() {
                ", each from the per-sample branch nearest the prediction"
            } else {
                ", each by widening the covariance to the start's (below 9 independent \
                 sensors there are no per-sample branches)"
            },
            match self.rejected {
                1 => "1 sample".to_string(),
                k => format!("{k} samples"),
            }
        ));
        if let (Some(lf), false) = (self.fit_lambda, self.fit_settles) {
            lines.push(format!(
                "{name}: noise of the per-sample least-squares fit σ = {:.4e} m/s²{}, not \
                 below {:.0e} of the filter's (no estimate is set to its sample's own fit, which \
                 is done only on noise-free outputs)",
                lf.sqrt(),
                if self.setup.model.known_noise() {
                    " in units of the given noise"
                } else {
                    ""
                },
                exact::NOISE_FREE_RATIO.sqrt()
            ));
        } else if let Some(lf) = self.fit_lambda {
            let k = self.settled.get();
            lines.push(format!(
                "{name}: {k} estimate{} set to {} own least-squares fit (the estimate \
                 contradicted the sample beyond the noise of the per-sample fit, σ = {:.4e} \
                 m/s²{})",
                if k == 1 { "" } else { "s" },
                if k == 1 {
                    "its sample's"
                } else {
                    "their samples'"
                },
                lf.sqrt(),
                if self.setup.model.known_noise() {
                    " in units of the given noise"
                } else {
                    ""
                }
            ));
        }
        lines
    }
}

fn make_step(run: &Runner, t: f64, d: Vec3, flag: u8, cost: f64) -> Step {
    Step {
        t,
        x: run.core.x,
        p: run.core.p,
        d,
        flag,
        nis: if cost.is_finite() { cost } else { f64::MAX },
    }
}

/// The causal iterated EKF (`filter`): each estimate uses the samples up to its own. Holds
/// back the first [`TUNING_SAMPLES_FILTER`] samples to choose `q` and the start, then emits
/// every sample as it arrives; constant memory.
#[derive(Debug)]
pub struct Filter {
    engine: Engine,
    steps: Vec<Step>,
    /// The projected outputs of `steps`, one after another.
    zs: Vec<f64>,
    /// The last output made.
    last: Option<Neighbour>,
}

impl Filter {
    /// Sets up `layout`.
    pub fn new(layout: &Layout, opts: &KalmanOptions) -> Result<Self, ReconError> {
        Ok(Self {
            engine: Engine::new("filter", layout, opts, TUNING_SAMPLES_FILTER)?,
            steps: Vec::new(),
            zs: Vec::new(),
            last: None,
        })
    }
}

impl Filter {
    /// The start hypothesis the likelihood did not rule out, once started.
    pub fn start_ambiguity(&self) -> Option<&StartAmbiguity> {
        self.engine.ambiguity()
    }

    /// Runs one stage of the engine (its push or its finish) and puts the outputs of the steps
    /// it releases onto `out`, in buffers kept from one call to the next.
    fn stage(
        &mut self,
        out: &mut Vec<Output>,
        stage: impl FnOnce(&mut Engine, &mut Emit<'_>) -> Result<(), ReconError>,
    ) -> Result<(), ReconError> {
        let (mut steps, mut zs) = (
            std::mem::take(&mut self.steps),
            std::mem::take(&mut self.zs),
        );
        steps.clear();
        zs.clear();
        let r = stage(&mut self.engine, &mut |s, z| {
            steps.push(*s);
            zs.extend_from_slice(z);
            Ok(())
        });
        self.emit(&steps, &zs, out);
        (self.steps, self.zs) = (steps, zs);
        r
    }

    /// The outputs of `steps` (projected outputs `zs`, one after another) onto `out`.
    fn emit(&mut self, steps: &[Step], zs: &[f64], out: &mut Vec<Output>) {
        // m = N − 3 ≥ 3: `Setup::new` refuses fewer than 6 sensors.
        let m = self.engine.setup.model.equations();
        for (s, z) in steps.iter().zip(zs.chunks_exact(m)) {
            let o = self
                .engine
                .output(s.t, &s.x, &s.p, &s.d, z, s.flag, s.nis, self.last.as_ref());
            self.last = Some((o.t, o.motion.ang_rate, o.motion.ang_accel));
            out.push(o);
        }
    }
}

impl Estimator for Filter {
    fn name(&self) -> &str {
        "filter"
    }

    fn columns(&self) -> &[&'static str] {
        &COLUMNS
    }

    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        self.stage(out, |engine, emit| engine.push(t, y, emit))
    }

    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        self.stage(out, |engine, emit| engine.finish(emit))
    }

    fn report(&self) -> Vec<String> {
        self.engine.report()
    }

    fn gap(&mut self, _previous: f64, _t: f64) -> bool {
        // Re-acquired at the next sample (from the per-sample branch nearest the prediction
        // for N ≥ 9, by widening the covariance otherwise); the RTS recursion is cut there.
        self.engine.gap = true;
        true
    }
}

/// Width of a forward record: t, x (6), P (21), d (3), flag, nis.
const FWD: usize = 33;
/// Width of an output record: t, motion (9), diag (8).
const OUT: usize = 18;

fn pack(s: &Step, rec: &mut [f64; FWD]) {
    rec[0] = s.t;
    rec[1..7].copy_from_slice(s.x.as_slice());
    let mut k = 7;
    for i in 0..6 {
        for j in i..6 {
            rec[k] = s.p[(i, j)];
            k += 1;
        }
    }
    rec[28..31].copy_from_slice(s.d.as_slice());
    rec[31] = f64::from(s.flag);
    rec[32] = s.nis;
}

fn unpack(rec: &[f64]) -> Step {
    let mut p = Mat6::zeros();
    let mut k = 7;
    for i in 0..6 {
        for j in i..6 {
            p[(i, j)] = rec[k];
            p[(j, i)] = rec[k];
            k += 1;
        }
    }
    Step {
        t: rec[0],
        x: Vec6::from_column_slice(&rec[1..7]),
        p,
        d: Vec3::new(rec[28], rec[29], rec[30]),
        flag: rec[31] as u8,
        nis: rec[32],
    }
}

/// The Rauch–Tung–Striebel smoother over the whole record (`smoother`): the forward filter's
/// states are kept (spilled to a temporary file beyond 2²⁰ samples) and every estimate is
/// emitted by [`Estimator::finish`] (or [`Smoother::finish_with`] in chunks).
#[derive(Debug)]
pub struct Smoother {
    engine: Engine,
    forward: Store,
    /// The projected outputs of the forward records, for the sample's own fit (module
    /// `exact`; N ≥ 10 only, where it exists), kept and spilled alike.
    zs: Option<Store>,
    /// The gains computed ahead on a second thread (`None` before the first job, without a
    /// second core or with `serial`, and once the record spilled).
    ahead: Option<Ahead>,
    /// Whether the worker is not to be (re)started: no second core, `serial`, or spilled.
    ahead_off: bool,
}

impl Smoother {
    /// Sets up `layout`.
    pub fn new(layout: &Layout, opts: &KalmanOptions) -> Result<Self, ReconError> {
        let engine = Engine::new("smoother", layout, opts, TUNING_SAMPLES_SMOOTHER)?;
        let m = engine.setup.model.equations();
        Ok(Self {
            engine,
            forward: Store::new(FWD),
            zs: (m >= 6).then(|| Store::new(m)),
            ahead: None,
            ahead_off: opts.serial
                || !std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2),
        })
    }

    /// The start hypothesis the likelihood did not rule out, once started.
    pub fn start_ambiguity(&self) -> Option<&StartAmbiguity> {
        self.engine.ambiguity()
    }

    /// Ends the record and hands the smoothed estimates to `sink` in time order, in chunks
    /// (memory stays bounded however long the record).
    pub fn finish_with(
        &mut self,
        sink: &mut dyn FnMut(&[Output]) -> Result<(), ReconError>,
    ) -> Result<(), ReconError> {
        self.end_forward()?;
        self.finish_ended(sink)
    }

    /// [`Smoother::finish_with`] after the forward pass.
    fn finish_ended(
        &mut self,
        sink: &mut dyn FnMut(&[Output]) -> Result<(), ReconError>,
    ) -> Result<(), ReconError> {
        if self.forward.in_memory() {
            // Short enough to be held: each forward record is overwritten by its smoothed
            // output as the backward pass leaves it (no second copy of the record), then the
            // outputs are handed out oldest first, in chunks.
            self.backward_in_place()?;
            let forward = &self.forward;
            let mut chunk: Vec<Output> = Vec::with_capacity(CHUNK);
            for b in 0..forward.blocks() {
                for r in forward.block(b).chunks_exact(FWD) {
                    chunk.push(output_record(r));
                    if chunk.len() == CHUNK {
                        sink(&chunk)?;
                        chunk.clear();
                    }
                }
            }
            if !chunk.is_empty() {
                sink(&chunk)?;
            }
            self.forward.clear();
            return Ok(());
        }
        // Backward pass, newest first; the smoothed outputs go to `rev` newest first.
        let mut rev = Store::new(OUT);
        let mut orec = [0.0; OUT];
        self.backward(&mut |_, o| {
            pack_output(o, &mut orec);
            rev.push(&orec)
        })?;
        let mut buf = Vec::new();
        let mut end = rev.len();
        let mut chunk: Vec<Output> = Vec::with_capacity(CHUNK);
        while end > 0 {
            let start = end.saturating_sub(CHUNK);
            rev.read(start, end, &mut buf)?;
            chunk.clear();
            chunk.extend(buf.chunks_exact(OUT).rev().map(output_record));
            sink(&chunk)?;
            end = start;
        }
        Ok(())
    }

    /// Runs the forward pass to the end of the record (tuning first when the record was
    /// shorter than the tuning window).
    fn end_forward(&mut self) -> Result<(), ReconError> {
        let (forward, zs) = (&mut self.forward, &mut self.zs);
        let mut rec = [0.0; FWD];
        self.engine.finish(&mut |s, z| {
            pack(s, &mut rec);
            if let Some(zs) = zs {
                zs.push(z)?;
            }
            forward.push(&rec)
        })?;
        if let Some(a) = &mut self.ahead {
            a.close();
        }
        Ok(())
    }

    /// Hands the jobs `jobs` the forward pass filled to the worker (started at the first),
    /// while the whole record is in memory; drops the worker once it spilled.
    fn hand_ahead(&mut self, jobs: std::ops::Range<usize>) {
        if !self.forward.in_memory() {
            self.ahead = None;
            self.ahead_off = true;
        }
        let tuned = self.engine.run.as_ref().map(|r| (r.1.tau, r.1.q));
        if let (false, Some((tau, q))) = (self.ahead_off, tuned) {
            if self.ahead.is_none() {
                self.ahead = Ahead::start();
                self.ahead_off = self.ahead.is_none();
            }
            if let Some(a) = &mut self.ahead {
                for j in jobs.start..jobs.end.min(ahead::MAX_JOBS) {
                    let (b, off) = (j * JOB / CHUNK, j * JOB % CHUNK);
                    a.send(
                        j,
                        &self.forward.block(b)[off * FWD..(off + JOB) * FWD],
                        tau,
                        q,
                    );
                }
            }
        }
    }

    /// The RTS pass over the forward records, newest first: `emit(k, output)` for the sample
    /// of index `k`. Reads the in-memory records in place; the forward records are dropped
    /// afterwards.
    fn backward(
        &mut self,
        emit: &mut dyn FnMut(usize, &Output) -> Result<(), ReconError>,
    ) -> Result<(), ReconError> {
        let n = self.forward.len();
        if n == 0 {
            return Ok(());
        }
        let engine = &self.engine;
        let (tau, q) = engine
            .run
            .as_ref()
            .map(|r| (r.1.tau, r.1.q))
            .expect("started by end_forward");
        let mut back = Backward::default();
        let mut k = n;
        let mut gains = Gains::new(self.ahead.as_mut());
        let m = self
            .zs
            .as_ref()
            .map_or(0, |_| engine.setup.model.equations());
        let mut process = |r: &[f64], z: &[f64]| -> Result<(), ReconError> {
            k -= 1;
            let o = smooth_record(engine, tau, q, r, z, &mut back, gains.at(k));
            emit(k, &o)
        };
        let (forward, zs) = (&mut self.forward, &mut self.zs);
        if forward.in_memory() {
            for b in (0..forward.blocks()).rev() {
                let zb = zs.as_ref().map_or(&[][..], |zs| zs.block(b));
                let records = forward.block(b).chunks_exact(FWD);
                for (i, r) in records.enumerate().rev() {
                    process(r, zb.get(i * m..(i + 1) * m).unwrap_or(&[]))?;
                }
            }
        } else {
            let (mut buf, mut zbuf) = (Vec::new(), Vec::new());
            let mut end = n;
            while end > 0 {
                let start = end.saturating_sub(CHUNK);
                forward.read(start, end, &mut buf)?;
                if let Some(zs) = zs.as_mut() {
                    zs.read(start, end, &mut zbuf)?;
                }
                for (i, r) in buf.chunks_exact(FWD).enumerate().rev() {
                    process(r, zbuf.get(i * m..(i + 1) * m).unwrap_or(&[]))?;
                }
                end = start;
            }
        }
        forward.clear();
        if let Some(zs) = zs {
            zs.clear();
        }
        self.ahead = None;
        Ok(())
    }
}

impl Smoother {
    /// The backward pass over the in-memory forward records, each overwritten by its smoothed
    /// output ([`pack_output`] in its first [`OUT`] values).
    ///
    /// The whole pass comes before any estimate goes out, oldest first. Handing the pieces out
    /// as the pass completed them (newest first, so that a caller formats the newer ones while
    /// the older ones are smoothed) was slower end to end: the caller held all of the text until
    /// the first piece came, and wrote and synced it all at the end (bench-e2e default,
    /// 12 interleaved runs: 0.215 s on the disk and 0.167 s on tmpfs against 0.183 s and
    /// 0.162 s in time order).
    fn backward_in_place(&mut self) -> Result<(), ReconError> {
        let (tau, q) = self
            .engine
            .run
            .as_ref()
            .map(|r| (r.1.tau, r.1.q))
            .expect("started by end_forward");
        let engine = &self.engine;
        let forward = &mut self.forward;
        let m = self
            .zs
            .as_ref()
            .map_or(0, |_| engine.setup.model.equations());
        let mut gains = Gains::new(self.ahead.as_mut());
        let mut back = Backward::default();
        let mut block_start = forward.len();
        for b in (0..forward.blocks()).rev() {
            let zb = self.zs.as_ref().map_or(&[][..], |zs| zs.block(b));
            let block = forward.block_mut(b);
            let records = block.len() / FWD;
            block_start -= records;
            for (i, r) in block.chunks_exact_mut(FWD).enumerate().rev() {
                let g = gains.at(block_start + i);
                let z = zb.get(i * m..(i + 1) * m).unwrap_or(&[]);
                let o = smooth_record(engine, tau, q, r, z, &mut back, g);
                pack_output(&o, (&mut r[..OUT]).try_into().expect("OUT values"));
            }
        }
        if let Some(zs) = &mut self.zs {
            zs.clear();
        }
        debug_assert_eq!(block_start, 0);
        self.ahead = None;
        Ok(())
    }
}

/// The gains computed ahead, as the backward pass reaches their jobs (newest first).
struct Gains<'a> {
    ahead: Option<&'a mut Ahead>,
    /// The job of `gains`.
    job: usize,
    gains: Option<Vec<f64>>,
}

impl<'a> Gains<'a> {
    fn new(ahead: Option<&'a mut Ahead>) -> Self {
        Self {
            ahead,
            job: usize::MAX,
            gains: None,
        }
    }

    /// The gain of record `k` to `k + 1` if the worker computed it.
    #[inline]
    fn at(&mut self, k: usize) -> Option<Mat6> {
        let ahead = self.ahead.as_mut()?;
        let (j, i) = (k / JOB, k % JOB);
        if j != self.job {
            self.job = j;
            self.gains = ahead.take(j);
        }
        self.gains
            .as_ref()?
            .get(i * GAIN..(i + 1) * GAIN)
            .map(Mat6::from_column_slice)
    }
}

/// What the backward pass carries from a record to the one before it: the forward record
/// after it with its smoothed state and covariance, and its output.
#[derive(Default)]
struct Backward {
    next: Option<(Step, Vec6, Mat6)>,
    last: Option<Neighbour>,
}

/// The smoothed output of the forward record `r` given `back` (of the sample after it: `None`
/// at the end of the record), which it then replaces by its own.
fn smooth_record(
    engine: &Engine,
    tau: f64,
    q: f64,
    r: &[f64],
    z: &[f64],
    back: &mut Backward,
    gain: Option<Mat6>,
) -> Output {
    let Backward { next, last } = back;
    let cur = unpack(r);
    let (xs, ps) = match next {
        Some((nx, xs1, ps1)) if nx.flag != 2 => {
            let dt = nx.t - cur.t;
            match gain {
                // Computed ahead: the same function of the same records as `rts` computes.
                Some(g) => ahead::rts_apply(&cur, dt, tau, q, &g, xs1, ps1),
                None => rts(&cur, dt, tau, q, xs1, ps1),
            }
            .unwrap_or((cur.x, cur.p))
        }
        _ => (cur.x, cur.p),
    };
    let o = engine.output(cur.t, &xs, &ps, &cur.d, z, cur.flag, cur.nis, last.as_ref());
    *next = Some((cur, xs, ps));
    *last = Some((o.t, o.motion.ang_rate, o.motion.ang_accel));
    o
}

/// An output as a record of [`OUT`] values: t, the nine motion values, the eight diagnostics.
fn pack_output(o: &Output, rec: &mut [f64; OUT]) {
    rec[0] = o.t;
    rec[1..10].copy_from_slice(&o.motion.to_array());
    rec[10..].copy_from_slice(&o.diag[..OUT - 10]);
}

/// The output of a record written by [`pack_output`] (its first [`OUT`] values).
fn output_record(r: &[f64]) -> Output {
    let mut diag = [0.0; MAX_DIAG];
    diag[..OUT - 10].copy_from_slice(&r[10..OUT]);
    let arr: [f64; 9] = r[1..10].try_into().expect("nine values");
    Output {
        t: r[0],
        motion: Motion::from_array(&arr),
        diag,
    }
}

/// One RTS step: the smoothed `(x_s, P_s)` at `cur` from those at the next sample (its gain
/// and its application, [`ahead`]).
fn rts(cur: &Step, dt: f64, tau: f64, q: f64, xs1: &Vec6, ps1: &Mat6) -> Option<(Vec6, Mat6)> {
    let g = ahead::rts_gain(cur, dt, tau, q)?;
    ahead::rts_apply(cur, dt, tau, q, &g, xs1, ps1)
}

impl Estimator for Smoother {
    fn name(&self) -> &str {
        "smoother"
    }

    fn columns(&self) -> &[&'static str] {
        &COLUMNS
    }

    fn push(&mut self, t: f64, y: &[f64], _out: &mut Vec<Output>) -> Result<(), ReconError> {
        let (forward, zs) = (&mut self.forward, &mut self.zs);
        let before = forward.len() / JOB;
        let mut rec = [0.0; FWD];
        self.engine.push(t, y, &mut |s, z| {
            pack(s, &mut rec);
            if let Some(zs) = zs {
                zs.push(z)?;
            }
            forward.push(&rec)
        })?;
        // The jobs this sample's records completed (the tuning's end emits many at once).
        let after = self.forward.len() / JOB;
        if after > before {
            self.hand_ahead(before..after);
        }
        Ok(())
    }

    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        // Straight into `out`, newest first from its end (no intermediate copy).
        self.end_forward()?;
        let base = out.len();
        let blank = Output {
            t: 0.0,
            motion: Motion::from_array(&[0.0; 9]),
            diag: [0.0; MAX_DIAG],
        };
        out.resize(base + self.forward.len(), blank);
        self.backward(&mut |k, o| {
            out[base + k] = *o;
            Ok(())
        })
    }

    fn finish_into(&mut self, sink: &mut crate::sequence::Sink<'_>) -> Result<(), ReconError> {
        self.finish_with(sink)
    }

    fn report(&self) -> Vec<String> {
        self.engine.report()
    }

    fn gap(&mut self, _previous: f64, _t: f64) -> bool {
        // Re-acquired at the next sample (from the per-sample branch nearest the prediction
        // for N ≥ 9, by widening the covariance otherwise); the RTS recursion is cut there.
        self.engine.gap = true;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(z: impl Fn(usize) -> Vec<f64>, n: usize, dt: f64) -> Vec<Sample> {
        (0..n)
            .map(|k| Sample {
                t: k as f64 * dt,
                y: Vec::new(),
                red: Reduced {
                    z: z(k),
                    d: Vec3::zeros(),
                },
                gap: false,
            })
            .collect()
    }

    /// A noisy 500 Hz record (σ = 0.01 m/s², noise seed `noise`) of random sines (seed
    /// `seed`) on the random layout of `n` sensors (seed `layout_seed`), `shock` applied to
    /// its outputs, as a tuning window with its setup.
    fn noisy_window(
        n: usize,
        layout_seed: u64,
        samples: usize,
        seed: u64,
        noise: u64,
        shock: impl Fn(&mut [Vec<f64>]),
    ) -> (Setup, Vec<Sample>) {
        let layout = simgen::random_layout(n, 0.3, layout_seed);
        let opts = simgen::MotionOptions {
            samples,
            dt: 0.002,
            initial_rate: Vec3::new(1.0, -2.0, 0.5),
            seed,
            ..simgen::MotionOptions::default()
        };
        let p = simgen::MotionProfile::random_sines(seed, 3, 2.0, 10.0, 2.0);
        let rec = simgen::generate_motion(&p, &opts).unwrap();
        let mut ys = simgen::sensor_outputs(
            &layout,
            &rec.motion,
            simgen::SensorNoise::Gaussian { sigma: 0.01 },
            noise,
        );
        shock(&mut ys);
        let setup = Setup::new("smoother", &layout, &KalmanOptions::default()).unwrap();
        let window = rec
            .t
            .iter()
            .zip(&ys)
            .map(|(&t, y)| Sample {
                t,
                y: y.clone(),
                red: setup.model.reduce(y),
                gap: false,
            })
            .collect();
        (setup, window)
    }

    /// The bound of pure white noise is `BOUND_FACTOR` times its variance to within the
    /// median's scatter (6 000 correlated differences: a few per cent; 10 % allowed); a slow
    /// signal on top leaves it there; a shock on 3 % of the samples moves it by less than
    /// 15 % (the median of the rest shifts by about the shock's share); a gap is skipped; too
    /// few samples give none.
    #[test]
    fn the_noise_bound_is_the_noise_and_errs_upward() {
        use rand::{RngExt, SeedableRng};
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let sigma = 0.02;
        let noise: Vec<Vec<f64>> = (0..2000)
            .map(|_| {
                (0..3)
                    .map(|_| {
                        let (u, v): (f64, f64) = (r.random_range(1e-12..1.0), r.random());
                        sigma * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
                    })
                    .collect()
            })
            .collect();
        let lambda = sigma * sigma;
        let white = noise_bound(&samples(|k| noise[k].clone(), 2000, 1e-3)).unwrap();
        assert!(
            (white / (BOUND_FACTOR * lambda) - 1.0).abs() < 0.1,
            "{white:e}"
        );
        let slow = |k: usize| 5.0 * (k as f64 * 1e-3 * 3.0).sin();
        let with_motion = noise_bound(&samples(
            |k| noise[k].iter().map(|v| v + slow(k)).collect(),
            2000,
            1e-3,
        ))
        .unwrap();
        assert!((with_motion / white - 1.0).abs() < 0.01, "{with_motion:e}");
        let shocked = noise_bound(&samples(
            |k| {
                let hit = if (1000..1060).contains(&k) { 40.0 } else { 0.0 };
                noise[k]
                    .iter()
                    .map(|v| v + hit * (k as f64).sin())
                    .collect()
            },
            2000,
            1e-3,
        ))
        .unwrap();
        assert!(shocked >= white && shocked < 1.15 * white, "{shocked:e}");
        let mut gapped = samples(|k| noise[k].clone(), 2000, 1e-3);
        for s in &mut gapped[1000..] {
            s.t += 5.0;
            s.red.z.iter_mut().for_each(|v| *v += 1e3);
        }
        let g = noise_bound(&gapped).unwrap();
        assert!((g / white - 1.0).abs() < 0.02, "{g:e}");
        assert!(noise_bound(&samples(|k| noise[k].clone(), 10, 1e-3)).is_none());
    }

    /// `joined_margin` counts the samples up to the join and nothing after it: a run that
    /// follows the other's state from sample 3 on and loses the track later (sample 10 on,
    /// cost 1000 a sample) is judged by samples 0–3 alone; a crossing of two samples is no
    /// join; a join in the last samples of the window counts; a NaN cost gives no margin.
    #[test]
    fn the_sign_evidence_stops_where_the_runs_join() {
        let pt = |x: f64, cost: f64| TracePoint {
            x: Vec6::new(x, 0.5, 0.0, 0.0, 0.0, 0.0),
            p_rate: Mat3::identity() * 1e-6,
            var_accel: Vec3::repeat(1e-6),
            cost,
            logdet: 0.0,
        };
        let n = 20;
        let a: Vec<TracePoint> = (0..n).map(|k| pt(1.0, (k + 1) as f64)).collect();
        let cum = |per: &dyn Fn(usize) -> f64| -> Vec<f64> {
            (0..n)
                .scan(0.0, |c, k| {
                    *c += per(k);
                    Some(*c)
                })
                .collect()
        };
        // Per-sample costs of b: 3 before the join, 1 after, 1000 from sample 10.
        let cb = cum(&|k| match k {
            0..3 => 3.0,
            3..10 => 1.0,
            _ => 1000.0,
        });
        let joins: Vec<TracePoint> = (0..n)
            .map(|k| pt(if k < 3 { -1.0 } else { 1.0 + 1e-3 }, cb[k]))
            .collect();
        // λ = 2: (3·3 + 1 − 4)/2 = 3, half of it 1.5, over samples 0–3.
        let (m, over) = joined_margin(&a, &joins, 2.0).expect("joined");
        assert!((m - 1.5).abs() < 1e-12 && over == 4, "{m} {over}");
        let (m, _) = joined_margin(&joins, &a, 2.0).expect("joined");
        assert!((m + 1.5).abs() < 1e-12, "{m}");
        let crossing: Vec<TracePoint> = (0..n)
            .map(|k| pt(if (5..7).contains(&k) { 1.0 } else { -1.0 }, cb[k]))
            .collect();
        assert!(joined_margin(&a, &crossing, 2.0).is_none());
        let late: Vec<TracePoint> = (0..n)
            .map(|k| pt(if k >= n - 2 { 1.0 } else { -1.0 }, cb[k]))
            .collect();
        let (_, over) = joined_margin(&a, &late, 2.0).expect("joined at the end");
        assert_eq!(over, n - 1);
        let mut nan = joins.clone();
        nan[3].cost = f64::NAN;
        assert!(joined_margin(&a, &nan, 2.0).is_none());
        // A mirror (`Ω` reversed, `Ω̇` alike) is no join however loosely `Ω̇` is known: the
        // test is on `Ω`'s own covariance (a bound by the whole covariance's trace joined the
        // pair at the first sample of a 12-sensor record and sent every such record to the
        // refinement of both signs).
        let loose = |x: f64| TracePoint {
            var_accel: Vec3::repeat(1e6),
            ..pt(x, 0.0)
        };
        let (l, m): (Vec<TracePoint>, Vec<TracePoint>) =
            (0..n).map(|_| (loose(1.0), loose(-1.0))).unzip();
        assert!(joined_margin(&l, &m, 2.0).is_none());
    }

    /// The tuning's scores computed together (split over two threads on a machine with two
    /// cores) are bit for bit the scores computed one after the other on the one setup, on a
    /// noisy record with shocks that make the runs gate and re-acquire (the per-sample
    /// branches are used, so their scratch space is exercised on both copies).
    #[test]
    fn scores_together_equal_scores_one_by_one() {
        let (mut setup, window) = noisy_window(10, 77, 400, 5, 9, |ys| {
            for k in [100, 101, 102, 103, 250] {
                for v in ys[k].iter_mut() {
                    *v += 50.0;
                }
            }
        });
        let hyps = setup.hypotheses(&window);
        assert!(!hyps.is_empty());
        let q_of = |e: f64| 10f64.powf(e);
        let jobs: Vec<(usize, f64)> = (0..hyps.len())
            .flat_map(|k| [-6.0, -2.0, 0.0, 2.0, 5.0].map(|e| (k, e)))
            .collect();
        let together = scores(&mut setup, &jobs, &|setup, k, e| {
            let (s, l, kept, _) =
                score_traced(setup, &window, &hyps[k], 0.002, q_of(e), None, false, false);
            (s, l, kept)
        });
        let one_by_one: Vec<(f64, f64)> = jobs
            .iter()
            .map(|&(k, e)| score(&mut setup, &window, &hyps[k], 0.002, q_of(e), None))
            .collect();
        assert_eq!(together.len(), jobs.len());
        for (a, b) in together.iter().zip(&one_by_one) {
            assert_eq!(a.0.to_bits(), b.0.to_bits());
            assert_eq!(a.1.to_bits(), b.1.to_bits());
        }
    }

    /// The tuning's kept run is the chosen run's replay of the window, step for step and bit
    /// for bit, exactly when `Kept::is_the_replay` says so: on a noisy record without shocks
    /// (the replay is skipped), and not with shocks in the window that the two runs gate
    /// differently (the window is replayed).
    #[test]
    fn the_kept_tuning_run_is_the_replay() {
        let mut taken = 0;
        for shocks in [false, true] {
            let (mut setup, window) = noisy_window(12, 41, 1500, 6, 4, |ys| {
                if shocks {
                    for k in [10, 11, 400, 900] {
                        ys[k][3] += 0.3;
                    }
                }
            });
            let tuned = tune(&mut setup, &window).unwrap();
            let kept = tuned.kept.clone().expect("a run over the whole window");
            let mut run = Runner::new(
                &setup,
                &tuned.hyp,
                window[0].t,
                tuned.tau,
                tuned.q,
                Some(tuned.lambda),
            );
            let replay: Vec<Step> = window
                .iter()
                .map(|s| {
                    let (flag, cost) = run.step(&mut setup, s.t, &s.y, &s.red.z, s.gap);
                    make_step(&run, s.t, s.red.d, flag, cost)
                })
                .collect();
            let same = kept.steps.len() == replay.len()
                && kept.steps.iter().zip(&replay).all(|(a, b)| {
                    let mut pa = vec![a.t, a.nis, f64::from(a.flag)];
                    let mut pb = vec![b.t, b.nis, f64::from(b.flag)];
                    pa.extend(a.x.iter().chain(a.p.iter()).chain(a.d.iter()));
                    pb.extend(b.x.iter().chain(b.p.iter()).chain(b.d.iter()));
                    pa.iter().zip(&pb).all(|(u, v)| u.to_bits() == v.to_bits())
                });
            // Both ways: where the check fails, the replay is indeed another run (here the
            // two shocks the tuning run gated at its running variance pass the fixed one's
            // gate, or the other way round).
            assert_eq!(kept.is_the_replay(tuned.lambda), same, "shocks {shocks}");
            taken += usize::from(same);
            if shocks {
                assert!(
                    kept.steps.iter().any(|s| s.flag == 1),
                    "the shocks are gated"
                );
            } else {
                assert!(same, "no shock: the replay is skipped");
            }
        }
        assert_eq!(taken, 1);
    }
}
