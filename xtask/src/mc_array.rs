//! `cargo xtask mc-array [--draws N] [--seed S] [--samples N] [--selfcal N]
//! [--selfcal-samples N] [--white-jerk Q] [--rates exact|trapezoid] [--process jerk|snap]
//! [--unit-rotations DEG] [--fit-rotations yes|no] [--clocks N] [--clock-samples N]
//! [--clock-route auto|windows|differences] [--clock-motion violent|hand]`:
//! the Monte Carlo of the array's dynamic fit (`arrays::dynamic`) on simulated MIMU4444BT-like arrays (`arrays::sim`), with
//! and without the units' clocks: per parameter group (positions, reference rotation, delay,
//! unit rotations) the mean z², the share within 1σ and the pooled χ² per degree of freedom, the χ² of all
//! parameters with the full reported covariance, and the draws the fit flags as poorly
//! determined. Exits non-zero when a statistic is outside its bound (below).
//!
//! # The bounds
//! With the reported covariance right and the errors Gaussian, a draw's χ² of a group with its
//! block of the covariance is `χ²_k` (`k` its rank: 21 positions after the gauge, 3 rotation, 1
//! delay, 21 unit rotations after theirs; 46 for all), and the pooled χ² of `D` independent draws is `χ²_{Dk}`: whatever the
//! correlations between the parameters, `χ²/ν` has mean 1 and its quantiles are known
//! (Wilson–Hilferty). The check asks that the reported 1-σ be right to 5 % (χ²/ν within
//! [0.9, 1.1]: the fit is linearised, the timing and delay models first order) up to the
//! sampling of `χ²_ν` at a two-sided probability of 10⁻³ (`z = 3.29`): χ²/ν in
//! `[0.9 q_ν(−3.29), 1.1 q_ν(+3.29)]`; for 200 draws [0.837, 1.181] for the positions and the
//! unit rotations (ν = 4200 each), [0.739, 1.321] for the rotation (600), [0.633, 1.499] for
//! the delay (200) and [0.857, 1.154] for all 46 parameters (9200).
//! The share within 1σ is 0.6827 for a normal z; the z's of one draw may be correlated, so its
//! sampling variance is at most `p(1 − p)/D` (fully correlated within a draw): the bound is
//! `0.6827 ± (0.024 + 3.29 √(p(1 − p)/D))`, the 0.024 being what a 5 % error of the 1-σ moves it.
//! The mean z² is printed, not bounded (its sampling spread depends on the correlations; the
//! group χ² is the test of the same thing). At most `1 + D/50` draws may be flagged (the
//! rate seen is one in 400: with `D = 200` six or more flagged has probability about 10⁻⁵),
//! and a draw the fit refuses fails the check.
//!
//! `--selfcal N` adds `N` draws of the self-calibration without a reference (`arrays::selfcal`,
//! `--selfcal-samples` samples at 200 Hz each, default 500, at most 4000: the fit's
//! `SelfCalOptions::max_samples`):
//! the positions' pooled χ² and share within 1σ with the same bounds, the scale's z (mean z²
//! bounded as a χ² of `N` degrees of freedom, and its mean within `±3.29/√N`: a bias), on the
//! smooth tumbling motion (sums of sines) or, with `--white-jerk Q`, on the filter's own
//! process model (white jerk of density `Q` rad²/s⁵, `sim::white_jerk`); `--rates trapezoid`
//! gives the sines a rate integrated by the trapezoidal rule on the samples instead of the
//! exact integral (`SelfCalMotion::TumblingTrapezoid`: the one-step relation of the model's
//! conditional mean, which isolates the part of the scale's bias that is the model's
//! discretisation of a smooth motion); `--process jerk|snap` fits with the white-jerk or the
//! white-snap process model (`selfcal::Process`; default: the library's, white snap). With `--unit-rotations DEG` the simulated units' axes are rotated by that RMS angle (degrees,
//! `sim::with_unit_rotations`; default 0), and `--fit-rotations yes|no` fits the unit
//! rotations or not (default: `SelfCalOptions::default()`); when fitted, their pooled χ² and
//! share within 1σ are bounded as the positions'. `--draws 0` skips the dynamic fit.
//!
//! `--clocks N` adds `N` draws of the clocks from the accelerometers alone (`sim::clock_draw`:
//! the MIMU4444BT-like array with its true gains and positions given, units on their own
//! 1-kHz clocks read every 16 ms, `--clock-samples` host samples of the violent tumbling
//! motion, default 3000 = 48 s, at least 1000; the clock stage of `calibrate-array` with
//! default options, `calibrate::clocks_of_record`; `--clock-route` sets its
//! `CalibrateOptions::clock_route`: `auto`, the default, both routes with the lower cost kept,
//! as `calibrate-array` does; `windows` the window patterns of `arrays::timing` alone, the
//! route the recording exp_1 chooses; `differences` the differenced rates of `arrays::clocks`
//! alone; the phases are then tracked on the record by both trackers, the better kept, as
//! in `calibrate-array`; `--clock-motion` the simulated motion, `sim::ClockMotion`: `violent`,
//! the default, or `hand`, the recording's rates and jerk, on which the window patterns find
//! the clocks), run in parallel: the beats' errors
//! against their reported 1-σ (one per unit and draw: the mean squared error over the mean
//! reported variance bounded as a χ²/ν above with Satterthwaite's `ν = (Σσ²)²/Σσ⁴`, at most
//! `8N`), each block phase's error (the
//! sawtooth phase `φ_u(n) + s_u n` at the block centres, against the truth) against the
//! unit's reported block 1-σ (the same ratio, bounded with `ν` half the count: neighbouring
//! blocks share half their samples, blocks two apart none), the shares within 1σ as above
//! (their mean `z²` is printed, not bounded: each 1-σ is estimated from the few blocks it
//! describes, which inflates `z²` where the variance is right; see `clock_fit`); the offsets' errors are printed (the share of unit-samples with a
//! sawtooth wrap on the wrong side of them, beyond `T/(2U)`, and the RMS of the rest against
//! what the phases' 1-σ imply), the route the data chose per draw counted (and, for the
//! window patterns, each draw's margins: `timing::Margins`, joint, least beat and sign), and
//! a draw refused fails the check.
//!
//! The window patterns report their decisions' margins; a draw with one below
//! `timing::AMBIGUOUS` (a unit's beat, the joint decision between the starts, or the global
//! sign) is one the route itself calls ambiguous. Those draws are counted and listed, and the
//! bounds above are checked over the others (the statistics of all draws are printed too, not
//! bounded); a draw with a beat off by more than the resolution (one cycle over the record:
//! the route's distinct maxima are that far apart) that is not reported ambiguous fails the
//! check whatever its reported 1-σ, and with none the one-sided bound at probability 10⁻³ on
//! the rate of such a draw, `1 − 10^(−3/n)` over the `n` draws not reported ambiguous, is
//! printed. The other route reports no margins: there every draw counts. Only finite,
//! positive 1-σ enter the pools: a draw whose block phases' 1-σ are not estimated (infinite,
//! too few blocks) is listed and its block phases left out (they had emptied Satterthwaite's
//! `ν` and given a bound with a negative lower end), a beat 1-σ that is not a positive number
//! fails the check.

