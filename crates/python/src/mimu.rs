//! `gyrofree.read_mimu4444bt` and `gyrofree.mimu_layout`: the MIMU4444BT packet stream (eight
//! triaxial accelerometer + gyroscope IMUs) decoded by the Rust decoder, as NumPy arrays in the
//! board frame, and the nominal 24-sensor layout of its accelerometer axes.

use std::path::PathBuf;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{to_py1, to_py2};
use crate::layout::PyLayout;
use crate::{Failure, guard};

/// Decodes a MIMU4444BT recording (the 4-byte acknowledgement, then 106-byte packets with a
/// checksum; a failed packet is skipped to the next header byte).
///
/// Returns a dict: t (n,) s from the first packet; accel (n, 24) specific force in m/s², the
/// columns imu1_x, imu1_y, imu1_z, …, imu8_z of names (board frame, so they match
/// mimu_layout); gyro (n, 8, 3) the eight gyroscopes in rad/s (board frame; they saturate at
/// ±34.9 rad/s per axis); names (24 str); packets; skipped_bytes.
#[pyfunction]
pub fn read_mimu4444bt<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let rec = py.detach(|| guard(|| Ok(arrays::mimu::read_mimu4444bt(&path)?)))?;
    let n = rec.t.len();
    let accel: Vec<f64> = rec.accel.iter().flatten().copied().collect();
    let gyro: Vec<f64> = rec
        .gyro
        .iter()
        .flat_map(|g| g.iter().flat_map(|v| [v.x, v.y, v.z]))
        .collect();
    let d = PyDict::new(py);
    d.set_item("t", to_py1(py, rec.t))?;
    d.set_item("accel", to_py2(py, accel, 24)?)?;
    d.set_item(
        "gyro",
        PyArray1::from_vec(py, gyro).reshape([n, arrays::mimu::IMUS, 3])?,
    )?;
    d.set_item("names", arrays::mimu::sensor_names())?;
    d.set_item("packets", rec.packets)?;
    d.set_item("skipped_bytes", rec.skipped_bytes)?;
    Ok(d)
}

/// The nominal layout of the board's 24 accelerometer axes from IMU_positions.csv (header
/// `axes, IMU 1, …, IMU 8`, rows x, y, z in m): sensor imuK_A at IMU K's position, pointing
/// along board axis A, in the column order of read_mimu4444bt's accel.
#[pyfunction]
pub fn mimu_layout(positions_csv: PathBuf) -> PyResult<PyLayout> {
    let layout = guard(|| Ok(arrays::mimu::mimu_layout(&positions_csv)?))?;
    if layout.len() != 24 {
        return Err(Failure::other("the MIMU4444BT layout does not have 24 sensors").into());
    }
    Ok(PyLayout {
        layout,
        noise: None,
        source: Some(positions_csv.display().to_string()),
        clocks: false,
    })
}
