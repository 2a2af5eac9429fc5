//! Integration tests of the special arrangements: presets, eq. 24, the closed forms against the
//! true motion and against the general solvers of `recon`, eigen-structure, refusals.

use kinematics::{Layout, Motion, Sensor, Vec3};
use layouts::ballistometer::{RateBranches, eq24, normal, squared_cross, x_roots};
use layouts::structure::{circulant_eigenvalues, circulant_fit, reduced_quadratics};
use layouts::{
    BallistometerGeometry, BallistometerSolver, ThreeTwoSolver, ballistometer, build_solver,
    three_two_two_two, three_two_two_two_variant,
};
use proptest::prelude::*;
use recon::{Options, ReconError, Solver};

/// Motions of the size a crash dummy or a tumbling capsule sees: |σ_L| ≤ 20 m/s² per
/// component, |Ω̇| ≤ 20 rad/s², |Ω| ≤ 5 rad/s.
fn motion() -> impl Strategy<Value = Motion> {
    testkit::motion(20.0, 20.0, 5.0)
}

/// Ballistometer dimensions: Rb in [0.05, 0.3] m, ab a fraction 0.1–0.8 of it.
fn dims() -> impl Strategy<Value = (f64, f64)> {
    (0.05..0.3f64, 0.1..0.8f64).prop_map(|(rb, f)| (rb, rb * f))
}

fn with_rate(w: Vec3) -> Options {
    Options::new().with_initial_rate(w)
}

