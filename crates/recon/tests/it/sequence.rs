//! The driver's rules: time checks, the gap rule (dropouts and time-stamp jumps re-acquired,
//! never integrated across; refused for a solver that cannot re-acquire), no non-finite output,
//! and extreme but finite inputs giving values or errors, never a panic.

use kinematics::{Motion, Vec3};
use proptest::prelude::*;
use recon::sequence::{GAP_FACTOR, GAP_WARMUP};
use recon::{
    Driver, Estimate, Options, Output, PerSample, ReconError, Solver, SolverKind, build_estimator,
};

use crate::common::smooth_record;

/// Drives `kind` over `record` (exact outputs of `layout`) and returns the outputs.
fn drive(
    kind: SolverKind,
    layout: &kinematics::Layout,
    record: &[(f64, Motion)],
) -> Result<(Vec<Output>, usize), ReconError> {
    let opts = Options::new().with_initial_rate(record[0].1.ang_rate);
    let mut d = Driver::new(build_estimator(kind, layout, &opts)?, layout.len());
    let mut out = Vec::new();
    for (t, m) in record {
        d.push(*t, &layout.outputs(m), &mut out)?;
    }
    d.finish(&mut out)?;
    Ok((out, d.gaps()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// A 1-s dropout (500 missing rows at 500 Hz) in a noise-free record: the tracked solvers
    /// detect the gap, re-acquire at the next sample from the branch nearest their last Ω
    /// (its sign may be wrong: Ω moved during the gap), and from the second sample after it,
    /// where the dynamics fix the sign, are exact again (issue 12: `auto` gave |Ω| ≈ 1e142
    /// across such a dropout). `ml`, which cannot re-acquire, is refused at the gap.
    #[test]
    fn dropouts_are_reacquired_and_exact(seed in 0u64..1000, cut in 50usize..300, kind in 0usize..2) {
        let kind = [SolverKind::Auto, SolverKind::Pencil][kind];
        let layout = simgen::random_layout(10, 0.3, seed);
        let full = smooth_record(seed, 1200, 2e-3, 5.0);
        let record: Vec<(f64, Motion)> = full[..cut].iter().chain(&full[cut + 500..]).copied().collect();
        let (out, gaps) = match drive(kind, &layout, &record) {
            Ok(r) => r,
            Err(ReconError::IllConditioned { .. }) => return Err(TestCaseError::reject("layout")),
            Err(e) => return Err(TestCaseError::fail(e.to_string())),
        };
        prop_assert_eq!(gaps, 1);
        prop_assert_eq!(out.len(), record.len());
        for (k, (o, (_, m))) in out.iter().zip(&record).enumerate() {
            prop_assert!(o.motion.is_finite());
            if k == cut {
                let d = (o.motion.ang_rate - m.ang_rate).norm().min((o.motion.ang_rate + m.ang_rate).norm());
                prop_assert!(d <= 1e-6 * m.ang_rate.norm().max(1.0));
                continue;
            }
            // Exact data: 1e-6 of max(|Ω|, 1 rad/s), the "exact" of the noise-free solvers.
            prop_assert!((o.motion.ang_rate - m.ang_rate).norm() <= 1e-6 * m.ang_rate.norm().max(1.0),
                "t = {}: {} vs {}", o.t, o.motion.ang_rate, m.ang_rate);
        }
    }
}

#[test]
fn ml_is_refused_at_a_gap() {
    let layout = simgen::random_layout(10, 0.3, 2);
    let full = smooth_record(2, 800, 2e-3, 5.0);
    let record: Vec<(f64, Motion)> = full[..100].iter().chain(&full[600..]).copied().collect();
    let e = drive(SolverKind::Ml, &layout, &record).unwrap_err();
    assert!(matches!(e, ReconError::TimeGap { .. }), "{e}");
}

/// Time-stamp jumps forward (1e6 s) are gaps too; steps within the factor are not.
#[test]
fn time_jumps_are_gaps_and_the_factor_is_respected() {
    let layout = simgen::random_layout(10, 0.3, 3);
    let rec = smooth_record(3, 200, 2e-3, 5.0);
    let mut jumped = rec.clone();
    for s in &mut jumped[100..] {
        s.0 += 1e6;
    }
    let (out, gaps) = drive(SolverKind::Auto, &layout, &jumped).unwrap();
    assert_eq!(gaps, 1);
    for (o, (_, m)) in out.iter().zip(&jumped) {
        assert!((o.motion.ang_accel - m.ang_accel).norm() <= 1e-6 * (1.0 + m.ang_accel.norm()));
    }
    // A step of 0.9 × the factor is not a gap.
    let mut slow = rec.clone();
    let extra = (0.9 * GAP_FACTOR - 1.0) * 2e-3;
    for s in &mut slow[100..] {
        s.0 += extra;
    }
    assert_eq!(drive(SolverKind::Ml, &layout, &slow).unwrap().1, 0);
    // Before the warm-up nothing is judged.
    let mut early = rec.clone();
    for s in &mut early[GAP_WARMUP..] {
        s.0 += 1.0;
    }
    assert_eq!(drive(SolverKind::Ml, &layout, &early).unwrap().1, 0);
}

/// A solver that cannot re-acquire (the default `gap`) makes the driver refuse at the gap,
/// naming the step and the median; a non-finite estimate is refused and not returned.
#[test]
fn refusals_of_the_driver() {
    struct Fixed(f64);
    impl Solver for Fixed {
        fn name(&self) -> &str {
            "fixed"
        }
        fn step(&mut self, t: f64, _y: &[f64]) -> Result<Estimate, ReconError> {
            let w = if t >= self.0 { f64::NAN } else { 1.0 };
            Ok(Estimate {
                motion: Motion::new(Vec3::zeros(), Vec3::zeros(), Vec3::new(w, 0.0, 0.0)),
                branches: 1,
                separation: f64::INFINITY,
            })
        }
    }
    let mut d = Driver::new(PerSample::new(Box::new(Fixed(f64::INFINITY))), 2);
    let mut out = Vec::new();
    for k in 0..10 {
        d.push(k as f64 * 0.01, &[0.0, 0.0], &mut out).unwrap();
    }
    let e = d.push(5.0, &[0.0, 0.0], &mut out).unwrap_err();
    assert!(
        matches!(e, ReconError::TimeGap { ratio, .. } if ratio > 400.0),
        "{e}"
    );
    assert!(e.to_string().contains("time gap"), "{e}");
    assert_eq!(out.len(), 10);
    let mut d = Driver::new(PerSample::new(Box::new(Fixed(0.05))), 2);
    let mut out = Vec::new();
    let mut failed = None;
    for k in 0..10 {
        if let Err(e) = d.push(k as f64 * 0.01, &[0.0, 0.0], &mut out) {
            failed = Some((k, e));
            break;
        }
    }
    let (k, e) = failed.expect("the NaN estimate is refused");
    assert_eq!(k, 5);
    assert!(matches!(e, ReconError::NonFiniteOutput { .. }), "{e}");
    assert!(!e.is_input_fault());
    assert_eq!(out.len(), 5, "no NaN row is returned");
    assert!(out.iter().all(|o| o.motion.is_finite()));
}

/// An estimator with one diagnostic column, named by the test, whose value is the sample's
/// first output: the driver must refuse a non-finite value unless the column may be infinite.
struct OneColumn(&'static [&'static str]);

impl recon::Estimator for OneColumn {
    fn name(&self) -> &str {
        "one-column"
    }
    fn columns(&self) -> &[&'static str] {
        self.0
    }
    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        let mut diag = [0.0; recon::sequence::MAX_DIAG];
        diag[0] = if y[0] > 0.0 { f64::INFINITY } else { 1.0 };
        out.push(Output {
            t,
            motion: Motion::new(Vec3::zeros(), Vec3::zeros(), Vec3::zeros()),
            diag,
        });
        Ok(())
    }
    fn finish(&mut self, _out: &mut Vec<Output>) -> Result<(), ReconError> {
        Ok(())
    }
}

