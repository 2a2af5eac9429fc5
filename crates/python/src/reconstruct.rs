//! `gyrofree.reconstruct`: σ_L, Ω̇ and Ω at every sample of an in-memory record, through the
//! same solver registry and sequence driver as `gyrofree reconstruct`, so the numbers are the
//! CLI's bit for bit. The record is pushed in chunks with the GIL released; between chunks the
//! GIL is taken back to check for Ctrl-C.

use kinematics::Vec3;
use numpy::PyUntypedArrayMethods;
use numpy::ndarray::ArrayView2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use recon::sequence::{Driver, Estimator, MAX_DIAG, Output};
use recon::{Options, ReconError};

use crate::arrays::{check_1d, check_2d, f64_array, opt_vec3, to_py1, vec3s_to_py, view1, view2};
use crate::layout::PyLayout;
use crate::{Failure, Fallible, guard};

/// Samples pushed per release of the GIL; Ctrl-C is checked between chunks (a few ms each).
const CHUNK: usize = 4096;

/// The solver names `reconstruct` accepts, as the CLI looks them up: the special arrangements
/// (crate `layouts`) first, then the general solvers (crate `recon`).
#[pyfunction]
pub fn solver_names() -> Vec<&'static str> {
    engine::names()
}

/// The solver `reconstruct(layout, ..., solver=None)` uses for this layout: the CLI's default.
#[pyfunction]
pub fn default_solver(layout: &PyLayout) -> &'static str {
    engine::default_name(&layout.layout)
}

/// Where a record's time stamps come from.
enum Times<'a> {
    Given(numpy::ndarray::ArrayView1<'a, f64>),
    Step(f64),
}

impl Times<'_> {
    fn at(&self, i: usize) -> f64 {
        match self {
            Times::Given(t) => t[i],
            Times::Step(dt) => i as f64 * dt,
        }
    }
}

/// Pushes rows `range` of `data` through the driver; a failing row is named by its index.
fn push_rows(
    driver: &mut Driver<Box<dyn Estimator>>,
    data: &ArrayView2<'_, f64>,
    times: &Times<'_>,
    range: std::ops::Range<usize>,
    out: &mut Vec<Output>,
) -> Fallible<()> {
    let mut buf = vec![0.0; data.ncols()];
    for i in range {
        let row = data.row(i);
        let y = match row.as_slice() {
            Some(s) => s,
            None => {
                buf.iter_mut().zip(row.iter()).for_each(|(b, v)| *b = *v);
                &buf
            }
        };
        let t = times.at(i);
        driver
            .push(t, y, out)
            .map_err(|e| classify(format!("data row {i} (t = {t}): {e}"), &e))?;
    }
    Ok(())
}

/// Bad input for what the CLI counts as the input's fault (exit code 2), `RuntimeError`
/// otherwise.
fn classify(message: String, e: &ReconError) -> Failure {
    if e.is_input_fault() {
        Failure::BadInput(message)
    } else {
        Failure::Other(message)
    }
}

