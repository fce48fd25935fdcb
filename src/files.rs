//! Reading the user's files with a size cap: every file snowfall reads as input (a
//! scene, a study or selection file, an OBJ mesh and its MTL libraries, an output
//! folder's marker) must be a regular file, and is read through a limit rather than
//! trusting its size (a FIFO or `/dev/zero` has none), so no input can make the
//! program block or fill its memory.

use std::io::Read;
use std::path::Path;

/// Largest scene, study or selection file read (16 MiB; the biggest config shipped is
/// a few KiB).
pub const MAX_CONFIG_BYTES: u64 = 16 << 20;

/// Largest table of a previous run read back from a study's folder (256 MiB; a
/// FIFO or a device there counts as missing).
pub const MAX_RESULT_BYTES: u64 = 256 << 20;

/// Largest output-folder marker read (16 MiB: a hundred thousand frame names).
pub const MAX_MARKER_BYTES: u64 = 16 << 20;

/// What a path is, for a message about why it cannot be read as a file: "no such
/// file", "is a folder", "is not a regular file (a FIFO, a socket or a device)", "is a
/// symbolic link to nothing", "is a symbolic link loop", or the OS error.
pub fn not_a_file(path: &Path) -> Option<String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => None,
        Ok(m) if m.is_dir() => Some("is a folder, not a regular file".into()),
        Ok(_) => Some("is not a regular file (a FIFO, a socket or a device)".into()),
        Err(e) => Some(missing(path, &e)),
    }
}

/// Why `path` could not be looked at: "no such file", a dangling or looping symbolic
/// link, or the OS error.
fn missing(path: &Path, e: &std::io::Error) -> String {
    let link = std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink());
    if crate::error::is_link_loop(e) {
        "is a symbolic link loop".into()
    } else if link && e.kind() == std::io::ErrorKind::NotFound {
        "is a symbolic link to nothing".into()
    } else if e.kind() == std::io::ErrorKind::NotFound {
        "no such file".into()
    } else {
        crate::error::os_message(e)
    }
}

/// The bytes of the regular file `path`, at most `max` of them; else a message saying
/// why not (see [`not_a_file`]; "is larger than N bytes" past the cap).
pub fn read_capped(path: &Path, max: u64) -> std::result::Result<Vec<u8>, String> {
    if let Some(why) = not_a_file(path) {
        return Err(why);
    }
    let file = std::fs::File::open(path).map_err(|e| missing(path, &e))?;
    // The file opened may differ from the one looked at (a rename in between).
    if !file.metadata().is_ok_and(|m| m.is_file()) {
        return Err("is not a regular file (a FIFO, a socket or a device)".into());
    }
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| crate::error::os_message(&e))?;
    if bytes.len() as u64 > max {
        return Err(format!(
            "is larger than {max} bytes; allowed: at most {max} bytes ({} MiB)",
            max >> 20
        ));
    }
    Ok(bytes)
}

/// [`read_capped`] as UTF-8 text, a leading byte-order mark dropped.
pub fn read_text_capped(path: &Path, max: u64) -> std::result::Result<String, String> {
    let bytes = read_capped(path, max)?;
    let mut text = String::from_utf8(bytes).map_err(|e| {
        format!(
            "not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        )
    })?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}