/// Scale of a vector error check: rounding in the closed forms is a few ε of the outputs'
/// size divided by a lever of at least 5 mm, so 1e-9 relative to `1 + |truth|` leaves six orders
/// of margin while catching any formula error (those are O(1) relative).
fn close(a: &Vec3, b: &Vec3, tol: f64) -> bool {
    (a - b).norm() <= tol * (1.0 + b.norm())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Eq. 24 on the preset: the three combinations equal (r_i × Ω)² for any motion.
    /// Relative 1e-12: the sums cancel σ_L and Ω̇ terms of size |p| ~ 30 m/s² against a
    /// divisor Rb − ab ≥ 0.01 m, so rounding is ~1e-13 of (1 + Σq).
    #[test]
    fn eq24_holds(m in motion(), (rb, ab) in dims()) {
        let layout = ballistometer(rb, ab).unwrap();
        let p: [f64; 9] = layout.outputs(&m).try_into().unwrap();
        let rhs = eq24(&p, rb, ab);
        let lhs = squared_cross(&m.ang_rate);
        // Relative to the size of the terms that are combined: 1e-12 is ~5000 ε, the sums
        // add three outputs (≲ 60 m/s²) and divide by Rb − ab ≥ 0.01 m.
        let scale = (p.iter().map(|v| v.abs()).sum::<f64>() / (rb - ab).abs()).max(1.0);
        for i in 0..3 {
            prop_assert!((rhs[i] - lhs[i]).abs() <= 1e-12 * scale,
                "q{} = {} vs {}", i + 1, rhs[i], lhs[i]);
        }
    }

    /// Every one of the four closed-form candidates reproduces the q_i, the true Ω is one of
    /// them, and the X quadratic's larger root is |Ω|², the smaller (n·Ω)².
    #[test]
    fn rate_branches_are_the_solutions(w in testkit::vec3(5.0)) {
        let q = squared_cross(&w);
        let b = RateBranches::solve(&q);
        let scale = 1.0 + w.norm_squared();
        for c in b.candidates() {
            let qc = squared_cross(&c);
            for i in 0..3 {
                prop_assert!((qc[i] - q[i]).abs() <= 1e-12 * scale);
            }
        }
        let nearest = b.candidates().iter().map(|c| (c - w).norm()).fold(f64::INFINITY, f64::min);
        prop_assert!(nearest <= 1e-7 * (1.0 + w.norm()), "true Ω missed by {nearest}");
        let x = x_roots(&q);
        prop_assert!((x[0] - w.norm_squared()).abs() <= 1e-12 * scale);
        prop_assert!((x[1] - w.dot(&normal()).powi(2)).abs() <= 1e-12 * scale);
    }

    /// One sample with the true Ω as initial rate: the closed form returns the true motion,
    /// and so does the general solver; the two agree to 1e-9.
    #[test]
    fn ballistometer_matches_truth_and_general_solver(m in motion(), (rb, ab) in dims()) {
        let layout = ballistometer(rb, ab).unwrap();
        let y = layout.outputs(&m);
        let opts = with_rate(m.ang_rate);
        let mut closed = build_solver("ballistometer", &layout, &opts).unwrap().unwrap();
        let est = closed.step(0.0, &y).unwrap();
        // The nearest-to-initial-rate rule picks the true branch unless the mirror image is
        // within rounding of it; the tolerance on Ω below would then still hold.
        prop_assert!(close(&est.motion.ang_rate, &m.ang_rate, 1e-7));
        prop_assert!(close(&est.motion.ang_accel, &m.ang_accel, 1e-6));
        prop_assert!(close(&est.motion.accel, &m.accel, 1e-6));
        let mut general = recon::build_solver("pencil", &layout, &opts).unwrap();
        let g = general.step(0.0, &y).unwrap();
        prop_assert!(close(&est.motion.ang_rate, &g.motion.ang_rate, 1e-9),
            "Ω {:?} vs general {:?}", est.motion.ang_rate, g.motion.ang_rate);
        prop_assert!(close(&est.motion.ang_accel, &g.motion.ang_accel, 1e-9));
        prop_assert!(close(&est.motion.accel, &g.motion.accel, 1e-9));
    }

    /// 3-2-2-2: σ_L, Ω̇ and the products are exact linear combinations; σ_L and Ω̇ agree with
    /// the general solver to 1e-9 (Ω is integrated, so compared with truth separately).
    #[test]
    fn three_two_linear_part(m in motion(), arm in 0.03..0.3f64) {
        let layout = three_two_two_two(arm).unwrap();
        let y = layout.outputs(&m);
        let opts = with_rate(m.ang_rate);
        let mut closed = ThreeTwoSolver::new(&layout, &opts).unwrap();
        let p = closed.geometry().ideal_readings(&y).unwrap();
        let (a, b, z) = closed.geometry().linear_part(&p);
        prop_assert!(close(&a, &m.accel, 1e-12));
        prop_assert!(close(&b, &m.ang_accel, 1e-11));
        prop_assert!(close(&z, &layouts::three_two::products(&m.ang_rate), 1e-11));
        let est = closed.step(0.0, &y).unwrap();
        let mut general = recon::build_solver("pencil", &layout, &opts).unwrap();
        let g = general.step(0.0, &y).unwrap();
        prop_assert!(close(&est.motion.ang_accel, &g.motion.ang_accel, 1e-9),
            "Ω̇ {:?} vs general {:?}", est.motion.ang_accel, g.motion.ang_accel);
        prop_assert!(close(&est.motion.accel, &g.motion.accel, 1e-9));
    }

    /// The ballistometer is recognised in any sensor order, with any sensor flipped and with
    /// instrument bias and scale, and the solver still returns the true motion.
    #[test]
    fn ballistometer_any_order_flips_and_instrument(
        m in motion(),
        perm in Just((0..9).collect::<Vec<usize>>()).prop_shuffle(),
        flips in proptest::collection::vec(any::<bool>(), 9),
        bias in proptest::collection::vec(-0.5..0.5f64, 9),
        scale in proptest::collection::vec(0.9..1.1f64, 9),
    ) {
        let base = ballistometer(0.12, 0.04).unwrap();
        let sensors: Vec<Sensor> = perm.iter().map(|&i| {
            let s = &base.sensors()[i];
            let d = if flips[i] { -s.direction() } else { s.direction() };
            Sensor::with_errors(format!("s{i}"), s.position(), d, bias[i], scale[i]).unwrap()
        }).collect();
        let layout = Layout::new(sensors).unwrap();
        let geom = BallistometerGeometry::identify(&layout).unwrap();
        prop_assert!((geom.rb - 0.12).abs() < 1e-15 && (geom.ab - 0.04).abs() < 1e-15);
        let mut s = BallistometerSolver::new(&layout, &with_rate(m.ang_rate)).unwrap();
        let est = s.step(0.0, &layout.outputs(&m)).unwrap();
        prop_assert!(close(&est.motion.ang_rate, &m.ang_rate, 1e-7));
        prop_assert!(close(&est.motion.ang_accel, &m.ang_accel, 1e-6));
        prop_assert!(close(&est.motion.accel, &m.accel, 1e-6));
    }
}

