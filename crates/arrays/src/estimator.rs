//! The timing-aware reconstruction of a whole record, and its [`Estimator`].
//!
//! 1. `Ω`, `Ω̇` per sample by the **default estimator** of `engine` on the calibrated layout
//!    (`engine::build(None, ..)`: the RTS smoother of `recon::kalman` for `N ≥ 7`), no timing.
//!    The smoother decides the sign of `Ω` by likelihood from the dynamics: `Ω̇` is measured
//!    linearly (it does not change sign with `Ω`), and only one of `±Ω` integrates it.
//!    Another estimator may be named ([`RecordOptions::estimator`]); a per-sample one gets the
//!    older sign rule ([`signs_from_dynamics`]).
//! 2. The offsets: from the units' clocks (beat and period of the layout, phases tracked on
//!    this record from the accelerometers) or from a given table. Two trackers: the window
//!    patterns of module `timing` (blocks of [`TRACK_BLOCK`] samples, [`TRACKS`] times) and
//!    the least squares with differenced rates of module `clocks`; by default
//!    ([`Tracker::Auto`]) both run, step 3 runs on each one's offsets, and the lower total
//!    projected cost is kept ([`Record::tracked`] says which).
//! 3. Every sample solved again per sample with its offsets (module `timing`; without offsets
//!    `recon::ml`'s model) from the step-1 `Ω`, twice with offsets (the second pass with the
//!    first pass's `Ω̇` in the second-order term), and given the step-1 sign (the projected
//!    cost is even in `Ω`). Without offsets a refinement that moves `Ω` by more than
//!    [`BRANCH_JUMP`]`·|Ω|` has jumped to another branch and the step-1 estimate is kept; with
//!    offsets the refinement is kept (the no-timing step-1 estimate is itself that far off on
//!    real records; [`RecordOptions::branch_fallback`] for the older rule), and the signs are
//!    decided again by the continuity of the refined estimates with the step-1 sign as a
//!    prior ([`signs_by_continuity`]). This is the result by default: the sign from the
//!    dynamics, the value from the full per-sample model. It also gives the timing terms
//!    `δ_u (s_j·σ̇_L + c_j·Ω̈) + δ_u·2ΩᵀM_jΩ̇` of every axis.
//! 4. With [`RecordOptions::smoothed`] the step-1 estimator runs again on the data
//!    with those timing terms subtracted, and its output is the result (the smoother then uses
//!    all `N − 6` projected equations and the dynamics; the per-sample timing solve of step 3
//!    leaves `N − 12`).
//!
//! Outputs are emitted at `finish` (the phase tracks need the whole record).

use kinematics::{Motion, Vec3};
use recon::sequence::{Estimator, MAX_DIAG, Output};
use recon::{Options, ReconError};

use crate::ArrayError;
use crate::layout::{ArrayLayout, ClockModel};
use crate::timing::{ArrayModel, PhaseTrack, offsets_at, solve_sample};

/// Phase tracks of a record's clocks by default ([`RecordOptions::tracks`]).
pub const TRACKS: usize = 2;
/// Host samples per block of a record's phase tracking by default ([`RecordOptions::block`]):
/// 24 s at 62.5 Hz. The phases of the MIMU4444BT drift slowly, and a longer block averages
/// more windows: on exp_1.bin's calibration part (t = 495–545.6 s, the layout and clocks of
/// `calibrate-array`) the median error of the fast samples is 0.748 rad/s with blocks of 250,
/// 0.671 / 0.607 / 0.642 / 0.641 with 1000 / 1500 / 2000 / 3000 (`report-mimu --gap-study`);
/// chosen there, not on the held-out part.
pub const TRACK_BLOCK: usize = 1500;
/// Below this `|Ω|` (rad/s) the sign of a segment is decided anew.
pub const SIGN_FLOOR: f64 = 1.0;
/// A per-sample refinement that moves `Ω` by more than this fraction of `|Ω|` (at least
/// [`SIGN_FLOOR`]) has left the step-1 estimate's branch.
pub const BRANCH_JUMP: f64 = 0.5;
/// A link between samples is ambiguous when the nearer of `±Ω_n` to the prediction is at least
/// this fraction of the farther's distance.
pub const SIGN_MARGIN: f64 = 0.6;

/// Where the per-sample offsets come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Timing {
    /// No offsets (the `ml` model).
    None,
    /// Clocks per unit; phases tracked on the record.
    Clocks(Vec<ClockModel>),
    /// A table: times and one offset per unit (s) per row, interpolated linearly. The offsets
    /// are taken relative to the units' mean instant, as the clocks' are: each interpolated
    /// row's mean over the units is removed (`timing::common_offset`), so `Ω` belongs to the time stamp
    /// (a common offset would move every unit, and so the estimate, off its stamp).
    Table(Vec<f64>, Vec<Vec<f64>>),
}

/// The route that tracks the clocks' phases on a record.
///
/// The two routes fail in opposite places. The window patterns of module `timing` work on the
/// MIMU4444BT recording, where the differenced rates are useless (its hand motion has content
/// above the 31-Hz Nyquist frequency), and fail on smooth simulated motion: from the true
/// clocks they leave 0.3 ms RMS offset errors there and a mean projected cost of 347 against
/// 9.0 with the differences (noise level 9; seed 1 of `sim::clock_draw`, docs/real-data.md).
/// Both track the same model, so the data decide: [`Tracker::Auto`] runs both and keeps the
/// reconstruction with the lower total projected cost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Tracker {
    /// Both routes; the lower total projected cost of the reconstruction wins.
    #[default]
    Auto,
    /// The window patterns of module `timing` (twice, module doc).
    Windows,
    /// The least-squares route of module `clocks` (rates by central differences).
    Differences,
}

impl Tracker {
    /// The routes this choice runs, in the order their costs are reported.
    pub fn routes(self) -> &'static [Tracker] {
        match self {
            Tracker::Auto => &[Tracker::Windows, Tracker::Differences],
            Tracker::Windows => &[Tracker::Windows],
            Tracker::Differences => &[Tracker::Differences],
        }
    }

    /// The route's name in notes and tables.
    pub fn name(self) -> &'static str {
        match self {
            Tracker::Auto => "auto",
            Tracker::Windows => "window patterns",
            Tracker::Differences => "differenced rates",
        }
    }
}

