"""gyrofree: gyroscope-free IMUs on NumPy arrays.

Simulate, calibrate and reconstruct rigid-body motion from arrays of uni-axial linear
accelerometers. Sensor j at R_j (m) with unit direction s_j reads

    y_j = k_j * s_j . [sigma_L + (dOmega x + Omega x Omega x) R_j] + b_j      (m/s^2)

Every computation runs in the Rust crates of gyrofree (the same code as the `gyrofree`
command line, so the numbers are the CLI's bit for bit); this package converts NumPy arrays.
Units are SI: m, s, m/s^2, rad/s, rad/s^2; vectors are in the body frame of the layout.

- Layout(positions, directions, names=None, bias=None, scale=None, noise=None),
  Layout.from_csv(path), layout.to_csv(path), layout.info(rate=None, noise_sigma=None)
- reconstruct(layout, data, t=None, dt=None, solver=None, initial_rate=None, noise_sigma=None,
  ignore_clocks=False)
- simulate(layout, profile_or_motion, noise=0.0, seed=0, ...)
- calibrate(layout, motion, data, bias=False, scale=False, method="gn")
- solver_names(), default_solver(layout)
- cfc_filter(x, dt, cfc), impact(motion, point=None, axes="x,y,z", ...): SAE J211 filter and
  head-impact criteria (HIC15, HIC36, BrIC, DAMAGE)
- read_mimu4444bt(path), mimu_layout(positions_csv): the MIMU4444BT board recording

Bad input raises ValueError with the sentence the CLI prints; other failures RuntimeError.
"""

from ._native import (
    Layout,
    __version__,
    calibrate,
    cfc_filter,
    default_solver,
    impact,
    mimu_layout,
    read_mimu4444bt,
    reconstruct,
    simulate,
    solver_names,
)

__all__ = [
    "Layout",
    "__version__",
    "calibrate",
    "cfc_filter",
    "default_solver",
    "impact",
    "mimu_layout",
    "read_mimu4444bt",
    "reconstruct",
    "simulate",
    "solver_names",
]
