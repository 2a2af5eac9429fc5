//! `gyrofree impact`: head-injury criteria of a motion CSV (the `reconstruct` output).
//!
//! The motion is rotated into SAE J211 head axes (`--axes`), the linear acceleration moved to
//! `--point` (the head CG) with `σ_L + Ω̇×r + Ω×(Ω×r)`, the channels filtered per class (CFC 1000
//! linear and Ω̇, CFC 60 Ω) unless `--unfiltered`, and HIC15, HIC36, BrIC, DAMAGE and the peaks
//! computed (crate `impact`). A table goes to stdout, the numbers to `--json`, and with
//! `--svg-dir` three plots: the resultant acceleration with the HIC windows shaded, Ω and Ω̇.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use impact::{BricCritical, DesignConstant, FilterOptions, J211Frame, Options, Report};
use kinematics::Vec3;

use crate::error::{CliResult, bad_input};
use crate::output::{Outputs, write_all};
use crate::plot::{Frame, Series, Shade, svg_text};

/// Flags of `gyrofree impact`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree impact --motion motion.csv --point 0.02,0,-0.05 \
                        --json criteria.json --svg-dir plots\n  gyrofree impact --motion m.csv \
                        --axes x,-y,-z --unfiltered --json r.json"
)]
pub struct Args {
    /// The motion CSV (t, σ_L, Ω̇, Ω in the layout frame; `reconstruct` writes it).
    #[arg(long, value_name = "M.csv")]
    pub motion: PathBuf,
    /// The point (head CG) for the linear acceleration, layout frame, m.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, value_parser = crate::args::parse_vec3)]
    pub point: Option<Vec3>,
    /// The signed layout axes along J211 x (forward), y (right), z (down), e.g. x,-y,-z for a
    /// layout with y left and z up.
    #[arg(
        long,
        value_name = "AXES",
        default_value = "x,y,z",
        allow_hyphen_values = true
    )]
    pub axes: String,
    /// Use the channels as they are (no CFC filtering).
    #[arg(long)]
    pub unfiltered: bool,
    /// Use the ISO 6487 design constant 25/12 instead of SAE J211's 2.0775.
    #[arg(long)]
    pub iso: bool,
    /// BrIC critical rates about x, y, z, rad/s (default Takhounts 2013 / NHTSA).
    #[arg(long, value_name = "X,Y,Z", value_parser = crate::args::parse_vec3)]
    pub bric_critical: Option<Vec3>,
    /// The JSON file of criteria to write.
    #[arg(long, value_name = "R.json")]
    pub json: PathBuf,
    /// Folder for the SVG plots (created if missing).
    #[arg(long, value_name = "D")]
    pub svg_dir: Option<PathBuf>,
}

/// The options of `impact::evaluate` from the flags.
pub fn options(
    point: Option<Vec3>,
    axes: &str,
    unfiltered: bool,
    iso: bool,
    bric: Option<Vec3>,
) -> CliResult<Options> {
    let frame = J211Frame::from_axes(axes).map_err(|e| bad_input(format!("--axes: {e}")))?;
    let bric = match bric {
        Some(v) => {
            let c = BricCritical {
                x: v.x,
                y: v.y,
                z: v.z,
            };
            c.validate()
                .map_err(|e| bad_input(format!("--bric-critical: {e}")))?;
            c
        }
        None => BricCritical::NHTSA_2013,
    };
    Ok(Options {
        point: point.unwrap_or_else(Vec3::zeros),
        frame,
        filter: !unfiltered,
        filter_options: FilterOptions {
            constant: if iso {
                DesignConstant::Iso6487
            } else {
                DesignConstant::SaeJ211
            },
            ..FilterOptions::default()
        },
        bric,
        ..Options::default()
    })
}

fn num(x: f64) -> String {
    if x.is_finite() {
        formats::fmt_f64(x)
    } else {
        "null".into()
    }
}