/// Rules 3 and 4 of the driver: a step outside [MIN_STEP, MAX_STEP] and, with the layout's
/// instrument, an output beyond MAX_ACCELERATION are the input's fault and named; the bounds
/// themselves are accepted; a non-finite diagnostic value is refused except in the columns
/// that may be infinite.
#[test]
fn steps_readings_and_diagnostics_beyond_any_instruments_range_are_refused() {
    use recon::sequence::{MAX_ACCELERATION, MAX_STEP, MIN_STEP};
    let columns: &'static [&'static str] = &["nis"];
    for (dt, ok) in [
        (MIN_STEP, true),
        (MAX_STEP, true),
        (MIN_STEP * 0.5, false),
        (MAX_STEP * 2.0, false),
        (1e-303, false),
    ] {
        let mut d = Driver::new(OneColumn(columns), 1);
        let mut out = Vec::new();
        d.push(0.0, &[0.0], &mut out).unwrap();
        match d.push(dt, &[0.0], &mut out) {
            Ok(()) => assert!(ok, "step {dt} accepted"),
            Err(e) => {
                assert!(!ok, "step {dt} refused: {e}");
                assert!(
                    matches!(e, ReconError::ImplausibleStep { .. }) && e.is_input_fault(),
                    "{e}"
                );
                assert!(e.to_string().contains("are the times in seconds"), "{e}");
            }
        }
    }
    // Bias 0.5 and scale 2 on every sensor: |y − 0.5| ≤ 2e9 is the range.
    let base = simgen::random_layout(9, 0.3, 1);
    let layout = kinematics::Layout::new(
        base.sensors()
            .iter()
            .map(|s| s.with_instrument(0.5, 2.0).unwrap())
            .collect(),
    )
    .unwrap();
    let limit = 2.0 * MAX_ACCELERATION;
    for (value, ok) in [
        (0.5 + limit, true),
        (0.5 - limit, true),
        (0.5 + limit * (1.0 + 1e-9), false),
        (-1e308, false),
    ] {
        let mut d = Driver::for_layout(OneColumn(&[]), &layout);
        let mut y = vec![0.0; 9];
        y[4] = value;
        let r = d.push(0.0, &y, &mut Vec::new());
        match r {
            Ok(()) => assert!(ok, "output {value} accepted"),
            Err(e) => {
                assert!(!ok, "output {value} refused: {e}");
                assert!(
                    matches!(e, ReconError::ImplausibleReading { sensor: 5, .. })
                        && e.is_input_fault(),
                    "{e}"
                );
            }
        }
        // Without the layout only finiteness is checked.
        let mut d = Driver::new(OneColumn(&[]), 9);
        assert!(d.push(0.0, &y, &mut Vec::new()).is_ok());
    }
    // A non-finite diagnostic value: refused in 'nis', kept in 'separation'.
    let mut d = Driver::new(OneColumn(columns), 1);
    let mut out = Vec::new();
    d.push(0.0, &[0.0], &mut out).unwrap();
    let e = d.push(1.0, &[1.0], &mut out).unwrap_err();
    assert!(
        matches!(e, ReconError::NonFiniteOutput { ref what, .. } if what.contains("nis")),
        "{e}"
    );
    assert_eq!(out.len(), 1);
    let mut d = Driver::new(OneColumn(&["separation"]), 1);
    d.push(0.0, &[1.0], &mut out).unwrap();
    assert!(out[1].diag[0].is_infinite());
    // The same at the streaming end, where a smoother emits everything: the chunk with the
    // infinite 'nis' is not delivered.
    let mut d = Driver::new(Held(OneColumn(columns), Vec::new()), 1);
    d.push(0.0, &[0.0], &mut Vec::new()).unwrap();
    d.push(1.0, &[1.0], &mut Vec::new()).unwrap();
    let mut delivered = 0;
    let e = d
        .finish_into(&mut |chunk: &[Output]| {
            delivered += chunk.len();
            Ok(())
        })
        .unwrap_err();
    assert!(
        matches!(e, ReconError::NonFiniteOutput { ref what, .. } if what.contains("nis")),
        "{e}"
    );
    assert_eq!(delivered, 0);
}

