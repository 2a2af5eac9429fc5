//! The sequence-level interface above the per-sample [`Solver`]: an [`Estimator`] takes the
//! samples of a record in time order, may emit each estimate later than its sample (a smoother
//! needs the whole record), and is flushed at the end by [`Estimator::finish`] (into one vector)
//! or [`Estimator::finish_into`] (chunk by chunk into a sink, in time order, so a caller that
//! writes as it goes never holds a whole record's estimates: the smoother emits all of them at
//! the end).
//!
//! Every solver is driven through this interface: a per-sample [`Solver`] becomes an estimator
//! with [`PerSample`], which emits every estimate at once. The checks every record needs (time
//! finite and strictly increasing, one value per sensor, every value finite) live once, in the
//! [`Driver`], so no estimator repeats them.
//!
//! # The driver's rules
//! For every sample, before the estimator sees it:
//! 1. the time is finite and strictly above the previous one ([`ReconError::NonFinite`],
//!    [`ReconError::TimeNotIncreasing`]);
//! 2. there is one value per sensor and every value is finite ([`ReconError::WrongLength`],
//!    [`ReconError::NonFinite`]);
//! 3. every step `dt` is within [[`MIN_STEP`], [`MAX_STEP`]] ([`ReconError::ImplausibleStep`]):
//!    no accelerometer record is sampled faster than 1 GHz or has 30 years between two
//!    samples, and beyond those the process models' `dt⁵` terms leave the range of a double;
//! 4. with the layout's instrument ([`Driver::for_layout`]), every output is one an
//!    accelerometer can give: `|y − b| ≤` [`MAX_ACCELERATION`]` · |k|`
//!    ([`ReconError::ImplausibleReading`]);
//! 5. **gaps**: once [`GAP_WARMUP`] steps are known, a step `dt` above [`GAP_FACTOR`] times the
//!    running median of the last [`GAP_WINDOW`] steps is a gap (a dropout of rows, or a jump of
//!    the time stamps). Nothing may be integrated across it: the driver calls
//!    [`Estimator::gap`], and an estimator that can re-acquire (every per-sample solver of this
//!    crate: from the branch nearest the last `Ω`) does so at this sample; one that cannot
//!    makes the driver refuse the record at this sample with [`ReconError::TimeGap`]. Gaps are
//!    counted and said by [`Driver::report`]. The gap's step joins the window, so a record that
//!    changes its sampling rate for good is judged by the new rate after half a window.
//!
//! After the estimator, every emitted [`Output`] must have a finite time, motion and diagnostic
//! values: otherwise the driver returns [`ReconError::NonFiniteOutput`] and none of that push's
//! outputs, so a caller that writes what the driver returns never writes NaN or infinity. The
//! diagnostic columns that may be infinite by design are `separation` (one branch) and
//! `crb_rate` (an unbounded bound): [`MAY_BE_INFINITE`].

use kinematics::Motion;

use crate::error::ReconError;
use crate::solver::Solver;

/// A step above this multiple of the running median step is a gap.
pub const GAP_FACTOR: f64 = 10.0;
/// Steps in the running median.
pub const GAP_WINDOW: usize = 32;
/// Steps that must be known before a gap can be judged.
pub const GAP_WARMUP: usize = 4;

/// The shortest step between samples, s (a sample rate of 1 GHz).
pub const MIN_STEP: f64 = 1e-9;
/// The longest step between samples, s (about 30 years; a gap, not a sampling interval).
pub const MAX_STEP: f64 = 1e9;
/// The largest acceleration an output may stand for, m/s² (1e8 g: shock accelerometers end
/// near 1e6 m/s²). The array commands bound their calibrated readings by the same value.
pub const MAX_ACCELERATION: f64 = 1e9;
/// The diagnostic columns that may hold an infinity by design: the distance to the second
/// branch when there is one branch, and an unbounded Cramér–Rao bound.
pub const MAY_BE_INFINITE: [&str; 2] = ["separation", "crb_rate"];

/// Most diagnostic columns an estimator may write after the ten motion columns.
pub const MAX_DIAG: usize = 8;