/// The written-out Ω̇ formulas of the crate docs, checked against the field model.
#[test]
fn documented_ang_accel_formulas() {
    let (rb, ab) = (0.1, 0.03);
    let layout = ballistometer(rb, ab).unwrap();
    let m = Motion::new(
        Vec3::new(0.3, -4.0, 9.8),
        Vec3::new(1.5, -2.5, 0.7),
        Vec3::new(1.1, 2.3, -0.4),
    );
    let p = layout.outputs(&m);
    let (w, d) = (m.ang_rate, m.ang_accel);
    let yz = (p[1] - p[5]) / ab + w.x * (w.y - w.z);
    let xz = (p[0] - p[4]) / ab + w.y * (w.z - w.x);
    let xy = (p[3] - p[2]) / ab + w.z * (w.x - w.y);
    assert!((yz - (d.y + d.z)).abs() < 1e-12);
    assert!((xz - (d.x + d.z)).abs() < 1e-12);
    assert!((xy - (d.x + d.y)).abs() < 1e-12);
    let n_dot = (p[0] - p[2] + p[3] - p[5] + p[1] - p[4]) / (2.0 * 3f64.sqrt() * ab);
    assert!((n_dot - d.dot(&normal())).abs() < 1e-12);
}

/// Tracking over a smooth record (dt = 2 ms, 5 s): the tracked branch never leaves the true
/// one, so the closed form is exact at every sample.
#[test]
fn ballistometer_tracks_a_record() {
    let layout = ballistometer(0.1, 0.03).unwrap();
    let profile = simgen::MotionProfile::random_sines(11, 3, 15.0, 30.0, 2.0);
    let opts = simgen::MotionOptions {
        samples: 2500,
        dt: 0.002,
        initial_rate: Vec3::new(1.0, -2.0, 0.5),
        integrator: simgen::Integrator::Exact,
        ..simgen::MotionOptions::paper()
    };
    let rec = simgen::generate_motion(&profile, &opts).unwrap();
    let data = simgen::sensor_outputs(&layout, &rec.motion, simgen::SensorNoise::None, 0);
    let mut s = BallistometerSolver::new(&layout, &with_rate(opts.initial_rate)).unwrap();
    let mut worst: f64 = 0.0;
    let mut close_calls = 0;
    for ((t, m), y) in rec.t.iter().zip(&rec.motion).zip(&data) {
        let est = s.step(*t, y).unwrap();
        worst = worst.max((est.motion.ang_rate - m.ang_rate).norm() / (1.0 + m.ang_rate.norm()));
        if est.separation < 0.1 {
            close_calls += 1;
        }
    }
    assert!(worst < 1e-7, "worst relative Ω error {worst:e}");
    // The record must actually pass near a branch point for this to test the tracking.
    assert!(close_calls > 0, "the record never came near another branch");
}

