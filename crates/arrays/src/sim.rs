//! Simulated arrays with a known truth for the tests: a smooth random motion of crate
//! `simgen` (sums of sines with an exact integral), read by triaxial units with their own
//! gain matrices, small rotations of their axes on top of them, biases, positions and sampling
//! clocks, and a rate reference rotated and delayed against the accelerometers. Every unit
//! reads the exact field at the instant it sampled (no first-order model in the simulation).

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
    /// Gain row per axis without the unit's rotation (what a static fit gives the dynamic
    /// fit to start from).
    pub gain: Vec<Vec3>,
    /// Rotation vector `θ_u` per unit (order of [`ArrayLayout::units`]), rad: axis `j` of
    /// unit `u` reads with the gain row `exp([θ_u]×) gain[j]`.
    pub unit_rotation: Vec<Vec3>,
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

impl SimRecord {
    /// An empty record with room for `samples`.
    fn with_capacity(samples: usize) -> Self {
        Self {
            t: Vec::with_capacity(samples),
            rows: Vec::with_capacity(samples),
            reference: Vec::with_capacity(samples),
            truth: Vec::with_capacity(samples),
        }
    }
}

/// The position of each sensor of `a`, m.
pub fn positions(a: &ArrayLayout) -> Vec<Vec3> {
    a.layout.sensors().iter().map(|s| s.position()).collect()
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
        unit_rotation: vec![Vec3::zeros(); units.len()],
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

/// A hand-tumbling motion as strong as the MIMU4444BT recording's (|Ω̇| of about 900 rad/s²),
/// but at lower frequencies (sines up to 2.5 Hz): its rates are about three times the
/// recording's and its specific force changes six times as slowly ([`hand`] has both like
/// the recording).
pub fn violent(seed: u64) -> (MotionProfile, Vec3) {
    (
        MotionProfile::random_sines(seed, 3, 20.0, 900.0, 2.5),
        Vec3::new(15.0, -10.0, 8.0),
    )
}

/// A hand-tumbling motion like the MIMU4444BT recording's moving part as the accelerometers
/// see it (exp_1, t = 495–545.6 s, no-timing reconstruction on the nominal layout, medians:
/// |Ω| 30 rad/s, |Ω̇| 1021 rad/s², |σ_L| 30 m/s², |σ̇_L| 1003 m/s³ and |Ω̈| 3.3·10⁴ rad/s³ by
/// central differences at 62.5 Hz): sines up to 10 Hz, specific force of 35 m/s² and angular
/// acceleration of 1200 rad/s² (sums of amplitudes). On seed 1 (3000 samples) the same
/// measures read 27, 921, 25, 980 and 3.9·10⁴. [`violent`] has the recording's |Ω̇| but rates
/// about three times as large (median 85 rad/s) and a specific force six times as slow
/// (|σ̇_L| 155 m/s³): there the term `δ_u·2ΩᵀM_jΩ̇` of the timing model, which the window
/// patterns of module `timing` leave out, is the largest timing signal, and that route does
/// not find the clocks (docs/real-data.md, "Simulated checks"). The recording's motion is
/// rougher still (content up to the 31-Hz Nyquist frequency), which sums of sines up to
/// 10 Hz do not imitate.
pub fn hand(seed: u64) -> (MotionProfile, Vec3) {
    (
        MotionProfile::random_sines(seed, 3, 35.0, 1200.0, 10.0),
        Vec3::new(5.0, -10.0, 8.0),
    )
}

/// The motion of a clock draw ([`clock_draw`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ClockMotion {
    /// [`violent`]: the recording's |Ω̇| at low frequency (large rates, slow specific force).
    #[default]
    Violent,
    /// [`hand`]: the recording's rates, angular acceleration and jerk of the specific force.
    Hand,
}

impl ClockMotion {
    /// The profile and the initial rate of draw `seed`.
    pub fn profile(self, seed: u64) -> (MotionProfile, Vec3) {
        match self {
            Self::Violent => violent(seed),
            Self::Hand => hand(seed),
        }
    }
}

/// Draws a rotation vector per unit, each component normal with 1-σ `sd / √3` (RMS angle
/// `sd`), into `truth.unit_rotation`.
pub fn with_unit_rotations(truth: &mut SimArray, sd: f64, rng: &mut impl Rng) {
    for th in &mut truth.unit_rotation {
        *th = Vec3::new(gauss(rng), gauss(rng), gauss(rng)) * (sd / 3f64.sqrt());
    }
}

/// The gain row each axis reads with: `exp([θ_u]×) gain[j]`.
pub fn read_gains(truth: &SimArray) -> Vec<Vec3> {
    let unit = truth.nominal.unit_index();
    truth
        .gain
        .iter()
        .enumerate()
        .map(|(j, g)| {
            nalgebra::Rotation3::from_scaled_axis(truth.unit_rotation[unit[j]]).matrix() * g
        })
        .collect()
}

/// `samples` host samples every `dt` of the motion read by `truth` (each unit at its own
/// sampling instant `t_n − a_u(n)`, with its rotated gain rows), with white noise, and the
/// reference.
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
    let gain = read_gains(truth);
    let mut out = SimRecord::with_capacity(samples);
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
                gain[j].dot(&field(&m, &truth.position[j])) + truth.bias[j] + noise.sample(rng)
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

/// The nominal layout with the true gains (without the units' rotations) and biases
/// (positions nominal).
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

