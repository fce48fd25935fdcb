//! Safe output: which scene a frame folder belongs to, which of its frames can be
//! trusted, and the clean-up of temporary files a killed run left behind.
//!
//! A render writes `DIR/.snowfall-scene` (atomically, like every frame) before its first
//! frame: one JSON object (format 2), every string quoted, so that no name (of the
//! scene, of a file in the folder) can add a line or a field:
//!
//! ```text
//! {
//!   "snowfall_scene_marker": 2,
//!   "name": "small",
//!   "hash": "3f9a0c5be1d27e44",
//!   "pattern": "frame_NNNN.png",
//!   "untrusted": [],
//!   "fps": 12.0,
//!   "shot": { "version": "0.1.0 (commit ...)", "frames": 6, ... }
//! }
//! ```
//!
//! The line-based marker earlier versions wrote (format 1, first line `snowfall
//! scene marker 1`) is read as another build's: its folder is refused like another
//! scene's, and `--force` takes it over with every frame file untrusted.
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
//! scene has rewritten since: `--resume` never skips them. Only names of this
//! scene's own frame files are listed ([`is_own_frame_name`]).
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

/// The first line of the line-based marker (format 1) earlier versions wrote.
const MARKER_HEADER_1: &str = "snowfall scene marker 1";

/// The marker's format: the value of its `snowfall_scene_marker` field.
pub const MARKER_FORMAT: u32 = 2;

/// The marker file as JSON (format 2).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MarkerFile {
    snowfall_scene_marker: u32,
    name: String,
    hash: String,
    pattern: String,
    untrusted: Vec<String>,
    fps: f32,
    shot: Option<ShotFile>,
}

/// [`Shot`] as JSON.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ShotFile {
    version: String,
    frames: u32,
    first_frame: u32,
    width: u32,
    height: u32,
    format: String,
    background: String,
    channels: Vec<String>,
    methods: Vec<String>,
}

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
/// its texture memory budget (neither changes an image), each mesh file by the bytes
/// of every file it reads (the OBJ and the MTL libraries it names) instead of its
/// path, and the program's version (with the git commit when built from a checkout),
/// so that frames of another build are never trusted.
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
            let hashes: Vec<String> = crate::flake::obj::files_read(path)
                .iter()
                .map(|f| {
                    let bytes = crate::files::read_capped(f, crate::flake::obj::MAX_FILE_BYTES);
                    format!("{:016x}", fnv1a(&bytes.unwrap_or_default()))
                })
                .collect();
            *path = PathBuf::from(hashes.join("+"));
        }
    }
    fnv1a(format!("{d:?} {} {}", name_pattern(desc), program_version()).as_bytes())
}

/// This program's version as `--version` prints it: the package version, and the git
/// commit when built from a checkout.
pub fn program_version() -> &'static str {
    env!("SNOWFALL_VERSION")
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

