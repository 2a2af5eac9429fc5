//! The `filter` and `smoother` estimators of `recon::kalman`: exactness on noise-free data,
//! agreement with `ml`, the sign decision, robustness, and the posterior bound.

use kinematics::{Layout, Motion, Vec3};
use recon::kalman::{Filter, KalmanOptions, Smoother};
use recon::{Estimator, Output};
use simgen::SensorNoise;

fn run(
    est: &mut dyn Estimator,
    layout: &Layout,
    rec: &[(f64, Motion)],
    noise: f64,
    seed: u64,
) -> Vec<Output> {
    let motions: Vec<Motion> = rec.iter().map(|r| r.1).collect();
    let ys = simgen::sensor_outputs(
        layout,
        &motions,
        if noise > 0.0 {
            SensorNoise::Gaussian { sigma: noise }
        } else {
            SensorNoise::None
        },
        seed,
    );
    let mut out = Vec::new();
    for ((t, _), y) in rec.iter().zip(&ys) {
        est.push(*t, y, &mut out).unwrap();
    }
    est.finish(&mut out).unwrap();
    assert_eq!(out.len(), rec.len());
    out
}

/// A smooth 500 Hz record: three sines per component up to 2 Hz, Ω̇ amplitude 10 rad/s²,
/// a random initial rate of 1–5 rad/s, exact integration.
fn smooth(seed: u64, samples: usize) -> Vec<(f64, Motion)> {
    use rand::{RngExt, SeedableRng};
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let dir = Vec3::new(
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
        r.random_range(-1.0..1.0),
    )
    .normalize();
    let opts = simgen::MotionOptions {
        samples,
        dt: 0.002,
        initial_rate: dir * r.random_range(1.0..5.0),
        integrator: simgen::Integrator::Exact,
        seed,
        ..simgen::MotionOptions::default()
    };
    let p = simgen::MotionProfile::random_sines(seed, 3, 2.0, 10.0, 2.0);
    let rec = simgen::generate_motion(&p, &opts).unwrap();
    rec.t.into_iter().zip(rec.motion).collect()
}

/// The paper's motion (`simgen::MotionProfile::paper`): `samples` at `dt` from `initial_rate`.
fn paper_record(samples: usize, dt: f64, initial_rate: Vec3) -> Vec<(f64, Motion)> {
    let opts = simgen::MotionOptions {
        samples,
        dt,
        initial_rate,
        ..simgen::MotionOptions::paper()
    };
    let r = simgen::generate_motion(&simgen::MotionProfile::paper(), &opts).unwrap();
    r.t.into_iter().zip(r.motion).collect()
}

/// The errors of an output's `Ω` and `Ω̇` relative to max(|value|, 1): the measure of "exact"
/// (1e-6 of it) on noise-free data.
fn relative_errors(o: &Output, m: &Motion) -> (f64, f64) {
    let ew = (o.motion.ang_rate - m.ang_rate).norm() / m.ang_rate.norm().max(1.0);
    let eb = (o.motion.ang_accel - m.ang_accel).norm() / m.ang_accel.norm().max(1.0);
    (ew, eb)
}

fn motions(rec: &[(f64, Motion)]) -> Vec<Motion> {
    rec.iter().map(|r| r.1).collect()
}

/// Noise-free data on random layouts N = 9…16 (no option given: the noise level, q and the
/// start are all chosen from the data): the smoother is exact to 1e-6 of max(|Ω|, 1 rad/s)
/// at every sample. On exact data the likelihood drives the jerk-to-noise ratio to the top of
/// its grid, where the prior's pull on each sample is below 1e-9 of the data's. (N = 7, 8 are
/// not exact on motions outside the process model: one sample does not determine the state,
/// so the finite q the likelihood picks leaves a model error; docs/filtering.md measures it.)
#[test]
fn smoother_is_exact_on_noise_free_data() {
    for (k, n) in [9usize, 10, 12, 16].into_iter().enumerate() {
        for seed in 0..2u64 {
            let layout = simgen::random_layout(n, 0.3, 300 + 10 * k as u64 + seed);
            let rec = smooth(40 + seed, 600);
            let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
            let out = run(&mut s, &layout, &rec, 0.0, seed);
            for (o, (_, m)) in out.iter().zip(&rec) {
                let e = (o.motion.ang_rate - m.ang_rate).norm() / m.ang_rate.norm().max(1.0);
                assert!(e < 1e-6, "N={n} seed={seed} t={} error {e:e}", o.t);
                assert!(o.diag.iter().all(|v| v.is_finite()));
            }
        }
    }
}

/// The paper's motion (steps of `Ω̇` between blocks and one-sample pulses of ±1 rad/s² on top
/// of the sines, `simgen::MotionProfile::paper`), noise-free, on random layouts N = 9…16 at
/// steps of 0.1, 0.01 and 0.001 s, from a random initial rate (or the paper's zero), nothing
/// given: both estimators exact to 1e-6 of max(|value|, 1) in `Ω` and `Ω̇` at every sample,
/// with the sign of the truth. Before the steps were followed (`Runner::jump`) the gate
/// rejected them and kept the prediction: at 0.01 s 352 of 2000 samples of the ballistometer
/// were off by up to 2.7, and 393 of a random N = 12 layout.
mod paper_motion {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;