/// Reconstructs σ_L, Ω̇ and Ω at every sample from the outputs of a known layout.
///
/// layout:       a gyrofree.Layout (N sensors).
/// data:         (n, N) raw outputs y, m/s², one row per sample, columns in layout order;
///               float64, C or Fortran order (read in place).
/// t:            (n,) sample times, s, strictly increasing; or
/// dt:           the sample interval, s (then t = i·dt). Exactly one of t and dt.
/// solver:       solver name (see solver_names()); None: the CLI's default for the layout
///               (default_solver(layout)).
/// initial_rate: Ω at the first sample, rad/s (fixes the sign and the branch); None: the
///               solver's documented rule chooses (the sign of Ω is then a convention).
/// noise_sigma:  white-noise 1-σ of every sensor, m/s² (overrides the layout's noise column);
///               with a noise level the result has the column crb_rate.
/// ignore_clocks: a layout read from a file with the units' sampling clocks (written by
///               `gyrofree calibrate-array`) is refused unless this is True: `gyrofree
///               reconstruct` tracks the units' sampling offsets on such a layout and this
///               function does not, so it would differ from the CLI without a word. With True
///               the clocks are ignored, as `gyrofree reconstruct --no-clocks` does.
///
/// Returns a dict of NumPy arrays: t (n,), accel (n, 3) σ_L in m/s², ang_accel (n, 3) Ω̇ in
/// rad/s², ang_rate (n, 3) Ω in rad/s, and the diagnostic columns `gyrofree reconstruct`
/// writes for that solver, each (n,): e.g. branches, separation (rad/s), crb_rate (rad/s).
/// The numbers equal the CLI's on the same input, bit for bit. The GIL is released while it
/// runs and Ctrl-C interrupts it (KeyboardInterrupt). What the estimator decided (its report)
/// is logged to the logger "gyrofree" at INFO level.
#[pyfunction]
#[pyo3(signature = (layout, data, t=None, dt=None, solver=None, initial_rate=None, noise_sigma=None, ignore_clocks=false))]
#[allow(clippy::too_many_arguments)]
pub fn reconstruct<'py>(
    py: Python<'py>,
    layout: &PyLayout,
    data: &Bound<'py, PyAny>,
    t: Option<&Bound<'py, PyAny>>,
    dt: Option<f64>,
    solver: Option<String>,
    initial_rate: Option<&Bound<'py, PyAny>>,
    noise_sigma: Option<f64>,
    ignore_clocks: bool,
) -> PyResult<Bound<'py, PyDict>> {
    if layout.clocks && !ignore_clocks {
        return Err(Failure::bad(format!(
            "{} carries the units' sampling clocks, which `gyrofree reconstruct` tracks and this \
             function does not: run the CLI for the timing-aware reconstruction, or pass \
             ignore_clocks=True for the one without them (gyrofree reconstruct --no-clocks)",
            layout.label()
        ))
        .into());
    }
    let n_sensors = layout.layout.len();
    let data = f64_array(data, "data")?;
    check_2d(&data, "data", None, n_sensors)?;
    let rows = data.shape()[0];
    if rows == 0 {
        return Err(Failure::bad("data has no samples").into());
    }
    let t_arr = match t.filter(|o| !o.is_none()) {
        Some(o) => {
            let a = f64_array(o, "t")?;
            check_1d(&a, "t", Some(rows))?;
            Some(a)
        }
        None => None,
    };
    let times = match (&t_arr, dt) {
        (Some(_), Some(_)) => {
            return Err(
                Failure::bad("give the sample times t or the interval dt, not both").into(),
            );
        }
        (Some(a), None) => Times::Given(view1(a)),
        (None, Some(dt)) if dt.is_finite() && dt > 0.0 => Times::Step(dt),
        (None, Some(dt)) => {
            return Err(
                Failure::bad(format!("'{dt}' is not a finite positive number (dt)")).into(),
            );
        }
        (None, None) => {
            return Err(
                Failure::bad("give the sample times t (s) or the sample interval dt (s)").into(),
            );
        }
    };
    let initial_rate: Option<Vec3> = opt_vec3(initial_rate, "initial_rate")?;
    let opts = Options::new()
        .with_initial_rate(initial_rate)
        .with_noise(layout.noise_or(noise_sigma)?);
    let label = layout.label();
    let lay = layout.layout.clone();
    // The CLI's name: the one given, else the registry's default for this layout.
    let name = solver.unwrap_or_else(|| engine::default_name(&lay).to_string());
    // The registry of `gyrofree reconstruct`; it appends the `crb_rate` column itself when a
    // noise level is known.
    let estimator = py.detach(|| {
        guard(|| {
            engine::build(Some(&name), &lay, &opts).map_err(|e| {
                Failure::bad(format!("{label} cannot be served by solver '{name}': {e}"))
            })
        })
    })?;
    let columns: Vec<&'static str> = estimator.columns().to_vec();
    if columns.len() > MAX_DIAG {
        return Err(Failure::other(format!(
            "solver '{name}' has {} diagnostic columns, more than {MAX_DIAG}",
            columns.len()
        ))
        .into());
    }
    let mut driver = Driver::for_layout(estimator, &lay);
    let view = view2(&data);
    let mut out: Vec<Output> = Vec::with_capacity(rows);
    let mut start = 0;
    while start < rows {
        let end = (start + CHUNK).min(rows);
        py.detach(|| guard(|| push_rows(&mut driver, &view, &times, start..end, &mut out)))?;
        py.check_signals()?;
        start = end;
    }
    py.detach(|| {
        guard(|| {
            driver
                .finish(&mut out)
                .map_err(|e| classify(format!("end of the record: {e}"), &e))
        })
    })?;
    if out.len() != rows {
        return Err(Failure::other(format!(
            "internal error in gyrofree (please report it): {} estimates for {rows} samples",
            out.len()
        ))
        .into());
    }
    let report = driver.estimator().report();

    let result = PyDict::new(py);
    result.set_item("t", to_py1(py, out.iter().map(|o| o.t).collect()))?;
    result.set_item(
        "accel",
        vec3s_to_py(py, out.iter().map(|o| o.motion.accel))?,
    )?;
    result.set_item(
        "ang_accel",
        vec3s_to_py(py, out.iter().map(|o| o.motion.ang_accel))?,
    )?;
    result.set_item(
        "ang_rate",
        vec3s_to_py(py, out.iter().map(|o| o.motion.ang_rate))?,
    )?;
    for (k, name) in columns.iter().enumerate() {
        result.set_item(*name, to_py1(py, out.iter().map(|o| o.diag[k]).collect()))?;
    }
    if !report.is_empty() || initial_rate.is_none() {
        let logger = py
            .import("logging")?
            .call_method1("getLogger", ("gyrofree",))?;
        if initial_rate.is_none() {
            logger.call_method1(
                "info",
                (
                    "no initial_rate given; the first sample's branch is chosen by the solver's \
                  rule (smallest |Ω| for auto and pencil), so the sign of Ω is a convention",
                ),
            )?;
        }
        for line in report {
            logger.call_method1("info", (line,))?;
        }
    }
    Ok(result)
}
