//! [`FormatError`]: every failure of reading or writing a gyrofree file, naming the file, the
//! line (1-based, as an editor shows it) and, where one is at fault, the column.

use std::io;

/// Errors of reading and writing gyrofree files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FormatError {
    /// The file cannot be opened or read.
    #[error("cannot read {path}: {source}")]
    Open {
        /// The file.
        path: String,
        /// The cause.
        source: io::Error,
    },
    /// A cell is wrong.
    #[error("{path}, line {line}, column '{column}': {message}")]
    Cell {
        /// The file.
        path: String,
        /// 1-based line.
        line: u64,
        /// Column name.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A line is wrong as a whole (wrong number of fields, bad CSV).
    #[error("{path}, line {line}: {message}")]
    Line {
        /// The file.
        path: String,
        /// 1-based line.
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// The file is wrong as a whole (missing column, no rows).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A data file's column names no sensor of the layout (and extra columns were not
    /// allowed, [`crate::DataMatch::allow_extra`]).
    #[error("{path}: column '{column}' names no sensor of the layout")]
    ExtraColumn {
        /// The file.
        path: String,
        /// The column's name (an excerpt of it when long).
        column: String,
    },
    /// Writing failed.
    #[error("cannot write {path}: {message}")]
    Write {
        /// The destination.
        path: String,
        /// The cause.
        message: String,
    },
}

impl FormatError {
    pub(crate) fn file(path: &str, message: impl Into<String>) -> Self {
        Self::File {
            path: path.to_owned(),
            message: message.into(),
        }
    }
    pub(crate) fn line(path: &str, line: u64, message: impl Into<String>) -> Self {
        Self::Line {
            path: path.to_owned(),
            line,
            message: message.into(),
        }
    }
    pub(crate) fn cell(path: &str, line: u64, column: &str, message: impl Into<String>) -> Self {
        Self::Cell {
            path: path.to_owned(),
            line,
            column: column.to_owned(),
            message: message.into(),
        }
    }
}
