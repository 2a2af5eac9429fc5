//! Motion generation and simulated accelerometer outputs.
//!
//! # The paper's motion generator (NLR-TP-98343 p. 5; decisions in `docs/derivations.md`)
//!
//! Each of the six components `σ_L x, y, z, Ω̇ x, y, z` is described by eight numbers
//! `a d s a1 f1 a2 f2 ns` ([`PaperComponent`]). At sample `i` (time `t_i = i·dt`) its value is
//!
//! ```text
//! block(i) + [i ≥ s]·(a1 sin 2πf1(t_i − t_s) + a2 sin 2πf2(t_i − t_s)) + ns·U(−1, 1)
//! ```
//!
//! The block function ([`block_function`]) is `d` zero samples, then for `m = 1, 2, 3`: `m·d`
//! samples at `+A`, `2m·d` at zero, `m·d` at `−A`, `2m·d` at zero: `37·d` samples with `A = a`,
//! repeated with `A = 2a`, `3a`, … until the record ends. For a component that is a block only
//! (`a1 = a2 = 0`) noise is added only where the block is non-zero. `Ω̇` is integrated to `Ω`
//! ([`integrate`]; trapezoid by default, `Ω(0) = Ω₀`), with no extra noise.
//!
//! Other components ([`Component`]): sums of sines with an exact integral, steps, constants; a
//! constant spin is a zero `Ω̇` with `Ω₀ ≠ 0`.
//!
//! # Instrument simulation
//! [`sensor_outputs`] evaluates `y = k·p + b` for every sensor of a [`Layout`] with optional
//! white Gaussian or uniform noise; [`perturb_layout`] draws mounting and instrument errors.
//!
//! # Streaming and overflow
//! [`MotionStream`] and [`OutputStream`] yield the same numbers one sample at a time in
//! constant memory (records of any length, up to [`MAX_SAMPLES`]); [`generate_motion`] and
//! [`sensor_outputs`] collect them. A value that is not finite (finite options and profile
//! values that overflow once combined: `i·dt`, a sine's argument, the integrated rate, a sensor
//! far out on a fast spin) is refused as [`SimError::Overflow`] naming the quantity and the
//! sample, never returned as inf or NaN.
//!
//! All randomness comes from ChaCha8 generators seeded by the caller: the same seed gives the
//! same numbers, bit for bit, on every platform. Each use draws from its own stream
//! ([`Stream`]), so adding sensor noise does not change the motion; each motion component
//! draws from its own sub-stream, so the motion can be generated sample by sample.
//!
//! # Example
//! ```
//! use kinematics::{Layout, Sensor, Vec3};
//! use simgen::{MotionOptions, MotionProfile, SensorNoise, generate_motion, sensor_outputs};
//!
//! let profile = MotionProfile::paper();
//! let record = generate_motion(&profile, &MotionOptions::paper()).unwrap();
//! assert_eq!(record.len(), 100);
//! let layout = Layout::new(vec![Sensor::new("a1", Vec3::new(0.3, 0.0, 0.0), Vec3::y()).unwrap()]).unwrap();
//! let data = sensor_outputs(&layout, &record.motion, SensorNoise::None, 0);
//! assert_eq!(data.len(), 100);
//! ```

pub mod process;

use kinematics::{Layout, Motion, Sensor, SensorModel, Vec3};
use nalgebra::{Rotation3, Unit};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

pub mod impact;

/// Errors from building a profile or generating a record.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A paper coefficient that must be a non-negative integer (d or s) is not.
    #[error("paper coefficient {what} = {value} must be a non-negative integer")]
    NotACount {
        /// `"d"` or `"s"`.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A number of the profile or options is NaN or infinite.
    #[error("{what} is not finite")]
    NonFinite {
        /// Which quantity.
        what: String,
    },
    /// The sample interval is not positive.
    #[error("sample interval dt = {dt} must be positive")]
    BadDt {
        /// The offending value.
        dt: f64,
    },
    /// No samples were asked for.
    #[error("the number of samples must be at least 1")]
    NoSamples,
    /// The exact integrator was asked for a profile that has no closed-form integral.
    #[error(
        "component {component} has no closed-form integral; use the trapezoid or cubic integrator"
    )]
    NoExactIntegral {
        /// Component name.
        component: &'static str,
    },
    /// Times that must increase do not.
    #[error("{what} must be strictly increasing")]
    Unordered {
        /// Which quantity.
        what: String,
    },
    /// More samples than the record's times can tell apart.
    #[error("{samples} samples is more than {max}, the most whose sample times i·dt stay distinct")]
    TooManySamples {
        /// The count asked for.
        samples: usize,
        /// [`MAX_SAMPLES`].
        max: usize,
    },
    /// A generated value overflowed (finite options and profile whose values, combined, are
    /// beyond floating point): refused rather than written as inf or NaN.
    #[error(
        "{what} at sample {sample} is {value}: the options, profile or layout are too extreme to \
         simulate in floating point"
    )]
    Overflow {
        /// Which quantity (`time`, a component name, `ang_rate`, a sensor's output).
        what: String,
        /// The sample index.
        sample: usize,
        /// The non-finite value (inf, -inf or NaN).
        value: f64,
    },
    /// A noise level or tolerance is negative.
    #[error("{what} = {value} must be non-negative")]
    Negative {
        /// Which quantity.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
}

