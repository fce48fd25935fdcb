//! Selection files: one sweep run on several scenes and frame ranges, the settings
//! chosen on some of them (train) and scored on the others (test)
//! (`snowfall select`, docs/studies.md "Defaults chosen out of sample").
//!
//! ```toml
//! [select]
//! name = "defaults"             # output under out/<name>/ (default: the file stem)
//! errors = ["rmse_flake", "rmse_flake_4x4"]   # each chooses its own settings
//! baseline_spp = 16             # errors as a share of each study's geometry point
//! max_time_ratio = 0.125        # optional: only settings this fast (against it)
//! repeats = 1                   # timed runs per point
//!
//! [reference]                   # as in a study file, for every scene
//! spp = 1024
//!
//! [sweep]                       # as in a study file, for every scene
//! method = ["isotropic", "improved"]
//! gamma = [0.3, 3.0]
//! geometry_spp = [16]
//!
//! [[scene]]                     # one or more
//! name = "quickstart"           # its studies: out/<select>/<name>-train/, -test/
//! scene = "quickstart.toml"     # relative to this file
//! base = { output = { width = 320, height = 180 } }
//! train = "0..2"                # frames chosen on (optional)
//! test = "24..26"               # frames scored on (optional; one of the two needed)
//! ```
//!
//! Every (scene, frames) pair is an ordinary study ([`StudyDesc`]) built from this
//! file's `[reference]` and `[sweep]` and the scene's `base`, so each point is
//! validated as a study point is, before anything runs.

use std::path::{Path, PathBuf};

use toml::{Table, Value};

use super::raw::{Float, Int, Name, Section, Text};
use super::study::{build_study, error_list, ErrorMeasure, StudyDesc};
use crate::error::{Error, Result};

/// Whether a study is chosen on or scored on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Train,
    Test,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Train => "train",
            Role::Test => "test",
        }
    }
}

/// One study of a selection: a scene at one frame range, and its role.
#[derive(Debug, Clone)]
pub struct SelectStudy {
    /// `scene[i].name`.
    pub scene: String,
    pub role: Role,
    /// The study (named `<scene>-<role>`).
    pub study: StudyDesc,
}

/// A validated selection file.
#[derive(Debug, Clone)]
pub struct SelectDesc {
    pub file: PathBuf,
    pub name: String,
    /// The errors settings are chosen by, each on its own.
    pub errors: Vec<ErrorMeasure>,
    /// `Some(spp)`: every error is divided by the error of its study's geometry
    /// point at this spp (same shadow setting), and the scores are geometric means
    /// of those ratios; `None`: the scores are plain means of the errors.
    pub baseline_spp: Option<u32>,
    /// Only settings whose frame time on the train studies is at most this share of
    /// the baseline's (geometric mean) are chosen.
    pub max_time_ratio: Option<f64>,
    /// Train studies first, then test studies, each in file order.
    pub studies: Vec<SelectStudy>,
}

/// Most `[[scene]]` tables a selection file may have.
pub const MAX_SCENES: usize = 16;

/// Reads and validates the selection file at `path`, every study it makes and every
/// point of those.
pub fn load_select(path: &Path) -> Result<SelectDesc> {
    let text = crate::files::read_text_capped(path, crate::files::MAX_CONFIG_BYTES)
        .map_err(|e| Error::input(format!("cannot read selection file: {e}")).in_file(path))?;
    let table: Table =
        toml::from_str(&text).map_err(|e| super::syntax_error(&text, &e).in_file(path))?;
    build_select(&table, path).map_err(|e| e.in_file(path))
}

