//! The solvers on long noise-free records: `auto` exact at every sample on random layouts,
//! tracking through `Ω = 0`, finite output of `vreeburg`, and bad input.

use kinematics::{Motion, Vec3};
use proptest::prelude::*;
use recon::{Options, ReconError, SOLVER_NAMES, Solver, build_solver};

use crate::common::{is_exact, rel_errors, run, smooth_record, with_copies};

const SIZES: [usize; 6] = [9, 10, 11, 12, 16, 24];

fn assert_auto_exact(n: usize, layout_seed: u64, motion_seed: u64, dt: f64, samples: usize) {
    let layout = simgen::random_layout(n, 0.3, layout_seed);
    let rec = smooth_record(motion_seed, samples, dt, 10.0);
    for (i, (r, (_, m))) in run("auto", &layout, &rec).iter().zip(&rec).enumerate() {
        let e = r
            .as_ref()
            .unwrap_or_else(|e| panic!("N={n} sample {i}: {e}"));
        assert!(
            is_exact(&e.motion, m),
            "N={n} layout {layout_seed} motion {motion_seed} sample {i}: errors {:?}",
            rel_errors(&e.motion, m)
        );
    }
}

/// Every size, one layout and record each, 1200 samples at dt = 1.5 ms.
#[test]
fn auto_is_exact_at_every_sample_for_every_size() {
    for (k, n) in SIZES.into_iter().enumerate() {
        assert_auto_exact(n, 300 + k as u64, 40 + k as u64, 1.5e-3, 1200);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(8))]

    /// Random sizes, layouts, records and steps: still exact at every one of 1000 samples.
    #[test]
    fn auto_is_exact_on_random_records(
        k in 0usize..6,
        layout_seed in 0u64..1_000_000,
        motion_seed in 0u64..1_000_000,
        dt in 1e-3f64..2e-3,
    ) {
        assert_auto_exact(SIZES[k], layout_seed, motion_seed, dt, 1000);
    }
}

/// A rate that passes exactly through zero (constant Ω̇): the ± branches merge there and the
/// tracker must carry its prediction through and come out on the true side.
#[test]
fn tracks_through_zero_rate() {
    let w0 = Vec3::new(2.0, -1.0, 0.5);
    let alpha = -w0 / 0.5;
    let rec: Vec<(f64, Motion)> = (0..1000)
        .map(|i| {
            let t = i as f64 * 1e-3;
            (
                t,
                Motion::new(Vec3::new(0.0, 0.0, 9.81), alpha, w0 + alpha * t),
            )
        })
        .collect();
    for n in [9, 12] {
        let layout = simgen::random_layout(n, 0.3, 77);
        for (i, (r, (_, m))) in run("auto", &layout, &rec).iter().zip(&rec).enumerate() {
            let e = r.as_ref().unwrap();
            // Near Ω = 0 a rounding error δP moves Ω by √(δP/‖A‖) ≈ 1e-8 rad/s, so the error
            // is judged against max(|Ω|, 1 rad/s) as everywhere else.
            assert!(
                is_exact(&e.motion, m),
                "N={n} sample {i}: {:?}",
                rel_errors(&e.motion, m)
            );
        }
    }
}

#[test]
fn vreeburg_never_returns_non_finite_values() {
    let layout = simgen::random_layout(9, 0.3, 100);
    let rec = smooth_record(0, 400, 2e-3, 10.0);
    let out = run("vreeburg", &layout, &rec);
    assert!(out.iter().any(|r| r.is_ok()));
    for r in out.into_iter().flatten() {
        assert!(r.motion.is_finite());
    }
}

