//! The CSV table every reader is built on: one header line matched by column name, `#` comment
//! lines and blank lines skipped, cells trimmed of ASCII white space, every row as wide as the
//! header, fields optionally in double quotes (`""` for a quote inside; a field may not span
//! lines), line ends `\n`, `\r\n` or `\r`, a UTF-8 byte-order mark ignored.
//!
//! Rows are split in place, as byte ranges of one reusable buffer: no allocation per row or
//! field. A line is at most [`MAX_LINE`] bytes and a header at most [`MAX_FIELDS`] columns, so
//! memory stays bounded whatever the input (a file of NUL bytes without a line end is refused
//! after `MAX_LINE` bytes, not read into memory).

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Write};
use std::path::Path;

use crate::FormatError;
use crate::number::{fmt_f64, parse_f64, parse_partial, write_f64};

/// Longest line accepted, bytes (1 MiB: a row of 40 000 numbers).
pub const MAX_LINE: usize = 1 << 20;
/// Most columns a header may have.
pub const MAX_FIELDS: usize = 10_000;
/// Bytes asked of the source per read.
const CHUNK: usize = 64 << 10;
/// Longest cell text quoted in an error message, characters.
const EXCERPT: usize = 40;

pub(crate) fn open(path: &Path) -> Result<BufReader<File>, FormatError> {
    File::open(path)
        .map(|f| BufReader::with_capacity(CHUNK, f))
        .map_err(|source| FormatError::Open {
            path: path.display().to_string(),
            source,
        })
}

/// `text`, cut to `EXCERPT` (40) characters with an ellipsis, for an error message.
pub fn excerpt(text: &str) -> String {
    match text.char_indices().nth(EXCERPT) {
        Some((i, _)) => format!("{}…", &text[..i]),
        None => text.to_owned(),
    }
}

/// The physical lines of a source, as ranges of one buffer that grows to at most
/// `MAX_LINE + CHUNK` bytes.
struct Lines<R> {
    src: R,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    /// Lines returned so far (the last one's 1-based number).
    lines: u64,
    /// Bytes taken from the source so far.
    consumed: u64,
    bom_checked: bool,
}

enum LineError {
    TooLong,
    Io(io::Error),
}

impl<R: Read> Lines<R> {
    fn new(src: R) -> Self {
        Self {
            src,
            // Two chunks: after the unread rest of a line moves to the front, a read still
            // asks for at least a chunk, and a `BufReader` of a chunk (as `open` makes) then
            // reads straight into this buffer instead of copying through its own.
            buf: vec![0; 2 * CHUNK],
            start: 0,
            end: 0,
            eof: false,
            lines: 0,
            consumed: 0,
            bom_checked: false,
        }
    }

    /// The next line without its terminator, as a range of `self.buf`; `None` at the end.
    fn next_line(&mut self) -> Result<Option<(usize, usize)>, LineError> {
        let mut searched = 0;
        loop {
            if !self.bom_checked && (self.end - self.start >= 3 || self.eof) {
                self.bom_checked = true;
                if self.buf[self.start..self.end].starts_with(b"\xEF\xBB\xBF") {
                    self.start += 3;
                }
            }
            if self.bom_checked {
                let hay = &self.buf[self.start + searched..self.end];
                if let Some(i) = memchr::memchr2(b'\n', b'\r', hay) {
                    let at = self.start + searched + i;
                    let cr = self.buf[at] == b'\r';
                    if !(cr && at + 1 == self.end && !self.eof) {
                        let line = (self.start, at);
                        let mut next = at + 1;
                        if cr && next < self.end && self.buf[next] == b'\n' {
                            next += 1;
                        }
                        self.start = next;
                        self.lines += 1;
                        return Ok(Some(line));
                    }
                    // A `\r` last in the buffer: `\r\n` or `\r` is decided by the next byte.
                    searched = at - self.start;
                } else {
                    searched = self.end - self.start;
                }
                if self.eof {
                    if self.start == self.end {
                        return Ok(None);
                    }
                    let line = (self.start, self.end);
                    self.start = self.end;
                    self.lines += 1;
                    return Ok(Some(line));
                }
            }
            if self.end - self.start > MAX_LINE {
                return Err(LineError::TooLong);
            }
            self.fill().map_err(LineError::Io)?;
        }
    }

