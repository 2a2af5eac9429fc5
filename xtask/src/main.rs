//! `cargo xtask <task>`: project automation.
//!
//! - `ci`: the steps of `.ci/run` (fmt check, clippy with `-D warnings`, the crate docs with
//!   `-D warnings`, the README's test command), run locally.
//! - `tidy`: repository rules that code review would otherwise police: every Rust file opens with
//!   a `//!` doc, and crates depend only downward in the layer order of `docs/ARCHITECTURE.md`.
//!   The same rules run as this crate's test `the_repository_is_tidy`, part of the README's
//!   test command.
//! - `report-calib`: Monte Carlo of calibration uncertainty against the reported 1-σ.
//! - `report-noise`: reconstruction error under noise against the Cramér–Rao bound.
//! - `report-mounting`: special arrangements under mounting errors, closed form vs general.
//! - `report-filter`: the recursive estimators (filter, smoother) against the per-sample
//!   solvers and the bounds (docs/filtering.md).
//! - `report-mimu`: the real MIMU4444BT recording, step by step (a thin call of crate `arrays`).
//! - `mc-array [--draws N] [--seed S]`: Monte Carlo of the array's dynamic fit against its
//!   reported 1-σ (simulated arrays; non-zero exit outside the bounds).
//! - `bench-e2e`: `reconstruct` end to end against the NumPy script, and batches.
//! - `fuzz [--seconds N] [--asan] [TARGET...]`: the cargo-fuzz targets of `fuzz/` (see
//!   `docs/reliability.md`).

mod bench_e2e;
mod fuzz;
mod mc_array;
mod report_calib;
mod report_filter;
mod report_mimu;
mod report_mounting;
mod report_noise;

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The crates in layer order: a crate may depend only on crates before it.
const LAYERS: [&str; 12] = [
    "kinematics",
    "testkit",
    "simgen",
    "impact",
    "formats",
    "calib",
    "recon",
    "layouts",
    "engine",
    "arrays",
    "gyrofree",
    "gyrofree-python",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

fn cargo(args: &[&str]) -> Result<()> {
    cargo_with(&[], args)
}

/// `cargo args` with the environment variables `env` set.
fn cargo_with(env: &[(&str, &str)], args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    eprintln!("$ cargo {}", args.join(" "));
    let status = Command::new(cargo)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root())
        .status()
        .context("cannot run cargo")?;
    if !status.success() {
        bail!("cargo {} failed", args.join(" "));
    }
    Ok(())
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let p = entry?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') {
                rust_files(&p, out)?;
            }
        } else if name.ends_with(".rs") {
            out.push(p);
        }
    }
    Ok(())
}

fn tidy() -> Result<()> {
    let root = root();
    let mut files = Vec::new();
    rust_files(&root.join("crates"), &mut files)?;
    rust_files(&root.join("xtask"), &mut files)?;
    let mut problems = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f)?;
        if !text.starts_with("//!") {
            problems.push(format!("{} does not open with a `//!` doc", f.display()));
        }
    }
    for dir in std::fs::read_dir(root.join("crates"))? {
        let manifest = dir?.path().join("Cargo.toml");
        let Ok(text) = std::fs::read_to_string(&manifest) else {
            continue;
        };
        let name = text
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .and_then(|l| l.strip_suffix('"'))
            .unwrap_or("");
        let Some(level) = LAYERS.iter().position(|l| *l == name) else {
            problems.push(format!("crate {name} is not in the layer list of xtask"));
            continue;
        };
        let mut section = "";
        for line in text.lines() {
            if line.starts_with('[') {
                section = line;
                continue;
            }
            if section != "[dependencies]" {
                continue;
            }
            let dep = line.split(['.', ' ', '=']).next().unwrap_or("");
            if let Some(d) = LAYERS.iter().position(|l| *l == dep)
                && d >= level
            {
                problems.push(format!("{name} depends on {dep}, which is not below it"));
            }
        }
    }
    if problems.is_empty() {
        eprintln!("tidy: {} Rust files, layering respected", files.len());
        Ok(())
    } else {
        bail!("tidy found problems:\n  {}", problems.join("\n  "))
    }
}

fn main() -> Result<()> {
    let task = std::env::args().nth(1).unwrap_or_default();
    let rest: Vec<String> = std::env::args().skip(2).collect();
    match task.as_str() {
        "ci" => {
            cargo(&["fmt", "--all", "--", "--check"])?;
            cargo(&[
                "clippy",
                "--workspace",
                "--all-targets",
                "--",
                "-D",
                "warnings",
            ])?;
            cargo_with(
                &[("RUSTDOCFLAGS", "-D warnings")],
                &["doc", "--workspace", "--no-deps", "-q"],
            )?;
            tidy()?;
            cargo(&["test", "--workspace"])?;
            cargo(&["test", "--workspace", "--benches", "-q"])
        }
        "tidy" => tidy(),
        "report-calib" => report_calib::run(&rest),
        "report-filter" => report_filter::run(&rest),
        "report-noise" => report_noise::run(&rest),
        "report-mounting" => report_mounting::run(&rest),
        "report-mimu" => report_mimu::run(&rest),
        "mc-array" => mc_array::run(&rest),
        "bench-e2e" => bench_e2e::run(&rest),
        "fuzz" => fuzz::run(&root(), &rest),
        _ => bail!(
            "usage: cargo xtask <ci|tidy|report-calib|report-noise|report-mounting|report-filter|report-mimu|mc-array|bench-e2e|fuzz> [args]"
        ),
    }
}

#[cfg(test)]
mod tests {
    /// The tidy rules run with the README's test command, so CI needs no separate build of
    /// this crate for them (`cargo run -p xtask` resolves the workspace's features without the
    /// dev-dependencies and would compile faer and everything above it once more).
    #[test]
    fn the_repository_is_tidy() {
        if let Err(e) = super::tidy() {
            panic!("{e:#}");
        }
    }
}
