//! Branch tracking (docs/notes.md §4): the branch kept at each sample is the one the integral of `Ω̇`
//! predicts, using each candidate's own back-substituted `Ω̇`.
//!
//! With the previous state `(Ω_prev, Ω̇_prev)` and the interval `dt`, candidate `k` (with its
//! own `Ω̇_k = [H⁺(p − q(Ω_k))]_Ω̇`) is predicted at `Ω̂_k = Ω_prev + dt (Ω̇_prev + Ω̇_k)/2`
//! (the trapezoid rule) and missed by `d_k = |Ω_k − Ω̂_k|`; the smallest miss wins.
//!
//! - **Ambiguity**: when a second candidate misses by less than three times the larger of the
//!   winner's miss and the recent prediction error, the prediction cannot tell them apart (two
//!   branches crossing, or `±Ω` near `Ω = 0`). The winner is reported, but the state carried
//!   to the next sample is the prediction `Ω̂`, not the candidate, until the branches separate.
//! - **No jump**: when even the best candidate misses by more than a hundred times the recent
//!   prediction error (and more than 1e-4 of `max(|Ω|, 1 rad/s)`), the dynamics rule every
//!   candidate out; the tracker then coasts on the prediction instead of jumping branch.
//!   After [`MAX_COAST`] coasted samples in a row the prediction has drifted too far to trust;
//!   the tracker then re-acquires the candidate nearest its explicit prediction
//!   `Ω_prev + dt Ω̇_prev` (reported as ambiguous).
//! - **Plausibility**: at every sample (and from a given initial rate) a candidate farther than
//!   `|Ω̂| + 1 rad/s` from the explicit prediction `Ω̂ = Ω_prev + dt Ω̇_prev` is ruled out, whatever
//!   its own `Ω̇`: on inconsistent data (a mis-mounted layout) polished "branches" can run far
//!   along flat valleys of the residual. When no candidate is plausible the tracker coasts (or,
//!   at the first sample, starts from the initial rate itself).
//! - **First sample**: the candidate nearest the given initial rate; without one, the candidate
//!   of smallest `|Ω|` (a record usually starts near rest), signed so that its largest
//!   component is positive, so the first sample's sign is a convention. At the second sample
//!   the first sample's candidates are reconsidered: the pair of candidates (first, second)
//!   most consistent with `Ω̇` integrating to `Ω` is taken, which fixes the sign from then on
//!   (`±Ω` share `Ω̇`, so the wrong sign misses by `2 dt |Ω̇|`; with `Ω̇ = 0` the sign stays
//!   undetermined and the choice is flagged ambiguous).
//!
//! [`RateTrack`] is the second, finer stage of `auto` for N ≥ 10: a smoothed track of the
//! reported estimates that chooses among the local minima of each noisy sample's cost.

use kinematics::{Mat3, Motion, Vec3};

use crate::error::ReconError;

/// Factor by which a second candidate's miss must exceed the winner's to count as distinct.
const AMBIGUITY_FACTOR: f64 = 3.0;
/// Factor over the recent prediction error beyond which a candidate is ruled out.
const GATE_FACTOR: f64 = 100.0;
/// Absolute floor of the gate, relative to `max(|Ω|, 1 rad/s)`: the trapezoid's own error on a
/// smooth record (dt³|Ω⃛|/12) stays far below it at kHz sampling, while the spurious branches
/// of docs/notes.md §4 pass at up to 0.1 rad/s.
const GATE_FLOOR: f64 = 1e-4;
/// Per-sample decay of the remembered prediction error.
const ERROR_DECAY: f64 = 0.95;
/// The largest distance from the explicit prediction, relative to `|prediction| + 1 rad/s`, at
/// which a candidate is a plausible continuation (at every sample, and from the initial rate).
const REACQUIRE_RADIUS: f64 = 1.0;
/// Most consecutive samples the tracker coasts on its prediction before re-acquiring.
pub const MAX_COAST: usize = 5;

#[derive(Clone, Copy, Debug)]
struct State {
    t: f64,
    omega: Vec3,
    ang_accel: Vec3,
}

