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
            message: os_message(err),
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
        // A path or a location is the user's text: cut so that the line stays short.
        let file = self.file.as_ref().map(|p| clip_path(p));
        let loc = self.location.as_deref().map(clip_location);
        match (file, loc) {
            (Some(file), Some(loc)) => write!(f, "{file}: {loc}: {}", self.message),
            (Some(file), None) => write!(f, "{file}: {}", self.message),
            (None, Some(loc)) => write!(f, "{loc}: {}", self.message),
            (None, None) => write!(f, "{}", self.message),
        }
    }
}

impl std::error::Error for Error {}

/// Most characters of a user's text that a message echoes: a longer key, value or
/// flag is cut to this many, with `...` after it, so that one line stays readable
/// whatever the input.
pub const MAX_ECHO: usize = 80;

/// A path for a message: whole up to 4 times [`MAX_ECHO`] characters (paths are
/// longer than keys), else its start and its file name, each cut.
pub fn clip_path(path: &Path) -> String {
    let text = path.display().to_string();
    if text.chars().count() <= 4 * MAX_ECHO {
        return text;
    }
    let name = path
        .file_name()
        .map(|n| clip(&n.to_string_lossy()))
        .unwrap_or_default();
    format!("{}/{name}", clip(&text))
}

/// A location (key, flag, line) for a message, cut like any echo.
fn clip_location(loc: &str) -> String {
    if loc.chars().count() <= 2 * MAX_ECHO {
        loc.to_string()
    } else {
        clip(loc)
    }
}

/// `text` cut to [`MAX_ECHO`] characters (`...` after it when cut).
pub fn clip(text: &str) -> String {
    clip_to(text, MAX_ECHO)
}

/// `text` cut to its first `n` characters, "..." marking a cut.
pub fn clip_to(text: &str, n: usize) -> String {
    match text.char_indices().nth(n) {
        None => text.to_string(),
        Some((end, _)) => format!("{}...", &text[..end]),
    }
}

/// An OS error as a message: "permission denied", without the " (os error 13)".
pub fn os_message(err: &std::io::Error) -> String {
    use std::io::ErrorKind as K;
    let known = match err.kind() {
        K::NotFound => Some("no such file or folder"),
        K::PermissionDenied => Some("permission denied"),
        K::AlreadyExists => Some("already exists"),
        K::NotADirectory => Some("a part of the path is not a folder"),
        K::IsADirectory => Some("is a folder"),
        K::InvalidFilename => Some("a name in the path is too long"),
        K::ReadOnlyFilesystem => Some("the file system is read-only"),
        K::StorageFull => Some("no space left on the device"),
        K::QuotaExceeded => Some("the disk quota is exceeded"),
        _ => None,
    };
    if let Some(m) = known {
        return m.to_string();
    }
    if is_link_loop(err) {
        return "a symbolic link loop".into();
    }
    let text = err.to_string();
    let text = match text.find(" (os error") {
        Some(i) => text[..i].to_string(),
        None => text,
    };
    let mut chars = text.chars();
    match chars.next() {
        Some(c) => c.to_lowercase().chain(chars).collect(),
        None => text,
    }
}

/// Whether `e` is the system's "too many levels of symbolic links" (ELOOP: 40 on
/// Linux, 62 on macOS and the BSDs), which `std::io::ErrorKind` does not name yet.
pub fn is_link_loop(e: &std::io::Error) -> bool {
    const ELOOP: i32 = if cfg!(any(
        target_os = "macos",
        target_os = "ios",
        target_os = "freebsd",
        target_os = "openbsd",
        target_os = "netbsd"
    )) {
        62
    } else {
        40
    };
    e.raw_os_error() == Some(ELOOP)
}
