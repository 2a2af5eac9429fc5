//! Recognising a special arrangement in a layout: which sensor fills which slot of the nominal
//! geometry, with what sign, and undoing the instrument errors of each.

use kinematics::{Layout, Vec3};
use recon::ReconError;

/// Tolerance of the arrangement check: every sensitive direction within this angle (rad) of
/// the nominal one (or its opposite), and every position within this fraction of the
/// arrangement's size of the nominal point. The closed forms are exact only on the exact
/// geometry; a measured layout that is off by more should use a general solver.
pub const ARRANGEMENT_TOL: f64 = 1e-6;

/// The slot map of a layout listed in slot order.
const IN_ORDER: [usize; 9] = [0, 1, 2, 3, 4, 5, 6, 7, 8];

/// Which layout sensor sits in each of the nine slots, and how to turn its raw output into the
/// ideal reading along the slot's nominal direction: `p = (y − bias)·gain`, `gain = ±1/scale`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SlotMap {
    pub index: [usize; 9],
    pub gain: [f64; 9],
    pub bias: [f64; 9],
    /// `index` is `0, 1, …, 8` (compared once here, not per sample).
    in_order: bool,
}

impl SlotMap {
    pub fn new(layout: &Layout, index: [usize; 9], sign: [f64; 9]) -> Self {
        let s = layout.sensors();
        Self {
            index,
            gain: std::array::from_fn(|i| sign[i] / s[index[i]].scale()),
            bias: std::array::from_fn(|i| s[index[i]].bias()),
            in_order: index == IN_ORDER,
        }
    }

    /// The ideal slot readings of one sample (checked for length and finiteness).
    #[inline(always)]
    pub fn ideal(&self, n: usize, y: &[f64]) -> Result<[f64; 9], ReconError> {
        // Layouts listed in slot order (the presets, most real files) need no gather: a fixed
        // array the compiler can read without bounds checks, a tenth of a closed form's cost.
        // Inline in the solver's step, so the nine readings stay in registers.
        if let Ok(y9) = <&[f64; 9]>::try_from(y)
            && self.in_order
            && n == 9
        {
            // One test of the outputs' sum instead of nine: a sum of finite numbers is finite
            // unless it overflows, one with an infinite or NaN term is not. Only where it
            // fails are the outputs tested one by one (finite outputs near 1e308 pass there).
            let sum = y9.iter().sum::<f64>();
            if zero_if_finite(sum) != 0.0 && y9.iter().any(|v| !v.is_finite()) {
                return Err(non_finite(y));
            }
            return Ok(std::array::from_fn(|i| {
                (y9[i] - self.bias[i]) * self.gain[i]
            }));
        }
        self.ideal_gathered(n, y)
    }

    /// [`ideal`](Self::ideal) for a layout in any order (or a sample of the wrong length).
    #[inline(never)]
    fn ideal_gathered(&self, n: usize, y: &[f64]) -> Result<[f64; 9], ReconError> {
        if y.len() != n {
            return Err(ReconError::WrongLength {
                expected: n,
                got: y.len(),
            });
        }
        if y.iter().any(|v| !v.is_finite()) {
            return Err(non_finite(y));
        }
        Ok(std::array::from_fn(|i| {
            (y[self.index[i]] - self.bias[i]) * self.gain[i]
        }))
    }

    /// The 1-σ noise of each slot's ideal reading, from the per-sensor noise in layout order.
    pub fn noise(&self, noise: &[f64]) -> [f64; 9] {
        std::array::from_fn(|i| noise[self.index[i]] * self.gain[i].abs())
    }
}

/// `v − v`: zero for a finite `v`, NaN for ±∞ and NaN, so a sum of these is zero exactly
/// when every term is finite (one comparison for many values).
#[inline(always)]
#[allow(clippy::eq_op)]
pub(crate) fn zero_if_finite(v: f64) -> f64 {
    v - v
}

/// The error for a sample with a non-finite output, naming the first.
#[cold]
fn non_finite(y: &[f64]) -> ReconError {
    let j = y.iter().position(|v| !v.is_finite()).unwrap_or(0);
    ReconError::NonFinite {
        what: format!("output {j} of the sample"),
    }
}

/// `+1` or `−1` when `d` is within [`ARRANGEMENT_TOL`] of `±u` (both unit), else `None`.
pub(crate) fn parallel_sign(d: &Vec3, u: &Vec3) -> Option<f64> {
    (d.cross(u).norm() <= ARRANGEMENT_TOL).then(|| d.dot(u).signum())
}

pub(crate) fn not_this(arrangement: &str, reason: impl Into<String>) -> ReconError {
    ReconError::NotThisArrangement {
        arrangement: arrangement.into(),
        reason: reason.into(),
    }
}

/// Checks the options of the closed-form solvers: the one check every solver shares
/// ([`recon::Options::check`]).
pub(crate) fn check_options(layout: &Layout, opts: &recon::Options) -> Result<(), ReconError> {
    opts.check(layout)
}

/// `dt` since the previous sample (`None` at the first). The time itself is checked once, by
/// [`recon::Driver`] (finite, increasing, no gap), which drives every solver.
pub(crate) fn time_step(previous: Option<f64>, t: f64) -> Result<Option<f64>, ReconError> {
    Ok(previous.map(|p| t - p))
}
