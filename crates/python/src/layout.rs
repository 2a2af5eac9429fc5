//! `gyrofree.Layout`: the sensors of an array (positions, unit directions, bias, scale, noise),
//! from NumPy arrays or a layout CSV, and `Layout.info`, the diagnostics of `gyrofree layout info`.

use std::path::PathBuf;

use kinematics::{Layout, Sensor, Vec3};
use numpy::PyUntypedArrayMethods;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use recon::ReconError;
use recon::crb::CrbModel;

use crate::arrays::{
    check_1d, check_2d, f64_array, opt_vec3, to_py1, vec3_rows, vec3s_to_py, view1, view2,
};
use crate::{Failure, Fallible, guard};

/// The noise level `info` uses when neither the argument nor the layout gives one, m/s² (the
/// CLI's default).
const DEFAULT_SIGMA: f64 = 0.01;

/// A layout of uni-axial accelerometers on a rigid body.
///
/// Layout(positions, directions, names=None, bias=None, scale=None, noise=None)
///
/// positions:  (N, 3) seismic-point positions R_j in the body frame, m.
/// directions: (N, 3) sensitive directions s_j (normalised here; must be non-zero).
/// names:      N unique non-empty names; default "a1" … "aN".
/// bias:       (N,) instrument bias b_j, m/s² (default 0).
/// scale:      (N,) scale factor k_j, 1 = ideal (default 1); the output is y = k·p + b.
/// noise:      (N,) white-noise 1-σ of each sensor, m/s² (optional; used by reconstruct's
///             Cramér–Rao column, the ml weighting, calibrate's covariance and info).
#[pyclass(name = "Layout", module = "gyrofree", frozen)]
#[derive(Clone)]
pub struct PyLayout {
    pub layout: Layout,
    pub noise: Option<Vec<f64>>,
    /// The file it was read from, named in error messages as the CLI names it.
    pub source: Option<String>,
    /// Whether the file carries the units' sampling clocks (`clock_period`, `clock_beat`,
    /// `clock_phase`, written by `gyrofree calibrate-array`), which `gyrofree reconstruct`
    /// tracks and [`crate::reconstruct::reconstruct`] does not.
    pub clocks: bool,
}

impl PyLayout {
    /// How error messages name this layout: its file, as the CLI does, or "the layout".
    pub fn label(&self) -> String {
        self.source.clone().unwrap_or_else(|| "the layout".into())
    }

    /// The per-sensor noise: `noise_sigma` on every sensor if given, else the layout's column.
    pub fn noise_or(&self, noise_sigma: Option<f64>) -> Fallible<Option<Vec<f64>>> {
        match noise_sigma {
            Some(s) if !(s.is_finite() && s >= 0.0) => Err(Failure::bad(format!(
                "noise_sigma = {s} is not a finite non-negative number"
            ))),
            Some(s) => Ok(Some(vec![s; self.layout.len()])),
            None => Ok(self.noise.clone()),
        }
    }
}

fn optional_column(
    obj: Option<&Bound<'_, PyAny>>,
    what: &str,
    n: usize,
) -> Fallible<Option<Vec<f64>>> {
    match obj.filter(|o| !o.is_none()) {
        None => Ok(None),
        Some(o) => {
            let a = f64_array(o, what)?;
            check_1d(&a, what, Some(n))?;
            Ok(Some(view1(&a).to_vec()))
        }
    }
}

#[pymethods]
impl PyLayout {
    #[new]
    #[pyo3(signature = (positions, directions, names=None, bias=None, scale=None, noise=None))]
    fn new(
        positions: &Bound<'_, PyAny>,
        directions: &Bound<'_, PyAny>,
        names: Option<Vec<String>>,
        bias: Option<&Bound<'_, PyAny>>,
        scale: Option<&Bound<'_, PyAny>>,
        noise: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let p = f64_array(positions, "positions")?;
        check_2d(&p, "positions", None, 3)?;
        let n = p.shape()[0];
        let d = f64_array(directions, "directions")?;
        check_2d(&d, "directions", Some(n), 3)?;
        let bias = optional_column(bias, "bias", n)?;
        let scale = optional_column(scale, "scale", n)?;
        let noise = optional_column(noise, "noise", n)?;
        if let Some(v) = &noise
            && let Some(j) = v.iter().position(|s| !(s.is_finite() && *s >= 0.0))
        {
            return Err(Failure::bad(format!(
                "noise of sensor {} is {}, not a finite non-negative number",
                j + 1,
                v[j]
            ))
            .into());
        }
        let names = match names {
            Some(v) if v.len() != n => {
                return Err(Failure::bad(format!(
                    "names has {} entries, expected {n} (one per sensor)",
                    v.len()
                ))
                .into());
            }
            Some(v) => v,
            None => (1..=n).map(|j| format!("a{j}")).collect(),
        };
        let (pv, dv) = (vec3_rows(&view2(&p)), vec3_rows(&view2(&d)));
        let mut sensors = Vec::with_capacity(n);
        for j in 0..n {
            let b = bias.as_ref().map_or(0.0, |v| v[j]);
            let k = scale.as_ref().map_or(1.0, |v| v[j]);
            sensors.push(
                Sensor::with_errors(names[j].clone(), pv[j], dv[j], b, k).map_err(Failure::bad)?,
            );
        }
        let layout = Layout::new(sensors).map_err(Failure::bad)?;
        Ok(Self {
            layout,
            noise,
            source: None,
            clocks: false,
        })
    }

