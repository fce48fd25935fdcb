//! The error type: what went wrong, where (file, key, line), and what was expected.
//!
//! Every failure a user can cause (a bad config, a missing file, a broken mesh) is an
//! [`Error`] value. `main` prints it once, on one line, and maps its kind to an exit code:
//! input errors exit with 2, everything else (an I/O failure while writing) with 1.

use std::fmt;
use std::path::{Path, PathBuf};

/// What kind of failure, which decides the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The user's input is wrong: config, flags, mesh files. Exit code 2.
    Input,
    /// Something failed while doing the work (writing a frame). Exit code 1.
    Io,
}

/// A failure with its location and the expectation it broke.
#[derive(Debug, Clone)]
pub struct Error {
    pub kind: ErrorKind,
    /// The file the problem is in, if any.
    pub file: Option<PathBuf>,
    /// The config key (dotted path such as `camera.fov_deg`), flag, or line, if any.
    pub location: Option<String>,
    /// The message: what is wrong and what is allowed.
    pub message: String,
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An input error with a message and no location yet.
    pub fn input(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::Input,
            file: None,
            location: None,
            message: message.into(),
        }
    }

    /// An input error about one config key.
    pub fn key(key: impl Into<String>, message: impl Into<String>) -> Self {
        Error::input(message).at(key)
    }

    /// An I/O error while working on `path`.
    pub fn io(path: &Path, err: &std::io::Error) -> Self {
        Error {
            kind: ErrorKind::Io,
            file: Some(path.to_path_buf()),
            location: None,
            message: err.to_string(),
        }
    }

    /// Attach a location (key, flag or line) if none is set yet.
    pub fn at(mut self, location: impl Into<String>) -> Self {
        if self.location.is_none() {
            self.location = Some(location.into());
        }
        self
    }

    /// Attach the file this error is about if none is set yet.
    pub fn in_file(mut self, file: &Path) -> Self {
        if self.file.is_none() {
            self.file = Some(file.to_path_buf());
        }
        self
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self.kind {
            ErrorKind::Input => 2,
            ErrorKind::Io => 1,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.file, &self.location) {
            (Some(file), Some(loc)) => write!(f, "{}: {}: {}", file.display(), loc, self.message),
            (Some(file), None) => write!(f, "{}: {}", file.display(), self.message),
            (None, Some(loc)) => write!(f, "{}: {}", loc, self.message),
            (None, None) => write!(f, "{}", self.message),
        }
    }
}

impl std::error::Error for Error {}
