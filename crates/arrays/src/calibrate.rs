//! The array calibration of a record: still intervals → per-axis gains and biases (module
//! `statics`) → the units' clocks from the accelerometers alone (module `timing`) → with a
//! rate reference, the units' positions and rotations, the reference's rotation and a common
//! delay from the moving part (module `dynamic`, with the clocks' offsets as nuisances), every
//! parameter with its 1-σ, and a held-out check.

use kinematics::{Layout, Sensor, Vec3};

use crate::ArrayError;
use crate::dynamic::{DynamicFit, DynamicOptions, apply_dynamic, fit_dynamic};
use crate::estimator::{RecordOptions, Timing, Tracker, reconstruct_record};
use crate::evaluate::{EvalOptions, Evaluation, Reference, evaluate};
use crate::layout::ArrayLayout;
use crate::selfcal::{SelfCalFit, SelfCalOptions, self_calibration};
use crate::statics::{StaticFit, StillOptions, static_fit, still_intervals};
use crate::timing::ClockFit;

/// Options of [`calibrate_array`].
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrateOptions {
    /// Calibrate on samples before this time (s); the rest is held out.
    pub until: Option<f64>,
    /// Local gravity, m/s².
    pub gravity: f64,
    /// Still-interval thresholds.
    pub still: StillOptions,
    /// Estimate the units' clocks.
    pub timing: bool,
    /// Starting clock period, s.
    pub nominal_period: f64,
    /// Gap between the calibration part and the held-out part, s.
    pub gap: f64,
    /// Fit positions, the reference's rotation and delay from the moving part (needs a
    /// reference).
    pub dynamic: bool,
    /// Options of the dynamic fit. Its unit rotations are left out, with a note, when a unit
    /// has no two non-parallel axes ([`crate::dynamic::unit_without_rotation`]).
    pub dynamic_options: DynamicOptions,
    /// Fit the unit rotations (when [`DynamicOptions::fit_unit_rotations`]) also in the first
    /// dynamic fit, whose layout the clocks are estimated on; otherwise only in the last one.
    pub rotations_before_clocks: bool,
    /// The route that estimates the clocks ([`clocks_of_record`]): the window patterns of
    /// module `timing`, the least squares with differenced rates of module `clocks`, or both
    /// with the better fit kept (the default, [`Tracker::Auto`]).
    pub clock_route: Tracker,
    /// Fit the clocks' period instead of keeping `nominal_period` (both routes: until
    /// 2026-12-24 the differenced rates always fitted it, whatever this said). Off by default,
    /// and biased: on the simulated clocked records of the tests the window patterns' fitted
    /// period is 0.83–0.89 of the true one even with the true clocks, because the route holds
    /// `Ω` and `Ω̇` at the no-timing solution, which has absorbed part of the offsets' effect
    /// (module `timing`, test `the_period_is_the_minimum_of_the_direct_cost`); its 1-σ does not
    /// include that. The differenced rates' closed form is within 3 % there
    /// (`clocks::estimate_clocks_ls`).
    pub fit_period: bool,
    /// Without a reference, fit the units' positions from the accelerometers alone (module
    /// `selfcal`, on the moving part after the last still pose) before the clocks.
    pub self_calibrate: bool,
    /// Options of the self-calibration.
    pub selfcal_options: SelfCalOptions,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        Self {
            until: None,
            gravity: 9.80665,
            still: StillOptions::default(),
            timing: true,
            nominal_period: 1e-3,
            gap: 1.0,
            dynamic: true,
            dynamic_options: DynamicOptions::default(),
            rotations_before_clocks: false,
            clock_route: Tracker::Auto,
            fit_period: false,
            self_calibrate: false,
            selfcal_options: SelfCalOptions::default(),
        }
    }
}

/// One calibrated parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Sensor or unit name.
    pub owner: String,
    /// Parameter name.
    pub name: String,
    /// Value.
    pub value: f64,
    /// 1-σ.
    pub sigma: f64,
    /// Physical unit.
    pub unit: &'static str,
}

/// The result of [`calibrate_array`].
#[derive(Clone, Debug)]
pub struct ArrayCalibration {
    /// The calibrated layout.
    pub layout: ArrayLayout,
    /// The static fit.
    pub statics: StaticFit,
    /// Still intervals used, as times `[start, end)`.
    pub poses: Vec<(f64, f64)>,
    /// The same as sample indices `[start, end)`.
    pub still: Vec<(usize, usize)>,
    /// The clocks, when estimated.
    pub clocks: Option<ClockFit>,
    /// The dynamic fit, when done.
    pub dynamic: Option<DynamicFit>,
    /// The self-calibration of the positions (no reference), when done.
    pub selfcal: Option<SelfCalFit>,
    /// Every parameter with its 1-σ.
    pub params: Vec<Param>,
    /// Held-out evaluation against the reference, when there is one and a held-out part.
    pub held_out: Option<Evaluation>,
    /// RMS static residual on the held-out still intervals (nominal, calibrated), m/s².
    pub held_out_static: Option<(f64, f64)>,
    /// What the user should know, one sentence a line.
    pub notes: Vec<String>,
}

fn pose_means(rows: &[Vec<f64>], iv: &[(usize, usize)]) -> Vec<Vec<f64>> {
    iv.iter()
        .map(|&(a, b)| {
            let m = rows[0].len();
            (0..m)
                .map(|j| rows[a..b].iter().map(|r| r[j]).sum::<f64>() / (b - a) as f64)
                .collect()
        })
        .collect()
}