use anyhow::{Context, Result, bail};
use arrays::estimator::Tracker;
use arrays::selfcal::Process;
use arrays::sim::{self, ClockMotion, DYNAMIC_GROUPS, DynamicSummary, SelfCalMotion};

/// The standard normal quantile of a two-sided probability of 10⁻³.
const Z: f64 = sim::MC_Z;
/// The relative error allowed in the reported variances (χ²/ν within `1 ± TOL`).
const TOL: f64 = sim::MC_TOL;
/// `P(|z| ≤ 1)` of a standard normal.
const WITHIN: f64 = 0.682_689_5;

struct Args {
    draws: usize,
    seed: u64,
    samples: usize,
    selfcal: usize,
    selfcal_samples: usize,
    motion: SelfCalMotion,
    /// RMS angle of the simulated unit rotations, rad.
    unit_rotations: f64,
    fit_rotations: bool,
    process: Process,
    clocks: usize,
    clock_samples: usize,
    clock_route: Tracker,
    clock_motion: ClockMotion,
}

/// The arguments, for `--help` (the module doc has what each one does).
const USAGE: &str = "cargo xtask mc-array [--draws N] [--seed S] [--samples N] [--selfcal N] \
[--selfcal-samples N] [--white-jerk Q] [--rates exact|trapezoid] [--process jerk|snap] \
[--unit-rotations DEG] [--fit-rotations yes|no] [--clocks N] [--clock-samples N] \
[--clock-route auto|windows|differences] [--clock-motion violent|hand]\n\nMonte Carlo of the array's dynamic fit (--draws, \
default 200; 0 skips it), of the self-calibration (--selfcal draws) and of the clocks from the \
accelerometers alone (--clocks draws, estimated by the --clock-route: both routes with the \
better kept, the default, or the window patterns or the differenced rates alone, on the \
--clock-motion: violent, the default, or hand) on simulated \
MIMU4444BT-like arrays; exits non-zero when a statistic leaves its bound (xtask/src/mc_array.rs).";

