//! Import of device recordings into gyrofree's files: an array layout, a sensor-data CSV and a
//! reference-rate CSV.
//!
//! - [`from_mimu`]: a decoded MIMU4444BT recording ([`crate::mimu`]): the 24 accelerometer
//!   axes on the nominal geometry, grouped by IMU into units `imu1` … `imu8`, with the noise
//!   of each axis measured in the stillest 2-s window; data `t` (s from the first packet, from
//!   the unwrapped time stamps) and one column per axis; reference `Ω` = the mean of the eight
//!   gyroscopes, each corrected by its own bias (its mean over the same still window), and
//!   `saturated` = 1 where any gyro axis is within 2 % of full scale.
//! - [`from_csv`]: any logger's CSV through a column map (`source,target[,scale][,offset]`):
//!   `target` is `t`, a sensor of the given layout, or `ang_rate_x|y|z` for a reference;
//!   the value written is `scale·value + offset`, and `t` starts at 0. The map and the
//!   logger's file are read by `formats::CsvTable` (the rules and messages of every gyrofree
//!   file); columns of the logger's file that the map does not name are skipped, a column of
//!   the map other than those four is refused.

use std::io::Read;
use std::path::Path;

use formats::fmt_f64;
use kinematics::Vec3;

use crate::ArrayError;
use crate::evaluate::{Reference, stillest_window};
use crate::layout::ArrayLayout;
use crate::mimu::{self, IMUS, MimuRecording};

/// What an import produces.
#[derive(Clone, Debug)]
pub struct Imported {
    /// The layout (units, noise).
    pub layout: ArrayLayout,
    /// Times, s.
    pub t: Vec<f64>,
    /// Outputs per sample, layout order.
    pub rows: Vec<Vec<f64>>,
    /// The reference rate, when the device has one.
    pub reference: Option<Reference>,
    /// What the user should know, one sentence a line.
    pub notes: Vec<String>,
}

/// Samples of the still window that measures noise and gyro biases (2 s at 62.5 Hz).
pub const STILL_WINDOW: usize = 125;
/// A gyro axis within this fraction of full scale may be saturated.
pub const SATURATION_MARGIN: f64 = 0.02;

/// A MIMU4444BT recording as gyrofree files (see the module doc).
pub fn from_mimu(rec: &MimuRecording) -> Result<Imported, ArrayError> {
    let layout = mimu::nominal_layout();
    let rows: Vec<Vec<f64>> = rec.accel.iter().map(|a| a.to_vec()).collect();
    let mut notes = vec![format!(
        "{} packet{}, {} bytes skipped, {:.1} s",
        rec.packets,
        if rec.packets == 1 { "" } else { "s" },
        rec.skipped_bytes,
        rec.t.last().copied().unwrap_or(0.0)
    )];
    let (noise, bias) = match stillest_window(&rows, STILL_WINDOW) {
        Some((w0, sd)) if sd.iter().all(|s| *s > 0.0) => {
            let bias: Vec<Vec3> = (0..IMUS)
                .map(|k| {
                    rec.gyro[w0..w0 + STILL_WINDOW]
                        .iter()
                        .map(|g| g[k])
                        .sum::<Vec3>()
                        / STILL_WINDOW as f64
                })
                .collect();
            notes.push(format!(
                "still window t = {:.1}–{:.1} s: accelerometer noise median {:.4} m/s², gyro \
                 biases subtracted",
                rec.t[w0],
                rec.t[w0 + STILL_WINDOW - 1],
                crate::evaluate::quantile(&sd, 0.5)
            ));
            (Some(sd), bias)
        }
        _ => {
            notes.push(
                "no still window of 2 s with noise on every axis: no noise column, gyro biases \
                 not corrected"
                    .into(),
            );
            (None, vec![Vec3::zeros(); IMUS])
        }
    };
    let reference = Reference {
        t: rec.t.clone(),
        rate: rec
            .gyro
            .iter()
            .map(|g| g.iter().zip(&bias).map(|(g, b)| g - b).sum::<Vec3>() / IMUS as f64)
            .collect(),
        saturated: (0..rec.packets)
            .map(|i| rec.gyro_near_saturation(i, SATURATION_MARGIN))
            .collect(),
    };
    let mut a = ArrayLayout::plain(layout, noise);
    for (j, u) in a.unit.iter_mut().enumerate() {
        *u = format!("imu{}", j / 3 + 1);
    }
    Ok(Imported {
        layout: a,
        t: rec.t.clone(),
        rows,
        reference: Some(reference),
        notes,
    })
}

/// One entry of a column map.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnMap {
    /// Column of the source file.
    pub source: String,
    /// `t`, a sensor name or `ang_rate_x|y|z`.
    pub target: String,
    /// Multiplier.
    pub scale: f64,
    /// Added after scaling.
    pub offset: f64,
}

/// The columns a column map may have.
pub const MAP_COLUMNS: [&str; 4] = ["source", "target", "scale", "offset"];

