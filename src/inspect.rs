//! `snowfall inspect CONFIG`: what each prototype's textures and polygon model take,
//! per method and level, in memory and on disk (the source's tables 2 and 3 and its
//! file sizes, docs/method.md §7).
//!
//! For every prototype the scene builds (the snow prototypes, then the placed
//! meshes, as [`Scene::new`] makes them), every method of `[texture] method` and
//! every level (0 = finest = `texture.resolution`, down to one voxel), one row:
//! resolution (voxels per edge, no halo), orientation count (basic: the count the
//! level is built with; improved: the most entries any voxel keeps; isotropic: none),
//! occupied voxels, bytes in memory ([`crate::texture::Texture::bytes`]), bytes on disk (the length
//! of [`encode`]'s `.snowtex` file) and build time. Each prototype's polygon model
//! gets a row too: polygons, polygon vertices, bytes in memory (see [`mesh_bytes`])
//! and the length of its OBJ file ([`write_obj`]).
//!
//! `--orientations 4,6,8,12,16` builds the basic type once per count, at every level,
//! one table section per count (the source's table 2: bytes against orientation
//! count). The isotropic and improved textures do not depend on it: they are built
//! once and repeated in every section.
//!
//! Build times are wall-clock times of one texture's build while the others build in
//! parallel (rayon, as the texture cache does). The isotropic levels are block means
//! of one finest voxelization per prototype, timed apart (see
//! [`Report::voxelize_time`]).

use std::collections::HashMap;
use std::fmt::Write as _;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::cache::TextureCache;
use crate::config::{self, CrystalKind, Method, SceneDesc, Storage, MAX_ORIENTATIONS};
use crate::error::{Error, Result};
use crate::flake::obj_write::{write_mtl, write_obj};
use crate::flake::{Material, Polygon, Prototype};
use crate::scene::{check_dense_memory, check_sparse_memory, Scene};
use crate::texture::basic::SphereDirs;
use crate::texture::encode::encode;

/// What `inspect` builds and where it writes.
#[derive(Debug, Clone, Default)]
pub struct InspectOptions {
    /// `--orientations`: the basic type's count at every level, one section each
    /// (None: the config's counts, one section).
    pub orientations: Option<Vec<u32>>,
    /// `--levels`: the levels to build (None: all).
    pub levels: Option<Range<u32>>,
    /// `--write`: the folder that receives every `.snowtex` and `.obj` file.
    pub write: Option<PathBuf>,
    /// Print a line to stderr per build stage once the run has taken a second.
    pub progress: bool,
}

/// One texture level of one prototype for one method.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureRow {
    pub prototype: u32,
    pub kind: CrystalKind,
    pub method: Method,
    /// The `--orientations` count the row's basic texture was built with (None for
    /// the config's counts and for the other methods).
    pub orientation_override: Option<u32>,
    pub level: u32,
    /// Voxels per edge, halo excluded.
    pub resolution: u32,
    /// Basic: the level's orientation count; improved: the most entries a voxel
    /// keeps; isotropic: None.
    pub orientations: Option<u32>,
    /// Voxels that hold geometry ([`crate::texture::Texture::occupied_voxels`]).
    pub occupied: usize,
    /// [`crate::texture::Texture::bytes`].
    pub memory_bytes: usize,
    /// Length of the encoded `.snowtex` file.
    pub disk_bytes: usize,
    /// The same level in quantised storage (docs/method.md §17): bytes in memory.
    pub quantized_bytes: usize,
    /// Length of the quantised level's `.snowtex` file.
    pub quantized_disk_bytes: usize,
    pub build_time: Duration,
    /// The name `--write` gives its file.
    pub file_name: String,
}

/// One prototype's polygon model.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshRow {
    pub prototype: u32,
    pub kind: CrystalKind,
    pub polygons: usize,
    /// Polygon vertices (each polygon's own, as the mesh stores them).
    pub vertices: usize,
    /// See [`mesh_bytes`].
    pub memory_bytes: usize,
    /// Length of the OBJ file.
    pub obj_bytes: usize,
    /// Length of its MTL file, when the mesh is not all snow.
    pub mtl_bytes: Option<usize>,
    /// Time to write the OBJ (and MTL) text.
    pub write_time: Duration,
    pub file_name: String,
}

/// One table of texture rows: the config's orientation counts, or one
/// `--orientations` count.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    pub orientations: Option<u32>,
    /// Sorted by prototype, then method (the config's order), then level.
    pub rows: Vec<TextureRow>,
}