/// Options of [`reconstruct_record`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordOptions {
    /// `Ω` at the first sample (rad/s): fixes the sign of the first segment.
    pub initial_rate: Option<Vec3>,
    /// Per-sensor noise (m/s²), overriding the layout's.
    pub noise: Option<Vec<f64>>,
    /// The estimator of step 1 by its `engine` name; `None`: `engine`'s default.
    pub estimator: Option<String>,
    /// Jerk density for a recursive estimator, rad²/s⁵; `None`: from the fast samples
    /// ([`tune_recursive`]).
    pub jerk: Option<f64>,
    /// The result is the step-1 estimator's own output (on the timing-corrected data, step 4,
    /// when there are offsets) instead of the per-sample solve with the step-1 sign (step 3).
    pub smoothed: bool,
    /// How the clocks' phases are tracked ([`Tracker`]; default: both routes, the better
    /// kept).
    pub tracker: Tracker,
    /// Track the phases once (on the no-timing `Ω`) instead of twice (the second time on the
    /// timing-aware `Ω` of the first track).
    pub single_track: bool,
    /// How many times the phases are tracked, each on the timing-aware `Ω` of the previous
    /// track (`None`: [`TRACKS`]; `single_track` means one).
    pub tracks: Option<usize>,
    /// Host samples per block of the phase tracking (`None`: [`TRACK_BLOCK`]).
    pub block: Option<usize>,
    /// Keep the step-1 estimate where the per-sample refinement moves `Ω` by more than
    /// [`BRANCH_JUMP`]`·|Ω|` (the older rule). By default the refinement is kept: on the
    /// MIMU4444BT recording the step-1 estimate (no timing) is itself that far off on 6 % of
    /// the fast held-out samples, where the refinement is right (docs/real-data.md).
    pub branch_fallback: bool,
    /// Keep the step-1 sign per sample instead of deciding the signs anew from the
    /// continuity of the refined estimates ([`signs_by_continuity`]).
    pub step1_sign: bool,
    /// Do not solve again the samples that the dynamics of their neighbours contradict (their
    /// trapezoidal steps beyond [`RESTART_CHI2`], after step 3 of the module doc).
    pub no_restart: bool,
}

/// A reconstructed record.
#[derive(Clone, Debug)]
pub struct Record {
    /// Per sample.
    pub motion: Vec<Motion>,
    /// Projected cost per sample.
    pub cost: Vec<f64>,
    /// Offsets per sample and unit, s (empty without timing).
    pub offsets: Vec<Vec<f64>>,
    /// Phase tracks (with clocks).
    pub track: Option<PhaseTrack>,
    /// Segments whose sign was decided by the dynamics, and the flipped ones (per-sample
    /// estimators only).
    pub segments: (usize, usize),
    /// The noise scale and jerk density given to a recursive estimator (of its last run).
    pub tuning: Option<RecursiveTuning>,
    /// Samples whose per-sample refinement (step 3) jumped to another branch, where the
    /// step-1 estimate was kept.
    pub jumps: usize,
    /// With clocks: the tracking route used and, under [`Tracker::Auto`], the total
    /// projected cost of each route (window patterns, differenced rates).
    pub tracked: Option<(Tracker, Option<(f64, f64)>)>,
    /// The report of the step-1 estimator (module doc, step 1; `Estimator::report`: the
    /// smoother's start, tuning and re-acquisitions, a contradicted initial rate), one line
    /// each; empty for a per-sample estimator without one.
    pub first_report: Vec<String>,
}

/// `|Ω|` (rad/s) above which a sample is fast for [`tune_recursive`].
pub const TUNE_FAST: f64 = 5.0;
/// The quantile of the fast samples' cost per equation that sets the noise scale.
pub const TUNE_QUANTILE: f64 = 0.9;

/// What a recursive estimator is given on a real array (see [`tune_recursive`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecursiveTuning {
    /// Factor on the per-sensor noise.
    pub noise_factor: f64,
    /// Jerk spectral density `q`, rad²/s⁵ (`None`: the estimator's own choice).
    pub jerk: Option<f64>,
    /// Fast samples the two were taken from.
    pub fast: usize,
}

/// The measurement noise and the jerk density of the recursive estimator on a real array.
///
/// On a real array the misfit of the model (timing, geometry) grows with the motion and
/// dominates the sensor noise while the array moves; the smoother's innovation gate, set for
/// the sensor noise, then rejects most moving samples. So the noise is scaled to the misfit of
/// the per-sample solution on the fast samples (`|Ω| >` [`TUNE_FAST`]): the factor² is the
/// [`TUNE_QUANTILE`] quantile of their projected cost per equation (`N − 6`; 1 for a record
/// the model fits to its noise). The jerk density is taken from the same samples, not from the
/// start of the record (a calibration record starts still): under the process model `Ω̇` is a
/// random walk, `E|ΔΩ̇|² = 3 q Δt`, so `q = mean |ΔΩ̇|²/(3Δt)` over consecutive fast samples
/// (the per-sample `Ω̇` noise adds to it, which errs on the side of trusting the data).
/// Without fast samples: factor 1 and `jerk` (or the smoother's own choice when `None`).
pub fn tune_recursive(
    model: &ArrayModel,
    p: &[Vec<f64>],
    t: &[f64],
    omega: &[Vec3],
    ang_accel: &[Vec3],
    jerk: Option<f64>,
) -> RecursiveTuning {
    let m = (model.len() - 6) as f64;
    let mut costs = Vec::new();
    let (mut sq, mut cnt) = (0.0, 0usize);
    for i in 0..t.len() {
        if omega[i].norm() <= TUNE_FAST {
            continue;
        }
        costs.push(model.projected_cost(&p[i], &omega[i]) / m);
        if i > 0 && omega[i - 1].norm() > TUNE_FAST {
            let dt = t[i] - t[i - 1];
            sq += (ang_accel[i] - ang_accel[i - 1]).norm_squared() / (3.0 * dt);
            cnt += 1;
        }
    }
    let factor = crate::evaluate::quantile(&costs, TUNE_QUANTILE);
    let noise_factor = if factor.is_finite() {
        factor.max(1.0).sqrt()
    } else {
        1.0
    };
    // Each axis adds q Δt to E|ΔΩ̇|².
    let q = if cnt > 0 { sq / cnt as f64 } else { 0.0 };
    RecursiveTuning {
        noise_factor,
        jerk: jerk.or((q > 0.0 && q.is_finite()).then_some(q)),
        fast: costs.len(),
    }
}

/// The name of the step-1 estimator for `a` when none is named: `engine`'s default.
pub fn default_estimator(a: &ArrayLayout) -> &'static str {
    engine::default_name(&a.layout)
}