#[test]
fn bad_input_is_an_error() {
    let layout = simgen::random_layout(9, 0.3, 1);
    let m = Motion::new(Vec3::x(), Vec3::y(), Vec3::new(1.0, 2.0, 3.0));
    let y = layout.outputs(&m);
    for name in ["auto", "pencil", "vreeburg"] {
        let mut s = build_solver(name, &layout, &Options::default()).unwrap();
        assert_eq!(s.name(), name);
        assert!(matches!(
            s.step(0.0, &y[..8]),
            Err(ReconError::WrongLength { .. })
        ));
        let mut nan = y.clone();
        nan[0] = f64::NAN;
        assert!(matches!(
            s.step(0.0, &nan),
            Err(ReconError::NonFinite { .. })
        ));
        // The time check lives in the driver, once for every solver.
        let mut d = recon::Driver::new(recon::PerSample::new(s), layout.len());
        let mut out = Vec::new();
        d.push(1.0, &y, &mut out).unwrap();
        assert!(matches!(
            d.push(1.0, &y, &mut out),
            Err(ReconError::TimeNotIncreasing { .. })
        ));
        assert_eq!(out.len(), 1);
    }
    let e = build_solver("nope", &layout, &Options::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("auto, pencil, vreeburg"), "{e}");
    let small = simgen::random_layout(8, 0.3, 1);
    for name in ["auto", "pencil", "vreeburg"] {
        assert!(matches!(
            build_solver(name, &small, &Options::default()),
            Err(ReconError::TooFewSensors {
                need: 9,
                have: 8,
                ..
            })
        ));
    }
    let bad = Options::new().with_noise(vec![0.1; 3]);
    assert!(matches!(
        build_solver("auto", &layout, &bad),
        Err(ReconError::BadOption { .. })
    ));
    assert_eq!(SOLVER_NAMES[0], "auto");
}

/// Without an initial rate the first sample takes the branch of smallest |Ω| with its largest
/// component positive; from the second sample on the dynamics fix the sign.
#[test]
fn first_sample_rule_without_initial_rate() {
    let layout = simgen::random_layout(12, 0.3, 8);
    let m = Motion::new(Vec3::x(), Vec3::y(), Vec3::new(-1.0, 2.0, -3.0));
    let mut s: Box<dyn Solver> = build_solver("auto", &layout, &Options::default()).unwrap();
    let e = s.step(0.0, &layout.outputs(&m)).unwrap();
    assert!(
        (e.motion.ang_rate + m.ang_rate).norm() < 1e-9,
        "{}",
        e.motion.ang_rate
    );
    assert_eq!(e.branches, 2);
    assert!((e.separation - 2.0 * m.ang_rate.norm()).abs() < 1e-9);

    let rec = smooth_record(3, 300, 1e-3, 8.0);
    let rec: Vec<_> = rec.into_iter().skip(100).collect();
    for n in [9, 12] {
        let layout = simgen::random_layout(n, 0.3, 21);
        let mut s = build_solver("auto", &layout, &Options::default()).unwrap();
        for (i, (t, m)) in rec.iter().enumerate() {
            let e = s.step(*t, &layout.outputs(m)).unwrap();
            if i >= 1 {
                assert!(
                    is_exact(&e.motion, m),
                    "N={n} sample {i}: {:?}",
                    rel_errors(&e.motion, m)
                );
            }
        }
    }
}

/// `|det[A_i ω, A_j ω, A_k ω]|` normalised by the three lengths: the conditioning of eq. 16
/// (all three equations, `k` = the third) or, with `A_k ω` replaced by `ω`, of the system that
/// eq. 22 solves for one pair at a given `|Ω|` (two quadrics and the unit sphere).
fn normalised_det(a: &Vec3, b: &Vec3, c: &Vec3) -> f64 {
    a.cross(b).dot(c).abs() / (a.norm() * b.norm() * c.norm())
}

