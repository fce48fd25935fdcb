//! Wavefront OBJ reader for user meshes (a tree, a leaf, a hand-made crystal) that
//! become flake prototypes.
//!
//! This file owns reading OBJ text and the MTL material libraries it names into an
//! [`ObjModel`]: a triangle [`Mesh`], one optional material index per triangle, the
//! two-sided materials, and the group and object names seen. It does not scale,
//! recentre or validate against the renderer's limits; the caller does that.
//!
//! # Units
//!
//! Coordinates are kept in the file's units, unchanged. The caller scales them to
//! flake space (millimetres) and recentres the mesh.
//!
//! # The OBJ subset read
//!
//! - `v x y z [w]`: a vertex; `w` is parsed and ignored (it only matters for rational
//!   curves). `v x y z r g b` (the common vertex-colour extension) is accepted and its
//!   colours ignored. Any other count of numbers is an error.
//! - `vt u [v [w]]` and `vn i j k`: parsed (numbers must be finite), counted so that
//!   face references to them are range-checked, otherwise ignored.
//! - `f a b c ...`: a face; each vertex is `i`, `i/t`, `i//n` or `i/t/n`. Indices start
//!   at 1; negative indices count back from the last element defined so far (-1 is
//!   the last). An index of 0 or out of range is an error that says the valid range.
//! - `o name` and `g name...`: names collected (once each, first-seen order) in
//!   [`ObjModel::groups`].
//! - `usemtl name`: the material of the faces that follow; it must be defined by one
//!   of the material libraries (checked after the whole file is read, so `mtllib` may
//!   come later).
//! - `mtllib a.mtl [b.mtl ...]`: material libraries, whitespace-separated names
//!   relative to the OBJ file's folder. A library that cannot be read is an error.
//! - `s ...`: smoothing groups, ignored.
//! - `#` starts a comment (anywhere on a line); blank lines are skipped; a line whose
//!   last non-blank character is `\` continues on the next line. Errors name the line
//!   a statement starts on.
//! - Every other statement (`l`, `p`, `vp`, `curv`, `surf`, `cstype`, ...) is ignored.
//!   Nothing else is guessed: a malformed number, index or statement we read is an
//!   error.
//!
//! # The MTL subset read
//!
//! `newmtl name`, `Kd r g b` (diffuse reflectance, linear RGB in [0, 1]; one value
//! means grey), `Ks r g b` (specular; [`ObjMaterial::specular`] is its average, 0 if
//! absent) and `Ns e` (Phong exponent, >= 0, 0 if absent). OBJ materials have one
//! diffuse colour; our flakes are two-sided, so we read one extension:
//!
//! ```text
//! newmtl leaf
//! Kd 0.20 0.45 0.10        # the front: the side the face's normal points to
//! Kd_back 0.35 0.50 0.15   # snowfall extension: the back; back = Kd if absent
//! ```
//!
//! Other MTL statements (`map_Kd`, `illum`, `d`, ...) are ignored. `Kd spectral` and
//! `Kd xyz` are errors. A material that a `usemtl` selects must have a `Kd` line.
//! [`ObjModel::materials`] holds only the materials some `usemtl` selects, in the
//! order they are first selected.
//!
//! # Triangulation
//!
//! A face of k >= 3 vertices becomes the k - 2 triangles of a fan from its first
//! vertex, in the file's winding (counter-clockwise seen from the front). Triangles
//! are convex, which the voxelizer needs. Degenerate triangles (repeated vertices,
//! zero area: those `validate_mesh` would reject) are dropped and counted in
//! [`ObjModel::dropped_degenerate`]. A fan triangle that faces away from its face's
//! normal means the face is not convex (or self-intersecting), and is an error: fan
//! triangulation would silently fold it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3;

use super::{Mesh, Polygon};
use crate::error::{Error, Result};

/// One material of a model: the two sides' diffuse colours (linear RGB); OBJ has no
/// back colour, so back = front unless the MTL file gives a `Kd_back r g b` line (our
/// documented extension).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjMaterial {
    pub name: String,
    /// Diffuse reflectance of the side the triangle's normal points to (`Kd`).
    pub front: Vec3,
    /// Diffuse reflectance of the other side (`Kd_back`, else `Kd`).
    pub back: Vec3,
    /// Average of `Ks`, 0 if absent.
    pub specular: f32,
    /// `Ns`, 0 if absent.
    pub phong_exponent: f32,
}

/// A model: triangles in the file's units, each with the index of its material (None:
/// no usemtl in effect).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjModel {
    /// Triangles only, in the file's units.
    pub mesh: Mesh,
    /// One entry per triangle of `mesh`: an index into `materials`.
    pub material: Vec<Option<u32>>,
    /// The materials some `usemtl` selects, in first-selected order.
    pub materials: Vec<ObjMaterial>,
    /// `g` and `o` names seen, once each, in first-seen order.
    pub groups: Vec<String>,
    /// Fan triangles dropped because they have zero area.
    pub dropped_degenerate: usize,
}

/// Largest OBJ or MTL file read (1 GiB): a bigger one is refused before it is read.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Reads `path` (and the MTL files it names with `mtllib`, relative to its folder).
/// Each must be a regular file of at most [`MAX_FILE_BYTES`].
pub fn load_obj(path: &Path) -> Result<ObjModel> {
    let text = read_text(path)
        .map_err(|e| Error::input(format!("cannot read the model: {e}")).in_file(path))?;
    let folder = path.parent().map_or_else(PathBuf::new, Path::to_path_buf);
    let mut mtl = |name: &str| {
        let file = folder.join(name);
        read_text(&file).map_err(|e| format!("{}: {e}", file.display()))
    };
    parse_obj(&text, path, &mut mtl)
}