    /// Both estimators on exact outputs of the paper's motion (`samples` at `dt` from
    /// `initial_rate`) on `layout`: `Ω` and `Ω̇` within the "exact" of the noise-free solvers,
    /// 1e-6 of max(|value|, 1), at every sample.
    fn both_exact(
        layout: &Layout,
        samples: usize,
        dt: f64,
        initial_rate: Vec3,
    ) -> Result<(), TestCaseError> {
        let rec = paper_record(samples, dt, initial_rate);
        let ko = KalmanOptions::default();
        for filter in [false, true] {
            let (out, ambiguity) = if filter {
                let mut f = Filter::new(layout, &ko).unwrap();
                (
                    run(&mut f, layout, &rec, 0.0, 0),
                    f.start_ambiguity().cloned(),
                )
            } else {
                let mut s = Smoother::new(layout, &ko).unwrap();
                (
                    run(&mut s, layout, &rec, 0.0, 0),
                    s.start_ambiguity().cloned(),
                )
            };
            // An ambiguous start (`StartAmbiguity`, N = 9 only) is exact from where the runs
            // from its two starts agree, which they must within the short window.
            let from = match &ambiguity {
                Some(a) => {
                    prop_assert!(a.agree_from.is_some(), "filter {filter} dt {dt}: {a:?}");
                    a.agree_from.unwrap_or(f64::INFINITY)
                }
                None => f64::NEG_INFINITY,
            };
            for (o, (_, m)) in out.iter().zip(&rec).filter(|(o, _)| o.t >= from) {
                let (ew, eb) = relative_errors(o, m);
                // A sample with a second exact fit closer than 1e-4 of the rate (N = 9, `Ω`
                // crossing a direction where two fits meet) decides nothing between the two,
                // and at these steps neither does the process model (an unknown step of Ω̇
                // moves the prediction by ~1e-3 rad/s): there the estimate must lie on or
                // between the two fits.
                if ew >= 1e-6
                    && let Some(sep) = close_fit(layout, m)
                {
                    let e = (o.motion.ang_rate - m.ang_rate).norm();
                    prop_assert!(
                        e <= 2.0 * sep + 1e-6,
                        "filter {filter} dt {dt} t {}: Ω error {e:e} beyond the other fit at {sep:e}",
                        o.t
                    );
                    continue;
                }
                prop_assert!(
                    ew < 1e-6 && eb < 1e-6,
                    "filter {} dt {} t {}: Ω error {:e}, Ω̇ error {:e}",
                    filter,
                    dt,
                    o.t,
                    ew,
                    eb
                );
            }
        }
        Ok(())
    }

    /// A 9-sensor layout whose first sample has two pairs of exact fits 0.0056 rad/s apart
    /// (`Ω` near a direction where the per-sample Jacobian is singular; the property test
    /// below drew it in CI). At the three coarse ratios the short window ranked the pair away
    /// from the motion 0.02 ahead, and the run from it stayed there for 134 samples (errors up
    /// to 4.8e-3, reported 1-σ 2.6e-4); at the chosen q the motion's pair is 247 ahead, and it
    /// is taken. Both estimators exact at every sample.
    #[test]
    fn two_close_start_branches_are_decided_at_the_chosen_q() {
        let layout = simgen::random_layout(9, 0.3, 5823);
        let w0 = Vec3::new(
            0.623_209_972_832_350_1,
            -0.530_013_094_084_368_7,
            0.806_279_988_611_197_4,
        );
        both_exact(&layout, 1500, 0.01, w0).unwrap();
        let rec = paper_record(1500, 0.01, w0);
        let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
        run(&mut s, &layout, &rec, 0.0, 0);
        assert!(s.start_ambiguity().is_none());
        assert!(
            s.report().iter().any(|l| l.contains("taken instead")),
            "{:#?}",
            s.report()
        );
    }

    /// The sign of a start pair whose runs join (exact data, nine sensors, the paper's step of
    /// 1 s, `report-filter --only exact9` record 7): Ω̇ is along z alone for the first 21
    /// samples, so the mirror run of `−Ω₀` fits each sample exactly and pays only at the steps
    /// of Ω̇_z, and from sample 22 on (a step of Ω̇_x) it is re-acquired onto the true track.
    /// At the coarse grid's best ratio the true run lost the track for a stretch at samples
    /// 344–367, far from the start: over the whole window the mirror scored 2181 better, so
    /// its start was kept and 24 samples came out with the sign of Ω reversed. The margin now
    /// counts only the samples before the runs joined (`joined_margin`); both estimators are
    /// exact at every sample and start from `Ω₀`.
    #[test]
    fn a_mirror_that_joins_the_true_track_does_not_win_the_sign() {
        let layout = simgen::random_layout(9, 0.3, 1007);
        let w0 = Vec3::new(
            -0.684_407_805_958_761_3,
            -0.664_021_274_455_797_6,
            0.408_552_256_072_912_9,
        );
        let rec = paper_record(600, 1.0, w0);
        for filter in [false, true] {
            let ko = KalmanOptions::default();
            let mut est: Box<dyn Estimator> = if filter {
                Box::new(Filter::new(&layout, &ko).unwrap())
            } else {
                Box::new(Smoother::new(&layout, &ko).unwrap())
            };
            let out = run(est.as_mut(), &layout, &rec, 0.0, 0);
            let report = est.report();
            assert!(
                report
                    .iter()
                    .any(|l| l.contains("sign: started from Ω = (-0.6844, -0.6640, 0.4086)")),
                "filter {filter}: {report:#?}"
            );
            for (o, (_, m)) in out.iter().zip(&rec) {
                // Exact data: 1e-6 of max(|Ω|, 1 rad/s), the promise of the default.
                let (ew, eb) = relative_errors(o, m);
                assert!(
                    ew < 1e-6 && eb < 1e-6,
                    "filter {filter} t {}: Ω error {ew:e}, Ω̇ error {eb:e}",
                    o.t
                );
            }
        }
    }