/// Issue 12, item 7: why `vreeburg` stops on the paper's own motion. Not the step (the same
/// happens at 1 s, 10 ms and 1 ms) and not eq. 16: the paper's reduction. For a given `|Ω|`
/// each pair of equations is solved with the unit sphere (eq. 22); that system has the
/// Jacobian `[A_i ω, A_j ω, ω]`, singular on a cone of directions fixed by the layout, where
/// the two roots of the pair's scalar equation for `u₂·ω` merge and `u₂·ω(Ω)` has a turning
/// point. The paper's continuation ("if one starts from a given initial condition Ω₀, all
/// signs can be initialized correctly") assumes the only such events are zero discriminants of
/// eq. 21; this is another one, and eq. 16 itself is well conditioned there. The paper's motion
/// (three Ω̇ sines at 0.05 Hz started together) keeps Ω in a nearly fixed direction; on this
/// layout that direction crosses a pair's cone at 0.56 s, the iteration on |Ω| stops there, and
/// with no known Ω to restart from, the method rarely recovers, while `auto` on the same data
/// is exact throughout.
#[test]
fn vreeburg_stops_where_a_pair_system_is_singular_on_the_papers_motion() {
    let layout = simgen::random_layout(9, 0.3, 2);
    let opts = simgen::MotionOptions {
        samples: 160,
        dt: 0.01,
        initial_rate: Vec3::new(0.0, 0.3, -0.2),
        ..simgen::MotionOptions::paper()
    };
    let rec = simgen::generate_motion(&simgen::MotionProfile::paper(), &opts).unwrap();
    let record: Vec<(f64, Motion)> = rec.t.iter().copied().zip(rec.motion).collect();
    let ok = |r: &Result<recon::Estimate, ReconError>, m: &Motion| {
        r.as_ref().is_ok_and(|e| is_exact(&e.motion, m))
    };
    // The data are fine: the pencil's solver is exact on every sample.
    let auto = run("auto", &layout, &record);
    assert!(auto.iter().zip(&record).all(|(r, (_, m))| ok(r, m)));

    let out = run("vreeburg", &layout, &record);
    let first = out
        .iter()
        .zip(&record)
        .position(|(r, (_, m))| !ok(r, m))
        .expect("vreeburg fails on this record");
    assert!(
        first > 10,
        "exact from the start for a while: first failure at {first}"
    );
    // From there on it is rarely exact again (measured: 10 of the 104 samples after it).
    let recovered = out[first..]
        .iter()
        .zip(&record[first..])
        .filter(|(r, (_, m))| ok(r, m))
        .count();
    let after = record.len() - first;
    assert!(
        2 * recovered < after,
        "{recovered} of {after} exact after {first}"
    );

    let elim = recon::Elimination::new(&layout).unwrap();
    let a = elim.a();
    let conds = |w: &Vec3| {
        let d = w.normalize();
        let g: Vec<Vec3> = a.iter().map(|m| m * d).collect();
        let pairs = [(0, 1), (1, 2), (0, 2)].map(|(i, j)| normalised_det(&g[i], &g[j], &d));
        (pairs, normalised_det(&g[0], &g[1], &g[2]))
    };
    let (at, full) = conds(&record[first].1.ang_rate);
    let worst = at.iter().copied().fold(f64::INFINITY, f64::min);
    // Margins of an order of magnitude: measured 1.3e-3 for the pair, 0.30 for eq. 16 (whose
    // values on random directions lie in [0, 1]).
    assert!(
        worst < 1e-2,
        "a pair system is singular at the failure: {at:?}"
    );
    assert!(full > 0.1, "eq. 16 is well conditioned there: {full}");
    // The pair's determinant changes sign across the failure: Ω crosses the cone. Signed
    // version of the same determinant for the pair that is singular.
    let k = at.iter().position(|&c| c == worst).unwrap();
    let (i, j) = [(0, 1), (1, 2), (0, 2)][k];
    let signed = |w: &Vec3| {
        let d = w.normalize();
        (a[i] * d).cross(&(a[j] * d)).dot(&d)
    };
    let before = signed(&record[first - 3].1.ang_rate);
    let after = signed(&record[first + 3].1.ang_rate);
    assert!(before * after < 0.0, "{before} {after}");
    // Before the failure no pair system was nearly singular.
    for (_, m) in &record[..first - 3] {
        let (p, _) = conds(&m.ang_rate);
        assert!(p.iter().all(|&c| c > 1e-2), "{p:?}");
    }
}

/// A layout whose positions reach the largest doubles: its matrices' products overflow, and
/// the classification says so by the position, not by an anonymous matrix entry.
#[test]
fn classifying_a_layout_at_the_largest_doubles_names_the_position() {
    let dirs = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let sensors = (0..9)
        .map(|j| {
            let mut r = Vec3::new(j as f64, (j * j % 5) as f64, (j % 3) as f64);
            r[j % 3] = if j % 2 == 0 { 1e308 } else { -1e308 };
            let d = Vec3::from(dirs[j]);
            kinematics::Sensor::new(format!("s{j}"), r, d).unwrap()
        })
        .collect();
    let layout = kinematics::Layout::new(sensors).unwrap();
    let e = recon::class::classify(&layout).unwrap_err().to_string();
    assert!(e.contains("position coordinate of 1e308 m"), "{e}");
    assert!(e.contains("is not finite"), "{e}");
}

