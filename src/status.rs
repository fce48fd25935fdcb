//! `snowfall status DIR [--json]`: what an output folder holds, from its
//! `.snowfall-scene` marker alone (no scene file needed): the scene, the frames
//! expected, which are done (verified as `--resume` verifies), missing, corrupt or
//! untrusted, and which are claimed by whom since when. The exit code is 0 when the
//! shot is complete and 3 when it is not, so that a farm script can gate the next
//! step on it.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::output::{frame_is_complete, program_version, read_marker, scene_frame_file_name};

/// The exit code of `status` for a shot that is not complete.
pub const INCOMPLETE: i32 = 3;

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The output folder of a render (the one holding .snowfall-scene).
    pub dir: PathBuf,
    /// Print the status as one JSON object (schema in docs/guide.md, "Rendering on a farm") instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The state of one expected frame file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameState {
    /// In place and verified.
    Done,
    /// Not there.
    Missing,
    /// There but not a complete frame of the shot (truncated, another size).
    Corrupt,
    /// There, but the marker does not vouch for it: left by another scene when
    /// `--force` took the folder over, or the marker was written by another build of
    /// snowfall than this one.
    Untrusted,
}

impl FrameState {
    pub fn name(self) -> &'static str {
        match self {
            FrameState::Done => "done",
            FrameState::Missing => "missing",
            FrameState::Corrupt => "corrupt",
            FrameState::Untrusted => "untrusted",
        }
    }
}

/// One expected frame file.
#[derive(Debug, Clone)]
pub struct FrameStatus {
    /// Its frame number (`first_frame` + index).
    pub number: u32,
    /// The method, when the shot renders several.
    pub method: Option<String>,
    pub file: String,
    pub state: FrameState,
}

/// One claim in the folder.
#[derive(Debug, Clone)]
pub struct ClaimStatus {
    pub name: String,
    pub host: Option<String>,
    pub pid: Option<u32>,
    /// Since when, seconds since the Unix epoch.
    pub since: Option<f64>,
    pub lease: Option<f64>,
    /// Seconds since its holder last touched it.
    pub idle: f64,
    pub expired: bool,
}

/// What `status` found.
#[derive(Debug, Clone)]
pub struct Status {
    pub dir: PathBuf,
    pub scene: String,
    pub hash: u64,
    /// The build that wrote the marker, and whether it is this one.
    pub version: String,
    pub same_version: bool,
    pub pattern: String,
    pub first_frame: u32,
    pub frames: u32,
    pub files: Vec<FrameStatus>,
    pub claims: Vec<ClaimStatus>,
}

impl Status {
    pub fn count(&self, state: FrameState) -> usize {
        self.files.iter().filter(|f| f.state == state).count()
    }

    pub fn complete(&self) -> bool {
        self.files.iter().all(|f| f.state == FrameState::Done)
    }
}

/// Reads the status of the output folder `dir`. A folder without a readable marker
/// of this version's format is an input error naming it.
pub fn read_status(dir: &Path) -> Result<Status> {
    let refuse = |why: &str| {
        Error::input(format!(
            "{why}; allowed: the output folder of a render, holding its {} marker",
            crate::output::MARKER
        ))
        .in_file(dir)
    };
    if !dir.is_dir() {
        return Err(refuse("is not a folder"));
    }
    let marker = match read_marker(dir)? {
        Some(Ok(m)) => m,
        Some(Err(problem)) => return Err(refuse(&problem.describe())),
        None => return Err(refuse("has no .snowfall-scene marker")),
    };
    let Some(shot) = marker.shot.clone() else {
        return Err(refuse(
            "has the marker of an earlier snowfall, which does not list the shot's frames (render into it once with this version)",
        ));
    };
    let Some(desc) = shot.scene(&marker.pattern) else {
        return Err(refuse(
            "has a marker naming a format, background, channel or method this snowfall does not know",
        ));
    };
    let same_version = shot.version == program_version();
    let several = desc.texture.methods.len() > 1;
    let mut files = Vec::new();
    for &method in &desc.texture.methods {
        let mut d = desc.clone();
        d.texture.method = method;
        for k in 0..shot.frames {
            let file = scene_frame_file_name(&d, k);
            let path = dir.join(&file);
            let state = if !path.exists() {
                FrameState::Missing
            } else if !same_version || marker.untrusted.contains(&file) {
                FrameState::Untrusted
            } else if frame_is_complete(&path, &d.output) {
                FrameState::Done
            } else {
                FrameState::Corrupt
            };
            files.push(FrameStatus {
                number: shot.first_frame + k,
                method: several.then(|| crate::config::method_name(method).to_string()),
                file,
                state,
            });
        }
    }
    let claims = crate::farm::list_claims(dir)
        .into_iter()
        .map(|c| ClaimStatus {
            name: c.name,
            host: c.info.as_ref().map(|i| i.host.clone()),
            pid: c.info.as_ref().map(|i| i.pid),
            since: c.info.as_ref().map(|i| i.started),
            lease: c.info.as_ref().map(|i| i.lease),
            idle: c.idle,
            expired: c.expired,
        })
        .collect();
    Ok(Status {
        dir: dir.to_path_buf(),
        scene: marker.name,
        hash: marker.hash,
        version: shot.version,
        same_version,
        pattern: marker.pattern,
        first_frame: shot.first_frame,
        frames: shot.frames,
        files,
        claims,
    })
}