    /// Nine sensors at the paper's own step of 1 s (noise-free, from rest): six equations fit
    /// any state near a branch, so no sample's residual shows that the outputs are noise-free,
    /// and the tuned noise is the white-jerk model's misfit (here σ ≈ 3e-4 m/s²). Before the
    /// likelihood's limit of vanishing noise (`exact`'s `vanishing_noise_score`) the smoother
    /// had 587 of the 600 samples of the first record off; on the second and third, sample 21
    /// (a step of Ω̇) took its sample's second exact fit, 0.36 and 0.27 rad/s from the motion,
    /// until the fit nearer the neighbour's track (`exact::nearer_the_neighbour`). Both
    /// estimators, with and without the initial rate, exact at every sample; the same records
    /// with noise of 1e-2 and 1e-3 m/s² are not taken as noise-free.
    #[test]
    fn nine_sensors_at_one_second_are_exact_by_the_likelihood() {
        let rec = paper_record(600, 1.0, Vec3::zeros());
        let mut by_likelihood = 0;
        for seed in [1002, 1000, 1014] {
            let layout = simgen::random_layout(9, 0.3, seed);
            for (filter, given) in [(false, true), (false, false), (true, true), (true, false)] {
                let ko = KalmanOptions {
                    initial_rate: given.then(Vec3::zeros),
                    ..KalmanOptions::default()
                };
                let mut est: Box<dyn Estimator> = if filter {
                    Box::new(Filter::new(&layout, &ko).unwrap())
                } else {
                    Box::new(Smoother::new(&layout, &ko).unwrap())
                };
                let out = run(est.as_mut(), &layout, &rec, 0.0, 0);
                if est
                    .report()
                    .iter()
                    .any(|l| l.contains("taken as noise-free"))
                {
                    by_likelihood += 1;
                }
                // Noise-free by the likelihood or by the filtered states' residuals (where
                // the tuning's ratio went to the top of its grid): rule 4 acts either way.
                let report = est.report();
                assert!(
                    report
                        .iter()
                        .any(|l| l.contains("own least-squares fit (the estimate")),
                    "{report:#?}"
                );
                for (o, (_, m)) in out.iter().zip(&rec) {
                    let (ew, eb) = relative_errors(o, m);
                    assert!(
                        ew < 1e-6 && eb < 1e-6,
                        "seed {seed} filter {filter} given {given} t {}: Ω error {ew:e}, Ω̇ \
                         error {eb:e}",
                        o.t
                    );
                }
            }
            for sigma in [1e-2, 1e-3] {
                let ko = KalmanOptions {
                    initial_rate: Some(Vec3::zeros()),
                    ..KalmanOptions::default()
                };
                let mut s = Smoother::new(&layout, &ko).unwrap();
                run(&mut s, &layout, &rec, sigma, seed);
                assert!(
                    !s.report().iter().any(|l| l.contains("taken as noise-free")),
                    "seed {seed} sigma {sigma}: {:#?}",
                    s.report()
                );
            }
        }
        assert!(
            by_likelihood >= 6,
            "{by_likelihood} of 12 runs decided by the likelihood"
        );
    }

    /// The distance from `m`'s rate to the nearest other exact fit of its noise-free outputs
    /// on `layout` (not its mirror) when that is below 1e-4 of max(|Ω|, 1); `None` otherwise
    /// and for N > 9 (where the extra equations leave isolated fits). Over 400 N = 9 records of
    /// this motion (600 000 samples) 58 had a branch that close by the pencil solver's
    /// `separation` (a scratch loop).
    fn close_fit(layout: &Layout, m: &Motion) -> Option<f64> {
        if layout.len() != 9 {
            return None;
        }
        let elim = recon::Elimination::new(layout).ok()?;
        let pencil = recon::Pencil::new(&elim).ok()?;
        let y = layout.outputs(m);
        let mut p = vec![0.0; elim.sensors()];
        let mut big_p = vec![0.0; elim.equations()];
        elim.ideal_outputs(&y, &mut p).ok()?;
        elim.project(&p, &mut big_p);
        let scale = p.iter().map(|v| v * v).sum::<f64>().sqrt();
        let w = m.ang_rate;
        let mut found = Vec::new();
        pencil.branches(elim.a(), &big_p, &[w, -w], scale, 0.0, &mut found);
        let tiny = 1e-9 * w.norm().max(1.0);
        found
            .iter()
            .map(|b| b.omega)
            .filter(|b| (b - w).norm() > tiny && (b + w).norm() > tiny)
            .map(|b| (b - w).norm())
            .filter(|&d| d < 1e-4 * w.norm().max(1.0))
            .min_by(f64::total_cmp)
    }

    /// Leaving rest (N = 11, exact outputs of the paper's motion at 0.1 s from rest; the
    /// 0.1-s property test drew it in CI): where `Ω̇_z` steps from 0 to 0.1 rad/s² the update
    /// from the prediction at rest ended in the mode `Ω_z = −0.005` for `+0.005` (the outputs
    /// are even in `Ω`); the mode at the mirror is now tried there and the prior's correlation of
    /// the increments of `Ω` and `Ω̇` picks `+0.005`. Both estimators exact, and the smoother's
    /// own estimates right without rule 4 on all but a few samples (3 of 600 set; 194 before).
    #[test]
    fn leaving_rest_takes_the_sign_of_the_step() {
        let layout = simgen::random_layout(11, 0.3, 10479);
        both_exact(&layout, 600, 0.1, Vec3::zeros()).unwrap();
        let rec = paper_record(600, 0.1, Vec3::zeros());
        let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
        let out = run(&mut s, &layout, &rec, 0.0, 0);
        let set = out.iter().filter(|o| o.diag[7] == 3.0).count();
        assert!(set <= 10, "{set} estimates set to their sample's own fit");
    }