/// A sensor listed twice (same position and direction, a second name) repeats an equation: the
/// class is that of the independent sensors, the rank of `[H G]`, not of the rows. Random
/// layouts of 9 and 12 sensors (generic: rank `min(N, 12)`) with one or three of their sensors
/// repeated, and a sensor that is a combination of two others (outputs add: the same position,
/// the direction the sum of theirs).
#[test]
fn a_repeated_sensor_adds_no_equation_to_the_class() {
    for seed in 1..=6 {
        let nine = simgen::random_layout(9, 0.3, seed);
        let c = recon::class::classify(&nine).unwrap();
        assert_eq!((c.system.rank, c.resolves_rate), (9, true));
        assert!(
            c.sentence.starts_with("N = 9: three quadratics"),
            "{}",
            c.sentence
        );

        let c = recon::class::classify(&with_copies(&nine, &[4])).unwrap();
        assert_eq!((c.sensors, c.system.rank, c.resolves_rate), (10, 9, true));
        assert!(
            c.sentence.starts_with("N = 10, of which 9 independent")
                && c.sentence.contains("'copy0' repeats 'a5'")
                && c.sentence.contains("three quadratics"),
            "{}",
            c.sentence
        );

        // Eight sensors and a copy: one sample no longer determines Ω.
        let eight = simgen::random_layout(8, 0.3, seed);
        let c = recon::class::classify(&with_copies(&eight, &[0])).unwrap();
        assert_eq!((c.sensors, c.system.rank, c.resolves_rate), (9, 8, false));
        assert!(c.sentence.contains("fewer equations"), "{}", c.sentence);

        // Twelve with three copies: still the linear solver's full rank, which no layout
        // exceeds (twelve unknowns), so the class is that of N = 15, the copies named; a
        // generic sixteen are N = 16, not "of which 12 independent".
        let sixteen = recon::class::classify(&simgen::random_layout(16, 0.3, seed)).unwrap();
        assert!(
            sixteen.sentence.starts_with("N = 16: Ω unique"),
            "{}",
            sixteen.sentence
        );
        let twelve = simgen::random_layout(12, 0.3, seed);
        let c = recon::class::classify(&with_copies(&twelve, &[0, 5, 11])).unwrap();
        assert_eq!((c.system.rank, c.linear_note), (12, ""));
        assert!(
            c.sentence.starts_with("N = 15 ('copy0'")
                && c.sentence.contains("noise averaged, no equation added")
                && c.sentence
                    .contains("'copy0' repeats 'a1', 'copy1' repeats 'a6', 'copy2' repeats 'a12'"),
            "{}",
            c.sentence
        );
        // A sensor turned round at another's place reads the negative of its output.
        let mut sensors = nine.sensors().to_vec();
        let s3 = &nine.sensors()[3];
        sensors.push(kinematics::Sensor::new("back", s3.position(), -s3.direction()).unwrap());
        let layout = kinematics::Layout::new(sensors).unwrap();
        assert_eq!(recon::class::repeats(&layout), vec![(9, 3)]);
        let c = recon::class::classify(&layout).unwrap();
        assert!(c.sentence.contains("'back' repeats 'a4'"), "{}", c.sentence);

        // Two sensors at sensor 0's position, one along a unit vector e and one along the sum
        // of e and sensor 0's direction: the latter's output is a combination of the outputs
        // of sensor 0 and of the one along e.
        let base = simgen::random_layout(10, 0.3, seed);
        let s0 = &base.sensors()[0];
        let e = Vec3::new(0.3, -0.5, 0.8).normalize();
        let mut sensors = base.sensors()[..9].to_vec();
        sensors.push(kinematics::Sensor::new("along_e", s0.position(), e).unwrap());
        let sum = s0.direction() + e;
        sensors.push(kinematics::Sensor::new("sum", s0.position(), sum).unwrap());
        let c = recon::class::classify(&kinematics::Layout::new(sensors).unwrap()).unwrap();
        assert_eq!((c.sensors, c.system.rank), (11, 10), "{}", c.sentence);
        assert!(
            c.sentence.starts_with("N = 11, of which 10 independent")
                && c.sentence.contains("combinations of theirs"),
            "{}",
            c.sentence
        );
    }
}