fn parse(args: &[String]) -> Result<Args> {
    let (mut draws, mut seed, mut samples, mut selfcal) = (200usize, 1u64, 400usize, 0usize);
    let mut selfcal_samples = 500usize;
    let (mut clocks, mut clock_samples) = (0usize, 3000usize);
    let mut clock_route = Tracker::Auto;
    let mut clock_motion = ClockMotion::Violent;
    let mut motion = SelfCalMotion::Tumbling;
    let mut trapezoid = false;
    let mut process = arrays::selfcal::SelfCalOptions::default().process;
    let mut unit_rotations = 0.0;
    let mut fit_rotations = arrays::selfcal::SelfCalOptions::default().fit_unit_rotations;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let v = it.next().with_context(|| format!("{a} needs a value"))?;
        match a.as_str() {
            "--draws" => draws = v.parse().context("--draws")?,
            "--seed" => seed = v.parse().context("--seed")?,
            "--samples" => samples = v.parse().context("--samples")?,
            "--selfcal" => selfcal = v.parse().context("--selfcal")?,
            "--selfcal-samples" => selfcal_samples = v.parse().context("--selfcal-samples")?,
            "--clocks" => clocks = v.parse().context("--clocks")?,
            "--clock-samples" => clock_samples = v.parse().context("--clock-samples")?,
            "--white-jerk" => {
                let q: f64 = v.parse().context("--white-jerk")?;
                if !(q.is_finite() && q > 0.0) {
                    bail!("--white-jerk needs a positive jerk density, rad²/s⁵");
                }
                motion = SelfCalMotion::WhiteJerk(q);
            }
            "--process" => {
                process = match v.as_str() {
                    "jerk" => Process::WhiteJerk,
                    "snap" => Process::WhiteSnap,
                    _ => bail!("--process needs jerk or snap"),
                }
            }
            "--rates" => {
                trapezoid = match v.as_str() {
                    "exact" => false,
                    "trapezoid" => true,
                    _ => bail!("--rates needs exact or trapezoid"),
                }
            }
            "--unit-rotations" => {
                let d: f64 = v.parse().context("--unit-rotations")?;
                if !(d.is_finite() && (0.0..=10.0).contains(&d)) {
                    bail!("--unit-rotations needs an RMS angle in degrees, 0 to 10");
                }
                unit_rotations = d.to_radians();
            }
            "--clock-route" => {
                clock_route = match v.as_str() {
                    "auto" => Tracker::Auto,
                    "windows" => Tracker::Windows,
                    "differences" => Tracker::Differences,
                    _ => bail!("--clock-route needs auto, windows or differences"),
                }
            }
            "--clock-motion" => {
                clock_motion = match v.as_str() {
                    "violent" => ClockMotion::Violent,
                    "hand" => ClockMotion::Hand,
                    _ => bail!("--clock-motion needs violent or hand"),
                }
            }
            "--fit-rotations" => {
                fit_rotations = match v.as_str() {
                    "yes" => true,
                    "no" => false,
                    _ => bail!("--fit-rotations needs yes or no"),
                }
            }
            other => bail!(
                "unknown argument {other} (use --draws, --seed, --samples, --selfcal, \
                 --selfcal-samples, --white-jerk, --rates, --process, --unit-rotations, \
                 --fit-rotations, --clocks, --clock-samples, --clock-route, --clock-motion)"
            ),
        }
    }
    if (draws > 0 && draws < 20)
        || samples < 100
        || (selfcal > 0 && selfcal < 10)
        || !(100..=4000).contains(&selfcal_samples)
        || clock_samples < 1000
    {
        bail!(
            "need --draws 0 or ≥ 20 (the χ² bounds assume ν ≥ 20), --samples ≥ 100, \
             --selfcal 0 or ≥ 10, --selfcal-samples in 100 … 4000 (the fit uses at most 4000) \
             and --clock-samples ≥ 1000"
        );
    }
    if trapezoid {
        if motion != SelfCalMotion::Tumbling {
            bail!("--rates trapezoid is for the sines, not with --white-jerk");
        }
        motion = SelfCalMotion::TumblingTrapezoid;
    }
    Ok(Args {
        draws,
        seed,
        samples,
        selfcal,
        selfcal_samples,
        motion,
        unit_rotations,
        fit_rotations,
        process,
        clocks,
        clock_samples,
        clock_route,
        clock_motion,
    })
}