/// [`OneColumn`] holding its estimates to the end, as a smoother does.
struct Held(OneColumn, Vec<Output>);

impl recon::Estimator for Held {
    fn name(&self) -> &str {
        "held"
    }
    fn columns(&self) -> &[&'static str] {
        self.0.columns()
    }
    fn push(&mut self, t: f64, y: &[f64], _out: &mut Vec<Output>) -> Result<(), ReconError> {
        self.0.push(t, y, &mut self.1)
    }
    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        out.append(&mut self.1);
        Ok(())
    }
}

/// Extreme but finite inputs (issue 12): noise levels near 1e-300, rates near 1e300,
/// coordinates near 1e300 give values or errors, never a panic, and never a non-finite output.
#[test]
fn extreme_inputs_are_values_or_errors() {
    let layout = simgen::random_layout(10, 0.3, 1);
    let model = recon::crb::CrbModel::uniform(&layout, 1e-300).unwrap();
    let b = model.at(&Vec3::new(1.0, 2.0, 3.0)).unwrap();
    let reference = recon::crb::CrbModel::uniform(&layout, 0.01)
        .unwrap()
        .at(&Vec3::new(1.0, 2.0, 3.0))
        .unwrap();
    // The bound is linear in σ: 1e-298 × the bound at σ = 0.01, to rounding.
    let r = b.ang_rate.x / reference.ang_rate.x;
    assert!((r / 1e-298 - 1.0).abs() < 1e-9, "{r}");
    let big = recon::crb::CrbModel::uniform(&layout, 0.01).unwrap();
    let at = big.at(&Vec3::new(1e300, 0.0, 0.0)).unwrap();
    assert!(at.ang_rate.iter().all(|v| v.is_finite() && *v > 0.0));
    assert!(big.rate_bound(&Vec3::new(1e300, 0.0, 0.0)).is_finite());
    for name in ["auto", "ml", "pencil", "vreeburg"] {
        let opts = Options::new()
            .with_initial_rate(Vec3::new(1e300, 0.0, 0.0))
            .with_noise(vec![1e-300; 10]);
        let Ok(est) = build_estimator(name.parse().unwrap(), &layout, &opts) else {
            continue;
        };
        let mut d = Driver::new(est, 10);
        let mut out = Vec::new();
        for k in 0..5 {
            let m = Motion::new(Vec3::zeros(), Vec3::zeros(), Vec3::new(1e150, 0.0, 0.0));
            if d.push(k as f64, &layout.outputs(&m), &mut out).is_err() {
                break;
            }
        }
        assert!(out.iter().all(|o| o.motion.is_finite()), "{name}");
    }
    let far = kinematics::Layout::new(
        layout
            .sensors()
            .iter()
            .map(|s| {
                kinematics::Sensor::new(s.name(), s.position() * 1e300, s.direction()).unwrap()
            })
            .collect(),
    );
    if let Ok(far) = far {
        for kind in SolverKind::ALL {
            let _ = build_estimator(kind, &far, &Options::new());
        }
        if let Ok(c) = recon::class::classify(&far) {
            assert!(c.h.condition > 1e100 || c.h.rank < 6);
        }
    }
}