/// The host period: the median step of the time stamps (s; 1 with fewer than two).
pub fn host_step(t: &[f64]) -> f64 {
    if t.len() < 2 {
        return 1.0;
    }
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Host sample number of each time stamp: `(t − t₀)/Δt` with the median step.
pub fn host_index(t: &[f64]) -> Vec<f64> {
    if t.len() < 2 {
        return vec![0.0; t.len()];
    }
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(f64::total_cmp);
    let dt = d[d.len() / 2];
    t.iter().map(|x| (x - t[0]) / dt).collect()
}

/// Fixes the sign of `omega` per segment from the dynamics (module doc, step 2); returns
/// (segments, flipped).
pub fn signs_from_dynamics(
    t: &[f64],
    omega: &mut [Vec3],
    ang_accel: &[Vec3],
    initial: Option<Vec3>,
) -> (usize, usize) {
    let n = omega.len();
    // Link each sample to the previous one through the prediction Ω_{n−1} + Δt·(Ω̇_{n−1} +
    // Ω̇_n)/2 (Ω̇ does not change sign with Ω); a link is ambiguous when ±Ω_n are nearly as
    // far from the prediction, or |Ω_n| is below the floor.
    let mut cut = vec![true; n];
    for i in 1..n {
        let pred = omega[i - 1] + (ang_accel[i - 1] + ang_accel[i]) * (0.5 * (t[i] - t[i - 1]));
        let (dp, dm) = ((omega[i] - pred).norm(), (omega[i] + pred).norm());
        if dm < dp {
            omega[i] = -omega[i];
        }
        cut[i] = omega[i].norm() < SIGN_FLOOR
            || omega[i - 1].norm() < SIGN_FLOOR
            || dp.min(dm) > SIGN_MARGIN * dp.max(dm);
    }
    let (mut segments, mut flipped) = (0, 0);
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && !cut[end] {
            end += 1;
        }
        let flip = if start == 0
            && let Some(w0) = initial
        {
            omega[0].dot(&w0) < 0.0
        } else {
            let mut s = 0.0;
            for k in start.max(1)..end.min(n - 1) {
                let d = (omega[k + 1] - omega[k - 1]) / (t[k + 1] - t[k - 1]);
                s += d.dot(&ang_accel[k]);
            }
            s < 0.0
        };
        segments += 1;
        if flip {
            flipped += 1;
            for w in &mut omega[start..end] {
                *w = -*w;
            }
        }
        start = end;
    }
    (segments, flipped)
}

/// The cost (χ² units) of a sample's sign against the step-1 sign in
/// [`signs_by_continuity`]: the step-1 sign stands unless the dynamics of the refined
/// estimates disagree by more than about 3σ (`Δχ² = 10`).
pub const SIGN_PRIOR: f64 = 10.0;

/// The process-noise part of the sign decision: the jerk density `q` (rad²/s⁵) from the fast
/// samples' `Ω̇` (`q = mean |ΔΩ̇|²/(3Δt)`, as in [`tune_recursive`]), `None` without any.
fn jerk_density(t: &[f64], omega: &[Vec3], ang_accel: &[Vec3]) -> Option<f64> {
    let (mut sq, mut cnt) = (0.0, 0usize);
    for i in 1..t.len() {
        if omega[i].norm() > TUNE_FAST && omega[i - 1].norm() > TUNE_FAST {
            sq += (ang_accel[i] - ang_accel[i - 1]).norm_squared() / (3.0 * (t[i] - t[i - 1]));
            cnt += 1;
        }
    }
    let q = sq / cnt.max(1) as f64;
    (cnt > 0 && q > 0.0 && q.is_finite()).then_some(q)
}

/// Decides the sign of every sample of `omega` (per-sample estimates whose cost is even in
/// `Ω`, with their `Ω̇`, which does not change sign) from the continuity of the estimates, with
/// the signs of `prior` (the step-1 estimator's) as a prior; returns the samples flipped.
///
/// Exact minimum over the `2^n` sign choices `s_i` by dynamic programming along the record
/// (two states per sample) of
///
/// ```text
/// Σ_i SIGN_PRIOR·|cos(Ω_i, prior_i)|·[s_i Ω_i·prior_i < 0]
///   + Σ_i |s_iΩ_i − s_{i−1}Ω_{i−1} − Δt(Ω̇_{i−1} + Ω̇_i)/2|² / σ²:
/// ```
///
/// the trapezoidal step of a rate whose `Ω̇` is a random walk of density `q` errs by
/// `σ² = qΔt³/12` per axis, `q = mean |ΔΩ̇|²/(3Δt)` over the fast samples (as in
/// [`tune_recursive`]). Steps longer than twice the host period (gaps) carry no transition.
/// Where the estimates are slow their transitions decide little and the prior rules; a prior
/// at right angles to the estimate says nothing about its sign.
pub fn signs_by_continuity(
    t: &[f64],
    omega: &mut [Vec3],
    ang_accel: &[Vec3],
    prior: &[Vec3],
) -> usize {
    let n = omega.len();
    if n < 2 {
        return 0;
    }
    let Some(q) = jerk_density(t, omega, ang_accel) else {
        return 0;
    };
    let step = host_step(t);
    // The prior's weight is the |cosine| between the estimate and the prior: a step-1
    // estimate at right angles to the refined one says nothing about its sign.
    let unary = |i: usize, s: f64| -> f64 {
        let d = omega[i].dot(&prior[i]);
        if s * d < 0.0 {
            let nn = omega[i].norm() * prior[i].norm();
            if nn > 0.0 {
                SIGN_PRIOR * d.abs() / nn
            } else {
                0.0
            }
        } else {
            0.0
        }
    };
    // cost[i][k]: the least cost of samples 0..=i with s_i = SIGNS[k]; back[i][k]: s_{i−1}.
    const SIGNS: [f64; 2] = [1.0, -1.0];
    let mut cost = [unary(0, 1.0), unary(0, -1.0)];
    let mut back = vec![[0u8; 2]; n];
    for i in 1..n {
        let dt = t[i] - t[i - 1];
        let linked = dt > 0.0 && dt <= 2.0 * step;
        let var = q * dt.powi(3) / 12.0;
        let mut next = [0.0; 2];
        for (k, &s) in SIGNS.iter().enumerate() {
            let mut best = (f64::INFINITY, 0u8);
            for (kp, &sp) in SIGNS.iter().enumerate() {
                let trans = if linked {
                    let d = omega[i] * s
                        - omega[i - 1] * sp
                        - (ang_accel[i - 1] + ang_accel[i]) * (0.5 * dt);
                    d.norm_squared() / var
                } else {
                    0.0
                };
                let c = cost[kp] + trans;
                if c < best.0 {
                    best = (c, kp as u8);
                }
            }
            next[k] = best.0 + unary(i, s);
            back[i][k] = best.1;
        }
        // Keep the costs bounded (only their difference matters).
        let m = next[0].min(next[1]);
        cost = [next[0] - m, next[1] - m];
    }
    let mut k = usize::from(cost[1] < cost[0]);
    let mut flipped = 0;
    for i in (0..n).rev() {
        if k == 1 {
            omega[i] = -omega[i];
            flipped += 1;
        }
        k = back[i][k] as usize;
    }
    flipped
}

/// The χ² (6 degrees of freedom: two trapezoidal steps of 3) above which a refined sample
/// contradicts its neighbours and is solved again from their predictions: the 99.9 % point.
pub const RESTART_CHI2: f64 = 22.5;

/// One sample solved with offsets `delta` from `start`, twice (the second pass with the first
/// pass's `Ω̇` in the second-order term), as in step 3 of the module doc.
fn refine(
    model: &ArrayModel,
    p: &[f64],
    delta: Option<&[f64]>,
    ang_accel: Vec3,
    start: Vec3,
) -> Option<crate::timing::SampleFit> {
    let (mut start, mut accel) = (start, ang_accel);
    let mut fit = None;
    for _ in 0..if delta.is_some() { 2 } else { 1 } {
        match solve_sample(model, p, delta, Some(accel), start) {
            Some(f) => {
                start = f.motion.ang_rate;
                accel = f.motion.ang_accel;
                fit = Some(f);
            }
            None => break,
        }
    }
    fit
}