/// One reconstructed sample: its time stamp, the motion and the estimator's diagnostic values
/// (the first `Estimator::columns().len()` entries of `diag` are meaningful, the rest are 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output {
    /// Sample time (s), as read.
    pub t: f64,
    /// The estimated `(σ_L, Ω̇, Ω)`.
    pub motion: Motion,
    /// Diagnostic values in the order of [`Estimator::columns`].
    pub diag: [f64; MAX_DIAG],
}

/// Where [`Estimator::finish_into`] and [`Driver::finish_into`] hand the final estimates, a
/// chunk at a time; an error stops the flush and is returned to the caller unchanged (a writer
/// that fails keeps its own error and returns a placeholder, see the CLI's pipeline).
pub type Sink<'a> = dyn FnMut(&[Output]) -> Result<(), ReconError> + 'a;

/// A reconstruction over a whole record: samples go in by [`push`](Estimator::push) in time
/// order, estimates come out in time order, possibly later, and [`finish`](Estimator::finish)
/// emits what is still held. Each sample yields exactly one [`Output`] in the end.
pub trait Estimator: Send {
    /// The name by which `--solver` selects it.
    fn name(&self) -> &str;

    /// Names of the diagnostic columns written after the ten motion columns, at most
    /// [`MAX_DIAG`].
    fn columns(&self) -> &[&'static str];

    /// Takes the sample at `t` with raw outputs `y` (layout order; instrument bias and scale
    /// are removed by the estimator) and appends every estimate that became final to `out`.
    /// The caller guarantees what the [`Driver`] checks.
    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError>;

    /// End of the record: appends every estimate still held to `out`.
    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError>;

    /// End of the record, streaming: hands every estimate still held to `sink`, in time order,
    /// in chunks of any size (never an empty one), and stops at the first error of `sink`
    /// (returned as is). The default collects [`finish`](Estimator::finish) into one vector;
    /// an estimator that holds a long record (the smoother) overrides it to keep memory
    /// bounded. Either way the estimates are the same.
    fn finish_into(&mut self, sink: &mut Sink<'_>) -> Result<(), ReconError> {
        let mut out = Vec::new();
        self.finish(&mut out)?;
        if out.is_empty() { Ok(()) } else { sink(&out) }
    }

    /// What the estimator decided that a user should know (a chosen tuning, the sign decision
    /// and its margin, re-acquisitions), one sentence a line, for stderr after `finish`.
    fn report(&self) -> Vec<String> {
        Vec::new()
    }

    /// A gap lies between the previous sample (at `previous`) and the next one (at `t`): see
    /// the module doc. Return `true` when the estimator re-acquires at the next sample (it must
    /// not integrate across the gap), `false` (the default) to have the record refused there.
    /// An estimator that holds samples back emits nothing here; it may close a segment.
    fn gap(&mut self, previous: f64, t: f64) -> bool {
        let _ = (previous, t);
        false
    }
}

/// A per-sample [`Solver`] driven as an [`Estimator`]: each sample's estimate is emitted at
/// once, with the diagnostic columns `branches` and `separation`.
pub struct PerSample {
    solver: Box<dyn Solver>,
}

impl PerSample {
    /// Wraps `solver`.
    pub fn new(solver: Box<dyn Solver>) -> Self {
        Self { solver }
    }
}

impl Estimator for PerSample {
    fn name(&self) -> &str {
        self.solver.name()
    }

    fn columns(&self) -> &[&'static str] {
        &["branches", "separation"]
    }

    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        let est = self.solver.step(t, y)?;
        let mut diag = [0.0; MAX_DIAG];
        diag[0] = est.branches as f64;
        diag[1] = est.separation;
        out.push(Output {
            t,
            motion: est.motion,
            diag,
        });
        Ok(())
    }

    fn finish(&mut self, _out: &mut Vec<Output>) -> Result<(), ReconError> {
        Ok(())
    }

    fn gap(&mut self, _previous: f64, _t: f64) -> bool {
        self.solver.gap()
    }
}