/// A simulated problem of the dynamic fit: the truth, the layout with the true instrument
/// (positions nominal), calibrated outputs, the reference and the units' true offsets.
pub type DynamicProblem = (
    SimArray,
    ArrayLayout,
    Vec<Vec<f64>>,
    Vec<Vec3>,
    Option<Vec<Vec<f64>>>,
);

/// The RMS angle of the units' rotations in the dynamic fit's Monte Carlo, rad (0.5°).
pub const UNIT_ROTATION_SD: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// The MIMU4444BT-like problem of the dynamic fit's Monte Carlo, drawn from `seed`: per-triad
/// gain matrices, the triads' axes rotated on top of them by [`UNIT_ROTATION_SD`] (RMS),
/// 1-mm position errors, the reference rotated by 0.5° and delayed by −0.5 ms, units on
/// their own 1-kHz clocks read every 16 ms (when `clocks`), noise 0.03 m/s², `samples`
/// samples of [`tumbling`] motion at 62.5 Hz. The layout given has the gains without the
/// rotations.
pub fn dynamic_problem(seed: u64, samples: usize, clocks: bool) -> DynamicProblem {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut truth = random_truth(&mimu_array(0.03), 1e-3, clocks, &mut rng);
    with_unit_rotations(&mut truth, UNIT_ROTATION_SD, &mut rng);
    let (profile, w0) = tumbling(seed);
    let rec = simulate(&truth, &profile, w0, samples, 0.016, &mut rng);
    let a = with_true_instrument(&truth);
    let model = crate::timing::ArrayModel::new(&a, None).expect("a valid simulated layout");
    let p: Vec<Vec<f64>> = rec.rows.iter().map(|y| model.calibrate(y)).collect();
    let offsets = truth.clocks.as_ref().map(|c| {
        (0..samples)
            .map(|n| crate::timing::offsets_at(c, |u, _| c[u].phase, n as f64))
            .collect()
    });
    (truth, a, p, rec.reference, offsets)
}

/// The parameter groups of the dynamic fit, in the order of [`DynamicDraw::z`].
pub const DYNAMIC_GROUPS: [&str; 4] = ["positions", "rotation", "delay", "unit rotations"];

/// The largest reported rotation 1-σ of a draw counted in the Monte Carlo, rad (0.1°, twelve
/// times the typical 0.008°). On about one simulated draw in 400 the motion leaves a rotation
/// axis poorly determined: the fit reports 0.46° and misses by 3.4° (a local minimum along the
/// weak direction), which the linearised 1-σ cannot describe; such draws are counted apart.
pub const WELL_DETERMINED: f64 = 0.1 * std::f64::consts::PI / 180.0;

/// One draw of the dynamic fit's Monte Carlo.
#[derive(Clone, Debug)]
pub struct DynamicDraw {
    /// The seed.
    pub seed: u64,
    /// Normalised errors `(fit − truth)/σ` per group ([`DYNAMIC_GROUPS`]), the truth in the
    /// fit's gauges ([`truth_in_gauge`]): positions (3 per unit), rotation (3, left
    /// increments), delay (1), unit rotations (3 per unit).
    pub z: [Vec<f64>; 4],
    /// Per group, the χ² of its errors with its block of the reported covariance and its
    /// degrees of freedom (positions and unit rotations `3U − 3`: the gauges; rotation 3;
    /// delay 1).
    pub group_chi2: [(f64, usize); 4],
    /// The χ² of all errors with the full reported covariance, and its degrees of freedom
    /// (`6U − 2`).
    pub chi2: (f64, usize),
    /// Largest reported rotation 1-σ, rad.
    pub rotation_sigma: f64,
    /// The condition number of the fit's normal matrix (correlation form).
    pub condition: f64,
}

impl DynamicDraw {
    /// Whether the fit flags the draw as poorly determined ([`WELL_DETERMINED`]).
    pub fn flagged(&self) -> bool {
        self.rotation_sigma.partial_cmp(&WELL_DETERMINED) != Some(std::cmp::Ordering::Less)
    }
}

/// The truth of a dynamic problem in the fit's gauges: the position changes per unit from
/// the nominal positions of `a` (zero mean), the reference's rotation and the unit rotation
/// vectors (zero mean). The outputs do not change when every unit's axes and position and
/// the reference are rotated together (`R_u → QR_u`, `r_u → Qr_u`, `R → QR`: `σ_L`, `Ω` and
/// `Ω̇` turn with them); `Q` is the rotation that makes the unit rotation vectors
/// `log(QR_u)` sum to zero, found by the fixed point `Q ← exp(−[mean_u log(QR_u)]×) Q` from
/// `Q = I` (each step leaves a mean of second order in the angles: 10 steps reach rounding).
pub fn truth_in_gauge(truth: &SimArray, a: &ArrayLayout) -> (Vec<Vec3>, Mat3, Vec<Vec3>) {
    use nalgebra::Rotation3;
    let units = a.units();
    let nu = units.len();
    let turns: Vec<Mat3> = truth
        .unit_rotation
        .iter()
        .map(|t| *Rotation3::from_scaled_axis(*t).matrix())
        .collect();
    let log = |q: &Mat3, u: usize| Rotation3::from_matrix(&(q * turns[u])).scaled_axis();
    let mut q = Mat3::identity();
    for _ in 0..10 {
        let mean = (0..nu).map(|u| log(&q, u)).sum::<Vec3>() / nu as f64;
        q = Rotation3::from_scaled_axis(-mean).matrix() * q;
    }
    let shift: Vec<Vec3> = units
        .iter()
        .map(|(_, m)| q * truth.position[m[0]] - a.layout.sensors()[m[0]].position())
        .collect();
    let mean = shift.iter().sum::<Vec3>() / nu as f64;
    (
        shift.iter().map(|s| s - mean).collect(),
        q * truth.rotation,
        (0..nu).map(|u| log(&q, u)).collect(),
    )
}