/// Solves again, from its neighbours' predictions, every sample whose refined `Ω` the
/// dynamics of its two neighbours contradict: the two trapezoidal steps
/// `Ω_i − Ω_{i∓1} ∓ Δt(Ω̇_{i∓1} + Ω̇_i)/2` (each sign-free: the nearer of `±Ω_i`) exceed
/// [`RESTART_CHI2`] with the error `σ² = qΔt³/12` of [`signs_by_continuity`]. The per-sample
/// cost has several minima and the start (the step-1 estimate) can be far off; the
/// minimum reached from a neighbour's prediction replaces the sample's when its cost is lower
/// (the sample's own criterion decides, not the neighbours). Returns the samples replaced.
fn restart_inconsistent(
    model: &ArrayModel,
    p: &[Vec<f64>],
    offsets: &[Vec<f64>],
    t: &[f64],
    motion: &mut [Motion],
    cost: &mut [f64],
) -> usize {
    let n = motion.len();
    if n < 3 || offsets.len() != n {
        return 0;
    }
    let w: Vec<Vec3> = motion.iter().map(|m| m.ang_rate).collect();
    let a: Vec<Vec3> = motion.iter().map(|m| m.ang_accel).collect();
    let Some(q) = jerk_density(t, &w, &a) else {
        return 0;
    };
    let step = host_step(t);
    let chi2 = |x: &Vec3, pred: &Vec3, dt: f64| -> f64 {
        let var = q * dt.powi(3) / 12.0;
        (x - pred).norm_squared().min((x + pred).norm_squared()) / var
    };
    let mut replaced = 0;
    for i in 1..n - 1 {
        let (d0, d1) = (t[i] - t[i - 1], t[i + 1] - t[i]);
        if !(d0 > 0.0 && d0 <= 2.0 * step && d1 > 0.0 && d1 <= 2.0 * step) {
            continue;
        }
        let fwd = w[i - 1] + (a[i - 1] + a[i]) * (0.5 * d0);
        let bwd = w[i + 1] - (a[i] + a[i + 1]) * (0.5 * d1);
        if chi2(&w[i], &fwd, d0) + chi2(&w[i], &bwd, d1) <= RESTART_CHI2 {
            continue;
        }
        let mut best: Option<(crate::timing::SampleFit, Vec3)> = None;
        for s in [fwd, bwd] {
            if let Some(f) = refine(model, &p[i], Some(&offsets[i]), a[i], s)
                && f.cost < cost[i]
                && best.as_ref().is_none_or(|(b, _)| f.cost < b.cost)
            {
                best = Some((f, s));
            }
        }
        if let Some((mut f, s)) = best {
            if f.motion.ang_rate.dot(&s) < 0.0 {
                f.motion.ang_rate = -f.motion.ang_rate;
            }
            motion[i] = f.motion;
            cost[i] = f.cost;
            replaced += 1;
        }
    }
    replaced
}

/// `offsets` less their mean (`timing::common_offset`): relative to the units' mean instant.
fn centred(mut offsets: Vec<f64>) -> Vec<f64> {
    let mean = crate::timing::common_offset(&offsets);
    for v in &mut offsets {
        *v -= mean;
    }
    offsets
}

fn interpolate_table(times: &[f64], rows: &[Vec<f64>], t: f64) -> Vec<f64> {
    if t <= times[0] {
        return rows[0].clone();
    }
    if t >= times[times.len() - 1] {
        return rows[rows.len() - 1].clone();
    }
    let k = times.partition_point(|&x| x <= t) - 1;
    let f = (t - times[k]) / (times[k + 1] - times[k]);
    rows[k]
        .iter()
        .zip(&rows[k + 1])
        .map(|(a, b)| a + f * (b - a))
        .collect()
}

/// Reconstructs a whole record (module doc).
pub fn reconstruct_record(
    a: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    timing: &Timing,
    opts: &RecordOptions,
) -> Result<Record, ArrayError> {
    let stage = first_stage(a, t, rows, opts)?;
    reconstruct_from(a, t, rows, &stage, timing, opts)
}

/// Step 1 of [`reconstruct_record`] (module doc), which does not depend on the timing: the
/// calibrated model and rows, the step-1 estimator's options and output, its `Ω` with the
/// signs decided, and its report. Computed once by [`first_stage`], it serves every timing of
/// the same layout, record and options ([`reconstruct_from`]).
pub(crate) struct FirstStage {
    model: ArrayModel,
    p: Vec<Vec<f64>>,
    name: Option<String>,
    recursive: bool,
    base_noise: Vec<f64>,
    ropts: Options,
    tuning: Option<RecursiveTuning>,
    first: Vec<Output>,
    omega: Vec<Vec3>,
    ang_accel: Vec<Vec3>,
    segments: (usize, usize),
    index: Vec<f64>,
    report: Vec<String>,
}

/// Step 1 of [`reconstruct_record`] on the layout `a`, the record `t`, `rows` with `opts`.
pub(crate) fn first_stage(
    a: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    opts: &RecordOptions,
) -> Result<FirstStage, ArrayError> {
    let model = ArrayModel::new(a, opts.noise.as_deref())?;
    let noise = opts.noise.clone().or_else(|| a.noise.clone());
    let name = opts.estimator.as_deref();
    let recursive =
        engine::RECURSIVE.contains(&name.unwrap_or_else(|| engine::default_name(&a.layout)));
    let p: Vec<Vec<f64>> = rows.iter().map(|y| model.calibrate(y)).collect();
    let base_noise = noise.clone().unwrap_or_else(|| vec![1.0; a.layout.len()]);
    let mut tuning = None;
    let ropts = if recursive {
        let ml = per_sample_ml(
            &a.layout,
            t,
            rows,
            &Options::new().with_noise(noise.clone()),
        )?;
        let omega: Vec<Vec3> = ml.iter().map(|o| o.motion.ang_rate).collect();
        let accel: Vec<Vec3> = ml.iter().map(|o| o.motion.ang_accel).collect();
        let tn = tune_recursive(&model, &p, t, &omega, &accel, opts.jerk);
        let o = Options::new()
            .with_initial_rate(opts.initial_rate)
            .with_noise(
                base_noise
                    .iter()
                    .map(|s| s * tn.noise_factor)
                    .collect::<Vec<f64>>(),
            )
            .with_jerk(tn.jerk);
        tuning = Some(tn);
        o
    } else {
        Options::new()
            .with_initial_rate(opts.initial_rate)
            .with_noise(noise.clone())
    };
    let (first, report) = run_engine(&a.layout, t, rows, name, &ropts)?;
    let mut omega: Vec<Vec3> = first.iter().map(|o| o.motion.ang_rate).collect();
    let ang_accel: Vec<Vec3> = first.iter().map(|o| o.motion.ang_accel).collect();
    let segments = if recursive {
        (0, 0)
    } else {
        signs_from_dynamics(t, &mut omega, &ang_accel, opts.initial_rate)
    };
    let index = host_index(t);
    Ok(FirstStage {
        model,
        p,
        name: name.map(str::to_string),
        recursive,
        base_noise,
        ropts,
        tuning,
        first,
        omega,
        ang_accel,
        segments,
        index,
        report,
    })
}