    /// Rest at 0.1 s (N = 10, exact outputs of the paper's motion from rest; sample 11): the
    /// filter's rate was 1e-5 rad/s off in the direction the outputs show least (`h(δ)` all
    /// but 6·10⁻⁴ along `G`, which `Ω̇` absorbs) and the sample's own fit, the rest, was not
    /// reached from it (module `exact`: `Ω̇` is now re-solved at each trial rate). Both
    /// estimators exact.
    #[test]
    fn rest_is_reached_where_the_rate_change_absorbs_the_rate() {
        let layout = simgen::random_layout(10, 0.3, 1038);
        both_exact(&layout, 600, 0.1, Vec3::zeros()).unwrap();
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(8))]
        #[test]
        fn both_estimators_are_exact_across_its_steps(
            n in 9usize..=16,
            layout_seed in 0u64..100_000,
            step in 1usize..3,
            rate in prop::array::uniform3(-3.0f64..3.0),
            zero_start in any::<bool>(),
        ) {
            let layout = simgen::random_layout(n, 0.3, layout_seed);
            let w0 = if zero_start { Vec3::zeros() } else { Vec3::from(rate) };
            both_exact(&layout, 1500, [0.1, 0.01, 0.001][step], w0)?;
        }

        /// At 0.1 s the white-jerk model misfits the motion by far more than the rounding (its
        /// noise estimate is 10⁹ times that), and at rest the outputs hold `Ω` only
        /// quadratically: there the sample's own fit decides (flag 3, module `exact`). From 10
        /// sensors (0 of 500 N = 10 records off, a scratch loop); at N = 9 some records keep
        /// samples off near rest, where the smoother takes another exact fit of a small rate,
        /// and after steps (docs/filtering.md, "Steps of Ω̇").
        #[test]
        fn both_estimators_are_exact_at_a_step_of_a_tenth_of_a_second(
            n in 10usize..=16,
            layout_seed in 0u64..100_000,
            rate in prop::array::uniform3(-3.0f64..3.0),
            zero_start in any::<bool>(),
        ) {
            let layout = simgen::random_layout(n, 0.3, layout_seed);
            let w0 = if zero_start { Vec3::zeros() } else { Vec3::from(rate) };
            both_exact(&layout, 600, 0.1, w0)?;
        }
    }
}

/// On exact data with the initial rate, the causal filter equals the per-sample `ml` solver
/// (tracked from the same initial rate) to 1e-9 of max(|Ω|, 1 rad/s), N = 10…16.
#[test]
fn filter_equals_ml_on_exact_data() {
    for n in [10usize, 12, 16] {
        let layout = simgen::random_layout(n, 0.3, 500 + n as u64);
        let rec = smooth(7, 800);
        let w0 = rec[0].1.ang_rate;
        let opts = KalmanOptions {
            initial_rate: Some(w0),
            ..KalmanOptions::default()
        };
        let mut f = Filter::new(&layout, &opts).unwrap();
        let out = run(&mut f, &layout, &rec, 0.0, 0);
        let ml_opts = recon::Options::new().with_initial_rate(w0);
        let mut ml = recon::build_solver("ml", &layout, &ml_opts).unwrap();
        for (o, (t, m)) in out.iter().zip(&rec) {
            let e = ml.step(*t, &layout.outputs(m)).unwrap();
            let d = (o.motion.ang_rate - e.motion.ang_rate).norm() / m.ang_rate.norm().max(1.0);
            assert!(d < 1e-9, "N={n} t={t} |filter − ml| = {d:e}");
        }
    }
}

/// Noisy outputs (σ = 0.01 m/s²) of the paper's motion at 10 ms on a random N = 12 layout with a
/// jerk density given far too small (`--jerk 0.01`, the likelihood's choice is about 4e3): the
/// smoother's `Ω̇` lags the steps, its estimates fail their samples' gate, and rule 4 (module
/// `exact`) set them to the samples' own fits, whose `Ω` is noisy along its weak directions:
/// here 303 of 4000 (mean `|ΔΩ|²` 1.42e-3 rad²/s² against 1.40e-3 without them); on the
/// 12 000-sample record of docs/filtering.md 453, those samples 100× worse. The rule now acts
/// only on noise-free outputs, and says so.
#[test]
fn a_misfitting_jerk_density_does_not_hand_noisy_samples_to_their_own_fits() {
    let layout = simgen::random_layout(12, 0.3, 4242);
    let rec = paper_record(4000, 0.01, Vec3::new(0.3, -0.2, 0.5));
    let opts = KalmanOptions {
        jerk: Some(0.01),
        ..KalmanOptions::default()
    };
    let mut s = Smoother::new(&layout, &opts).unwrap();
    let out = run(&mut s, &layout, &rec, 0.01, 9);
    let set = out.iter().filter(|o| o.diag[7] == 3.0).count();
    let mse = out
        .iter()
        .zip(&rec)
        .map(|(o, (_, m))| (o.motion.ang_rate - m.ang_rate).norm_squared())
        .sum::<f64>()
        / out.len() as f64;
    assert_eq!(
        set, 0,
        "{set} estimates set to their samples' own fits, mean |ΔΩ|² {mse:e}"
    );
    assert!(
        s.report().iter().any(|l| l.contains("no estimate is set")),
        "{:#?}",
        s.report()
    );
}

/// Without an initial rate the sign is decided by the likelihood of ±Ω: right on every one of
/// 12 random starts (layouts N = 9, 10, 12, σ = 0.01 m/s²); the decision is reported.
#[test]
fn sign_is_decided_by_the_likelihood() {
    for k in 0..12u64 {
        let n = [9usize, 10, 12][k as usize % 3];
        let layout = simgen::random_layout(n, 0.3, 700 + k);
        let rec = smooth(800 + k, 1000);
        let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
        let out = run(&mut s, &layout, &rec, 0.01, k);
        let mid = rec.len() / 2;
        let w = rec[mid].1.ang_rate;
        let e = out[mid].motion.ang_rate;
        assert!(
            (e - w).norm() < (e + w).norm(),
            "start {k}: wrong sign; {:?}",
            s.report()
        );
        assert!(
            s.report().iter().any(|l| l.contains("sign")),
            "{:?}",
            s.report()
        );
    }
}

