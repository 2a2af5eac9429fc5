//! Python bindings of gyrofree: the native module `gyrofree._native` behind the Python package
//! `gyrofree` (built by maturin from `pyproject.toml`; API in `docs/python.md`).
//!
//! Every computation is the Rust crates' own; this crate only converts NumPy arrays (float64,
//! C or Fortran order, read in place through their strides) to the crates' types and back.
//!
//! # The model wrapped
//! Sensor `j` at `R_j` (m) with unit direction `s_j` reads
//! `y_j = k_j · s_j·[σ_L + (Ω̇× + Ω×Ω×) R_j] + b_j` (m/s²): `layout` holds `(R_j, s_j, b_j, k_j)`,
//! `reconstruct` inverts the model sample by sample through the same solver registry and
//! sequence driver as `gyrofree reconstruct` (so the numbers are the CLI's, bit for bit),
//! `simulate` evaluates it on a motion, `calibrate` fits `(R_j, s_j[, b_j, k_j])` to outputs
//! under a known motion, `criteria` filters channels (SAE J211 CFC) and computes the head-impact
//! criteria of a motion.
//!
//! # Errors
//! Bad input raises `ValueError` with the sentence the CLI prints for it; a failure that is not
//! the input's fault (no convergence, a numerical breakdown) raises `RuntimeError`. A Rust panic
//! is caught ([`guard`]) and raised as `RuntimeError`, never an abort of the interpreter. Long
//! computations run with the GIL released and check for Ctrl-C between chunks of samples.
//!
//! # Example (Python)
//! ```text
//! import numpy as np, gyrofree
//! lay = gyrofree.Layout.from_csv("layout.csv")
//! sim = gyrofree.simulate(lay, "paper", noise=0.01, seed=1)
//! out = gyrofree.reconstruct(lay, sim["data"], t=sim["t"], initial_rate=sim["ang_rate"][0])
//! print(np.abs(out["ang_rate"] - sim["ang_rate"]).max())
//! ```

use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

mod arrays;
mod calibrate;
mod criteria;
mod layout;
mod mimu;
mod reconstruct;
mod simulate;

/// A failure of a call, raised in Python as `ValueError` (bad input, the CLI's exit code 2) or
/// `RuntimeError` (anything else, exit code 1).
#[derive(Debug)]
pub enum Failure {
    /// The input's fault.
    BadInput(String),
    /// Not the input's fault.
    Other(String),
}

impl Failure {
    /// Bad input.
    pub fn bad(message: impl std::fmt::Display) -> Self {
        Self::BadInput(message.to_string())
    }
    /// Any other failure.
    pub fn other(message: impl std::fmt::Display) -> Self {
        Self::Other(message.to_string())
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> Self {
        match f {
            Failure::BadInput(m) => PyValueError::new_err(m),
            Failure::Other(m) => PyRuntimeError::new_err(m),
        }
    }
}

impl From<formats::FormatError> for Failure {
    fn from(e: formats::FormatError) -> Self {
        Self::bad(e)
    }
}

/// Result of the Rust side of a call.
pub type Fallible<T> = Result<T, Failure>;

/// Runs `f`, turning a panic into a `RuntimeError` that names it as a bug instead of letting it
/// unwind into the interpreter.
pub fn guard<T>(f: impl FnOnce() -> Fallible<T>) -> Fallible<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(Failure::other(format!(
                "internal error in gyrofree (please report it): {what}"
            )))
        }
    }
}

/// The native module; the package `gyrofree` re-exports it with NumPy conversions and
/// docstrings (`python/gyrofree/__init__.py`).
#[pymodule]
#[pyo3(name = "_native")]
fn gyrofree_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<layout::PyLayout>()?;
    m.add_function(wrap_pyfunction!(reconstruct::reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct::solver_names, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct::default_solver, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate::calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(criteria::cfc_filter, m)?)?;
    m.add_function(wrap_pyfunction!(criteria::impact, m)?)?;
    m.add_function(wrap_pyfunction!(mimu::read_mimu4444bt, m)?)?;
    m.add_function(wrap_pyfunction!(mimu::mimu_layout, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