    fn fill(&mut self) -> io::Result<()> {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        if self.end == self.buf.len() {
            let n = (self.buf.len() * 2).min(MAX_LINE + CHUNK);
            self.buf.resize(n.max(self.end + 1), 0);
        }
        loop {
            match self.src.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(());
                }
                Ok(n) => {
                    self.end += n;
                    self.consumed += n as u64;
                    return Ok(());
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }
}

/// A CSV reader with the header already split, and line tracking.
pub(crate) struct Table<R: Read> {
    pub(crate) path: String,
    lines: Lines<R>,
    pub(crate) header: Vec<String>,
    /// Fields of the current row: ranges of `lines.buf`, or of `scratch` when `quoted`.
    bounds: Vec<(usize, usize)>,
    quoted: bool,
    scratch: Vec<u8>,
    /// 1-based line of the current row.
    line: u64,
    /// The numbers of the current row, one per column (reused).
    row: Vec<f64>,
}

/// Why a line could not be split into fields.
enum SplitError {
    /// More fields than allowed: the count.
    TooMany(usize),
    /// A quoted field left open, or text after a closing quote: field index and message.
    Quote(usize, &'static str),
}

impl<R: Read> Table<R> {
    pub(crate) fn new(source: R, path: &str) -> Result<Self, FormatError> {
        let mut t = Self {
            path: path.to_owned(),
            lines: Lines::new(source),
            header: Vec::new(),
            bounds: Vec::new(),
            quoted: false,
            scratch: Vec::new(),
            line: 0,
            row: Vec::new(),
        };
        if !t.read_row(MAX_FIELDS, true)? {
            return Err(FormatError::file(path, "the file has no header line"));
        }
        let mut header = Vec::with_capacity(t.bounds.len());
        for i in 0..t.bounds.len() {
            let name = std::str::from_utf8(t.field(i)).map_err(|_| {
                FormatError::line(
                    path,
                    t.line,
                    format!("header column {} is not valid UTF-8", i + 1),
                )
            })?;
            header.push(name.to_owned());
        }
        if let [only] = header.as_slice()
            && let Some(message) = foreign_header(only)
        {
            return Err(FormatError::line(path, t.line, message));
        }
        let mut seen = HashMap::new();
        for (i, h) in header.iter().enumerate() {
            if h.is_empty() {
                let hint = if i + 1 == header.len() {
                    " (a separator at the end of the line?)"
                } else {
                    ""
                };
                return Err(FormatError::line(
                    path,
                    t.line,
                    format!("header column {} has no name{hint}", i + 1),
                ));
            }
            if let Some(j) = seen.insert(h.as_str(), i) {
                return Err(FormatError::line(
                    path,
                    t.line,
                    format!(
                        "the header names column '{}' twice (columns {} and {})",
                        excerpt(h),
                        j + 1,
                        i + 1
                    ),
                ));
            }
        }
        t.header = header;
        Ok(t)
    }

    pub(crate) fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// The header as a short text for an error message (the first columns and the count).
    pub(crate) fn header_summary(&self) -> String {
        const SHOWN: usize = 12;
        let names: Vec<String> = self.header.iter().take(SHOWN).map(|h| excerpt(h)).collect();
        if self.header.len() > SHOWN {
            format!("{},… ({} columns)", names.join(","), self.header.len())
        } else {
            names.join(",")
        }
    }

    pub(crate) fn require(&self, name: &str, what: &str) -> Result<usize, FormatError> {
        self.column(name).ok_or_else(|| {
            let hint = self
                .near_name(name)
                .map(|h| {
                    format!(
                        "; column '{}' {}",
                        excerpt(h),
                        near_name_advice(name, unit_of(name))
                    )
                })
                .unwrap_or_default();
            FormatError::file(
                &self.path,
                format!(
                    "the {what} has no column '{name}' (header: {}){hint}",
                    self.header_summary()
                ),
            )
        })
    }

    /// A header column that is not `name` but would be without its case or a unit after it
    /// (`T`, `t (s)`, `a1 [m/s^2]`): named in the error about a missing `name`.
    pub(crate) fn near_name(&self, name: &str) -> Option<&str> {
        similar_column(&self.header, name)
    }