/// The names of the six motion components, in the order of [`MotionProfile::components`].
pub const COMPONENT_NAMES: [&str; 6] = [
    "accel_x",
    "accel_y",
    "accel_z",
    "ang_accel_x",
    "ang_accel_y",
    "ang_accel_z",
];

/// The paper's coefficient array (p. 9): rows `σ_L x, y, z, Ω̇ x, y, z`, columns
/// `a d s a1 f1 a2 f2 ns`.
pub const PAPER_COEFFICIENTS: [[f64; 8]; 6] = [
    [1.0, 3.0, 0.0, 0.5, 0.03, 0.1, 0.02, 0.0],
    [0.5, 1.0, 5.0, 0.5, 0.04, 0.2, 0.03, 0.0],
    [0.5, 1.0, 10.0, 0.3, 0.03, 0.2, 0.01, 0.0],
    [0.0, 0.0, 20.0, 2.0, 0.05, 0.1, 0.02, 0.0],
    [0.0, 0.0, 30.0, 1.0, 0.05, 0.3, 0.01, 0.0],
    [0.1, 2.0, 30.0, 1.0, 0.05, 0.3, 0.33, 0.0],
];

/// The value at sample `i` of the paper's block function with base amplitude `a` and block
/// length `d` (see the crate doc). Zero when `a = 0` or `d = 0`.
pub fn block_function(a: f64, d: usize, i: usize) -> f64 {
    if d == 0 || a == 0.0 {
        return 0.0;
    }
    let period = 37 * d;
    let amp = a * (i / period + 1) as f64;
    let mut j = i % period;
    if j < d {
        return 0.0;
    }
    j -= d;
    for m in 1..=3 {
        let len = m * d;
        for (sign, span) in [(1.0, len), (0.0, 2 * len), (-1.0, len), (0.0, 2 * len)] {
            if j < span {
                return sign * amp;
            }
            j -= span;
        }
    }
    unreachable!("the 37·d period is covered by the leading d and the three 6·m·d cycles")
}

/// One row of the paper's coefficient array: `a d s a1 f1 a2 f2 ns`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; 8]", into = "[f64; 8]")]
pub struct PaperComponent {
    /// Base amplitude of the block function.
    pub a: f64,
    /// Block length in samples.
    pub d: usize,
    /// Index of the sample at which the sinusoids start.
    pub s: usize,
    /// Amplitude of the first sinusoid.
    pub a1: f64,
    /// Frequency of the first sinusoid, Hz (cycles per sample when dt = 1 s).
    pub f1: f64,
    /// Amplitude of the second sinusoid.
    pub a2: f64,
    /// Frequency of the second sinusoid, Hz.
    pub f2: f64,
    /// Amplitude of the uniform noise.
    pub ns: f64,
}

fn count(what: &'static str, value: f64) -> Result<usize, SimError> {
    if value.is_finite() && value >= 0.0 && value.fract() == 0.0 && value < 1e15 {
        Ok(value as usize)
    } else {
        Err(SimError::NotACount { what, value })
    }
}

impl TryFrom<[f64; 8]> for PaperComponent {
    type Error = SimError;
    fn try_from(r: [f64; 8]) -> Result<Self, SimError> {
        for (k, v) in r.iter().enumerate() {
            if !v.is_finite() {
                return Err(SimError::NonFinite {
                    what: format!(
                        "paper coefficient {}",
                        ["a", "d", "s", "a1", "f1", "a2", "f2", "ns"][k]
                    ),
                });
            }
        }
        if r[7] < 0.0 {
            return Err(SimError::Negative {
                what: "noise amplitude ns",
                value: r[7],
            });
        }
        Ok(Self {
            a: r[0],
            d: count("d", r[1])?,
            s: count("s", r[2])?,
            a1: r[3],
            f1: r[4],
            a2: r[5],
            f2: r[6],
            ns: r[7],
        })
    }
}

impl From<PaperComponent> for [f64; 8] {
    fn from(c: PaperComponent) -> Self {
        [c.a, c.d as f64, c.s as f64, c.a1, c.f1, c.a2, c.f2, c.ns]
    }
}