/// Prints one case and returns its failed checks.
fn report(mc: &DynamicSummary, samples: usize) -> Vec<String> {
    let counted = mc.draws - mc.flagged.len() - mc.failed.len();
    println!(
        "\n## {} draws from seed {}, {} samples each, clocks {}: {counted} counted",
        mc.draws,
        mc.seed,
        samples,
        if mc.clocks {
            "simulated and given"
        } else {
            "none"
        }
    );
    println!(
        "\n| group | mean z² | within 1σ (bound) | χ²/ν | ν | bound of χ²/ν | largest abs(z) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut bad = Vec::new();
    // A 1-σ off by TOL/2 moves the share by 2φ(1)·TOL/2 (φ(1) = 0.242).
    let half = 2.0 * 0.242 * TOL / 2.0 + Z * (WITHIN * (1.0 - WITHIN) / counted as f64).sqrt();
    for (name, g) in DYNAMIC_GROUPS.iter().zip(&mc.groups) {
        let r = g.chi2 / g.dof.max(1) as f64;
        let (lo, hi) = sim::chi2_ratio_bounds(g.dof);
        println!(
            "| {name} | {:.3} | {:.1} % ({:.1}–{:.1} %) | {r:.3} | {} | {lo:.3}–{hi:.3} | {:.2} |",
            g.mean_z2,
            100.0 * g.within,
            100.0 * (WITHIN - half),
            100.0 * (WITHIN + half),
            g.dof,
            g.max_z
        );
        if !(lo..=hi).contains(&r) {
            bad.push(format!("{name}: χ²/ν {r:.3} outside [{lo:.3}, {hi:.3}]"));
        }
        if (g.within - WITHIN).abs() > half {
            bad.push(format!(
                "{name}: {:.1} % within 1σ, outside {:.1} ± {:.1} %",
                100.0 * g.within,
                100.0 * WITHIN,
                100.0 * half
            ));
        }
    }
    let r = mc.chi2.0 / mc.chi2.1.max(1) as f64;
    let (lo, hi) = sim::chi2_ratio_bounds(mc.chi2.1);
    println!(
        "| all (full covariance) | | | {r:.3} | {} | {lo:.3}–{hi:.3} | |",
        mc.chi2.1
    );
    if !(lo..=hi).contains(&r) {
        bad.push(format!("all: χ²/ν {r:.3} outside [{lo:.3}, {hi:.3}]"));
    }
    println!(
        "\nLargest χ² of one draw: {:.1} (seed {}; {} degrees of freedom).",
        mc.worst.0,
        mc.worst.1,
        mc.chi2.1 / counted.max(1)
    );
    println!(
        "Condition number of the normal matrix (correlation form): {:.3e} – {:.3e}.",
        mc.condition.0, mc.condition.1
    );
    println!(
        "Flagged as poorly determined (reported rotation 1-σ above 0.1°): {} {:?} (at most {}).",
        mc.flagged.len(),
        mc.flagged,
        1 + mc.draws / 50
    );
    if mc.flagged.len() > 1 + mc.draws / 50 {
        bad.push(format!("{} draws flagged", mc.flagged.len()));
    }
    for (s, e) in &mc.failed {
        println!("Refused by the fit: seed {s}: {e}");
        bad.push(format!("seed {s} refused: {e}"));
    }
    bad
}

/// Runs the Monte Carlo with its command-line arguments.
pub fn run(args: &[String]) -> Result<()> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return Ok(());
    }
    let Args {
        draws,
        seed,
        samples,
        selfcal,
        selfcal_samples,
        motion,
        unit_rotations,
        fit_rotations,
        process,
        clocks,
        clock_samples,
        clock_route,
        clock_motion,
    } = parse(args)?;
    println!(
        "# Monte Carlo of the dynamic fit (arrays::dynamic) on simulated MIMU4444BT-like arrays"
    );
    let mut bad = Vec::new();
    for clocks in [false, true].into_iter().filter(|_| draws > 0) {
        let mc = sim::dynamic_monte_carlo(seed, draws, samples, clocks);
        for b in report(&mc, samples) {
            bad.push(format!("clocks {clocks}: {b}"));
        }
    }
    if selfcal > 0 {
        bad.extend(self_calibration(
            seed,
            selfcal,
            selfcal_samples,
            motion,
            unit_rotations,
            fit_rotations,
            process,
        ));
    }
    if clocks > 0 {
        bad.extend(clock_fit(
            seed,
            clocks,
            clock_samples,
            clock_route,
            clock_motion,
        ));
    }
    if bad.is_empty() {
        println!("\nAll statistics within their bounds.");
        Ok(())
    } else {
        bail!(
            "the reported 1-σ do not describe the scatter:\n  {}",
            bad.join("\n  ")
        )
    }
}

/// Pooled χ² and z's of one parameter group of the self-calibration's Monte Carlo.
#[derive(Default)]
struct Pool {
    chi2: f64,
    nu: usize,
    z2: f64,
    within: usize,
    nz: usize,
}

impl Pool {
    fn add(&mut self, chi2: (f64, usize), z: &[f64]) {
        self.chi2 += chi2.0;
        self.nu += chi2.1;
        for v in z {
            self.z2 += v * v;
            self.within += usize::from(v.abs() <= 1.0);
            self.nz += 1;
        }
    }

    /// Prints the group's row and returns its failed checks.
    fn report(&self, name: &str, counted: usize) -> Vec<String> {
        let r = self.chi2 / self.nu.max(1) as f64;
        let (lo, hi) = sim::chi2_ratio_bounds(self.nu);
        let share = self.within as f64 / self.nz.max(1) as f64;
        let half =
            2.0 * 0.242 * TOL / 2.0 + Z * (WITHIN * (1.0 - WITHIN) / counted.max(1) as f64).sqrt();
        println!(
            "| {name} | {:.3} | {:.1} % ({:.1}–{:.1} %) | {r:.3} | {} | {lo:.3}–{hi:.3} |",
            self.z2 / self.nz.max(1) as f64,
            100.0 * share,
            100.0 * (WITHIN - half),
            100.0 * (WITHIN + half),
            self.nu
        );
        let mut bad = Vec::new();
        if !(lo..=hi).contains(&r) {
            bad.push(format!(
                "self-calibration {name}: χ²/ν {r:.3} outside [{lo:.3}, {hi:.3}]"
            ));
        }
        if (share - WITHIN).abs() > half {
            bad.push(format!(
                "self-calibration {name}: {:.1} % within 1σ",
                100.0 * share
            ));
        }
        bad
    }
}