/// `eᵀ C⁺ e` and the rank of `C` (gauge-singular), in correlation form: the parameters'
/// scales differ by 10⁴, so the pseudo-inverse's relative tolerance is applied to the
/// correlation matrix `K = DCD` (an absolute tolerance on the covariance had zeroed a draw's
/// χ²): with `K = VΛVᵀ` (faer's self-adjoint eigendecomposition), `χ² = Σ (v_iᵀw)²/λ_i`
/// over `λ_i > 10⁻⁹ λ_max`, `w = De`. (nalgebra's SVD and `pseudo_inverse` did this before;
/// audited over the Monte Carlo's covariances — 100 draws of the dynamic fit with clocks and
/// 100 without, 5 matrices each, 52×52 down to 1×1, and 43 of the self-calibration's 24×24 —
/// the SVD recomposed 8 of the 1 043 correlation matrices only to 1e-10 … 2.5e-5 of their
/// largest entry, putting χ² off by up to 8.1e-8 relative; the eigendecomposition's residual
/// `‖KV − VΛ‖_max` stayed below 3.4e-13 on all of them, and the two routes chose the same
/// rank on every matrix, the kept eigenvalues at least 8.2e-6 of the largest, the dropped
/// at most 3.6e-15. Harmless for the χ²/ν bounds of `cargo xtask mc-array`, but no reason
/// to keep an inaccurate route: test `chi2_is_the_quadratic_form_on_the_range`.)
pub fn chi2_of(err: &[f64], cov: &nalgebra::DMatrix<f64>) -> (f64, usize) {
    let k = err.len();
    if k == 0 || cov.nrows() != k || cov.ncols() != k {
        return (f64::NAN, 0);
    }
    let d: Vec<f64> = (0..k)
        .map(|i| {
            let v = cov[(i, i)];
            if v > 0.0 { 1.0 / v.sqrt() } else { 0.0 }
        })
        .collect();
    // The lower triangle, symmetrised (the covariances are symmetric up to rounding).
    let corr =
        faer::Mat::<f64>::from_fn(k, k, |i, j| 0.5 * (cov[(i, j)] + cov[(j, i)]) * d[i] * d[j]);
    let Ok(eig) = corr.self_adjoint_eigen(faer::Side::Lower) else {
        return (f64::NAN, 0);
    };
    let (v, lam) = (eig.U(), eig.S().column_vector());
    let max = (0..k).map(|i| lam[i].abs()).fold(0.0, f64::max);
    let w: Vec<f64> = (0..k).map(|i| err[i] * d[i]).collect();
    let (mut chi2, mut rank) = (0.0, 0);
    for i in 0..k {
        if lam[i] > 1e-9 * max {
            rank += 1;
            let c: f64 = (0..k).map(|r| v[(r, i)] * w[r]).sum();
            chi2 += c * c / lam[i];
        }
    }
    (chi2, rank)
}

/// One draw of the dynamic fit's Monte Carlo ([`dynamic_problem`], default options with the
/// unit rotations fitted); an error when the fit refuses the draw.
pub fn dynamic_draw(
    seed: u64,
    samples: usize,
    clocks: bool,
) -> Result<DynamicDraw, crate::ArrayError> {
    use crate::dynamic::{DynamicOptions, fit_dynamic};
    let (truth, a, p, reference, offsets) = dynamic_problem(seed, samples, clocks);
    let fit = fit_dynamic(
        &a,
        &p,
        &reference,
        offsets.as_deref(),
        &DynamicOptions {
            fit_unit_rotations: true,
            ..DynamicOptions::default()
        },
    )?;
    let nu = a.units().len();
    let (shift, rotation, turn) = truth_in_gauge(&truth, &a);
    let n = 6 * nu + 4;
    let t0 = 3 * nu + 4;
    let mut err = vec![0.0; n];
    let mut sigma = vec![0.0; n];
    for u in 0..nu {
        for c in 0..3 {
            err[3 * u + c] = fit.shift[u][c] - shift[u][c];
            sigma[3 * u + c] = fit.shift_sigma[u][c];
            err[t0 + 3 * u + c] = fit.unit_rotation[u][c] - turn[u][c];
            sigma[t0 + 3 * u + c] = fit.unit_rotation_sigma[u][c];
        }
    }
    // Rotation error as a left increment: exp([e]×) = R̂ Rᵀ.
    let rot = *nalgebra::Rotation3::from_scaled_axis(fit.rotation).matrix();
    let e = nalgebra::Rotation3::from_matrix(&(rot * rotation.transpose())).scaled_axis();
    for c in 0..3 {
        err[3 * nu + c] = e[c];
        sigma[3 * nu + c] = fit.rotation_sigma[c];
    }
    err[3 * nu + 3] = fit.delay - truth.delay;
    sigma[3 * nu + 3] = fit.delay_sigma;
    let ranges = [0..3 * nu, 3 * nu..3 * nu + 3, 3 * nu + 3..3 * nu + 4, t0..n];
    let z = ranges
        .clone()
        .map(|r| r.map(|i| err[i] / sigma[i]).collect::<Vec<f64>>());
    let group_chi2 = ranges.map(|r| {
        let block = fit
            .covariance
            .view((r.start, r.start), (r.len(), r.len()))
            .into_owned();
        chi2_of(&err[r], &block)
    });
    Ok(DynamicDraw {
        seed,
        z,
        group_chi2,
        chi2: chi2_of(&err, &fit.covariance),
        rotation_sigma: fit.rotation_sigma.max(),
        condition: fit.condition,
    })
}