/// What the tracker decided at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// The index of the chosen candidate; `None` when the tracker coasted on its prediction.
    pub index: Option<usize>,
    /// Whether another candidate was too close to the prediction to be told apart.
    pub ambiguous: bool,
    /// Distance (rad/s) from the reported `Ω` to the nearest other candidate.
    pub separation: f64,
}

/// The branch tracker: feed it the candidate motions of each sample in time order.
#[derive(Clone, Debug, Default)]
pub struct Tracker {
    initial_rate: Option<Vec3>,
    state: Option<State>,
    error: f64,
    /// The first sample's time and candidates, kept when there was no initial rate.
    pending: Option<(f64, Vec<Motion>)>,
    coasting: usize,
    /// After a gap: the last `Ω` before it, which the first sample after it is taken nearest.
    resume: Option<Vec3>,
}

impl Tracker {
    /// A tracker that starts from `initial_rate` (or from the first-sample rule without it).
    pub fn new(initial_rate: Option<Vec3>) -> Self {
        Self {
            initial_rate,
            state: None,
            error: 0.0,
            pending: None,
            coasting: 0,
            resume: None,
        }
    }

    /// The first-order prediction `Ω_prev + dt Ω̇_prev` at time `t` (a seed for Newton), or the
    /// initial rate before the first sample.
    pub fn predict(&self, t: f64) -> Option<Vec3> {
        match self.state {
            Some(s) => Some(s.omega + s.ang_accel * (t - s.t)),
            None => self.initial_rate,
        }
    }

    /// A gap before the next sample (see [`crate::sequence`]): the history is forgotten except
    /// the last `Ω`, and the next sample is re-acquired like a first sample with that `Ω` as
    /// its initial rate (the candidate nearest it, if plausible).
    pub fn gap(&mut self) {
        let last = match (self.state, &self.pending) {
            (Some(s), _) => Some(s.omega),
            (None, Some((_, first))) => first.get(first_sample_rule(first)).map(|c| c.ang_rate),
            _ => self.resume,
        };
        self.resume = last.or(self.initial_rate);
        self.initial_rate = None;
        self.state = None;
        self.pending = None;
        self.error = 0.0;
        self.coasting = 0;
    }