/// The self-calibration's Monte Carlo (`arrays::selfcal`, `sim::selfcal_draw`: no clocks,
/// `samples` at 200 Hz, the units' axes rotated by `unit_rotations` RMS, rad): the pooled χ² of
/// the 21 gauge-free position errors per draw with the reported covariance (and of the 21
/// unit rotations', when `fit_rotations`), bounded as the dynamic fit's; the share within
/// 1σ; the scale's z.
fn self_calibration(
    seed: u64,
    draws: usize,
    samples: usize,
    motion: SelfCalMotion,
    unit_rotations: f64,
    fit_rotations: bool,
    process: Process,
) -> Vec<String> {
    let mut bad = Vec::new();
    let (mut positions, mut rotations) = (Pool::default(), Pool::default());
    let (mut scale1, mut scale2, mut lam, mut counted) = (0.0, 0.0, 0.0, 0usize);
    let (mut pos_sd, mut rot_sd) = (0.0, 0.0);
    let (mut scale_err, mut scale_sd2) = (0.0, 0.0);
    let opts = arrays::selfcal::SelfCalOptions {
        fit_unit_rotations: fit_rotations,
        process,
        ..arrays::selfcal::SelfCalOptions::default()
    };
    for d in 0..draws as u64 {
        let s = seed.wrapping_add(d);
        match sim::selfcal_draw(s, samples, 0.005, motion, unit_rotations, &opts) {
            Ok(x) => {
                positions.add(x.chi2, &x.z);
                rotations.add(x.rotation_chi2, &x.rotation_z);
                scale1 += x.scale_z();
                scale2 += x.scale_z() * x.scale_z();
                scale_err += x.scale_error.0;
                scale_sd2 += x.scale_error.1 * x.scale_error.1;
                lam += x.variance_factor;
                pos_sd += x.position_sigma * x.position_sigma;
                rot_sd += x.rotation_sigma * x.rotation_sigma;
                counted += 1;
                eprintln!(
                    "self-calibration seed {s}: χ² {:.1} ({}), rotations χ² {:.1} ({}), scale z \
                     {:+.2} (error {:+.2e}, 1-σ {:.2e}), variance factor {:.3}, 1-σ RMS {:.2} µm, \
                     {:.4}°",
                    x.chi2.0,
                    x.chi2.1,
                    x.rotation_chi2.0,
                    x.rotation_chi2.1,
                    x.scale_z(),
                    x.scale_error.0,
                    x.scale_error.1,
                    x.variance_factor,
                    1e6 * x.position_sigma,
                    x.rotation_sigma.to_degrees()
                );
            }
            Err(e) => bad.push(format!("self-calibration seed {s} refused: {e}")),
        }
    }
    println!(
        "\n## Self-calibration without a reference (arrays::selfcal): {counted} of {draws} draws \
         from seed {seed}, {samples} samples at 200 Hz, no clocks, motion {motion:?}, unit rotations \
         {:.2}° RMS, {}, process {process:?}\n",
        unit_rotations.to_degrees(),
        if fit_rotations {
            "fitted"
        } else {
            "not fitted"
        }
    );
    println!("| group | mean z² | within 1σ (bound) | χ²/ν | ν | bound of χ²/ν |");
    println!("|---|---|---|---|---|---|");
    bad.extend(positions.report("positions", counted));
    if fit_rotations {
        bad.extend(rotations.report("unit rotations", counted));
    }
    let s2 = scale2 / counted.max(1) as f64;
    let (slo, shi) = sim::chi2_ratio_bounds(counted);
    println!("| scale (one per draw) | {s2:.3} | | {s2:.3} | {counted} | {slo:.3}–{shi:.3} |");
    // The scale's mean z: a bias shows there first (sampling 1-σ 1/√D).
    let s1 = scale1 / counted.max(1) as f64;
    let s1_bound = Z / (counted.max(1) as f64).sqrt();
    println!(
        "\nMean z of the scale {s1:+.3} (bound ±{s1_bound:.3}); mean variance factor {:.3} (1 \
         when the weights are the noise and the model fits); reported 1-σ, RMS over the draws \
         and components: positions {:.2} µm, unit rotations {:.4}°; the scale's mean error \
         {:+.2e}, its reported 1-σ RMS {:.2e}.",
        lam / counted.max(1) as f64,
        1e6 * (pos_sd / counted.max(1) as f64).sqrt(),
        (rot_sd / counted.max(1) as f64).sqrt().to_degrees(),
        scale_err / counted.max(1) as f64,
        (scale_sd2 / counted.max(1) as f64).sqrt()
    );
    if s1.abs() > s1_bound {
        bad.push(format!(
            "self-calibration: the scale's mean z {s1:+.3} beyond ±{s1_bound:.3} (a bias)"
        ));
    }
    if !(slo..=shi).contains(&s2) {
        bad.push(format!(
            "self-calibration: scale mean z² {s2:.3} outside [{slo:.3}, {shi:.3}]"
        ));
    }
    bad
}