/// Steps 2–4 of [`reconstruct_record`] with `timing`, from `stage`, which must be
/// [`first_stage`] of the same `a`, `t`, `rows` and `opts`.
pub(crate) fn reconstruct_from(
    a: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    stage: &FirstStage,
    timing: &Timing,
    opts: &RecordOptions,
) -> Result<Record, ArrayError> {
    let FirstStage {
        model,
        p,
        name,
        recursive,
        base_noise,
        ropts,
        tuning,
        first,
        omega,
        ang_accel,
        segments,
        index,
        report,
    } = stage;
    let (model, p, name, recursive, first) = (model, p, name.as_deref(), *recursive, first);
    let (omega, ang_accel, segments, index) = (omega, ang_accel, *segments, index);
    let mut tuning = *tuning;
    let units = model.units;
    // Candidate offsets: one per tracking route (two under `Tracker::Auto` with clocks).
    let candidates: Vec<Candidate> = match timing {
        Timing::None => vec![(Vec::new(), None, None)],
        Timing::Table(times, table) => {
            if table.iter().any(|r| r.len() != units) {
                return Err(ArrayError::Input(format!(
                    "the timing table needs one offset per unit ({units})"
                )));
            }
            vec![(
                t.iter()
                    .map(|&x| centred(interpolate_table(times, table, x)))
                    .collect(),
                None,
                None,
            )]
        }
        Timing::Clocks(clocks) => {
            if clocks.len() != units {
                return Err(ArrayError::Input(format!(
                    "{} clocks for {units} units",
                    clocks.len()
                )));
            }
            opts.tracker
                .routes()
                .iter()
                .map(|&route| {
                    let track =
                        track_clocks(model, p, omega, ang_accel, index, t, clocks, route, opts);
                    let off = index
                        .iter()
                        .map(|&k| offsets_at(clocks, |u, x| track.phase(u, x), k))
                        .collect();
                    (off, Some(track), Some(route))
                })
                .collect()
        }
    };
    if candidates[0].0.is_empty() && opts.smoothed {
        // No timing: the step-1 estimate is the result (its projected cost per sample).
        let motion: Vec<Motion> = first
            .iter()
            .zip(omega)
            .map(|(o, w)| Motion::new(o.motion.accel, o.motion.ang_accel, *w))
            .collect();
        let cost = motion
            .iter()
            .zip(p)
            .map(|(m, pi)| model.projected_cost(pi, &m.ang_rate))
            .collect();
        return Ok(Record {
            motion,
            cost,
            offsets: Vec::new(),
            track: None,
            segments,
            tuning,
            jumps: 0,
            tracked: None,
            first_report: report.clone(),
        });
    }
    // Each candidate solved; the lowest total projected cost kept.
    let mut best: Option<(f64, Solved, Candidate)> = None;
    let mut totals = Vec::new();
    for (offsets, track, route) in candidates {
        let solved = solve_samples(model, p, rows, t, &offsets, omega, ang_accel, first, opts)?;
        let total: f64 = solved.cost.iter().sum();
        totals.push(total);
        if best.as_ref().is_none_or(|b| total < b.0) {
            best = Some((total, solved, (offsets, track, route)));
        }
    }
    let (_, solved, (offsets, track, route)) = best.expect("at least one candidate");
    let tracked = route.map(|r| (r, (totals.len() == 2).then(|| (totals[0], totals[1]))));
    let Solved {
        mut motion,
        mut cost,
        corrected,
        jumps,
    } = solved;
    if !opts.smoothed && !opts.step1_sign && !offsets.is_empty() {
        let mut w: Vec<Vec3> = motion.iter().map(|m| m.ang_rate).collect();
        let a: Vec<Vec3> = motion.iter().map(|m| m.ang_accel).collect();
        signs_by_continuity(t, &mut w, &a, omega);
        for (m, w) in motion.iter_mut().zip(&w) {
            m.ang_rate = *w;
        }
        if !opts.no_restart
            && restart_inconsistent(model, p, &offsets, t, &mut motion, &mut cost) > 0
        {
            let mut w: Vec<Vec3> = motion.iter().map(|m| m.ang_rate).collect();
            let a: Vec<Vec3> = motion.iter().map(|m| m.ang_accel).collect();
            signs_by_continuity(t, &mut w, &a, omega);
            for (m, w) in motion.iter_mut().zip(&w) {
                m.ang_rate = *w;
            }
        }
    }
    if opts.smoothed && !corrected.is_empty() {
        let ropts = if recursive {
            let pc: Vec<Vec<f64>> = corrected.iter().map(|y| model.calibrate(y)).collect();
            let omega: Vec<Vec3> = motion.iter().map(|m| m.ang_rate).collect();
            let accel: Vec<Vec3> = motion.iter().map(|m| m.ang_accel).collect();
            let tn = tune_recursive(model, &pc, t, &omega, &accel, opts.jerk);
            let o = ropts
                .clone()
                .with_noise(
                    base_noise
                        .iter()
                        .map(|s| s * tn.noise_factor)
                        .collect::<Vec<f64>>(),
                )
                .with_jerk(tn.jerk);
            tuning = Some(tn);
            o
        } else {
            ropts.clone()
        };
        let (second, _) = run_engine(&a.layout, t, &corrected, name, &ropts)?;
        let mut w: Vec<Vec3> = second.iter().map(|o| o.motion.ang_rate).collect();
        if !recursive {
            // A per-sample estimator keeps the sign of the timing solve.
            for (x, m) in w.iter_mut().zip(&motion) {
                if x.dot(&m.ang_rate) < 0.0 {
                    *x = -*x;
                }
            }
        }
        motion = second
            .iter()
            .zip(&w)
            .map(|(o, w)| Motion::new(o.motion.accel, o.motion.ang_accel, *w))
            .collect();
        cost = motion
            .iter()
            .zip(&corrected)
            .map(|(m, y)| model.projected_cost(&model.calibrate(y), &m.ang_rate))
            .collect();
    }
    Ok(Record {
        motion,
        cost,
        offsets,
        track,
        segments,
        tuning,
        jumps,
        tracked,
        first_report: report.clone(),
    })
}