/// Reads a column map CSV (`source,target[,scale][,offset]`; see [`parse_column_map`]).
pub fn read_column_map(path: impl AsRef<Path>) -> Result<Vec<ColumnMap>, ArrayError> {
    map_from_table(formats::CsvTable::open(path)?)
}

/// Parses a column map CSV (`source,target[,scale][,offset]`, an empty scale or offset is 1
/// or 0) from `source`, with the rules and messages of every gyrofree file
/// (`formats::CsvTable`); `name` names it in errors. Any other column is refused: a misspelt
/// `scale` would otherwise be dropped without a word.
pub fn parse_column_map(source: impl Read, name: &str) -> Result<Vec<ColumnMap>, ArrayError> {
    map_from_table(formats::CsvTable::new(source, name)?)
}

fn map_from_table<R: Read>(mut table: formats::CsvTable<R>) -> Result<Vec<ColumnMap>, ArrayError> {
    if let Some(other) = table
        .header()
        .iter()
        .find(|h| !MAP_COLUMNS.contains(&h.as_str()))
    {
        return Err(table
            .file_error(format!(
                "the map's column '{}' is none of {} (a map is source,target[,scale][,offset])",
                formats::excerpt(other),
                MAP_COLUMNS.join(", ")
            ))
            .into());
    }
    let src = table.require("source", "map", None)?;
    let tgt = table.require("target", "map", None)?;
    let (sc, of) = (table.column("scale"), table.column("offset"));
    let mut out = Vec::new();
    while table.next_row()? {
        let get = |k: Option<usize>, default: f64| -> Result<f64, ArrayError> {
            match k {
                Some(k) if !table.text(k)?.is_empty() => Ok(table.number(k)?),
                _ => Ok(default),
            }
        };
        let text = |k: usize| -> Result<String, ArrayError> {
            match table.text(k)? {
                "" => Err(table.cell_error(k, "the cell is empty").into()),
                c => Ok(c.to_owned()),
            }
        };
        out.push(ColumnMap {
            source: text(src)?,
            target: text(tgt)?,
            scale: get(sc, 1.0)?,
            offset: get(of, 0.0)?,
        });
    }
    if out.is_empty() {
        return Err(table.file_error("the map has no rows").into());
    }
    Ok(out)
}

/// Reads a logger's CSV file for `layout` through `map` (see [`from_csv`]).
pub fn read_csv(
    path: impl AsRef<Path>,
    layout: ArrayLayout,
    map: &[ColumnMap],
) -> Result<Imported, ArrayError> {
    csv_from_table(formats::CsvTable::open(path)?, layout, map)
}

/// Imports a logger's CSV from `source` (`name` in errors) for `layout` through `map`, read
/// with the rules and messages of every gyrofree file (`formats::CsvTable`); columns the map
/// does not name are skipped.
pub fn from_csv(
    source: impl Read,
    name: &str,
    layout: ArrayLayout,
    map: &[ColumnMap],
) -> Result<Imported, ArrayError> {
    csv_from_table(formats::CsvTable::new(source, name)?, layout, map)
}