/// Every file a model at `path` reads: the model itself, then the material libraries
/// its `mtllib` statements name (relative to its folder), each once, in first-seen
/// order. The scene hash covers their bytes, so editing an MTL changes the scene.
pub fn files_read(path: &Path) -> Vec<PathBuf> {
    let mut files = vec![path.to_path_buf()];
    let Ok(text) = read_text(path) else {
        return files;
    };
    let folder = path.parent().map_or_else(PathBuf::new, Path::to_path_buf);
    for (_, statement) in logical_lines(&text) {
        let mut tokens = statement.split_whitespace();
        if tokens.next() == Some("mtllib") {
            for name in tokens {
                let file = folder.join(name);
                if !files.contains(&file) {
                    files.push(file);
                }
            }
        }
    }
    files
}

/// A whole file as UTF-8 text (a leading byte-order mark dropped), or a message
/// saying why not: read through a cap of [`MAX_FILE_BYTES`], never trusting the
/// size a FIFO or a device reports.
fn read_text(path: &Path) -> std::result::Result<String, String> {
    crate::files::read_text_capped(path, MAX_FILE_BYTES)
}

/// Parses OBJ text; `file` is for messages; `mtl` resolves an mtllib name to its text
/// (so tests need no files): return Err(message) if missing.
pub fn parse_obj(
    text: &str,
    file: &Path,
    mtl: &mut dyn FnMut(&str) -> std::result::Result<String, String>,
) -> Result<ObjModel> {
    let at = |line: usize, message: String| {
        Error::input(message)
            .at(format!("line {line}"))
            .in_file(file)
    };
    let folder = file.parent().map_or_else(PathBuf::new, Path::to_path_buf);
    // A byte-order mark some editors write first is not part of the first statement.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);

    let mut positions: Vec<Vec3> = Vec::new();
    let mut texcoords = 0usize;
    let mut normals = 0usize;
    let mut mesh = Mesh::default();
    let mut material: Vec<Option<u32>> = Vec::new();
    let mut groups: Vec<String> = Vec::new();
    let mut dropped_degenerate = 0usize;
    let mut faces = 0usize;
    // Materials selected by usemtl (name, first line), and the one in effect.
    let mut selected: Vec<(String, usize)> = Vec::new();
    let mut current: Option<u32> = None;
    // Materials defined by the libraries, and which libraries were read.
    let mut library = Library::default();
    let mut libraries_read: Vec<String> = Vec::new();

    for (line, statement) in logical_lines(text) {
        let mut tokens = statement.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        let args: Vec<&str> = tokens.collect();
        match keyword {
            "v" => {
                let numbers = numbers(&args).map_err(|m| at(line, m))?;
                match numbers.as_slice() {
                    [x, y, z] | [x, y, z, _] | [x, y, z, _, _, _] => {
                        positions.push(Vec3::new(*x, *y, *z));
                    }
                    other => {
                        return Err(at(
                            line,
                            format!(
                                "a vertex is `v x y z` with an optional w (or `v x y z r g b` with colours), found {} number{}",
                                other.len(),
                                plural(other.len())
                            ),
                        ))
                    }
                }
            }
            "vt" => {
                let n = numbers(&args).map_err(|m| at(line, m))?.len();
                if !(1..=3).contains(&n) {
                    return Err(at(
                        line,
                        format!("a texture coordinate is `vt u [v [w]]`, found {n} numbers"),
                    ));
                }
                texcoords += 1;
            }
            "vn" => {
                let n = numbers(&args).map_err(|m| at(line, m))?.len();
                if n != 3 {
                    return Err(at(
                        line,
                        format!("a normal is `vn i j k`, found {n} number{}", plural(n)),
                    ));
                }
                normals += 1;
            }
            "f" => {
                if args.len() < 3 {
                    return Err(at(
                        line,
                        format!("a face needs at least 3 vertices, found {}", args.len()),
                    ));
                }
                let mut verts = Vec::with_capacity(args.len());
                for token in &args {
                    let i = face_vertex(token, positions.len(), texcoords, normals)
                        .map_err(|m| at(line, m))?;
                    match positions.get(i) {
                        Some(p) => verts.push(*p),
                        None => {
                            return Err(at(line, format!("vertex index `{token}` is out of range")))
                        }
                    }
                }
                faces += 1;
                let (triangles, dropped) = triangulate(&verts).map_err(|m| at(line, m))?;
                dropped_degenerate += dropped;
                material.extend(std::iter::repeat_n(current, triangles.len()));
                mesh.polygons.extend(triangles);
            }
            "o" => {
                let name = rest(&statement, keyword);
                if !name.is_empty() && !groups.iter().any(|g| g == name) {
                    groups.push(name.to_string());
                }
            }
            "g" => {
                for name in &args {
                    if !groups.iter().any(|g| g == name) {
                        groups.push((*name).to_string());
                    }
                }
            }
            "usemtl" => {
                let name = rest(&statement, keyword);
                if name.is_empty() {
                    return Err(at(line, "usemtl needs a material name".to_string()));
                }
                let index = match selected.iter().position(|(n, _)| n == name) {
                    Some(i) => i,
                    None => {
                        selected.push((name.to_string(), line));
                        selected.len() - 1
                    }
                };
                current =
                    Some(u32::try_from(index).map_err(|_| {
                        at(line, "too many materials (more than 2^32)".to_string())
                    })?);
            }
            "mtllib" => {
                if args.is_empty() {
                    return Err(at(line, "mtllib needs at least one file name".to_string()));
                }
                for name in &args {
                    if libraries_read.iter().any(|n| n == name) {
                        continue;
                    }
                    let text = mtl(name).map_err(|m| {
                        at(line, format!("cannot read material library `{name}`: {m}"))
                    })?;
                    library.parse(&text, &folder.join(name))?;
                    libraries_read.push((*name).to_string());
                }
            }
            // Smoothing groups and every statement outside the subset are ignored.
            _ => {}
        }
    }

    // Step: the model must have something to render.
    if mesh.polygons.is_empty() {
        let message = if faces == 0 {
            "the model has no faces: it needs at least one `f` statement".to_string()
        } else {
            format!(
                "all {dropped_degenerate} triangles of the model's {faces} face{} are degenerate (zero area)",
                plural(faces)
            )
        };
        return Err(Error::input(message).in_file(file));
    }

    // Step: resolve the selected materials against the libraries.
    let mut materials = Vec::with_capacity(selected.len());
    for (name, line) in &selected {
        let Some(def) = library.get(name) else {
            return Err(at(line.to_owned(), library.undefined_message(name)));
        };
        materials.push(def.material(*line)?);
    }

    Ok(ObjModel {
        mesh,
        material,
        materials,
        groups,
        dropped_degenerate,
    })
}