/// The phase track of `clocks` on a record by one route (module doc, step 2; the window
/// patterns twice unless `opts` says otherwise).
#[allow(clippy::too_many_arguments)]
fn track_clocks(
    model: &ArrayModel,
    p: &[Vec<f64>],
    omega: &[Vec3],
    ang_accel: &[Vec3],
    index: &[f64],
    t: &[f64],
    clocks: &[ClockModel],
    route: Tracker,
    opts: &RecordOptions,
) -> PhaseTrack {
    let beats: Vec<f64> = clocks.iter().map(|c| c.beat).collect();
    let fallback: Vec<f64> = clocks.iter().map(|c| c.phase).collect();
    if route == Tracker::Differences {
        let stats = crate::clocks::sample_statistics(model, p, omega, index, host_step(t));
        return crate::clocks::track_phases(&stats, &beats, &fallback);
    }
    let n = p.len();
    let block = opts.block.unwrap_or(TRACK_BLOCK);
    let patterns = crate::timing::window_patterns(model, p, omega, index);
    let mut track = crate::timing::track_phases_fit_with(&patterns, &beats, &fallback, block);
    let tracks = if opts.single_track {
        1
    } else {
        opts.tracks.unwrap_or(TRACKS).max(1)
    };
    for _ in 1..tracks {
        // Once more with the timing-aware Ω (the no-timing Ω absorbed part of the timing
        // signal into its own error), from the previous track's phases.
        let limit = |w: &Vec3| BRANCH_JUMP * w.norm().max(SIGN_FLOOR);
        let w2: Vec<Vec3> = (0..n)
            .map(|i| {
                let d = offsets_at(clocks, |u, x| track.phase(u, x), index[i]);
                solve_sample(model, &p[i], Some(&d), Some(ang_accel[i]), omega[i])
                    .map(|f| {
                        if f.motion.ang_rate.dot(&omega[i]) < 0.0 {
                            -f.motion.ang_rate
                        } else {
                            f.motion.ang_rate
                        }
                    })
                    .filter(|w| (w - omega[i]).norm() <= limit(&omega[i]))
                    .unwrap_or(omega[i])
            })
            .collect();
        let start: Vec<f64> = (0..beats.len()).map(|u| track.phase(u, 0.0)).collect();
        let patterns = crate::timing::window_patterns(model, p, &w2, index);
        track = crate::timing::track_phases_fit_with(&patterns, &beats, &start, block);
    }
    track
}

/// One candidate of the timing: the offsets per sample (empty: none), the phase track and
/// the route that tracked it (with clocks).
type Candidate = (Vec<Vec<f64>>, Option<PhaseTrack>, Option<Tracker>);

/// The per-sample solves of one candidate's offsets (module doc, step 3).
struct Solved {
    motion: Vec<Motion>,
    cost: Vec<f64>,
    /// The timing-corrected rows (with `RecordOptions::smoothed`).
    corrected: Vec<Vec<f64>>,
    jumps: usize,
}

/// Solves every sample with `offsets` (empty: no timing) from the step-1 estimate.
#[allow(clippy::too_many_arguments)]
fn solve_samples(
    model: &ArrayModel,
    p: &[Vec<f64>],
    rows: &[Vec<f64>],
    t: &[f64],
    offsets: &[Vec<f64>],
    omega: &[Vec3],
    ang_accel: &[Vec3],
    first: &[Output],
    opts: &RecordOptions,
) -> Result<Solved, ArrayError> {
    let n = p.len();
    let mut motion = Vec::with_capacity(n);
    let mut cost = Vec::with_capacity(n);
    let mut corrected = Vec::with_capacity(if opts.smoothed { n } else { 0 });
    let mut jumps = 0;
    for i in 0..n {
        let delta = offsets.get(i).map(Vec::as_slice);
        let mut start = omega[i];
        let mut accel = ang_accel[i];
        let mut fit = None;
        for _ in 0..if delta.is_some() { 2 } else { 1 } {
            match solve_sample(model, &p[i], delta, Some(accel), start) {
                Some(f) => {
                    start = f.motion.ang_rate;
                    accel = f.motion.ang_accel;
                    fit = Some(f);
                }
                None => break,
            }
        }
        let f = fit.ok_or_else(|| {
            ArrayError::Degenerate(format!(
                "the sample at t = {} cannot be solved: its offsets make H rank-deficient",
                t[i]
            ))
        })?;
        let mut f = f;
        // The sign is the step-1 estimator's (the projected cost is even in Ω).
        if f.motion.ang_rate.dot(&omega[i]) < 0.0 {
            f.motion.ang_rate = -f.motion.ang_rate;
        }
        // A refinement far from the step-1 estimate: counted; with the older rule the step-1
        // estimate is kept.
        if (f.motion.ang_rate - omega[i]).norm() > BRANCH_JUMP * omega[i].norm().max(SIGN_FLOOR) {
            jumps += 1;
            if opts.branch_fallback || delta.is_none() {
                f.motion = Motion::new(first[i].motion.accel, ang_accel[i], omega[i]);
                f.cost = model.projected_cost(&p[i], &omega[i]);
            }
        }
        if opts.smoothed
            && let Some(d) = delta
        {
            corrected.push(model.remove_timing(&rows[i], d, &f));
        }
        motion.push(f.motion);
        cost.push(f.cost);
    }
    Ok(Solved {
        motion,
        cost,
        corrected,
        jumps,
    })
}

/// `recon::ml` stepped over the record (each sample from the branch nearest the previous
/// estimate; no driver, so the time gaps between the poses of a calibration record pass).
fn per_sample_ml(
    layout: &kinematics::Layout,
    t: &[f64],
    rows: &[Vec<f64>],
    opts: &Options,
) -> Result<Vec<Output>, ArrayError> {
    let mut ml = recon::build_solver("ml", layout, opts)?;
    let mut out = Vec::with_capacity(t.len());
    for (ti, y) in t.iter().zip(rows) {
        let e = ml.step(*ti, y)?;
        out.push(Output {
            t: *ti,
            motion: e.motion,
            diag: [0.0; MAX_DIAG],
        });
    }
    Ok(out)
}

/// Runs an `engine` estimator over a record in memory (`ml` without the driver, see
/// [`per_sample_ml`]).
/// The estimator `name` on the record, with its report (`Estimator::report`; none for `ml`).
fn run_engine(
    layout: &kinematics::Layout,
    t: &[f64],
    rows: &[Vec<f64>],
    name: Option<&str>,
    opts: &Options,
) -> Result<(Vec<Output>, Vec<String>), ArrayError> {
    if name == Some("ml") {
        return Ok((per_sample_ml(layout, t, rows, opts)?, Vec::new()));
    }
    // The estimator's own error, so that its kind survives (an option or the data at fault,
    // or a numerical failure; it had become `Degenerate` text, which `TimingEstimator::finish`
    // reported as a numerical failure). The errors that concern a sample say its time.
    engine::reconstruct_reported(layout, t, rows, name, opts)
        .map_err(|e| ArrayError::Recon(e.source))
}

/// The timing-aware estimator: buffers the record, reconstructs it at `finish`.
pub struct TimingEstimator {
    layout: ArrayLayout,
    timing: Timing,
    opts: RecordOptions,
    t: Vec<f64>,
    rows: Vec<Vec<f64>>,
    notes: Vec<String>,
}

/// The constructor the solver registry calls: the layout, its units' clocks (an empty slice:
/// the clocks carried by the layout) and the options.
pub fn timing_estimator(
    layout: &ArrayLayout,
    clocks: &[ClockModel],
    opts: &RecordOptions,
) -> Result<Box<dyn Estimator>, ArrayError> {
    let clocks = if clocks.is_empty() {
        layout
            .unit_clocks()
            .into_iter()
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                ArrayError::Input("the layout has no clock columns for every unit".into())
            })?
    } else {
        clocks.to_vec()
    };
    Ok(Box::new(TimingEstimator::new(
        layout.clone(),
        Timing::Clocks(clocks),
        opts.clone(),
    )?))
}