/// An estimator that holds every sample back and emits them all at the end (`finish` only, so
/// `finish_into` is the trait's default), with `Ω_x = y[0]`.
struct HoldAll(Vec<Output>);

impl recon::Estimator for HoldAll {
    fn name(&self) -> &str {
        "hold-all"
    }
    fn columns(&self) -> &[&'static str] {
        &[]
    }
    fn push(&mut self, t: f64, y: &[f64], _out: &mut Vec<Output>) -> Result<(), ReconError> {
        let w = Vec3::new(if y[1] > 0.0 { f64::NAN } else { y[0] }, 0.0, 0.0);
        self.0.push(Output {
            t,
            motion: Motion::new(Vec3::zeros(), Vec3::zeros(), w),
            diag: [0.0; recon::sequence::MAX_DIAG],
        });
        Ok(())
    }
    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        out.append(&mut self.0);
        Ok(())
    }
}

/// [`HoldAll`] whose streaming end hands out pieces of two estimates, in time order.
struct HoldAllInPieces(HoldAll);

impl recon::Estimator for HoldAllInPieces {
    fn name(&self) -> &str {
        "hold-all-in-pieces"
    }
    fn columns(&self) -> &[&'static str] {
        &[]
    }
    fn push(&mut self, t: f64, y: &[f64], out: &mut Vec<Output>) -> Result<(), ReconError> {
        self.0.push(t, y, out)
    }
    fn finish(&mut self, out: &mut Vec<Output>) -> Result<(), ReconError> {
        self.0.finish(out)
    }
    fn finish_into(&mut self, sink: &mut recon::sequence::Sink<'_>) -> Result<(), ReconError> {
        let all = std::mem::take(&mut self.0.0);
        all.chunks(2).try_for_each(sink)
    }
}