/// The errors of a set of clock draws against their reported 1-σ, pooled (module doc).
#[derive(Default)]
struct ClockPool {
    draws: usize,
    beat_z: Vec<f64>,
    phase_z: Vec<f64>,
    /// Σe², Σσ², Σσ⁴ of the beats and of the block phases.
    beat_variance: (f64, f64, f64),
    variance: (f64, f64, f64),
    /// The offsets' errors within `T/(2U)`, the count beyond, the count of all.
    core: Vec<f64>,
    far: usize,
    total: usize,
    /// Σ of the offset variance the phases' 1-σ imply, and the count.
    predicted: (f64, usize),
    /// Draws whose block phases' 1-σ are not estimated (infinite: too few blocks), left out
    /// of the block phases' pool; draws with a beat 1-σ that is not a positive number.
    phases_unestimated: Vec<u64>,
    beats_unestimated: Vec<u64>,
}

impl ClockPool {
    fn add(&mut self, draw: &sim::ClockDraw) {
        self.draws += 1;
        let fit = &draw.fit;
        for u in 0..draw.truth.len() {
            let e = fit.clocks[u].beat - draw.truth[u].beat;
            let sg = fit.beat_sigma[u];
            if !(sg.is_finite() && sg > 0.0) {
                if !self.beats_unestimated.contains(&draw.seed) {
                    self.beats_unestimated.push(draw.seed);
                }
                continue;
            }
            self.beat_variance.0 += e * e;
            self.beat_variance.1 += sg * sg;
            self.beat_variance.2 += sg.powi(4);
            self.beat_z.push(e / sg);
        }
        if draw.phase_sigma.iter().all(|s| s.is_finite() && *s > 0.0) {
            for (u, e) in draw.phase_error.iter().enumerate() {
                let sg = draw.phase_sigma[u];
                for x in e {
                    self.phase_z.push(x / sg);
                    self.variance.0 += x * x;
                    self.variance.1 += sg * sg;
                    self.variance.2 += sg.powi(4);
                }
            }
            // δ_u = T(f̄ − f_u): its error from phase errors e_v of 1-σ σ_v, independent, is
            // T(ē − e_u), of variance T²(σ_u²(1 − 2/U) + Σσ_v²/U²).
            let period = fit.clocks[0].period;
            let nu = draw.phase_sigma.len() as f64;
            let sum2: f64 = draw.phase_sigma.iter().map(|x| x * x).sum();
            for sg in &draw.phase_sigma {
                self.predicted.0 +=
                    period * period * (sg * sg * (1.0 - 2.0 / nu) + sum2 / (nu * nu));
                self.predicted.1 += 1;
            }
        } else {
            self.phases_unestimated.push(draw.seed);
        }
        let limit = fit.clocks[0].period / (2.0 * draw.truth.len() as f64);
        for e in draw.offset_error.iter().flatten() {
            self.total += 1;
            if e.abs() > limit {
                self.far += 1;
            } else {
                self.core.push(*e);
            }
        }
    }

