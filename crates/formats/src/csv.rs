//! [`CsvTable`]: the table reader of every gyrofree file, for the small tables other crates
//! read (a reference rate, a column map, a timing table, a logger's CSV): the same header
//! rules, row width, quoting, comments, line ends, byte-order mark, line-length bound and the
//! same error messages as the layout, data and motion readers, so that every file of the
//! project is read, and refused, in the same words.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use crate::FormatError;
use crate::table::{Table, excerpt, near_name_advice, open};

/// A CSV file read row by row with gyrofree's rules (see `docs/formats.md`): columns by name,
/// every row as wide as the header, cells trimmed, `"…"` quoting, `#` comments and blank lines
/// skipped, a `;`/tab separator or a separator at the end of the lines refused with the reason.
///
/// ```
/// let text = "\u{feff}t,rate\r\n# a comment\r\n0,\"1.5\"\r\n";
/// let mut t = formats::CsvTable::new(text.as_bytes(), "r.csv").unwrap();
/// let (tc, rc) = (t.require("t", "reference", Some("seconds")).unwrap(), t.column("rate").unwrap());
/// assert!(t.next_row().unwrap());
/// assert_eq!((t.number(tc).unwrap(), t.number(rc).unwrap()), (0.0, 1.5));
/// assert!(!t.next_row().unwrap());
///
/// let e = formats::CsvTable::new("t;rate\n".as_bytes(), "r.csv").err().unwrap();
/// assert!(e.to_string().starts_with("r.csv, line 1: the header 't;rate' is one column"));
/// ```
pub struct CsvTable<R: Read> {
    table: Table<R>,
    rows: u64,
}

impl CsvTable<BufReader<File>> {
    /// Opens `path` and reads its header.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        let path = path.as_ref();
        Self::new(open(path)?, &path.display().to_string())
    }
}

impl<R: Read> CsvTable<R> {
    /// Reads the header of `source`; `path` names the file in errors.
    pub fn new(source: R, path: &str) -> Result<Self, FormatError> {
        Ok(Self {
            table: Table::new(source, path)?,
            rows: 0,
        })
    }

    /// The file, as errors name it.
    pub fn path(&self) -> &str {
        &self.table.path
    }

    /// The column names.
    pub fn header(&self) -> &[String] {
        &self.table.header
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.table.column(name)
    }

    /// The index of the required column `name` of this `what` (`"reference"`), or the error
    /// naming the header and a column that is `name` but for its case or a unit (`t (s)`),
    /// with `unit`, the unit gyrofree reads the column in, when one applies.
    pub fn require(
        &self,
        name: &str,
        what: &str,
        unit: Option<&str>,
    ) -> Result<usize, FormatError> {
        self.column(name).ok_or_else(|| {
            let hint = self
                .table
                .near_name(name)
                .map(|h| format!("; column '{}' {}", excerpt(h), near_name_advice(name, unit)))
                .unwrap_or_default();
            self.file_error(format!(
                "the {what} has no column '{name}' (header: {}){hint}",
                self.table.header_summary()
            ))
        })
    }

    /// The error about an optional column `name` that is missing while a column that is
    /// `name` but for its case or a unit is there (reading without it would silently change
    /// the result); `Ok(None)` when neither is there.
    pub fn optional(&self, name: &str, unit: Option<&str>) -> Result<Option<usize>, FormatError> {
        match (self.column(name), self.table.near_name(name)) {
            (Some(c), _) => Ok(Some(c)),
            (None, None) => Ok(None),
            (None, Some(h)) => Err(self.file_error(format!(
                "column '{}' {}",
                excerpt(h),
                near_name_advice(name, unit)
            ))),
        }
    }

    /// Reads the next row; `Ok(false)` at the end.
    pub fn next_row(&mut self) -> Result<bool, FormatError> {
        let more = self.table.next()?;
        self.rows += u64::from(more);
        Ok(more)
    }

    /// Rows read so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// The 1-based line of the current row.
    pub fn line(&self) -> u64 {
        self.table.line()
    }

    /// The text of cell `col` of the current row (trimmed, unquoted).
    pub fn text(&self, col: usize) -> Result<&str, FormatError> {
        self.table.text(col)
    }

    /// The finite number in cell `col` of the current row (the grammar of
    /// `str::parse::<f64>`), or the error naming the cell (empty, `NaN`, a decimal comma …).
    pub fn number(&self, col: usize) -> Result<f64, FormatError> {
        self.table.number(col)
    }

    /// [`number`](Self::number) for a time, which must exceed `last` (updated).
    pub fn time(&self, col: usize, last: &mut Option<f64>) -> Result<f64, FormatError> {
        let t = self.number(col)?;
        self.table.check_time(col, t, last)
    }

    /// An error about cell `col` of the current row.
    pub fn cell_error(&self, col: usize, message: impl Into<String>) -> FormatError {
        FormatError::cell(self.path(), self.line(), &self.table.header[col], message)
    }

    /// An error about the current row as a whole.
    pub fn line_error(&self, message: impl Into<String>) -> FormatError {
        FormatError::line(self.path(), self.line(), message)
    }

    /// An error about the file as a whole.
    pub fn file_error(&self, message: impl Into<String>) -> FormatError {
        FormatError::file(self.path(), message)
    }
}