impl PaperComponent {
    /// Whether the component is a block function only (no sinusoids): then noise is added only
    /// where the block is non-zero.
    pub fn is_block_only(&self) -> bool {
        self.a1 == 0.0 && self.a2 == 0.0
    }
}

/// One sinusoid `amplitude · sin(2π frequency t + phase)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    /// Amplitude, in the component's unit.
    pub amplitude: f64,
    /// Frequency, Hz.
    pub frequency: f64,
    /// Phase at t = 0, rad.
    #[serde(default)]
    pub phase: f64,
}

/// A step: from time `t` (s) on the component holds `value` (until the next step).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// Time at which the step takes effect, s.
    pub t: f64,
    /// Value from then on.
    pub value: f64,
}

/// How one motion component varies in time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Component {
    /// Identically zero.
    #[default]
    Zero,
    /// A constant value.
    Constant {
        /// The value.
        value: f64,
    },
    /// The paper's block + two sinusoids + noise, from its eight coefficients.
    Paper {
        /// `a d s a1 f1 a2 f2 ns`.
        coefficients: PaperComponent,
    },
    /// A sum of sinusoids (smooth, with an exact integral).
    Sines {
        /// The terms.
        terms: Vec<Sine>,
    },
    /// Piecewise constant: `initial` before the first step, each step's value from its time on.
    Steps {
        /// Value before the first step.
        #[serde(default)]
        initial: f64,
        /// The steps, in increasing time.
        steps: Vec<Step>,
    },
}

/// Disturbances of the paper's calibration cases, applied to [`Component::Paper`] components.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Perturbation {
    /// Half-width `x` of the uniform disturbance `U(−x, x)` added, independently at every
    /// sample, to the block value where it is non-zero and to the sum of the sinusoids where it
    /// is active (the paper's case 1 with x = 0.01). Zero: none.
    pub amplitude: f64,
    /// Factor on every frequency (the paper's case 3: 1.02 and 1.01). One: none.
    pub frequency_factor: f64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            amplitude: 0.0,
            frequency_factor: 1.0,
        }
    }
}

/// The random streams of one seed: each use draws from its own, so they do not interact.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// The `ns` noise of the motion components.
    MotionNoise = 1,
    /// The [`Perturbation`] amplitude disturbances.
    Perturbation = 2,
    /// Sensor output noise.
    SensorNoise = 3,
    /// Mounting and instrument errors ([`perturb_layout`]).
    Mounting = 4,
    /// Random layouts and profiles.
    Design = 5,
}

/// A ChaCha8 generator for `seed` on stream `stream`.
pub fn rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream as u64);
    r
}

/// A ChaCha8 generator for `seed` on stream `stream`, sub-stream `sub` (one per motion
/// component, so each component's draws do not depend on how many the others made; sub-stream
/// 0 is the stream itself).
fn sub_rng(seed: u64, stream: Stream, sub: usize) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream as u64 | ((sub as u64) << 32));
    r
}

impl Component {
    /// The value at sample `i`, time `t`, without noise or perturbation; `dt` locates the
    /// paper component's start time `t_s = s·dt`.
    fn clean(&self, i: usize, t: f64, dt: f64, freq_factor: f64) -> (f64, f64) {
        match self {
            Component::Zero => (0.0, 0.0),
            Component::Constant { value } => (*value, 0.0),
            Component::Paper { coefficients: c } => {
                let block = block_function(c.a, c.d, i);
                let periodic = if i >= c.s {
                    let tau = t - c.s as f64 * dt;
                    c.a1 * (TAU * c.f1 * freq_factor * tau).sin()
                        + c.a2 * (TAU * c.f2 * freq_factor * tau).sin()
                } else {
                    0.0
                };
                (block, periodic)
            }
            Component::Sines { terms } => (
                terms
                    .iter()
                    .map(|s| s.amplitude * (TAU * s.frequency * freq_factor * t + s.phase).sin())
                    .sum(),
                0.0,
            ),
            Component::Steps { initial, steps } => (
                steps
                    .iter()
                    .rfind(|s| s.t <= t)
                    .map_or(*initial, |s| s.value),
                0.0,
            ),
        }
    }

    /// The exact integral of the component from 0 to `t`, where one exists.
    pub fn integral(&self, t: f64) -> Option<f64> {
        match self {
            Component::Zero => Some(0.0),
            Component::Constant { value } => Some(value * t),
            Component::Sines { terms } => Some(
                terms
                    .iter()
                    .map(|s| {
                        let w = TAU * s.frequency;
                        if w == 0.0 {
                            s.amplitude * s.phase.sin() * t
                        } else {
                            s.amplitude * (s.phase.cos() - (w * t + s.phase).cos()) / w
                        }
                    })
                    .sum(),
            ),
            Component::Steps { initial, steps } => {
                let mut acc = 0.0;
                let mut level = *initial;
                let mut from = 0.0;
                for s in steps.iter().filter(|s| s.t <= t) {
                    let start = s.t.max(0.0);
                    acc += level * (start - from).max(0.0);
                    from = from.max(start);
                    level = s.value;
                }
                Some(acc + level * (t - from))
            }
            Component::Paper { .. } => None,
        }
    }