fn csv_from_table<R: Read>(
    mut table: formats::CsvTable<R>,
    layout: ArrayLayout,
    map: &[ColumnMap],
) -> Result<Imported, ArrayError> {
    let source = |m: &ColumnMap| -> Result<usize, ArrayError> {
        Ok(table.require(&m.source, "logger's file", None)?)
    };
    let mut t_col = None;
    let mut sensor_col = vec![None; layout.layout.len()];
    let mut rate_col = [None; 3];
    for (k, m) in map.iter().enumerate() {
        if map[..k].iter().any(|e| e.target == m.target) {
            return Err(ArrayError::Input(format!(
                "the map names the target '{}' twice",
                formats::excerpt(&m.target)
            )));
        }
        let c = (source(m)?, m.scale, m.offset);
        match m.target.as_str() {
            "t" => t_col = Some(c),
            "ang_rate_x" => rate_col[0] = Some(c),
            "ang_rate_y" => rate_col[1] = Some(c),
            "ang_rate_z" => rate_col[2] = Some(c),
            s => match layout.layout.index_of(s) {
                Some(j) => sensor_col[j] = Some(c),
                None => {
                    return Err(ArrayError::Input(format!(
                        "the map's target '{}' is neither t, ang_rate_x|y|z nor a sensor of \
                         the layout",
                        formats::excerpt(s)
                    )));
                }
            },
        }
    }
    let Some(t_col) = t_col else {
        return Err(ArrayError::Input("the map has no target 't'".into()));
    };
    if let Some(j) = sensor_col.iter().position(Option::is_none) {
        return Err(ArrayError::Input(format!(
            "the map names no column for sensor '{}'",
            layout.layout.sensors()[j].name()
        )));
    }
    let sensor_col: Vec<(usize, f64, f64)> = sensor_col.into_iter().flatten().collect();
    let with_rate = rate_col.iter().all(Option::is_some);
    if rate_col.iter().any(Option::is_some) && !with_rate {
        return Err(ArrayError::Input(
            "a reference needs all three of ang_rate_x, ang_rate_y, ang_rate_z".into(),
        ));
    }
    let rate_col: Vec<(usize, f64, f64)> = rate_col.into_iter().flatten().collect();
    let (mut t, mut rows, mut rate) = (Vec::new(), Vec::new(), Vec::new());
    while table.next_row()? {
        let get = |(k, s, o): (usize, f64, f64)| -> Result<f64, ArrayError> {
            let value = table.number(k)?;
            // The map's scale and offset can take a finite value beyond the doubles.
            let mapped = s * value + o;
            if mapped.is_finite() {
                Ok(mapped)
            } else {
                Err(table
                    .cell_error(
                        k,
                        format!(
                            "{} × {} + {} (the map's scale and offset) overflows",
                            fmt_f64(value),
                            fmt_f64(s),
                            fmt_f64(o)
                        ),
                    )
                    .into())
            }
        };
        let ti = get(t_col)?;
        if let Some(&prev) = t.last()
            && ti <= prev
        {
            return Err(table
                .cell_error(
                    t_col.0,
                    format!(
                        "time {} does not increase (previous {}, after the map's scale and \
                         offset)",
                        fmt_f64(ti),
                        fmt_f64(prev)
                    ),
                )
                .into());
        }
        t.push(ti);
        rows.push(
            sensor_col
                .iter()
                .map(|&c| get(c))
                .collect::<Result<Vec<f64>, _>>()?,
        );
        if with_rate {
            let r: Vec<f64> = rate_col.iter().map(|&c| get(c)).collect::<Result<_, _>>()?;
            rate.push(Vec3::new(r[0], r[1], r[2]));
        }
    }
    if t.is_empty() {
        return Err(table.file_error("the file has no samples").into());
    }
    let t0 = t[0];
    t.iter_mut().for_each(|x| *x -= t0);
    let n = t.len();
    Ok(Imported {
        layout,
        reference: with_rate.then(|| Reference {
            t: t.clone(),
            rate,
            saturated: vec![false; n],
        }),
        t,
        rows,
        notes: vec![format!("{n} rows")],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_logger_csv_through_a_column_map() {
        let layout = ArrayLayout::plain(simgen::random_layout(9, 0.1, 1), None);
        let names: Vec<String> = layout.layout.names().map(str::to_owned).collect();
        let mut map = "source,target,scale\ntime_ms,t,0.001\n".to_string();
        let mut header = "time_ms".to_string();
        for (k, n) in names.iter().enumerate() {
            map.push_str(&format!("ch{k},{n},2\n"));
            header.push_str(&format!(",ch{k}"));
        }
        map.push_str("gx,ang_rate_x,\ngy,ang_rate_y,\ngz,ang_rate_z,\n");
        header.push_str(",gx,gy,gz");
        let mut text = header + "\n";
        for i in 0..3 {
            let row: Vec<String> = (0..12).map(|k| (i * 10 + k).to_string()).collect();
            text.push_str(&format!("{},{}\n", 1000 + 16 * i, row.join(",")));
        }
        let m = parse_column_map(map.as_bytes(), "map.csv").unwrap();
        let imp = from_csv(text.as_bytes(), "log.csv", layout.clone(), &m).unwrap();
        // 1.016 − 1.000 in f64: rounding of the offset, far below a step.
        for (t, want) in imp.t.iter().zip([0.0, 0.016, 0.032]) {
            assert!((t - want).abs() < 1e-12, "{t}");
        }
        assert_eq!(imp.rows[1][2], 2.0 * 12.0);
        let r = imp.reference.unwrap();
        assert_eq!(r.rate[2], Vec3::new(29.0, 30.0, 31.0));
        // A map naming a missing column, or missing a sensor.
        let e = from_csv(
            text.replace("ch3", "cx").as_bytes(),
            "log.csv",
            layout.clone(),
            &m,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("no column 'ch3'"), "{e}");
        let short = parse_column_map("source,target\ntime_ms,t\n".as_bytes(), "m.csv").unwrap();
        let e = from_csv(text.as_bytes(), "log.csv", layout.clone(), &short)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column for sensor"), "{e}");
        // A target mapped twice, and a scale that takes a value beyond the doubles (it had
        // written `inf` into the data).
        let twice =
            parse_column_map(format!("{map}ch0,{},\n", names[0]).as_bytes(), "m.csv").unwrap();
        let e = from_csv(text.as_bytes(), "log.csv", layout.clone(), &twice)
            .unwrap_err()
            .to_string();
        assert!(e.contains("twice"), "{e}");
        let huge = parse_column_map(map.replace(",2\n", ",1e308\n").as_bytes(), "m.csv").unwrap();
        let e = from_csv(text.as_bytes(), "log.csv", layout, &huge)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2, column 'ch2': 2 × 1e308 + 0 (the map's scale"),
            "{e}"
        );
    }
}