/// Feeds a record to an [`Estimator`], checking once what every record needs (the rules of the
/// module doc).
pub struct Driver<E> {
    estimator: E,
    sensors: usize,
    previous: Option<f64>,
    /// The last [`GAP_WINDOW`] steps (a ring) and how many were seen.
    steps: [f64; GAP_WINDOW],
    seen: usize,
    /// The median of `steps`, recomputed every few steps.
    median: f64,
    gaps: usize,
    first_gap: Option<(f64, f64)>,
    /// Per sensor, the largest `|y − b|` ([`MAX_ACCELERATION`]` · |k|`) and the bias `b`.
    range: Option<Vec<(f64, f64)>>,
}

impl<E: Estimator> Driver<E> {
    /// Drives `estimator` over samples of `sensors` values each.
    pub fn new(estimator: E, sensors: usize) -> Self {
        Self {
            estimator,
            sensors,
            previous: None,
            steps: [0.0; GAP_WINDOW],
            seen: 0,
            median: f64::NAN,
            gaps: 0,
            first_gap: None,
            range: None,
        }
    }

    /// Drives `estimator` over samples of the sensors of `layout`, checking also that every
    /// output is within the range an accelerometer can give (rule 4 of the module doc).
    pub fn for_layout(estimator: E, layout: &kinematics::Layout) -> Self {
        let mut d = Self::new(estimator, layout.len());
        d.range = Some(
            layout
                .sensors()
                .iter()
                .map(|s| (MAX_ACCELERATION * s.scale().abs(), s.bias()))
                .collect(),
        );
        d
    }

    /// The estimator driven.
    pub fn estimator(&self) -> &E {
        &self.estimator
    }

    /// Gaps met so far (each re-acquired by the estimator).
    pub fn gaps(&self) -> usize {
        self.gaps
    }

    /// Checks the sample and pushes it; the estimates that became final are appended to `out`.
    /// On an error nothing is appended.
    pub fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        if !t.is_finite() {
            return Err(ReconError::NonFinite {
                what: "the sample time".into(),
            });
        }
        if let Some(previous) = self.previous
            && t <= previous
        {
            return Err(ReconError::TimeNotIncreasing { t, previous });
        }
        if y.len() != self.sensors {
            return Err(ReconError::WrongLength {
                expected: self.sensors,
                got: y.len(),
            });
        }
        if let Some(j) = y.iter().position(|v| !v.is_finite()) {
            return Err(ReconError::NonFinite {
                what: format!("output {} of the sample at t = {t}", j + 1),
            });
        }
        if let Some(range) = &self.range
            && let Some(j) = y
                .iter()
                .zip(range)
                .position(|(v, (limit, bias))| (v - bias).abs() > *limit)
        {
            return Err(ReconError::ImplausibleReading {
                sensor: j + 1,
                t,
                value: y[j],
                limit: MAX_ACCELERATION,
            });
        }
        if let Some(previous) = self.previous {
            let dt = t - previous;
            if !(MIN_STEP..=MAX_STEP).contains(&dt) {
                return Err(ReconError::ImplausibleStep {
                    t,
                    previous,
                    dt,
                    min: MIN_STEP,
                    max: MAX_STEP,
                });
            }
            if self.seen >= GAP_WARMUP && dt > GAP_FACTOR * self.median {
                if !self.estimator.gap(previous, t) {
                    return Err(ReconError::TimeGap {
                        t,
                        previous,
                        dt,
                        median: self.median,
                        ratio: dt / self.median,
                    });
                }
                self.gaps += 1;
                self.first_gap.get_or_insert((previous, t));
            }
            self.record_step(dt);
        }
        let start = out.len();
        let pushed = self
            .estimator
            .push(t, y, out)
            .and_then(|()| self.check_outputs(&out[start..]));
        if let Err(e) = pushed {
            out.truncate(start);
            return Err(e);
        }
        self.previous = Some(t);
        Ok(())
    }

    /// Ends the record: appends every estimate still held to `out` (nothing on an error).
    pub fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        let start = out.len();
        let done = self
            .estimator
            .finish(out)
            .and_then(|()| self.check_outputs(&out[start..]));
        if let Err(e) = done {
            out.truncate(start);
            return Err(e);
        }
        Ok(())
    }

    /// Ends the record, streaming: every estimate still held goes to `sink` in chunks, each
    /// checked before `sink` sees it (so `sink` never receives a non-finite motion or
    /// diagnostic value; on such an
    /// output the error is returned and the chunks before it have been delivered already).
    /// The first error of `sink` stops the flush and is returned.
    pub fn finish_into(&mut self, sink: &mut Sink<'_>) -> Result<(), ReconError> {
        let Self { estimator, .. } = self;
        let name = estimator.name().to_owned();
        let columns = estimator.columns().to_vec();
        estimator.finish_into(&mut |chunk: &[Output]| {
            check_outputs(&name, &columns, chunk)?;
            sink(chunk)
        })
    }

    /// The estimator's report and the driver's own (gaps), one sentence a line.
    pub fn report(&self) -> Vec<String> {
        let mut lines = self.estimator.report();
        if let Some((a, b)) = self.first_gap {
            lines.push(format!(
                "{} time gap(s) (a step above {GAP_FACTOR}× the running median), the first \
                 from t = {a} to t = {b}; the estimate was re-acquired after each, nothing was \
                 integrated across",
                self.gaps
            ));
        }
        lines
    }

    fn record_step(&mut self, dt: f64) {
        self.steps[self.seen % GAP_WINDOW] = dt;
        self.seen += 1;
        // The median of the window: at every step while it fills, then every eighth step
        // (a selection over 32 values, cheap against any solver step).
        if self.seen <= GAP_WINDOW || self.seen.is_multiple_of(8) {
            let k = self.seen.min(GAP_WINDOW);
            let mut w = self.steps;
            let w = &mut w[..k];
            let (_, m, _) = w.select_nth_unstable_by(k / 2, f64::total_cmp);
            self.median = *m;
        }
    }

    fn check_outputs(&self, outs: &[Output]) -> Result<(), ReconError> {
        check_outputs(self.estimator.name(), self.estimator.columns(), outs)
    }
}