    fn check(&self, name: &str) -> Result<(), SimError> {
        let bad = |what: &str| SimError::NonFinite {
            what: format!("{name}: {what}"),
        };
        match self {
            Component::Zero | Component::Paper { .. } => Ok(()),
            Component::Constant { value } if !value.is_finite() => Err(bad("value")),
            Component::Constant { .. } => Ok(()),
            Component::Sines { terms } => terms
                .iter()
                .all(|s| s.amplitude.is_finite() && s.frequency.is_finite() && s.phase.is_finite())
                .then_some(())
                .ok_or_else(|| bad("sine term")),
            Component::Steps { initial, steps } => {
                if !(initial.is_finite()
                    && steps.iter().all(|s| s.t.is_finite() && s.value.is_finite()))
                {
                    return Err(bad("step"));
                }
                if steps.windows(2).any(|w| w[1].t <= w[0].t) {
                    return Err(SimError::Unordered {
                        what: format!("{name}: step times"),
                    });
                }
                Ok(())
            }
        }
    }
}

/// The six components of a motion: `σ_L x, y, z`, then `Ω̇ x, y, z`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MotionProfile {
    /// Components in the order of [`COMPONENT_NAMES`].
    pub components: [Component; 6],
}

impl MotionProfile {
    /// The paper's example motion ([`PAPER_COEFFICIENTS`]).
    pub fn paper() -> Self {
        Self::from_paper_rows(&PAPER_COEFFICIENTS).expect("the paper's array is valid")
    }

    /// A profile from a 6×8 coefficient array in the paper's format.
    pub fn from_paper_rows(rows: &[[f64; 8]; 6]) -> Result<Self, SimError> {
        let mut components: [Component; 6] = Default::default();
        for (c, r) in components.iter_mut().zip(rows) {
            *c = Component::Paper {
                coefficients: PaperComponent::try_from(*r)?,
            };
        }
        Ok(Self { components })
    }

    /// A smooth random profile: every component a sum of `terms` sines with random phases,
    /// frequencies in `[0.2, 1]·max_freq` Hz, and amplitudes summing to at most `accel_amp`
    /// (m/s²) for σ_L and `ang_accel_amp` (rad/s²) for Ω̇.
    pub fn random_sines(
        seed: u64,
        terms: usize,
        accel_amp: f64,
        ang_accel_amp: f64,
        max_freq: f64,
    ) -> Self {
        let mut r = rng(seed, Stream::Design);
        let mut components: [Component; 6] = Default::default();
        for (k, c) in components.iter_mut().enumerate() {
            let amp = if k < 3 { accel_amp } else { ang_accel_amp };
            let mut raw: Vec<f64> = (0..terms).map(|_| r.random_range(0.1..1.0)).collect();
            let total: f64 = raw.iter().sum();
            raw.iter_mut()
                .for_each(|a| *a *= amp / total.max(f64::MIN_POSITIVE));
            *c = Component::Sines {
                terms: raw
                    .into_iter()
                    .map(|amplitude| Sine {
                        amplitude,
                        frequency: max_freq * r.random_range(0.2..1.0),
                        phase: r.random_range(0.0..TAU),
                    })
                    .collect(),
            };
        }
        Self { components }
    }

    /// Checks every number of the profile.
    pub fn validate(&self) -> Result<(), SimError> {
        for (c, name) in self.components.iter().zip(COMPONENT_NAMES) {
            c.check(name)?;
        }
        Ok(())
    }

    /// The exact `Ω(t) = Ω₀ + ∫₀ᵗ Ω̇`, where every angular-acceleration component has a closed
    /// form ([`Component::integral`]).
    pub fn exact_rate(&self, t: f64, initial_rate: Vec3) -> Result<Vec3, SimError> {
        let mut w = initial_rate;
        for k in 0..3 {
            w[k] += self.components[3 + k]
                .integral(t)
                .ok_or(SimError::NoExactIntegral {
                    component: COMPONENT_NAMES[3 + k],
                })?;
        }
        Ok(w)
    }
}

/// How `Ω̇` samples become `Ω`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Trapezoidal rule on the samples (second order; the default, as decided for the paper).
    #[default]
    Trapezoid,
    /// Fourth order on the samples: each interval integrates the cubic through the four nearest
    /// samples (one-sided at the ends). Falls back to the trapezoid below four samples.
    Cubic,
    /// The closed-form integral of the profile (sines, steps, constants only).
    Exact,
}

