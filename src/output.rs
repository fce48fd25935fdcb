//! Safe output: which scene a frame folder belongs to, which of its frames can be
//! trusted, and the clean-up of temporary files a killed run left behind.
//!
//! A render writes `DIR/.snowfall-scene` (atomically, like every frame) before its first
//! frame:
//!
//! ```text
//! snowfall scene marker 1
//! name = small
//! hash = 3f9a0c5be1d27e44
//! pattern = frame_NNNN.png
//! untrusted =
//! ```
//!
//! `hash` is FNV-1a of the validated scene description with the fields that do not
//! change the images left out (the scene's name, the memory budget, and the shot's
//! length `output.frames`: every frame is a pure function of the scene and its
//! index; a mesh file's path is replaced by a hash of its bytes), and of the
//! file-name pattern, so it changes whenever the frames or their names would.
//! Extending a shot therefore keeps the folder, and `--resume` renders only the new
//! frames (unless the default names take a fifth digit past frame 9999). `--frames`,
//! `--threads` and `--quiet` are not part of the description. `untrusted` lists the frame files that were in the
//! folder when `--force` took it over from another scene and that no run of this
//! scene has rewritten since: `--resume` never skips them.
//!
//! A folder is refused (input error naming `--out`) when it holds another scene's
//! frames: a marker with another hash, or frame files (`frame_*.png`, `frame_*.exr`,
//! or names of `output.pattern`) and no marker. `--force`
//! renders anyway; it deletes nothing.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::config::{Background, FrameFormat, ObjectShape, OutputDesc, SceneDesc};
use crate::error::{Error, Result};
use crate::film::write_atomically;

/// The marker's file name inside the output folder.
pub const MARKER: &str = ".snowfall-scene";

/// The marker's first line (format version 1).
const MARKER_HEADER: &str = "snowfall scene marker 1";

/// FNV-1a, 64 bits.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The hash of everything in `desc` that changes the frames or their names (with
/// `--renderer` and `--spp` already applied): the description without its name and
/// its texture memory budget (neither changes an image), each mesh file by its bytes
/// instead of its path.
pub fn scene_hash(desc: &SceneDesc) -> u64 {
    let mut d = desc.clone();
    d.name.clear();
    d.texture.memory_budget = 0;
    // No pixel depends on the shot's length (each frame is a pure function of the
    // scene and its index), so extending a shot keeps the folder; only the names
    // might, and the pattern below stands for them.
    d.output.frames = 0;
    for o in &mut d.objects {
        if let ObjectShape::Obj { path, .. } = &mut o.shape {
            let bytes = std::fs::read(&*path).unwrap_or_default();
            *path = PathBuf::from(format!("{:016x}", fnv1a(&bytes)));
        }
    }
    fnv1a(format!("{d:?} {}", name_pattern(desc)).as_bytes())
}

/// The file-name pattern of `desc`'s frames, for the marker: `output.pattern` as
/// written, or `frame_NNNN.png` (as many `N` as the shot's numbers take, at least 4);
/// `_<method>` before the extension when several methods are rendered.
pub fn name_pattern(desc: &SceneDesc) -> String {
    let text = match &desc.output.pattern {
        Some(p) => p.text.clone(),
        None => {
            let (prefix, width, suffix) = naming(&desc.output);
            format!("{prefix}{}{suffix}", "N".repeat(width))
        }
    };
    if desc.texture.methods.len() > 1 {
        with_method(&text, "<method>")
    } else {
        text
    }
}

/// The text before a frame's number, the number's width and the text after it.
fn naming(output: &OutputDesc) -> (String, usize, String) {
    match &output.pattern {
        Some(p) => (p.prefix.clone(), p.width, p.suffix.clone()),
        None => {
            let last = output.first_frame as u64 + output.frames.saturating_sub(1) as u64;
            let width = last.max(1).to_string().len().max(4);
            (
                "frame_".into(),
                width,
                format!(".{}", output.format.extension()),
            )
        }
    }
}

/// `name` with `_<method>` before its extension.
fn with_method(name: &str, method: &str) -> String {
    match name.rsplit_once('.') {
        Some((stem, ext)) => format!("{stem}_{method}.{ext}"),
        None => format!("{name}_{method}"),
    }
}