    /// Prints the pool's statistics; with `bounded`, returns the failed checks (prefixed
    /// `name`), else none.
    fn report(&mut self, name: &str, bounded: bool) -> Vec<String> {
        let mean_z2 = |v: &[f64]| v.iter().map(|z| z * z).sum::<f64>() / v.len().max(1) as f64;
        let within =
            |v: &[f64]| v.iter().filter(|z| z.abs() <= 1.0).count() as f64 / v.len().max(1) as f64;
        self.core.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
        let predicted = if self.predicted.1 > 0 {
            (self.predicted.0 / self.predicted.1 as f64).sqrt()
        } else {
            f64::NAN
        };
        let rms =
            (self.core.iter().map(|e| e * e).sum::<f64>() / self.core.len().max(1) as f64).sqrt();
        println!(
            "{name}: {} draws{}\n  beats: {} z, mean z² {:.3}, within 1σ {:.3}\n  block phases: {} \
             z, mean z² {:.3}, within 1σ {:.3}{}{}\n  offsets: {} of {} unit-samples ({:.4} %) \
             beyond T/(2U) (a wrap on the wrong side of a sample); the rest RMS {:.2} µs (the \
             phases' 1-σ imply {:.2} µs), median abs(error) {:.2} µs",
            self.draws,
            if bounded {
                ", bounded"
            } else {
                ", not bounded"
            },
            self.beat_z.len(),
            mean_z2(&self.beat_z),
            within(&self.beat_z),
            self.phase_z.len(),
            mean_z2(&self.phase_z),
            within(&self.phase_z),
            if self.phases_unestimated.is_empty() {
                String::new()
            } else {
                format!(
                    "; not pooled: the draws {:?}, whose phases' 1-σ are not estimated \
                     (infinite: too few phase blocks)",
                    self.phases_unestimated
                )
            },
            if self.beats_unestimated.is_empty() {
                String::new()
            } else {
                format!(
                    "; draws with a beat 1-σ not a positive number (those beats not pooled): {:?}",
                    self.beats_unestimated
                )
            },
            self.far,
            self.total,
            100.0 * self.far as f64 / self.total.max(1) as f64,
            rms * 1e6,
            predicted * 1e6,
            self.core
                .get(self.core.len() / 2)
                .map_or(f64::NAN, |e| e.abs() * 1e6),
        );
        let mut bad = Vec::new();
        if bounded && !self.beats_unestimated.is_empty() {
            bad.push(format!(
                "{name}: draws {:?} report a beat 1-σ that is not a positive number",
                self.beats_unestimated
            ));
        }
        // Both 1-σ are estimated from the track they describe, each unit's from its own blocks
        // (about 24 on 3000 samples, 11 on 1500): estimates with few degrees of freedom that
        // share their data with the errors, so `z²` is inflated even where the variance is
        // right (under the trackers' own model 1.12 for the block phases of 24 blocks, 1.16
        // and 1.42 for the beats of 23 and 11: `calibrate::tests::
        // the_block_phase_variance_is_unbiased_and_its_z_inflated`,
        // `the_beat_variance_is_unbiased_for_few_blocks`). What is bounded is the ratio of the
        // mean squared error to the mean reported variance (1 when the reported variance is
        // unbiased). Its sum of squared errors of unequal variances is bounded as a χ² with
        // Satterthwaite's degrees of freedom `(Σσ²)²/Σσ⁴` (a unit with a large 1-σ weighs
        // more; at equal 1-σ it is one per error): for the beats one error per unit and
        // draw, for the block phases half of that (neighbouring blocks share half their
        // samples, blocks two apart none). Only finite, positive 1-σ enter (above), so `ν` is
        // a count; with none it is 0 and there is nothing to bound.
        let ratio = self.variance.0 / self.variance.1;
        let beat_ratio = self.beat_variance.0 / self.beat_variance.1;
        for (what, m, z, nu) in [
            (
                "beats' variance ratio",
                beat_ratio,
                &self.beat_z,
                sim::satterthwaite_dof(self.beat_variance.1, self.beat_variance.2),
            ),
            (
                "block phases' variance ratio",
                ratio,
                &self.phase_z,
                sim::satterthwaite_dof(self.variance.1, self.variance.2) / 2,
            ),
        ] {
            if nu == 0 {
                println!("  {what}: no 1-σ to pool (ν = 0)");
                if bounded {
                    bad.push(format!("{name}: {what}: no 1-σ to pool"));
                }
                continue;
            }
            let (lo, hi) = sim::chi2_ratio_bounds(nu);
            println!("  {what} {m:.3} in [{lo:.3}, {hi:.3}] (ν = {nu})");
            if bounded && !(lo..=hi).contains(&m) {
                bad.push(format!("{name}: {what} {m:.3} outside [{lo:.3}, {hi:.3}]"));
            }
            let w = within(z);
            let spread = 0.024 + Z * (WITHIN * (1.0 - WITHIN) / self.draws.max(1) as f64).sqrt();
            if bounded && (w - WITHIN).abs() > spread {
                bad.push(format!(
                    "{name}: {what} share within 1σ {w:.3} outside {WITHIN:.3} ± {spread:.3}"
                ));
            }
        }
        bad
    }
}

/// The one-sided upper bound at probability 10⁻³ on the rate of an event seen `0` times in
/// `n` independent trials: `1 − 10^(−3/n)` (about `6.9/n`).
fn zero_count_bound(n: usize) -> f64 {
    1.0 - 10f64.powf(-3.0 / n.max(1) as f64)
}