/// Whether `rel` (a path relative to the output folder) is the name of one of
/// `desc`'s frame files: the pattern's text before the number, digits only, and the
/// text after it, with `_<method>` before the extension for one of the methods
/// when several are rendered. Only such names are ever listed in a marker.
pub fn is_own_frame_name(desc: &SceneDesc, rel: &str) -> bool {
    let (prefix, _, suffix) = naming(&desc.output);
    let several = desc.texture.methods.len() > 1;
    let untagged = |name: &str| {
        name.strip_prefix(prefix.as_str())
            .and_then(|r| r.strip_suffix(suffix.as_str()))
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    if !several {
        return untagged(rel);
    }
    desc.texture.methods.iter().any(|&m| {
        let tag = format!("_{}", crate::config::method_name(m));
        let name = match rel.rsplit_once('.') {
            Some((stem, ext)) => stem.strip_suffix(&tag).map(|s| format!("{s}.{ext}")),
            None => rel.strip_suffix(&tag).map(str::to_string),
        };
        name.is_some_and(|n| untagged(&n))
    })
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
    /// What `snowfall status` needs to list and verify the frames without the
    /// scene file; `None` in a marker of an earlier version.
    pub shot: Option<Shot>,
}

/// The shot a marker describes: the program that wrote it, the frames expected and
/// what a complete frame file is.
#[derive(Debug, Clone, PartialEq)]
pub struct Shot {
    /// [`program_version`] of the writer (part of the hash).
    pub version: String,
    /// Frames in the shot (the largest `output.frames` of the runs into the folder).
    pub frames: u32,
    pub first_frame: u32,
    pub width: u32,
    pub height: u32,
    /// `png`, `png16` or `exr`.
    pub format: String,
    /// `sky` or `transparent`.
    pub background: String,
    /// The EXR channels beyond RGBA, by name.
    pub channels: Vec<String>,
    /// The texture methods rendered (a frame file each when several).
    pub methods: Vec<String>,
}

fn name_of<T: PartialEq + Copy>(list: &[(&'static str, T)], v: T) -> String {
    list.iter()
        .find(|(_, x)| *x == v)
        .map_or_else(String::new, |(n, _)| n.to_string())
}

fn value_of<T: Copy>(list: &[(&'static str, T)], name: &str) -> Option<T> {
    list.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

impl Shot {
    /// The shot of `desc`.
    pub fn of(desc: &SceneDesc) -> Shot {
        let o = &desc.output;
        Shot {
            version: program_version().to_string(),
            frames: o.frames,
            first_frame: o.first_frame,
            width: o.width,
            height: o.height,
            format: name_of(crate::config::FORMATS, o.format),
            background: name_of(crate::config::BACKGROUNDS, o.background),
            channels: o
                .channels
                .iter()
                .map(|&c| name_of(crate::config::CHANNELS, c))
                .collect(),
            methods: desc
                .texture
                .methods
                .iter()
                .map(|&m| crate::config::method_name(m).to_string())
                .collect(),
        }
    }

    /// The scene, as far as its frame files go: the default scene with this shot's
    /// size, numbers, format, background, channels, methods and `pattern` (the
    /// marker's); `None` if a value is not one this program knows.
    pub fn scene(&self, pattern: &str) -> Option<SceneDesc> {
        let mut d = crate::config::parse("", Path::new("marker")).ok()?;
        let o = &mut d.output;
        o.frames = self.frames;
        o.first_frame = self.first_frame;
        o.width = self.width;
        o.height = self.height;
        o.format = value_of(crate::config::FORMATS, &self.format)?;
        o.background = value_of(crate::config::BACKGROUNDS, &self.background)?;
        o.channels = self
            .channels
            .iter()
            .map(|c| value_of(crate::config::CHANNELS, c))
            .collect::<Option<_>>()?;
        let methods: Vec<crate::config::Method> = self
            .methods
            .iter()
            .map(|m| value_of(crate::config::METHODS, m))
            .collect::<Option<_>>()?;
        d.texture.method = *methods.first()?;
        d.texture.methods = methods;
        let raw = pattern.replace("_<method>", "");
        let default = raw
            .strip_prefix("frame_")
            .and_then(|r| r.split_once('.'))
            .is_some_and(|(n, _)| !n.is_empty() && n.chars().all(|c| c == 'N'));
        d.output.pattern = if default {
            None
        } else {
            Some(crate::config::FramePattern::parse(&raw).ok()?)
        };
        Some(d)
    }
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
            shot: Some(Shot::of(desc)),
        }
    }

    /// The marker file's text: one JSON object (format 2, see the module docs), every
    /// string quoted, so no name can add or change a field.
    pub fn to_text(&self) -> String {
        let file = MarkerFile {
            snowfall_scene_marker: MARKER_FORMAT,
            name: self.name.clone(),
            hash: format!("{:016x}", self.hash),
            pattern: self.pattern.clone(),
            untrusted: self.untrusted.iter().cloned().collect(),
            fps: self.fps,
            shot: self.shot.as_ref().map(|s| ShotFile {
                version: s.version.clone(),
                frames: s.frames,
                first_frame: s.first_frame,
                width: s.width,
                height: s.height,
                format: s.format.clone(),
                background: s.background.clone(),
                channels: s.channels.clone(),
                methods: s.methods.clone(),
            }),
        };
        // Serialising plain strings, numbers and lists cannot fail.
        serde_json::to_string_pretty(&file).unwrap_or_default() + "\n"
    }

    /// Parses a marker file's text; `None` if it is not a marker of this format
    /// (see [`marker_problem`] for why).
    pub fn parse(text: &str) -> Option<Marker> {
        let file: MarkerFile = serde_json::from_str(text).ok()?;
        if file.snowfall_scene_marker != MARKER_FORMAT {
            return None;
        }
        let hash = u64::from_str_radix(&file.hash, 16).ok()?;
        if !(file.fps.is_finite() && file.fps > 0.0) {
            return None;
        }
        Some(Marker {
            name: file.name,
            hash,
            pattern: file.pattern,
            untrusted: file.untrusted.into_iter().collect(),
            fps: file.fps,
            shot: file.shot.map(|s| Shot {
                version: s.version,
                frames: s.frames,
                first_frame: s.first_frame,
                width: s.width,
                height: s.height,
                format: s.format,
                background: s.background,
                channels: s.channels,
                methods: s.methods,
            }),
        })
    }

    /// Writes the marker into `dir` atomically, replacing the one there.
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_atomically(&dir.join(MARKER), self.to_text().as_bytes())
    }

    /// Makes the marker in `dir` unless one is there, exactly once among any number
    /// of writers: its text goes to a temporary file of this writer's own, which is
    /// hard-linked to the marker's name (the link fails if the name exists). Where a
    /// filesystem has no hard links, an O_EXCL create and write stands in. Returns
    /// whether this writer made it.
    pub fn create_once(&self, dir: &Path) -> Result<bool> {
        use std::io::Write;
        let path = dir.join(MARKER);
        let (tmp, mut f) = crate::film::create_temp(&path)?;
        let text = self.to_text();
        let written = (|| {
            f.write_all(text.as_bytes())?;
            f.sync_all()
        })();
        drop(f);
        let linked = written.and_then(|_| std::fs::hard_link(&tmp, &path));
        let _ = std::fs::remove_file(&tmp);
        match linked {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
            Err(_) => {
                // No hard links here: O_EXCL instead (a reader retries while the text
                // is not yet complete, see `read_folder`).
                match std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(&path)
                {
                    Ok(mut f) => {
                        f.write_all(text.as_bytes())
                            .and_then(|_| f.sync_all())
                            .map_err(|e| Error::io(&path, &e))?;
                        Ok(true)
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
                    Err(e) => Err(Error::io(&path, &e)),
                }
            }
        }
    }
}

/// Why a `.snowfall-scene` file is not a marker this program can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerProblem {
    /// Not a marker at all (or a damaged one).
    NotAMarker,
    /// The line-based marker (format 1) of an earlier snowfall: frames of another
    /// build, as a marker of another program version would be.
    EarlierFormat,
}

impl MarkerProblem {
    /// What the folder has, for a message ("has ... ; allowed: ...").
    pub fn describe(self) -> String {
        match self {
            MarkerProblem::NotAMarker => format!("has a {MARKER} file that is not a scene marker"),
            MarkerProblem::EarlierFormat => format!(
                "has the {MARKER} marker of an earlier snowfall (format 1), whose frames this version does not trust"
            ),
        }
    }
}

/// Why `text` (a `.snowfall-scene` file that [`Marker::parse`] refused) is not a
/// usable marker.
pub fn marker_problem(text: &str) -> MarkerProblem {
    if text.starts_with(MARKER_HEADER_1) {
        MarkerProblem::EarlierFormat
    } else {
        MarkerProblem::NotAMarker
    }
}

/// Reads the marker of `dir`: `Ok(None)` if there is none, `Err(problem)` if the file
/// is not a marker of this format. A marker that does not parse is read again for up
/// to a second, in case another writer is still writing it (only where there are no
/// hard links). A marker path that is not a regular file (a folder, a FIFO, a link to
/// a device) or is too big is an input error naming it; it is read through a cap of
/// [`crate::files::MAX_MARKER_BYTES`].
pub fn read_marker(dir: &Path) -> Result<Option<std::result::Result<Marker, MarkerProblem>>> {
    let path = dir.join(MARKER);
    for attempt in 0..20 {
        match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => return Ok(None),
            _ => {}
        }
        let bytes = crate::files::read_capped(&path, crate::files::MAX_MARKER_BYTES)
            .map_err(|why| {
                Error::input(format!(
                    "{why}, where the scene marker belongs; allowed: a regular file that snowfall wrote, or none"
                ))
                .in_file(&path)
            })?;
        let text = String::from_utf8_lossy(&bytes);
        match Marker::parse(&text) {
            Some(m) => return Ok(Some(Ok(m))),
            None if attempt < 19 && !bytes.ends_with(b"\n") => {
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            None => return Ok(Some(Err(marker_problem(&text)))),
        }
    }
    Ok(Some(Err(MarkerProblem::NotAMarker)))
}

/// What a folder holds before a run, as far as safe output cares.
#[derive(Debug, Clone, Default)]
pub struct FolderState {
    /// The marker, if the folder has a readable one.
    pub marker: Option<Marker>,
    /// A marker file exists but is not one this program can use.
    pub bad_marker: Option<MarkerProblem>,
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
    match read_marker(dir)? {
        Some(Ok(m)) => state.marker = Some(m),
        Some(Err(problem)) => state.bad_marker = Some(problem),
        None => {}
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
    /// Whether the marker in the folder is replaced (`--force` took the folder over,
    /// or the marker there says less: an earlier version's, a shorter shot) rather
    /// than made once if missing ([`OutputPlan::put_marker`]).
    pub rewrite_marker: bool,
}

impl OutputPlan {
    /// Whether `file` (a frame file name) may be skipped by `--resume` once verified.
    pub fn trusts(&self, file: &str) -> bool {
        self.trust_existing && !self.marker.untrusted.contains(file)
    }

    /// Puts this run's marker in the folder before the first frame: replaced when
    /// [`OutputPlan::rewrite_marker`], else made exactly once if missing
    /// ([`Marker::create_once`]); a marker another writer made meanwhile must be this
    /// scene's (input error naming `--out` if not).
    pub fn put_marker(&self) -> Result<()> {
        if self.rewrite_marker {
            return self.marker.write(&self.dir);
        }
        if self.marker.create_once(&self.dir)? {
            return Ok(());
        }
        let why = match read_marker(&self.dir)? {
            Some(Ok(m)) if m.hash == self.marker.hash => return Ok(()),
            Some(Ok(m)) => format!(
                "was taken by another scene while this run started ('{}', scene hash {:016x}; this scene '{}' is {:016x})",
                m.name, m.hash, self.marker.name, self.marker.hash
            ),
            Some(Err(problem)) => problem.describe(),
            None => format!("lost its {MARKER} file while this run started"),
        };
        Err(Error::input(format!(
            "{} {why}; allowed: one scene per folder",
            self.dir.display()
        ))
        .at("--out"))
    }
}

/// Marks the frame files `written` (by this run) as this scene's: removes them from
/// the `untrusted` list of the marker in `dir` if it is the scene `hash`'s, read
/// afresh (other writers may have changed it since this run began).
pub fn trust_written(dir: &Path, hash: u64, written: &[String]) -> Result<()> {
    let Some(Ok(mut m)) = read_marker(dir)? else {
        return Ok(());
    };
    if m.hash != hash || !written.iter().any(|f| m.untrusted.contains(f)) {
        return Ok(());
    }
    for f in written {
        m.untrusted.remove(f);
    }
    m.write(dir)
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
        (None, Some(problem)) => Some(problem.describe()),
        (None, None) if !state.frames.is_empty() => Some(format!(
            "holds {} frame file(s) and no {MARKER} marker saying which scene made them",
            state.frames.len()
        )),
        (None, None) => None,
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
            marker.untrusted = state
                .frames
                .into_iter()
                .filter(|f| is_own_frame_name(desc, f))
                .collect();
            Ok(OutputPlan {
                dir: dir.to_path_buf(),
                marker,
                trust_existing: false,
                rewrite_marker: true,
            })
        }
        None => {
            let mut rewrite_marker = false;
            if let Some(m) = state.marker {
                marker.untrusted = m
                    .untrusted
                    .iter()
                    .filter(|f| is_own_frame_name(desc, f))
                    .cloned()
                    .collect();
                if let (Some(ours), Some(theirs)) = (&mut marker.shot, &m.shot) {
                    ours.frames = ours.frames.max(theirs.frames);
                }
                rewrite_marker = m != marker;
            }
            Ok(OutputPlan {
                dir: dir.to_path_buf(),
                marker,
                trust_existing: resume,
                rewrite_marker,
            })
        }
    }
}

/// Whether `name` is one of this program's temporary files of a frame
/// (`.frame_*.png~HOST~PID~N.partial`, `.frame_*.exr~...`) or of the marker
/// (`..snowfall-scene~...`), or the `.NAME.partial` an earlier version wrote (see
/// [`crate::film::temp_path`]).
pub fn is_own_temp(name: &str) -> bool {
    crate::film::parse_temp_name(name).is_some_and(|(file, _)| {
        (file.starts_with("frame_") && (file.ends_with(".png") || file.ends_with(".exr")))
            || file == MARKER
    })
}

/// Whether a temporary file of `writer` (host and process; `None` for an earlier
/// version's, which names neither), last written `age` ago, is stale: its writer is
/// a process of this host that no longer runs, or it is older than `lease`, or an
/// earlier version wrote it. This process's own are never stale, nor those of a
/// process of this host that runs and wrote them within the lease.
pub fn temp_is_stale(
    writer: Option<&(String, u32)>,
    age: std::time::Duration,
    lease: std::time::Duration,
) -> bool {
    match writer {
        None => true,
        Some((host, pid)) if host == crate::film::host_name() => {
            *pid != std::process::id() && (!crate::farm::process_runs(*pid) || age > lease)
        }
        Some(_) => age > lease,
    }
}

/// Removes the stale temporary files ([`temp_is_stale`]) of runs of `output` in
/// `dir` and in its pattern's folder ([`is_own_temp`], or the temporary of a NAME that
/// looks like one of the pattern's frames); returns how many. A live writer's are
/// left alone, and one another worker removed first is not counted.
pub fn remove_stale_temps(
    dir: &Path,
    output: &OutputDesc,
    lease: std::time::Duration,
) -> Result<usize> {
    let (folder, _, _) = frame_files(output);
    let mut removed = 0;
    let mut folders = vec![dir.to_path_buf()];
    if !folder.is_empty() {
        folders.push(dir.join(folder));
    }
    for d in folders {
        for name in names_in(&d)? {
            let Some((file, writer)) = crate::film::parse_temp_name(&name) else {
                continue;
            };
            if !(is_own_temp(&name) || looks_like_frame(output, &file)) {
                continue;
            }
            let path = d.join(&name);
            let age = std::fs::metadata(&path)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|m| std::time::SystemTime::now().duration_since(m).ok())
                .unwrap_or_default();
            if !temp_is_stale(writer.as_ref(), age, lease) {
                continue;
            }
            match std::fs::remove_file(&path) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(Error::io(&path, &e)),
            }
        }
    }
    Ok(removed)
}