    /// Reads the next row; `Ok(false)` at the end.
    pub(crate) fn next(&mut self) -> Result<bool, FormatError> {
        let width = self.header.len();
        self.read_row(width, false)
    }

    /// Reads the next row as numbers into `out` (one slot per header column) in one pass over
    /// the line, without splitting it first: `Ok(Some(true))` when every cell was a finite
    /// number; `Ok(Some(false))` when some cell was not (the row is then split as usual, for
    /// [`number`](Self::number) to name the cell at fault or [`text`](Self::text) to read it);
    /// `Ok(None)` at the end.
    pub(crate) fn next_numbers(&mut self, out: &mut [f64]) -> Result<Option<bool>, FormatError> {
        debug_assert_eq!(out.len(), self.header.len());
        let Some((a, b)) = self.next_range()? else {
            return Ok(None);
        };
        if parse_numbers(&self.lines.buf[a..b], out) {
            return Ok(Some(true));
        }
        self.split_current(a, b, out.len(), false)?;
        Ok(Some(false))
    }

    /// Reads the next line that is neither blank nor a comment and splits it into at most
    /// `limit` fields (exactly `limit` unless `header`).
    fn read_row(&mut self, limit: usize, header: bool) -> Result<bool, FormatError> {
        match self.next_range()? {
            Some((a, b)) => self.split_current(a, b, limit, header).map(|()| true),
            None => Ok(false),
        }
    }

    /// The next line that is neither blank nor a comment, as a range of the buffer (its number
    /// in `self.line`); `None` at the end.
    fn next_range(&mut self) -> Result<Option<(usize, usize)>, FormatError> {
        loop {
            let (a, b) = match self.lines.next_line() {
                Ok(Some(r)) => r,
                Ok(None) => return Ok(None),
                Err(LineError::TooLong) => {
                    return Err(FormatError::line(
                        &self.path,
                        self.lines.lines + 1,
                        format!("the line is longer than {MAX_LINE} bytes (is this a CSV file?)"),
                    ));
                }
                Err(LineError::Io(source)) => {
                    return Err(FormatError::Open {
                        path: self.path.clone(),
                        source,
                    });
                }
            };
            self.line = self.lines.lines;
            if !skip(&self.lines.buf[a..b]) {
                return Ok(Some((a, b)));
            }
        }
    }

    /// Splits the line `buf[a..b]` into its fields (see [`read_row`](Self::read_row)).
    fn split_current(
        &mut self,
        a: usize,
        b: usize,
        limit: usize,
        header: bool,
    ) -> Result<(), FormatError> {
        let line = &self.lines.buf[a..b];
        let split = if memchr::memchr(b'"', line).is_none() {
            self.quoted = false;
            split_plain(line, a, limit, &mut self.bounds)
        } else {
            self.quoted = true;
            split_quoted(line, limit, &mut self.bounds, &mut self.scratch)
        };
        match split {
            Ok(()) if header || self.bounds.len() == limit => Ok(()),
            Ok(()) => {
                let n = self.bounds.len();
                let hint = (n == 1)
                    .then(|| foreign_row_hint(&self.lines.buf[a..b]))
                    .flatten()
                    .unwrap_or_default();
                Err(FormatError::line(
                    &self.path,
                    self.line,
                    format!("{}{hint}", self.width_message(n)),
                ))
            }
            Err(SplitError::TooMany(n)) if header => Err(FormatError::line(
                &self.path,
                self.line,
                format!("the header has {n} columns, more than the {MAX_FIELDS} allowed"),
            )),
            Err(SplitError::TooMany(n)) => {
                let line = &self.lines.buf[a..b];
                let (_, end) = trim(line, 0, line.len());
                let hint = if n == limit + 1 && end > 0 && line[end - 1] == b',' {
                    " (a separator at the end of the line?)"
                } else {
                    ""
                };
                Err(FormatError::line(
                    &self.path,
                    self.line,
                    format!("{}{hint}", self.width_message(n)),
                ))
            }
            Err(SplitError::Quote(k, message)) => Err(match self.header.get(k) {
                Some(name) if !header => FormatError::cell(&self.path, self.line, name, message),
                _ => {
                    FormatError::line(&self.path, self.line, format!("field {}: {message}", k + 1))
                }
            }),
        }
    }