/// The layout with the fitted gain rows and biases (positions and units unchanged).
pub fn apply_static(a: &ArrayLayout, fit: &StaticFit) -> Result<ArrayLayout, ArrayError> {
    let sensors: Vec<Sensor> = a
        .layout
        .sensors()
        .iter()
        .enumerate()
        .map(|(j, s)| {
            let g = fit.gain[j];
            Sensor::with_errors(s.name(), s.position(), g, fit.bias[j], g.norm())
                .map_err(|e| ArrayError::Degenerate(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let mut out = a.clone();
    out.layout = Layout::new(sensors).map_err(|e| ArrayError::Degenerate(e.to_string()))?;
    Ok(out)
}

/// Calibrates the array of `a` on the record `t`, `rows` (with a reference rate when given;
/// it is used only to detect still intervals and for the held-out check).
pub fn calibrate_array(
    a: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    reference: Option<&Reference>,
    opts: &CalibrateOptions,
) -> Result<ArrayCalibration, ArrayError> {
    let n = t.len();
    let end = opts.until.map_or(n, |u| t.partition_point(|&x| x < u));
    if end < 100 {
        return Err(ArrayError::Input(format!(
            "{end} samples before --until: too few to calibrate"
        )));
    }
    let rate: Option<Vec<f64>> = reference.map(|r| {
        t.iter()
            .map(|&x| {
                let k = r.t.partition_point(|&y| y < x).min(r.t.len() - 1);
                r.rate[k].norm()
            })
            .collect()
    });
    let mut notes = Vec::new();
    let iv = still_intervals(
        &t[..end],
        &rows[..end],
        rate.as_deref().map(|r| &r[..end]),
        &opts.still,
    );
    notes.push(format!(
        "{} still intervals before t = {:.1} s",
        iv.len(),
        t[end - 1]
    ));
    let nominal: Vec<Vec3> = a.layout.sensors().iter().map(|s| s.direction()).collect();
    let statics = static_fit(&nominal, &pose_means(rows, &iv), opts.gravity)?;
    notes.push(format!(
        "static fit on {} poses: residual {:.4} m/s² RMS (nominal {:.4})",
        iv.len(),
        statics.rms_fitted,
        statics.rms_nominal
    ));
    if statics.unidentified > 0 {
        notes.push(format!(
            "static fit: the {} poses leave {} combination(s) of all the gains and biases \
             undetermined (9 orientations on no common quadric are needed: module statics), \
             so the gains and biases are one of a family that fits equally well and their \
             1-σ are reported infinite; hold the array still in more orientations",
            iv.len(),
            statics.unidentified
        ));
    }
    let mut layout = apply_static(a, &statics)?;
    let mut params = Vec::new();
    for (j, s) in a.layout.sensors().iter().enumerate() {
        for (c, axis) in ["gain_x", "gain_y", "gain_z"].iter().enumerate() {
            params.push(Param {
                owner: s.name().into(),
                name: (*axis).into(),
                value: statics.gain[j][c],
                sigma: statics.gain_sigma[j][c],
                unit: "1",
            });
        }
        params.push(Param {
            owner: s.name().into(),
            name: "bias".into(),
            value: statics.bias[j],
            sigma: statics.bias_sigma[j],
            unit: "m/s²",
        });
    }
    let moving = reference.map_or(0, |r| moving_samples(&t[..end], r, &iv).len());
    let dynamic_ok = opts.dynamic && moving >= DYNAMIC_MIN_SAMPLES;
    let mut dynamic_options = opts.dynamic_options;
    if dynamic_ok
        && dynamic_options.fit_unit_rotations
        && let Some(name) = crate::dynamic::unit_without_rotation(a)
    {
        notes.push(format!(
            "no unit rotations in the dynamic fit: unit '{name}' has no two axes 0.1 rad apart"
        ));
        dynamic_options.fit_unit_rotations = false;
    }
    // The clocks are estimated on the layout with the positions of a first dynamic fit
    // (without offsets): a position error leaves a misfit that grows with the motion like
    // the timing signal, and the window patterns would absorb it.
    let mut selfcal = None;
    let clock_layout = match reference {
        Some(r) if opts.timing && dynamic_ok => {
            dynamic_calibration(
                &layout,
                &t[..end],
                &rows[..end],
                r,
                &iv,
                None,
                &DynamicOptions {
                    fit_unit_rotations: dynamic_options.fit_unit_rotations
                        && opts.rotations_before_clocks,
                    ..dynamic_options
                },
            )?
            .0
        }
        None if opts.self_calibrate => {
            let mut selfcal_options = opts.selfcal_options;
            if selfcal_options.fit_unit_rotations
                && let Some(name) = crate::dynamic::unit_without_rotation(a)
            {
                notes.push(format!(
                    "no unit rotations in the self-calibration: unit '{name}' has no two axes \
                     0.1 rad apart"
                ));
                selfcal_options.fit_unit_rotations = false;
            }
            let (lay, fit) =
                self_calibration(&layout, &t[..end], &rows[..end], &iv, &selfcal_options)?;
            let rms = |v: &[Vec3]| {
                (v.iter().map(Vec3::norm_squared).sum::<f64>() / v.len().max(1) as f64).sqrt()
            };
            notes.push(format!(
                "self-calibration of the positions{} on {} moving samples (no reference): \
                 −log L per sample {:.2} → {:.2}, scale {:.4} ± {:.4}, {} density {:.3e} \
                 {}, variance factor {:.2}",
                if selfcal_options.fit_unit_rotations {
                    format!(
                        " and unit rotations (RMS {:.3}°)",
                        rms(&fit.unit_rotation).to_degrees()
                    )
                } else {
                    String::new()
                },
                fit.samples,
                fit.cost.0,
                fit.cost.1,
                fit.scale.0,
                fit.scale.1,
                fit.process.density_name().0,
                fit.density,
                fit.process.density_name().1,
                fit.variance_factor
            ));
            push_positions(&mut params, &lay, &fit.shift, &fit.shift_sigma);
            if selfcal_options.fit_unit_rotations {
                push_rotations(
                    &mut params,
                    &lay,
                    &fit.unit_rotation,
                    &fit.unit_rotation_sigma,
                );
            }
            layout = lay.clone();
            selfcal = Some(fit);
            lay
        }
        _ => layout.clone(),
    };
    let mut clocks = None;
    if opts.timing {
        let dyn_from = iv.last().map_or(0, |&(_, b)| b).min(end);
        // The moving part only: the beat grid's step is a quarter cycle over the span, and
        // the still poses carry no timing signal.
        let from = if end - dyn_from >= 500 { dyn_from } else { 0 };
        let (fit, choice) = clocks_of_record(&clock_layout, &t[..end], &rows[..end], from, opts)?;
        let period = if opts.fit_period {
            format!(
                "{:.4} ms ± {:.4}",
                fit.clocks[0].period * 1e3,
                fit.period_sigma * 1e3
            )
        } else {
            format!("{:.4} ms (held)", fit.clocks[0].period * 1e3)
        };
        notes.push(format!(
            "clocks from the accelerometers (on t = {:.1}–{:.1} s): period {period}, the route's \
             own cost per sample {:.2} → {:.2}",
            t[from],
            t[end - 1],
            fit.cost.0,
            fit.cost.1
        ));
        notes.extend(choice);
        if let Some(m) = &fit.margin {
            notes.push(clock_margins_note(m, &clock_layout.units()));
        }
        let blocks = fit.track.at.len();
        if blocks < MIN_PHASE_BLOCKS {
            notes.push(format!(
                "the clock phases' 1-σ are not estimated (written as inf): the moving part gives \
                 {blocks} phase block(s) a unit, and their scatter needs at least \
                 {MIN_PHASE_BLOCKS}"
            ));
        }
        let units = layout.units();
        for (k, (name, members)) in units.iter().enumerate() {
            let c = fit.clocks[k];
            for &j in members {
                layout.clock[j] = Some(c);
            }
            params.push(Param {
                owner: name.clone(),
                name: "clock_beat".into(),
                value: c.beat,
                sigma: fit.beat_sigma[k],
                unit: "cycles/sample",
            });
            params.push(Param {
                owner: name.clone(),
                name: "clock_phase".into(),
                value: c.phase,
                sigma: phase_sigma(&fit.track.phase[k]),
                unit: "cycles",
            });
        }
        params.push(Param {
            owner: "array".into(),
            name: "clock_period".into(),
            value: fit.clocks[0].period,
            sigma: fit.period_sigma,
            unit: "s",
        });
        clocks = Some(fit);
    }
    // Positions, reference rotation and delay from the moving part.
    let mut dynamic = None;
    if opts.dynamic && reference.is_some() && moving < DYNAMIC_MIN_SAMPLES {
        notes.push(format!(
            "no dynamic fit: {moving} moving samples before t = {:.1} s (at least \
             {DYNAMIC_MIN_SAMPLES} with |Ω_ref| > {DYNAMIC_MIN_RATE} rad/s); positions nominal",
            t[end - 1]
        ));
    }
    if dynamic_ok && let Some(r) = reference {
        let offsets = clocks.as_ref().map(|c| {
            let index = crate::estimator::host_index(&t[..end]);
            index
                .iter()
                .map(|&k| crate::timing::offsets_at(&c.clocks, |u, x| c.track.phase(u, x), k))
                .collect::<Vec<Vec<f64>>>()
        });
        let (lay, fit) = dynamic_calibration(
            &layout,
            &t[..end],
            &rows[..end],
            r,
            &iv,
            offsets.as_deref(),
            &dynamic_options,
        )?;
        notes.push(format!(
            "dynamic fit on {} moving samples{}: cost per sample {:.1} → {:.1}, {} of them \
             down-weighted (Huber); reference rotation {:.3}° and delay {:.3} ms",
            fit.samples,
            if offsets.is_some() {
                " with the clocks' offsets"
            } else {
                ""
            },
            fit.cost.0,
            fit.cost.1,
            fit.downweighted,
            fit.rotation.norm().to_degrees(),
            fit.delay * 1e3
        ));
        if dynamic_options.fit_unit_rotations {
            let rms = (fit
                .unit_rotation
                .iter()
                .map(Vec3::norm_squared)
                .sum::<f64>()
                / fit.unit_rotation.len() as f64)
                .sqrt();
            notes.push(format!(
                "unit rotations (mean zero): RMS {:.3}°, largest {:.3}°; condition of the \
                 normal matrix {:.3e}",
                rms.to_degrees(),
                fit.unit_rotation
                    .iter()
                    .map(Vec3::norm)
                    .fold(0.0, f64::max)
                    .to_degrees(),
                fit.condition
            ));
        }
        push_positions(&mut params, &layout, &fit.shift, &fit.shift_sigma);
        if dynamic_options.fit_unit_rotations {
            push_rotations(
                &mut params,
                &layout,
                &fit.unit_rotation,
                &fit.unit_rotation_sigma,
            );
        }
        for (c, axis) in ["rotation_x", "rotation_y", "rotation_z"]
            .iter()
            .enumerate()
        {
            params.push(Param {
                owner: "reference".into(),
                name: (*axis).into(),
                value: fit.rotation[c],
                sigma: fit.rotation_sigma[c],
                unit: "rad",
            });
        }
        params.push(Param {
            owner: "reference".into(),
            name: "delay".into(),
            value: fit.delay,
            sigma: fit.delay_sigma,
            unit: "s",
        });
        layout = lay;
        dynamic = Some(fit);
    }
    // Held-out check.
    let mut held_out = None;
    let mut held_out_static = None;
    if end < n {
        let from = t[end - 1] + opts.gap;
        let k0 = t.partition_point(|&x| x < from);
        if n - k0 > 100 {
            let iv_h = still_intervals(
                &t[k0..],
                &rows[k0..],
                rate.as_deref().map(|r| &r[k0..]),
                &opts.still,
            );
            if !iv_h.is_empty() {
                let iv_h: Vec<(usize, usize)> =
                    iv_h.iter().map(|&(x, y)| (x + k0, y + k0)).collect();
                let means = pose_means(rows, &iv_h);
                let rms = |lay: &Layout| -> f64 {
                    // At rest every axis reads s_j·f (calibrated): f by least squares.
                    let mut s = 0.0;
                    for m in &means {
                        let p: Vec<f64> = lay
                            .sensors()
                            .iter()
                            .zip(m)
                            .map(|(x, y)| (y - x.bias()) / x.scale())
                            .collect();
                        let mut ata = kinematics::Mat3::zeros();
                        let mut atb = Vec3::zeros();
                        for (x, pj) in lay.sensors().iter().zip(&p) {
                            let d = x.direction();
                            ata += d * d.transpose();
                            atb += d * *pj;
                        }
                        let f = ata.try_inverse().map_or(Vec3::zeros(), |i| i * atb);
                        s += lay
                            .sensors()
                            .iter()
                            .zip(&p)
                            .map(|(x, pj)| (pj - x.direction().dot(&f)).powi(2))
                            .sum::<f64>();
                    }
                    (s / (means.len() * lay.len()) as f64).sqrt()
                };
                held_out_static = Some((rms(&a.layout), rms(&layout.layout)));
            }
            if let Some(r) = reference {
                let timing = match &clocks {
                    Some(c) => Timing::Clocks(c.clocks.clone()),
                    None => Timing::None,
                };
                let rec = reconstruct_record(&layout, t, rows, &timing, &RecordOptions::default())?;
                let est: Vec<(f64, Vec3, Vec3)> = t
                    .iter()
                    .zip(&rec.motion)
                    .map(|(&x, m)| (x, m.ang_rate, m.ang_accel))
                    .collect();
                held_out = Some(evaluate(
                    &est,
                    r,
                    &EvalOptions {
                        from,
                        ..EvalOptions::default()
                    },
                    None,
                )?);
            }
        }
    }
    Ok(ArrayCalibration {
        layout,
        statics,
        poses: iv.iter().map(|&(x, y)| (t[x], t[y - 1])).collect(),
        still: iv.clone(),
        clocks,
        dynamic,
        selfcal,
        params,
        held_out,
        held_out_static,
        notes,
    })
}

/// The position changes per unit with their 1-σ as parameters.
fn push_positions(params: &mut Vec<Param>, a: &ArrayLayout, shift: &[Vec3], sigma: &[Vec3]) {
    let names = ["position_dx", "position_dy", "position_dz"];
    push_unit_vectors(params, a, names, shift, sigma, "m");
}

/// The unit rotation vectors per unit with their 1-σ as parameters.
fn push_rotations(params: &mut Vec<Param>, a: &ArrayLayout, value: &[Vec3], sigma: &[Vec3]) {
    let names = ["rotation_x", "rotation_y", "rotation_z"];
    push_unit_vectors(params, a, names, value, sigma, "rad");
}

/// The clock fit's decisions between distinct maxima in one line: their margins in standard
/// errors, and which are ambiguous (below [`crate::timing::AMBIGUOUS`]).
fn clock_margins_note(m: &crate::timing::Margins, units: &[(String, Vec<usize>)]) -> String {
    let beats: Vec<String> = m.beat.iter().map(|b| format!("{b:.1}")).collect();
    let ambiguous: Vec<&str> = m
        .ambiguous_units()
        .into_iter()
        .filter_map(|k| units.get(k).map(|u| u.0.as_str()))
        .collect();
    format!(
        "clock decisions, margins in standard errors (ambiguous below {}): against the other \
         starts' best maximum {:.1}, each unit's beat against its runner-up [{}], the global \
         sign {:.1}; {}{}",
        crate::timing::AMBIGUOUS,
        m.joint,
        beats.join(", "),
        m.sign,
        if ambiguous.is_empty() {
            "no beat ambiguous".to_string()
        } else {
            format!("ambiguous beats: {}", ambiguous.join(", "))
        },
        if m.ambiguous_sign() {
            "; the sign is ambiguous"
        } else {
            ""
        }
    )
}

/// One vector per unit with its 1-σ as three parameters of that unit.
fn push_unit_vectors(
    params: &mut Vec<Param>,
    a: &ArrayLayout,
    names: [&str; 3],
    value: &[Vec3],
    sigma: &[Vec3],
    unit: &'static str,
) {
    for ((owner, _), (d, s)) in a.units().iter().zip(value.iter().zip(sigma)) {
        for (c, name) in names.iter().enumerate() {
            params.push(Param {
                owner: owner.clone(),
                name: (*name).into(),
                value: d[c],
                sigma: s[c],
                unit,
            });
        }
    }
}

/// Moving samples for the dynamic fit: outside the still intervals `still` (indices), the
/// reference matched and unsaturated with `|Ω_ref| >` [`DYNAMIC_MIN_RATE`]; at most
/// [`DYNAMIC_SAMPLES`], evenly spread.
pub fn moving_samples(
    t: &[f64],
    reference: &Reference,
    still: &[(usize, usize)],
) -> Vec<(usize, Vec3)> {
    let mut out = Vec::new();
    for (i, &x) in t.iter().enumerate() {
        if still.iter().any(|&(a, b)| (a..b).contains(&i)) {
            continue;
        }
        let k = reference.t.partition_point(|&y| y < x);
        if k >= reference.t.len() || (reference.t[k] - x).abs() > 1e-6 {
            continue;
        }
        if reference.saturated[k] || reference.rate[k].norm() <= DYNAMIC_MIN_RATE {
            continue;
        }
        out.push((i, reference.rate[k]));
    }
    if out.len() > DYNAMIC_SAMPLES {
        let step = out.len() as f64 / DYNAMIC_SAMPLES as f64;
        out = (0..DYNAMIC_SAMPLES)
            .map(|k| out[(k as f64 * step) as usize])
            .collect();
    }
    out
}

/// `|Ω_ref|` (rad/s) above which a sample serves the dynamic fit (slower ones carry little
/// about positions: the centripetal term grows as `|Ω|²`).
pub const DYNAMIC_MIN_RATE: f64 = 2.0;
/// The fewest moving samples for the dynamic fit (below, the positions stay nominal).
pub const DYNAMIC_MIN_SAMPLES: usize = 100;
/// The most samples of the dynamic fit (evenly spread over the moving part).
pub const DYNAMIC_SAMPLES: usize = 4000;

/// The dynamic fit (module `dynamic`) of the layout `a` (statics applied) on the record `t`,
/// `rows` with the rate `reference`, on the moving samples ([`moving_samples`]; `still` are the
/// still intervals), with optional per-sample offsets of the units (one row per sample of
/// the record); returns the layout with the positions moved and the axes rotated, and the
/// fit.
pub fn dynamic_calibration(
    a: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    reference: &Reference,
    still: &[(usize, usize)],
    offsets: Option<&[Vec<f64>]>,
    opts: &DynamicOptions,
) -> Result<(ArrayLayout, DynamicFit), ArrayError> {
    let pick = moving_samples(t, reference, still);
    let model = crate::timing::ArrayModel::new(a, None)?;
    let p: Vec<Vec<f64>> = pick
        .iter()
        .map(|(i, _)| model.calibrate(&rows[*i]))
        .collect();
    let rate: Vec<Vec3> = pick.iter().map(|(_, w)| *w).collect();
    let off: Option<Vec<Vec<f64>>> =
        offsets.map(|o| pick.iter().map(|(i, _)| o[*i].clone()).collect());
    let fit = fit_dynamic(a, &p, &rate, off.as_deref(), opts)?;
    Ok((apply_dynamic(a, &fit)?, fit))
}

/// The units' clocks of a record from the accelerometers alone, the clock stage of
/// [`calibrate_array`]: the no-timing reconstruction of `t`, `rows` on `layout`, the clocks
/// estimated on the rows from `from` on by the route of [`CalibrateOptions::clock_route`]
/// (module `timing`'s window patterns, module `clocks`'s least squares with differenced
/// rates, or, by default, both), then the phases tracked again on the whole record as any
/// record's are ([`reconstruct_record`] with its default [`Tracker`]): the offsets the dynamic
/// fit and the calibrated layout use. With both routes the one whose reconstruction has the
/// lower total projected cost on the rows from `from` is kept (they fit the same model; each
/// fails where the other works, [`Tracker`]). Returns the fit and one note a line on the
/// choice.
pub fn clocks_of_record(
    layout: &ArrayLayout,
    t: &[f64],
    rows: &[Vec<f64>],
    from: usize,
    opts: &CalibrateOptions,
) -> Result<(ClockFit, Vec<String>), ArrayError> {
    if from >= t.len() {
        return Err(ArrayError::Input(format!(
            "the clocks are to be fitted from row {from} of a record of {} rows",
            t.len()
        )));
    }
    // Step 1 of the reconstruction (no timing) once: the base and each route's reconstruction
    // with its clocks share it (it had run three times under `Tracker::Auto`).
    let record_options = RecordOptions::default();
    let stage = crate::estimator::first_stage(layout, t, rows, &record_options)?;
    let reconstruct = |timing: &Timing| {
        crate::estimator::reconstruct_from(layout, t, rows, &stage, timing, &record_options)
    };
    let base = reconstruct(&Timing::None)?;
    let model = crate::timing::ArrayModel::new(layout, None)?;
    let p: Vec<Vec<f64>> = rows.iter().map(|y| model.calibrate(y)).collect();
    let omega: Vec<Vec3> = base.motion.iter().map(|m| m.ang_rate).collect();
    let accel: Vec<Vec3> = base.motion.iter().map(|m| m.ang_accel).collect();
    let index = crate::estimator::host_index(t);
    // The mean projected cost per sample from `from` on: what the routes are compared by.
    let mean_cost = |cost: &[f64]| cost[from..].iter().sum::<f64>() / (t.len() - from) as f64;
    let estimate = |route: Tracker| -> Result<(ClockFit, f64, Tracker), ArrayError> {
        let mut fit = match route {
            Tracker::Differences => crate::clocks::estimate_clocks_ls(
                &model,
                &p[from..],
                &omega[from..],
                &index[from..],
                crate::estimator::host_step(t),
                (!opts.fit_period).then_some(opts.nominal_period),
            )?,
            _ => crate::timing::estimate_clocks(
                &model,
                &p[from..],
                &omega[from..],
                &accel[from..],
                &index[from..],
                opts.nominal_period,
                opts.fit_period,
            )?,
        };
        let rec = reconstruct(&Timing::Clocks(fit.clocks.clone()))?;
        if let Some(track) = rec.track {
            for (k, c) in fit.clocks.iter_mut().enumerate() {
                c.phase = track.phase(k, 0.0);
            }
            fit.track = track;
        }
        let tracker = rec.tracked.map_or(Tracker::Windows, |r| r.0);
        Ok((fit, mean_cost(&rec.cost), tracker))
    };
    let none = mean_cost(&base.cost);
    let mut notes = Vec::new();
    let mut best: Option<(ClockFit, f64, Tracker, Tracker)> = None;
    let mut first_error = None;
    let mut tried = Vec::new();
    for &route in opts.clock_route.routes() {
        match estimate(route) {
            Ok((fit, cost, tracker)) => {
                tried.push(format!("{} {cost:.2}", route.name()));
                if best.as_ref().is_none_or(|b| cost < b.1) {
                    best = Some((fit, cost, route, tracker));
                }
            }
            Err(e) => {
                tried.push(format!("{} refused ({e})", route.name()));
                first_error.get_or_insert(e);
            }
        }
    }
    let Some((mut fit, cost, route, tracker)) = best else {
        return Err(first_error.expect("a route was tried"));
    };
    refine_beats(&mut fit);
    notes.push(format!(
        "clock route: {} (phases tracked by {}); mean projected cost per sample of the \
         reconstruction from t = {:.1} s: none {none:.2}, {}",
        route.name(),
        tracker.name(),
        t[from],
        tried.join(", ")
    ));
    if cost >= none {
        notes.push(format!(
            "the clocks do not explain the data: the cost with them ({cost:.2}) is not below \
             the cost without ({none:.2})"
        ));
    }
    Ok((fit, notes))
}

/// Blocks of a phase track that a block's phase estimate shares samples with, on each side:
/// the trackers' blocks are centred every half block (`timing::track_phases_fit_with`,
/// `clocks::track_phases`), so a block overlaps its neighbours by half and is disjoint from
/// the blocks two away.
pub const OVERLAP: usize = 1;

/// The fewest blocks a unit's phase track needs for [`phase_sigma`]: one block with a
/// disjoint block `OVERLAP + 1` away on each side.
pub const MIN_PHASE_BLOCKS: usize = 2 * (OVERLAP + 1) + 1;

/// The beats refined by the drift of their tracked phases, with 1-σ from the scatter of the
/// track (the last step of [`clocks_of_record`]). A beat off by `ε` leaves the tracked phases
/// drifting at `−ε` per sample (the tracker keeps the sawtooth phase `φ_u(n) + s_u n` right),
/// so the least-squares slope `b = cᵀφ`, `c_k = (n_k − n̄)/Σ(n_k − n̄)²`, of each unit's block
/// phases against the block centres is added to its beat and taken out of its track
/// (`φ_k − b n_k`): the offsets on the record are unchanged, the beat a new record starts from
/// is the record's mean. Units with fewer than 5 blocks keep the route's beat and 1-σ. (The
/// routes' own beat 1-σ were resolution scales — a quarter cycle over the span, or the
/// periodogram peak's width — 5 to 10 times the scatter of the beats on the simulated arrays:
/// `cargo xtask mc-array --clocks N`.)
///
/// The 1-σ, derived for block errors of variance `σ²` correlated as the blocks overlap
/// ([`block_correlation`], `σ²Σ`): the slope's variance is `σ² cᵀΣc`, and the residuals
/// `r = Mφ` about the line (`M = I − H`, `H` the hat matrix of the line, which removes the
/// drift and the phase exactly) have `E[rᵀr] = σ² tr(MΣ)`, so `rᵀr/tr(MΣ)` estimates `σ²`
/// without bias and the beat's variance is reported as `cᵀΣc · rᵀr/tr(MΣ)`. For independent
/// blocks that is the textbook `s²/Σ(n_k − n̄)²`; the large-record limit with half-overlapping
/// blocks is twice that. At a record's few blocks that limit is off: for 11 blocks
/// (1500 samples) `cᵀΣc` is 1.73 (not 2) over `Σ(n_k − n̄)²` and `tr(MΣ)` 7.36 (not the 9 of
/// `m − 2`), and the limit's variance 5.5 % too small (test
/// `the_beat_variance_is_unbiased_for_few_blocks`).
fn refine_beats(fit: &mut ClockFit) {
    let at = fit.track.at.clone();
    let m = at.len();
    if m < 5 {
        return;
    }
    let mean = at.iter().sum::<f64>() / m as f64;
    let d: Vec<f64> = at.iter().map(|x| x - mean).collect();
    let sxx: f64 = d.iter().map(|x| x * x).sum();
    if sxx <= 0.0 {
        return;
    }
    let (slope_var, residual_dof) = slope_moments(&d, sxx);
    for (u, ph) in fit.track.phase.iter_mut().enumerate() {
        let pm = ph.iter().sum::<f64>() / m as f64;
        let b = d
            .iter()
            .zip(ph.iter())
            .map(|(x, p)| x * (p - pm))
            .sum::<f64>()
            / sxx;
        let rr = d
            .iter()
            .zip(ph.iter())
            .map(|(x, p)| (p - pm - b * x).powi(2))
            .sum::<f64>();
        for (p, x) in ph.iter_mut().zip(&at) {
            *p -= b * x;
        }
        fit.clocks[u].beat += b;
        fit.beat_sigma[u] = (slope_var * rr / residual_dof).sqrt();
    }
    for (u, c) in fit.clocks.iter_mut().enumerate() {
        c.phase = fit.track.phase(u, 0.0);
    }
}

/// The correlation of two block phase estimates `lag` blocks apart: blocks of equal length
/// centred every `1/(OVERLAP + 1)` of it share `1 − lag/(OVERLAP + 1)` of their samples (a
/// half for neighbours, [`OVERLAP`]), and none beyond.
fn block_correlation(lag: usize) -> f64 {
    let l = (OVERLAP + 1) as f64;
    (1.0 - lag as f64 / l).max(0.0)
}

/// For centred block positions `d` (`sxx = Σd²`): the slope's `cᵀΣc` and the residuals'
/// `tr(MΣ)` of [`refine_beats`], with `Σ` of [`block_correlation`]. With `H_kl = 1/m +
/// d_k d_l/sxx` and `Σ` banded: `cᵀΣc = Σ_kl d_k d_l Σ_kl / sxx²` and `tr(MΣ) = m −
/// Σ_kl H_kl Σ_kl`.
fn slope_moments(d: &[f64], sxx: f64) -> (f64, f64) {
    let m = d.len();
    let (mut cc, mut hs) = (0.0, 0.0);
    for k in 0..m {
        for l in k.saturating_sub(OVERLAP)..(k + OVERLAP + 1).min(m) {
            let r = block_correlation(k.abs_diff(l));
            cc += d[k] * d[l] * r;
            hs += (1.0 / m as f64 + d[k] * d[l] / sxx) * r;
        }
    }
    (cc / (sxx * sxx), m as f64 - hs)
}

/// 1-σ of a tracked phase per block: the scatter of its block values about the straight line
/// through the nearest blocks it shares no samples with ([`OVERLAP`]),
/// `√(Σ(φ_k − (φ_{k−L} + φ_{k+L})/2)²/(m·3/2))`, `L = OVERLAP + 1` (the three values
/// independent, the second difference has variance `(1 + ¼ + ¼)σ²`; a linear drift cancels).
/// Through the immediate neighbours, which share half their samples, the sum would be
/// `(1 + ½ − 1)σ² = σ²/2` a term and the 1-σ `√3` times too small. With fewer than
/// [`MIN_PHASE_BLOCKS`] (`2L + 1`) blocks (a short moving part) there is no such second difference and the 1-σ is
/// infinite: not estimated, as a static fit's undetermined gains are reported (it was NaN
/// until 2026-12-24, and `calibrate-array --params` wrote it).
pub fn phase_sigma(ph: &[f64]) -> f64 {
    let l = OVERLAP + 1;
    if ph.len() < MIN_PHASE_BLOCKS {
        return f64::INFINITY;
    }
    let m = ph.len() - 2 * l;
    let s: f64 = (l..ph.len() - l)
        .map(|k| (ph[k] - 0.5 * (ph[k - l] + ph[k + l])).powi(2))
        .sum();
    (s / (1.5 * m as f64)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::ClockModel;
    use crate::timing::PhaseTrack;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// A clock fit of `units` units whose tracks are `phase(u, k)` at block centres every
    /// 125 samples.
    fn fit_with_track(
        units: usize,
        blocks: usize,
        phase: impl Fn(usize, usize) -> f64,
    ) -> ClockFit {
        let at: Vec<f64> = (0..blocks).map(|k| 125.0 * (k + 1) as f64).collect();
        let track = PhaseTrack {
            at: at.clone(),
            phase: (0..units)
                .map(|u| (0..blocks).map(|k| phase(u, k)).collect())
                .collect(),
        };
        ClockFit {
            clocks: (0..units)
                .map(|u| ClockModel {
                    period: 1e-3,
                    beat: 0.01 * (u as f64 + 1.0) - 0.025,
                    phase: track.phase(u, 0.0),
                })
                .collect(),
            track,
            beat_sigma: vec![1.0; units],
            period_sigma: 0.0,
            cost: (0.0, 0.0),
            margin: None,
        }
    }

    /// Independent route: the offsets at every host sample between the first and the last
    /// block centre, before and after, by `timing::offsets_at`. A linear drift of the track is
    /// moved into the beat exactly (the offsets the same to rounding, the track flat), and the
    /// slope's 1-σ follows the regression formula with the residuals' variance. (Outside the
    /// centres a track is held, so there the refined beat extrapolates where the old one did
    /// not.)
    #[test]
    fn a_drifting_track_moves_into_the_beat_and_leaves_the_offsets() {
        let drift = [3e-5, -2e-5, 0.0];
        let wiggle = |u: usize, k: usize| 1e-3 * ((k * (u + 3)) as f64).sin();
        let mut fit = fit_with_track(3, 24, |u, k| {
            0.2 * u as f64 + drift[u] * 125.0 * (k + 1) as f64 + wiggle(u, k)
        });
        let before = fit.clone();
        refine_beats(&mut fit);
        for n in 125..=3000 {
            let x = n as f64;
            let a = crate::timing::offsets_at(&before.clocks, |u, m| before.track.phase(u, m), x);
            let b = crate::timing::offsets_at(&fit.clocks, |u, m| fit.track.phase(u, m), x);
            for (p, q) in a.iter().zip(&b) {
                // Two sawtooth phases of size ≤ 1 agree to rounding; a wrap moved by rounding
                // would show as a full period.
                assert!((p - q).abs() < 1e-15, "sample {n}: {p} against {q}");
            }
        }
        let at = &fit.track.at;
        let mean = at.iter().sum::<f64>() / at.len() as f64;
        let sxx: f64 = at.iter().map(|x| (x - mean).powi(2)).sum();
        for u in 0..3 {
            let slope = fit.clocks[u].beat - before.clocks[u].beat;
            // The wiggle is nearly orthogonal to the line: the slope is the drift to 1e-7.
            assert!((slope - drift[u]).abs() < 1e-7, "unit {u}: slope {slope}");
            let ph = &fit.track.phase[u];
            let pm = ph.iter().sum::<f64>() / ph.len() as f64;
            let b = at
                .iter()
                .zip(ph)
                .map(|(x, p)| (x - mean) * (p - pm))
                .sum::<f64>()
                / sxx;
            assert!(b.abs() < 1e-15, "unit {u}: the track still drifts by {b}");
            // The 1-σ by dense matrices: `Σ` tridiagonal with ½ beside the diagonal, the
            // hat matrix `H = X(XᵀX)⁻¹Xᵀ` of the line, `c` the slope's row of `(XᵀX)⁻¹Xᵀ`.
            let m = ph.len();
            let sigma = nalgebra::DMatrix::from_fn(m, m, |i, j| match i.abs_diff(j) {
                0 => 1.0,
                1 => 0.5,
                _ => 0.0,
            });
            let x = nalgebra::DMatrix::from_fn(m, 2, |i, j| if j == 0 { 1.0 } else { at[i] });
            let pinv = (x.transpose() * &x).try_inverse().unwrap() * x.transpose();
            let hat = &x * &pinv;
            let c = pinv.row(1).transpose();
            let resid = (nalgebra::DMatrix::identity(m, m) - &hat)
                * nalgebra::DVector::from_column_slice(ph);
            let trace = ((nalgebra::DMatrix::identity(m, m) - &hat) * &sigma).trace();
            let want =
                ((c.transpose() * &sigma * &c)[(0, 0)] * resid.norm_squared() / trace).sqrt();
            assert!(
                (fit.beat_sigma[u] / want - 1.0).abs() < 1e-9,
                "unit {u}: {} against {want}",
                fit.beat_sigma[u]
            );
        }
    }

    /// The beat's reported variance against the scatter of its slope under the trackers' own
    /// model (each block the mean of the two half blocks it covers, so neighbours share one
    /// half; a random drift per track that the slope must absorb), 40 000 tracks: the mean
    /// squared slope error over the mean reported variance is 1 to 2.5 % (its sampling error
    /// is about 0.7 %) for 11 blocks (a 1500-sample record) and 23 (3000). The large-record
    /// limit `2 s²/Σ(n_k − n̄)²`, `s²` over `m − 2`, is 5.5 % too small at 11 blocks and must
    /// fail there. The mean `z²` is not 1 (the 1-σ is estimated from the track it describes:
    /// 1.42 and 1.157 in a Python simulation of the same model, 100 000 tracks, whose variance
    /// ratios were 1.0002 and 0.9994), which is why `mc-array` bounds the variance ratio.
    #[test]
    fn the_beat_variance_is_unbiased_for_few_blocks() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for (blocks, want_z2) in [(11, 1.42), (23, 1.157)] {
            let (mut e2, mut v, mut v_limit, mut z2) = (0.0, 0.0, 0.0, 0.0);
            let tracks = 40_000;
            for _ in 0..tracks {
                let halves: Vec<f64> = (0..=blocks)
                    .map(|_| {
                        let g: f64 = StandardNormal.sample(&mut rng);
                        g * 1e-3 * 2f64.sqrt()
                    })
                    .collect();
                let drift: f64 = StandardNormal.sample(&mut rng);
                let mut fit = fit_with_track(1, blocks, |_, k| {
                    0.5 * (halves[k] + halves[k + 1]) + 1e-6 * drift * 125.0 * (k + 1) as f64
                });
                let before = fit.clocks[0].beat;
                refine_beats(&mut fit);
                let err = fit.clocks[0].beat - before - 1e-6 * drift;
                let var = fit.beat_sigma[0].powi(2);
                e2 += err * err;
                v += var;
                z2 += err * err / var;
                // The limit's variance from the same residuals.
                let at = &fit.track.at;
                let mean = at.iter().sum::<f64>() / blocks as f64;
                let sxx: f64 = at.iter().map(|x| (x - mean).powi(2)).sum();
                let ph = &fit.track.phase[0];
                let pm = ph.iter().sum::<f64>() / blocks as f64;
                let s2 = ph.iter().map(|p| (p - pm).powi(2)).sum::<f64>() / (blocks - 2) as f64;
                v_limit += 2.0 * s2 / sxx;
            }
            let (ratio, limit, mean_z2) = (e2 / v, e2 / v_limit, z2 / tracks as f64);
            eprintln!(
                "{blocks} blocks: ratio {ratio:.4}, limit's {limit:.4}, mean z² {mean_z2:.3}"
            );
            assert!((ratio - 1.0).abs() < 0.025, "{blocks} blocks: {ratio}");
            assert!(
                (mean_z2 - want_z2).abs() < 0.06,
                "{blocks} blocks: z² {mean_z2}"
            );
            if blocks == 11 {
                assert!(limit > 1.03, "the limit's ratio {limit} at {blocks} blocks");
            }
        }
    }

    /// Independent route: block estimates built like the trackers' (each the mean of the two
    /// half blocks it covers, so neighbours share one half), with known 1-σ `σ`: over 20 000
    /// blocks the reported 1-σ is `σ` to 2 % (the estimate's own sampling error is about
    /// `√(1/m)` ≈ 0.7 %, times a small factor for the correlated terms). The previous formula,
    /// through the immediate neighbours, gives `σ/√3` and fails.
    #[test]
    fn the_phase_sigma_of_half_overlapping_blocks_is_their_scatter() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let sigma = 2e-3;
        let halves: Vec<f64> = (0..20_001)
            .map(|_| {
                let g: f64 = StandardNormal.sample(&mut rng);
                g * sigma * 2f64.sqrt()
            })
            .collect();
        let blocks: Vec<f64> = halves.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        let got = phase_sigma(&blocks);
        assert!((got / sigma - 1.0).abs() < 0.02, "{got} against {sigma}");
        // Four blocks have no second difference between disjoint ones: not estimated (inf,
        // never NaN); five have one.
        assert_eq!(phase_sigma(&blocks[..4]), f64::INFINITY);
        assert!(phase_sigma(&blocks[..5]).is_finite());
    }

    /// The 1-σ of a unit's block phases is estimated from that unit's own blocks (24 on a
    /// 3000-sample record), so a block's `z = e/σ̂` is not normal even where the variance is
    /// right. Under the trackers' own model (each block the mean of the two half blocks it
    /// covers), 20 000 tracks of 24 blocks: the mean squared error over the mean reported
    /// variance is 1 (to 1.5 %: the variance estimate is unbiased), while the mean `z²` is
    /// 1.12 (a Python simulation of the same model gave 1.124; bounds ±0.03) — what
    /// `mc-array --clocks` therefore bounds is the ratio, not `z²`.
    #[test]
    fn the_block_phase_variance_is_unbiased_and_its_z_inflated() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut e2, mut s2, mut z2, mut n) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..20_000 {
            let halves: Vec<f64> = (0..25)
                .map(|_| {
                    let g: f64 = StandardNormal.sample(&mut rng);
                    g * 2f64.sqrt()
                })
                .collect();
            let blocks: Vec<f64> = halves.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
            let sigma = phase_sigma(&blocks);
            for e in &blocks {
                e2 += e * e;
                s2 += sigma * sigma;
                z2 += (e / sigma).powi(2);
                n += 1;
            }
        }
        let (ratio, mean_z2) = (e2 / s2, z2 / n as f64);
        eprintln!("variance ratio {ratio:.4}, mean z² {mean_z2:.4}");
        assert!((ratio - 1.0).abs() < 0.015, "{ratio}");
        assert!((mean_z2 - 1.12).abs() < 0.03, "{mean_z2}");
    }

    /// A clocked record of `clocks::tests::clocked_record` as `reconstruct_record` takes it:
    /// the record, the true instrument's layout, the true clocks, the host times (16 ms) and
    /// the raw readings.
    #[allow(clippy::type_complexity)]
    fn clocked_inputs(
        seed: u64,
        samples: usize,
    ) -> (
        crate::clocks::tests::Clocked,
        ArrayLayout,
        Vec<ClockModel>,
        Vec<f64>,
        Vec<Vec<f64>>,
    ) {
        let c = crate::clocks::tests::clocked_record(seed, samples);
        let a = crate::sim::with_true_instrument(&c.truth);
        let clocks = c.truth.clocks.clone().unwrap();
        let t: Vec<f64> = c.index.iter().map(|n| n * 0.016).collect();
        let rows: Vec<Vec<f64>> =
            c.p.iter()
                .map(|p| {
                    p.iter()
                        .enumerate()
                        .map(|(j, v)| v * c.model.scale[j] + c.model.bias[j])
                        .collect()
                })
                .collect();
        (c, a, clocks, t, rows)
    }

    /// `Tracker::Auto` is the better of the two routes, bit for bit, and on a simulated array
    /// with its true clocks (the model's own data) the better is the differenced rates, at the
    /// cost of the true offsets (independent route: a `Timing::Table` of the offsets the
    /// simulation used) to 25 %; the window patterns, from the same true clocks, stand far
    /// above it (measured: 347 against 9.0 on seed 1 of `sim::clock_draw`, whose record this is
    /// not).
    #[test]
    fn the_tracker_is_chosen_by_the_cost_of_the_reconstruction() {
        let (c, a, clocks, t, rows) = clocked_inputs(3, 1500);
        let run = |tracker: Tracker| {
            reconstruct_record(
                &a,
                &t,
                &rows,
                &Timing::Clocks(clocks.clone()),
                &RecordOptions {
                    tracker,
                    ..RecordOptions::default()
                },
            )
            .unwrap()
        };
        let mean = |r: &crate::estimator::Record| r.cost.iter().sum::<f64>() / r.cost.len() as f64;
        let (auto, windows, differences) = (
            run(Tracker::Auto),
            run(Tracker::Windows),
            run(Tracker::Differences),
        );
        let (chosen, totals) = auto.tracked.unwrap();
        let totals = totals.unwrap();
        // The totals are of the per-sample solves before the restarts, which then lower the
        // chosen route's cost a little more.
        assert!(totals.1 < totals.0, "{totals:?}");
        assert_eq!(chosen, Tracker::Differences, "{totals:?}");
        assert_eq!(auto.motion, differences.motion);
        assert_eq!(auto.offsets, differences.offsets);
        let table: Vec<Vec<f64>> = c
            .index
            .iter()
            .map(|&n| crate::timing::offsets_at(&clocks, |u, _| clocks[u].phase, n))
            .collect();
        let truth = reconstruct_record(
            &a,
            &t,
            &rows,
            &Timing::Table(t.clone(), table),
            &RecordOptions::default(),
        )
        .unwrap();
        let (d, w, tr) = (mean(&differences), mean(&windows), mean(&truth));
        eprintln!("mean cost: differences {d}, windows {w}, true offsets {tr}");
        assert!(
            d < 1.25 * tr,
            "differences {d} against the true offsets' {tr}"
        );
        assert!(w > 5.0 * tr, "windows {w} against the true offsets' {tr}");
    }

    /// A timing table's offsets are relative to the units' mean instant: the same table with
    /// half a millisecond added to every unit (a common delay, which a table from another tool
    /// may carry) gives the same reconstruction and the same offsets, to rounding. Before the
    /// rows were centred, the audit of issue 13 measured the held-out median of the real
    /// excerpt at 3.51 rad/s with such a table against 3.04 with zeros.
    #[test]
    fn a_common_offset_in_a_timing_table_changes_nothing() {
        let (c, a, clocks, t, rows) = clocked_inputs(3, 400);
        let table: Vec<Vec<f64>> = c
            .index
            .iter()
            .map(|&n| crate::timing::offsets_at(&clocks, |u, _| clocks[u].phase, n))
            .collect();
        let shifted: Vec<Vec<f64>> = table
            .iter()
            .map(|r| r.iter().map(|v| v + 5e-4).collect())
            .collect();
        let run = |table: Vec<Vec<f64>>| {
            reconstruct_record(
                &a,
                &t,
                &rows,
                &Timing::Table(t.clone(), table),
                &RecordOptions::default(),
            )
            .unwrap()
        };
        let (plain, common) = (run(table), run(shifted));
        // Centring `o + c` rounds differently from centring `o` (offsets of ~1e-3 s, so 1e-19 s
        // apart), which the solves pass on at their own conditioning: 1e-9 of the motion's
        // scale is far above that and far below the 0.5-ms shift's effect (|Ω̇| · 5e-4 s, tens
        // of mrad/s on this motion).
        for (x, y) in plain.motion.iter().zip(&common.motion) {
            let d = (x.ang_rate - y.ang_rate).norm();
            assert!(d <= 1e-9 * x.ang_rate.norm().max(1.0), "{d:e}");
        }
        for (x, y) in plain.offsets.iter().zip(&common.offsets) {
            for (u, v) in x.iter().zip(y) {
                assert!((u - v).abs() < 1e-15, "{u} {v}");
            }
        }
    }

    /// The clocks' Monte Carlo in CI (`cargo xtask mc-array --clocks 200` is the full one,
    /// docs/real-data.md): the fixed draws 1–4 of `sim::clock_draw` (3000 samples, the
    /// calibrate-array route with default options, the `sim::violent` motion), every one of
    /// them. The data must choose the differenced rates (the window patterns do not find the
    /// clocks on this motion: its rates are three times the recording's and its specific force
    /// six times as slow, `sim::hand`); the mean
    /// squared error over the mean reported variance of the beats (32 of them, with the
    /// degrees of freedom of a sum of unequal variances, `(Σσ²)²/Σσ⁴`) and of the
    /// block phases (half of that independent: neighbouring blocks share half their samples;
    /// the `z²` of both are inflated by the estimated 1-σ,
    /// `the_block_phase_variance_is_unbiased_and_its_z_inflated`,
    /// `the_beat_variance_is_unbiased_for_few_blocks`) must lie in
    /// `mc-array`'s bounds, `[0.9 q_ν(−3.29), 1.1 q_ν(+3.29)]`; and at most 0.3 % of the
    /// unit-samples may have a sawtooth wrap on the wrong side of them (an offset error beyond
    /// `T/(2U)`: 0.089 % over the 200 draws of docs/real-data.md, 0.067 % on these four).
    #[test]
    fn the_clocks_of_simulated_arrays_are_within_their_reported_sigma() {
        clocks_within_their_sigma(
            Tracker::Auto,
            crate::sim::ClockMotion::Violent,
            "differenced rates",
            &[1, 2, 3, 4],
        );
    }

    /// The same check of the window patterns' route, the one the recording exp_1 chooses, on
    /// the fixed draws 1–4 of the motion like the recording's (`sim::hand`; on `sim::violent`
    /// that route does not find the clocks, docs/real-data.md "Simulated checks") and draws 14
    /// and 65, on which the route's search ended on lower maxima than the truth's until
    /// 2026-12-25 (two and all eight beats wrong; its start from the periodogram with the
    /// units' relative signs enumerated and the climb to higher maxima find them): the route
    /// forced (`Tracker::Windows`), its phases then tracked on the record as calibrate-array
    /// does, the same bounds, and on every draw each beat within the resolution (one cycle
    /// over the record) unless the route reports the draw ambiguous. (`cargo xtask mc-array
    /// --clocks 200 --clock-route windows --clock-motion hand` is the full one.)
    #[test]
    fn the_window_route_clocks_of_a_hand_motion_are_within_their_reported_sigma() {
        clocks_within_their_sigma(
            Tracker::Windows,
            crate::sim::ClockMotion::Hand,
            "window patterns",
            &[1, 2, 3, 4, 14, 65],
        );
    }

    /// The body of the two clocks' Monte Carlo tests above: the draws `seeds` of
    /// `sim::clock_draw` with `route` on `motion`, the route noted must contain `chosen`; a
    /// beat off by more than the resolution must come with a margin the route reports
    /// ambiguous.
    fn clocks_within_their_sigma(
        route: Tracker,
        motion: crate::sim::ClockMotion,
        chosen: &str,
        seeds: &[u64],
    ) {
        let (mut beat, mut phase) = (Vec::new(), Vec::new());
        // Σe², Σσ² and Σσ⁴ of the phases and of the beats.
        let (mut variance, mut beat_variance) = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
        let (mut far, mut total) = (0usize, 0usize);
        for &seed in seeds {
            let d = crate::sim::clock_draw(seed, 3000, route, motion).unwrap();
            assert!(d.route.contains(chosen), "seed {seed}: {}", d.route);
            let units = d.truth.len();
            let ambiguous = d
                .fit
                .margin
                .as_ref()
                .is_some_and(|m| !m.ambiguous_units().is_empty() || m.ambiguous_sign());
            for u in 0..units {
                let e = d.fit.clocks[u].beat - d.truth[u].beat;
                assert!(
                    ambiguous || e.abs() <= 1.0 / 3000.0,
                    "seed {seed}, unit {u}: beat off by {e:e}, not reported ambiguous"
                );
            }
            for u in 0..units {
                let e = d.fit.clocks[u].beat - d.truth[u].beat;
                beat.push(e / d.fit.beat_sigma[u]);
                beat_variance.0 += e * e;
                beat_variance.1 += d.fit.beat_sigma[u].powi(2);
                beat_variance.2 += d.fit.beat_sigma[u].powi(4);
                phase.extend(d.phase_error[u].iter().map(|e| e / d.phase_sigma[u]));
                for e in &d.phase_error[u] {
                    variance.0 += e * e;
                    variance.1 += d.phase_sigma[u].powi(2);
                    variance.2 += d.phase_sigma[u].powi(4);
                }
            }
            let limit = d.fit.clocks[0].period / (2.0 * units as f64);
            for e in d.offset_error.iter().flatten() {
                total += 1;
                far += usize::from(e.abs() > limit);
            }
        }
        let mean_z2 = |v: &[f64]| v.iter().map(|z| z * z).sum::<f64>() / v.len() as f64;
        eprintln!(
            "mean z² (not bounded): beats {:.3}, block phases {:.3}",
            mean_z2(&beat),
            mean_z2(&phase)
        );
        // A sum of squared errors of unequal variances is a χ² with Satterthwaite's
        // `(Σσ²)²/Σσ⁴` degrees of freedom; half of that for the block phases.
        let dof = |v: (f64, f64, f64)| crate::sim::satterthwaite_dof(v.1, v.2);
        for (name, m, nu) in [
            (
                "beats' variance ratio",
                beat_variance.0 / beat_variance.1,
                dof(beat_variance),
            ),
            (
                "block phases' variance ratio",
                variance.0 / variance.1,
                dof(variance) / 2,
            ),
        ] {
            let (lo, hi) = crate::sim::chi2_ratio_bounds(nu);
            eprintln!("{name} {m:.3} in [{lo:.3}, {hi:.3}] (ν = {nu})");
            assert!((lo..=hi).contains(&m), "{name} {m} outside [{lo}, {hi}]");
        }
        let share = far as f64 / total as f64;
        eprintln!("wraps on the wrong side: {far} of {total}");
        assert!(share < 3e-3, "{far} of {total} offsets beyond T/(2U)");
    }
}
