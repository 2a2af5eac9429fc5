//! Simulated arrays with a known truth for the tests: a smooth random motion of crate
//! `simgen` (sums of sines with an exact integral), read by triaxial units with their own
//! gain matrices, biases, positions and sampling clocks, and a rate reference rotated and
//! delayed against the accelerometers. Every unit reads the exact field at the instant it
//! sampled (no first-order model in the simulation).

use kinematics::{Mat3, Vec3, field};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal, StandardNormal};
use simgen::{Component, MotionProfile};

use crate::layout::{ArrayLayout, ClockModel};

/// The truth of a simulated array (sensor order of `nominal`).
#[derive(Clone, Debug)]
pub struct SimArray {
    /// The nominal layout (units, noise) the calibration starts from.
    pub nominal: ArrayLayout,
    /// True gain row per axis.
    pub gain: Vec<Vec3>,
    /// True bias per axis, m/s².
    pub bias: Vec<f64>,
    /// True position per axis (the same within a unit), m.
    pub position: Vec<Vec3>,
    /// True clocks per unit (`None`: every unit samples at the time stamp).
    pub clocks: Option<Vec<ClockModel>>,
    /// Rotation of the reference into the array frame.
    pub rotation: Mat3,
    /// Delay: the reference at `t` is the array's rate at `t − delay`.
    pub delay: f64,
    /// White noise per axis, m/s².
    pub noise: f64,
}

/// A simulated record.
#[derive(Clone, Debug)]
pub struct SimRecord {
    /// Host time stamps, s.
    pub t: Vec<f64>,
    /// Raw outputs per sample.
    pub rows: Vec<Vec<f64>>,
    /// The reference rate per sample (its own frame).
    pub reference: Vec<Vec3>,
    /// The true rate per sample at the units' mean sampling instant (array frame).
    pub truth: Vec<Vec3>,
}

/// The MIMU4444BT geometry (8 triads) as units `imu1` … `imu8` with noise `noise`.
pub fn mimu_array(noise: f64) -> ArrayLayout {
    let mut a = ArrayLayout::plain(crate::mimu::nominal_layout(), Some(vec![noise; 24]));
    for (j, u) in a.unit.iter_mut().enumerate() {
        *u = format!("imu{}", j / 3 + 1);
    }
    a
}