/// The folder (relative to the output folder, `""` for itself) and the file-name
/// start and extension shared by every frame file of `desc`.
fn frame_files(output: &OutputDesc) -> (String, String, String) {
    let (prefix, _, suffix) = naming(output);
    let (folder, start) = match prefix.rsplit_once('/') {
        Some((folder, start)) => (folder.to_string(), start.to_string()),
        None => (String::new(), prefix),
    };
    let ext = suffix.rsplit('.').next().unwrap_or("").to_string();
    (folder, start, format!(".{ext}"))
}

/// Whether the file name `name` (no folder) looks like one of `output`'s frames:
/// the pattern's start, a digit, and its extension.
fn looks_like_frame(output: &OutputDesc, name: &str) -> bool {
    let (_, start, ext) = frame_files(output);
    name.strip_prefix(start.as_str())
        .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_digit()) && rest.ends_with(&ext))
}

/// A marker as read from a folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub name: String,
    pub hash: u64,
    pub pattern: String,
    /// Frame files `--resume` must not trust (see the module docs).
    pub untrusted: BTreeSet<String>,
    /// The shot's frames per second (`snowfall preview` plays it at this rate; 24
    /// when a marker of an earlier version has none).
    pub fps: f32,
}

impl Marker {
    /// The marker of `desc`, trusting every frame.
    pub fn of(desc: &SceneDesc) -> Marker {
        Marker {
            name: desc.name.clone(),
            hash: scene_hash(desc),
            pattern: name_pattern(desc),
            untrusted: BTreeSet::new(),
            fps: desc.output.fps,
        }
    }

    /// The marker file's text.
    pub fn to_text(&self) -> String {
        let untrusted: Vec<&str> = self.untrusted.iter().map(|s| s.as_str()).collect();
        format!(
            "{MARKER_HEADER}\nname = {}\nhash = {:016x}\npattern = {}\nuntrusted = {}\nfps = {}\n",
            self.name,
            self.hash,
            self.pattern,
            untrusted.join(" "),
            self.fps
        )
    }

    /// Parses a marker file's text; `None` if it is not one.
    pub fn parse(text: &str) -> Option<Marker> {
        let mut lines = text.lines();
        if lines.next()? != MARKER_HEADER {
            return None;
        }
        let (mut name, mut hash, mut pattern, mut untrusted) = (None, None, None, None);
        let mut fps = 24.0;
        for line in lines {
            let (key, value) = line
                .split_once(" = ")
                .unwrap_or((line.trim_end_matches(" ="), ""));
            match key {
                "name" => name = Some(value.to_string()),
                "hash" => hash = u64::from_str_radix(value, 16).ok(),
                "pattern" => pattern = Some(value.to_string()),
                "untrusted" => {
                    untrusted = Some(value.split_whitespace().map(String::from).collect())
                }
                "fps" => fps = value.parse::<f32>().ok().filter(|f| *f > 0.0)?,
                _ => return None,
            }
        }
        Some(Marker {
            name: name?,
            hash: hash?,
            pattern: pattern?,
            untrusted: untrusted?,
            fps,
        })
    }

    /// Writes the marker into `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_atomically(&dir.join(MARKER), self.to_text().as_bytes())
    }
}

/// What a folder holds before a run, as far as safe output cares.
#[derive(Debug, Clone, Default)]
pub struct FolderState {
    /// The marker, if the folder has a readable one.
    pub marker: Option<Marker>,
    /// A marker file exists but is not readable as one.
    pub bad_marker: bool,
    /// `frame_*.png` files in the folder.
    pub frames: BTreeSet<String>,
}

/// The file names in `dir` (none if it does not exist).
fn names_in(dir: &Path) -> Result<Vec<String>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(dir, &e)),
    };
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, &e))?;
        if entry.file_type().is_ok_and(|t| t.is_file()) {
            names.push(entry.file_name().to_string_lossy().into_owned());
        }
    }
    Ok(names)
}