/// The JSON object of a report (flat keys; SI units, g for `peak_accel_g`, s for times).
pub fn json(r: &Report, opts: &Options) -> String {
    let mut s = String::from("{\n");
    let mut kv = |k: &str, v: String| {
        let _ = writeln!(s, "  \"{k}\": {v},");
    };
    kv("hic15", num(r.hic15.value));
    kv("hic15_t1", num(r.hic15.t1));
    kv("hic15_t2", num(r.hic15.t2));
    kv("hic36", num(r.hic36.value));
    kv("hic36_t1", num(r.hic36.t1));
    kv("hic36_t2", num(r.hic36.t2));
    kv("bric", num(r.bric.value));
    kv(
        "bric_peak_ang_rate",
        format!(
            "[{}, {}, {}]",
            num(r.bric.peak[0]),
            num(r.bric.peak[1]),
            num(r.bric.peak[2])
        ),
    );
    kv(
        "bric_peak_t",
        format!(
            "[{}, {}, {}]",
            num(r.bric.time[0]),
            num(r.bric.time[1]),
            num(r.bric.time[2])
        ),
    );
    kv("damage", num(r.damage.value));
    kv("damage_t", num(r.damage.time));
    kv("peak_accel_g", num(r.peak_accel_g.value));
    kv("peak_accel_g_t", num(r.peak_accel_g.time));
    kv("peak_ang_rate", num(r.peak_ang_rate.value));
    kv("peak_ang_rate_t", num(r.peak_ang_rate.time));
    kv("peak_ang_accel", num(r.peak_ang_accel.value));
    kv("peak_ang_accel_t", num(r.peak_ang_accel.time));
    kv(
        "point",
        format!(
            "[{}, {}, {}]",
            num(opts.point.x),
            num(opts.point.y),
            num(opts.point.z)
        ),
    );
    kv("filtered", opts.filter.to_string());
    kv(
        "filter",
        format!(
            "\"SAE J211-1 CFC {} (linear, angular acceleration), CFC {} (angular rate), k = {}\"",
            opts.cfc_accel,
            opts.cfc_rate,
            opts.filter_options.constant.value()
        ),
    );
    kv(
        "bric_critical",
        format!(
            "[{}, {}, {}]",
            num(opts.bric.x),
            num(opts.bric.y),
            num(opts.bric.z)
        ),
    );
    let _ = writeln!(
        s,
        "  \"versions\": \"HIC: exact over every window <= 15/36 ms; BrIC: Takhounts et al. \
         2013; DAMAGE: Gabler et al. 2019 / Euro NCAP TB035; axes SAE J211\""
    );
    s.push_str("}\n");
    s
}

/// The table of a report, one criterion a line.
pub fn table(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "  {:<16} {:>12}  {:<30}", "criterion", "value", "where");
    let _ = writeln!(
        s,
        "  {:<16} {:>12.2}  t1 = {:.5} s, t2 = {:.5} s",
        "HIC15", r.hic15.value, r.hic15.t1, r.hic15.t2
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12.2}  t1 = {:.5} s, t2 = {:.5} s",
        "HIC36", r.hic36.value, r.hic36.t1, r.hic36.t2
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12.4}  peaks |Ωx|, |Ωy|, |Ωz| = {:.2}, {:.2}, {:.2} rad/s",
        "BrIC", r.bric.value, r.bric.peak[0], r.bric.peak[1], r.bric.peak[2]
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12.4}  t = {:.5} s",
        "DAMAGE", r.damage.value, r.damage.time
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12.2}  t = {:.5} s",
        "peak |a| (g)", r.peak_accel_g.value, r.peak_accel_g.time
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12.3}  t = {:.5} s",
        "peak |Ω| rad/s", r.peak_ang_rate.value, r.peak_ang_rate.time
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12.1}  t = {:.5} s",
        "peak |Ω̇| rad/s²", r.peak_ang_accel.value, r.peak_ang_accel.time
    );
    s
}

/// A line plot as SVG text (900×520, the y range from zero), with optional shaded
/// x-intervals `(from, to, label)`: [`crate::plot::svg_text`] on these owned curves.
pub fn svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    shade: &[(f64, f64, String)],
) -> CliResult<String> {
    let series: Vec<Series> = series
        .iter()
        .map(|(label, points)| Series {
            label,
            points: points.clone(),
        })
        .collect();
    let shade: Vec<Shade> = shade
        .iter()
        .map(|(from, to, label)| Shade {
            from: *from,
            to: *to,
            label,
        })
        .collect();
    let frame = Frame {
        size: (900, 520),
        with_zero: true,
        shade: &shade,
    };
    svg_text(title, x_label, y_label, &series, &frame)
}