/// A given initial rate that the first samples contradict (1e4 rad/s against a record that
/// starts at 1–5 rad/s) is dropped and the record started as without it, with a line in the
/// report: the smoother and the filter then give exactly what they give with no initial rate
/// (bit for bit; and the smoother, noise-free N = 12, within 1e-6 of max(|Ω|, 1 rad/s) at
/// every sample). Given the true initial rate, no such line. The same with the jerk density
/// and the noise given too (σ = 0.01 m/s²), where a start from a given rate tunes nothing and
/// needs two samples: the dropped rate's run waits for the full window, as a run without it.
#[test]
fn a_contradicted_initial_rate_is_dropped_and_reported() {
    let layout = simgen::random_layout(12, 0.3, 4242);
    let rec = smooth(77, 600);
    let w0 = rec[0].1.ang_rate;
    let line = "does not fit the first samples";
    for (smoother, given) in [(true, false), (false, false), (true, true), (false, true)] {
        let with = |rate: Option<Vec3>| KalmanOptions {
            initial_rate: rate,
            jerk: given.then_some(1e3),
            noise: given.then(|| vec![0.01; 12]),
            ..KalmanOptions::default()
        };
        let noise = if given { 0.01 } else { 0.0 };
        let est = |rate| -> Box<dyn Estimator> {
            if smoother {
                Box::new(Smoother::new(&layout, &with(rate)).unwrap())
            } else {
                Box::new(Filter::new(&layout, &with(rate)).unwrap())
            }
        };
        let mut free = est(None);
        let free_out = run(free.as_mut(), &layout, &rec, noise, 0);
        let mut wrong = est(Some(Vec3::new(1e4, 0.0, 0.0)));
        let wrong_out = run(wrong.as_mut(), &layout, &rec, noise, 0);
        let report = wrong.report().join("\n");
        assert!(report.contains(line), "smoother {smoother}: {report}");
        for (a, b) in wrong_out.iter().zip(&free_out) {
            assert_eq!(a.motion, b.motion, "smoother {smoother}, t = {}", a.t);
        }
        let mut right = est(Some(w0));
        let right_out = run(right.as_mut(), &layout, &rec, noise, 0);
        let report = right.report().join("\n");
        assert!(!report.contains(line), "smoother {smoother}: {report}");
        // A time gap at the second sample re-acquires there, but it is no contradiction of
        // the rate: kept, and no such line.
        let gapped: Vec<(f64, Motion)> = rec
            .iter()
            .enumerate()
            .map(|(i, (t, m))| (if i >= 2 { t + 1.0 } else { *t }, *m))
            .collect();
        let mut gap = est(Some(w0));
        run(gap.as_mut(), &layout, &gapped, noise, 0);
        let report = gap.report().join("\n");
        assert!(
            report.contains("1 after time gaps"),
            "smoother {smoother}: {report}"
        );
        assert!(!report.contains(line), "smoother {smoother}: {report}");
        if smoother && !given {
            for (o, (_, m)) in wrong_out
                .iter()
                .chain(&right_out)
                .zip(rec.iter().chain(&rec))
            {
                let e = (o.motion.ang_rate - m.ang_rate).norm() / m.ang_rate.norm().max(1.0);
                assert!(e < 1e-6, "t = {}: error {e:e}", o.t);
            }
        }
    }
}

/// The smoother's reported 1-σ of Ω against a Monte Carlo of 40 noise draws on one motion
/// (N = 10, σ = 0.01 m/s², q, noise and initial rate given): the mean squared error over
/// components and 10 samples matches the mean reported variance within 35 % (the Monte Carlo
/// estimate of a variance from 40 × 3 × 10 correlated errors has a relative standard error of
/// roughly 10 %, the nonlinearity adds a few %).
#[test]
fn smoother_covariance_matches_a_monte_carlo() {
    let layout = simgen::random_layout(10, 0.3, 21);
    let rec = smooth(22, 600);
    let opts = KalmanOptions {
        initial_rate: Some(rec[0].1.ang_rate),
        noise: Some(vec![0.01; 10]),
        jerk: Some(5.0),
        prior: None,
        serial: false,
    };
    let picks: Vec<usize> = (0..10).map(|i| 100 + 40 * i).collect();
    let (mut se, mut var) = (0.0, 0.0);
    for draw in 0..40u64 {
        let mut s = Smoother::new(&layout, &opts).unwrap();
        let out = run(&mut s, &layout, &rec, 0.01, 1000 + draw);
        for &k in &picks {
            se += (out[k].motion.ang_rate - rec[k].1.ang_rate).norm_squared();
            var += (0..3).map(|i| out[k].diag[i].powi(2)).sum::<f64>();
        }
    }
    let ratio = se / var;
    assert!(
        (ratio - 1.0).abs() < 0.35,
        "MSE / reported variance = {ratio}"
    );
}