/// Integrates equispaced samples `ang_accel` (interval `dt`) to rates, starting from `initial`.
/// [`Integrator::Exact`] is not a sample scheme and is treated as the cubic here.
pub fn integrate(ang_accel: &[Vec3], dt: f64, initial: Vec3, scheme: Integrator) -> Vec<Vec3> {
    let n = ang_accel.len();
    let mut out = Vec::with_capacity(n);
    if n == 0 {
        return out;
    }
    out.push(initial);
    let cubic = scheme != Integrator::Trapezoid && n >= 4;
    for i in 0..n - 1 {
        let inc = increment(i, n, dt, cubic, |k| ang_accel[k]);
        let next = out[i] + inc;
        out.push(next);
    }
    out
}

/// The samples interval `i → i+1` of [`integrate`] reads: `(first, last)` indices.
fn stencil(i: usize, n: usize, cubic: bool) -> (usize, usize) {
    if !cubic {
        (i, i + 1)
    } else if i == 0 {
        (0, 3)
    } else if i == n - 2 {
        (n - 4, n - 1)
    } else {
        (i - 1, i + 2)
    }
}

/// The increment of `Ω` over interval `i → i+1` of `n` samples (`f(k)`: `Ω̇` at sample `k`).
fn increment(i: usize, n: usize, dt: f64, cubic: bool, f: impl Fn(usize) -> Vec3) -> Vec3 {
    if !cubic {
        (f(i) + f(i + 1)) * (dt / 2.0)
    } else if i == 0 {
        (f(0) * 9.0 + f(1) * 19.0 - f(2) * 5.0 + f(3)) * (dt / 24.0)
    } else if i == n - 2 {
        (f(n - 4) - f(n - 3) * 5.0 + f(n - 2) * 19.0 + f(n - 1) * 9.0) * (dt / 24.0)
    } else {
        ((f(i) + f(i + 1)) * 13.0 - f(i - 1) - f(i + 2)) * (dt / 24.0)
    }
}

/// Options of [`generate_motion`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionOptions {
    /// Number of samples.
    pub samples: usize,
    /// Sample interval, s.
    pub dt: f64,
    /// `Ω` at the first sample, rad/s.
    pub initial_rate: Vec3,
    /// Integration scheme for `Ω̇ → Ω`.
    pub integrator: Integrator,
    /// Seed of every random draw.
    pub seed: u64,
    /// Disturbances of the paper's cases.
    pub perturbation: Perturbation,
}

impl MotionOptions {
    /// The paper's settings: 100 samples, dt = 1 s, Ω₀ = 0, trapezoid, seed 0.
    pub fn paper() -> Self {
        Self {
            samples: 100,
            dt: 1.0,
            initial_rate: Vec3::zeros(),
            integrator: Integrator::Trapezoid,
            seed: 0,
            perturbation: Perturbation::default(),
        }
    }
}

impl Default for MotionOptions {
    fn default() -> Self {
        Self::paper()
    }
}

/// A motion record: times and samples.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Record {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Motion at each time.
    pub motion: Vec<Motion>,
}

impl Record {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// Whether the record is empty.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// The most samples a record may have: `2^53`, beyond which the times `i·dt` are no longer
/// distinct for every `dt`. (A count this large is streamed, never held in memory.)
pub const MAX_SAMPLES: usize = 1 << 53;

/// Generates `opts.samples` samples of `profile` at `t_i = i·dt`, integrating `Ω̇` to `Ω`
/// (the samples of [`MotionStream`], collected).
pub fn generate_motion(profile: &MotionProfile, opts: &MotionOptions) -> Result<Record, SimError> {
    let stream = MotionStream::new(profile, opts)?;
    let n = stream.len();
    // The record is held in memory: refuse a count whose allocation would abort rather than
    // let the allocator do it (the streaming API has no such limit).
    let bytes = n.checked_mul(size_of::<Motion>() + size_of::<f64>());
    if bytes.is_none_or(|b| b > isize::MAX as usize) {
        return Err(SimError::TooManySamples {
            samples: n,
            max: isize::MAX as usize / (size_of::<Motion>() + 8),
        });
    }
    let mut record = Record {
        t: Vec::new(),
        motion: Vec::new(),
    };
    for sample in stream {
        let (t, m) = sample?;
        record.t.push(t);
        record.motion.push(m);
    }
    Ok(record)
}

/// The motion of [`generate_motion`], one sample at a time in constant memory: an iterator of
/// `(t_i, motion_i)`, or the [`SimError::Overflow`] of the first sample whose value is not
/// finite (the iterator ends after an error).
///
/// The cubic integrator reads two samples ahead, so the stream keeps a window of at most six
/// samples of `Ω̇`; the numbers are those of [`integrate`], bit for bit.
#[derive(Clone, Debug)]
pub struct MotionStream<'a> {
    profile: &'a MotionProfile,
    opts: MotionOptions,
    n: usize,
    cubic: bool,
    noise_rngs: Vec<ChaCha8Rng>,
    pert_rngs: Vec<ChaCha8Rng>,
    /// The six component values of samples `first .. first + window.len()`.
    window: std::collections::VecDeque<[f64; 6]>,
    first: usize,
    /// The next sample to emit.
    next: usize,
    /// `Ω` of the last sample emitted.
    rate: Vec3,
    done: bool,
}

