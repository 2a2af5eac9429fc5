//! `gyrofree.calibrate`: each sensor's position and direction (and optionally bias and scale)
//! from its outputs under a known motion, with `calib::calibrate_layout_with` exactly as
//! `gyrofree calibrate` runs it (a positive noise column is the known 1-σ of the covariance).

use calib::{CalibError, CalibOptions, Calibration, Method};
use kinematics::{Layout, Vec3};
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays::{check_2d, f64_array, to_py1, to_py2, view2};
use crate::layout::PyLayout;
use crate::simulate::motion_from_mapping;
use crate::{Failure, guard};

fn v3(py: Python<'_>, v: Vec3) -> Bound<'_, numpy::PyArray1<f64>> {
    to_py1(py, vec![v.x, v.y, v.z])
}

fn report<'py>(py: Python<'py>, c: &Calibration) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let s = &c.sensor;
    d.set_item("name", s.name())?;
    d.set_item("samples", c.samples)?;
    d.set_item("iterations", c.iterations)?;
    d.set_item("converged", c.converged)?;
    d.set_item("residual_rms", c.residual_rms)?;
    d.set_item("condition", c.condition)?;
    d.set_item("position", v3(py, s.position()))?;
    d.set_item("direction", v3(py, s.direction()))?;
    d.set_item("bias", s.bias())?;
    d.set_item("scale", s.scale())?;
    match &c.uncertainty {
        Some(u) => {
            d.set_item("noise_sigma", u.noise_sigma)?;
            d.set_item("sigma_position", v3(py, u.sigma_position))?;
            d.set_item("sigma_direction", v3(py, u.sigma_direction))?;
            d.set_item("sigma_angle", u.sigma_angle)?;
            d.set_item("sigma_bias", u.sigma_bias)?;
            d.set_item("sigma_scale", u.sigma_scale)?;
            let m = |m: &kinematics::Mat3| -> PyResult<_> {
                let v: Vec<f64> = (0..3)
                    .flat_map(|i| (0..3).map(move |j| (i, j)))
                    .map(|(i, j)| m[(i, j)])
                    .collect();
                to_py2(py, v, 3)
            };
            d.set_item("position_covariance", m(&u.position_covariance)?)?;
            d.set_item("direction_covariance", m(&u.direction_covariance)?)?;
        }
        None => {
            for key in [
                "noise_sigma",
                "sigma_position",
                "sigma_direction",
                "sigma_angle",
                "sigma_bias",
                "sigma_scale",
                "position_covariance",
                "direction_covariance",
            ] {
                d.set_item(key, py.None())?;
            }
        }
    }
    Ok(d)
}

/// Calibrates every sensor of a nominal layout from its outputs under a known motion, as
/// `gyrofree calibrate` does (each sensor independently, in parallel).
///
/// layout:         the nominal gyrofree.Layout: the starting geometry of every sensor; a
///                 positive noise column is taken as the known 1-σ output noise (m/s²) for
///                 the uncertainty, else the noise is estimated from the residual.
/// motion:         the known motion: a dict with accel σ_L (m/s²), ang_accel Ω̇ (rad/s²),
///                 ang_rate Ω (rad/s), each (n, 3) (as returned by simulate or reconstruct).
/// data:           (n, N) outputs, m/s², columns in layout order, at the motion's samples.
/// bias, scale:    also estimate each sensor's bias (m/s²) and scale factor.
/// method:         "gn" (Gauss–Newton, the paper's recipe) or "lm" (Levenberg–Marquardt).
/// max_iterations: iteration cap per sensor.
///
/// Returns (calibrated Layout, reports): one dict per sensor with name, samples, iterations,
/// converged, residual_rms (m/s²), condition, position (m), direction, bias (m/s²), scale,
/// noise_sigma (m/s²), sigma_position (m), sigma_direction, sigma_angle (rad), sigma_bias,
/// sigma_scale (1-σ; None when not estimated or with as many samples as unknowns),
/// position_covariance (m², 3×3), direction_covariance (3×3). Non-convergence is a result
/// (converged False, the last iterate), not an error.
#[pyfunction]
#[pyo3(signature = (layout, motion, data, bias=false, scale=false, method="gn", max_iterations=50))]
#[allow(clippy::too_many_arguments)]
pub fn calibrate<'py>(
    py: Python<'py>,
    layout: &PyLayout,
    motion: &Bound<'py, PyAny>,
    data: &Bound<'py, PyAny>,
    bias: bool,
    scale: bool,
    method: &str,
    max_iterations: usize,
) -> PyResult<(PyLayout, Bound<'py, PyList>)> {
    let method = match method {
        "gn" => Method::GaussNewton,
        "lm" => Method::LevenbergMarquardt,
        other => {
            return Err(Failure::bad(format!("unknown method '{other}' (known: gn, lm)")).into());
        }
    };
    if max_iterations == 0 {
        return Err(Failure::bad(
            "the number of samples must be at least 1, got 0 (max_iterations)",
        )
        .into());
    }
    let (_, motion) = motion_from_mapping(motion, "the motion")?;
    let n = layout.layout.len();
    let data = f64_array(data, "data")?;
    check_2d(&data, "data", None, n)?;
    if data.shape()[0] != motion.len() {
        return Err(Failure::bad(format!(
            "data has {} samples but the motion has {}: they must hold the same samples",
            data.shape()[0],
            motion.len()
        ))
        .into());
    }
    let rows: Vec<Vec<f64>> = view2(&data)
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect();
    let opts = CalibOptions {
        method,
        estimate_bias: bias,
        estimate_scale: scale,
        max_iterations,
        ..CalibOptions::default()
    };
    let nominal = layout.layout.clone();
    let noise = layout.noise.clone();
    let results = py.detach(move || {
        guard(move || {
            Ok(calib::calibrate_layout_with(
                &nominal,
                &motion,
                &rows,
                |j| CalibOptions {
                    noise_sigma: noise.as_ref().map(|v| v[j]).filter(|&s| s > 0.0),
                    ..opts.clone()
                },
            ))
        })
    })?;
    let mut sensors = Vec::with_capacity(n);
    let mut reports = Vec::with_capacity(n);
    for (s, r) in layout.layout.sensors().iter().zip(results) {
        match r {
            Ok(c) => {
                sensors.push(c.sensor.clone());
                reports.push(c);
            }
            Err(e @ CalibError::Breakdown(_)) => {
                return Err(Failure::other(format!("sensor '{}': {e}", s.name())).into());
            }
            Err(e) => return Err(Failure::bad(format!("sensor '{}': {e}", s.name())).into()),
        }
    }
    let calibrated = Layout::new(sensors).map_err(Failure::other)?;
    let list = PyList::empty(py);
    for c in &reports {
        list.append(report(py, c)?)?;
    }
    Ok((
        PyLayout {
            layout: calibrated,
            noise: None,
            source: None,
            clocks: false,
        },
        list,
    ))
}