/// Writes the three plots of a report (and, when given, a second report's curves beside it,
/// labelled `other_label`) into `dir`; returns the files written.
pub fn write_plots(
    files: &Outputs,
    dir: &Path,
    r: &Report,
    other: Option<(&str, &Report)>,
) -> CliResult<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)
        .map_err(|e| bad_input(format!("cannot create {}: {e}", dir.display())))?;
    let t = &r.channels.t;
    let label = if other.is_some() { "true " } else { "" };
    let mut accel = vec![(
        format!("{label}|a| at the point"),
        t.iter()
            .zip(&r.channels.accel)
            .map(|(t, a)| (*t, a.norm() / impact::G))
            .collect::<Vec<_>>(),
    )];
    if let Some((name, o)) = other {
        accel.push((
            format!("{name} |a|"),
            o.channels
                .t
                .iter()
                .zip(&o.channels.accel)
                .map(|(t, a)| (*t, a.norm() / impact::G))
                .collect(),
        ));
    }
    let shade = [
        (
            r.hic36.t1,
            r.hic36.t2,
            format!("HIC36 window ({:.0})", r.hic36.value),
        ),
        (
            r.hic15.t1,
            r.hic15.t2,
            format!("HIC15 window ({:.0})", r.hic15.value),
        ),
    ];
    let mut written = Vec::new();
    let p = dir.join("accel.svg");
    write_all(
        files,
        &p,
        svg(
            "Resultant linear acceleration with the HIC windows",
            "t (s)",
            "|a| (g)",
            &accel,
            &shade,
        )?
        .as_bytes(),
    )?;
    written.push(p);
    type Pick = fn(&impact::Channels) -> &Vec<Vec3>;
    let vec_plot = |name: &str, title: &str, unit: &str, pick: Pick| -> CliResult<PathBuf> {
        let mut s = Vec::new();
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            s.push((
                format!("{label}{name}{axis}"),
                t.iter()
                    .zip(pick(&r.channels))
                    .map(|(t, v)| (*t, v[k]))
                    .collect::<Vec<_>>(),
            ));
        }
        if let Some((oname, o)) = other {
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                s.push((
                    format!("{oname} {name}{axis}"),
                    o.channels
                        .t
                        .iter()
                        .zip(pick(&o.channels))
                        .map(|(t, v)| (*t, v[k]))
                        .collect(),
                ));
            }
        }
        let file = if name == "Ω" {
            "ang_rate.svg"
        } else {
            "ang_accel.svg"
        };
        let p = dir.join(file);
        write_all(files, &p, svg(title, "t (s)", unit, &s, &[])?.as_bytes())?;
        Ok(p)
    };
    written.push(vec_plot(
        "Ω",
        "Angular rate, SAE J211 head axes",
        "Ω (rad/s)",
        |c| &c.ang_rate,
    )?);
    written.push(vec_plot(
        "Ω̇",
        "Angular acceleration, SAE J211 head axes",
        "Ω̇ (rad/s²)",
        |c| &c.ang_accel,
    )?);
    Ok(written)
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let opts = options(
        args.point,
        &args.axes,
        args.unfiltered,
        args.iso,
        args.bric_critical,
    )?;
    let mut outs: Vec<(&str, &Path)> = vec![("--json", &args.json)];
    let plot_paths: Vec<PathBuf> = args
        .svg_dir
        .as_ref()
        .map(|d| {
            ["accel.svg", "ang_rate.svg", "ang_accel.svg"]
                .iter()
                .map(|f| d.join(f))
                .collect()
        })
        .unwrap_or_default();
    for p in &plot_paths {
        outs.push(("--svg-dir", p));
    }
    let files = Outputs::new(&[("--motion", &args.motion)], &outs)?;
    let m = crate::plausible::read_motion(&args.motion)?;
    let report = impact::evaluate(&m.t, &m.motion, &opts)
        .map_err(|e| bad_input(format!("{}: {e}", args.motion.display())))?;
    print!(
        "head-impact criteria of {} ({} samples, {}):\n{}",
        args.motion.display(),
        m.t.len(),
        if opts.filter {
            "CFC 1000 linear and Ω̇, CFC 60 Ω"
        } else {
            "unfiltered"
        },
        table(&report)
    );
    // Plots first, the JSON last: a run that fails on a plot leaves no new JSON.
    if let Some(d) = &args.svg_dir {
        write_plots(&files, d, &report, None)?;
    }
    write_all(&files, &args.json, json(&report, &opts).as_bytes())?;
    Ok(())
}