/// Reads what `dir` holds for a run of `output` (nothing if it does not exist): the
/// marker, and the frame files (`frame_*.png` or `frame_*.exr`, and those that look
/// like `output.pattern`'s in its folder), as paths relative to `dir`.
pub fn read_folder(dir: &Path, output: &OutputDesc) -> Result<FolderState> {
    let mut state = FolderState::default();
    for name in names_in(dir)? {
        if name.starts_with("frame_") && (name.ends_with(".png") || name.ends_with(".exr")) {
            state.frames.insert(name);
        }
    }
    let (folder, _, _) = frame_files(output);
    for name in names_in(&dir.join(&folder))? {
        if looks_like_frame(output, &name) {
            let rel = if folder.is_empty() {
                name
            } else {
                format!("{folder}/{name}")
            };
            state.frames.insert(rel);
        }
    }
    match std::fs::read(dir.join(MARKER)) {
        Ok(bytes) => match Marker::parse(&String::from_utf8_lossy(&bytes)) {
            Some(m) => state.marker = Some(m),
            None => state.bad_marker = true,
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(Error::io(&dir.join(MARKER), &e)),
    }
    Ok(state)
}

/// How a run may use its output folder, decided before anything is written.
#[derive(Debug, Clone)]
pub struct OutputPlan {
    pub dir: PathBuf,
    /// The marker this run writes (before its first frame and again at the end).
    pub marker: Marker,
    /// Whether frames already in the folder may be skipped when verified (`--resume`
    /// and the folder's marker is this scene's).
    pub trust_existing: bool,
}

impl OutputPlan {
    /// Whether `file` (a frame file name) may be skipped by `--resume` once verified.
    pub fn trusts(&self, file: &str) -> bool {
        self.trust_existing && !self.marker.untrusted.contains(file)
    }
}

/// Checks that a run of `desc` may write into `dir`: refuses (input error naming
/// `--out`) a folder holding another scene's frames unless `force`. Writes nothing.
pub fn plan(dir: &Path, desc: &SceneDesc, resume: bool, force: bool) -> Result<OutputPlan> {
    let state = read_folder(dir, &desc.output)?;
    let mut marker = Marker::of(desc);
    let foreign = match (&state.marker, state.bad_marker) {
        (Some(m), _) if m.hash == marker.hash => None,
        (Some(m), _) => Some(format!(
            "holds frames of another scene ('{}', scene hash {:016x}; this scene '{}' is {:016x})",
            m.name, m.hash, marker.name, marker.hash
        )),
        (None, true) => Some(format!("has a {MARKER} file that is not a scene marker")),
        (None, false) if !state.frames.is_empty() => Some(format!(
            "holds {} frame file(s) and no {MARKER} marker saying which scene made them",
            state.frames.len()
        )),
        (None, false) => None,
    };
    match foreign {
        Some(why) if !force => Err(Error::input(format!(
            "{} {why}; allowed: an empty or new folder, or one holding this scene's frames; --force renders into it anyway (deleting nothing)",
            dir.display()
        ))
        .at("--out")),
        Some(_) => {
            // Taken over: every frame file present now belongs to another scene until
            // this scene rewrites it.
            marker.untrusted = state.frames;
            Ok(OutputPlan {
                dir: dir.to_path_buf(),
                marker,
                trust_existing: false,
            })
        }
        None => {
            if let Some(m) = state.marker {
                marker.untrusted = m.untrusted;
            }
            Ok(OutputPlan {
                dir: dir.to_path_buf(),
                marker,
                trust_existing: resume,
            })
        }
    }
}

/// Whether `name` is one of this program's temporary files: `.frame_*.png.partial`,
/// `.frame_*.exr.partial`, or the marker's `..snowfall-scene.partial` (see
/// [`write_atomically`]).
pub fn is_own_temp(name: &str) -> bool {
    (name.starts_with(".frame_")
        && (name.ends_with(".png.partial") || name.ends_with(".exr.partial")))
        || name == format!(".{MARKER}.partial")
}

/// Removes the temporary files a killed run of `output` left in `dir` and in its
/// pattern's folder ([`is_own_temp`], or `.NAME.partial` for a NAME that looks like
/// one of the pattern's frames); returns how many.
pub fn remove_stale_temps(dir: &Path, output: &OutputDesc) -> Result<usize> {
    let (folder, _, _) = frame_files(output);
    let mut removed = 0;
    let mut folders = vec![dir.to_path_buf()];
    if !folder.is_empty() {
        folders.push(dir.join(folder));
    }
    for d in folders {
        for name in names_in(&d)? {
            let of_pattern = name
                .strip_prefix('.')
                .and_then(|n| n.strip_suffix(".partial"))
                .is_some_and(|n| looks_like_frame(output, n));
            if is_own_temp(&name) || of_pattern {
                let path = d.join(&name);
                std::fs::remove_file(&path).map_err(|e| Error::io(&path, &e))?;
                removed += 1;
            }
        }
    }
    Ok(removed)
}

/// The last 12 bytes of every complete PNG: the empty IEND chunk and its CRC.
const IEND: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82];