impl<'a> MotionStream<'a> {
    /// Checks the profile and options (as [`generate_motion`]) and prepares the stream.
    pub fn new(profile: &'a MotionProfile, opts: &MotionOptions) -> Result<Self, SimError> {
        profile.validate()?;
        if opts.samples == 0 {
            return Err(SimError::NoSamples);
        }
        if opts.samples > MAX_SAMPLES {
            return Err(SimError::TooManySamples {
                samples: opts.samples,
                max: MAX_SAMPLES,
            });
        }
        if !(opts.dt.is_finite() && opts.dt > 0.0) {
            return Err(SimError::BadDt { dt: opts.dt });
        }
        if !opts.initial_rate.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFinite {
                what: "initial rate".into(),
            });
        }
        let p = opts.perturbation;
        if !(p.amplitude.is_finite() && p.frequency_factor.is_finite()) {
            return Err(SimError::NonFinite {
                what: "perturbation".into(),
            });
        }
        if p.amplitude < 0.0 {
            return Err(SimError::Negative {
                what: "perturbation amplitude",
                value: p.amplitude,
            });
        }
        if opts.integrator == Integrator::Exact {
            profile.exact_rate(0.0, opts.initial_rate)?;
        }
        let n = opts.samples;
        Ok(Self {
            profile,
            opts: *opts,
            n,
            cubic: opts.integrator != Integrator::Trapezoid && n >= 4,
            noise_rngs: (0..6)
                .map(|k| sub_rng(opts.seed, Stream::MotionNoise, k))
                .collect(),
            pert_rngs: (0..6)
                .map(|k| sub_rng(opts.seed, Stream::Perturbation, k))
                .collect(),
            window: std::collections::VecDeque::with_capacity(8),
            first: 0,
            next: 0,
            rate: opts.initial_rate,
            done: false,
        })
    }

    /// The number of samples the stream yields in all.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the stream yields no samples (never: at least one is required).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    fn time(&self, i: usize) -> f64 {
        i as f64 * self.opts.dt
    }

    /// Generates the component values of the next sample into the window.
    fn generate_one(&mut self) -> Result<(), SimError> {
        let i = self.first + self.window.len();
        let t = self.time(i);
        let p = self.opts.perturbation;
        let mut values = [0.0f64; 6];
        for (k, comp) in self.profile.components.iter().enumerate() {
            let (mut block, mut periodic) = comp.clean(i, t, self.opts.dt, p.frequency_factor);
            if let Component::Paper { coefficients: c } = comp {
                if p.amplitude > 0.0 {
                    if block != 0.0 {
                        block += p.amplitude * self.pert_rngs[k].random_range(-1.0..=1.0);
                    }
                    if i >= c.s && !c.is_block_only() {
                        periodic += p.amplitude * self.pert_rngs[k].random_range(-1.0..=1.0);
                    }
                }
                if c.ns > 0.0 && (!c.is_block_only() || block != 0.0) {
                    block += c.ns * self.noise_rngs[k].random_range(-1.0..=1.0);
                }
            }
            let v = block + periodic;
            if !v.is_finite() {
                return Err(SimError::Overflow {
                    what: COMPONENT_NAMES[k].to_string(),
                    sample: i,
                    value: v,
                });
            }
            values[k] = v;
        }
        self.window.push_back(values);
        Ok(())
    }

    fn ang_accel(&self, i: usize) -> Vec3 {
        let v = &self.window[i - self.first];
        Vec3::new(v[3], v[4], v[5])
    }

    fn step(&mut self) -> Result<(f64, Motion), SimError> {
        let j = self.next;
        let t = self.time(j);
        if !t.is_finite() {
            return Err(SimError::Overflow {
                what: "time".into(),
                sample: j,
                value: t,
            });
        }
        // Every sample the increment into `j` reads (and `j` itself) must be in the window.
        let last = if j == 0 {
            0
        } else {
            stencil(j - 1, self.n, self.cubic).1
        }
        .max(j);
        while self.first + self.window.len() <= last {
            self.generate_one()?;
        }
        let rate = if self.opts.integrator == Integrator::Exact {
            self.profile.exact_rate(t, self.opts.initial_rate)?
        } else if j == 0 {
            self.opts.initial_rate
        } else {
            let (n, dt, cubic) = (self.n, self.opts.dt, self.cubic);
            self.rate + increment(j - 1, n, dt, cubic, |k| self.ang_accel(k))
        };
        if !rate.iter().all(|v| v.is_finite()) {
            let value = rate
                .iter()
                .copied()
                .find(|v| !v.is_finite())
                .unwrap_or(f64::NAN);
            return Err(SimError::Overflow {
                what: "the angular rate".into(),
                sample: j,
                value,
            });
        }
        let v = self.window[j - self.first];
        let motion = Motion::new(
            Vec3::new(v[0], v[1], v[2]),
            Vec3::new(v[3], v[4], v[5]),
            rate,
        );
        self.rate = rate;
        self.next += 1;
        // The next increment (interval j → j+1) reads from its stencil's first sample on.
        let keep_from = if j + 1 < self.n {
            stencil(j, self.n, self.cubic).0
        } else {
            j + 1
        };
        while self.first < keep_from && !self.window.is_empty() {
            self.window.pop_front();
            self.first += 1;
        }
        Ok((t, motion))
    }
}