    /// Reads a layout CSV (columns name,x,y,z,dx,dy,dz and optional bias, scale, noise).
    /// Errors name the file, line and column exactly as the CLI does.
    #[staticmethod]
    fn from_csv(path: PathBuf) -> PyResult<Self> {
        let table = guard(|| Ok(formats::read_layout(&path)?))?;
        let clocks = table.clock_period.is_some()
            || table.clock_beat.is_some()
            || table.clock_phase.is_some();
        Ok(Self {
            layout: table.layout,
            noise: table.noise,
            source: Some(path.display().to_string()),
            clocks,
        })
    }

    /// Writes the layout CSV (bias and scale columns when a sensor has instrument errors,
    /// noise when the layout has a noise column); numbers in the shortest text that reads back
    /// to the same float64.
    fn to_csv(&self, path: PathBuf) -> PyResult<()> {
        // Written beside the destination, then renamed over it: a failed write never leaves a
        // truncated file in place of an earlier good one.
        let name = path
            .file_name()
            .map_or_else(|| "layout".into(), |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.gyrofree-tmp"));
        let mut buf = Vec::new();
        formats::write_layout(&mut buf, &self.layout, false, self.noise.as_deref())
            .and_then(|()| std::fs::write(&tmp, buf))
            .and_then(|()| std::fs::rename(&tmp, &path))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                Failure::other(format!("cannot write {}: {e}", path.display()))
            })?;
        Ok(())
    }

    /// Sensor names, in order.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.layout.names().map(str::to_owned).collect()
    }

    /// (N, 3) positions R_j, m.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vec3s_to_py(py, self.layout.sensors().iter().map(Sensor::position))
    }

    /// (N, 3) unit sensitive directions s_j.
    #[getter]
    fn directions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vec3s_to_py(py, self.layout.sensors().iter().map(Sensor::direction))
    }

    /// (N,) instrument biases b_j, m/s².
    #[getter]
    fn bias<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(py, self.layout.sensors().iter().map(Sensor::bias).collect())
    }

    /// (N,) scale factors k_j (1 = ideal).
    #[getter]
    fn scale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_py1(
            py,
            self.layout.sensors().iter().map(Sensor::scale).collect(),
        )
    }

    /// (N,) white-noise 1-σ per sensor, m/s², or None when the layout has no noise column.
    #[getter]
    fn noise<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.noise.clone().map(|v| to_py1(py, v))
    }

    fn __len__(&self) -> usize {
        self.layout.len()
    }

    fn __repr__(&self) -> String {
        let names: Vec<&str> = self.layout.names().collect();
        let shown = if names.len() > 6 {
            format!("{}, …, {}", names[..3].join(", "), names[names.len() - 1])
        } else {
            names.join(", ")
        };
        format!("gyrofree.Layout({} sensors: {shown})", names.len())
    }

    /// The outputs y = k·p + b of every sensor for one motion sample (accel σ_L in m/s²,
    /// ang_accel Ω̇ in rad/s², ang_rate Ω in rad/s; body frame), as an (N,) array in m/s².
    fn outputs<'py>(
        &self,
        py: Python<'py>,
        accel: &Bound<'py, PyAny>,
        ang_accel: &Bound<'py, PyAny>,
        ang_rate: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = |o: &Bound<'py, PyAny>, what: &str| -> Fallible<Vec3> {
            opt_vec3(Some(o), what)?.ok_or_else(|| Failure::bad(format!("{what} is None")))
        };
        let m = kinematics::Motion::new(
            v(accel, "accel")?,
            v(ang_accel, "ang_accel")?,
            v(ang_rate, "ang_rate")?,
        );
        Ok(to_py1(py, self.layout.outputs(&m)))
    }

    /// What one sample of this layout determines, as `gyrofree layout info` prints it.
    ///
    /// rate:        Ω (rad/s) at which the Cramér–Rao bound is evaluated (default [1, 1, 1]).
    /// noise_sigma: white-noise 1-σ of every sensor, m/s² (default: the layout's noise column,
    ///              else 0.01, as the CLI).
    ///
    /// Returns a dict: sensors; h_rank, h_condition, h_singular_values (H = [s c], N×6);
    /// system_rank, system_condition (the 12-column [H G] of the linear solver);
    /// linear_solver (bool) and linear_note; solution_class (the CLI's sentence);
    /// noise_sigma (N,) and noise_source; rate (3,); crb: None when not available (see
    /// crb_note) or a dict with accel (m/s²), ang_accel (rad/s²), ang_rate (rad/s) 1-σ per axis,
    /// rate_rms = √E|Ω̂ − Ω|² (rad/s), covariance (9×9, SI), or unbounded: the reason;
    /// worst_direction: None or a dict with direction (3,), singular (bool),
    /// rate_sigma_at_unit_rate (rad/s at |Ω| = 1 rad/s; the bound scales as 1/|Ω|).
    #[pyo3(signature = (rate=None, noise_sigma=None))]
    fn info<'py>(
        &self,
        py: Python<'py>,
        rate: Option<&Bound<'py, PyAny>>,
        noise_sigma: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rate = opt_vec3(rate, "rate")?.unwrap_or_else(|| Vec3::new(1.0, 1.0, 1.0));
        if let Some(s) = noise_sigma
            && !(s.is_finite() && s > 0.0)
        {
            return Err(Failure::bad(format!(
                "'{s}' is not a finite positive number (noise_sigma)"
            ))
            .into());
        }
        let n = self.layout.len();
        let (sigma, source) = match (noise_sigma, &self.noise) {
            (Some(s), _) => (vec![s; n], "noise_sigma"),
            (None, Some(v)) => (v.clone(), "layout"),
            (None, None) => (vec![DEFAULT_SIGMA; n], "default"),
        };
        let layout = self.layout.clone();
        let label = self.label();
        let sig = sigma.clone();
        let (class, crb) = py.detach(move || {
            guard(move || {
                let class = recon::class::classify(&layout)
                    .map_err(|e| Failure::bad(format!("{label}: {e}")))?;
                if !class.resolves_rate {
                    return Ok((class, None));
                }
                let crb = match CrbModel::new(&layout, &sig) {
                    Ok(m) => Ok((m.at(&rate), m.worst_direction())),
                    Err(e @ (ReconError::BadOption { .. } | ReconError::NonFinite { .. })) => {
                        return Err(Failure::bad(format!("{label}: {e}")));
                    }
                    Err(e) => Err(e),
                };
                Ok((class, Some(crb)))
            })
        })?;
        let d = PyDict::new(py);
        d.set_item("sensors", n)?;
        d.set_item("h_rank", class.h.rank)?;
        d.set_item("h_condition", class.h.condition)?;
        d.set_item(
            "h_singular_values",
            to_py1(py, class.h.singular_values.clone()),
        )?;
        d.set_item("system_rank", class.system.rank)?;
        d.set_item("system_condition", class.system.condition)?;
        d.set_item("linear_solver", class.linear_note.is_empty())?;
        d.set_item(
            "linear_note",
            class
                .linear_note
                .trim()
                .trim_start_matches('(')
                .trim_end_matches(')'),
        )?;
        d.set_item("solution_class", &class.sentence)?;
        d.set_item("noise_sigma", to_py1(py, sigma))?;
        d.set_item("noise_source", source)?;
        d.set_item("rate", to_py1(py, vec![rate.x, rate.y, rate.z]))?;
        let v3 = |v: Vec3| to_py1(py, vec![v.x, v.y, v.z]);
        match crb {
            None => {
                d.set_item("crb", py.None())?;
                d.set_item("crb_note", recon::class::NO_BOUND)?;
                d.set_item("worst_direction", py.None())?;
            }
            Some(Err(e)) => {
                d.set_item("crb", py.None())?;
                d.set_item("crb_note", format!("not available ({e})"))?;
                d.set_item("worst_direction", py.None())?;
            }
            Some(Ok((at, worst))) => {
                let c = PyDict::new(py);
                match at {
                    Ok(b) => {
                        c.set_item("accel", v3(b.accel))?;
                        c.set_item("ang_accel", v3(b.ang_accel))?;
                        c.set_item("ang_rate", v3(b.ang_rate))?;
                        c.set_item("rate_rms", b.rate_mse().sqrt())?;
                        let cov: Vec<f64> = (0..9)
                            .flat_map(|i| (0..9).map(move |j| (i, j)))
                            .map(|(i, j)| b.covariance[(i, j)])
                            .collect();
                        c.set_item("covariance", crate::arrays::to_py2(py, cov, 9)?)?;
                        c.set_item("unbounded", py.None())?;
                    }
                    Err(e) => c.set_item("unbounded", e.to_string())?,
                }
                d.set_item("crb", c)?;
                d.set_item("crb_note", "")?;
                let w = PyDict::new(py);
                w.set_item("direction", v3(worst.direction))?;
                w.set_item("singular", worst.singular)?;
                w.set_item("rate_sigma_at_unit_rate", worst.rate_sigma_at_unit_rate)?;
                d.set_item("worst_direction", w)?;
            }
        }
        Ok(d)
    }
}