/// Everything `inspect` found.
#[derive(Debug, Clone)]
pub struct Report {
    pub scene: String,
    pub resolution: u32,
    pub levels: Range<u32>,
    pub methods: Vec<Method>,
    /// The config's basic orientation counts per level (finest first).
    pub config_orientations: Vec<u32>,
    /// How many of the prototypes are generated snow (the rest are placed meshes).
    pub snow_prototypes: usize,
    pub sections: Vec<Section>,
    pub meshes: Vec<MeshRow>,
    /// Textures built (each isotropic and improved level once, the basic levels
    /// once per orientation count).
    pub textures_built: usize,
    /// Summed time of the isotropic method's finest voxelizations.
    pub voxelize_time: Duration,
    /// The `--write` folder and how many files went into it.
    pub written: Option<(PathBuf, usize)>,
    /// The basic type's direction sets (figure 19), one per orientation count used.
    pub direction_sets: Vec<DirectionRow>,
    /// With `--orientations` and the improved method: per count `n`, the improved
    /// textures capped at `n` entries per voxel (`reduction.max_entries = n`), bytes
    /// in memory summed over prototypes and levels, float and quantised (table 2 at
    /// equal `n`, against the basic type's section for `n`).
    pub improved_capped: Vec<(u32, usize, usize)>,
    pub total: Duration,
}

/// One direction set of the basic type: its spread over the sphere.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionRow {
    pub n: u32,
    /// Smallest and mean angle from a point to its nearest neighbour, degrees.
    pub min_deg: f32,
    pub mean_deg: f32,
    /// `sqrt(4 pi / n)` in degrees: the spacing of an even spread.
    pub ideal_deg: f32,
    /// Exponent `m` of (22) as settled for this count.
    pub m: f32,
    pub build_time: Duration,
}

/// Parses `--orientations`: comma-separated counts, each 1 to [`MAX_ORIENTATIONS`],
/// none twice.
pub fn parse_orientations(text: &str) -> Result<Vec<u32>> {
    let err = |why: String| {
        Error::input(format!(
            "'{}': {why}; allowed: a comma-separated list of orientation counts, each a whole number from 1 to {MAX_ORIENTATIONS}, e.g. 4,6,8,12,16",
            crate::error::clip(text)
        ))
        .at("--orientations")
    };
    let mut counts = Vec::new();
    for token in text.split(',') {
        let token = token.trim();
        let n: u32 = token
            .parse()
            .map_err(|_| err(format!("'{token}' is not a whole number")))?;
        if !(1..=MAX_ORIENTATIONS as u32).contains(&n) {
            return Err(err(format!("{n} is out of range")));
        }
        if counts.contains(&n) {
            return Err(err(format!("{n} is listed twice")));
        }
        counts.push(n);
    }
    Ok(counts)
}

/// The checks `inspect` makes of its options against the config, before anything
/// is built or written.
pub fn check_options(desc: &SceneDesc, options: &InspectOptions) -> Result<()> {
    if options.orientations.is_some() && !desc.texture.methods.contains(&Method::Basic) {
        return Err(Error::input(format!(
            "sets the basic type's orientation count, but texture.method lists only {}; add \"basic\" to [texture] method",
            method_list(&desc.texture.methods)
        ))
        .at("--orientations"));
    }
    if let Some(dir) = &options.write {
        crate::output::check_out_folder(dir, "--write")?;
    }
    Ok(())
}