    fn width_message(&self, n: usize) -> String {
        format!("{n} fields where the header has {}", self.header.len())
    }

    /// Reads the next sample row of a data or motion file: the numbers of columns `cols` into
    /// `out` (same length); `Ok(false)` at the end, an error when the file ends before its
    /// first sample (`rows` read so far) or a cell of `cols` is not a finite number.
    #[inline]
    pub(crate) fn next_sample_numbers(
        &mut self,
        rows: usize,
        cols: &[usize],
        out: &mut [f64],
    ) -> Result<bool, FormatError> {
        let mut row = std::mem::take(&mut self.row);
        row.resize(self.header.len(), 0.0);
        let read = self.next_numbers(&mut row);
        let result = match read {
            Err(e) => Err(e),
            Ok(None) if rows == 0 => Err(FormatError::file(&self.path, "the file has no samples")),
            Ok(None) => Ok(false),
            Ok(Some(true)) => {
                for (o, &c) in out.iter_mut().zip(cols) {
                    *o = row[c];
                }
                Ok(true)
            }
            Ok(Some(false)) => out
                .iter_mut()
                .zip(cols)
                .try_for_each(|(o, &c)| self.number(c).map(|x| *o = x))
                .map(|()| true),
        };
        self.row = row;
        result
    }

    /// Checks the time `t` of column `col` of the current row, which must exceed `last`
    /// (updated).
    #[inline]
    pub(crate) fn check_time(
        &self,
        col: usize,
        t: f64,
        last: &mut Option<f64>,
    ) -> Result<f64, FormatError> {
        if let Some(prev) = *last
            && t <= prev
        {
            return Err(FormatError::cell(
                &self.path,
                self.line(),
                &self.header[col],
                format!(
                    "time {} does not increase (previous {})",
                    fmt_f64(t),
                    fmt_f64(prev)
                ),
            ));
        }
        *last = Some(t);
        Ok(t)
    }

    /// The 1-based line of the current row.
    pub(crate) fn line(&self) -> u64 {
        self.line
    }

    /// Bytes read from the source so far.
    pub(crate) fn consumed(&self) -> u64 {
        self.lines.consumed
    }

    /// The bytes of field `col` of the current row.
    #[inline]
    fn field(&self, col: usize) -> &[u8] {
        let (a, b) = self.bounds[col];
        if self.quoted {
            &self.scratch[a..b]
        } else {
            &self.lines.buf[a..b]
        }
    }

    /// The text of field `col`, which must be UTF-8.
    pub(crate) fn text(&self, col: usize) -> Result<&str, FormatError> {
        std::str::from_utf8(self.field(col)).map_err(|_| {
            FormatError::cell(
                &self.path,
                self.line,
                &self.header[col],
                "the cell is not valid UTF-8",
            )
        })
    }

    #[inline]
    pub(crate) fn number(&self, col: usize) -> Result<f64, FormatError> {
        let bytes = self.field(col);
        match parse_f64(bytes) {
            Some(x) if x.is_finite() => Ok(x),
            parsed => Err(self.number_error(col, bytes, parsed.is_some())),
        }
    }

    #[cold]
    fn number_error(&self, col: usize, bytes: &[u8], parsed: bool) -> FormatError {
        let text = excerpt(&String::from_utf8_lossy(bytes));
        let message = if parsed {
            format!("'{text}' is not a finite number")
        } else if bytes.is_empty() {
            "the cell is empty".to_owned()
        } else if bytes.contains(&b',') {
            // Only a quoted cell holds a comma: a decimal comma or a thousands separator.
            format!(
                "'{text}' is not a number: gyrofree reads '.' as the decimal point and no \
                 thousands separator"
            )
        } else {
            format!("'{text}' is not a number")
        };
        FormatError::cell(&self.path, self.line, &self.header[col], message)
    }
}

/// A column of `header` that is not `name` but would be without its letter case or a unit in
/// brackets after it (`T`, `t (s)`, `a1 [m/s^2]`): what an error about a missing `name` should
/// point at. gyrofree never takes such a column for `name` (the unit may not be gyrofree's).
pub fn similar_column<'a>(header: &'a [String], name: &str) -> Option<&'a str> {
    header
        .iter()
        .map(String::as_str)
        .find(|h| *h != name && strip_unit(h).eq_ignore_ascii_case(name))
}

