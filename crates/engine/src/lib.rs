//! The one registry of reconstruction estimators, shared by the command line and the Python
//! bindings: a name (or none, for the default) and a layout give a [`recon::Estimator`], and a
//! record in memory gives its reconstruction.
//!
//! # Lookup
//! [`build`] looks a name up first among the special arrangements of crate `layouts`
//! (`ballistometer`, `3-2-2-2`: closed forms that check the layout's geometry, in any sensor
//! order), then the recursive estimators [`RECURSIVE`] (`smoother`, `filter`:
//! `recon::kalman`), then among the general solvers of crate `recon` ([`recon::SolverKind`]). `None`
//! asks for [`default_name`]`(layout)`. Every per-sample solver becomes an estimator through
//! [`recon::PerSample`], with the diagnostic columns `branches` and `separation`.
//!
//! # The Cramér–Rao column
//! When noise levels are known (`Options::noise`) and the layout has `N ≥ 9` sensors, a per-sample
//! estimator is wrapped in [`CrbColumn`], which appends a column `crb_rate`: the Cramér–Rao
//! bound on `Ω` at each estimate, `√trace` of the 3×3 block of `F⁻¹` with
//! `F = Σ_j (k_j/σ_j)² g_j g_jᵀ` (see `recon::crb`), in rad/s (infinite where the bound is
//! unbounded).
//!
//! # Records in memory
//! [`reconstruct`] drives an estimator over a whole record through [`recon::Driver`], which
//! owns the checks every record needs (time finite and increasing, gaps, one finite value per
//! sensor, no non-finite output).
//!
//! # Example
//! ```
//! use kinematics::{Motion, Vec3};
//! let layout = simgen::random_layout(10, 0.3, 7);
//! let truth = Motion::new(Vec3::new(0.0, 0.0, 9.81), Vec3::zeros(), Vec3::new(1.0, -2.0, 0.5));
//! let t = [0.0, 0.001, 0.002];
//! let rows: Vec<Vec<f64>> = t.iter().map(|_| layout.outputs(&truth)).collect();
//! let opts = recon::Options::new().with_initial_rate(truth.ang_rate);
//! let out = engine::reconstruct(&layout, &t, &rows, None, &opts).unwrap();
//! assert_eq!(out.len(), 3);
//! assert!((out[2].motion.ang_rate - truth.ang_rate).norm() < 1e-9);
//! ```

use kinematics::Layout;
use recon::crb::CrbModel;
use recon::sequence::MAX_DIAG;
use recon::{Driver, Estimator, Options, Output, PerSample, ReconError, SolverKind};

/// The estimator used when no name is given, for `layout`: the RTS `smoother` for `N ≥ 7`
/// (docs/filtering.md), `auto` below (which refuses N < 9 with the reason).
pub fn default_name(layout: &Layout) -> &'static str {
    if layout.len() >= 7 {
        "smoother"
    } else {
        SolverKind::Auto.name()
    }
}

/// The special arrangement `layout` is (in any sensor order, to the closed forms' geometric
/// tolerance), by the name of its closed-form solver: `Some("ballistometer")`, `Some("3-2-2-2")`,
/// or `None` for a general layout. The default estimator does not depend on it (the smoother
/// uses the full measurement model, well posed on both arrangements); `gyrofree reconstruct`
/// reports it, and `--solver NAME` picks the closed form.
pub fn special_arrangement(layout: &Layout) -> Option<&'static str> {
    let probe = Options::new();
    layouts::SOLVER_NAMES
        .iter()
        .copied()
        .find(|name| matches!(layouts::build_solver(name, layout, &probe), Some(Ok(_))))
}

/// The recursive estimators of `recon::kalman`, by name.
pub const RECURSIVE: [&str; 2] = ["smoother", "filter"];

/// Every name [`build`] knows: the special arrangements first, then the general solvers.
pub fn names() -> Vec<&'static str> {
    layouts::SOLVER_NAMES
        .iter()
        .copied()
        .chain(RECURSIVE)
        .chain(SolverKind::ALL.map(SolverKind::name))
        .collect()
}

/// Builds the estimator called `name` (or the default, [`default_name`]) for `layout`: the
/// special arrangements first, then the general solvers; with noise levels (and `N ≥ 9`) its
/// outputs carry the `crb_rate` column ([`CrbColumn`]). The constructor does the per-layout
/// work and refuses a layout it cannot serve with the reason.
pub fn build(
    name: Option<&str>,
    layout: &Layout,
    opts: &Options,
) -> Result<Box<dyn Estimator>, ReconError> {
    let base = build_plain(name, layout, opts)?;
    // The recursive estimators carry their own posterior 1-σ columns instead.
    let recursive = RECURSIVE.contains(&base.name());
    match &opts.noise {
        Some(sigma) if layout.len() >= 9 && !recursive => {
            let model = CrbModel::new(layout, sigma)?;
            Ok(Box::new(CrbColumn::new(base, model)?))
        }
        _ => Ok(base),
    }
}