/// 3-2-2-2 over the same kind of record: Ω from integration corrected by the products stays
/// within 5e-6 of the truth on exact data (the drift of the trapezoid alone is far larger,
/// checked too), and σ_L, Ω̇ are exact at every sample.
#[test]
fn three_two_tracks_a_record() {
    let layout = three_two_two_two(0.1).unwrap();
    let profile = simgen::MotionProfile::random_sines(5, 3, 15.0, 30.0, 2.0);
    let opts = simgen::MotionOptions {
        samples: 2500,
        dt: 0.002,
        initial_rate: Vec3::new(2.0, -1.0, 0.3),
        integrator: simgen::Integrator::Exact,
        ..simgen::MotionOptions::paper()
    };
    let rec = simgen::generate_motion(&profile, &opts).unwrap();
    let data = simgen::sensor_outputs(&layout, &rec.motion, simgen::SensorNoise::None, 0);
    let mut s = ThreeTwoSolver::new(&layout, &with_rate(opts.initial_rate)).unwrap();
    let (mut worst, mut worst_lin): (f64, f64) = (0.0, 0.0);
    let mut plain = opts.initial_rate;
    let mut plain_worst: f64 = 0.0;
    let mut prev: Option<Vec3> = None;
    for ((t, m), y) in rec.t.iter().zip(&rec.motion).zip(&data) {
        let est = s.step(*t, y).unwrap();
        let scale = 1.0 + m.ang_rate.norm();
        worst = worst.max((est.motion.ang_rate - m.ang_rate).norm() / scale);
        worst_lin =
            worst_lin.max((est.motion.ang_accel - m.ang_accel).norm() / (1.0 + m.ang_accel.norm()));
        if let Some(a) = prev {
            plain += (a + est.motion.ang_accel) * (opts.dt / 2.0);
        }
        prev = Some(est.motion.ang_accel);
        plain_worst = plain_worst.max((plain - m.ang_rate).norm() / scale);
    }
    assert!(worst_lin < 1e-11, "Ω̇ error {worst_lin:e}");
    // Measured: 2.1e-6 corrected against 6.1e-5 for the integral alone; the worst samples are
    // where a component crosses zero and the products lose one direction.
    assert!(worst < 5e-6, "worst relative Ω error {worst:e}");
    assert!(
        plain_worst > 10.0 * worst,
        "integration alone {plain_worst:e} is not worse than corrected {worst:e}"
    );
}

/// Without an initial rate the 3-2-2-2 starts from the products' closed form (largest
/// component positive) and, with the truth so signed, follows it.
#[test]
fn three_two_first_sample_rule() {
    let layout = three_two_two_two(0.1).unwrap();
    let w = Vec3::new(-0.7, 3.0, -1.2);
    let m = Motion::new(Vec3::zeros(), Vec3::new(0.1, 0.2, 0.3), w);
    let mut s = ThreeTwoSolver::new(&layout, &Options::default()).unwrap();
    let est = s.step(0.0, &layout.outputs(&m)).unwrap();
    assert!(
        (est.motion.ang_rate - w).norm() < 1e-9,
        "{:?}",
        est.motion.ang_rate
    );
}

/// Eq. 25–26: the ballistometer's reduced quadratics are of the circulant family, with the
/// eigenvalues of eq. 26; the 3-2-2-2's have zero diagonal; the variant has rank 6 and neither.
/// Tolerance 1e-12 relative to the largest entry: one SVD of a 9×9 matrix of entries ≤ 0.3.
#[test]
fn eigen_structure() {
    for (rb, ab) in [(0.1, 0.03), (0.25, 0.2), (0.05, 0.15)] {
        let a = reduced_quadratics(&ballistometer(rb, ab).unwrap()).unwrap();
        assert_eq!(a.len(), 3);
        for m in &a {
            let ((pa, pb, pc), dev) = circulant_fit(m);
            assert!(dev <= 1e-12 * m.amax(), "not circulant: {m} (dev {dev:e})");
            let mut eig: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
            let mut want = circulant_eigenvalues(pa, pb, pc).to_vec();
            eig.sort_by(f64::total_cmp);
            want.sort_by(f64::total_cmp);
            for (e, w) in eig.iter().zip(&want) {
                assert!((e - w).abs() <= 1e-12 * m.amax());
            }
            // μ₁ = 2(a+b+c) belongs to n.
            let n = normal();
            assert!((m * n - n * (2.0 * (pa + pb + pc))).norm() <= 1e-12 * m.amax());
        }
    }
    for arm in [0.05, 0.1, 0.4] {
        let a = reduced_quadratics(&three_two_two_two(arm).unwrap()).unwrap();
        assert_eq!(a.len(), 3);
        for m in &a {
            let diag = m.diagonal().amax();
            assert!(diag <= 1e-12 * m.amax(), "diagonal {diag:e} in {m}");
        }
    }
    let a = reduced_quadratics(&three_two_two_two_variant(0.1, 0.03).unwrap()).unwrap();
    assert_eq!(a.len(), 3, "the variant has rank 6");
    let circulant = a.iter().all(|m| circulant_fit(m).1 <= 1e-9 * m.amax());
    let zero_diag = a.iter().all(|m| m.diagonal().amax() <= 1e-9 * m.amax());
    assert!(!circulant && !zero_diag);
}