/// On motions drawn from the filter's own model (simgen::process) with the true prior, q and
/// noise, the filter is consistent: the mean NEES of Ω over 12 runs × 400 samples lies in
/// [2.5, 3.5], and its MSE is within [0.9, 1.3]× the posterior Cramér–Rao bound computed
/// along the same trajectories.
#[test]
fn filter_is_consistent_on_its_own_model() {
    use recon::kalman::{Mat6, Model, PosteriorCrb, Prior, Vec6};
    let n = 10;
    let layout = simgen::random_layout(n, 0.3, 31);
    let sigma = 0.01;
    let model = Model::new(&layout, Some(&vec![sigma; n])).unwrap();
    let (q, dt) = (1e3, 2e-3);
    let mean = Vec6::new(2.0, -1.0, 3.0, 0.0, 0.0, 0.0);
    let mut cov = Mat6::zeros();
    for i in 0..3 {
        cov[(i, i)] = 0.05f64.powi(2);
        cov[(i + 3, i + 3)] = 5.0f64.powi(2);
    }
    let (mut nees, mut count, mut se, mut bound) = (0.0, 0.0, 0.0, 0.0);
    for run_k in 0..12u64 {
        let p = simgen::process::JerkProcess {
            q,
            dt,
            samples: 400,
            mean_rate: Vec3::new(mean[0], mean[1], mean[2]),
            mean_accel: Vec3::zeros(),
            sd_rate: 0.05,
            sd_accel: 5.0,
            seed: 50 + run_k,
        };
        let rec = simgen::process::jerk_process(&p).unwrap();
        let pairs: Vec<(f64, Motion)> = rec
            .t
            .iter()
            .copied()
            .zip(rec.motion.iter().copied())
            .collect();
        let opts = KalmanOptions {
            noise: Some(vec![sigma; n]),
            jerk: Some(q),
            prior: Some(Prior { mean, cov }),
            ..KalmanOptions::default()
        };
        let mut f = Filter::new(&layout, &opts).unwrap();
        let out = run(&mut f, &layout, &pairs, sigma, 90 + run_k);
        let mut crb = PosteriorCrb::new(&cov, q, dt);
        for (k, (o, (_, m))) in out.iter().zip(&pairs).enumerate() {
            crb.advance(
                if k == 0 { 0.0 } else { dt },
                &model.information(&m.ang_rate),
            );
            let e = o.motion.ang_rate - m.ang_rate;
            // The reported per-component σ ignore the correlations; NEES needs the full
            // block, so use the bound-free diagonal form only as a check of scale below.
            let d2: f64 = (0..3).map(|i| (e[i] / o.diag[i]).powi(2)).sum();
            if k >= 50 {
                nees += d2;
                count += 1.0;
                se += e.norm_squared();
                bound += crb.rate_mse();
            }
        }
    }
    let mean_nees = nees / count;
    let ratio = se / bound;
    assert!(
        (2.5..=3.5).contains(&mean_nees),
        "mean NEES of Ω {mean_nees}"
    );
    assert!(
        (0.9..=1.3).contains(&ratio),
        "filter MSE / posterior CRB = {ratio}"
    );
}

/// N = 6 without an initial rate is refused with the reason; fewer than 6 always.
#[test]
fn too_few_sensors_are_refused_with_the_reason() {
    let layout = simgen::random_layout(6, 0.3, 3);
    let err = Smoother::new(&layout, &KalmanOptions::default()).unwrap_err();
    assert!(err.to_string().contains("integrat"), "{err}");
    let opts = KalmanOptions {
        initial_rate: Some(Vec3::new(1.0, 0.0, 0.0)),
        ..Default::default()
    };
    assert!(Filter::new(&layout, &opts).is_ok());
    let small = simgen::random_layout(5, 0.3, 3);
    assert!(Filter::new(&small, &opts).is_err());
}

/// The smoother counts independent sensors (rank `[H G]`), not rows: eight sensors and a copy of
/// one are served as N = 8 (the batch start, no per-sample branches; before, the nine rows sent
/// it to the per-sample branches, which refused the layout), within the N = 7, 8 target of
/// 0.05 rad/s RMS on noisy smooth motion like the eight alone; six sensors and three copies are
/// refused as six, with the count in the reason.
#[test]
fn a_repeated_sensor_counts_once() {
    use crate::common::with_copies;
    let rms = |layout: &Layout, rec: &[(f64, Motion)]| {
        let mut s = Smoother::new(layout, &KalmanOptions::default()).unwrap();
        let out = run(&mut s, layout, rec, 0.01, 5);
        let sum: f64 = out
            .iter()
            .zip(rec)
            .map(|(o, (_, m))| (o.motion.ang_rate - m.ang_rate).norm_squared())
            .sum();
        (sum / rec.len() as f64).sqrt()
    };
    for seed in 0..2u64 {
        let eight = simgen::random_layout(8, 0.3, 700 + seed);
        let rec = smooth(60 + seed, 1500);
        let alone = rms(&eight, &rec);
        let copied = rms(&with_copies(&eight, &[3]), &rec);
        assert!(
            alone < 0.05 && copied < 0.05,
            "RMS {alone} alone, {copied} with the copy"
        );
    }
    let six = with_copies(&simgen::random_layout(6, 0.3, 3), &[0, 1, 2]);
    let err = Smoother::new(&six, &KalmanOptions::default()).unwrap_err();
    let e = err.to_string();
    assert!(
        e.contains("9 sensors, of which 6 independent") && e.contains("integrat"),
        "{e}"
    );
}

/// A shock (one sample 100 m/s² off on three sensors), a dropout (a sensor stuck at 0 for 5
/// samples) and a time gap (60 samples missing): no NaN, no runaway, the estimate back on the
/// truth after each, and the events counted in the report.
#[test]
fn shocks_dropouts_and_gaps_are_survived() {
    let n = 10;
    let layout = simgen::random_layout(n, 0.3, 41);
    let rec = smooth(42, 1500);
    let ms = motions(&rec);
    let mut ys = simgen::sensor_outputs(&layout, &ms, SensorNoise::Gaussian { sigma: 0.01 }, 3);
    for j in 0..3 {
        ys[400][j] += 100.0;
    }
    for y in ys.iter_mut().skip(700).take(5) {
        y[4] = 0.0;
    }
    let keep: Vec<usize> = (0..rec.len())
        .filter(|k| !(1000..1060).contains(k))
        .collect();
    let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
    let mut out = Vec::new();
    for &k in &keep {
        s.push(rec[k].0, &ys[k], &mut out).unwrap();
    }
    s.finish(&mut out).unwrap();
    assert_eq!(out.len(), keep.len());
    for (o, &k) in out.iter().zip(&keep) {
        assert!(o.motion.is_finite() && o.diag.iter().all(|v| v.is_finite()));
        let near_event = [400usize, 700, 1060]
            .iter()
            .any(|e| k + 5 >= *e && k <= e + 30);
        if !near_event && k > 50 {
            let e = (o.motion.ang_rate - rec[k].1.ang_rate).norm();
            assert!(e < 0.05, "sample {k}: error {e}");
        }
    }
    let report = s.report().join("\n");
    assert!(report.contains("1 after time gaps"), "{report}");
    assert!(!report.contains(" 0 samples rejected"), "{report}");
}