    /// Chooses among `candidates` at time `t`; `motion_at` back-substitutes a motion for an
    /// arbitrary `Ω` (used when coasting). Returns the reported motion and the decision.
    pub fn choose(
        &mut self,
        t: f64,
        candidates: &[Motion],
        motion_at: impl Fn(&Vec3) -> Motion,
    ) -> Result<(Motion, Decision), ReconError> {
        let separation = |k: usize| {
            candidates
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != k)
                .map(|(_, c)| (c.ang_rate - candidates[k].ang_rate).norm())
                .fold(f64::INFINITY, f64::min)
        };
        if let Some((t1, first)) = self.pending.take() {
            // Reconsider the first sample: the candidate that best integrates to one of ours.
            let dt = t - t1;
            let miss = |a: &Motion| {
                candidates
                    .iter()
                    .map(|c| {
                        (c.ang_rate - a.ang_rate - (a.ang_accel + c.ang_accel) * (dt / 2.0)).norm()
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            if !candidates.is_empty() {
                let i = argmin(first.iter().map(miss));
                self.state = Some(State {
                    t: t1,
                    omega: first[i].ang_rate,
                    ang_accel: first[i].ang_accel,
                });
            }
        }
        let Some(prev) = self.state else {
            if candidates.is_empty() {
                return Err(ReconError::NoRealSolution { t });
            }
            let k = match self.initial_rate {
                Some(w0) => {
                    let k = argmin(candidates.iter().map(|c| (c.ang_rate - w0).norm()));
                    if !plausible(&candidates[k].ang_rate, &w0) {
                        // No candidate continues the given initial rate (inconsistent data: a
                        // mis-mounted layout): start from the initial rate itself.
                        let m = motion_at(&w0);
                        if !m.is_finite() {
                            return Err(ReconError::NoRealSolution { t });
                        }
                        self.state = Some(State {
                            t,
                            omega: w0,
                            ang_accel: m.ang_accel,
                        });
                        let sep = candidates
                            .iter()
                            .map(|c| (c.ang_rate - w0).norm())
                            .fold(f64::INFINITY, f64::min);
                        return Ok((
                            m,
                            Decision {
                                index: None,
                                ambiguous: true,
                                separation: sep,
                            },
                        ));
                    }
                    k
                }
                None => match self.resume.take() {
                    // After a gap: the candidate nearest the last Ω (whatever its distance: Ω
                    // may have moved arbitrarily during the gap); the next sample reconsiders it
                    // by the dynamics, which fixes the sign.
                    Some(w) => argmin(candidates.iter().map(|c| (c.ang_rate - w).norm())),
                    None => first_sample_rule(candidates),
                },
            };
            let m = candidates[k];
            self.state = Some(State {
                t,
                omega: m.ang_rate,
                ang_accel: m.ang_accel,
            });
            if self.initial_rate.is_none() {
                self.pending = Some((t, candidates.to_vec()));
            }
            return Ok((
                m,
                Decision {
                    index: Some(k),
                    ambiguous: false,
                    separation: separation(k),
                },
            ));
        };
        let dt = t - prev.t;
        let predicted = |c: &Motion| prev.omega + (prev.ang_accel + c.ang_accel) * (dt / 2.0);
        let misses: Vec<f64> = candidates
            .iter()
            .map(|c| (c.ang_rate - predicted(c)).norm())
            .collect();
        let scale = prev.omega.norm().max(1.0);
        let gate = (GATE_FACTOR * self.error).max(GATE_FLOOR * scale);
        // A candidate farther from the explicit prediction `Ω_prev + dt Ω̇_prev` (which does not
        // use the candidate's own Ω̇) than the prediction's own size plus 1 rad/s is not a
        // plausible continuation, whatever its own Ω̇ says: on inconsistent data (a mis-mounted
        // layout) a polished branch can run far along a flat valley of the residual, and its
        // back-substituted Ω̇ is then meaningless. On consistent data the bound never binds
        // (Ω moves by dt·|Ω̇| per sample).
        let explicit = prev.omega + prev.ang_accel * dt;
        let ok: Vec<bool> = candidates
            .iter()
            .map(|c| plausible(&c.ang_rate, &explicit))
            .collect();
        let reacquire = self.coasting >= MAX_COAST;
        let best = if reacquire {
            // Re-acquire by distance to the explicit prediction.
            let dist = candidates.iter().map(|c| (c.ang_rate - explicit).norm());
            (!candidates.is_empty())
                .then(|| argmin(dist))
                .filter(|&k| ok[k])
        } else {
            let gated = misses
                .iter()
                .zip(&ok)
                .map(|(&d, &p)| if p { d } else { f64::INFINITY });
            (!candidates.is_empty())
                .then(|| argmin(gated))
                .filter(|&k| ok[k])
        };
        match best {
            Some(k) if reacquire || misses[k] <= gate => {
                let d1 = misses[k];
                let limit = AMBIGUITY_FACTOR * d1.max(self.error) + 1e-12 * scale;
                let ambiguous = reacquire
                    || misses
                        .iter()
                        .enumerate()
                        .any(|(j, &d)| j != k && d <= limit);
                let m = candidates[k];
                self.error = if reacquire {
                    d1
                } else {
                    d1.max(ERROR_DECAY * self.error)
                };
                self.coasting = 0;
                self.state = Some(State {
                    t,
                    omega: if ambiguous && !reacquire {
                        predicted(&m)
                    } else {
                        m.ang_rate
                    },
                    ang_accel: m.ang_accel,
                });
                Ok((
                    m,
                    Decision {
                        index: Some(k),
                        ambiguous,
                        separation: separation(k),
                    },
                ))
            }
            _ => {
                // Coast: every candidate is ruled out by the dynamics.
                let first = motion_at(&(prev.omega + prev.ang_accel * dt));
                let w = prev.omega + (prev.ang_accel + first.ang_accel) * (dt / 2.0);
                let m = motion_at(&w);
                if !m.is_finite() {
                    return Err(ReconError::NoRealSolution { t });
                }
                self.coasting += 1;
                self.state = Some(State {
                    t,
                    omega: w,
                    ang_accel: m.ang_accel,
                });
                let sep = candidates
                    .iter()
                    .map(|c| (c.ang_rate - w).norm())
                    .fold(f64::INFINITY, f64::min);
                Ok((
                    m,
                    Decision {
                        index: None,
                        ambiguous: true,
                        separation: sep,
                    },
                ))
            }
        }
    }
}

/// Whether `omega` is a plausible continuation of the prediction `predicted`: within
/// [`REACQUIRE_RADIUS`] `· (|predicted| + 1 rad/s)` of it.
fn plausible(omega: &Vec3, predicted: &Vec3) -> bool {
    (omega - predicted).norm() <= REACQUIRE_RADIUS * (predicted.norm() + 1.0)
}

fn argmin(values: impl Iterator<Item = f64>) -> usize {
    values
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |(bi, bv), (i, v)| {
                if v < bv { (i, v) } else { (bi, bv) }
            },
        )
        .0
}

/// Smallest `|Ω|`; among a `±` pair the one whose largest-magnitude component is positive.
fn first_sample_rule(candidates: &[Motion]) -> usize {
    let key = |c: &Motion| {
        let w = c.ang_rate;
        let big = w
            .iter()
            .copied()
            .fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a });
        // Sort by magnitude first (relative tie tolerance), then prefer a positive component.
        (w.norm(), if big >= 0.0 { 0.0 } else { 1.0 })
    };
    let mut best = 0;
    for (i, c) in candidates.iter().enumerate().skip(1) {
        let (n, s) = key(c);
        let (bn, bs) = key(&candidates[best]);
        if n < bn * (1.0 - 1e-9) || (n <= bn * (1.0 + 1e-9) && s < bs) {
            best = i;
        }
    }
    best
}

