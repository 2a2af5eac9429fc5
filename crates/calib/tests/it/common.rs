//! Shared helpers: random rich motions, geometry strategies, and an independent
//! finite-difference Gauss–Newton over `(R, s)` built on `kinematics` only.

use kinematics::{Motion, Sensor, Vec3};
use nalgebra::{DMatrix, DVector, Rotation3, Unit};
use proptest::prelude::*;
use simgen::{MotionOptions, MotionProfile, generate_motion};

/// A rich motion: three random sines per component, a non-zero initial rate so that the body
/// turns about all three axes from the first sample, `samples` samples at 20 Hz.
pub fn rich_motion(seed: u64, samples: usize) -> Vec<Motion> {
    let profile = MotionProfile::random_sines(seed, 3, 3.0, 4.0, 2.0);
    let opts = MotionOptions {
        samples,
        dt: 0.05,
        initial_rate: Vec3::new(1.0, -0.7, 0.5),
        seed,
        ..MotionOptions::paper()
    };
    generate_motion(&profile, &opts).unwrap().motion
}

/// A unit vector normal to `v` (unit), chosen by `angle` about `v`.
pub fn normal_to(v: &Vec3, angle: f64) -> Vec3 {
    let helper = if v.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    let a = v.cross(&helper).normalize();
    let b = v.cross(&a);
    a * angle.cos() + b * angle.sin()
}

/// A true sensor with `|R|` log-uniform in [1 cm, 1 m] and the angle `φ` between `R` and `s` in
/// [0.3, π − 0.3] (away from the parallel configurations the paper's frame excludes).
pub fn true_sensor() -> impl Strategy<Value = Sensor> {
    (
        (0.01f64).ln()..=(1.0f64).ln(),
        testkit::unit_vec3(),
        0.3..=(std::f64::consts::PI - 0.3),
        0.0..std::f64::consts::TAU,
    )
        .prop_map(|(lr, r, phi, spin)| {
            let s = r * phi.cos() + normal_to(&r, spin) * phi.sin();
            Sensor::new("a", r * lr.exp(), s).unwrap()
        })
}

/// A nominal sensor: `truth` moved by up to `dpos` (m, in a random direction) and tilted by up
/// to `tilt` (rad, about a random axis normal to its direction).
pub fn perturbed(dpos: f64, tilt: f64) -> impl Strategy<Value = (Vec3, f64, f64, f64)> {
    (
        testkit::unit_vec3(),
        0.0..=dpos,
        0.0..=tilt,
        0.0..std::f64::consts::TAU,
    )
}

/// Applies a perturbation drawn by [`perturbed`].
pub fn apply(truth: &Sensor, p: &(Vec3, f64, f64, f64)) -> Sensor {
    let (dir, d, tilt, spin) = *p;
    let s = truth.direction();
    let axis = Unit::new_normalize(normal_to(&s, spin));
    let s_new = Rotation3::from_axis_angle(&axis, tilt) * s;
    Sensor::with_errors(
        truth.name(),
        truth.position() + dir * d,
        s_new,
        truth.bias(),
        truth.scale(),
    )
    .unwrap()
}

/// Residual sum of squares of ideal outputs of `(position, direction)` against `y`.
pub fn rss(position: &Vec3, direction: &Vec3, motion: &[Motion], y: &[f64]) -> f64 {
    residuals(position, direction, motion, y).norm_squared()
}

fn residuals(position: &Vec3, direction: &Vec3, motion: &[Motion], y: &[f64]) -> DVector<f64> {
    let s = Sensor::new("fd", *position, *direction).unwrap();
    DVector::from_iterator(y.len(), motion.iter().zip(y).map(|(m, yi)| yi - s.ideal(m)))
}

/// The plain least-squares problem over `(R, s)`: `x = (R, a, b)` with
/// `s = normalize(s₀ + a e_a + b e_b)` about the current `s₀`. Returns the central-difference
/// Jacobian of the residual and the residual.
fn fd_system(
    position: &Vec3,
    direction: &Vec3,
    motion: &[Motion],
    y: &[f64],
) -> (DMatrix<f64>, DVector<f64>) {
    let ea = normal_to(direction, 0.0);
    let eb = direction.cross(&ea);
    let geometry = |x: &[f64; 5]| {
        let p = position + Vec3::new(x[0], x[1], x[2]);
        let d = (direction + ea * x[3] + eb * x[4]).normalize();
        (p, d)
    };
    let r0 = residuals(position, direction, motion, y);
    let mut j = DMatrix::zeros(y.len(), 5);
    // Central differences: truncation error O(h²) and rounding O(ε/h) balance near h ≈ ε^(1/3);
    // the position step is scaled by the range so that both kinds of unknowns see the same
    // relative perturbation.
    let scale = [position.norm(), position.norm(), position.norm(), 1.0, 1.0];
    for k in 0..5 {
        let h = 1e-5 * scale[k];
        let mut xp = [0.0; 5];
        let mut xm = [0.0; 5];
        xp[k] = h;
        xm[k] = -h;
        let (pp, dp) = geometry(&xp);
        let (pm, dm) = geometry(&xm);
        // The model is y − ŷ: the Jacobian of ŷ is minus that of the residual.
        let col = (residuals(&pm, &dm, motion, y) - residuals(&pp, &dp, motion, y)) / (2.0 * h);
        j.set_column(k, &col);
    }
    (j, r0)
}

/// An independent Gauss–Newton over `(R, s)` with a finite-difference Jacobian, from
/// `(position, direction)`; returns the final geometry.
pub fn fd_gauss_newton(
    mut position: Vec3,
    mut direction: Vec3,
    motion: &[Motion],
    y: &[f64],
) -> (Vec3, Vec3) {
    for _ in 0..60 {
        let (j, r) = fd_system(&position, &direction, motion, y);
        let step = j.svd(true, true).solve(&r, 1e-14).unwrap();
        let ea = normal_to(&direction, 0.0);
        let eb = direction.cross(&ea);
        position += Vec3::new(step[0], step[1], step[2]);
        direction = (direction + ea * step[3] + eb * step[4]).normalize();
        let size = (Vec3::new(step[0], step[1], step[2]).norm() / position.norm())
            .max(step[3].abs())
            .max(step[4].abs());
        if size < 1e-13 {
            break;
        }
    }
    (position, direction)
}

/// The gradient of `½‖r‖²` over `(R, a, b)` at a geometry, relative to `‖J‖·‖r‖`: zero at a
/// stationary point of the plain least-squares problem.
pub fn relative_gradient(position: &Vec3, direction: &Vec3, motion: &[Motion], y: &[f64]) -> f64 {
    let (j, r) = fd_system(position, direction, motion, y);
    (j.transpose() * &r).norm() / (j.norm() * r.norm())
}