/// The smoother's two ends of a record give the same estimates: `finish` (straight into one
/// vector) and the streaming `finish_with` / `finish_into` (chunks of at most 2¹⁴), bit for bit,
/// on a record longer than one chunk (N = 9, noisy, nothing given).
#[test]
fn smoother_streaming_end_equals_finish() {
    let layout = simgen::random_layout(9, 0.3, 91);
    let rec = smooth(92, 20_000);
    let ys = simgen::sensor_outputs(
        &layout,
        &motions(&rec),
        SensorNoise::Gaussian { sigma: 0.01 },
        93,
    );
    let feed = |s: &mut Smoother| {
        let mut sink = Vec::new();
        for ((t, _), y) in rec.iter().zip(&ys) {
            s.push(*t, y, &mut sink).unwrap();
        }
        assert!(sink.is_empty(), "the smoother emits at the end only");
    };
    let mut a = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
    feed(&mut a);
    let mut whole = Vec::new();
    a.finish(&mut whole).unwrap();
    let mut b = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
    feed(&mut b);
    let mut chunks = 0;
    let mut streamed: Vec<Output> = Vec::new();
    b.finish_with(&mut |c| {
        assert!(!c.is_empty() && c.len() <= 1 << 14);
        chunks += 1;
        streamed.extend_from_slice(c);
        Ok(())
    })
    .unwrap();
    assert!(chunks >= 2, "{chunks}");
    assert_eq!(whole.len(), rec.len());
    assert_eq!(whole, streamed);
}

/// Head-impact pulses at N = 9 with nothing given (noise level, q and start from the data):
/// the peak |Ω| within 0.02 rad/s (about 20 times the smoother's reported 1-σ at the peak,
/// 1–2·10⁻³ rad/s) and the RMS error below 0.1 rad/s. Seeds 5901 and 5902 are the pulses on
/// which the likelihood once chose a jerk density the filter could not follow the pulse with
/// (`log10 ρ` = −4 and −14 instead of 5–6) and inflated the noise level 14-fold to explain the
/// misfit: peak errors of 4.3 rad/s, RMS 13 rad/s. The noise bound from the record's fourth
/// differences rules that out.
#[test]
fn impact_pulses_at_n9_with_nothing_given() {
    for seed in [5900u64, 5901, 5902, 5903] {
        let layout = simgen::random_layout(9, 0.1, seed);
        let hit = simgen::impact::HeadImpact::random(seed);
        let r = hit.generate().unwrap();
        let rec: Vec<(f64, Motion)> = r.t.into_iter().zip(r.motion).collect();
        let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
        let out = run(&mut s, &layout, &rec, 0.01, seed);
        let peak = rec.iter().map(|r| r.1.ang_rate.norm()).fold(0.0, f64::max);
        let got = out
            .iter()
            .map(|o| o.motion.ang_rate.norm())
            .fold(0.0, f64::max);
        let rms = (out
            .iter()
            .zip(&rec)
            .map(|(o, (_, m))| (o.motion.ang_rate - m.ang_rate).norm_squared())
            .sum::<f64>()
            / out.len() as f64)
            .sqrt();
        assert!(
            (got - peak).abs() < 0.02 && rms < 0.1,
            "seed {seed}: peak {got} against {peak}, RMS {rms}"
        );
    }
}

/// The smoother's gains computed ahead on a second thread (by default) give the same
/// estimates, bit for bit, as the smoother on one thread (`serial`), through both of its ways
/// out (all at once, and streamed in chunks); 3½ jobs of the worker, noisy data,
/// and the start, q and noise given so that the forward pass hands out jobs from the start.
#[test]
fn the_gains_computed_ahead_change_no_bit() {
    let layout = simgen::random_layout(12, 0.3, 911);
    let rec = smooth(12, 7300);
    let w0 = rec[0].1.ang_rate;
    let opts = |serial| KalmanOptions {
        initial_rate: Some(w0),
        noise: Some(vec![0.01; 12]),
        jerk: Some(1e3),
        serial,
        ..KalmanOptions::default()
    };
    let bits = |out: &[Output]| -> Vec<u64> {
        out.iter()
            .flat_map(|o| {
                let mut v = vec![o.t.to_bits()];
                v.extend(o.motion.to_array().iter().map(|x| x.to_bits()));
                v.extend(o.diag.iter().map(|x| x.to_bits()));
                v
            })
            .collect()
    };
    let one = run(
        &mut Smoother::new(&layout, &opts(true)).unwrap(),
        &layout,
        &rec,
        0.01,
        3,
    );
    let two = run(
        &mut Smoother::new(&layout, &opts(false)).unwrap(),
        &layout,
        &rec,
        0.01,
        3,
    );
    assert!(bits(&one) == bits(&two), "finish: the estimates differ");
    // Streamed in chunks.
    let ys = simgen::sensor_outputs(
        &layout,
        &motions(&rec),
        SensorNoise::Gaussian { sigma: 0.01 },
        3,
    );
    let mut s = Smoother::new(&layout, &opts(false)).unwrap();
    let mut none = Vec::new();
    for ((t, _), y) in rec.iter().zip(&ys) {
        s.push(*t, y, &mut none).unwrap();
    }
    let mut streamed = Vec::new();
    s.finish_into(&mut |chunk| {
        streamed.extend_from_slice(chunk);
        Ok(())
    })
    .unwrap();
    assert!(
        bits(&one) == bits(&streamed),
        "streamed chunks: the estimates differ"
    );
}