/// Refuses (input error naming `flag`, exit 2) a folder to write into that is, or
/// lies inside, something other than a folder: every subcommand's `--out` and
/// inspect's `--write` make the same check, before anything is built or written, so
/// the same mistake gets the same message and exit code everywhere.
pub fn check_out_folder(out: &Path, flag: &str) -> Result<()> {
    let mut p = Some(out);
    while let Some(dir) = p {
        if dir.as_os_str().is_empty() {
            break;
        }
        if dir.exists() {
            if !dir.is_dir() {
                let what = if dir == out {
                    "exists and is not a folder".to_string()
                } else {
                    format!("{} is not a folder", dir.display())
                };
                return Err(Error::input(format!(
                    "{what}; allowed: a folder, or a path where one can be made"
                ))
                .at(flag)
                .in_file(out));
            }
            break;
        }
        p = dir.parent();
    }
    Ok(())
}

/// How the frames of `output` are written.
pub fn encoding(output: &OutputDesc) -> crate::film::Encoding {
    use crate::config::{Channel, ExrPrecision};
    use crate::film::FileKind;
    crate::film::Encoding {
        kind: match (output.format, output.exr_precision) {
            (FrameFormat::Png, _) => FileKind::Png8,
            (FrameFormat::Png16, _) => FileKind::Png16,
            (FrameFormat::Exr, ExrPrecision::Half) => FileKind::ExrHalf,
            (FrameFormat::Exr, ExrPrecision::Float) => FileKind::ExrFloat,
        },
        exposure: output.exposure,
        depth: output.channels.contains(&Channel::Depth),
        level: output.channels.contains(&Channel::Level),
        coverage: output.channels.contains(&Channel::Coverage),
    }
}

/// Whether `path` is a complete frame of `output`: a PNG that ends with IEND and
/// decodes fully (chunk CRCs checked) as `output`'s PNG type (8- or 16-bit, RGB or,
/// over a transparent background, RGBA) of its size, or an EXR that decodes fully
/// with `output`'s size and channels.
pub fn frame_is_complete(path: &Path, output: &OutputDesc) -> bool {
    use image::ImageDecoder;
    let (width, height) = (output.width, output.height);
    let Ok(bytes) = std::fs::read(path) else {
        return false;
    };
    let transparent = output.background == Background::Transparent;
    let colour = match (output.format, transparent) {
        (FrameFormat::Exr, _) => {
            let Some((w, h, channels)) = crate::film::read_exr(&bytes) else {
                return false;
            };
            return (w, h) == (width, height) && channels.len() == 4 + output.channels.len();
        }
        (FrameFormat::Png, false) => image::ColorType::Rgb8,
        (FrameFormat::Png, true) => image::ColorType::Rgba8,
        (FrameFormat::Png16, false) => image::ColorType::Rgb16,
        (FrameFormat::Png16, true) => image::ColorType::Rgba16,
    };
    if !bytes.ends_with(&IEND) {
        return false;
    }
    let Ok(decoder) = image::codecs::png::PngDecoder::new(std::io::Cursor::new(&bytes)) else {
        return false;
    };
    if decoder.dimensions() != (width, height) || decoder.color_type() != colour {
        return false;
    }
    let mut buf = vec![0u8; decoder.total_bytes() as usize];
    decoder.read_image(&mut buf).is_ok()
}

