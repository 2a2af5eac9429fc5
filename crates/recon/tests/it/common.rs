//! Shared helpers of the integration tests: smooth random records and error measures.

use kinematics::{Layout, Motion, Vec3};
use recon::{Options, ReconError, Solver, build_solver};
use simgen::{Integrator, MotionOptions, MotionProfile, generate_motion};

/// A smooth random record: three sines per component (up to 2 Hz), `Ω(0) = 0`, exact
/// integration of `Ω̇`, the angular part scaled so that `max |Ω| = peak_rate`.
pub fn smooth_record(seed: u64, samples: usize, dt: f64, peak_rate: f64) -> Vec<(f64, Motion)> {
    let opts = MotionOptions {
        samples,
        dt,
        initial_rate: Vec3::zeros(),
        integrator: Integrator::Exact,
        seed,
        ..MotionOptions::default()
    };
    let base = MotionProfile::random_sines(seed, 3, 10.0, 10.0, 2.0);
    let rec = generate_motion(&base, &opts).expect("valid profile");
    let peak = rec
        .motion
        .iter()
        .map(|m| m.ang_rate.norm())
        .fold(0.0, f64::max);
    let k = peak_rate / peak;
    // Ω is linear in the Ω̇ amplitudes (Ω₀ = 0), so scaling them scales Ω exactly.
    rec.t
        .iter()
        .zip(&rec.motion)
        .map(|(&t, m)| (t, Motion::new(m.accel, m.ang_accel * k, m.ang_rate * k)))
        .collect()
}

/// Relative errors of one estimate: Ω against `max(|Ω|, 1 rad/s)`, Ω̇ against
/// `max(|Ω̇|, 1 rad/s²)`, σ_L against `max(|σ_L|, 1 m/s²)`.
pub fn rel_errors(est: &Motion, truth: &Motion) -> [f64; 3] {
    let rel = |a: Vec3, b: Vec3| (a - b).norm() / b.norm().max(1.0);
    [
        rel(est.ang_rate, truth.ang_rate),
        rel(est.ang_accel, truth.ang_accel),
        rel(est.accel, truth.accel),
    ]
}

/// Whether an estimate is "exact" in the sense of issue #4: 1e-6 in Ω, 1e-5 in Ω̇ and σ_L.
pub fn is_exact(est: &Motion, truth: &Motion) -> bool {
    let e = rel_errors(est, truth);
    e[0] <= 1e-6 && e[1] <= 1e-5 && e[2] <= 1e-5
}

/// Runs `solver` over a noise-free record of `layout` started from the true initial rate;
/// returns per sample the estimate (or the error).
pub fn run(
    name: &str,
    layout: &Layout,
    record: &[(f64, Motion)],
) -> Vec<Result<recon::Estimate, ReconError>> {
    let opts = Options::new().with_initial_rate(record[0].1.ang_rate);
    let mut solver: Box<dyn Solver> = build_solver(name, layout, &opts).expect("layout served");
    record
        .iter()
        .map(|(t, m)| solver.step(*t, &layout.outputs(m)))
        .collect()
}

/// `base` with a copy of each of its sensors `copies` (same position and direction, named
/// `copy0`, `copy1`, …) appended: outputs that repeat theirs.
pub fn with_copies(base: &Layout, copies: &[usize]) -> Layout {
    let mut sensors = base.sensors().to_vec();
    for (k, &j) in copies.iter().enumerate() {
        let s = &base.sensors()[j];
        sensors.push(
            kinematics::Sensor::new(format!("copy{k}"), s.position(), s.direction()).unwrap(),
        );
    }
    Layout::new(sensors).unwrap()
}