/// Per-sample forgetting factor of [`RateTrack`]: the track remembers about the last
/// `1/(1 − FORGET) = 20` samples.
pub const FORGET: f64 = 0.95;

/// A smoothed track of `Ω` through the reported per-sample estimates, which chooses among the
/// local minima of a sample's cost (`auto` for N ≥ 10).
///
/// The per-sample estimates `Ω_k` have independent errors of covariance `J_k⁻¹` (`J_k` the
/// Fisher information of the sample at `Ω_k`), and `Ω̇ = f_k(Ω)` is known from each sample once
/// `Ω` is (the back-substitution). The track is the information filter for `Ω` with these
/// estimates as measurements and the integral of `Ω̇` as the dynamics: from the fused
/// `(Ω̂_k, Λ_k)`,
///
/// - **prediction**: `Ω̄ = Ω̂_k + dt (f_k(Ω̂_k) + f_{k+1}(Ω̂_k + dt f_k(Ω̂_k)))/2` (the trapezoid
///   rule), its error propagated by `F = I + dt (D_k + D_{k+1})/2` with `D = ∂f/∂Ω` (an error of
///   `Ω̂` is an error of every `Ω̇` derived from it), the information faded by [`FORGET`] per
///   sample for what the model leaves out, `Λ_F = FORGET · F⁻ᵀ Λ_k F⁻¹`, and the noise of the
///   two back-substituted `Ω̇` added, `Λ̄ = (Λ_F⁻¹ + dt² C/2)⁻¹` (`C` the covariance of one
///   sample's `Ω̇` at a given `Ω`);
/// - **update** with the estimate reported at `k+1`: `Λ_{k+1} = Λ̄ + J`, `Ω̂_{k+1} =
///   Λ_{k+1}⁻¹ (Λ̄ Ω̄ + J Ω_{k+1})`.
///
/// `Λ` is about 20 single samples' information, so the prediction is several times more
/// precise than any one estimate, which is what tells two nearby local minima of one sample's
/// cost apart. A singular `J` or `Λ` (at `Ω = 0`) is no trouble: no inverse of either is formed.
#[derive(Clone, Copy, Debug)]
pub struct RateTrack {
    t: f64,
    omega: Vec3,
    ang_accel: Vec3,
    jacobian: Mat3,
    info: Mat3,
}