/// The clocks' Monte Carlo (`sim::clock_draw` with the clock route `route`, module doc): per
/// draw the beats' z, the block phases' z, the offsets' error, whether the route reported a
/// decision ambiguous (`timing::Margins`) and whether a beat is wrong (off by more than the
/// resolution of one cycle over the record); pooled over the draws not reported ambiguous,
/// the bounds, and no wrong draw among them.
fn clock_fit(
    seed: u64,
    draws: usize,
    samples: usize,
    route: Tracker,
    motion: ClockMotion,
) -> Vec<String> {
    println!(
        "\n## the clocks from the accelerometers alone: {draws} draws from seed {seed}, {samples} \
         samples at 62.5 Hz of the {motion:?} motion (the calibrate-array stage, default options \
         but the clock route: {})",
        route.name()
    );
    let mut routes = std::collections::BTreeMap::<String, usize>::new();
    let mut failed = Vec::new();
    let (mut all, mut clear) = (ClockPool::default(), ClockPool::default());
    let (mut flagged, mut wrong, mut wrong_clear) = (Vec::new(), Vec::new(), Vec::new());
    // The draws in parallel (each is deterministic in its seed), reported in seed order.
    let results: Vec<(u64, Result<sim::ClockDraw, arrays::ArrayError>)> = {
        use rayon::prelude::*;
        (0..draws as u64)
            .into_par_iter()
            .map(|d| (seed + d, sim::clock_draw(seed + d, samples, route, motion)))
            .collect()
    };
    for (s, result) in results {
        let draw = match result {
            Ok(x) => x,
            Err(e) => {
                println!("seed {s}: refused: {e}");
                failed.push(s);
                continue;
            }
        };
        *routes.entry(draw.route.clone()).or_default() += 1;
        let fit = &draw.fit;
        let bz: Vec<f64> = (0..draw.truth.len())
            .map(|u| (fit.clocks[u].beat - draw.truth[u].beat) / fit.beat_sigma[u])
            .collect();
        let mut pz2 = 0.0;
        let mut pn = 0usize;
        for (u, e) in draw.phase_error.iter().enumerate() {
            for x in e {
                pz2 += (x / draw.phase_sigma[u]).powi(2);
                pn += 1;
            }
        }
        let period = fit.clocks[0].period;
        let limit = period / (2.0 * draw.truth.len() as f64);
        let draw_far = draw
            .offset_error
            .iter()
            .flatten()
            .filter(|e| e.abs() > limit)
            .count();
        // A beat off by more than one cycle over the record (the resolution; the route's
        // distinct maxima are that far apart) is a wrong beat, whatever its reported 1-σ.
        let off = (0..draw.truth.len())
            .filter(|&u| (fit.clocks[u].beat - draw.truth[u].beat).abs() > 1.0 / samples as f64)
            .count();
        // The route's own margins (window patterns only): whether it reported its decisions
        // ambiguous.
        let ambiguous = fit
            .margin
            .as_ref()
            .is_some_and(|m| !m.ambiguous_units().is_empty() || m.ambiguous_sign());
        let margins = fit.margin.as_ref().map_or(String::new(), |m| {
            let least = m.beat.iter().copied().fold(f64::INFINITY, f64::min);
            format!(
                "; margins: joint {:.2}, least beat {least:.2}, sign {:.2}{}",
                m.joint,
                m.sign,
                if ambiguous { " (ambiguous)" } else { "" }
            )
        });
        // The draw's own sums (Σe², Σσ², Σσ⁴ of the beats and of the block phases), so that
        // runs over disjoint seeds can be pooled afterwards.
        let mut own = ClockPool::default();
        own.add(&draw);
        println!(
            "seed {s}: {}; beat z {:.2?}; block phases mean z² {:.2}; offsets beyond T/2U \
             {draw_far}; beats off by more than the resolution {off}{margins}; sums: beats \
             {:e} {:e} {:e}, block phases {:e} {:e} {:e}",
            draw.route,
            bz,
            pz2 / pn.max(1) as f64,
            own.beat_variance.0,
            own.beat_variance.1,
            own.beat_variance.2,
            own.variance.0,
            own.variance.1,
            own.variance.2
        );
        all.add(&draw);
        if ambiguous {
            flagged.push(s);
        } else {
            clear.add(&draw);
        }
        if off > 0 {
            wrong.push(s);
            if !ambiguous {
                wrong_clear.push(s);
            }
        }
    }
    println!("routes: {routes:?}");
    let counted = draws - failed.len();
    let unflagged = counted - flagged.len();
    println!(
        "reported ambiguous (a margin below {}): {} of {counted} draws {flagged:?}; with a beat \
         off by more than the resolution: {} {wrong:?}, of them not reported ambiguous: {} \
         {wrong_clear:?}",
        arrays::timing::AMBIGUOUS,
        flagged.len(),
        wrong.len(),
        wrong_clear.len()
    );
    if wrong_clear.is_empty() {
        println!(
            "  no wrong draw among the {unflagged} not reported ambiguous: the rate of a wrong \
             draw the route does not report is below {:.4} (one-sided, probability 10⁻³)",
            zero_count_bound(unflagged)
        );
    }
    let mut bad = Vec::new();
    if !failed.is_empty() {
        bad.push(format!("clocks: draws {failed:?} refused"));
    }
    if !wrong_clear.is_empty() {
        bad.push(format!(
            "clocks: draws {wrong_clear:?} have a wrong beat and were not reported ambiguous"
        ));
    }
    all.report("all draws", false);
    bad.extend(clear.report("the draws not reported ambiguous", true));
    bad
}