/// The streaming end of a record in several chunks: the driver checks each before the sink
/// sees it, so the chunks before the first bad estimate are delivered, that chunk and every
/// one after it are not, and the error is that of the first bad estimate in time order (not
/// of a later one); without a bad estimate every chunk goes out, and a sink's error stops it.
#[test]
fn finish_into_in_pieces_stops_at_the_first_failure() {
    // NaN at samples 3 and 6 of 9: pieces [0, 2), [2, 4) (bad), [4, 6), [6, 8) (bad), [8, 9).
    let mut out = Vec::new();
    let mut d = Driver::new(HoldAllInPieces(HoldAll(Vec::new())), 2);
    for k in 0..9 {
        let bad = if k == 3 || k == 6 { 1.0 } else { 0.0 };
        d.push(k as f64, &[k as f64, bad], &mut out).unwrap();
    }
    let mut delivered = Vec::new();
    let e = d
        .finish_into(&mut |c| {
            delivered.extend(c.iter().map(|o| o.t));
            Ok(())
        })
        .unwrap_err();
    assert!(
        matches!(e, ReconError::NonFiniteOutput { t, .. } if t == 3.0),
        "{e}"
    );
    assert_eq!(delivered, [0.0, 1.0]);

    let mut d = Driver::new(HoldAllInPieces(HoldAll(Vec::new())), 2);
    for k in 0..5 {
        d.push(k as f64, &[k as f64, 0.0], &mut out).unwrap();
    }
    let stop = ReconError::bad_option("the sink", "full", "a test");
    let mut calls = Vec::new();
    let e = d
        .finish_into(&mut |c| {
            calls.push(c[0].t);
            if c[0].t == 2.0 {
                Err(stop.clone())
            } else {
                Ok(())
            }
        })
        .unwrap_err();
    assert_eq!((e, calls), (stop, vec![0.0, 2.0]));

    let mut d = Driver::new(HoldAllInPieces(HoldAll(Vec::new())), 2);
    for k in 0..5 {
        d.push(k as f64, &[k as f64, 0.0], &mut out).unwrap();
    }
    let mut got = Vec::new();
    d.finish_into(&mut |c| {
        got.push(c.iter().map(|o| o.motion.ang_rate.x).collect::<Vec<_>>());
        Ok(())
    })
    .unwrap();
    assert_eq!(got, [vec![0.0, 1.0], vec![2.0, 3.0], vec![4.0]]);
    assert!(out.is_empty());
}