/// The prediction of a [`RateTrack`] at the time of a new sample.
#[derive(Clone, Copy, Debug)]
pub struct Prediction {
    /// The predicted `Ω̄`.
    pub omega: Vec3,
    /// Its information `Λ̄`.
    pub info: Mat3,
}

impl RateTrack {
    /// A track at time `t` from the fused `omega` of information `info`; `ang_accel` and
    /// `jacobian` are `f(Ω)` and `∂f/∂Ω` at `omega` for this sample's data.
    pub fn new(t: f64, omega: Vec3, info: Mat3, ang_accel: Vec3, jacobian: Mat3) -> Self {
        Self {
            t,
            omega,
            ang_accel,
            jacobian,
            info,
        }
    }

    /// The explicit prediction `Ω̂ + dt f(Ω̂)` at `t`.
    pub fn extrapolate(&self, t: f64) -> Vec3 {
        self.omega + self.ang_accel * (t - self.t)
    }

    /// The prediction at `t`; `next(Ω)` gives `f(Ω)` and `∂f/∂Ω` for the new sample's data;
    /// `noise` is the covariance of one sample's `f(Ω)` at a given `Ω` in the units of the
    /// information (`Projection::ang_accel_covariance`).
    pub fn predict(
        &self,
        t: f64,
        next: impl Fn(&Vec3) -> (Vec3, Mat3),
        noise: &Mat3,
    ) -> Prediction {
        let dt = t - self.t;
        let (a1, d1) = next(&self.extrapolate(t));
        let omega = self.omega + (self.ang_accel + a1) * (dt / 2.0);
        let f = Mat3::identity() + (self.jacobian + d1) * (dt / 2.0);
        let faded = match f.try_inverse() {
            Some(fi) => fi.transpose() * self.info * fi * FORGET,
            None => Mat3::zeros(),
        };
        // The noise of the two `Ω̇` of the trapezoid, `Q = dt² C / 2`:
        // `Λ̄ = (Λ_F⁻¹ + Q)⁻¹ = Λ_F (I + Q Λ_F)⁻¹`, with no inverse of `Λ_F` (singular at
        // `Ω = 0`). Without it a contracting `F` (an error of `Ω̂` that the back-substituted
        // `Ω̇` partly undoes) grew `Λ̄` without bound: 10²¹ times one sample's information
        // after a few hundred samples on a layout at N = 10, so that the prediction, far off by
        // then, was taken for exact.
        let q = noise * (dt * dt / 2.0);
        let info = match (Mat3::identity() + q * faded).try_inverse() {
            Some(m) => faded * m,
            None => faded,
        };
        Prediction {
            omega,
            info: (info + info.transpose()) / 2.0,
        }
    }
}

impl Prediction {
    /// The squared Mahalanobis distance of an estimate `omega` of information `info` from the
    /// prediction: `δᵀ (Λ̄⁻¹ + J⁻¹)⁻¹ δ`, `δ = Ω − Ω̄`, written `δᵀ Λ̄ (Λ̄ + J)⁻¹ J δ`. Zero when
    /// `Λ̄ + J` is singular (no information on either side).
    pub fn distance(&self, omega: &Vec3, info: &Mat3) -> f64 {
        let d = omega - self.omega;
        match (self.info + info).cholesky() {
            Some(c) => (self.info * d).dot(&c.solve(&(info * d))),
            None => 0.0,
        }
    }

    /// The fused `Ω̂ = (Λ̄ + J)⁻¹ (Λ̄ Ω̄ + J Ω)` and its information `Λ̄ + J` (`omega` itself when
    /// `Λ̄ + J` is singular).
    pub fn fuse(&self, omega: &Vec3, info: &Mat3) -> (Vec3, Mat3) {
        let sum = self.info + info;
        let w = match sum.cholesky() {
            Some(c) => c.solve(&(self.info * self.omega + info * omega)),
            None => *omega,
        };
        (w, sum)
    }
}