/// The file name of frame `k` in a shot of `frames` frames numbered from 0, by
/// the default pattern (`frame_0007.png`; more than 4 digits for a shot past 9999).
pub fn frame_file_name(k: u32, frames: u32) -> String {
    let width = (frames.saturating_sub(1).max(1) as f64).log10().floor() as usize + 1;
    format!("frame_{:0w$}.png", k, w = width.max(4))
}

/// The file of frame index `k` (0 = the shot's first) of the scene `desc`, as a
/// path relative to the output folder: its number `output.first_frame + k` in
/// `output.pattern` (default `frame_NNNN.png`, `.exr` for EXR frames), with the
/// method's name before the extension (`frame_0000_basic.png`) when the config
/// asks for several methods.
pub fn scene_frame_file_name(desc: &SceneDesc, k: u32) -> String {
    let (prefix, width, suffix) = naming(&desc.output);
    let number = desc.output.first_frame as u64 + k as u64;
    let name = format!("{prefix}{number:0width$}{suffix}");
    let texture = &desc.texture;
    if texture.methods.len() > 1 {
        with_method(&name, crate::config::method_name(texture.method))
    } else {
        name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_names_sort_and_widen() {
        assert_eq!(frame_file_name(7, 48), "frame_0007.png");
        assert_eq!(frame_file_name(12345, 20000), "frame_12345.png");
        assert_eq!(frame_file_name(0, 1), "frame_0000.png");
    }

    #[test]
    fn the_hash_leaves_out_the_shot_length_but_not_the_names() {
        let desc = |text: &str| crate::config::parse(text, Path::new("a.toml")).unwrap();
        let hash = |text: &str| scene_hash(&desc(text));
        assert_eq!(
            hash("[output]\nframes = 96"),
            hash("[output]\nframes = 120")
        );
        // Past frame 9999 the default names take a fifth digit: other names.
        assert_ne!(
            hash("[output]\nframes = 10000"),
            hash("[output]\nframes = 10001")
        );
        let fixed = "[output]\npattern = \"f.####.png\"\nframes = ";
        assert_eq!(
            hash(&format!("{fixed}10000")),
            hash(&format!("{fixed}10001"))
        );
        assert_ne!(
            hash("[output]\nfirst_frame = 1"),
            hash("[output]\nfirst_frame = 0")
        );
        assert_ne!(
            hash("[output]\nexposure = 2"),
            hash("[output]\nexposure = 1")
        );
        let d = desc("[output]\npattern = \"out/snow.%04d.png\"\nfirst_frame = 1001");
        assert_eq!(scene_frame_file_name(&d, 2), "out/snow.1003.png");
        assert_eq!(name_pattern(&d), "out/snow.%04d.png");
        let d = desc("[output]\nfirst_frame = 99998\nframes = 3");
        assert_eq!(scene_frame_file_name(&d, 0), "frame_099998.png");
        assert_eq!(name_pattern(&d), "frame_NNNNNN.png");
    }

    #[test]
    fn marker_text_roundtrips() {
        let mut m = Marker {
            name: "small".into(),
            hash: 0x0123_4567_89ab_cdef,
            pattern: "frame_NNNN.png".into(),
            untrusted: BTreeSet::new(),
            fps: 12.5,
        };
        assert_eq!(Marker::parse(&m.to_text()), Some(m.clone()));
        m.untrusted.insert("frame_0003.png".into());
        m.untrusted.insert("frame_0004.png".into());
        assert_eq!(Marker::parse(&m.to_text()), Some(m));
        assert_eq!(Marker::parse("something else"), None);
    }

    #[test]
    fn only_our_own_temporary_names_count_as_stale() {
        assert!(is_own_temp(".frame_0003.png.partial"));
        assert!(is_own_temp(".frame_0003_basic.png.partial"));
        assert!(is_own_temp("..snowfall-scene.partial"));
        for other in [
            "frame_0003.png",
            ".frame_0003.png",
            "notes.partial",
            ".other.png.partial",
        ] {
            assert!(!is_own_temp(other), "{other}");
        }
    }
}