/// Per group of a Monte Carlo: mean z², share within 1σ, largest |z|, and the pooled χ² and
/// its degrees of freedom.
#[derive(Clone, Debug, Default)]
pub struct GroupSummary {
    /// Mean of z² over the group's parameters and the counted draws.
    pub mean_z2: f64,
    /// Share of `|z| ≤ 1`.
    pub within: f64,
    /// Largest `|z|`.
    pub max_z: f64,
    /// Pooled χ² of the group (each draw with its block of the covariance).
    pub chi2: f64,
    /// Its degrees of freedom.
    pub dof: usize,
}

/// The summary of a Monte Carlo of the dynamic fit.
#[derive(Clone, Debug)]
pub struct DynamicSummary {
    /// First seed (draw `d` uses `seed + d`).
    pub seed: u64,
    /// Draws run.
    pub draws: usize,
    /// Clocks simulated (and their offsets given to the fit).
    pub clocks: bool,
    /// Per group ([`DYNAMIC_GROUPS`]).
    pub groups: [GroupSummary; 4],
    /// Pooled χ² of all parameters with the full covariance, and its degrees of freedom.
    pub chi2: (f64, usize),
    /// Largest χ² of one draw (full covariance) and its seed.
    pub worst: (f64, u64),
    /// Smallest and largest condition number of a counted draw's normal matrix.
    pub condition: (f64, f64),
    /// Seeds of the draws the fit flags as poorly determined (left out of the statistics).
    pub flagged: Vec<u64>,
    /// Seeds of the draws the fit refused, with the message (left out, counted).
    pub failed: Vec<(u64, String)>,
}

/// Pools the draws `seed, seed + 1, …` (`draws` of them) of [`dynamic_draw`].
pub fn dynamic_monte_carlo(
    seed: u64,
    draws: usize,
    samples: usize,
    clocks: bool,
) -> DynamicSummary {
    let mut out = DynamicSummary {
        seed,
        draws,
        clocks,
        groups: Default::default(),
        chi2: (0.0, 0),
        worst: (0.0, seed),
        condition: (f64::INFINITY, 0.0),
        flagged: Vec::new(),
        failed: Vec::new(),
    };
    let mut all: [Vec<f64>; 4] = Default::default();
    for d in 0..draws as u64 {
        let s = seed.wrapping_add(d);
        let draw = match dynamic_draw(s, samples, clocks) {
            Ok(x) => x,
            Err(e) => {
                out.failed.push((s, e.to_string()));
                continue;
            }
        };
        if draw.flagged() {
            out.flagged.push(s);
            continue;
        }
        for k in 0..DYNAMIC_GROUPS.len() {
            all[k].extend(&draw.z[k]);
            out.groups[k].chi2 += draw.group_chi2[k].0;
            out.groups[k].dof += draw.group_chi2[k].1;
        }
        out.chi2.0 += draw.chi2.0;
        out.chi2.1 += draw.chi2.1;
        out.condition = (
            out.condition.0.min(draw.condition),
            out.condition.1.max(draw.condition),
        );
        if draw.chi2.0 > out.worst.0 {
            out.worst = (draw.chi2.0, s);
        }
    }
    for (g, v) in out.groups.iter_mut().zip(&all) {
        let n = v.len().max(1) as f64;
        g.mean_z2 = v.iter().map(|x| x * x).sum::<f64>() / n;
        g.within = v.iter().filter(|x| x.abs() <= 1.0).count() as f64 / n;
        g.max_z = v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    }
    out
}

/// The quantile of `χ²_ν / ν` at the standard normal quantile `z` (Wilson–Hilferty: `(χ²/ν)^{1/3}`
/// is nearly normal with mean `1 − 2/(9ν)` and variance `2/(9ν)`; relative error below 10⁻³
/// for `ν ≥ 20` at `|z| ≤ 3.3`).
pub fn chi2_ratio_quantile(nu: usize, z: f64) -> f64 {
    let v = 2.0 / (9.0 * nu.max(1) as f64);
    (1.0 - v + z * v.sqrt()).powi(3)
}

/// The standard normal quantile of a two-sided probability of 10⁻³: the sampling allowance of
/// the Monte Carlo checks ([`chi2_ratio_bounds`], `cargo xtask mc-array`).
pub const MC_Z: f64 = 3.29;

/// The relative error the Monte Carlo checks allow in a reported variance: `χ²/ν` within
/// `1 ± MC_TOL` beyond its sampling allowance (the 1-σ right to 5 %; the fits are
/// linearised).
pub const MC_TOL: f64 = 0.1;

/// The bounds every Monte Carlo check puts on a pooled `χ²_ν/ν`, or on a variance ratio with
/// `ν` degrees of freedom: `[(1 − MC_TOL) q_ν(−MC_Z), (1 + MC_TOL) q_ν(MC_Z)]`, `q` of
/// [`chi2_ratio_quantile`].
pub fn chi2_ratio_bounds(nu: usize) -> (f64, f64) {
    (
        (1.0 - MC_TOL) * chi2_ratio_quantile(nu, -MC_Z),
        (1.0 + MC_TOL) * chi2_ratio_quantile(nu, MC_Z),
    )
}