/// Frame numbers as compact ranges (`0..3, 7, 9..12`; Rust range syntax, the end
/// excluded), with the method after each when the shot has several.
fn ranges(files: &[&FrameStatus]) -> String {
    let mut runs: Vec<(u32, u32, Option<&str>)> = Vec::new();
    for f in files {
        match runs.last_mut() {
            Some((_, end, m)) if *end == f.number && *m == f.method.as_deref() => *end += 1,
            _ => runs.push((f.number, f.number + 1, f.method.as_deref())),
        }
    }
    let parts: Vec<String> = runs
        .iter()
        .map(|&(a, b, m)| {
            let r = if b == a + 1 {
                a.to_string()
            } else {
                format!("{a}..{b}")
            };
            match m {
                Some(m) => format!("{r} ({m})"),
                None => r,
            }
        })
        .collect();
    parts.join(", ")
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

impl Status {
    /// The report as text.
    pub fn text(&self) -> String {
        let mut s = format!(
            "scene: {} (hash {:016x}) in {}\n",
            self.scene,
            self.hash,
            self.dir.display()
        );
        s += &format!(
            "written by: snowfall {}{}\n",
            self.version,
            if self.same_version {
                ""
            } else {
                " (not this build: its frames are not trusted)"
            }
        );
        let last = self.first_frame + self.frames.saturating_sub(1);
        s += &format!(
            "frames expected: {} file(s), frames {}..{} ({} to {}), named {}\n",
            self.files.len(),
            self.first_frame,
            self.first_frame + self.frames,
            self.first_frame,
            last,
            self.pattern
        );
        for state in [
            FrameState::Done,
            FrameState::Missing,
            FrameState::Corrupt,
            FrameState::Untrusted,
        ] {
            let of: Vec<&FrameStatus> = self.files.iter().filter(|f| f.state == state).collect();
            if of.is_empty() && state != FrameState::Done && state != FrameState::Missing {
                continue;
            }
            s += &format!("{}: {}", state.name(), of.len());
            if !of.is_empty() && state != FrameState::Done {
                s += &format!(" ({})", ranges(&of));
            }
            s += "\n";
        }
        s += &format!("claimed: {}\n", self.claims.len());
        for c in &self.claims {
            let who = match (&c.host, c.pid) {
                (Some(h), Some(p)) => format!("{h} pid {p}"),
                _ => "(being written)".into(),
            };
            let since = c.since.map_or(String::new(), |t| {
                let now = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64());
                format!(" for {:.0} s", (now - t).max(0.0))
            });
            s += &format!(
                "  {} by {who}{since}, last heartbeat {:.0} s ago, lease {} s{}\n",
                c.name,
                c.idle,
                c.lease.map_or("?".into(), |l| format!("{l}")),
                if c.expired {
                    " (expired: the next worker takes it over)"
                } else {
                    ""
                }
            );
        }
        s += if self.complete() {
            "complete: yes"
        } else {
            "complete: no"
        };
        s
    }

    /// The report as one JSON object (docs/guide.md, "Rendering on a farm", gives the schema).
    pub fn json(&self) -> String {
        let files: Vec<String> = self
            .files
            .iter()
            .map(|f| {
                format!(
                    "{{\"number\":{},\"method\":{},\"file\":{},\"state\":\"{}\"}}",
                    f.number,
                    f.method.as_deref().map_or("null".into(), json_string),
                    json_string(&f.file),
                    f.state.name()
                )
            })
            .collect();
        let opt = |v: Option<String>| v.unwrap_or_else(|| "null".into());
        let claims: Vec<String> = self
            .claims
            .iter()
            .map(|c| {
                format!(
                    "{{\"name\":{},\"host\":{},\"pid\":{},\"since\":{},\"lease_s\":{},\"idle_s\":{:.3},\"expired\":{}}}",
                    json_string(&c.name),
                    opt(c.host.as_deref().map(json_string)),
                    opt(c.pid.map(|p| p.to_string())),
                    opt(c.since.map(|t| format!("{t:.3}"))),
                    opt(c.lease.map(|l| format!("{l}"))),
                    c.idle,
                    c.expired
                )
            })
            .collect();
        format!(
            "{{\"schema\":\"snowfall-status-1\",\"dir\":{},\"scene\":{},\"hash\":\"{:016x}\",\"version\":{},\"same_version\":{},\"pattern\":{},\"first_frame\":{},\"frames\":{},\"expected\":{},\"counts\":{{\"done\":{},\"missing\":{},\"corrupt\":{},\"untrusted\":{},\"claimed\":{}}},\"complete\":{},\"files\":[{}],\"claims\":[{}]}}",
            json_string(&self.dir.to_string_lossy()),
            json_string(&self.scene),
            self.hash,
            json_string(&self.version),
            self.same_version,
            json_string(&self.pattern),
            self.first_frame,
            self.frames,
            self.files.len(),
            self.count(FrameState::Done),
            self.count(FrameState::Missing),
            self.count(FrameState::Corrupt),
            self.count(FrameState::Untrusted),
            self.claims.len(),
            self.complete(),
            files.join(","),
            claims.join(",")
        )
    }
}

/// Runs `status`: prints the report to stdout; returns whether the shot is complete.
pub fn status(args: &StatusArgs) -> Result<bool> {
    use std::io::Write;
    let status = read_status(&args.dir)?;
    let text = if args.json {
        status.json()
    } else {
        status.text()
    };
    let _ = writeln!(std::io::stdout().lock(), "{text}");
    Ok(status.complete())
}
