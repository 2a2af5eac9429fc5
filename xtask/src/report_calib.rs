//! `cargo xtask report-calib [--draws N] [--sigma S] [--samples N]`: Monte Carlo of the
//! calibration's uncertainty. For each configuration, calibrates the same sensor from many
//! independent noise draws and compares the empirical standard deviation of every estimated
//! parameter with the RMS of the 1-σ the calibration reported; fails if any differs by more
//! than 20 %.

use anyhow::{Context, Result, bail};
use calib::{CalibOptions, calibrate};
use kinematics::{Layout, Motion, Sensor, Vec3};
use rayon::prelude::*;
use simgen::{MotionOptions, MotionProfile, SensorNoise, generate_motion, sensor_outputs};

struct Config {
    name: &'static str,
    motion: Vec<Motion>,
    truth: Sensor,
    opts: CalibOptions,
    sigma: f64,
}

fn paper_initial() -> Sensor {
    let r = Vec3::new(0.9985, 0.0272, 0.0470);
    Sensor::new(
        "a1",
        r / r.norm() * 0.3111,
        Vec3::new(-0.1766, 0.9810, 0.0801),
    )
    .expect("valid sensor")
}

fn parse(args: &[String]) -> Result<(usize, f64, usize)> {
    let (mut draws, mut sigma, mut samples) = (500usize, 0.01f64, 200usize);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let v = it.next().with_context(|| format!("{a} needs a value"))?;
        match a.as_str() {
            "--draws" => draws = v.parse().context("--draws")?,
            "--sigma" => sigma = v.parse().context("--sigma")?,
            "--samples" => samples = v.parse().context("--samples")?,
            other => bail!("unknown argument {other} (use --draws, --sigma, --samples)"),
        }
    }
    if draws < 10 || !(sigma > 0.0 && sigma.is_finite()) || samples < 10 {
        bail!("need --draws ≥ 10, --sigma > 0, --samples ≥ 10");
    }
    Ok((draws, sigma, samples))
}

/// Runs the report with its command-line arguments.
pub fn run(args: &[String]) -> Result<()> {
    let (draws, sigma, samples) = parse(args)?;
    let paper = generate_motion(&MotionProfile::paper(), &MotionOptions::paper())?.motion;
    let rich = generate_motion(
        &MotionProfile::random_sines(21, 3, 3.0, 4.0, 2.0),
        &MotionOptions {
            samples,
            dt: 0.05,
            initial_rate: Vec3::new(1.0, -0.7, 0.5),
            ..MotionOptions::paper()
        },
    )?
    .motion;
    let truth = Sensor::new("a1", Vec3::new(0.3, 0.0, 0.0), Vec3::y())?;
    let configs = vec![
        Config {
            name: "paper motion, 100 samples, 5 unknowns",
            motion: paper,
            truth: truth.clone(),
            opts: CalibOptions::default(),
            sigma,
        },
        Config {
            name: "rich motion, 5 unknowns",
            motion: rich.clone(),
            truth: truth.clone(),
            opts: CalibOptions::default(),
            sigma,
        },
        Config {
            name: "rich motion, bias 0.05 and scale 1.01 estimated (7 unknowns)",
            motion: rich,
            truth: truth.with_instrument(0.05, 1.01)?,
            opts: CalibOptions {
                estimate_bias: true,
                estimate_scale: true,
                ..CalibOptions::default()
            },
            sigma,
        },
    ];
    println!(
        "Monte Carlo of calibration uncertainty: {draws} draws of white Gaussian output noise σ = {sigma} m/s²"
    );
    println!("sensor: R = [0.3 0 0] m, s = [0 1 0]; start: the paper's initial guess\n");
    let mut worst: f64 = 0.0;
    for c in &configs {
        let layout = Layout::new(vec![c.truth.clone()])?;
        let results: Vec<([f64; 7], [f64; 7], bool)> = (0..draws)
            .into_par_iter()
            .map(|d| {
                let y: Vec<f64> = sensor_outputs(
                    &layout,
                    &c.motion,
                    SensorNoise::Gaussian { sigma: c.sigma },
                    10_000 + d as u64,
                )
                .into_iter()
                .map(|row| row[0])
                .collect();
                let cal = calibrate(&paper_initial(), &c.motion, &y, &c.opts)?;
                let u = cal.uncertainty.context("no uncertainty")?;
                let (p, s) = (cal.sensor.position(), cal.sensor.direction());
                Ok((
                    [
                        p.x,
                        p.y,
                        p.z,
                        s.x,
                        s.z,
                        cal.sensor.bias(),
                        cal.sensor.scale(),
                    ],
                    [
                        u.sigma_position.x,
                        u.sigma_position.y,
                        u.sigma_position.z,
                        u.sigma_direction.x,
                        u.sigma_direction.z,
                        u.sigma_bias.unwrap_or(0.0),
                        u.sigma_scale.unwrap_or(0.0),
                    ],
                    cal.converged,
                ))
            })
            .collect::<Result<_>>()?;
        let converged = results.iter().filter(|r| r.2).count();
        println!("## {} ({converged}/{draws} converged)", c.name);
        println!(
            "{:<10} {:>12} {:>14} {:>12} {:>12} {:>7}",
            "parameter", "truth", "mean", "empirical σ", "reported σ", "ratio"
        );
        let names = [
            "R_x (m)", "R_y (m)", "R_z (m)", "s_x", "s_z", "bias", "scale",
        ];
        let t = &c.truth;
        let truth_v = [
            t.position().x,
            t.position().y,
            t.position().z,
            t.direction().x,
            t.direction().z,
            t.bias(),
            t.scale(),
        ];
        let k_max = if c.opts.estimate_bias { 7 } else { 5 };
        for k in 0..k_max {
            let n = results.len() as f64;
            let mean = results.iter().map(|r| r.0[k]).sum::<f64>() / n;
            let sd =
                (results.iter().map(|r| (r.0[k] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let rep = (results.iter().map(|r| r.1[k] * r.1[k]).sum::<f64>() / n).sqrt();
            let ratio = sd / rep;
            worst = worst.max((ratio - 1.0).abs());
            println!(
                "{:<10} {:>12.6} {:>14.8} {:>12.3e} {:>12.3e} {:>7.3}",
                names[k], truth_v[k], mean, sd, rep, ratio
            );
        }
        println!();
    }
    println!(
        "largest |empirical/reported − 1| = {:.1} % (criterion 20 %)",
        100.0 * worst
    );
    if worst > 0.2 {
        bail!("the reported 1-σ is not honest to within 20 %");
    }
    Ok(())
}
