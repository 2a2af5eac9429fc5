//! Sensor-data CSV: `t` and one column per layout sensor, matched by name in any order, `t`
//! strictly increasing; read one row at a time ([`DataReader`]) or whole ([`read_data`]),
//! written row by row ([`DataWriter`]).

use std::fs::File;
use std::io::{self, BufReader, Read, Write};
use std::path::Path;

use kinematics::Layout;

use crate::FormatError;
use crate::layout::check_label;
use crate::table::{Table, WRITE_BLOCK, flush_rows, near_name_advice, open, write_row};

/// How the columns of a data file must match the layout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DataMatch {
    /// Accept (and ignore) columns that name no layout sensor.
    pub allow_extra: bool,
}

/// A streaming reader of a sensor-data CSV, matching columns to a layout by name.
pub struct DataReader<R: Read> {
    table: Table<R>,
    t_col: usize,
    /// File column of each layout sensor, in layout order.
    map: Vec<usize>,
    last_t: Option<f64>,
    /// The first sample's time, then the interval to the second (for [`first_interval`]).
    ///
    /// [`first_interval`]: Self::first_interval
    first_t: Option<f64>,
    first_interval: Option<f64>,
    rows: usize,
    /// `t`'s column then `map`, and the values read from them.
    cols: Vec<usize>,
    values: Vec<f64>,
}

impl DataReader<BufReader<File>> {
    /// Opens a data file for `layout`.
    pub fn open(
        path: impl AsRef<Path>,
        layout: &Layout,
        m: DataMatch,
    ) -> Result<Self, FormatError> {
        let path = path.as_ref();
        Self::new(open(path)?, &path.display().to_string(), layout, m)
    }
}

impl<R: Read> DataReader<R> {
    /// A reader of `source` (named `path` in errors) for `layout`.
    pub fn new(source: R, path: &str, layout: &Layout, m: DataMatch) -> Result<Self, FormatError> {
        let table = Table::new(source, path)?;
        let t_col = table.require("t", "sensor-data file")?;
        let mut map = Vec::with_capacity(layout.len());
        let missing: Vec<&str> = layout
            .names()
            .filter(|n| table.column(n).is_none())
            .collect();
        if !missing.is_empty() {
            let hint = missing
                .iter()
                .find_map(|n| table.near_name(n).map(|h| (n, h)))
                .map(|(n, h)| {
                    format!(
                        " (column '{}' {})",
                        crate::table::excerpt(h),
                        near_name_advice(n, Some("m/s²"))
                    )
                })
                .unwrap_or_default();
            return Err(FormatError::file(
                path,
                format!(
                    "no column for layout sensor{} {}{hint}",
                    if missing.len() > 1 { "s" } else { "" },
                    missing
                        .iter()
                        .map(|n| format!("'{n}'"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        for n in layout.names() {
            map.push(table.column(n).expect("checked above"));
        }
        if !m.allow_extra
            && let Some(extra) = table
                .header
                .iter()
                .find(|h| h.as_str() != "t" && layout.index_of(h).is_none())
        {
            return Err(FormatError::ExtraColumn {
                path: path.to_owned(),
                column: crate::table::excerpt(extra),
            });
        }
        let cols: Vec<usize> = std::iter::once(t_col).chain(map.iter().copied()).collect();
        Ok(Self {
            table,
            t_col,
            values: vec![0.0; cols.len()],
            cols,
            map,
            last_t: None,
            first_t: None,
            first_interval: None,
            rows: 0,
        })
    }

    /// Reads the next sample into `out` (layout order) and returns its time; `None` at the end.
    ///
    /// # Panics
    /// If `out` does not have one slot per layout sensor.
    pub fn next_into(&mut self, out: &mut [f64]) -> Result<Option<f64>, FormatError> {
        assert_eq!(out.len(), self.map.len(), "one output slot per sensor");
        if !self
            .table
            .next_sample_numbers(self.rows, &self.cols, &mut self.values)?
        {
            return Ok(None);
        }
        let t = self
            .table
            .check_time(self.t_col, self.values[0], &mut self.last_t)?;
        out.copy_from_slice(&self.values[1..]);
        match self.rows {
            0 => self.first_t = Some(t),
            1 => self.first_interval = self.first_t.map(|t0| t - t0),
            _ => {}
        }
        self.rows += 1;
        Ok(Some(t))
    }

    /// Samples read so far.
    pub fn samples(&self) -> usize {
        self.rows
    }

    /// The interval between the first two samples, s, once both are read (for a caller to
    /// question a file whose times look like milliseconds read as seconds).
    pub fn first_interval(&self) -> Option<f64> {
        self.first_interval
    }

    /// Values per sample: the number of layout sensors.
    pub fn width(&self) -> usize {
        self.map.len()
    }

    /// The file's name as used in errors.
    pub fn path(&self) -> &str {
        &self.table.path
    }

    /// The 1-based line of the last sample read.
    pub fn line(&self) -> u64 {
        self.table.line()
    }

    /// Bytes read from the source so far (for progress against the file's size).
    pub fn bytes_read(&self) -> u64 {
        self.table.consumed()
    }
}

/// A whole sensor-data file: times and one row of outputs (layout order) per sample.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Data {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Outputs, one row per sample, layout order.
    pub rows: Vec<Vec<f64>>,
}

/// Reads a whole sensor-data file for `layout`.
pub fn read_data(
    path: impl AsRef<Path>,
    layout: &Layout,
    m: DataMatch,
) -> Result<Data, FormatError> {
    let mut r = DataReader::open(path, layout, m)?;
    let mut d = Data::default();
    let mut row = vec![0.0; layout.len()];
    while let Some(t) = r.next_into(&mut row)? {
        d.t.push(t);
        d.rows.push(row.clone());
    }
    Ok(d)
}

/// Writes a sensor-data CSV row by row.
pub struct DataWriter<W: Write> {
    out: W,
    width: usize,
    /// Rows formatted but not yet handed to `out`.
    pending: Vec<u8>,
}

impl<W: Write> DataWriter<W> {
    /// Writes the header `t,<names>`.
    ///
    /// # Errors
    /// A name that would not read back as the same column (empty, `t`, with a comma, quote,
    /// line break or control character, starting with `#` or white space, or twice) is refused
    /// ([`io::ErrorKind::InvalidInput`]) before anything is written.
    pub fn new<'a>(mut out: W, names: impl IntoIterator<Item = &'a str>) -> io::Result<Self> {
        let names: Vec<&str> = names.into_iter().collect();
        let mut seen = std::collections::HashSet::new();
        for n in &names {
            check_label(n, "sensor name")
                .map_err(|m| io::Error::new(io::ErrorKind::InvalidInput, m))?;
            if !seen.insert(*n) {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("the sensor name '{n}' appears twice"),
                ));
            }
        }
        writeln!(out, "t,{}", names.join(","))?;
        Ok(Self {
            out,
            width: names.len(),
            pending: Vec::with_capacity(WRITE_BLOCK + 1024),
        })
    }

    /// Writes one sample.
    pub fn write(&mut self, t: f64, outputs: &[f64]) -> io::Result<()> {
        debug_assert_eq!(outputs.len(), self.width);
        write_row(&mut self.out, &mut self.pending, t, outputs.iter().copied())
    }

    /// Writes the rows still buffered, flushes and returns the writer. Rows are handed to the
    /// output in blocks, so only `finish` makes the last of them reach it: a writer dropped
    /// without `finish` loses them.
    pub fn finish(mut self) -> io::Result<W> {
        flush_rows(&mut self.out, &mut self.pending)?;
        self.out.flush()?;
        Ok(self.out)
    }
}