/// The separator a line without commas seems to use instead (`"';'"` or `"tabs"`, as the
/// words of an error message); `None` when it has a comma or neither.
pub fn foreign_separator(line: &[u8]) -> Option<&'static str> {
    if line.contains(&b',') {
        None
    } else if line.contains(&b';') {
        Some("';'")
    } else if line.contains(&b'\t') {
        Some("tabs")
    } else {
        None
    }
}

/// The error about a header read as the one column `only` whose names another separator
/// divides (`None` when it has a comma or neither).
pub fn foreign_header(only: &str) -> Option<String> {
    foreign_separator(only.as_bytes()).map(|sep| {
        format!(
            "the header '{}' is one column whose names are separated by {sep}: gyrofree reads \
             comma-separated files with '.' as the decimal point (export with ',' as the \
             separator)",
            excerpt(&only.escape_debug().to_string())
        )
    })
}

/// The hint after a row read as one field where another separator divides `line`.
pub fn foreign_row_hint(line: &[u8]) -> Option<String> {
    foreign_separator(line).map(|sep| {
        format!(" (the fields seem separated by {sep}: gyrofree reads comma-separated files)")
    })
}

/// `h` without a unit after it (`t (s)`, `a1 [m/s^2]`, `t in s`... only the bracketed forms:
/// a trailing `(…)` or `[…]` and the white space before it).
fn strip_unit(h: &str) -> &str {
    let h = h.trim_end();
    for (open, close) in [('(', ')'), ('[', ']')] {
        if h.ends_with(close)
            && let Some(i) = h.rfind(open)
        {
            return h[..i].trim_end();
        }
    }
    h
}

/// What to do about a column that is `name` but for its case or a unit; `unit` is the unit
/// gyrofree reads it in, when one applies.
pub(crate) fn near_name_advice(name: &str, unit: Option<&str>) -> String {
    let what = if name == "t" { "times" } else { "values" };
    let unit = unit
        .map(|u| format!(", with the {what} in {u}"))
        .unwrap_or_default();
    format!("looks like it: name the column exactly '{name}'{unit}")
}

/// The unit gyrofree reads a required column of its own files in, for [`near_name_advice`].
fn unit_of(name: &str) -> Option<&'static str> {
    match name {
        "t" => Some("seconds"),
        "x" | "y" | "z" => Some("metres"),
        _ => None,
    }
}

/// A blank line or a comment line (`#` first, after any white space).
#[inline]
fn skip(line: &[u8]) -> bool {
    match line.first() {
        None | Some(b'#') => true,
        Some(c) if c.is_ascii_whitespace() => line
            .iter()
            .find(|c| !c.is_ascii_whitespace())
            .is_none_or(|&c| c == b'#'),
        Some(_) => false,
    }
}

/// `line[a..b]` without leading and trailing ASCII white space.
#[inline]
fn trim(line: &[u8], mut a: usize, mut b: usize) -> (usize, usize) {
    while a < b && line[a].is_ascii_whitespace() {
        a += 1;
    }
    while b > a && line[b - 1].is_ascii_whitespace() {
        b -= 1;
    }
    (a, b)
}

/// Splits a line without quotes at its commas; ranges are offset by `base`.
#[inline]
fn split_plain(
    line: &[u8],
    base: usize,
    limit: usize,
    bounds: &mut Vec<(usize, usize)>,
) -> Result<(), SplitError> {
    bounds.clear();
    let mut s = 0;
    for i in memchr::memchr_iter(b',', line) {
        if bounds.len() == limit {
            return Err(SplitError::TooMany(
                limit + 1 + memchr::memchr_iter(b',', &line[i..]).count(),
            ));
        }
        let (a, b) = trim(line, s, i);
        bounds.push((base + a, base + b));
        s = i + 1;
    }
    if bounds.len() == limit {
        return Err(SplitError::TooMany(limit + 1));
    }
    let (a, b) = trim(line, s, line.len());
    bounds.push((base + a, base + b));
    Ok(())
}