/// Eight sensors and a copy of one: rank `[H G]` = 8, so one sample's equations leave a curve
/// of `Ω` that fit them exactly. Every per-sample solver refuses the layout by that rank (before,
/// `ml` given the initial rate ran on it and drifted along the curve: 6.6 % of `max |Ω|` off on
/// exact data), whatever the rows count; nine sensors and a copy (rank 9) they serve as they
/// serve the nine.
#[test]
fn per_sample_solvers_refuse_fewer_than_nine_independent_sensors() {
    for seed in 1..=4 {
        let eight = simgen::random_layout(8, 0.3, seed);
        let layout = with_copies(&eight, &[0]);
        let opts = Options::new().with_initial_rate(Vec3::new(1.0, -2.0, 0.5));
        for name in ["ml", "auto", "vreeburg"] {
            let e = build_solver(name, &layout, &opts)
                .err()
                .map(|e| e.to_string());
            let e = e.unwrap_or_else(|| panic!("{name} served 8 independent sensors"));
            assert!(
                e.contains("[H G] has rank 8 < 9")
                    && e.contains("9 sensors, of which 8 independent")
                    && e.contains(&format!("the {name} solver cannot serve")),
                "{name}: {e}"
            );
        }
        // Eleven and a copy: twelve rows, but the linear start needs twelve independent.
        let twelve = with_copies(&simgen::random_layout(11, 0.3, seed), &[4]);
        let e = build_solver("ml", &twelve, &Options::new())
            .err()
            .map(|e| e.to_string());
        let e = e.expect("ml without an initial rate on 11 independent sensors");
        assert!(
            e.contains("needs an initial rate for a layout of 12 sensors, of which 11 independent"),
            "{e}"
        );
        let nine = simgen::random_layout(9, 0.3, seed);
        let rec = smooth_record(seed, 200, 0.002, 3.0);
        let layout = with_copies(&nine, &[2]);
        for name in ["ml", "auto"] {
            let alone = run(name, &nine, &rec);
            for ((r, a), (t, m)) in run(name, &layout, &rec).iter().zip(&alone).zip(&rec) {
                let e = r.as_ref().unwrap_or_else(|e| panic!("{name} t={t}: {e}"));
                let (ec, ea) = (
                    rel_errors(&e.motion, m),
                    rel_errors(&a.as_ref().unwrap().motion, m),
                );
                // Exact but where the nine alone are not either: `ml` at N = 9 stops short of a
                // few near-singular samples (the cone of singular directions; 3e-4 on seed 1
                // at t = 0.342 both ways), and the copy changes that by rounding only.
                assert!(
                    is_exact(&e.motion, m) || (0..3).all(|k| ec[k] <= 1.01 * ea[k] + 1e-9),
                    "{name} seed {seed} t={t}: {ec:?} with the copy, {ea:?} without"
                );
            }
        }
    }
}

/// A layout of more sensors than the solvers take is refused at once with the reason, by every
/// one of them and by the Cramér–Rao bound (a 20 000-sensor layout had held 6 GB for minutes);
/// its class is computed from singular values alone and stays cheap.
#[test]
fn too_many_sensors_are_refused_at_once() {
    let n = recon::linalg::MAX_SENSORS + 1;
    let layout = simgen::random_layout(n, 0.3, 4);
    let opts = Options::new().with_initial_rate(Vec3::new(1.0, -2.0, 0.5));
    for name in ["ml", "auto", "pencil", "vreeburg", "linear"] {
        let e = build_solver(name, &layout, &opts)
            .err()
            .map(|e| e.to_string());
        let e = e.unwrap_or_else(|| panic!("{name} served {n} sensors"));
        assert!(
            e.contains(&format!("the layout has {n} sensors, more than the 1024")),
            "{name}: {e}"
        );
    }
    let kalman = recon::kalman::Smoother::new(&layout, &recon::kalman::KalmanOptions::default());
    assert!(matches!(kalman.err(), Some(ReconError::TooManySensors { have, .. }) if have == n));
    let crb = recon::crb::CrbModel::new(&layout, &vec![0.01; n]);
    assert!(matches!(crb.err(), Some(ReconError::TooManySensors { .. })));
    let c = recon::class::classify(&layout).unwrap();
    assert_eq!(c.system.rank, 12);
    // One sensor fewer is served.
    let fewer = simgen::random_layout(n - 1, 0.3, 4);
    assert!(build_solver("ml", &fewer, &opts).is_ok());
}