impl TimingEstimator {
    /// An estimator for `layout` with the given timing.
    pub fn new(
        layout: ArrayLayout,
        timing: Timing,
        opts: RecordOptions,
    ) -> Result<Self, ArrayError> {
        // Refuse a layout that cannot be solved now rather than at the end (with the noise
        // levels the record is solved with: a tiny one makes the weighted `H` rank-deficient).
        ArrayModel::new(&layout, opts.noise.as_deref())?;
        let noise = opts.noise.as_ref().or(layout.noise.as_ref());
        recon::ml::Projection::new(&layout.layout, noise.map(Vec::as_slice))?;
        Ok(Self {
            layout,
            timing,
            opts,
            t: Vec::new(),
            rows: Vec::new(),
            notes: Vec::new(),
        })
    }
}

/// The error of [`TimingEstimator::finish`] as a [`ReconError`] of the same kind: the
/// reconstruction's own errors as they are; the others are the input's (a timing that does
/// not fit the layout's units, offsets that leave a sample without a solution, a file), so
/// an input error (`ReconError::is_input_fault`: exit 2 in the CLI), the timing named as
/// the option at fault. They had all become `ReconError::Numerical`, a failure of the library
/// (exit 1).
fn finish_error(e: ArrayError, timing: &Timing) -> ReconError {
    let reason = match e {
        ArrayError::Recon(r) => return r,
        ArrayError::Input(m) | ArrayError::Degenerate(m) => m,
        ArrayError::Format(f) => f.to_string(),
    };
    let value = match timing {
        Timing::None => "none".to_string(),
        Timing::Table(t, _) => format!("a table of offsets at {} times", t.len()),
        Timing::Clocks(c) => format!("{} clocks", c.len()),
    };
    ReconError::bad_option("the timing", value, reason)
}

const COLUMNS: [&str; 2] = ["cost", "offset_spread"];

impl Estimator for TimingEstimator {
    fn name(&self) -> &str {
        "timing"
    }

    fn columns(&self) -> &[&'static str] {
        &COLUMNS
    }