#[test]
fn refuses_other_layouts() {
    let opts = Options::default();
    let not_this = |r: Option<Result<Box<dyn Solver>, ReconError>>| {
        matches!(r, Some(Err(ReconError::NotThisArrangement { .. })))
    };
    let random = simgen::random_layout(9, 0.3, 3);
    assert!(not_this(build_solver("ballistometer", &random, &opts)));
    assert!(not_this(build_solver("3-2-2-2", &random, &opts)));
    let tt = three_two_two_two(0.1).unwrap();
    let ball = ballistometer(0.1, 0.03).unwrap();
    assert!(not_this(build_solver("ballistometer", &tt, &opts)));
    assert!(not_this(build_solver("3-2-2-2", &ball, &opts)));
    assert!(build_solver("auto", &ball, &opts).is_none());
    // Mounting errors of 1e-4 (far above the 1e-6 tolerance) are refused, 1e-9 accepted.
    for (err, accepted) in [(1e-4, false), (1e-9, true)] {
        let me = simgen::MountErrors {
            position: err * 0.1,
            angle: err,
            ..Default::default()
        };
        let b = simgen::perturb_layout(&ball, &me, 1);
        let t = simgen::perturb_layout(&tt, &me, 1);
        assert_eq!(
            build_solver("ballistometer", &b, &opts).unwrap().is_ok(),
            accepted
        );
        assert_eq!(
            build_solver("3-2-2-2", &t, &opts).unwrap().is_ok(),
            accepted
        );
    }
    // Eight sensors.
    let eight = Layout::new(ball.sensors()[..8].to_vec()).unwrap();
    assert!(not_this(build_solver("ballistometer", &eight, &opts)));
    // The arrangements at dimensions where H = [s c] is singular or ill-conditioned in
    // floating point are refused by the general solvers' rule, as the general solvers refuse
    // them: a ballistometer of 1e-300 m had panicked, a 3-2-2-2 of arm 1e-300 m had given
    // Ω̇ of 1e299 rad/s². The dimensions the presets are used at are served.
    let refused = |r: Option<Result<Box<dyn Solver>, ReconError>>| {
        matches!(
            r,
            Some(Err(
                ReconError::RankDeficient { .. } | ReconError::IllConditioned { .. }
            ))
        )
    };
    for (rb, ab) in [(1e-300, 3e-301), (1e200, 3e199), (1e9, 3e8)] {
        let b = ballistometer(rb, ab).unwrap();
        assert!(
            refused(build_solver("ballistometer", &b, &opts)),
            "{rb} {ab}"
        );
    }
    for arm in [1e-300, 1e-12, 1e9, 1e200] {
        let t = three_two_two_two(arm).unwrap();
        assert!(refused(build_solver("3-2-2-2", &t, &opts)), "{arm}");
    }
    for (rb, ab, arm) in [(0.01, 0.003, 0.005), (1.0, 0.3, 2.0)] {
        let b = ballistometer(rb, ab).unwrap();
        assert!(build_solver("ballistometer", &b, &opts).unwrap().is_ok());
        let t = three_two_two_two(arm).unwrap();
        assert!(build_solver("3-2-2-2", &t, &opts).unwrap().is_ok());
    }
}