/// Builds, measures and (with `--write`) writes every texture and polygon model of
/// the scene `desc` describes.
pub fn inspect(desc: &SceneDesc, options: &InspectOptions) -> Result<Report> {
    let start = Instant::now();
    check_options(desc, options)?;
    // Step 1: the prototypes, exactly as a render makes them (and with its checks).
    let scene = Scene::new(desc)?;
    let protos = scene.prototypes.clone();
    let levels_total = desc.texture.resolution.trailing_zeros() + 1;
    let levels = options.levels.clone().unwrap_or(0..levels_total);
    let keys: Vec<(u32, u32)> = (0..protos.len() as u32)
        .flat_map(|p| levels.clone().map(move |l| (p, l)))
        .collect();
    // Every method and orientation count is checked against the memory limit before
    // anything is built or written (the scene checked only the first method).
    for &method in &desc.texture.methods {
        let mut d = desc.clone();
        d.texture.method = method;
        check_dense_memory(&d)?;
        match (&options.orientations, method) {
            (Some(counts), Method::Basic) => {
                for &c in counts {
                    d.texture.orientations = vec![c];
                    check_sparse_memory(&d.texture, &protos).map_err(|mut e| {
                        e.message = format!("{} (with --orientations {c})", e.message);
                        e
                    })?;
                }
            }
            _ => check_sparse_memory(&d.texture, &protos)?,
        }
    }
    if let Some(dir) = &options.write {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, &e))?;
    }
    let written = Mutex::new(0usize);
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        if let Some(dir) = &options.write {
            let path = dir.join(name);
            std::fs::write(&path, bytes).map_err(|e| Error::io(&path, &e))?;
            *written.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        }
        Ok(())
    };
    // Step 2: each method's textures, the basic type once per orientation count.
    let counts: Vec<Option<u32>> = match &options.orientations {
        Some(c) => c.iter().copied().map(Some).collect(),
        None => vec![None],
    };
    // Progress as every subcommand shows it: a bar over the stages (one per method,
    // the basic type one per orientation count) in a terminal, a line per stage in
    // a log.
    let total_stages: usize = desc
        .texture
        .methods
        .iter()
        .map(|&m| if m == Method::Basic { counts.len() } else { 1 })
        .sum();
    let progress = crate::progress::Progress::new(
        crate::progress::Mode::detect(!options.progress),
        total_stages as u64,
        "{prefix:>10} [{bar:30}] {pos}/{len} {msg}  {elapsed} elapsed, {eta} left",
        "inspect".into(),
    );
    let say = |what: String| {
        progress.inc(1);
        progress.message(what.clone());
        progress.line(&format!(
            "inspect: {what} ({:.1} s so far)",
            start.elapsed().as_secs_f64()
        ));
    };
    let mut stages: HashMap<(Method, Option<u32>), Vec<TextureRow>> = HashMap::new();
    let mut voxelize_time = Duration::ZERO;
    let mut made_sets: Vec<(u32, std::sync::Arc<SphereDirs>, Duration)> = Vec::new();
    let mut textures_built = 0;
    let mut improved_capped = Vec::new();
    for &method in &desc.texture.methods {
        let stage_counts = if method == Method::Basic {
            counts.clone()
        } else {
            vec![None]
        };
        for count in stage_counts {
            let stage_start = Instant::now();
            let mut texture = desc.texture.clone();
            texture.method = method;
            texture.storage = Storage::Float;
            if let Some(c) = count {
                texture.orientations = vec![c];
            }
            let cache = TextureCache::new(protos.clone(), &texture, &desc.shading);
            cache.ensure(&keys);
            for set in cache.direction_records() {
                if !made_sets.iter().any(|m| m.0 == set.0) {
                    made_sets.push(set);
                }
            }
            let times: HashMap<(u32, u32), Duration> = cache
                .records()
                .into_iter()
                .map(|r| ((r.prototype, r.level), r.time))
                .collect();
            let rows = keys
                .par_iter()
                .map(|&(p, level)| {
                    let t = cache.get(p, level);
                    let bytes = encode(&t);
                    let q = (*t).clone().into_storage(Storage::Quantized);
                    let q_bytes = encode(&q);
                    let file_name = texture_file(p, method, level, count);
                    match desc.texture.storage {
                        Storage::Float => write(&file_name, &bytes)?,
                        Storage::Quantized => write(&file_name, &q_bytes)?,
                    }
                    Ok(TextureRow {
                        prototype: p,
                        kind: protos[p as usize].kind,
                        method,
                        orientation_override: count,
                        level,
                        resolution: t.resolution() - 2 * t.halo(),
                        orientations: match method {
                            Method::Isotropic => None,
                            Method::Basic => Some(texture.orientations_at(level)),
                            Method::Improved => Some(t.orientations()),
                        },
                        occupied: t.occupied_voxels(),
                        memory_bytes: t.bytes(),
                        disk_bytes: bytes.len(),
                        quantized_bytes: q.bytes(),
                        quantized_disk_bytes: q_bytes.len(),
                        build_time: times.get(&(p, level)).copied().unwrap_or_default(),
                        file_name,
                    })
                })
                .collect::<Result<Vec<TextureRow>>>()?;
            voxelize_time += cache
                .voxelization_records()
                .iter()
                .map(|v| v.3)
                .sum::<Duration>();
            textures_built += rows.len();
            say(format!(
                "{} {} textures{} built and encoded in {:.2} s",
                rows.len(),
                config::method_name(method),
                count.map_or(String::new(), |c| format!(" with {c} orientations")),
                stage_start.elapsed().as_secs_f64()
            ));
            stages.insert((method, count), rows);
        }
        if method == Method::Improved {
            for &c in options.orientations.iter().flatten() {
                let mut texture = desc.texture.clone();
                texture.method = method;
                texture.storage = Storage::Float;
                texture.reduction.max_entries = vec![c];
                let cache = TextureCache::new(protos.clone(), &texture, &desc.shading);
                cache.ensure(&keys);
                let (float, quant) = keys
                    .par_iter()
                    .map(|&(p, level)| {
                        let t = cache.get(p, level);
                        (
                            t.bytes(),
                            (*t).clone().into_storage(Storage::Quantized).bytes(),
                        )
                    })
                    .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
                improved_capped.push((c, float, quant));
                textures_built += keys.len();
            }
        }
    }

    // Step 3: the sections, each with every method's rows.
    let order = |m: Method| desc.texture.methods.iter().position(|&x| x == m);
    let sections = counts
        .iter()
        .map(|&count| {
            let mut rows: Vec<TextureRow> = desc
                .texture
                .methods
                .iter()
                .flat_map(|&m| {
                    let key = (m, if m == Method::Basic { count } else { None });
                    stages.get(&key).cloned().unwrap_or_default()
                })
                .collect();
            rows.sort_by_key(|r| (r.prototype, order(r.method), r.level));
            Section {
                orientations: count,
                rows,
            }
        })
        .collect();

    // Step 4: the polygon models.
    let meshes = protos
        .par_iter()
        .enumerate()
        .map(|(p, proto)| {
            let write_start = Instant::now();
            let coloured = !proto.materials.is_snow();
            let mtl_name = format!("p{p}.mtl");
            let obj = write_obj(
                &proto.mesh,
                &proto.materials,
                coloured.then_some(mtl_name.as_str()),
            );
            let mtl = coloured.then(|| write_mtl(&proto.materials));
            let write_time = write_start.elapsed();
            let file_name = format!("p{p}.obj");
            write(&file_name, obj.as_bytes())?;
            if let Some(mtl) = &mtl {
                write(&mtl_name, mtl.as_bytes())?;
            }
            Ok(MeshRow {
                prototype: p as u32,
                kind: proto.kind,
                polygons: proto.mesh.polygons.len(),
                vertices: proto.mesh.vertex_count(),
                memory_bytes: mesh_bytes(proto),
                obj_bytes: obj.len(),
                mtl_bytes: mtl.map(|m| m.len()),
                write_time,
                file_name,
            })
        })
        .collect::<Result<Vec<MeshRow>>>()?;

    // Step 5: the spread of the direction sets the basic type's caches made.
    made_sets.sort_by_key(|m| m.0);
    let direction_sets = made_sets
        .par_iter()
        .map(|(n, dirs, build_time)| {
            let (min, mean) = dirs.set.spacing();
            DirectionRow {
                n: *n,
                min_deg: min.to_degrees(),
                mean_deg: mean.to_degrees(),
                ideal_deg: (4.0 * std::f32::consts::PI / *n as f32).sqrt().to_degrees(),
                m: dirs.m,
                build_time: *build_time,
            }
        })
        .collect();

    let written = options.write.clone().map(|dir| {
        let n = *written.lock().unwrap_or_else(|e| e.into_inner());
        (dir, n)
    });
    let placed = scene
        .objects
        .iter()
        .filter(|o| o.prototype as usize >= desc.snow.prototypes as usize)
        .count();
    progress.finish();
    Ok(Report {
        scene: desc.name.clone(),
        resolution: desc.texture.resolution,
        levels,
        methods: desc.texture.methods.clone(),
        config_orientations: desc.texture.orientations.clone(),
        snow_prototypes: protos.len() - placed,
        sections,
        meshes,
        textures_built,
        voxelize_time,
        written,
        direction_sets,
        improved_capped,
        total: start.elapsed(),
    })
}

