//! `gyrofree layout info`: rank, conditioning, solution class and Cramér–Rao bounds of a layout.
//!
//! Prints, for the layout file given:
//! - the number of sensors, and the rank and 2-norm condition number (SI units) of `H = [s c]`
//!   (N×6) and of the 12-column system `[H G]` of the linear solver;
//! - the solution class: what one sample determines (docs/notes.md §4);
//! - the Cramér–Rao bound (1-σ per axis) of `σ_L`, `Ω̇` and `Ω` at `--rate` for the noise level
//!   of `--noise-sigma`, else the layout's `noise` column, else 0.01 m/s² (the default is said);
//! - the worst direction of `Ω` for the layout, where the bound is largest (unbounded on the
//!   cone of singular directions of a 9-sensor layout).

use std::path::PathBuf;

use kinematics::Vec3;
use recon::ReconError;
use recon::crb::CrbModel;

use crate::error::{CliResult, bad_input};

/// The noise level used when neither the flag nor the layout gives one, m/s².
const DEFAULT_SIGMA: f64 = 0.01;

/// Flags of `gyrofree layout info`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Example:\n  gyrofree layout info L.csv --rate 1,-2,3 --noise-sigma 0.01")]
pub struct Args {
    /// The layout CSV file.
    #[arg(value_name = "LAYOUT")]
    pub layout: PathBuf,
    /// Angular rate Ω (rad/s) at which the Cramér–Rao bound is evaluated.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true,
          value_parser = crate::args::parse_vec3, default_value = "1,1,1")]
    pub rate: Vec3,
    /// White-noise 1-σ of every sensor, m/s² (overrides the layout's `noise` column; default
    /// 0.01 when the layout has none).
    #[arg(long, value_name = "S", value_parser = crate::args::parse_positive)]
    pub noise_sigma: Option<f64>,
}

fn vec3(v: &Vec3) -> String {
    format!("[{:.4e}, {:.4e}, {:.4e}]", v.x, v.y, v.z)
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let table = crate::plausible::read_layout(&args.layout)?;
    let layout = &table.layout;
    let n = layout.len();
    let (sigma, source) = match (args.noise_sigma, &table.noise) {
        (Some(s), _) => (
            vec![s; n],
            format!("{s} m/s² on every sensor (--noise-sigma)"),
        ),
        (None, Some(v)) => (v.clone(), "the layout's noise column".to_string()),
        (None, None) => (
            vec![DEFAULT_SIGMA; n],
            format!("{DEFAULT_SIGMA} m/s² on every sensor (default; set --noise-sigma)"),
        ),
    };

    let mut out = String::new();
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line(format!("layout: {} ({n} sensors)", args.layout.display()));
    let numeric = |e: ReconError| bad_input(format!("{}: {e}", args.layout.display()));
    let class = recon::class::classify(layout).map_err(numeric)?;
    let (h, g) = (&class.h, &class.system);
    line(format!(
        "H = [s c] ({n}x6): rank {}, condition number {:.3e}",
        h.rank, h.condition
    ));
    line(format!(
        "[H G] ({n}x12, linear solver): rank {}, condition number {:.3e}{}",
        g.rank, g.condition, class.linear_note
    ));
    line(format!("solution class: {}", class.sentence));

    if !class.resolves_rate {
        line(format!("Cramér–Rao bound: {}", recon::class::NO_BOUND));
        print!("{out}");
        return Ok(());
    }
    let model = match CrbModel::new(layout, &sigma) {
        Ok(m) => m,
        Err(e @ (ReconError::BadOption { .. } | ReconError::NonFinite { .. })) => {
            return Err(bad_input(format!("{}: {e}", args.layout.display())));
        }
        Err(e) => {
            line(format!("Cramér–Rao bound: not available ({e})"));
            print!("{out}");
            return Ok(());
        }
    };
    line(format!(
        "Cramér–Rao bound (1-σ per axis) at Ω = {} rad/s, noise {source}:",
        vec3(&args.rate)
    ));
    match model.at(&args.rate) {
        Ok(b) => {
            line(format!("  σ_L (m/s²):   {}", vec3(&b.accel)));
            line(format!("  Ω̇ (rad/s²):   {}", vec3(&b.ang_accel)));
            line(format!("  Ω (rad/s):    {}", vec3(&b.ang_rate)));
            line(format!("  √E|Ω̂ − Ω|² ≥ {:.4e} rad/s", b.rate_mse().sqrt()));
        }
        Err(e) => line(format!("  unbounded: {e}")),
    }
    let w = model.worst_direction();
    let rho = args.rate.norm();
    if w.singular {
        line(format!(
            "worst direction of Ω: {} (unbounded: Ω along it is not resolved to first order)",
            vec3(&w.direction)
        ));
    } else if rho > 0.0 {
        line(format!(
            "worst direction of Ω: {}; along it, at |Ω| = {rho:.4e} rad/s, the largest 1-σ \
             bound on Ω is {:.4e} rad/s",
            vec3(&w.direction),
            w.rate_sigma_at_unit_rate / rho
        ));
    } else {
        line(format!(
            "worst direction of Ω: {}; at |Ω| = 1 rad/s the largest 1-σ bound on Ω is {:.4e} \
             rad/s (it scales as 1/|Ω|)",
            vec3(&w.direction),
            w.rate_sigma_at_unit_rate
        ));
    }
    print!("{out}");
    Ok(())
}