/// Satterthwaite's degrees of freedom of a sum of squared normal errors of variances `σ_i²`,
/// from `Σσ²` and `Σσ⁴`: `(Σσ²)²/Σσ⁴`, the `ν` of the scaled χ² with the sum's first two
/// moments (the count of the errors when their variances are equal, fewer when one weighs
/// more).
pub fn satterthwaite_dof(sum_var: f64, sum_var2: f64) -> usize {
    (sum_var * sum_var / sum_var2).floor() as usize
}

/// One draw of the self-calibration's Monte Carlo (module `selfcal`).
#[derive(Clone, Debug)]
pub struct SelfCalDraw {
    /// The seed.
    pub seed: u64,
    /// Normalised errors of the position changes (centroid gauge), 3 per unit.
    pub z: Vec<f64>,
    /// χ² of the errors with the reported covariance and its rank (`3U − 3`, one fewer with
    /// the scale held).
    pub chi2: (f64, usize),
    /// Normalised errors of the unit rotations (zero-mean gauge, `truth_in_gauge`), 3 per
    /// unit (empty when not fitted).
    pub rotation_z: Vec<f64>,
    /// χ² of the rotation errors with their block of the reported covariance and its rank
    /// (`3U − 3`; zero when not fitted).
    pub rotation_chi2: (f64, usize),
    /// The fitted scale's error (true scale from the true positions) and its reported 1-σ
    /// (0 and 0 with the scale held).
    pub scale_error: (f64, f64),
    /// The fitted variance factor.
    pub variance_factor: f64,
    /// RMS of the reported 1-σ of the position changes' components, m.
    pub position_sigma: f64,
    /// RMS of the reported 1-σ of the unit rotations' components, rad (0 when not fitted).
    pub rotation_sigma: f64,
}

impl SelfCalDraw {
    /// The fitted scale's error over its 1-σ (0 with the scale held, whose error and 1-σ are
    /// both 0).
    pub fn scale_z(&self) -> f64 {
        match self.scale_error {
            (0.0, 0.0) => 0.0,
            (e, sd) => e / sd,
        }
    }
}

/// The motion of a self-calibration draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SelfCalMotion {
    /// [`tumbling`]: sums of sines (smooth, not the filter's process model).
    Tumbling,
    /// The sines of [`tumbling`] with `Ω` the trapezoidal integral of `Ω̇` on the sample grid
    /// instead of the exact one: the one-step relation `Ω_{n+1} − Ω_n = Δt (Ω̇_n + Ω̇_{n+1})/2`
    /// that the white-jerk model's conditional mean assumes, without its smooth-motion error
    /// `−Δt³ Ω⃛/12` (which on a sine is `+ω²Δt²/12` of the step and reads as a scale: module
    /// doc of `selfcal`).
    TumblingTrapezoid,
    /// The filter's own process model ([`white_jerk`]): `Ω̇` integrated white jerk of this
    /// density, rad²/s⁵.
    WhiteJerk(f64),
}

/// A record of the process model of `selfcal` read by `truth` (no clocks): the state `(Ω, Ω̇)`
/// starts at `(w0, wd0)` and follows the exact discretisation of white jerk of density `q`
/// (`x_{n+1} = F x_n + w_n`, `Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]]` per axis, drawn by its
/// Cholesky factor; `q ≥ 0`), with a constant specific force (it drops out of the projected model);
/// white noise on every axis. The reference is the true rate (unrotated, no delay).
pub fn white_jerk(
    truth: &SimArray,
    q: f64,
    w0: Vec3,
    wd0: Vec3,
    samples: usize,
    dt: f64,
    rng: &mut impl Rng,
) -> SimRecord {
    let noise = Normal::new(0.0, truth.noise).expect("positive noise");
    // The Cholesky factor of q [[Δt³/3, Δt²/2], [Δt²/2, Δt]]: l11 = √(qΔt³/3),
    // l21 = (qΔt²/2)/l11 = √(3qΔt)/2, l22 = √(qΔt − l21²) = √(qΔt)/2.
    let l11 = (q * dt.powi(3) / 3.0).sqrt();
    let l21 = (3.0 * q * dt).sqrt() / 2.0;
    let l22 = (q * dt).sqrt() / 2.0;
    let (mut w, mut wd) = (w0, wd0);
    let accel = Vec3::new(0.5, -9.8, 1.0);
    let gain = read_gains(truth);
    let mut out = SimRecord::with_capacity(samples);
    for n in 0..samples {
        if n > 0 {
            for i in 0..3 {
                let (g1, g2) = (gauss(rng), gauss(rng));
                w[i] += dt * wd[i] + l11 * g1;
                wd[i] += l21 * g1 + l22 * g2;
            }
        }
        let m = kinematics::Motion::new(accel, wd, w);
        push_exact_rate(&mut out, truth, &gain, &m, n as f64 * dt, &noise, rng);
    }
    out
}

/// Appends the sample at `t` of the motion `m` read by `truth` (every unit at `t`, with the
/// gain rows `gain`), with white noise; the reference and the truth are `m`'s rate.
fn push_exact_rate(
    out: &mut SimRecord,
    truth: &SimArray,
    gain: &[Vec3],
    m: &kinematics::Motion,
    t: f64,
    noise: &Normal<f64>,
    rng: &mut impl Rng,
) {
    out.t.push(t);
    out.rows.push(
        (0..gain.len())
            .map(|j| gain[j].dot(&field(m, &truth.position[j])) + truth.bias[j] + noise.sample(rng))
            .collect(),
    );
    out.reference.push(m.ang_rate);
    out.truth.push(m.ang_rate);
}