/// `p<proto>_<method>_l<level>[_o<orientations>].snowtex`.
pub fn texture_file(p: u32, method: Method, level: u32, count: Option<u32>) -> String {
    let o = count.map_or(String::new(), |c| format!("_o{c}"));
    format!("p{p}_{}_l{level}{o}.snowtex", config::method_name(method))
}

/// Bytes a prototype's polygon model holds in memory: the mesh's polygon list (one
/// `Vec` header per polygon), every polygon's vertex buffer (f32 x 3 per polygon
/// vertex, by capacity), and the materials (list and one index per polygon). The
/// allocator's own bookkeeping is not counted.
pub fn mesh_bytes(proto: &Prototype) -> usize {
    let mesh = &proto.mesh;
    let m = &proto.materials;
    std::mem::size_of_val(mesh)
        + mesh.polygons.capacity() * std::mem::size_of::<Polygon>()
        + mesh
            .polygons
            .iter()
            .map(|p| p.verts.capacity() * std::mem::size_of::<glam::Vec3>())
            .sum::<usize>()
        + std::mem::size_of_val(m)
        + m.list.capacity() * std::mem::size_of::<Material>()
        + m.of_polygon.capacity() * std::mem::size_of::<u32>()
}

pub fn kind_name(kind: CrystalKind) -> &'static str {
    match kind {
        CrystalKind::Dendrite => "dendrite",
        CrystalKind::Plate => "plate",
        CrystalKind::Aggregate => "aggregate",
        CrystalKind::Mesh => "mesh",
    }
}