/// [`build`] without the Cramér–Rao column.
pub fn build_plain(
    name: Option<&str>,
    layout: &Layout,
    opts: &Options,
) -> Result<Box<dyn Estimator>, ReconError> {
    let name = name.unwrap_or_else(|| default_name(layout));
    if let Some(solver) = layouts::build_solver(name, layout, opts) {
        return Ok(Box::new(PerSample::new(solver?)));
    }
    match name {
        "smoother" => Ok(Box::new(recon::kalman::Smoother::new(
            layout,
            &opts.into(),
        )?)),
        "filter" => Ok(Box::new(recon::kalman::Filter::new(layout, &opts.into())?)),
        _ => recon::build_estimator(name.parse()?, layout, opts),
    }
}

/// Reconstructs a record held in memory: `t[i]` is the time of `rows[i]` (raw outputs in
/// layout order). Every sample yields one [`Output`], in time order; the first bad sample is an
/// error naming it (index from 0), and nothing is returned then.
pub fn reconstruct<R: AsRef<[f64]>>(
    layout: &Layout,
    t: &[f64],
    rows: &[R],
    name: Option<&str>,
    opts: &Options,
) -> Result<Vec<Output>, RecordError> {
    reconstruct_reported(layout, t, rows, name, opts).map(|(out, _)| out)
}

/// [`reconstruct`], and the estimator's report once the record is done
/// (`Estimator::report`: what the CLI prints on stderr after a file, one line each).
pub fn reconstruct_reported<R: AsRef<[f64]>>(
    layout: &Layout,
    t: &[f64],
    rows: &[R],
    name: Option<&str>,
    opts: &Options,
) -> Result<(Vec<Output>, Vec<String>), RecordError> {
    if t.len() != rows.len() {
        return Err(RecordError {
            sample: t.len().min(rows.len()),
            source: ReconError::bad_option(
                "the record",
                format!("{} times and {} rows", t.len(), rows.len()),
                "there must be one time per row",
            ),
        });
    }
    let estimator =
        build(name, layout, opts).map_err(|source| RecordError { sample: 0, source })?;
    let mut driver = Driver::for_layout(estimator, layout);
    let mut out = Vec::with_capacity(t.len());
    for (i, (ti, y)) in t.iter().zip(rows).enumerate() {
        driver
            .push(*ti, y.as_ref(), &mut out)
            .map_err(|source| RecordError { sample: i, source })?;
    }
    driver.finish(&mut out).map_err(|source| RecordError {
        sample: t.len(),
        source,
    })?;
    let report = driver.estimator().report();
    Ok((out, report))
}

/// A record that cannot be reconstructed: the sample (index from 0) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sample {sample}: {source}")]
pub struct RecordError {
    /// Index of the sample at which it failed (the record's length when it failed at the end).
    pub sample: usize,
    /// Why.
    pub source: ReconError,
}

/// An estimator with one more diagnostic column, `crb_rate`: the Cramér–Rao bound on `Ω` at
/// each estimate (rad/s, see the crate doc).
pub struct CrbColumn<E> {
    inner: E,
    model: CrbModel,
    columns: Vec<&'static str>,
}

impl<E: Estimator> CrbColumn<E> {
    /// Wraps `inner`; refuses one that already has [`MAX_DIAG`] columns.
    pub fn new(inner: E, model: CrbModel) -> Result<Self, ReconError> {
        let mut columns = inner.columns().to_vec();
        if columns.len() >= MAX_DIAG {
            return Err(ReconError::bad_option(
                "the diagnostic columns",
                columns.len(),
                format!("at most {MAX_DIAG} columns fit, and crb_rate is one more"),
            ));
        }
        columns.push("crb_rate");
        Ok(Self {
            inner,
            model,
            columns,
        })
    }

    fn fill(&self, outs: &mut [Output]) {
        let k = self.columns.len() - 1;
        for o in outs {
            o.diag[k] = self.model.rate_bound(&o.motion.ang_rate);
        }
    }
}

impl<E: Estimator> Estimator for CrbColumn<E> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn columns(&self) -> &[&'static str] {
        &self.columns
    }
    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        let start = out.len();
        self.inner.push(t, y, out)?;
        self.fill(&mut out[start..]);
        Ok(())
    }
    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        let start = out.len();
        self.inner.finish(out)?;
        self.fill(&mut out[start..]);
        Ok(())
    }
    fn report(&self) -> Vec<String> {
        self.inner.report()
    }
    fn gap(&mut self, previous: f64, t: f64) -> bool {
        self.inner.gap(previous, t)
    }
}