/// [`ReconError::NonFiniteOutput`] for the first output with a non-finite time, motion or
/// diagnostic value (of `columns`, those of [`MAY_BE_INFINITE`] excepted).
fn check_outputs(solver: &str, columns: &[&str], outs: &[Output]) -> Result<(), ReconError> {
    for o in outs {
        let m = o.motion.to_array();
        if let Some(i) = m.iter().position(|v| !v.is_finite()) {
            let what = ["σ_L", "σ_L", "σ_L", "Ω̇", "Ω̇", "Ω̇", "Ω", "Ω", "Ω"][i];
            return Err(ReconError::NonFiniteOutput {
                solver: solver.into(),
                what: what.into(),
                t: o.t,
            });
        }
        if !o.t.is_finite() {
            return Err(ReconError::NonFiniteOutput {
                solver: solver.into(),
                what: "time".into(),
                t: o.t,
            });
        }
        if let Some((name, _)) = columns
            .iter()
            .zip(&o.diag)
            .find(|(name, v)| !v.is_finite() && !MAY_BE_INFINITE.contains(name))
        {
            return Err(ReconError::NonFiniteOutput {
                solver: solver.into(),
                what: format!("diagnostic '{name}'"),
                t: o.t,
            });
        }
    }
    Ok(())
}

impl<E: Estimator + ?Sized> Estimator for Box<E> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn columns(&self) -> &[&'static str] {
        (**self).columns()
    }
    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        (**self).push(t, y, out)
    }
    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        (**self).finish(out)
    }
    fn finish_into(&mut self, sink: &mut Sink<'_>) -> Result<(), ReconError> {
        (**self).finish_into(sink)
    }
    fn report(&self) -> Vec<String> {
        (**self).report()
    }
    fn gap(&mut self, previous: f64, t: f64) -> bool {
        (**self).gap(previous, t)
    }
}