fn method_list(methods: &[Method]) -> String {
    methods
        .iter()
        .map(|&m| config::method_name(m))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `n` with a comma every three digits.
pub fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// `n` bytes in B, KiB, MiB or GiB.
pub fn human(n: usize) -> String {
    const UNITS: [&str; 3] = ["KiB", "MiB", "GiB"];
    if n < 1024 {
        return format!("{n} B");
    }
    let mut x = n as f64 / 1024.0;
    let mut unit = 0;
    while x >= 1024.0 && unit + 1 < UNITS.len() {
        x /= 1024.0;
        unit += 1;
    }
    let digits = if x < 10.0 { 2 } else { 1 };
    format!("{x:.digits$} {}", UNITS[unit])
}

fn ms(d: Duration) -> String {
    format!("{:.2}", d.as_secs_f64() * 1e3)
}

/// Aligned columns: `right[i]` right-aligns column `i`.
fn table(header: &[&str], right: &[bool], rows: &[Vec<String>]) -> String {
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in width.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    let line = |out: &mut String, cells: &mut dyn Iterator<Item = &str>| {
        let mut text = String::new();
        for (i, cell) in cells.enumerate() {
            if i > 0 {
                text.push_str("  ");
            }
            let pad = width[i].saturating_sub(cell.chars().count());
            if right.get(i).copied().unwrap_or(false) {
                text.extend(std::iter::repeat_n(' ', pad));
                text.push_str(cell);
            } else {
                text.push_str(cell);
                text.extend(std::iter::repeat_n(' ', pad));
            }
        }
        out.push_str(text.trim_end());
        out.push('\n');
    };
    line(&mut out, &mut header.iter().copied());
    for row in rows {
        line(&mut out, &mut row.iter().map(String::as_str));
    }
    out
}

impl Report {
    /// Every texture row of every section, in order.
    pub fn texture_rows(&self) -> impl Iterator<Item = &TextureRow> {
        self.sections.iter().flat_map(|s| s.rows.iter())
    }

    fn section_title(&self, s: &Section) -> String {
        let basic = self.methods.contains(&Method::Basic);
        match s.orientations {
            Some(c) => {
                let others: Vec<Method> = self
                    .methods
                    .iter()
                    .copied()
                    .filter(|&m| m != Method::Basic)
                    .collect();
                let note = match others.len() {
                    0 => String::new(),
                    1 => format!("; {} does not depend on it", method_list(&others)),
                    _ => format!("; {} do not depend on it", method_list(&others)),
                };
                format!("== textures: basic with {c} orientations at every level (--orientations){note} ==")
            }
            None if basic => format!(
                "== textures: basic with the config's orientations ({}) ==",
                orientation_list(&self.config_orientations)
            ),
            None => "== textures ==".to_string(),
        }
    }

    /// The tables: header, one texture table per section, the polygon models, and
    /// the totals per prototype.
    pub fn tables(&self) -> String {
        let mut out = String::new();
        let placed = self.meshes.len() - self.snow_prototypes;
        let last = self.levels.end - 1;
        let _ = writeln!(
            out,
            "inspect '{}': {} prototypes ({} snow, {} placed), methods {}, finest resolution {}, levels {}..{} ({} down to {} voxels per edge)",
            self.scene,
            self.meshes.len(),
            self.snow_prototypes,
            placed,
            method_list(&self.methods),
            self.resolution,
            self.levels.start,
            self.levels.end,
            (self.resolution >> self.levels.start).max(1),
            (self.resolution >> last).max(1),
        );
        let header = [
            "proto",
            "kind",
            "method",
            "level",
            "res",
            "orient",
            "occupied",
            "memory B",
            "disk B",
            "disk",
            "build ms",
            "quant B",
            "quant disk B",
        ];
        let right = [
            true, false, false, true, true, true, true, true, true, true, true, true, true,
        ];
        for s in &self.sections {
            out.push('\n');
            out.push_str(&self.section_title(s));
            out.push('\n');
            let rows: Vec<Vec<String>> = s
                .rows
                .iter()
                .map(|r| {
                    vec![
                        r.prototype.to_string(),
                        kind_name(r.kind).to_string(),
                        config::method_name(r.method).to_string(),
                        r.level.to_string(),
                        r.resolution.to_string(),
                        r.orientations.map_or("-".to_string(), |o| o.to_string()),
                        thousands(r.occupied),
                        thousands(r.memory_bytes),
                        thousands(r.disk_bytes),
                        human(r.disk_bytes),
                        ms(r.build_time),
                        thousands(r.quantized_bytes),
                        thousands(r.quantized_disk_bytes),
                    ]
                })
                .collect();
            out.push_str(&table(&header, &right, &rows));
        }
        if self.methods.contains(&Method::Isotropic) {
            let _ = writeln!(
                out,
                "(isotropic build times exclude the finest voxelization each prototype's levels share: {} ms in all)",
                ms(self.voxelize_time)
            );
        }

        if !self.direction_sets.is_empty() {
            out.push_str("\n== direction sets of the basic type (figure 19, seed 1) ==\n");
            let rows: Vec<Vec<String>> = self
                .direction_sets
                .iter()
                .map(|d| {
                    let angle = |a: f32| {
                        if d.n < 2 {
                            "-".to_string()
                        } else {
                            format!("{a:.2}")
                        }
                    };
                    vec![
                        d.n.to_string(),
                        angle(d.min_deg),
                        angle(d.mean_deg),
                        format!("{:.2}", d.ideal_deg),
                        format!("{:.2}", d.m),
                        ms(d.build_time),
                    ]
                })
                .collect();
            out.push_str(&table(
                &[
                    "n",
                    "min spacing deg",
                    "mean spacing deg",
                    "even spread deg",
                    "m of (22)",
                    "build ms",
                ],
                &[true; 6],
                &rows,
            ));
        }

        out.push_str("\n== polygon models ==\n");
        let rows: Vec<Vec<String>> = self
            .meshes
            .iter()
            .map(|m| {
                vec![
                    m.prototype.to_string(),
                    kind_name(m.kind).to_string(),
                    thousands(m.polygons),
                    thousands(m.vertices),
                    thousands(m.memory_bytes),
                    thousands(m.obj_bytes),
                    human(m.obj_bytes),
                    m.mtl_bytes.map_or("-".to_string(), thousands),
                    ms(m.write_time),
                ]
            })
            .collect();
        out.push_str(&table(
            &[
                "proto", "kind", "polygons", "vertices", "memory B", "OBJ B", "OBJ", "MTL B",
                "write ms",
            ],
            &[true, false, true, true, true, true, true, true, true],
            &rows,
        ));

        // Totals per prototype: each method's levels on disk next to the OBJ file.
        let mut columns: Vec<(String, Method, Option<u32>)> = Vec::new();
        for &m in &self.methods {
            if m == Method::Basic {
                for s in &self.sections {
                    let name = s
                        .orientations
                        .map_or("basic".to_string(), |c| format!("basic o{c}"));
                    columns.push((name, m, s.orientations));
                }
            } else {
                columns.push((config::method_name(m).to_string(), m, None));
            }
        }
        let _ = writeln!(
            out,
            "\n== on disk per prototype, levels {}..{} summed (OBJ: the polygon model) ==",
            self.levels.start, self.levels.end
        );
        let total = |p: Option<u32>, m: Method, o: Option<u32>| -> usize {
            let section = self
                .sections
                .iter()
                .find(|s| s.orientations == o || m != Method::Basic);
            section.map_or(0, |s| {
                s.rows
                    .iter()
                    .filter(|r| r.method == m && p.is_none_or(|p| r.prototype == p))
                    .map(|r| r.disk_bytes)
                    .sum()
            })
        };
        let mut rows: Vec<Vec<String>> = self
            .meshes
            .iter()
            .map(|mesh| {
                let mut row = vec![
                    mesh.prototype.to_string(),
                    kind_name(mesh.kind).to_string(),
                    human(mesh.obj_bytes),
                ];
                row.extend(
                    columns
                        .iter()
                        .map(|(_, m, o)| human(total(Some(mesh.prototype), *m, *o))),
                );
                row
            })
            .collect();
        let mut all = vec![
            "all".to_string(),
            String::new(),
            human(self.meshes.iter().map(|m| m.obj_bytes).sum()),
        ];
        all.extend(columns.iter().map(|(_, m, o)| human(total(None, *m, *o))));
        rows.push(all);
        let mut header = vec!["proto", "kind", "OBJ"];
        header.extend(columns.iter().map(|c| c.0.as_str()));
        let right: Vec<bool> = (0..header.len()).map(|i| i != 1).collect();
        out.push_str(&table(&header, &right, &rows));

        // The same in memory, float and quantised, next to the polygon model.
        let _ = writeln!(
            out,
            "\n== in memory per prototype, levels {}..{} summed: float and quantised (quant, docs/method.md §17); model: the polygon model ==",
            self.levels.start, self.levels.end
        );
        let memory = |p: Option<u32>, m: Method, o: Option<u32>| -> (usize, usize) {
            let section = self
                .sections
                .iter()
                .find(|s| s.orientations == o || m != Method::Basic);
            section.map_or((0, 0), |s| {
                s.rows
                    .iter()
                    .filter(|r| r.method == m && p.is_none_or(|p| r.prototype == p))
                    .fold((0, 0), |a, r| {
                        (a.0 + r.memory_bytes, a.1 + r.quantized_bytes)
                    })
            })
        };
        let cells = |p: Option<u32>| -> Vec<String> {
            columns
                .iter()
                .flat_map(|(_, m, o)| {
                    let (f, q) = memory(p, *m, *o);
                    [thousands(f), thousands(q)]
                })
                .collect()
        };
        let mut rows: Vec<Vec<String>> = self
            .meshes
            .iter()
            .map(|mesh| {
                let mut row = vec![
                    mesh.prototype.to_string(),
                    kind_name(mesh.kind).to_string(),
                    thousands(mesh.memory_bytes),
                ];
                row.extend(cells(Some(mesh.prototype)));
                row
            })
            .collect();
        let mut all = vec![
            "all".to_string(),
            String::new(),
            thousands(self.meshes.iter().map(|m| m.memory_bytes).sum()),
        ];
        all.extend(cells(None));
        rows.push(all);
        let names: Vec<String> = columns
            .iter()
            .flat_map(|c| [c.0.clone(), format!("{} quant", c.0)])
            .collect();
        let mut header = vec!["proto", "kind", "model B"];
        header.extend(names.iter().map(String::as_str));
        let right: Vec<bool> = (0..header.len()).map(|i| i != 1).collect();
        out.push_str(&table(&header, &right, &rows));

        if !self.improved_capped.is_empty() {
            out.push_str("\n== table 2 at equal n: basic with n orientations (--orientations) against improved with at most n entries per voxel (reduction.max_entries = n); bytes in memory, all prototypes and levels ==\n");
            let rows: Vec<Vec<String>> = self
                .improved_capped
                .iter()
                .map(|&(n, f, q)| {
                    let (bf, bq) = memory(None, Method::Basic, Some(n));
                    let ratio = |a: usize, b: usize| format!("{:.2}", a as f64 / b.max(1) as f64);
                    vec![
                        n.to_string(),
                        thousands(bf),
                        thousands(f),
                        ratio(bf, f),
                        thousands(bq),
                        thousands(q),
                        ratio(bq, q),
                    ]
                })
                .collect();
            out.push_str(&table(
                &[
                    "n",
                    "basic B",
                    "improved B",
                    "basic/improved",
                    "basic quant B",
                    "improved quant B",
                    "basic/improved quant",
                ],
                &[true; 7],
                &rows,
            ));
        }
        out
    }

    /// The one-line summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "inspected {} textures ({} of them built; {} prototypes x {} levels x {} method(s){}) and {} polygon models in {:.2} s",
            self.texture_rows().count(),
            self.textures_built,
            self.meshes.len(),
            self.levels.len(),
            self.methods.len(),
            if self.sections.len() > 1 {
                format!(" x {} orientation sections", self.sections.len())
            } else {
                String::new()
            },
            self.meshes.len(),
            self.total.as_secs_f64()
        );
        if let Some((dir, n)) = &self.written {
            let _ = write!(s, "; wrote {n} files to {}", dir.display());
        }
        s
    }
}