fn build_select(table: &Table, path: &Path) -> Result<SelectDesc> {
    let mut root = Section::root(table);
    let mut s = root.section("select")?;
    let name = s.get("name", super::default_name(path), &Name)?;
    let errors = error_list(&mut s)?;
    let baseline_spp = if s.has("baseline_spp") {
        Some(s.get("baseline_spp", 16, &Int::range(1, super::MAX_SPP as i64))? as u32)
    } else {
        None
    };
    let max_time_ratio = if s.has("max_time_ratio") {
        if baseline_spp.is_none() {
            return Err(s.error(
                "max_time_ratio",
                "allowed only with baseline_spp (the time it is a share of)",
            ));
        }
        Some(s.get("max_time_ratio", 1.0, &Float::open_closed(0.0, 1e6))? as f64)
    } else {
        None
    };
    let repeats = s.get("repeats", 1, &Int::range(1, 100))?;
    s.finish()?;

    let reference = table_or_empty(root.raw("reference"), "reference")?;
    let sweep = table_or_empty(root.raw("sweep"), "sweep")?;
    if let Some(spp) = baseline_spp {
        let listed = match sweep.get("geometry_spp") {
            Some(Value::Integer(n)) => vec![*n],
            Some(Value::Array(a)) => a.iter().filter_map(Value::as_integer).collect(),
            _ => Vec::new(),
        };
        if !listed.contains(&(spp as i64)) {
            return Err(Error::key(
                "select.baseline_spp",
                format!("{spp} is not in sweep.geometry_spp; allowed: one of its values"),
            ));
        }
    }

    let mut scenes = root.tables("scene")?;
    if scenes.is_empty() {
        return Err(Error::key(
            "scene",
            "missing; allowed: one or more [[scene]] tables (name, scene, base, train, test)",
        ));
    }
    if scenes.len() > MAX_SCENES {
        return Err(Error::key(
            "scene",
            format!(
                "{} [[scene]] tables; allowed: at most {MAX_SCENES}",
                scenes.len()
            ),
        ));
    }
    let mut train = Vec::new();
    let mut test = Vec::new();
    let mut names: Vec<String> = Vec::new();
    for (i, sc) in scenes.iter_mut().enumerate() {
        let scene_name = sc.get("name", format!("scene{i}"), &Name)?;
        if names.contains(&scene_name) {
            return Err(sc.error(
                "name",
                format!("{scene_name:?} is taken by another [[scene]]; allowed: a name of its own"),
            ));
        }
        names.push(scene_name.clone());
        if !sc.has("scene") {
            return Err(sc.error(
                "scene",
                "missing; allowed: the path of a scene file, relative to the selection file",
            ));
        }
        let file = sc.get("scene", String::new(), &Text)?;
        let base = match sc.raw("base") {
            None => Table::new(),
            Some(Value::Table(t)) => t.clone(),
            Some(v) => {
                return Err(sc.error(
                    "base",
                    format!(
                        "expected a table of scene keys, found {}",
                        super::raw::found(v)
                    ),
                ))
            }
        };
        let mut roles = Vec::new();
        for (key, role) in [("train", Role::Train), ("test", Role::Test)] {
            if sc.has(key) {
                roles.push((role, sc.get(key, String::new(), &Text)?));
            }
        }
        if roles.is_empty() {
            return Err(sc.error(
                "train",
                "missing, and so is test; allowed: a frame range for either or both",
            ));
        }
        let at = sc.key_path("");
        let at = at.trim_end_matches('.').to_string();
        sc.finish()?;
        for (role, frames) in roles {
            let mut t = Table::new();
            let mut st = Table::new();
            st.insert(
                "name".into(),
                Value::String(format!("{scene_name}-{}", role.name())),
            );
            st.insert("scene".into(), Value::String(file.clone()));
            st.insert("frames".into(), Value::String(frames));
            st.insert("repeats".into(), Value::Integer(repeats));
            let errs = errors.iter().map(|e| Value::String(e.name().into()));
            st.insert("errors".into(), Value::Array(errs.collect()));
            t.insert("study".into(), Value::Table(st));
            t.insert("reference".into(), Value::Table(reference.clone()));
            t.insert("base".into(), Value::Table(base.clone()));
            t.insert("sweep".into(), Value::Table(sweep.clone()));
            let study = build_study(&t, path).map_err(|e| relocate(e, &at, role))?;
            let s = SelectStudy {
                scene: scene_name.clone(),
                role,
                study,
            };
            match role {
                Role::Train => train.push(s),
                Role::Test => test.push(s),
            }
        }
    }
    root.finish()?;
    if train.is_empty() || test.is_empty() {
        let missing = if train.is_empty() { "train" } else { "test" };
        return Err(Error::key(
            "scene",
            format!(
                "no [[scene]] has {missing} frames; allowed: at least one scene to {missing} on"
            ),
        ));
    }
    let mut studies = train;
    studies.extend(test);
    Ok(SelectDesc {
        file: path.to_path_buf(),
        name,
        errors,
        baseline_spp,
        max_time_ratio,
        studies,
    })
}

/// `[key]` as a table (empty when absent).
fn table_or_empty(v: Option<&Value>, key: &str) -> Result<Table> {
    match v {
        None => Ok(Table::new()),
        Some(Value::Table(t)) => Ok(t.clone()),
        Some(v) => Err(Error::key(
            key,
            format!("expected a table, found {}", super::raw::found(v)),
        )),
    }
}

/// An error of a study made from `scene[i]`, located in the selection file's words:
/// `study.frames` is the scene's `train` or `test`, `study.scene` its `scene`, a
/// `base` key its `base`; `[reference]` and `[sweep]` keys are named as they are.
fn relocate(mut e: Error, at: &str, role: Role) -> Error {
    let loc = e.location.take().unwrap_or_default();
    let moved = if let Some(rest) = loc.strip_prefix("study.frames") {
        format!("{at}.{}{rest}", role.name())
    } else if let Some(rest) = loc.strip_prefix("study.scene") {
        format!("{at}.scene{rest}")
    } else if loc.starts_with("base") {
        format!("{at}.{loc}")
    } else if loc.starts_with("the point") {
        format!("{at} ({}): {loc}", role.name())
    } else {
        loc
    };
    e.location = (!moved.is_empty()).then_some(moved);
    e
}