/// A step of `Ω̇` is followed, a reading of zero is not (`Runner::jump`'s step test): on a
/// noisy smooth record (σ = 0.01 m/s², N = 9 and 10, nothing given) one sample has every
/// output 0 (a dropout of the whole array; the per-sample solution is the array at rest, which
/// fits exactly): `Ω` would have to fall by |Ω| ≈ 1–5 rad/s in 2 ms with `Ω̇` moving by tens of
/// rad/s², 100× what a step allows, so the gate's rejection stands (flag 1) and the estimate
/// there stays on the truth. A record with a step of 40 rad/s² in `Ω̇` halfway: the sample is
/// followed (flag 2, or an update the gate passed), never kept at the prediction, and its
/// estimate is within 6 of its reported 1-σ of the truth in every component of `Ω` and `Ω̇`.
#[test]
fn a_step_is_followed_and_a_zero_reading_is_not() {
    for n in [9usize, 10] {
        let layout = simgen::random_layout(n, 0.3, 700 + n as u64);
        let rec = smooth(71, 1200);
        let ms = motions(&rec);
        let mut ys = simgen::sensor_outputs(&layout, &ms, SensorNoise::Gaussian { sigma: 0.01 }, 5);
        ys[800].iter_mut().for_each(|v| *v = 0.0);
        let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
        let mut out = Vec::new();
        for ((t, _), y) in rec.iter().zip(&ys) {
            s.push(*t, y, &mut out).unwrap();
        }
        s.finish(&mut out).unwrap();
        assert_eq!(out[800].diag[7], 1.0, "N={n}: the zero reading is rejected");
        let e = (out[800].motion.ang_rate - rec[800].1.ang_rate).norm();
        assert!(e < 0.05, "N={n}: error {e} at the zero reading");
        let report = s.report().join("\n");
        assert!(
            report.contains(", 0 at a rejected sample that fits a step"),
            "{report}"
        );

        // The step: Ω̇ jumps by J at sample 600 and stays (Ω integrates it exactly).
        let jump = Vec3::new(40.0, -25.0, 10.0);
        let t0 = rec[600].0 - 0.5 * (rec[600].0 - rec[599].0);
        let stepped: Vec<(f64, Motion)> = rec
            .iter()
            .map(|(t, m)| {
                let mut m = *m;
                if *t > t0 {
                    m.ang_accel += jump;
                    m.ang_rate += jump * (t - t0);
                }
                (*t, m)
            })
            .collect();
        let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
        let out = run(&mut s, &layout, &stepped, 0.01, 6);
        let o = &out[600];
        assert_ne!(
            o.diag[7], 1.0,
            "N={n}: the step is not kept at the prediction"
        );
        let m = &stepped[600].1;
        for i in 0..3 {
            let (dw, db) = (
                o.motion.ang_rate[i] - m.ang_rate[i],
                o.motion.ang_accel[i] - m.ang_accel[i],
            );
            assert!(
                dw.abs() <= 6.0 * o.diag[i],
                "N={n}: Ω[{i}] off by {dw} (1-σ {})",
                o.diag[i]
            );
            assert!(
                db.abs() <= 6.0 * o.diag[3 + i],
                "N={n}: Ω̇[{i}] off by {db} (1-σ {})",
                o.diag[3 + i]
            );
        }
    }
}

/// A start the likelihood does not settle (`StartAmbiguity`): N = 9, the paper's motion at
/// 0.01 s with σ = 0.01 m/s², where the first sample's two pairs of branches are close. The
/// ambiguity is reported with its margin and where the runs from the two starts agree; until
/// then the rate's 1-σ include the other run, and the estimate is within 3σ on every axis at
/// every sample (measured: mean NEES 1.75 there, 1.47 after). On this record the kept start
/// is the motion's and the filter's own 1-σ covered it already: the other run raises the
/// first sample's from 0.027 to 0.196 rad/s. The record is one of 200 drawn (9 of them
/// reported ambiguous); its seeds are fixed here.
#[test]
fn an_ambiguous_start_is_reported_and_its_sigma_covers_it() {
    use rand::{RngExt, SeedableRng};
    let layout = simgen::random_layout(9, 0.3, 7082);
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(1082);
    let w0 = Vec3::new(
        r.random_range(-3.0..3.0),
        r.random_range(-3.0..3.0),
        r.random_range(-3.0..3.0),
    );
    let rec = paper_record(1500, 0.01, w0);
    let mut s = Smoother::new(&layout, &KalmanOptions::default()).unwrap();
    let out = run(&mut s, &layout, &rec, 0.01, 82);
    let a = s.start_ambiguity().cloned().expect("an ambiguous start");
    assert!(a.margin < 25.0, "{a:?}");
    let until = a
        .agree_from
        .expect("the runs agree within the short window");
    assert!(
        s.report()
            .iter()
            .any(|l| l.contains("the start is ambiguous"))
    );
    let before: Vec<_> = out.iter().zip(&rec).filter(|(o, _)| o.t < until).collect();
    assert!(
        before.len() > 100,
        "{} samples before {until}",
        before.len()
    );
    let mut nees = 0.0;
    for (o, (_, m)) in &before {
        let e = o.motion.ang_rate - m.ang_rate;
        for i in 0..3 {
            assert!(
                e[i].abs() <= 3.0 * o.diag[i],
                "t {} axis {i}: error {:e}, 1-σ {:e}",
                o.t,
                e[i],
                o.diag[i]
            );
            nees += (e[i] / o.diag[i]).powi(2);
        }
    }
    let nees = nees / before.len() as f64;
    assert!(nees < 3.0, "mean NEES {nees} over the ambiguous samples");
}