#[test]
fn bad_samples_and_options() {
    let layout = ballistometer(0.1, 0.03).unwrap();
    let mut s = build_solver("ballistometer", &layout, &Options::default())
        .unwrap()
        .unwrap();
    assert!(matches!(
        s.step(0.0, &[0.0; 8]),
        Err(ReconError::WrongLength {
            expected: 9,
            got: 8
        })
    ));
    let mut y = [0.1; 9];
    y[3] = f64::NAN;
    assert!(matches!(s.step(0.0, &y), Err(ReconError::NonFinite { .. })));
    // The time check lives in the driver, once for every solver.
    let mut d = recon::Driver::new(recon::PerSample::new(s), 9);
    let mut out = Vec::new();
    d.push(1.0, &[0.1; 9], &mut out).unwrap();
    assert!(matches!(
        d.push(1.0, &[0.1; 9], &mut out),
        Err(ReconError::TimeNotIncreasing { .. })
    ));
    let bad = Options::new().with_noise(vec![0.1; 3]);
    assert!(matches!(
        build_solver("3-2-2-2", &three_two_two_two(0.1).unwrap(), &bad),
        Some(Err(ReconError::BadOption { .. }))
    ));
    assert!(ballistometer(0.1, 0.0).is_err());
    assert!(ballistometer(0.1, 0.1).is_err());
    assert!(ballistometer(f64::NAN, 0.1).is_err());
    assert!(three_two_two_two(0.0).is_err());
}

/// A mis-mounted 3-2-2-2 (1 mm, 1°) reconstructed with its nominal geometry makes the data
/// inconsistent with every Ω. The general solver's answer is then wrong by the size of the
/// motion, but it must stay bounded: a polished "branch" that ran far along a flat valley of the
/// residual (it reached 4.5e7 rad/s before the tracker's re-acquisition was guarded) is not a
/// plausible continuation of the tracked rate.
#[test]
fn auto_on_a_mismounted_layout_stays_bounded() {
    use simgen::{Integrator, MotionOptions, MotionProfile, MountErrors, SensorNoise};
    let nominal = three_two_two_two(0.1).unwrap();
    let errors = MountErrors {
        position: 1e-3,
        angle: 1f64.to_radians(),
        ..MountErrors::default()
    };
    // Seeds whose draws used to run away: at the first sample (no candidate near the initial
    // rate, all of them far along the forms' common null directions, the coordinate axes) and
    // mid-record (a gated candidate 20× the motion's size).
    for seed in [1u64, 1001, 5001, 8001, 9001] {
        let truth = simgen::perturb_layout(&nominal, &errors, seed);
        let profile = MotionProfile::random_sines(seed ^ 0x7E57, 3, 15.0, 30.0, 2.0);
        let opts = MotionOptions {
            samples: 2000,
            dt: 0.002,
            initial_rate: Vec3::new(1.0, -2.0, 0.5),
            integrator: Integrator::Exact,
            seed,
            ..MotionOptions::paper()
        };
        let rec = simgen::generate_motion(&profile, &opts).unwrap();
        let data = simgen::sensor_outputs(&truth, &rec.motion, SensorNoise::None, seed + 1);
        let mut s = recon::build_solver("auto", &nominal, &with_rate(opts.initial_rate)).unwrap();
        let peak = rec
            .motion
            .iter()
            .map(|m| m.ang_rate.norm())
            .fold(0.0, f64::max);
        for ((t, m), y) in rec.t.iter().zip(&rec.motion).zip(&data) {
            let e = s.step(*t, y).unwrap();
            assert!(e.motion.is_finite());
            // Bounded by a few times the motion's own size (the N = 9 sign ambiguity alone can
            // double it), never by orders of magnitude.
            assert!(
                (e.motion.ang_rate - m.ang_rate).norm() <= 10.0 * (peak + 1.0),
                "seed {seed}, t = {t}: {} vs {}",
                e.motion.ang_rate,
                m.ang_rate
            );
        }
    }
}