fn gauss(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn small_rotation(rng: &mut impl Rng, sd: f64) -> Mat3 {
    let v = Vec3::new(gauss(rng), gauss(rng), gauss(rng)) * sd;
    *nalgebra::Rotation3::from_scaled_axis(v).matrix()
}

/// A random truth about `nominal`: per unit a gain matrix `I + E` (scale 0.5 %, cross-axis
/// 0.5 % 1-σ), biases of 0.3 m/s² 1-σ, positions moved by `position_sd` per component,
/// the reference rotated by 0.5° and delayed by −0.5 ms; clocks with period 1 ms, beats
/// uniform in ±0.045 cycles per sample and phases uniform, when `clocks`.
pub fn random_truth(
    nominal: &ArrayLayout,
    position_sd: f64,
    clocks: bool,
    rng: &mut impl Rng,
) -> SimArray {
    let units = nominal.units();
    let mut gain = vec![Vec3::zeros(); nominal.layout.len()];
    let mut position = vec![Vec3::zeros(); nominal.layout.len()];
    let sensors = nominal.layout.sensors();
    for (_, members) in &units {
        let e = Mat3::from_fn(|_, _| 0.005 * gauss(rng));
        let shift = Vec3::new(gauss(rng), gauss(rng), gauss(rng)) * position_sd;
        for &j in members {
            gain[j] = (Mat3::identity() + e).transpose() * sensors[j].direction();
            position[j] = sensors[j].position() + shift;
        }
    }
    let bias = (0..gain.len()).map(|_| 0.3 * gauss(rng)).collect();
    let clocks = clocks.then(|| {
        (0..units.len())
            .map(|_| ClockModel {
                period: 1e-3,
                beat: rng.random_range(-0.045..0.045),
                phase: rng.random_range(0.0..1.0),
            })
            .collect()
    });
    SimArray {
        nominal: nominal.clone(),
        gain,
        bias,
        position,
        clocks,
        rotation: small_rotation(rng, 0.5f64.to_radians() / 3f64.sqrt()),
        delay: -0.5e-3,
        noise: nominal.noise.as_ref().map_or(0.03, |n| n[0]),
    }
}

fn value(c: &Component, t: f64) -> f64 {
    match c {
        Component::Sines { terms } => terms
            .iter()
            .map(|s| s.amplitude * (std::f64::consts::TAU * s.frequency * t + s.phase).sin())
            .sum(),
        Component::Constant { value } => *value,
        _ => 0.0,
    }
}

/// The motion `(σ_L, Ω̇, Ω)` of `profile` at time `t` (exact).
pub fn motion_at(profile: &MotionProfile, initial_rate: Vec3, t: f64) -> kinematics::Motion {
    let c = &profile.components;
    kinematics::Motion::new(
        Vec3::new(value(&c[0], t), value(&c[1], t), value(&c[2], t)),
        Vec3::new(value(&c[3], t), value(&c[4], t), value(&c[5], t)),
        profile
            .exact_rate(t, initial_rate)
            .expect("sines have an exact integral"),
    )
}

/// A hand-tumbling-like motion: |Ω| of tens of rad/s, |Ω̇| of hundreds of rad/s².
pub fn tumbling(seed: u64) -> (MotionProfile, Vec3) {
    (
        MotionProfile::random_sines(seed, 3, 10.0, 300.0, 2.0),
        Vec3::new(12.0, -9.0, 6.0),
    )
}

/// A hand-tumbling motion as strong as the MIMU4444BT recording's (|Ω̇| of about 900 rad/s²).
pub fn violent(seed: u64) -> (MotionProfile, Vec3) {
    (
        MotionProfile::random_sines(seed, 3, 20.0, 900.0, 2.5),
        Vec3::new(15.0, -10.0, 8.0),
    )
}

/// `samples` host samples every `dt` of the motion read by `truth` (each unit at its own
/// sampling instant `t_n − a_u(n)`), with white noise, and the reference.
pub fn simulate(
    truth: &SimArray,
    profile: &MotionProfile,
    initial_rate: Vec3,
    samples: usize,
    dt: f64,
    rng: &mut impl Rng,
) -> SimRecord {
    let unit = truth.nominal.unit_index();
    let nu = unit.iter().max().map_or(0, |m| m + 1);
    let noise = Normal::new(0.0, truth.noise).expect("positive noise");
    let mut out = SimRecord {
        t: Vec::with_capacity(samples),
        rows: Vec::with_capacity(samples),
        reference: Vec::with_capacity(samples),
        truth: Vec::with_capacity(samples),
    };
    for n in 0..samples {
        let tn = n as f64 * dt;
        let ages: Vec<f64> = match &truth.clocks {
            Some(c) => c.iter().map(|c| c.age(n as f64)).collect(),
            None => vec![0.0; nu],
        };
        let mean_age = ages.iter().sum::<f64>() / nu as f64;
        let row = (0..truth.gain.len())
            .map(|j| {
                let m = motion_at(profile, initial_rate, tn - ages[unit[j]]);
                truth.gain[j].dot(&field(&m, &truth.position[j]))
                    + truth.bias[j]
                    + noise.sample(rng)
            })
            .collect();
        let at = tn - mean_age;
        let w = motion_at(profile, initial_rate, at - truth.delay).ang_rate;
        out.t.push(tn);
        out.rows.push(row);
        out.reference.push(truth.rotation.transpose() * w);
        out.truth
            .push(motion_at(profile, initial_rate, at).ang_rate);
    }
    out
}

/// A fresh seed per run (printed by the tests that use it, so that a failure can be
/// reproduced by `GYROFREE_TEST_SEED`).
pub fn seed() -> u64 {
    std::env::var("GYROFREE_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(rand::random)
}

/// The nominal layout with the true gains and biases (positions nominal).
pub fn with_true_instrument(truth: &SimArray) -> ArrayLayout {
    let sensors: Vec<kinematics::Sensor> = truth
        .nominal
        .layout
        .sensors()
        .iter()
        .enumerate()
        .map(|(j, s)| {
            kinematics::Sensor::with_errors(
                s.name(),
                s.position(),
                truth.gain[j],
                truth.bias[j],
                truth.gain[j].norm(),
            )
            .expect("finite")
        })
        .collect();
    let mut a = truth.nominal.clone();
    a.layout = kinematics::Layout::new(sensors).expect("names");
    a
}
