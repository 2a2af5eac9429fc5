//! `gyrofree import iso-mme`: accelerometer channels of an ISO-MME test folder as a gyrofree
//! sensor-data CSV.
//!
//! `--map` is a CSV with columns `name,code`: the layout sensor each channel code feeds (one
//! row per sensor; `#` comments allowed). Every mapped channel must exist, be an acceleration
//! (`m/(s*s)` and its spellings, or `g`, converted to m/s²; a channel without a unit is taken
//! as m/(s·s)), and share one time axis (sampling interval, time of first sample, number of
//! samples) with the others. A `NOVALUE` sample is refused by name: a data CSV holds no gaps.
//! The data CSV has `t = t0 + i·dt` and one column per map row, in map order.

use std::path::PathBuf;

use impact::isomme::{ChannelIn, accel_unit_factor, read_folder};

use crate::cmd::filter::{next_record, open_csv};
use crate::error::{CliResult, bad_input};
use crate::output::{Outputs, write_error};

/// Flags of `gyrofree import iso-mme`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example:\n  gyrofree import iso-mme tests/T001 --map map.csv --data data.csv\n\n\
                        map.csv:\n  name,code\n  ox,11HEAD0000H3ACXA\n  oy,11HEAD0000H3ACYA"
)]
pub struct Args {
    /// The ISO-MME test folder (holding `T.mme` and `Channel/`).
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// CSV `name,code`: layout sensor name and channel code, one row per sensor.
    #[arg(long, value_name = "MAP.csv")]
    pub map: PathBuf,
    /// The sensor-data CSV to write.
    #[arg(long, value_name = "D.csv")]
    pub data: PathBuf,
}

fn read_map(path: &std::path::Path) -> CliResult<Vec<(String, String)>> {
    let mut input = open_csv(path)?;
    let (shown, header) = (input.shown.clone(), input.header.clone());
    let col = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            bad_input(format!(
                "{shown} has no column '{name}' (it needs name,code)"
            ))
        })
    };
    let (cn, cc) = (col("name")?, col("code")?);
    let mut rows: Vec<(String, String)> = Vec::new();
    let mut rec = csv::StringRecord::new();
    while next_record(&mut input, &mut rec)? {
        let line = rec.position().map_or(0, |p| p.line());
        let name = rec.get(cn).unwrap_or("").to_owned();
        let code = rec.get(cc).unwrap_or("").to_owned();
        if name.is_empty() || name == "t" {
            return Err(bad_input(format!(
                "{shown}, line {line}: a sensor name must be given and not be 't'"
            )));
        }
        impact::isomme::check_code(&code)
            .map_err(|e| bad_input(format!("{shown}, line {line}: {e}")))?;
        if let Some(prev) = rows.iter().find(|r| r.0 == name) {
            return Err(bad_input(format!(
                "{shown}, line {line}: sensor '{}' is mapped twice",
                prev.0
            )));
        }
        rows.push((name, code));
    }
    if rows.is_empty() {
        return Err(bad_input(format!("{shown} maps no sensor")));
    }
    Ok(rows)
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let map = read_map(&args.map)?;
    let test = read_folder(&args.dir).map_err(|e| bad_input(e.to_string()))?;
    let mut picked: Vec<(&str, &ChannelIn, f64)> = Vec::with_capacity(map.len());
    for (name, code) in &map {
        let ch = test
            .channels
            .iter()
            .find(|c| c.code.eq_ignore_ascii_case(code))
            .ok_or_else(|| {
                let known: Vec<&str> = test.channels.iter().map(|c| c.code.as_str()).collect();
                bad_input(format!(
                    "{}: no channel {code} for sensor '{name}' (the test has {})",
                    args.dir.display(),
                    if known.is_empty() {
                        "no channels".to_owned()
                    } else {
                        known.join(", ")
                    }
                ))
            })?;
        let unit = ch.unit.as_deref().unwrap_or("m/(s*s)");
        let factor = accel_unit_factor(unit).ok_or_else(|| {
            bad_input(format!(
                "{}: channel {code} has unit '{unit}', not an acceleration (m/(s*s) or g)",
                ch.path
            ))
        })?;
        if let Some(k) = ch.values.iter().position(Option::is_none) {
            return Err(bad_input(format!(
                "{}: channel {code} has NOVALUE at sample {}; a data CSV holds no gaps",
                ch.path,
                k + 1
            )));
        }
        picked.push((name, ch, factor));
    }
    let (_, first, _) = picked[0];
    for (_, ch, _) in &picked[1..] {
        let same = ch.values.len() == first.values.len()
            && (ch.dt - first.dt).abs() <= 1e-9 * first.dt
            && (ch.t0 - first.t0).abs() <= 1e-6 * first.dt;
        if !same {
            return Err(bad_input(format!(
                "channels {} ({} samples, interval {} s, first at {} s) and {} ({} samples, \
                 interval {} s, first at {} s) have different time axes; resampling is not done",
                first.code,
                first.values.len(),
                first.dt,
                first.t0,
                ch.code,
                ch.values.len(),
                ch.dt,
                ch.t0
            )));
        }
    }
    // Every file read is an input the output must not replace.
    let channel_paths: Vec<PathBuf> = test
        .channels
        .iter()
        .map(|c| PathBuf::from(&c.path))
        .collect();
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("--map", &args.map)];
    inputs.extend(channel_paths.iter().map(|p| ("DIR", p.as_path())));
    let out = Outputs::new(&inputs, &[("--data", &args.data)])?;
    let err = write_error(&args.data);
    let mut w = formats::DataWriter::new(out.create(&args.data)?, picked.iter().map(|p| p.0))
        .map_err(&err)?;
    let mut row = vec![0.0; picked.len()];
    for i in 0..first.values.len() {
        for (slot, (_, ch, f)) in row.iter_mut().zip(&picked) {
            *slot = ch.values[i].expect("checked above") * f;
        }
        w.write(first.t0 + i as f64 * first.dt, &row)
            .map_err(&err)?;
    }
    w.finish().map_err(&err)?.commit()?;
    eprintln!(
        "imported {} channels of {} samples (interval {} s) from test {}: {}",
        picked.len(),
        first.values.len(),
        formats::fmt_f64(first.dt),
        test.test,
        args.data.display()
    );
    Ok(())
}