/// The config's per-level counts: `384 at every level` or `24, 12, 6 by level`.
fn orientation_list(counts: &[u32]) -> String {
    match counts {
        [one] => format!("{one} at every level"),
        many => format!(
            "{} by level, the last for every coarser one",
            many.iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn desc(text: &str) -> SceneDesc {
        config::parse(text, Path::new("t.toml")).unwrap_or_else(|e| panic!("{e}"))
    }

    const HELIX: &str = "[snow]\ncount = 0\nprototypes = 1\n[texture]\nmethod = [\"isotropic\", \"basic\", \"improved\"]\nresolution = 16\norientations = [24, 12]\n[[object]]\nshape = \"helix\"\nsize_mm = 8\n";

    #[test]
    fn one_row_per_prototype_method_and_level() {
        let d = desc(HELIX);
        let r = inspect(&d, &InspectOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.sections.len(), 1);
        assert_eq!(r.meshes.len(), 2);
        assert_eq!(r.snow_prototypes, 1);
        assert_eq!(r.meshes[1].kind, CrystalKind::Mesh);
        assert!(r.meshes[1].mtl_bytes.is_some() && r.meshes[0].mtl_bytes.is_none());
        let rows = &r.sections[0].rows;
        assert_eq!(rows.len(), 2 * 3 * 5);
        assert_eq!(r.textures_built, 30);
        for (i, row) in rows.iter().enumerate() {
            let (p, m, l) = (i / 15, (i / 5) % 3, i % 5);
            assert_eq!(row.prototype as usize, p);
            assert_eq!(row.method, d.texture.methods[m]);
            assert_eq!(row.level as usize, l);
            assert_eq!(row.resolution, 16 >> l);
            match row.method {
                Method::Isotropic => assert_eq!(row.orientations, None),
                Method::Basic => assert_eq!(row.orientations, Some(if l == 0 { 24 } else { 12 })),
                Method::Improved => assert!(row.orientations.is_some()),
            }
            assert!(row.occupied > 0 && row.occupied <= (row.resolution as usize + 2).pow(3));
            assert!(row.disk_bytes > 0 && row.memory_bytes > 0);
        }
        // Every texture's file is smaller than the level in memory at the finest level.
        for row in rows.iter().filter(|r| r.level == 0) {
            assert!(row.disk_bytes < row.memory_bytes, "{row:?}");
        }
        // The quantised form is smaller than the float one in memory, and on disk
        // wherever more than a few voxels outweigh its fixed header.
        for row in rows {
            assert!(row.quantized_bytes < row.memory_bytes, "{row:?}");
            if row.occupied >= 8 {
                assert!(row.quantized_disk_bytes < row.disk_bytes, "{row:?}");
            }
        }
        let text = r.tables();
        assert!(text.contains("== polygon models =="), "{text}");
        assert!(r.summary().starts_with("inspected 30 textures"));
    }

    #[test]
    fn orientation_sections_rebuild_only_the_basic_type() {
        let d = desc(HELIX);
        let options = InspectOptions {
            orientations: Some(vec![4, 16]),
            levels: Some(0..2),
            ..InspectOptions::default()
        };
        let r = inspect(&d, &options).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.sections.len(), 2);
        // Isotropic and improved once, basic per count, and improved capped at each
        // count for table 2 at equal n.
        assert_eq!(r.textures_built, 2 * 2 * (1 + 2 + 1 + 2));
        let n: Vec<u32> = r.improved_capped.iter().map(|c| c.0).collect();
        assert_eq!(n, [4, 16]);
        assert!(r.improved_capped.iter().all(|c| c.2 < c.1));
        assert!(r.tables().contains("table 2 at equal n"));
        let basic = |s: &Section| -> Vec<usize> {
            s.rows
                .iter()
                .filter(|r| r.method == Method::Basic)
                .map(|r| r.memory_bytes)
                .collect()
        };
        let (a, b) = (basic(&r.sections[0]), basic(&r.sections[1]));
        assert!(a.iter().zip(&b).all(|(x, y)| x < y), "{a:?} {b:?}");
        let other = |s: &Section| -> Vec<TextureRow> {
            s.rows
                .iter()
                .filter(|r| r.method != Method::Basic)
                .cloned()
                .collect()
        };
        assert_eq!(other(&r.sections[0]), other(&r.sections[1]));
        assert!(r.sections[1]
            .rows
            .iter()
            .any(|r| r.file_name == "p1_basic_l1_o16.snowtex"));
        // Each count's direction set and its spread: near the even spacing.
        let n: Vec<u32> = r.direction_sets.iter().map(|d| d.n).collect();
        assert_eq!(n, [4, 16]);
        for d in &r.direction_sets {
            assert!(
                d.min_deg <= d.mean_deg && d.mean_deg > 0.8 * d.ideal_deg,
                "{d:?}"
            );
        }
        assert!(r.tables().contains("direction sets of the basic type"));
    }

    #[test]
    fn flags_are_checked() {
        assert_eq!(parse_orientations("4, 6,8").unwrap(), vec![4, 6, 8]);
        for bad in ["0", "8193", "4,,8", "x", "", "4,4", "-1"] {
            let e = parse_orientations(bad).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            assert!(e.to_string().starts_with("--orientations: "), "{e}");
        }
        assert_eq!(crate::frames::parse_levels("1..3", 5).unwrap(), 1..3);
        assert_eq!(crate::frames::parse_levels("2..", 5).unwrap(), 2..5);
        assert_eq!(crate::frames::parse_levels("..2", 5).unwrap(), 0..2);
        assert_eq!(crate::frames::parse_levels("4", 5).unwrap(), 4..5);
        for bad in ["3..3", "0..6", "5", "a", "2..1"] {
            let e = crate::frames::parse_levels(bad, 5).unwrap_err();
            assert!(e.to_string().starts_with("--levels: "), "{e}");
        }
        let iso = desc("[snow]\nprototypes = 1");
        let e = check_options(
            &iso,
            &InspectOptions {
                orientations: Some(vec![4]),
                ..InspectOptions::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("--orientations"), "{e}");
    }

    #[test]
    fn numbers_read_easily() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1000), "1,000");
        assert_eq!(thousands(10712301), "10,712,301");
        assert_eq!(human(512), "512 B");
        assert_eq!(human(1536), "1.50 KiB");
        assert_eq!(human(1_048_576), "1.00 MiB");
        assert_eq!(human(10712301), "10.2 MiB");
    }
}