/// `"s"` when `n` is not 1.
fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// The logical lines of `text` with the number of the line each starts on: trailing
/// `\` joins the next line, `#` starts a comment, `\r` before a newline is dropped.
fn logical_lines(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in text.lines().enumerate() {
        let number = i + 1;
        let trimmed = raw.trim_end();
        let (body, continues) = match trimmed.strip_suffix('\\') {
            Some(body) => (body, true),
            None => (trimmed, false),
        };
        let (start, mut joined) = pending.take().unwrap_or((number, String::new()));
        if !joined.is_empty() {
            joined.push(' ');
        }
        joined.push_str(body);
        if continues {
            pending = Some((start, joined));
        } else {
            out.push((start, strip_comment(joined)));
        }
    }
    if let Some((start, joined)) = pending {
        out.push((start, strip_comment(joined)));
    }
    out
}

/// `line` up to its first `#`.
fn strip_comment(mut line: String) -> String {
    if let Some(i) = line.find('#') {
        line.truncate(i);
    }
    line
}

/// The statement's text after its keyword, trimmed (names may contain spaces).
fn rest<'a>(statement: &'a str, keyword: &str) -> &'a str {
    let s = statement.trim_start();
    s.strip_prefix(keyword).unwrap_or(s).trim()
}

/// Every token as a finite f32.
fn numbers(tokens: &[&str]) -> std::result::Result<Vec<f32>, String> {
    tokens.iter().map(|t| number(t)).collect()
}

/// One token as a finite f32.
fn number(token: &str) -> std::result::Result<f32, String> {
    match token.parse::<f32>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!(
            "`{token}` is not a finite number (NaN and infinities are not allowed, and f32 ends near 3.4e38)"
        )),
        Err(_) => Err(format!("expected a number, found `{token}`")),
    }
}

/// The 0-based position index of one face vertex `i`, `i/t`, `i//n` or `i/t/n`, with
/// every index it names checked against what is defined so far.
fn face_vertex(
    token: &str,
    positions: usize,
    texcoords: usize,
    normals: usize,
) -> std::result::Result<usize, String> {
    let parts: Vec<&str> = token.split('/').collect();
    let form_error =
        || format!("face vertex `{token}` is not one of the forms `v`, `v/vt`, `v//vn`, `v/vt/vn`");
    let (v, t, n) = match parts.as_slice() {
        [v] => (*v, None, None),
        [v, t] if !t.is_empty() => (*v, Some(*t), None),
        [v, t, n] if !n.is_empty() => (*v, (!t.is_empty()).then_some(*t), Some(*n)),
        _ => return Err(form_error()),
    };
    if v.is_empty() {
        return Err(form_error());
    }
    if let Some(t) = t {
        index(t, texcoords, "texture coordinate")?;
    }
    if let Some(n) = n {
        index(n, normals, "normal")?;
    }
    index(v, positions, "vertex")
}

/// A 1-based (or negative, relative) OBJ index into `count` elements, as 0-based.
fn index(token: &str, count: usize, kind: &str) -> std::result::Result<usize, String> {
    let range = || {
        if count == 0 {
            format!("no {kind} is defined before this line")
        } else {
            format!("valid {kind} indices here are 1..={count} or -{count}..=-1")
        }
    };
    let digits = token.strip_prefix(['-', '+']).unwrap_or(token);
    let Ok(i) = token.parse::<i64>() else {
        if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!("{kind} index {token} is out of range: {}", range()));
        }
        return Err(format!(
            "expected a {kind} index (a non-zero integer), found `{token}`"
        ));
    };
    if i == 0 {
        return Err(format!(
            "{kind} index 0 is not allowed (OBJ indices start at 1; negative ones count back from -1): {}",
            range()
        ));
    }
    let magnitude = usize::try_from(i.unsigned_abs()).unwrap_or(usize::MAX);
    if magnitude > count {
        return Err(format!("{kind} index {i} is out of range: {}", range()));
    }
    Ok(if i > 0 {
        magnitude - 1
    } else {
        count - magnitude
    })
}