impl Iterator for MotionStream<'_> {
    type Item = Result<(f64, Motion), SimError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done || self.next >= self.n {
            return None;
        }
        let r = self.step();
        if r.is_err() {
            self.done = true;
        }
        Some(r)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = if self.done { 0 } else { self.n - self.next };
        (0, Some(left))
    }
}

/// Additive white noise on sensor outputs.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum SensorNoise {
    /// Exact outputs.
    #[default]
    None,
    /// Gaussian with standard deviation `sigma` (m/s²).
    Gaussian {
        /// Standard deviation, m/s².
        sigma: f64,
    },
    /// Uniform on `[−half_width, half_width]` (the paper's case 2).
    Uniform {
        /// Half-width, m/s².
        half_width: f64,
    },
}

/// Outputs `y = k·p + b (+ noise)` of every sensor of `layout` at every sample: one row per
/// sample, one column per sensor in layout order. Noise is drawn sample by sample, sensor by
/// sensor, from `seed`'s [`Stream::SensorNoise`] (the numbers of [`OutputStream`]).
///
/// # Panics
/// If a Gaussian sigma or uniform half-width is negative or not finite (a programming error;
/// the CLI validates its flags first).
pub fn sensor_outputs(
    layout: &Layout,
    motion: &[Motion],
    noise: SensorNoise,
    seed: u64,
) -> Vec<Vec<f64>> {
    let mut sim = OutputStream::new(layout, noise, seed).expect("a valid noise level");
    motion
        .iter()
        .map(|m| {
            let mut row = vec![0.0; layout.len()];
            sim.fill(m, &mut row);
            row
        })
        .collect()
}

/// The sensor outputs of [`sensor_outputs`], one sample at a time (constant memory), with a
/// check that every output is finite.
#[derive(Clone, Debug)]
pub struct OutputStream<'a> {
    layout: &'a Layout,
    noise: SensorNoise,
    rng: ChaCha8Rng,
    gauss: Option<Normal<f64>>,
    sample: usize,
}

impl<'a> OutputStream<'a> {
    /// Checks the noise level and prepares the generator.
    pub fn new(layout: &'a Layout, noise: SensorNoise, seed: u64) -> Result<Self, SimError> {
        let level = match noise {
            SensorNoise::None => 0.0,
            SensorNoise::Gaussian { sigma } => sigma,
            SensorNoise::Uniform { half_width } => half_width,
        };
        if !level.is_finite() {
            return Err(SimError::NonFinite {
                what: "the sensor noise level".into(),
            });
        }
        if level < 0.0 {
            return Err(SimError::Negative {
                what: "sensor noise level",
                value: level,
            });
        }
        let gauss = match noise {
            SensorNoise::Gaussian { sigma } => {
                Some(Normal::new(0.0, sigma).map_err(|_| SimError::NonFinite {
                    what: "the sensor noise level".into(),
                })?)
            }
            _ => None,
        };
        Ok(Self {
            layout,
            noise,
            rng: rng(seed, Stream::SensorNoise),
            gauss,
            sample: 0,
        })
    }

    fn fill(&mut self, m: &Motion, row: &mut [f64]) {
        self.layout.outputs_into(m, row);
        match (self.noise, &self.gauss) {
            (SensorNoise::Gaussian { .. }, Some(g)) => {
                row.iter_mut().for_each(|y| *y += g.sample(&mut self.rng))
            }
            (SensorNoise::Uniform { half_width }, _) => row
                .iter_mut()
                .for_each(|y| *y += half_width * self.rng.random_range(-1.0..=1.0)),
            _ => {}
        }
        self.sample += 1;
    }