/// The streaming end of a record: the default `finish_into` hands `finish`'s estimates to the
/// sink (one chunk), the driver checks them first (a non-finite estimate reaches no sink), and
/// an error of the sink is returned unchanged.
#[test]
fn finish_into_delivers_checks_and_stops() {
    let mut d = Driver::new(HoldAll(Vec::new()), 2);
    let mut out = Vec::new();
    for k in 0..5 {
        d.push(k as f64, &[k as f64, 0.0], &mut out).unwrap();
    }
    assert!(out.is_empty());
    let mut got = Vec::new();
    d.finish_into(&mut |c| {
        assert!(!c.is_empty());
        got.extend_from_slice(c);
        Ok(())
    })
    .unwrap();
    let rates: Vec<f64> = got.iter().map(|o| o.motion.ang_rate.x).collect();
    assert_eq!(rates, [0.0, 1.0, 2.0, 3.0, 4.0]);

    let mut d = Driver::new(HoldAll(Vec::new()), 2);
    for k in 0..5 {
        d.push(k as f64, &[0.0, if k == 3 { 1.0 } else { 0.0 }], &mut out)
            .unwrap();
    }
    let mut delivered = 0;
    let e = d
        .finish_into(&mut |c| {
            delivered += c.len();
            Ok(())
        })
        .unwrap_err();
    assert!(matches!(e, ReconError::NonFiniteOutput { .. }), "{e}");
    assert_eq!(delivered, 0, "the chunk holding NaN is not delivered");

    let mut d = Driver::new(HoldAll(Vec::new()), 2);
    d.push(0.0, &[0.0, 0.0], &mut out).unwrap();
    let stop = ReconError::bad_option("the sink", "full", "a test");
    let e = d.finish_into(&mut |_| Err(stop.clone())).unwrap_err();
    assert_eq!(e, stop);
}

/// The smoother's streaming end gives, bit for bit, the estimates of its collecting end, in
/// bounded chunks (a record of 40 000 samples: several of its internal chunks and of the
/// store's blocks of 2¹⁴ records, the last one partial), and stops at the sink's first error.
#[test]
fn smoother_streams_what_it_collects() {
    use recon::kalman::{KalmanOptions, Smoother};
    let layout = simgen::random_layout(12, 0.3, 21);
    let rec = smooth_record(21, 40_000, 1e-3, 5.0);
    let motions: Vec<Motion> = rec.iter().map(|r| r.1).collect();
    let ys = simgen::sensor_outputs(
        &layout,
        &motions,
        simgen::SensorNoise::Gaussian { sigma: 0.01 },
        5,
    );
    let opts = KalmanOptions {
        initial_rate: Some(rec[0].1.ang_rate),
        ..KalmanOptions::default()
    };
    let drive = || {
        let mut d = Driver::new(Smoother::new(&layout, &opts).unwrap(), layout.len());
        let mut early = Vec::new();
        for ((t, _), y) in rec.iter().zip(&ys) {
            d.push(*t, y, &mut early).unwrap();
        }
        (d, early)
    };
    let (mut d, mut collected) = drive();
    d.finish(&mut collected).unwrap();
    assert_eq!(collected.len(), rec.len());
    let (mut d, mut streamed) = drive();
    let mut chunks = Vec::new();
    d.finish_into(&mut |c| {
        chunks.push(c.len());
        streamed.extend_from_slice(c);
        Ok(())
    })
    .unwrap();
    assert!(
        chunks.len() > 1 && chunks.iter().all(|&n| n > 0 && n < rec.len()),
        "{chunks:?}"
    );
    assert_eq!(streamed, collected);

    let (mut d, _) = drive();
    let mut calls = 0;
    let stop = ReconError::bad_option("the sink", "full", "a test");
    let e = d
        .finish_into(&mut |_| {
            calls += 1;
            Err(stop.clone())
        })
        .unwrap_err();
    assert_eq!((e, calls), (stop, 1));
}