/// Relative size (of the triangle's extent) under which an edge, or the square root
/// of the area, counts as zero: four times what `validate_mesh` rejects, so that every
/// triangle kept passes it.
const DEGENERATE: f32 = 4e-6;

/// The fan triangles of one face, and how many were dropped as degenerate; an error
/// if the face is not convex or its size overflows f32.
fn triangulate(verts: &[Vec3]) -> std::result::Result<(Vec<Polygon>, usize), String> {
    let face_area = Polygon::new(verts.to_vec()).area_vector();
    if !face_area.is_finite() {
        return Err(too_large());
    }
    let Some((&first, others)) = verts.split_first() else {
        return Ok((Vec::new(), 0));
    };
    let mut triangles = Vec::with_capacity(others.len().saturating_sub(1));
    let mut dropped = 0;
    for (k, pair) in others.windows(2).enumerate() {
        let [b, c] = pair else { continue };
        let triangle = Polygon::new(vec![first, *b, *c]);
        if is_degenerate(&triangle.verts)? {
            dropped += 1;
            continue;
        }
        if triangle.area_vector().dot(face_area) <= 0.0 {
            return Err(format!(
                "the face is not convex (or it crosses itself): its fan triangle {} from the first vertex faces backward; split it into convex faces or triangulate it",
                k + 1
            ));
        }
        triangles.push(triangle);
    }
    Ok((triangles, dropped))
}

fn too_large() -> String {
    "the face's coordinates are too large: its size overflows f32".to_string()
}

/// Whether a triangle has (relatively) zero area or coinciding vertices, measured as
/// `validate_mesh` does, relative to its largest vertex distance from its centroid.
fn is_degenerate(tri: &[Vec3]) -> std::result::Result<bool, String> {
    let [a, b, c] = tri else {
        return Ok(true);
    };
    let centroid = (*a + *b + *c) / 3.0;
    let extent = tri
        .iter()
        .map(|v| (*v - centroid).length())
        .fold(0.0, f32::max);
    if !extent.is_finite() {
        return Err(too_large());
    }
    if extent == 0.0 {
        return Ok(true);
    }
    let edge = (*b - *a)
        .length()
        .min((*c - *b).length())
        .min((*a - *c).length());
    let area = 0.5 * (*b - *a).cross(*c - *a).length();
    if !area.is_finite() {
        return Err(too_large());
    }
    Ok(edge <= DEGENERATE * extent || area <= DEGENERATE * extent * extent)
}

/// One material as an MTL file defines it, before it is known to be selected.
#[derive(Debug, Clone)]
struct MtlDef {
    name: String,
    file: PathBuf,
    line: usize,
    kd: Option<Vec3>,
    kd_back: Option<Vec3>,
    ks: Option<Vec3>,
    ns: Option<f32>,
}

impl MtlDef {
    /// The material, if it has the diffuse colour a selected material needs.
    fn material(&self, used_at: usize) -> Result<ObjMaterial> {
        let Some(front) = self.kd else {
            return Err(Error::input(format!(
                "material `{}` (selected by usemtl at line {used_at} of the OBJ file) has no `Kd r g b` line; snowfall needs its diffuse colour",
                self.name
            ))
            .at(format!("line {}", self.line))
            .in_file(&self.file));
        };
        Ok(ObjMaterial {
            name: self.name.clone(),
            front,
            back: self.kd_back.unwrap_or(front),
            specular: self.ks.map_or(0.0, |ks| (ks.x + ks.y + ks.z) / 3.0),
            phong_exponent: self.ns.unwrap_or(0.0),
        })
    }
}

/// Every material the libraries read so far define, by name.
#[derive(Debug, Default)]
struct Library {
    defs: Vec<MtlDef>,
    by_name: HashMap<String, usize>,
}

impl Library {
    fn get(&self, name: &str) -> Option<&MtlDef> {
        self.by_name.get(name).and_then(|&i| self.defs.get(i))
    }

    /// Why `name` cannot be selected, with the names that can.
    fn undefined_message(&self, name: &str) -> String {
        if self.defs.is_empty() {
            return format!("usemtl `{name}`: no material library (mtllib) defines any material");
        }
        let mut names: Vec<&str> = self.defs.iter().map(|d| d.name.as_str()).take(8).collect();
        if self.defs.len() > names.len() {
            names.push("...");
        }
        format!(
            "usemtl `{name}`: no material of that name is defined; defined: {}",
            names.join(", ")
        )
    }