    /// The outputs of the next sample, for motion `m`, into `row` (one entry per sensor).
    ///
    /// # Errors
    /// [`SimError::Overflow`] naming the first sensor whose output is not finite.
    ///
    /// # Panics
    /// If `row.len()` is not the number of sensors (a programming error).
    pub fn outputs_into(&mut self, m: &Motion, row: &mut [f64]) -> Result<(), SimError> {
        let sample = self.sample;
        self.fill(m, row);
        match row.iter().position(|y| !y.is_finite()) {
            None => Ok(()),
            Some(j) => Err(SimError::Overflow {
                what: format!("the output of sensor '{}'", self.layout.sensors()[j].name()),
                sample,
                value: row[j],
            }),
        }
    }
}

/// Bounds of random mounting and instrument errors (all uniform, independent per sensor).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MountErrors {
    /// Largest position error per component, m.
    pub position: f64,
    /// Largest tilt of the sensitive direction, rad (about a random axis normal to it).
    pub angle: f64,
    /// Largest bias, m/s².
    pub bias: f64,
    /// Largest scale-factor error (scale in `1 ± scale`).
    pub scale: f64,
}

/// A copy of `layout` with random mounting and instrument errors within `errors`, from `seed`'s
/// [`Stream::Mounting`]: the "true" layout of a simulation whose nominal layout is `layout`.
pub fn perturb_layout(layout: &Layout, errors: &MountErrors, seed: u64) -> Layout {
    let mut r = rng(seed, Stream::Mounting);
    let sensors = layout
        .sensors()
        .iter()
        .map(|s| {
            let mut u = || r.random_range(-1.0..=1.0);
            let dp = Vec3::new(u(), u(), u()) * errors.position;
            let axis = random_unit(&mut r).cross(&s.direction());
            let angle = errors.angle * r.random_range(0.0..=1.0);
            let dir = Unit::try_new(axis, 1e-9).map_or(s.direction(), |ax| {
                Rotation3::from_axis_angle(&ax, angle) * s.direction()
            });
            let bias = s.bias() + errors.bias * r.random_range(-1.0..=1.0);
            let scale = s.scale() * (1.0 + errors.scale * r.random_range(-1.0..=1.0));
            Sensor::with_errors(s.name(), s.position() + dp, dir, bias, scale)
                .expect("a small perturbation of a valid sensor is valid")
        })
        .collect();
    Layout::new(sensors).expect("names unchanged")
}

fn random_unit(r: &mut ChaCha8Rng) -> Vec3 {
    loop {
        let v = Vec3::new(
            r.random_range(-1.0..=1.0),
            r.random_range(-1.0..=1.0),
            r.random_range(-1.0..=1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

/// The smooth test record of the filtering report and its tests: `samples` at 500 Hz, three
/// sines per component up to 2 Hz (|Ω̇| ≤ 10 rad/s²), an initial rate of 1–5 rad/s in a random
/// direction, the exact integral; everything drawn from `seed`.
pub fn smooth_record(seed: u64, samples: usize) -> Vec<(f64, Motion)> {
    let mut r = rng(seed, Stream::Design);
    let dir = Vec3::new(
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
    )
    .normalize();
    let opts = MotionOptions {
        samples,
        dt: 0.002,
        initial_rate: dir * r.random_range(1.0..5.0),
        integrator: Integrator::Exact,
        seed,
        ..MotionOptions::default()
    };
    let p = MotionProfile::random_sines(seed, 3, 2.0, 10.0, 2.0);
    let rec = generate_motion(&p, &opts).expect("a valid profile");
    rec.t.into_iter().zip(rec.motion).collect()
}

/// A random layout of `n` ideal sensors `a1 … an`: positions uniform in the cube of half-side
/// `radius` (m), directions uniform on the sphere.
pub fn random_layout(n: usize, radius: f64, seed: u64) -> Layout {
    let mut r = rng(seed, Stream::Design);
    let sensors = (1..=n)
        .map(|i| {
            let p = Vec3::new(
                r.random_range(-radius..=radius),
                r.random_range(-radius..=radius),
                r.random_range(-radius..=radius),
            );
            let d = random_unit(&mut r);
            Sensor::new(format!("a{i}"), p, d).expect("random sensor is valid")
        })
        .collect();
    Layout::new(sensors).expect("names are unique")
}

/// The output of `sensor` for every sample of `motion` (a convenience for one sensor).
pub fn single_output(sensor: &Sensor, motion: &[Motion]) -> Vec<f64> {
    motion.iter().map(|m| sensor.output(m)).collect()
}