/// [`SelfCalMotion::TumblingTrapezoid`]: the motion of `profile` sampled every `dt` with the
/// rate integrated by the trapezoidal rule on the samples, read by `truth` (its clocks are not
/// simulated: every unit reads at `t_n`), white noise on every axis; the reference is that rate.
fn tumbling_trapezoid(
    truth: &SimArray,
    profile: &MotionProfile,
    initial_rate: Vec3,
    samples: usize,
    dt: f64,
    rng: &mut impl Rng,
) -> SimRecord {
    let noise = Normal::new(0.0, truth.noise).expect("positive noise");
    let gain = read_gains(truth);
    let mut out = SimRecord::with_capacity(samples);
    let mut w = initial_rate;
    let mut previous: Option<Vec3> = None;
    for n in 0..samples {
        let tn = n as f64 * dt;
        let exact = motion_at(profile, initial_rate, tn);
        if let Some(wd) = previous {
            w += (wd + exact.ang_accel) * (0.5 * dt);
        }
        previous = Some(exact.ang_accel);
        let m = kinematics::Motion::new(exact.accel, exact.ang_accel, w);
        push_exact_rate(&mut out, truth, &gain, &m, tn, &noise, rng);
    }
    out
}

/// A self-calibration draw: the MIMU4444BT-like array of [`random_truth`] (1-mm position
/// errors, true gains given, no clocks, noise 0.03 m/s²), `samples` samples of `motion`
/// every `dt` ([`tumbling`], or [`white_jerk`] from the rate of [`tumbling`] and
/// `Ω̇ = (50, −30, 40)` rad/s²), the start rates from the default estimator on the nominal
/// positions on the tumbling motion, the true rates on white jerk (that case checks the
/// likelihood on its own model, not the start: the default estimator's rates were on a wrong
/// branch over most of some white-jerk records), fitted with `opts`. With
/// [`SelfCalOptions::fix_scale`](crate::selfcal::SelfCalOptions::fix_scale) the true array has
/// the nominal scale (the scale component of its random shifts removed) and the fit holds it.
/// With `unit_rotation_sd > 0` the units' axes are rotated on top of the true gains by that
/// RMS angle ([`with_unit_rotations`], drawn after the truth; the layout given has the gains
/// without them), fitted when `opts.fit_unit_rotations`; the truth is compared in the fit's
/// gauges ([`truth_in_gauge`]: centroid, mean rotation zero).
pub fn selfcal_draw(
    seed: u64,
    samples: usize,
    dt: f64,
    motion: SelfCalMotion,
    unit_rotation_sd: f64,
    opts: &crate::selfcal::SelfCalOptions,
) -> Result<SelfCalDraw, crate::ArrayError> {
    let fix_scale = opts.fix_scale;
    let fit_unit_rotations = opts.fit_unit_rotations;
    let (truth, a, t, p, start) =
        selfcal_problem(seed, samples, dt, fix_scale, motion, unit_rotation_sd)?;
    let fit = crate::selfcal::self_calibrate(&a, &t, &p, &start, opts)?;
    let nu = a.units().len();
    let (shift, _, turn) = truth_in_gauge(&truth, &a);
    let nominal: Vec<Vec3> = a
        .units()
        .iter()
        .map(|(_, m)| a.layout.sensors()[m[0]].position())
        .collect();
    let c = nominal.iter().sum::<Vec3>() / nu as f64;
    let rho: Vec<Vec3> = nominal.iter().map(|r| r - c).collect();
    let norm2: f64 = rho.iter().map(Vec3::norm_squared).sum();
    let true_scale = 1.0 + rho.iter().zip(&shift).map(|(r, s)| r.dot(s)).sum::<f64>() / norm2;
    let err: Vec<f64> = (0..3 * nu)
        .map(|i| fit.shift[i / 3][i % 3] - shift[i / 3][i % 3])
        .collect();
    let z = (0..3 * nu)
        .map(|i| err[i] / fit.shift_sigma[i / 3][i % 3])
        .collect();
    let (rotation_z, rotation_chi2) = if fit_unit_rotations {
        let e: Vec<f64> = (0..3 * nu)
            .map(|i| fit.unit_rotation[i / 3][i % 3] - turn[i / 3][i % 3])
            .collect();
        let block = fit
            .joint_covariance
            .view((3 * nu, 3 * nu), (3 * nu, 3 * nu))
            .into_owned();
        (
            (0..3 * nu)
                .map(|i| e[i] / fit.unit_rotation_sigma[i / 3][i % 3])
                .collect(),
            chi2_of(&e, &block),
        )
    } else {
        (Vec::new(), (0.0, 0))
    };
    Ok(SelfCalDraw {
        seed,
        z,
        chi2: chi2_of(&err, &fit.covariance),
        rotation_z,
        rotation_chi2,
        scale_error: if fix_scale {
            (0.0, 0.0)
        } else {
            (fit.scale.0 - true_scale, fit.scale.1)
        },
        variance_factor: fit.variance_factor,
        position_sigma: rms(&fit.shift_sigma),
        rotation_sigma: rms(&fit.unit_rotation_sigma),
    })
}

/// The RMS of the components of `v`.
fn rms(v: &[Vec3]) -> f64 {
    (v.iter().map(Vec3::norm_squared).sum::<f64>() / (3 * v.len().max(1)) as f64).sqrt()
}

/// A simulated problem of the self-calibration ([`selfcal_draw`]): the truth, the layout
/// given (true gains without the unit rotations, nominal positions), the times, the
/// calibrated outputs and the start rates.
pub type SelfCalProblem = (SimArray, ArrayLayout, Vec<f64>, Vec<Vec<f64>>, Vec<Vec3>);