    /// Reads one MTL file's text; `file` is for messages.
    fn parse(&mut self, text: &str, file: &Path) -> Result<()> {
        let at = |line: usize, message: String| {
            Error::input(message)
                .at(format!("line {line}"))
                .in_file(file)
        };
        let mut current: Option<usize> = None;
        for (line, statement) in logical_lines(text) {
            let mut tokens = statement.split_whitespace();
            let Some(keyword) = tokens.next() else {
                continue;
            };
            let args: Vec<&str> = tokens.collect();
            if keyword == "newmtl" {
                let name = rest(&statement, keyword);
                if name.is_empty() {
                    return Err(at(line, "newmtl needs a material name".to_string()));
                }
                if let Some(old) = self.get(name) {
                    return Err(at(
                        line,
                        format!(
                            "material `{name}` is defined twice (first in {} at line {})",
                            old.file.display(),
                            old.line
                        ),
                    ));
                }
                self.by_name.insert(name.to_string(), self.defs.len());
                current = Some(self.defs.len());
                self.defs.push(MtlDef {
                    name: name.to_string(),
                    file: file.to_path_buf(),
                    line,
                    kd: None,
                    kd_back: None,
                    ks: None,
                    ns: None,
                });
                continue;
            }
            if !matches!(keyword, "Kd" | "Kd_back" | "Ks" | "Ns") {
                continue;
            }
            let Some(def) = current.and_then(|i| self.defs.get_mut(i)) else {
                return Err(at(line, format!("`{keyword}` before any `newmtl`")));
            };
            match keyword {
                "Kd" => def.kd = Some(colour(keyword, &args).map_err(|m| at(line, m))?),
                "Kd_back" => def.kd_back = Some(colour(keyword, &args).map_err(|m| at(line, m))?),
                "Ks" => def.ks = Some(colour(keyword, &args).map_err(|m| at(line, m))?),
                _ => {
                    let ns = match numbers(&args).map_err(|m| at(line, m))?.as_slice() {
                        [ns] if *ns >= 0.0 => *ns,
                        [ns] => {
                            return Err(at(
                                line,
                                format!("Ns is a Phong exponent >= 0, found {ns}"),
                            ))
                        }
                        other => {
                            return Err(at(
                                line,
                                format!("expected `Ns exponent`, found {} numbers", other.len()),
                            ))
                        }
                    };
                    def.ns = Some(ns);
                }
            }
        }
        Ok(())
    }
}

