//! Exit codes: stable, documented in `--help` and the README.

use plantscan_core::Error;

/// Internal error (a bug, or an OS failure not tied to the user's files).
pub const INTERNAL: u8 = 1;
/// Bad usage or an invalid option value.
pub const USAGE: u8 = 2;
/// An input file that cannot be read or is not valid.
pub const INPUT: u8 = 3;
/// An output that was refused (would overwrite an input) or cannot be written.
pub const OUTPUT: u8 = 4;

/// An error the CLI raises itself, with the exit code it maps to.
#[derive(Debug)]
pub enum CliError {
    /// An input file that cannot be opened or read.
    Input(String),
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Input(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for CliError {}

/// The exit code for an error chain: the first typed error found decides.
pub fn code_for(e: &anyhow::Error) -> u8 {
    for cause in e.chain() {
        if let Some(c) = cause.downcast_ref::<CliError>() {
            return match c {
                CliError::Input(_) => INPUT,
            };
        }
        if let Some(core) = cause.downcast_ref::<Error>() {
            return match core {
                Error::InvalidOption { .. } => USAGE,
                Error::Format { .. } | Error::UnknownFormat { .. } | Error::InvalidInput(_) => {
                    INPUT
                }
                Error::WouldOverwriteInput { .. } => OUTPUT,
                // Reads go through `commands::read_input`, which turns I/O
                // errors into `CliError::Input`; what is left is output.
                Error::Io { .. } => OUTPUT,
            };
        }
    }
    INTERNAL
}