/// The problem of [`selfcal_draw`] (its arguments but the fit's).
pub fn selfcal_problem(
    seed: u64,
    samples: usize,
    dt: f64,
    fix_scale: bool,
    motion: SelfCalMotion,
    unit_rotation_sd: f64,
) -> Result<SelfCalProblem, crate::ArrayError> {
    use crate::estimator::{RecordOptions, Timing, reconstruct_record};
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut truth = random_truth(&mimu_array(0.03), 1e-3, false, &mut rng);
    if unit_rotation_sd > 0.0 {
        with_unit_rotations(&mut truth, unit_rotation_sd, &mut rng);
    }
    let nominal_units = truth.nominal.units();
    let unit_of = truth.nominal.unit_index();
    let nominal_pos = positions(&truth.nominal);
    if fix_scale {
        // A true array of the nominal scale (what holding it assumes): the true shifts'
        // scale component removed, `Δr_u − (c − 1) ρ_u`.
        let nu = nominal_units.len();
        let at = |u: usize| nominal_units[u].1[0];
        let c = (0..nu).map(|u| nominal_pos[at(u)]).sum::<Vec3>() / nu as f64;
        let mean = (0..nu)
            .map(|u| truth.position[at(u)] - nominal_pos[at(u)])
            .sum::<Vec3>()
            / nu as f64;
        let (mut num, mut den) = (0.0, 0.0);
        for u in 0..nu {
            let rho = nominal_pos[at(u)] - c;
            num += rho.dot(&(truth.position[at(u)] - nominal_pos[at(u)] - mean));
            den += rho.norm_squared();
        }
        for (j, p) in truth.position.iter_mut().enumerate() {
            let rho = nominal_pos[nominal_units[unit_of[j]].1[0]] - c;
            *p -= rho * (num / den);
        }
    }
    let (profile, w0) = tumbling(seed);
    let rec = match motion {
        SelfCalMotion::TumblingTrapezoid => {
            tumbling_trapezoid(&truth, &profile, w0, samples, dt, &mut rng)
        }
        SelfCalMotion::Tumbling => simulate(&truth, &profile, w0, samples, dt, &mut rng),
        SelfCalMotion::WhiteJerk(q) => white_jerk(
            &truth,
            q,
            w0,
            Vec3::new(50.0, -30.0, 40.0),
            samples,
            dt,
            &mut rng,
        ),
    };
    let a = with_true_instrument(&truth);
    let model = crate::timing::ArrayModel::new(&a, None)?;
    let p: Vec<Vec<f64>> = rec.rows.iter().map(|y| model.calibrate(y)).collect();
    let start: Vec<Vec3> = match motion {
        SelfCalMotion::Tumbling | SelfCalMotion::TumblingTrapezoid => reconstruct_record(
            &a,
            &rec.t,
            &rec.rows,
            &Timing::None,
            &RecordOptions::default(),
        )?
        .motion
        .iter()
        .map(|m| m.ang_rate)
        .collect(),
        SelfCalMotion::WhiteJerk(_) => rec.truth.clone(),
    };
    Ok((truth, a, rec.t, p, start))
}

/// One draw of the clocks' Monte Carlo ([`clock_draw`]).
#[derive(Clone, Debug)]
pub struct ClockDraw {
    /// The seed.
    pub seed: u64,
    /// The true clocks.
    pub truth: Vec<ClockModel>,
    /// The fit.
    pub fit: crate::timing::ClockFit,
    /// Per unit, per block centre of the fit's phase track: the error of the unit's sawtooth
    /// phase `φ_u(n) + s_u n` against the truth's, cycles, wrapped into `[−½, ½)`.
    pub phase_error: Vec<Vec<f64>>,
    /// Per unit: the error of its offset `δ_u(n)` against the truth's, s, at every sample.
    pub offset_error: Vec<Vec<f64>>,
    /// Per unit: the reported 1-σ of a block's phase (`calibrate::phase_sigma`), cycles.
    pub phase_sigma: Vec<f64>,
    /// The route chosen and its tracker (the first note of `calibrate::clocks_of_record`).
    pub route: String,
}