/// Splits a line with quoted fields into `scratch` (quotes removed, `""` unescaped, contents
/// trimmed like any cell).
fn split_quoted(
    line: &[u8],
    limit: usize,
    bounds: &mut Vec<(usize, usize)>,
    scratch: &mut Vec<u8>,
) -> Result<(), SplitError> {
    bounds.clear();
    scratch.clear();
    let n = line.len();
    let mut i = 0;
    loop {
        if bounds.len() == limit {
            let rest = memchr::memchr_iter(b',', &line[i..]).count();
            return Err(SplitError::TooMany(limit + 1 + rest));
        }
        let k = bounds.len();
        while i < n && line[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = scratch.len();
        if i < n && line[i] == b'"' {
            i += 1;
            loop {
                let Some(j) = memchr::memchr(b'"', &line[i..]) else {
                    return Err(SplitError::Quote(
                        k,
                        "a quoted field is not closed on its line (a field may not span lines)",
                    ));
                };
                scratch.extend_from_slice(&line[i..i + j]);
                i += j + 1;
                if i < n && line[i] == b'"' {
                    scratch.push(b'"');
                    i += 1;
                } else {
                    break;
                }
            }
            let (a, b) = trim(scratch, start, scratch.len());
            bounds.push((a, b));
            while i < n && line[i].is_ascii_whitespace() {
                i += 1;
            }
            if i == n {
                return Ok(());
            }
            match line[i] {
                b',' => {}
                b';' | b'\t' => {
                    return Err(SplitError::Quote(
                        k,
                        "a ';' or tab after the closing quote: gyrofree reads comma-separated \
                         files (export with ',' as the separator)",
                    ));
                }
                _ => return Err(SplitError::Quote(k, "text after the closing quote")),
            }
            i += 1;
        } else {
            let e = memchr::memchr(b',', &line[i..]).map_or(n, |j| i + j);
            let (a, b) = trim(line, i, e);
            scratch.extend_from_slice(&line[a..b]);
            bounds.push((start, scratch.len()));
            if e == n {
                return Ok(());
            }
            i = e + 1;
        }
    }
}

/// Writes `t` and `values` as one CSV line, formatting into `line` (reused between calls).
pub(crate) fn write_row(
    out: &mut impl Write,
    pending: &mut Vec<u8>,
    t: f64,
    values: impl Iterator<Item = f64>,
) -> io::Result<()> {
    format_row(pending, t, values);
    if pending.len() >= WRITE_BLOCK {
        flush_rows(out, pending)?;
    }
    Ok(())
}

/// Appends `t` and `values` as one CSV line to `text`.
#[inline]
pub(crate) fn format_row(text: &mut Vec<u8>, t: f64, values: impl Iterator<Item = f64>) {
    write_f64(text, t);
    for v in values {
        text.push(b',');
        write_f64(text, v);
    }
    text.push(b'\n');
}

/// Rows are formatted into one buffer and handed to the output in blocks of about this many
/// bytes: one `write_all` per block instead of per row (a `BufWriter` passes a block this large
/// straight through).
pub(crate) const WRITE_BLOCK: usize = 64 << 10;

/// Hands the rows formatted so far to `out` and empties `pending`.
pub(crate) fn flush_rows(out: &mut impl Write, pending: &mut Vec<u8>) -> io::Result<()> {
    let written = out.write_all(pending);
    pending.clear();
    written
}

/// Parses a line of plain numbers (no quotes) into `out`, one per comma-separated cell, in one
/// pass; `false` when any cell is not exactly one finite number between optional white space,
/// or the count differs from `out.len()` (the caller then splits the line for a precise error).
#[inline]
fn parse_numbers(line: &[u8], out: &mut [f64]) -> bool {
    let n = line.len();
    let mut i = 0;
    let last = out.len().wrapping_sub(1);
    for (k, slot) in out.iter_mut().enumerate() {
        while i < n && line[i].is_ascii_whitespace() {
            i += 1;
        }
        let Some((x, used)) = parse_partial(&line[i..]) else {
            return false;
        };
        if !x.is_finite() {
            return false;
        }
        *slot = x;
        i += used;
        while i < n && line[i].is_ascii_whitespace() {
            i += 1;
        }
        if k == last {
            return i == n;
        }
        if i == n || line[i] != b',' {
            return false;
        }
        i += 1;
    }
    false
}