/// `KEY r g b` (or `KEY v` for grey), each a reflectance in [0, 1].
fn colour(keyword: &str, args: &[&str]) -> std::result::Result<Vec3, String> {
    if let Some(form @ ("spectral" | "xyz")) = args.first().copied() {
        return Err(format!(
            "`{keyword} {form}` is not supported: use `{keyword} r g b` (linear RGB in [0, 1])"
        ));
    }
    let c = match numbers(args)?.as_slice() {
        [v] => Vec3::splat(*v),
        [r, g, b] => Vec3::new(*r, *g, *b),
        other => {
            return Err(format!(
                "expected `{keyword} r g b` (or one value for grey), found {} number{}",
                other.len(),
                plural(other.len())
            ))
        }
    };
    if c.min_element() < 0.0 || c.max_element() > 1.0 {
        return Err(format!(
            "{keyword} values are reflectances in [0, 1], found {} {} {}",
            c.x, c.y, c.z
        ));
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::validate_mesh;

    const CUBE: &str = "\
# a unit cube
o cube
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
g sides
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 2 3 7 6
f 3 4 8 7
f 4 1 5 8
";

    fn no_mtl(name: &str) -> std::result::Result<String, String> {
        Err(format!("no file {name}"))
    }

    fn parse(text: &str) -> Result<ObjModel> {
        parse_obj(text, Path::new("model.obj"), &mut no_mtl)
    }

    /// The error `text` gives, printed, checked to name `line N` and contain `needle`.
    fn error(text: &str, line: usize, needle: &str) -> String {
        let err = match parse(text) {
            Ok(model) => panic!("expected an error, got {model:?}"),
            Err(e) => e,
        };
        let shown = err.to_string();
        assert_eq!(err.exit_code(), 2, "{shown}");
        assert_eq!(
            err.location.as_deref(),
            Some(format!("line {line}").as_str()),
            "{shown}"
        );
        assert!(
            shown.starts_with(&format!("model.obj: line {line}: ")),
            "{shown}"
        );
        assert!(shown.contains(needle), "{shown:?} lacks {needle:?}");
        assert!(!shown.contains('\n'), "{shown:?} is not one line");
        shown
    }

    fn outward(model: &ObjModel) {
        let centre = Vec3::splat(0.5);
        for p in &model.mesh.polygons {
            let c = p.verts.iter().copied().sum::<Vec3>() / 3.0;
            assert!(p.normal().dot(c - centre) > 0.0, "{p:?} faces inward");
        }
    }

    #[test]
    fn cube_becomes_twelve_outward_triangles_of_area_six() {
        let model = parse(CUBE).unwrap();
        assert_eq!(model.mesh.polygons.len(), 12);
        assert!(model.mesh.polygons.iter().all(|p| p.verts.len() == 3));
        assert!((model.mesh.area() - 6.0).abs() < 1e-5);
        assert_eq!(model.material, vec![None; 12]);
        assert!(model.materials.is_empty());
        assert_eq!(model.groups, vec!["cube".to_string(), "sides".to_string()]);
        assert_eq!(model.dropped_degenerate, 0);
        assert_eq!(validate_mesh(&model.mesh), Ok(()));
        outward(&model);
    }

    #[test]
    fn negative_indices_count_back_from_the_last_vertex() {
        let relative = "\
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
f -4 -1 -2 -3
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f -4 -3 -2 -1
f -8 -7 -3 -4
f 2 3 -2 -3
f -6 -5 -1 -2
f -5 -8 -4 -1
";
        let model = parse(relative).unwrap();
        let absolute = parse(CUBE).unwrap();
        assert_eq!(model.mesh, absolute.mesh);
    }

    #[test]
    fn texture_and_normal_forms_are_accepted_and_checked() {
        let text = "\
v 0 0 0
v 1 0 0
v 0 1 0
v 1 1 0
vt 0 0
vt 1 0
vt 0 1 0
vn 0 0 1
s 1
f 1/1 2/2 3/3
f 1//1 2//1 3//1
f 1/1/1 2/2/1 3/3/1
s off
f 2/2/1 4/1/1 3/3/1
";
        let model = parse(text).unwrap();
        assert_eq!(model.mesh.polygons.len(), 4);
        assert_eq!(validate_mesh(&model.mesh), Ok(()));
        let base = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
        error(
            &format!("{base}f 1/2 2/1 3/1\n"),
            6,
            "texture coordinate index 2 is out of range: valid texture coordinate indices here are 1..=1",
        );
        error(
            &format!("{base}f 1//2 2//1 3//1\n"),
            6,
            "normal index 2 is out of range",
        );
        error(
            &format!("{base}f 1/1/1/1 2 3\n"),
            6,
            "is not one of the forms",
        );
        error(&format!("{base}f 1// 2 3\n"), 6, "is not one of the forms");
        error(&format!("{base}f /1 2 3\n"), 6, "is not one of the forms");
        error(
            &format!("{base}f 1/x 2 3\n"),
            6,
            "expected a texture coordinate index",
        );
        error(&format!("{base}vt\n"), 6, "`vt u [v [w]]`, found 0");
        error(&format!("{base}vn 1 0\n"), 6, "`vn i j k`, found 2");
    }

    const LEAF_MTL: &str = "\
# two materials
newmtl leaf
Kd 0.2 0.4 0.1
Kd_back 0.3 0.5 0.2
Ks 0.1 0.2 0.3
Ns 32
illum 2
map_Kd leaf.png

newmtl bark
Kd 0.5
newmtl unused
";

    #[test]
    fn materials_give_front_and_back_colours() {
        let text = "\
mtllib leaf.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
f 1 2 3
usemtl bark
f 1 2 3 4
usemtl leaf
f 1 3 4
usemtl bark
f 1 2 3
";
        let mut asked = Vec::new();
        let mut mtl = |name: &str| {
            asked.push(name.to_string());
            if name == "leaf.mtl" {
                Ok(LEAF_MTL.to_string())
            } else {
                Err("not found".to_string())
            }
        };
        let model = parse_obj(text, Path::new("dir/tree.obj"), &mut mtl).unwrap();
        assert_eq!(asked, vec!["leaf.mtl".to_string()]);
        assert_eq!(
            model.material,
            vec![None, Some(0), Some(0), Some(1), Some(0)]
        );
        let bark = &model.materials[0];
        assert_eq!(bark.name, "bark");
        assert_eq!(bark.front, Vec3::splat(0.5));
        assert_eq!(bark.back, bark.front, "back = front without Kd_back");
        assert_eq!((bark.specular, bark.phong_exponent), (0.0, 0.0));
        let leaf = &model.materials[1];
        assert_eq!(leaf.name, "leaf");
        assert_eq!(leaf.front, Vec3::new(0.2, 0.4, 0.1));
        assert_eq!(leaf.back, Vec3::new(0.3, 0.5, 0.2));
        assert!((leaf.specular - 0.2).abs() < 1e-6);
        assert_eq!(leaf.phong_exponent, 32.0);
        assert_eq!(model.materials.len(), 2, "only selected materials are kept");
    }

    #[test]
    fn usemtl_may_precede_mtllib() {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl leaf\nf 1 2 3\nmtllib a.mtl\n";
        let mut mtl = |_: &str| Ok(LEAF_MTL.to_string());
        let model = parse_obj(text, Path::new("m.obj"), &mut mtl).unwrap();
        assert_eq!(model.material, vec![Some(0)]);
        assert_eq!(model.materials[0].name, "leaf");
    }

    fn mtl_error(mtl_text: &str, line: usize, needle: &str) -> String {
        let text = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n";
        let mut mtl = |_: &str| Ok(mtl_text.to_string());
        let err = parse_obj(text, Path::new("d/x.obj"), &mut mtl).unwrap_err();
        let shown = err.to_string();
        let prefix = format!("{}: line {line}: ", Path::new("d").join("m.mtl").display());
        assert!(
            shown.starts_with(&prefix),
            "{shown:?} does not start with {prefix:?}"
        );
        assert!(shown.contains(needle), "{shown:?} lacks {needle:?}");
        shown
    }

    #[test]
    fn mtl_errors_name_the_mtl_file_and_line() {
        mtl_error(
            "newmtl a\nKd 1.5 0 0\n",
            2,
            "reflectances in [0, 1], found 1.5 0 0",
        );
        mtl_error(
            "newmtl a\nKd 0.1 0.2\n",
            2,
            "expected `Kd r g b` (or one value for grey), found 2",
        );
        mtl_error(
            "newmtl a\nKd_back nan 0 0\n",
            2,
            "`nan` is not a finite number",
        );
        mtl_error(
            "newmtl a\nKd spectral x.spd\n",
            2,
            "`Kd spectral` is not supported",
        );
        mtl_error("Kd 1 1 1\nnewmtl a\n", 1, "`Kd` before any `newmtl`");
        mtl_error(
            "newmtl a\nKd 1 1 1\nNs -1\n",
            3,
            "Ns is a Phong exponent >= 0",
        );
        mtl_error("newmtl a\nKd 1 1 1\nnewmtl a\n", 3, "defined twice");
        mtl_error(
            "# no colour\n\nnewmtl a\nmap_Kd a.png\n",
            3,
            "has no `Kd r g b` line",
        );
        mtl_error("newmtl\n", 1, "newmtl needs a material name");
    }

    #[test]
    fn every_error_names_its_line_and_what_is_allowed() {
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        let shown = [
            error("v 0 0 0\nv 1 x 0\n", 2, "expected a number, found `x`"),
            error("v nan 0 0\n", 1, "`nan` is not a finite number"),
            error("v 0 inf 0\n", 1, "`inf` is not a finite number"),
            error("v 0 0 1e39\n", 1, "`1e39` is not a finite number"),
            error("v 1 2\n", 1, "a vertex is `v x y z` with an optional w"),
            error("v 1 2 3 4 5\n", 1, "found 5 numbers"),
            error(&format!("{tri}f 0 1 2\n"), 4, "vertex index 0 is not allowed"),
            error(
                &format!("{tri}f 1 2 4\n"),
                4,
                "vertex index 4 is out of range: valid vertex indices here are 1..=3 or -3..=-1",
            ),
            error(&format!("{tri}f 1 2 -4\n"), 4, "vertex index -4 is out of range"),
            error("f 1 2 3\n", 1, "no vertex is defined before this line"),
            error(
                &format!("{tri}f 1 2 99999999999999999999999\n"),
                4,
                "vertex index 99999999999999999999999 is out of range: valid vertex indices here are 1..=3",
            ),
            error(&format!("{tri}f 1 2 1.5\n"), 4, "expected a vertex index (a non-zero integer)"),
            error(&format!("{tri}f 1 2\n"), 4, "a face needs at least 3 vertices, found 2"),
            error(&format!("{tri}f\n"), 4, "found 0"),
            error(&format!("{tri}usemtl\n"), 4, "usemtl needs a material name"),
            error(
                &format!("{tri}usemtl glass\nf 1 2 3\n"),
                4,
                "usemtl `glass`: no material library (mtllib) defines any material",
            ),
            error(
                &format!("{tri}mtllib gone.mtl\nf 1 2 3\n"),
                4,
                "cannot read material library `gone.mtl`: no file gone.mtl",
            ),
            error(&format!("{tri}mtllib\n"), 4, "mtllib needs at least one file name"),
            error(
                "v 0 0 0\nv 2 0 0\nv 2 2 0\nv 1.8 0.2 0\nv 0 2 0\nf 1 2 3 4 5\n",
                6,
                "the face is not convex",
            ),
            error(
                "v 0 0 0\nv 1 1 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 4\n",
                5,
                "the face is not convex",
            ),
            error(
                "v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nf 1 2 3\n",
                4,
                "too large",
            ),
        ];
        for s in &shown {
            println!("{s}");
        }
    }

    #[test]
    fn undefined_material_lists_the_defined_ones() {
        let text = "mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl lef\nf 1 2 3\n";
        let mut mtl = |_: &str| Ok(LEAF_MTL.to_string());
        let err = parse_obj(text, Path::new("model.obj"), &mut mtl).unwrap_err();
        assert_eq!(
            err.to_string(),
            "model.obj: line 5: usemtl `lef`: no material of that name is defined; defined: leaf, bark, unused"
        );
    }

    #[test]
    fn empty_models_are_errors_without_a_line() {
        for text in [
            "",
            "\n\n",
            "# only\n# comments\n",
            "v 0 0 0\nv 1 0 0\nl 1 2\n",
        ] {
            let err = parse(text).unwrap_err();
            assert_eq!(err.location, None);
            assert_eq!(
                err.to_string(),
                "model.obj: the model has no faces: it needs at least one `f` statement"
            );
        }
        let err = parse("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n").unwrap_err();
        assert_eq!(
            err.to_string(),
            "model.obj: all 2 triangles of the model's 2 faces are degenerate (zero area)"
        );
    }

    #[test]
    fn degenerate_triangles_are_dropped_and_counted() {
        let text = "\
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
f 1 2 2 3 4
f 1 2 5
f 1 2 3
v 0 0 0.000001
v 1 0 0
v 0.5 0.0000001 0
f 6 7 8
";
        let model = parse(text).unwrap();
        assert_eq!(model.dropped_degenerate, 3);
        assert_eq!(model.mesh.polygons.len(), 3);
        assert_eq!(model.material.len(), 3);
        assert_eq!(validate_mesh(&model.mesh), Ok(()));
    }

    #[test]
    fn comments_continuations_and_unknown_statements() {
        let text = "\
v 0 0 0 # origin\r
v 1 0 0 1\r
v 0 1 0 0.5 0.5 0.5\r
l 1 2
p 1
curv 0 1 1 2
cstype bspline
f 1 \\
  2 \\
  3
f 1 2 \\
   nan
";
        let err = parse(text).unwrap_err();
        assert_eq!(err.location.as_deref(), Some("line 11"));
        assert!(err.to_string().contains("`nan`"), "{err}");
        let ok = parse(&text.replace("nan", "3")).unwrap();
        assert_eq!(ok.mesh.polygons.len(), 2);
        // A continuation at the end of the file still ends the statement.
        let model = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 \\").unwrap();
        assert_eq!(model.mesh.polygons.len(), 1);
    }

    #[test]
    fn hand_written_mesh_passes_validation() {
        // A hexagon, a pentagon fan, and a slightly non-planar quad.
        let mut text = String::new();
        for k in 0..6 {
            let a = k as f32 * std::f32::consts::TAU / 6.0;
            text.push_str(&format!("v {} {} 0\n", a.cos(), a.sin()));
        }
        text.push_str("f 1 2 3 4 5 6\n");
        text.push_str("v 0 0 1\nv 1 0 1\nv 1 1 1.01\nv 0 1 1\nf -4 -3 -2 -1\n");
        let model = parse(&text).unwrap();
        assert_eq!(model.mesh.polygons.len(), 6);
        assert_eq!(validate_mesh(&model.mesh), Ok(()));
    }

    /// A tiny deterministic generator for the no-panic check.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 33
        }
        fn pick<'a>(&mut self, items: &[&'a str]) -> &'a str {
            let n = items.len() as u64;
            items.get((self.next() % n) as usize).copied().unwrap_or("")
        }
    }

    #[test]
    fn random_inputs_never_panic_and_results_validate() {
        let keywords = [
            "v", "v", "v", "v", "f", "f", "f", "vt", "vn", "g", "o", "usemtl", "mtllib", "s", "#",
            "\\", "l", "",
        ];
        // Mostly well-formed arguments per keyword, sometimes anything at all.
        let coords = [
            "0", "1", "-1", "2", "0.5", "1e-7", "-0", "3", "0.25", "1e-30",
        ];
        let indices = [
            "1", "2", "3", "4", "-1", "-2", "-3", "1/1", "2//1", "3/1/1", "5", "6",
        ];
        let names = ["m", "m", "m", "a", "leaf"];
        let anything = [
            "0",
            "1",
            "-1",
            "1e30",
            "1e39",
            "nan",
            "inf",
            "x",
            "1/1",
            "1//1",
            "1/1/1",
            "//",
            "/",
            "a",
            "m",
            "0",
            "99999999999999999999",
            "-99999999999999999999",
            "\\",
            "#",
            "1e-30",
            "+2",
            "0x1",
            "",
        ];
        let mut rng = Lcg(7);
        let mut ok = 0;
        for _ in 0..20000 {
            let mut text = String::new();
            if !rng.next().is_multiple_of(4) {
                text.push_str("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 1\nv 0 0 1\nv 1 1 0\n");
                text.push_str("vt 0 0\nvn 0 0 1\n");
            }
            for _ in 0..(rng.next() % 20) {
                let keyword = rng.pick(&keywords);
                let (usual, arity): (&[&str], u64) = match keyword {
                    "v" | "vn" => (&coords, 3),
                    "vt" => (&coords, 2),
                    "f" => (&indices, 3 + rng.next() % 2),
                    _ => (&names, 1),
                };
                let arity = if rng.next().is_multiple_of(8) {
                    rng.next() % 7
                } else {
                    arity
                };
                text.push_str(keyword);
                for _ in 0..arity {
                    text.push(' ');
                    let word = if rng.next().is_multiple_of(20) {
                        rng.pick(&anything)
                    } else {
                        rng.pick(usual)
                    };
                    text.push_str(word);
                }
                text.push_str(if rng.next().is_multiple_of(5) {
                    "\r\n"
                } else {
                    "\n"
                });
            }
            let mut mtl = |name: &str| {
                if name == "m" {
                    Ok("newmtl m\nKd 0.5 0.5 0.5\nnewmtl a\n".to_string())
                } else {
                    Err("missing".to_string())
                }
            };
            if let Ok(model) = parse_obj(&text, Path::new("fuzz.obj"), &mut mtl) {
                ok += 1;
                assert_eq!(validate_mesh(&model.mesh), Ok(()), "{text}");
                assert_eq!(model.material.len(), model.mesh.polygons.len());
                for m in model.material.iter().flatten() {
                    assert!((*m as usize) < model.materials.len());
                }
            }
        }
        assert!(ok > 500, "only {ok} random models were valid");
    }

    #[test]
    fn load_obj_reads_a_file_and_its_mtllib() {
        let dir = std::env::temp_dir().join(format!("snowfall-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let obj = format!("mtllib leaf.mtl\nusemtl leaf\n{CUBE}");
        std::fs::write(dir.join("cube.obj"), obj).unwrap();
        std::fs::write(dir.join("leaf.mtl"), LEAF_MTL).unwrap();
        let model = load_obj(&dir.join("cube.obj")).unwrap();
        assert_eq!(model.mesh.polygons.len(), 12);
        assert_eq!(model.material, vec![Some(0); 12]);
        assert_eq!(model.materials[0].back, Vec3::new(0.3, 0.5, 0.2));
        assert_eq!(validate_mesh(&model.mesh), Ok(()));
        assert_eq!(
            files_read(&dir.join("cube.obj")),
            vec![dir.join("cube.obj"), dir.join("leaf.mtl")]
        );

        // A missing library, a missing model, and a model that is not UTF-8.
        std::fs::write(dir.join("bad.obj"), format!("mtllib none.mtl\n{CUBE}")).unwrap();
        let err = load_obj(&dir.join("bad.obj")).unwrap_err();
        assert_eq!(err.location.as_deref(), Some("line 1"));
        assert!(
            err.to_string().contains(&format!(
                "cannot read material library `none.mtl`: {}: ",
                dir.join("none.mtl").display()
            )),
            "{err}"
        );
        let err = load_obj(&dir.join("absent.obj")).unwrap_err();
        assert_eq!(err.exit_code(), 2);
        let shown = err.to_string();
        let expected = format!(
            "{}: cannot read the model: ",
            dir.join("absent.obj").display()
        );
        assert!(shown.starts_with(&expected), "{shown}");
        println!("{shown}");
        std::fs::write(dir.join("latin1.obj"), b"v 0 0 0\n# caf\xe9\n").unwrap();
        let err = load_obj(&dir.join("latin1.obj")).unwrap_err();
        assert!(
            err.to_string().ends_with(
                "latin1.obj: cannot read the model: not UTF-8 text (invalid byte at offset 13)"
            ),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