/// The last 12 bytes of every complete PNG: the empty IEND chunk and its CRC.
const IEND: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82];

/// Longest name of one file or folder in a path (NAME_MAX of Linux and macOS file
/// systems), in bytes.
pub const MAX_NAME_BYTES: usize = 255;

/// Longest path, in bytes (PATH_MAX of Linux, less its terminating zero).
pub const MAX_PATH_BYTES: usize = 4095;

/// Refuses (input error naming `flag`, exit 2) a folder to write into that cannot be
/// one: a path too long or with a name too long, a path that is, or lies inside,
/// something other than a folder (a file, a symbolic link to nothing, a symbolic
/// link loop), one whose parts cannot be looked at (permission), or one whose
/// nearest existing folder takes no new file (read-only, no write permission). Every
/// subcommand's `--out`, inspect's `--write` and preview's `--gif`/`--sheet` folders
/// make the same check, before anything is built or written, so the same mistake
/// gets the same one-line message and exit code everywhere. Leaves nothing (the write
/// test is a probe file made and removed at once).
pub fn check_out_folder(out: &Path, flag: &str) -> Result<()> {
    let refuse = |what: String| {
        Err(Error::input(format!(
            "{what}; allowed: a folder, or a path where one can be made"
        ))
        .at(flag)
        .in_file(out))
    };
    let bytes = out.as_os_str().len();
    if bytes > MAX_PATH_BYTES {
        return refuse(format!(
            "is a path of {bytes} bytes, longer than the {MAX_PATH_BYTES} a path may have"
        ));
    }
    if bytes == 0 {
        return Err(
            Error::input("is empty; allowed: a folder, or a path where one can be made").at(flag),
        );
    }
    for part in out.components() {
        if let std::path::Component::Normal(name) = part {
            if name.len() > MAX_NAME_BYTES {
                return refuse(format!(
                    "has a name of {} bytes ('{}'), longer than the {MAX_NAME_BYTES} a file or folder name may have",
                    name.len(),
                    crate::error::clip(&name.to_string_lossy())
                ));
            }
        }
    }
    // From the path up to the first part that exists: that one must be a folder
    // (followed through symbolic links) that can be looked into.
    let mut unreadable: Option<(PathBuf, std::io::Error)> = None;
    let mut p = Some(out);
    while let Some(dir) = p {
        if dir.as_os_str().is_empty() {
            break;
        }
        let here = |what: &str| {
            if dir == out {
                what.to_string()
            } else {
                format!("{} {what}", dir.display())
            }
        };
        match std::fs::symlink_metadata(dir) {
            Ok(m) => {
                let target = if m.file_type().is_symlink() {
                    match std::fs::metadata(dir) {
                        Ok(t) => t,
                        Err(e) if crate::error::is_link_loop(&e) => {
                            return refuse(here("is a symbolic link loop"));
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                            let to = std::fs::read_link(dir)
                                .map(|t| format!(" ({})", t.display()))
                                .unwrap_or_default();
                            return refuse(here(&format!("is a symbolic link to nothing{to}")));
                        }
                        Err(e) => {
                            return refuse(here(&format!(
                                "cannot be looked at: {}",
                                crate::error::os_message(&e)
                            )))
                        }
                    }
                } else {
                    m
                };
                if !target.is_dir() {
                    let what = if dir == out {
                        "exists and is not a folder".to_string()
                    } else {
                        format!("{} is not a folder", dir.display())
                    };
                    return refuse(what);
                }
                if let Some((inner, e)) = unreadable {
                    return refuse(format!(
                        "{} cannot be looked at: {}",
                        inner.display(),
                        crate::error::os_message(&e)
                    ));
                }
                // The folder the rest would be made in must take a new file (a
                // read-only file system, a folder without write permission, /proc):
                // a probe made and removed at once.
                let probe = dir.join(format!(".snowfall-probe-{}", std::process::id()));
                match std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(&probe)
                {
                    Ok(_) => {
                        let _ = std::fs::remove_file(&probe);
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                    Err(e) => {
                        let what = if dir == out {
                            format!("cannot be written in: {}", crate::error::os_message(&e))
                        } else {
                            format!(
                                "{} cannot be written in: {}",
                                dir.display(),
                                crate::error::os_message(&e)
                            )
                        };
                        return refuse(what);
                    }
                }
                break;
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) if crate::error::is_link_loop(&e) => {
                // A loop further up: the loop itself is reported where it is.
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotADirectory => {}
            Err(e) => {
                if unreadable.is_none() {
                    unreadable = Some((dir.to_path_buf(), e));
                }
            }
        }
        p = dir.parent();
    }
    Ok(())
}

/// Refuses (input error naming `flag`) the path of a file to write that cannot be
/// one: its folder as [`check_out_folder`], its name too long, or the path itself
/// a folder, a symbolic link to nothing or a loop. Makes nothing.
pub fn check_out_file(path: &Path, flag: &str) -> Result<()> {
    let refuse = |what: &str| {
        Err(
            Error::input(format!("{what}; allowed: the path of a file to write"))
                .at(flag)
                .in_file(path),
        )
    };
    if let Some(name) = path.file_name() {
        if name.len() > MAX_NAME_BYTES {
            return refuse(&format!(
                "has a name of {} bytes, longer than the {MAX_NAME_BYTES} a file name may have",
                name.len()
            ));
        }
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        check_out_folder(parent, flag)?;
    }
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => match std::fs::metadata(path) {
            Ok(t) if t.is_dir() => refuse("is a folder"),
            Ok(_) => Ok(()),
            Err(e) if crate::error::is_link_loop(&e) => refuse("is a symbolic link loop"),
            Err(_) => refuse("is a symbolic link to nothing"),
        },
        Ok(m) if m.is_dir() => refuse("is a folder"),
        _ => Ok(()),
    }
}

/// Refuses (input error naming `flag`, with `why` saying where the folder came
/// from) the files a render will write into `dir` when one of them is squatted by
/// something that is not a regular file (a folder named like a frame, or like the
/// marker): checked with the folder, before anything is built or written.
pub fn check_frame_paths(dir: &Path, desc: &SceneDesc, frames: &[u32], flag: &str) -> Result<()> {
    let (folder, _, _) = frame_files(&desc.output);
    if !folder.is_empty() {
        check_out_folder(&dir.join(&folder), flag)?;
    }
    let mut names = vec![MARKER.to_string()];
    for &method in &desc.texture.methods {
        let mut d = desc.clone();
        d.texture.method = method;
        names.extend(frames.iter().map(|&k| scene_frame_file_name(&d, k)));
    }
    for name in names {
        let path = dir.join(&name);
        let Ok(m) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        // A symbolic link is replaced by the rename, not followed.
        let what = if m.is_dir() {
            "a folder"
        } else if !m.is_file() && !m.file_type().is_symlink() {
            "not a regular file"
        } else {
            continue;
        };
        return Err(Error::input(format!(
            "{} is {what}, where this run writes a file; allowed: a folder whose frame and {MARKER} names are free or regular files",
            path.display()
        ))
        .at(flag)
        .in_file(dir));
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
    // No frame of this size is bigger than its raw float pixels, every channel, twice
    // over (a link to a device is not read at all).
    let cap =
        2 * (width as u64 * height as u64) * 4 * (4 + output.channels.len() as u64 + 3) + (1 << 20);
    let Ok(bytes) = crate::files::read_capped(path, cap) else {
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
            shot: None,
        };
        assert_eq!(Marker::parse(&m.to_text()), Some(m.clone()));
        let d = crate::config::parse(
            "[output]\nformat = \"exr\"\nchannels = [\"depth\"]\nbackground = \"transparent\"\nfirst_frame = 1001\npattern = \"f/snow.####.exr\"\n[texture]\nmethod = [\"basic\", \"improved\"]",
            Path::new("a.toml"),
        )
        .unwrap();
        m.shot = Some(Shot::of(&d));
        assert_eq!(Marker::parse(&m.to_text()), Some(m.clone()));
        let back = m.shot.as_ref().unwrap().scene(&name_pattern(&d)).unwrap();
        for k in [0, 5] {
            assert_eq!(
                scene_frame_file_name(&back, k),
                scene_frame_file_name(&d, k)
            );
        }
        assert_eq!(back.output, d.output);
        m.untrusted.insert("frame_0003.png".into());
        m.untrusted.insert("frame_0004.png".into());
        assert_eq!(Marker::parse(&m.to_text()), Some(m));
        assert_eq!(Marker::parse("something else"), None);
        // Names with newlines, quotes and `=` stay inside their strings.
        let mut odd = Marker::parse(&Marker::of(&d).to_text()).unwrap();
        odd.name = "a\nuntrusted = \"x\"".into();
        odd.untrusted.insert("frame_x\nhash = 0.png".into());
        assert_eq!(Marker::parse(&odd.to_text()), Some(odd));
    }

    #[test]
    fn a_format_1_marker_is_an_earlier_versions() {
        let old = "snowfall scene marker 1\nname = small\nhash = 3f9a0c5be1d27e44\npattern = frame_NNNN.png\nuntrusted =\nfps = 12\n";
        assert_eq!(Marker::parse(old), None);
        assert_eq!(marker_problem(old), MarkerProblem::EarlierFormat);
        assert_eq!(marker_problem("{}"), MarkerProblem::NotAMarker);
    }

    #[test]
    fn only_the_scenes_own_frame_names_count_as_its_frames() {
        let desc = |text: &str| crate::config::parse(text, Path::new("a.toml")).unwrap();
        let d = desc("");
        assert!(is_own_frame_name(&d, "frame_0003.png"));
        assert!(is_own_frame_name(&d, "frame_12345.png"));
        for other in [
            "frame_x\nhash = 0.png",
            "frame_.png",
            "frame_0003.exr",
            "frame_00 3.png",
            "x/frame_0003.png",
        ] {
            assert!(!is_own_frame_name(&d, other), "{other:?}");
        }
        let d = desc("[output]\nformat = \"exr\"\npattern = \"f/snow.####.exr\"\n[texture]\nmethod = [\"basic\", \"improved\"]");
        assert!(is_own_frame_name(&d, "f/snow.1001_basic.exr"));
        assert!(!is_own_frame_name(&d, "f/snow.1001.exr"));
        assert!(!is_own_frame_name(&d, "f/snow.1001_isotropic.exr"));
    }

    #[test]
    fn only_our_own_temporary_names_count_as_stale() {
        assert!(is_own_temp(".frame_0003.png~node-1~77~0.partial"));
        assert!(is_own_temp("..snowfall-scene~node-1~77~3.partial"));
        assert!(!is_own_temp(".notes.txt~node-1~77~0.partial"));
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
        use std::time::Duration;
        let (young, old, lease) = (
            Duration::from_secs(1),
            Duration::from_secs(600),
            Duration::from_secs(120),
        );
        let here = crate::film::host_name().to_string();
        let me = (here.clone(), std::process::id());
        let gone = (here, u32::MAX - 1);
        let away = ("elsewhere".to_string(), 77);
        assert!(
            !temp_is_stale(Some(&me), old, lease),
            "never this process's own"
        );
        assert!(
            temp_is_stale(Some(&gone), young, lease),
            "a dead process of this host"
        );
        assert!(
            !temp_is_stale(Some(&away), young, lease),
            "another host, within the lease"
        );
        assert!(
            temp_is_stale(Some(&away), old, lease),
            "another host, past the lease"
        );
        assert!(temp_is_stale(None, young, lease), "an earlier version's");
    }
}
