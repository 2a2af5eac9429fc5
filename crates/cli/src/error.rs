//! The CLI's error type: a one-sentence message and the exit code of CLI.md
//! (2 for bad input, 1 for any other failure).

use std::fmt::Display;

/// A failure of a command, printed as one sentence on stderr.
#[derive(Debug)]
pub struct CliError {
    /// Exit code: 2 bad input, 1 other failure.
    pub code: u8,
    /// One sentence, without a trailing newline.
    pub message: String,
}

/// Result of a command.
pub type CliResult<T = ()> = Result<T, CliError>;

/// Bad input (file, flag, or a layout that cannot serve the request): exit code 2.
pub fn bad_input(message: impl Display) -> CliError {
    CliError {
        code: 2,
        message: message.to_string(),
    }
}

/// A failure that is not the input's fault (I/O while writing, numerical breakdown): exit code 1.
pub fn failure(message: impl Display) -> CliError {
    CliError {
        code: 1,
        message: message.to_string(),
    }
}

impl From<formats::FormatError> for CliError {
    fn from(e: formats::FormatError) -> Self {
        match e {
            // Every command that reads a data file has the flag that allows them.
            formats::FormatError::ExtraColumn { .. } => bad_input(format!(
                "{e} (--ignore-extra-columns reads the file without it)"
            )),
            e => bad_input(e),
        }
    }
}
