//! Motion CSV: `t` and the nine [`MOTION_COLUMNS`], then any diagnostic columns; read one row
//! at a time ([`MotionReader`]) or whole ([`read_motion`]), written row by row
//! ([`MotionWriter`]).

use std::fs::File;
use std::io::{self, BufReader, Read, Write};
use std::path::Path;

use kinematics::Motion;

use crate::FormatError;
use crate::table::{Table, WRITE_BLOCK, flush_rows, format_row, open, write_row};

/// The motion columns after `t`, in the order of [`Motion::to_array`].
pub const MOTION_COLUMNS: [&str; 9] = [
    "accel_x",
    "accel_y",
    "accel_z",
    "ang_accel_x",
    "ang_accel_y",
    "ang_accel_z",
    "ang_rate_x",
    "ang_rate_y",
    "ang_rate_z",
];

/// A streaming reader of a motion CSV (extra columns after the ten are ignored).
pub struct MotionReader<R: Read> {
    table: Table<R>,
    cols: [usize; 10],
    last_t: Option<f64>,
    rows: usize,
}

impl MotionReader<BufReader<File>> {
    /// Opens a motion file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        let path = path.as_ref();
        Self::new(open(path)?, &path.display().to_string())
    }
}

impl<R: Read> MotionReader<R> {
    /// A reader of `source` (named `path` in errors).
    pub fn new(source: R, path: &str) -> Result<Self, FormatError> {
        let table = Table::new(source, path)?;
        let mut cols = [0; 10];
        cols[0] = table.require("t", "motion file")?;
        for (k, c) in MOTION_COLUMNS.iter().enumerate() {
            cols[k + 1] = table.require(c, "motion file")?;
        }
        Ok(Self {
            table,
            cols,
            last_t: None,
            rows: 0,
        })
    }

    /// Bytes read from the source so far.
    pub fn bytes_read(&self) -> u64 {
        self.table.consumed()
    }

    /// Reads the next sample; `None` at the end.
    pub fn next_sample(&mut self) -> Result<Option<(f64, Motion)>, FormatError> {
        let mut v = [0.0; 10];
        if !self
            .table
            .next_sample_numbers(self.rows, &self.cols, &mut v)?
        {
            return Ok(None);
        }
        let t = self
            .table
            .check_time(self.cols[0], v[0], &mut self.last_t)?;
        self.rows += 1;
        let m: &[f64; 9] = v[1..].try_into().expect("nine motion values");
        Ok(Some((t, Motion::from_array(m))))
    }
}

/// A whole motion file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MotionTable {
    /// Times, s.
    pub t: Vec<f64>,
    /// Samples.
    pub motion: Vec<Motion>,
}

/// Reads a whole motion file.
pub fn read_motion(path: impl AsRef<Path>) -> Result<MotionTable, FormatError> {
    let mut r = MotionReader::open(path)?;
    let mut m = MotionTable::default();
    while let Some((t, s)) = r.next_sample()? {
        m.t.push(t);
        m.motion.push(s);
    }
    Ok(m)
}

/// Writes a motion CSV row by row, with optional diagnostic columns after the ten.
pub struct MotionWriter<W: Write> {
    out: W,
    extra: usize,
    /// Rows formatted but not yet handed to `out`.
    pending: Vec<u8>,
}

impl<W: Write> MotionWriter<W> {
    /// Writes the header: `t`, [`MOTION_COLUMNS`], then `extra` column names.
    pub fn new(mut out: W, extra: &[&str]) -> io::Result<Self> {
        let mut header = String::from("t,");
        header.push_str(&MOTION_COLUMNS.join(","));
        for e in extra {
            header.push(',');
            header.push_str(e);
        }
        writeln!(out, "{header}")?;
        Ok(Self {
            out,
            extra: extra.len(),
            pending: Vec::with_capacity(WRITE_BLOCK + 1024),
        })
    }

    /// Writes one sample and its diagnostics (one value per extra column).
    pub fn write(&mut self, t: f64, m: &Motion, extra: &[f64]) -> io::Result<()> {
        debug_assert_eq!(extra.len(), self.extra);
        write_row(
            &mut self.out,
            &mut self.pending,
            t,
            m.to_array().into_iter().chain(extra.iter().copied()),
        )
    }

    /// The number of diagnostic columns after the ten.
    pub fn extra(&self) -> usize {
        self.extra
    }

    /// Writes rows formatted elsewhere by [`format_motion_row`] (with this writer's number of
    /// extra columns), after the rows written so far: the same bytes as writing them one by
    /// one. This lets another thread format rows while this one writes.
    pub fn write_formatted(&mut self, text: &[u8]) -> io::Result<()> {
        debug_assert!(text.is_empty() || text.ends_with(b"\n"), "whole rows only");
        if self.pending.len() + text.len() < WRITE_BLOCK {
            self.pending.extend_from_slice(text);
            return Ok(());
        }
        flush_rows(&mut self.out, &mut self.pending)?;
        self.out.write_all(text)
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

/// Appends one motion row to `text`, byte for byte as [`MotionWriter::write`] writes it (for
/// [`MotionWriter::write_formatted`]).
pub fn format_motion_row(text: &mut Vec<u8>, t: f64, m: &Motion, extra: &[f64]) {
    format_row(
        text,
        t,
        m.to_array().into_iter().chain(extra.iter().copied()),
    );
}