    fn push(&mut self, t: f64, y: &[f64], _out: &mut Vec<Output>) -> Result<(), ReconError> {
        self.t.push(t);
        self.rows.push(y.to_vec());
        Ok(())
    }

    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        if self.t.is_empty() {
            return Ok(());
        }
        let rec = reconstruct_record(&self.layout, &self.t, &self.rows, &self.timing, &self.opts)
            .map_err(|e| finish_error(e, &self.timing))?;
        // The step-1 estimator's own report (a contradicted `--initial-rate`, the smoother's
        // start and tuning), once, labelled by its stage: it had not been shown on this route.
        for line in &rec.first_report {
            self.notes
                .push(format!("timing, step 1 (without the offsets): {line}"));
        }
        // The noise and jerk that step 1's lines call given were given by this route
        // (`tune_recursive`), unless the jerk was an option; the record's tuning is step 1's
        // unless step 4 ran the estimator again.
        if let (Some(tn), false) = (rec.tuning, self.opts.smoothed) {
            let jerk = match (self.opts.jerk, tn.jerk) {
                (Some(_), _) => "the jerk density as given".to_string(),
                (None, Some(q)) => format!("the jerk density {q:.3e} rad²/s⁵"),
                (None, None) => "no jerk density (the estimator's own)".to_string(),
            };
            self.notes.push(format!(
                "timing, step 1: the estimator was given the noise levels times {:.3} and {jerk} \
                 by the timing route, from the {} samples with |Ω| > {TUNE_FAST} rad/s of the \
                 per-sample solution",
                tn.noise_factor, tn.fast
            ));
        }
        if rec.segments.0 > 0 {
            self.notes.push(format!(
                "timing: sign decided on {} segments from the dynamics ({} flipped)",
                rec.segments.0, rec.segments.1
            ));
        }
        if let Some((route, totals)) = rec.tracked {
            let n = self.t.len() as f64;
            self.notes.push(match totals {
                Some((w, d)) => format!(
                    "timing: phases tracked by {} (mean projected cost per sample: window \
                     patterns {:.2}, differenced rates {:.2})",
                    route.name(),
                    w / n,
                    d / n
                ),
                None => format!("timing: phases tracked by {}", route.name()),
            });
        }
        for (i, m) in rec.motion.iter().enumerate() {
            let mut diag = [0.0; MAX_DIAG];
            diag[0] = rec.cost[i];
            diag[1] = rec.offsets.get(i).map_or(0.0, |d| {
                d.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                    - d.iter().cloned().fold(f64::INFINITY, f64::min)
            });
            out.push(Output {
                t: self.t[i],
                motion: *m,
                diag,
            });
        }
        self.t.clear();
        self.rows.clear();
        Ok(())
    }

    fn report(&self) -> Vec<String> {
        self.notes.clone()
    }

    /// The record is reconstructed whole at the end, as [`reconstruct_record`] does for
    /// `evaluate`: its step-1 estimator re-acquires after a gap and the phase tracking counts
    /// host samples, so a gap (between the still poses of a calibration recording, say) is no
    /// reason to refuse the record.
    fn gap(&mut self, _previous: f64, _t: f64) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics::Vec3;

    #[test]
    fn the_continuity_rule_restores_a_run_of_wrong_signs() {
        // The true Ω, Ω̇ of a simulated tumbling motion (|Ω| ~ 10–20 rad/s) sampled every
        // 16 ms; the prior (a step-1 estimate) has three consecutive samples flipped, which
        // the dynamics contradict by |2Ω|² / σ² ≫ SIGN_PRIOR. The rule must restore them and
        // flip nothing else.
        let (profile, w0) = crate::sim::tumbling(5);
        let t: Vec<f64> = (0..400).map(|i| i as f64 * 0.016).collect();
        let m: Vec<Motion> = t
            .iter()
            .map(|&x| crate::sim::motion_at(&profile, w0, x))
            .collect();
        let truth: Vec<Vec3> = m.iter().map(|m| m.ang_rate).collect();
        let accel: Vec<Vec3> = m.iter().map(|m| m.ang_accel).collect();
        let mut prior = truth.clone();
        let fast: Vec<usize> = (100..300).filter(|&i| truth[i].norm() > 5.0).collect();
        let k = fast[fast.len() / 2];
        for w in &mut prior[k..k + 3] {
            *w = -*w;
        }
        let mut omega = prior.clone();
        let flipped = signs_by_continuity(&t, &mut omega, &accel, &prior);
        assert_eq!(flipped, 3, "at {k}");
        for i in 0..t.len() {
            assert!(omega[i].dot(&truth[i]) > 0.0, "sample {i}");
        }
        // Without a contradiction nothing moves.
        let mut same = truth.clone();
        assert_eq!(signs_by_continuity(&t, &mut same, &accel, &truth), 0);
    }

    #[test]
    fn a_sample_the_neighbours_contradict_is_solved_again_from_their_prediction() {
        // A simulated MIMU4444BT-like array on its own clocks (true gains, positions and
        // offsets, noise 0.03 m/s²), tumbling at |Ω̇| ~ 900 rad/s²: every sample refined from
        // the truth. One sample is then replaced by a wrong minimum (its Ω turned by 90°,
        // with a cost above any) — as the start of a real record can leave it. The restart must
        // flag it from its neighbours' dynamics and reach the sample's own minimum again from
        // their prediction (the same minimum: to the solver's convergence, measured 9e-6 rad/s;
        // the noise moves a sample's minimum by ~0.1 rad/s, so agreement within 1e-4 rad/s
        // identifies it), and leave every other sample at its minimum.
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let truth = crate::sim::random_truth(&crate::sim::mimu_array(0.03), 0.0, true, &mut rng);
        let (profile, w0) = crate::sim::violent(11);
        let rec = crate::sim::simulate(&truth, &profile, w0, 300, 0.016, &mut rng);
        let mut a = crate::sim::with_true_instrument(&truth);
        a.layout = kinematics::Layout::new(
            a.layout
                .sensors()
                .iter()
                .enumerate()
                .map(|(j, s)| {
                    kinematics::Sensor::with_errors(
                        s.name(),
                        truth.position[j],
                        s.direction(),
                        s.bias(),
                        s.scale(),
                    )
                    .unwrap()
                })
                .collect(),
        )
        .unwrap();
        let model = ArrayModel::new(&a, None).unwrap();
        let clocks = truth.clocks.clone().unwrap();
        let offsets: Vec<Vec<f64>> = (0..rec.t.len())
            .map(|n| offsets_at(&clocks, |u, _| clocks[u].phase, n as f64))
            .collect();
        let p: Vec<Vec<f64>> = rec.rows.iter().map(|y| model.calibrate(y)).collect();
        let mut motion = Vec::new();
        let mut cost = Vec::new();
        for i in 0..rec.t.len() {
            let truth_m = crate::sim::motion_at(&profile, w0, rec.t[i]);
            let f = refine(
                &model,
                &p[i],
                Some(&offsets[i]),
                truth_m.ang_accel,
                rec.truth[i],
            )
            .unwrap();
            motion.push(f.motion);
            cost.push(f.cost);
        }
        let good = motion.clone();
        let k = (100..200)
            .find(|&i| good[i].ang_rate.norm() > 15.0)
            .expect("a fast sample");
        let w = good[k].ang_rate;
        let turned = w.cross(&Vec3::new(0.3, -0.5, 0.8)).normalize() * w.norm();
        motion[k] = Motion::new(good[k].accel, good[k].ang_accel, turned);
        cost[k] = 1e12;
        let replaced = restart_inconsistent(&model, &p, &offsets, &rec.t, &mut motion, &mut cost);
        assert!(replaced >= 1, "nothing replaced");
        assert!(cost[k] < 1e12);
        for i in 0..rec.t.len() {
            let d = (motion[i].ang_rate - good[i].ang_rate)
                .norm()
                .min((motion[i].ang_rate + good[i].ang_rate).norm());
            assert!(d < 1e-4, "sample {i} (corrupted {k}): {d}");
        }
    }

    #[test]
    fn the_default_estimator_gives_the_sign_on_a_simulated_array() {
        // The 24-axis MIMU4444BT geometry, an exact record of a tumbling motion, no timing:
        // the smoother's sign and the per-sample value must reproduce the truth without any
        // initial rate (Ω crosses zero on none of the samples, so the sign is one decision).
        let layout = crate::mimu::nominal_layout();
        let a = ArrayLayout::plain(layout.clone(), Some(vec![0.03; 24]));
        let profile = simgen::MotionProfile::random_sines(3, 3, 2.0, 40.0, 3.0);
        let opts = simgen::MotionOptions {
            samples: 600,
            dt: 0.016,
            initial_rate: Vec3::new(12.0, -8.0, 5.0),
            ..simgen::MotionOptions::paper()
        };
        let rec = simgen::generate_motion(&profile, &opts).unwrap();
        let rows: Vec<Vec<f64>> = rec.motion.iter().map(|m| layout.outputs(m)).collect();
        let out = reconstruct_record(&a, &rec.t, &rows, &Timing::None, &RecordOptions::default())
            .unwrap();
        let mut agree = 0;
        let mut worst: f64 = 0.0;
        for (m, truth) in out.motion.iter().zip(&rec.motion) {
            agree += usize::from(m.ang_rate.dot(&truth.ang_rate) > 0.0);
            worst = worst.max((m.ang_rate - truth.ang_rate).norm());
        }
        assert_eq!(agree, rec.t.len());
        // Noise-free data: the per-sample model is exact (rounding of |Ω| ~ 10 rad/s).
        assert!(worst < 1e-6, "{worst}");
        assert!(out.tuning.is_some());
    }

    /// The errors met at the end of the timing-aware reconstruction keep their kind: a timing
    /// that does not fit the layout's units (an `ArrayError::Input` of `reconstruct_record`)
    /// and an option the estimator refuses (a jerk density of 0) are input errors, as the CLI
    /// reports them (exit 2); they had all become `ReconError::Numerical`.
    #[test]
    fn input_problems_at_finish_stay_input_errors() {
        let layout = crate::mimu::nominal_layout();
        let a = ArrayLayout::plain(layout.clone(), Some(vec![0.03; 24]));
        let profile = simgen::MotionProfile::random_sines(3, 3, 2.0, 40.0, 3.0);
        let opts = simgen::MotionOptions {
            samples: 120,
            dt: 0.016,
            initial_rate: Vec3::new(12.0, -8.0, 5.0),
            ..simgen::MotionOptions::paper()
        };
        let rec = simgen::generate_motion(&profile, &opts).unwrap();
        let rows: Vec<Vec<f64>> = rec.motion.iter().map(|m| layout.outputs(m)).collect();
        let clock = ClockModel {
            period: 1e-3,
            beat: 0.01,
            phase: 0.0,
        };
        let jerk = RecordOptions {
            jerk: Some(0.0),
            ..RecordOptions::default()
        };
        let cases = [
            (
                Timing::Clocks(vec![clock]),
                RecordOptions::default(),
                "1 clocks for 24 units",
            ),
            (
                Timing::Table(vec![0.0, 10.0], vec![vec![0.0]; 2]),
                RecordOptions::default(),
                "one offset per unit (24)",
            ),
            (
                Timing::Clocks(vec![clock; 24]),
                jerk,
                "the jerk spectral density",
            ),
        ];
        for (timing, opts, text) in cases {
            let mut e = TimingEstimator::new(a.clone(), timing, opts).unwrap();
            let mut out = Vec::new();
            for (t, y) in rec.t.iter().zip(&rows) {
                e.push(*t, y, &mut out).unwrap();
            }
            let err = e.finish(&mut out).unwrap_err();
            assert!(err.is_input_fault(), "{err:?}");
            assert!(matches!(err, ReconError::BadOption { .. }), "{err:?}");
            assert!(err.to_string().contains(text), "{err}");
            assert!(out.is_empty());
        }
    }
}