/// One draw of the clocks' Monte Carlo: the MIMU4444BT-like array of [`random_truth`] with
/// clocks (period 1 ms, beats in ±0.045 cycles per sample, phases uniform), its true gains,
/// biases and positions given, `samples` host samples every 16 ms of `motion` ([`violent`] or
/// [`hand`], [`ClockMotion`]), noise 0.03 m/s²; the clocks estimated from the accelerometers alone as
/// `calibrate-array` does ([`crate::calibrate::clocks_of_record`], the whole record moving,
/// default options but the clock route: `route`, [`crate::estimator::Tracker::Auto`] for
/// `calibrate-array`'s default).
pub fn clock_draw(
    seed: u64,
    samples: usize,
    route: crate::estimator::Tracker,
    motion: ClockMotion,
) -> Result<ClockDraw, crate::ArrayError> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut truth = random_truth(&mimu_array(0.03), 0.0, true, &mut rng);
    truth.position = positions(&truth.nominal);
    let (profile, w0) = motion.profile(seed);
    let rec = simulate(&truth, &profile, w0, samples, 0.016, &mut rng);
    let a = with_true_instrument(&truth);
    let (fit, notes) = crate::calibrate::clocks_of_record(
        &a,
        &rec.t,
        &rec.rows,
        0,
        &crate::calibrate::CalibrateOptions {
            clock_route: route,
            ..crate::calibrate::CalibrateOptions::default()
        },
    )?;
    let clocks = truth.clocks.clone().expect("clocks simulated");
    let wrap = |x: f64| x - (x + 0.5).floor();
    let phase_error = (0..clocks.len())
        .map(|u| {
            fit.track
                .at
                .iter()
                .map(|&n| {
                    let fitted = fit.track.phase(u, n) + fit.clocks[u].beat * n;
                    wrap(fitted - (clocks[u].phase + clocks[u].beat * n))
                })
                .collect()
        })
        .collect();
    let mut offset_error = vec![Vec::with_capacity(samples); clocks.len()];
    for n in 0..samples {
        let x = n as f64;
        let fitted = crate::timing::offsets_at(&fit.clocks, |u, m| fit.track.phase(u, m), x);
        let true_offsets = crate::timing::offsets_at(&clocks, |u, _| clocks[u].phase, x);
        for (u, e) in offset_error.iter_mut().enumerate() {
            e.push(fitted[u] - true_offsets[u]);
        }
    }
    let phase_sigma = fit
        .track
        .phase
        .iter()
        .map(|p| crate::calibrate::phase_sigma(p))
        .collect();
    let route = notes
        .first()
        .and_then(|n| n.split(';').next())
        .unwrap_or("")
        .to_string();
    Ok(ClockDraw {
        seed,
        truth: clocks,
        fit,
        phase_error,
        offset_error,
        phase_sigma,
        route,
    })
}

#[cfg(test)]
mod chi2_tests {
    use super::chi2_of;
    use nalgebra::{DMatrix, DVector};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Independent route without any decomposition: for `e = Cy` in the range of `C`,
    /// `eᵀC⁺e = yᵀCy = eᵀy`, and a null vector of the correlation matrix added leaves it. The covariances
    /// are built like the dynamic fit's (8 units: positions and unit rotations on the
    /// zero-sum gauge, 3 + 1 reference parameters; 46 of 52 identified), `C = S M R Mᵀ S` with
    /// `R` a random SPD matrix of condition about 10⁴ on the 46 reduced coordinates and the
    /// scales `S` 1e-4 m, 1e-3 rad, 1e-4 s as the fits' 1-σ. Relative 1e-10: the rounding of
    /// the eigendecomposition, `ε·cond(K)` with `K` the correlation matrix, leaves a factor of
    /// about 10² (measured 1.4e-15 on these draws; rank 46 on every draw).
    #[test]
    fn chi2_is_the_quadratic_form_on_the_range() {
        let units = 8;
        let zb = crate::lsq::centred_basis(units);
        let (full, reduced) = (6 * units + 4, 6 * (units - 1) + 4);
        let mut map = DMatrix::zeros(full, reduced);
        let t0 = 3 * units + 4;
        for u in 0..units {
            for k in 0..units - 1 {
                for a in 0..3 {
                    map[(3 * u + a, 3 * k + a)] = zb[(u, k)];
                    map[(t0 + 3 * u + a, 3 * (units - 1) + 4 + 3 * k + a)] = zb[(u, k)];
                }
            }
        }
        for i in 0..4 {
            map[(3 * units + i, 3 * (units - 1) + i)] = 1.0;
        }
        let scale: Vec<f64> = (0..full)
            .map(|i| match i {
                i if i < 3 * units => 1e-4,
                i if i < 3 * units + 3 => 1e-3,
                i if i == 3 * units + 3 => 1e-4,
                _ => 1e-3,
            })
            .collect();
        let mut worst: f64 = 0.0;
        for seed in 1..=20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let a = DMatrix::from_fn(reduced, reduced, |_, _| rng.random_range(-1.0..1.0));
            let r = &a * a.transpose() + DMatrix::identity(reduced, reduced) * 1e-2;
            let c0 = &map * r * map.transpose();
            let cov = DMatrix::from_fn(full, full, |i, j| c0[(i, j)] * scale[i] * scale[j]);
            let y = DVector::from_fn(full, |i, _| rng.random_range(-1.0..1.0) / scale[i]);
            let e = &cov * &y;
            let exact = e.dot(&y);
            let (chi2, rank) = chi2_of(e.as_slice(), &cov);
            assert_eq!(rank, reduced, "seed {seed}");
            worst = worst.max((chi2 - exact).abs() / exact);
            // A null vector of the correlation matrix `K = DCD` added to `w = De`: `D⁻¹u` with
            // `u` a null vector of `C` (a common shift of the positions' x), i.e. `diag(C)·u`
            // added to `e`. (In correlation form the pseudo-inverse ignores `K`'s null space,
            // `D⁻¹ null(C)`: on the range of `C`, where the Monte Carlo's errors lie, both in
            // the fits' gauges, the χ² is `eᵀC⁺e`.)
            let mut shifted = e.clone();
            for u in 0..units {
                shifted[3 * u] += 1e-3 * cov[(3 * u, 3 * u)];
            }
            let (chi2s, _) = chi2_of(shifted.as_slice(), &cov);
            worst = worst.max((chi2s - exact).abs() / exact);
        }
        eprintln!("worst relative error {worst:e}");
        assert!(worst < 1e-10, "{worst:e}");
    }

    #[test]
    fn chi2_of_a_mismatched_or_empty_input_is_nan() {
        assert!(chi2_of(&[], &DMatrix::zeros(0, 0)).0.is_nan());
        assert!(chi2_of(&[1.0, 2.0], &DMatrix::identity(3, 3)).0.is_nan());
    }
}
