//! `snowfall export CONFIG --frame K --out DIR [--format obj|ply] [--quiet]`: the flakes
//! of one frame as triangle meshes in world space, and the camera, light, sky and
//! shading that render them, for other tools.
//!
//! # What is exported
//! Exactly the instances [`Scene::prepare`] gives for frame `K` (what the renderer
//! draws: the flakes between `camera.near` and `camera.far` whose bound the view
//! frustum meets), built with the geometry renderer so that no texture is made. Each
//! flake is its prototype's polygons at its true size (the volume renderer's widening
//! of sub-pixel flakes does not apply), in world metres: every vertex is placed by the
//! inverse of the instance's `flake_from_world()` (camera-relative, as the renderer
//! draws it) computed in f64, plus the camera position in f64, so a scene far from the
//! origin keeps its precision.
//!
//! # Files
//! - `--format obj` (default): `DIR/flakes.obj`, one `o flake_<id>` per flake (`id` =
//!   [`crate::scene::Instance::flake`]: the falling flake's index, or `flakes + j`
//!   for `[[object]]` `j`), vertices shared within a flake, one `f` line per polygon
//!   in the prototype's winding (counter-clockwise seen from the front), each object
//!   starting with its `usemtl`. Coordinates are rounded to the nanometre and written
//!   in the shortest form that parses back to that f64. `DIR/flakes.mtl`: `snow` and
//!   one entry per distinct material of the scene's prototypes, named `p<P>m<I>` after
//!   the first prototype `P` and its material `I` that has it (stable for a given
//!   config, whichever frame is exported), written by [`obj_write::write_material`]:
//!   `Kd` front, `Kd_back` back (the extension `flake::obj` reads), `Ks`, `Ns`.
//!   Snow is written as the renderer shades it: `Kd 1 1 1`, `Ks` = `shading.c_specular`,
//!   `Ns` = `shading.phong_exponent`.
//! - `--format ply`: `DIR/flakes.ply`, binary little-endian: vertices as `double x y
//!   z` (world metres), faces as `list uchar uint vertex_indices` (polygons of more
//!   than 255 corners are fanned into triangles) with `uchar red green blue` (the
//!   front colour, sRGB-encoded), `float front_red front_green front_blue back_red
//!   back_green back_blue` (linear `Kd` of the two sides), `float specular
//!   phong_exponent` (as in the MTL) and `uint flake` (the flake id).
//! - `DIR/scene.json`: frame, time, units and axes, camera, light, sky, shading, the
//!   mesh file with its counts, and the flakes drawn faded at the ends of the range
//!   with their opacity (see [`SceneJson`]).
//!
//! Every file is made in memory first and written atomically
//! ([`film::write_atomically`]); every input is checked before anything is written.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use glam::{DAffine3, DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;

use crate::accel::FlakeBvh;
use crate::config::{self, Renderer};
use crate::error::{Error, Result};
use crate::film::{self, srgb_encode};
use crate::flake::obj_write::{self, share_vertices, SharedVertices};
use crate::flake::{Material, Prototype};
use crate::frames::{parse_range_within, RangeWords};
use crate::inspect::thousands;
use crate::scene::{Instance, PrepareTimes, Scene};

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The scene config (TOML); every key is documented in docs/config.md.
    pub config: PathBuf,
    /// The frame to export by number, `output.first_frame` (default 0) to the shot's
    /// last (frame index k = K - first_frame is at time k / fps).
    #[arg(long, value_name = "K", allow_hyphen_values = true)]
    pub frame: String,
    /// The folder that receives the mesh file and scene.json (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// `obj` (Wavefront OBJ + MTL, the default) or `ply` (binary little-endian PLY).
    #[arg(long, value_name = "FORMAT", allow_hyphen_values = true)]
    pub format: Option<String>,
    /// Print no summary.
    #[arg(long)]
    pub quiet: bool,
    /// Override a config key: KEY a dotted key (`output.width`), VALUE in TOML syntax
    /// (`--set output.width=1920 --set texture.method=improved`; a bare word is a
    /// string). Repeatable; checked like the key in the file. Applied before the scene
    /// hash, so `--resume` tells an overridden scene from the file's.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// The mesh formats `--format` accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Obj,
    Ply,
}

pub const FORMATS: &[(&str, Format)] = &[("obj", Format::Obj), ("ply", Format::Ply)];

/// The name of the mesh file in the output folder.
pub const MESH_STEM: &str = "flakes";

/// Parses `--format`.
pub fn parse_format(text: &str) -> Result<Format> {
    FORMATS
        .iter()
        .find(|(n, _)| *n == text.trim())
        .map(|&(_, f)| f)
        .ok_or_else(|| {
            Error::input(format!(
                "{:?} is not a mesh format; allowed: \"obj\", \"ply\"",
                crate::error::clip(text)
            ))
            .at("--format")
        })
}

/// Parses `--frame K` against a shot of `total` frames numbered from `first`
/// (`output.first_frame`); returns the frame's index (0 = the shot's first).
pub fn parse_frame(text: &str, first: u32, total: u32) -> Result<u32> {
    let end = first.saturating_add(total);
    let allowed = format!(
        "one frame K with {first} <= K < {end} (the shot has {total} frames, numbered from {first})"
    );
    let range = parse_range_within(
        text,
        first..end,
        RangeWords {
            flag: "--frame",
            noun: "frame",
            allowed: allowed.clone(),
            beyond: "goes beyond the shot",
        },
    )?;
    if range.len() != 1 {
        return Err(Error::input(format!(
            "'{}' is more than one frame; allowed: {allowed}",
            crate::error::clip(text)
        ))
        .at("--frame"));
    }
    Ok(range.start - first)
}

/// One exported file, made in memory.
struct OutFile {
    name: String,
    bytes: Vec<u8>,
}

/// What an export did and how long each phase took.
#[derive(Debug, Clone, Default)]
pub struct ExportSummary {
    pub frame: u32,
    pub time_s: f64,
    pub flakes: usize,
    pub simulated: usize,
    pub polygons: usize,
    pub triangles: usize,
    pub vertices: usize,
    /// (file name, bytes), in the order written.
    pub files: Vec<(String, usize)>,
    pub setup: Duration,
    pub prepare: PrepareTimes,
    pub meshes: Duration,
    pub writing: Duration,
    pub total: Duration,
}

impl ExportSummary {
    /// The short report printed at the end of an export.
    pub fn report(&self, scene_name: &str, out: &Path) -> String {
        let secs = |d: Duration| format!("{:.2} s", d.as_secs_f64());
        let bytes: usize = self.files.iter().map(|f| f.1).sum();
        let files: Vec<String> = self
            .files
            .iter()
            .map(|(n, b)| format!("{n} {} B", thousands(*b)))
            .collect();
        format!(
            "exported frame {} (t = {:.4} s) of '{scene_name}' into {} in {}\n\
             flakes: {} exported of {} simulated; {} polygons, {} triangles, {} vertices\n\
             files: {} ({:.2} MiB in all)\n\
             phases: setup {}, fall paths {}, BVH {}, meshes {}, writing {}",
            self.frame,
            self.time_s,
            out.display(),
            secs(self.total),
            self.flakes,
            self.simulated,
            thousands(self.polygons),
            thousands(self.triangles),
            thousands(self.vertices),
            files.join(", "),
            bytes as f64 / (1024.0 * 1024.0),
            secs(self.setup),
            secs(self.prepare.fall),
            secs(self.prepare.bvh),
            secs(self.meshes),
            secs(self.writing),
        )
    }
}

/// Runs `snowfall export`.
pub fn export(args: ExportArgs) -> Result<()> {
    let start = Instant::now();
    // Step 1: check everything the user gave before anything is built or written.
    let mut desc = config::load_with(&args.config, &args.set)?;
    let format = args
        .format
        .as_deref()
        .map_or(Ok(Format::Obj), parse_format)?;
    let frame = parse_frame(&args.frame, desc.output.first_frame, desc.output.frames)?;
    crate::output::check_out_folder(&args.out, "--out")?;
    // The geometry renderer's scene builds no texture; its instances are the same.
    desc.render.renderer = Renderer::Geometry;
    let scene = Scene::new(&desc).map_err(|e| e.in_file(&args.config))?;
    let mut summary = ExportSummary {
        setup: start.elapsed(),
        ..Default::default()
    };

    // Progress as every subcommand shows it: a bar over the three stages in a
    // terminal, a line per stage in a log.
    let progress = crate::progress::Progress::new(
        crate::progress::Mode::detect(args.quiet),
        3,
        "{prefix:>10} [{bar:30}] {pos}/{len} {msg}  {elapsed} elapsed",
        "export".into(),
    );
    let stage = |what: String| {
        progress.inc(1);
        progress.message(what.clone());
        progress.line(&format!(
            "export: {what} ({:.2} s so far)",
            start.elapsed().as_secs_f64()
        ));
    };

    // Step 2: the frame's flakes, as what the renderer draws.
    let prepared = scene.prepare(frame, FlakeBvh::new(), &mut summary.prepare);
    stage(format!(
        "frame {frame}: {} flakes in view",
        prepared.instances.len()
    ));

    // Step 3: the files, in memory.
    let t = Instant::now();
    let (files, counts) = export_files(&scene, frame, &prepared.instances, format);
    summary.meshes = t.elapsed();
    stage(format!("meshes: {} triangles", counts.triangles));

    // Step 4: write them; on a failure, take back what this run wrote.
    let t = Instant::now();
    let written = write_all(&args.out, &files);
    progress.finish();
    written?;
    summary.writing = t.elapsed();
    progress.line(&format!(
        "export: wrote {} file(s) into {} ({:.2} s so far)",
        files.len(),
        args.out.display(),
        start.elapsed().as_secs_f64()
    ));
    summary.frame = frame;
    summary.time_s = scene.time(frame);
    summary.flakes = prepared.instances.len();
    summary.simulated = scene.flake_count() + scene.objects.len();
    summary.polygons = counts.polygons;
    summary.triangles = counts.triangles;
    summary.vertices = counts.vertices;
    summary.files = files
        .iter()
        .map(|f| (f.name.clone(), f.bytes.len()))
        .collect();
    summary.total = start.elapsed();
    if !args.quiet {
        eprintln!("{}", summary.report(&scene.desc.name, &args.out));
    }
    Ok(())
}

/// Writes every file into `out` (made if missing), each atomically. If one fails,
/// the files already written and a folder made here are removed.
fn write_all(out: &Path, files: &[OutFile]) -> Result<()> {
    let existed = out.is_dir();
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, &e))?;
    let mut written = Vec::new();
    for f in files {
        let path = out.join(&f.name);
        if let Err(e) = film::write_atomically(&path, &f.bytes) {
            for p in &written {
                let _ = std::fs::remove_file(p);
            }
            if !existed {
                let _ = std::fs::remove_dir(out);
            }
            return Err(e);
        }
        written.push(path);
    }
    Ok(())
}

/// What the mesh file holds.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Counts {
    pub flakes: usize,
    pub polygons: usize,
    /// Polygons fanned into triangles: `sum (corners - 2)`.
    pub triangles: usize,
    pub vertices: usize,
}

/// One prototype made ready for export: its shared vertices and each polygon's
/// material.
struct ProtoOut {
    shared: SharedVertices,
    /// Per polygon, an index into [`MaterialTable::list`].
    material: Vec<u32>,
    triangles: usize,
}

/// The scene's distinct materials, snow first, with stable names.
struct MaterialTable {
    /// (name, material as the renderer shades it).
    list: Vec<(String, Material)>,
}

impl MaterialTable {
    /// Snow (resolved against `[shading]`), then every distinct non-snow material of
    /// the prototypes in prototype order, named after its first `(prototype, index)`;
    /// and per prototype, its materials' positions in the list.
    fn new(scene: &Scene) -> (MaterialTable, Vec<Vec<u32>>) {
        let s = &scene.desc.shading;
        let snow = Material {
            specular: s.c_specular,
            phong_exponent: s.phong_exponent,
            ..Material::SNOW
        };
        let mut list = vec![("snow".to_string(), snow)];
        let key = |m: &Material| material_numbers(m).map(f32::to_bits);
        let mut seen: std::collections::HashMap<[u32; 8], u32> = Default::default();
        let of_proto = scene
            .prototypes
            .iter()
            .enumerate()
            .map(|(p, proto)| {
                proto
                    .materials
                    .list
                    .iter()
                    .enumerate()
                    .map(|(i, m)| {
                        if *m == Material::SNOW {
                            return 0;
                        }
                        *seen.entry(key(m)).or_insert_with(|| {
                            list.push((format!("p{p}m{i}"), *m));
                            list.len() as u32 - 1
                        })
                    })
                    .collect()
            })
            .collect();
        (MaterialTable { list }, of_proto)
    }
}

impl ProtoOut {
    fn new(p: &Prototype, material_index: &[u32]) -> ProtoOut {
        let material = (0..p.mesh.polygons.len())
            .map(|i| {
                p.materials
                    .of_polygon
                    .get(i)
                    .and_then(|&m| material_index.get(m as usize))
                    .copied()
                    .unwrap_or(0)
            })
            .collect();
        ProtoOut {
            shared: share_vertices(&p.mesh),
            material,
            triangles: p
                .mesh
                .polygons
                .iter()
                .map(|q| q.verts.len().saturating_sub(2))
                .sum(),
        }
    }
}

/// World (m) from flake space (mm) for one instance: the inverse of its
/// camera-relative `flake_from_world` in f64, then the camera position in f64.
fn world_from_flake(inst: &Instance, camera: DVec3) -> DAffine3 {
    let m = inst.flake_from_world();
    let flake_from_rel = DAffine3::from_mat3_translation(
        glam::Mat3::from(m.matrix3).as_dmat3(),
        Vec3::from(m.translation).as_dvec3(),
    );
    DAffine3::from_translation(camera) * flake_from_rel.inverse()
}

/// World positions of one flake's shared vertices.
fn world_positions(shared: &SharedVertices, world_from_flake: &DAffine3) -> Vec<DVec3> {
    shared
        .positions
        .iter()
        .map(|v| world_from_flake.transform_point3(v.as_dvec3()))
        .collect()
}

/// `x` rounded to the nanometre (what the OBJ file holds).
fn nanometre(x: f64) -> f64 {
    let r = (x * 1e9).round() / 1e9;
    if r.is_finite() {
        r
    } else {
        x
    }
}

/// The files of frame `frame`'s `instances`, and what the mesh holds.
fn export_files(
    scene: &Scene,
    frame: u32,
    instances: &[Instance],
    format: Format,
) -> (Vec<OutFile>, Counts) {
    // Step 1: per prototype in view, shared vertices and materials.
    let (materials, of_proto) = MaterialTable::new(scene);
    let mut protos: Vec<Option<ProtoOut>> = (0..scene.prototypes.len()).map(|_| None).collect();
    for inst in instances {
        let p = inst.prototype as usize;
        if protos[p].is_none() {
            protos[p] = Some(ProtoOut::new(&scene.prototypes[p], &of_proto[p]));
        }
    }
    let proto = |inst: &Instance| protos[inst.prototype as usize].as_ref();
    let camera = scene.desc.camera.position.as_dvec3();
    let mut counts = Counts {
        flakes: instances.len(),
        ..Default::default()
    };
    for inst in instances {
        if let Some(p) = proto(inst) {
            counts.polygons += p.shared.faces.len();
            counts.triangles += p.triangles;
            counts.vertices += p.shared.positions.len();
        }
    }
    // Vertices before each flake's.
    let offsets: Vec<usize> = instances
        .iter()
        .scan(0, |acc, inst| {
            let first = *acc;
            *acc += proto(inst).map_or(0, |p| p.shared.positions.len());
            Some(first)
        })
        .collect();

    // Step 2: the mesh file(s), one chunk per flake made in parallel, in order.
    let mut files = Vec::new();
    let mesh_name = match format {
        Format::Obj => {
            let obj_name = format!("{MESH_STEM}.obj");
            let mtl_name = format!("{MESH_STEM}.mtl");
            let mut obj = String::new();
            let _ = writeln!(
                obj,
                "# snowfall export: frame {frame} of '{}', {} flakes, {} polygons, {} triangles\n\
                 # world metres, y up, right-handed; faces counter-clockwise seen from their front\n\
                 mtllib {mtl_name}",
                scene.desc.name, counts.flakes, counts.polygons, counts.triangles
            );
            let chunks: Vec<String> = instances
                .par_iter()
                .zip(offsets.par_iter())
                .map(|(inst, &offset)| {
                    let mut out = String::new();
                    let Some(p) = proto(inst) else {
                        return out;
                    };
                    let _ = writeln!(out, "o flake_{}", inst.flake);
                    let world = world_positions(&p.shared, &world_from_flake(inst, camera));
                    for w in world {
                        let _ = writeln!(
                            out,
                            "v {} {} {}",
                            nanometre(w.x),
                            nanometre(w.y),
                            nanometre(w.z)
                        );
                    }
                    let mut current = None;
                    obj_write::write_faces(
                        &mut out,
                        &p.shared.faces,
                        offset,
                        &mut current,
                        |i, _| Some(materials.list[p.material[i] as usize].0.as_str()),
                    );
                    out
                })
                .collect();
            for c in chunks {
                obj.push_str(&c);
            }
            let mut mtl = String::from(obj_write::MTL_HEADER);
            for (name, m) in &materials.list {
                obj_write::write_material(&mut mtl, name, m);
            }
            files.push(OutFile {
                name: obj_name.clone(),
                bytes: obj.into_bytes(),
            });
            files.push(OutFile {
                name: mtl_name,
                bytes: mtl.into_bytes(),
            });
            obj_name
        }
        Format::Ply => {
            let name = format!("{MESH_STEM}.ply");
            files.push(OutFile {
                name: name.clone(),
                bytes: ply(
                    scene, frame, instances, &protos, &materials, &offsets, counts,
                ),
            });
            name
        }
    };

    // Step 3: scene.json.
    let mut json = SceneJson::new(scene, frame, &mesh_name, format, counts);
    // The geometry renderer's instances carry their fade as `density_scale`.
    json.faded = instances
        .iter()
        .filter(|i| i.density_scale < 1.0)
        .map(|i| FadedJson {
            flake: i.flake,
            opacity: i.density_scale,
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&json).unwrap_or_default();
    text.push('\n');
    files.push(OutFile {
        name: "scene.json".to_string(),
        bytes: text.into_bytes(),
    });
    (files, counts)
}

/// The binary little-endian PLY of the flakes (see the module's doc).
fn ply(
    scene: &Scene,
    frame: u32,
    instances: &[Instance],
    protos: &[Option<ProtoOut>],
    materials: &MaterialTable,
    offsets: &[usize],
    counts: Counts,
) -> Vec<u8> {
    let proto = |inst: &Instance| protos[inst.prototype as usize].as_ref();
    let camera = scene.desc.camera.position.as_dvec3();
    // Faces of more than 255 corners are fanned (the count is a uchar).
    let faces_of = |p: &ProtoOut| -> usize {
        p.shared
            .faces
            .iter()
            .map(|f| if f.len() > 255 { f.len() - 2 } else { 1 })
            .sum()
    };
    let faces: usize = instances.iter().filter_map(proto).map(faces_of).sum();
    let mut out = Vec::new();
    let mut header = String::new();
    let _ = write!(
        header,
        "ply\nformat binary_little_endian 1.0\n\
         comment snowfall export: frame {frame} of '{}', {} flakes\n\
         comment world metres, y up, right-handed; faces counter-clockwise seen from their front\n\
         comment red green blue: front Kd sRGB-encoded; front_* back_*: linear Kd of each side\n\
         element vertex {}\nproperty double x\nproperty double y\nproperty double z\n\
         element face {faces}\nproperty list uchar uint vertex_indices\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         property float front_red\nproperty float front_green\nproperty float front_blue\n\
         property float back_red\nproperty float back_green\nproperty float back_blue\n\
         property float specular\nproperty float phong_exponent\nproperty uint flake\n\
         end_header\n",
        scene.desc.name, counts.flakes, counts.vertices
    );
    out.extend_from_slice(header.as_bytes());
    // Vertices, one chunk per flake.
    let chunks: Vec<Vec<u8>> = instances
        .par_iter()
        .map(|inst| {
            let Some(p) = proto(inst) else {
                return Vec::new();
            };
            let mut b = Vec::with_capacity(24 * p.shared.positions.len());
            for w in world_positions(&p.shared, &world_from_flake(inst, camera)) {
                for c in w.to_array() {
                    b.extend_from_slice(&c.to_le_bytes());
                }
            }
            b
        })
        .collect();
    for c in chunks {
        out.extend_from_slice(&c);
    }
    // Faces.
    let u8c = |c: f32| (srgb_encode(c.clamp(0.0, 1.0)) * 255.0 + 0.5) as u8;
    for (inst, &offset) in instances.iter().zip(offsets) {
        let Some(p) = proto(inst) else {
            continue;
        };
        for (i, face) in p.shared.faces.iter().enumerate() {
            let m = &materials.list[p.material[i] as usize].1;
            let mut tail = Vec::with_capacity(47);
            tail.extend([u8c(m.front.x), u8c(m.front.y), u8c(m.front.z)]);
            for c in material_numbers(m) {
                tail.extend_from_slice(&c.to_le_bytes());
            }
            tail.extend_from_slice(&inst.flake.to_le_bytes());
            let index = |v: u32| (v as usize + offset) as u32;
            let mut polygon = |corners: &[u32]| {
                out.push(corners.len() as u8);
                for &v in corners {
                    out.extend_from_slice(&index(v).to_le_bytes());
                }
                out.extend_from_slice(&tail);
            };
            if face.len() > 255 {
                for k in 1..face.len() - 1 {
                    polygon(&[face[0], face[k], face[k + 1]]);
                }
            } else {
                polygon(face);
            }
        }
    }
    out
}

/// `DIR/scene.json`: everything another renderer needs to draw the exported flakes as
/// snowfall does.
#[derive(Debug, Serialize)]
pub struct SceneJson {
    /// `"snowfall export 1"`.
    pub format: &'static str,
    pub scene: String,
    pub frame: u32,
    /// Seconds: `frame / fps`.
    pub time_s: f64,
    pub fps: f32,
    pub units: Units,
    pub camera: CameraJson,
    pub light: LightJson,
    pub sky: SkyJson,
    pub shading: ShadingJson,
    pub mesh: MeshJson,
    /// The flakes drawn faded at the ends of `[near, far]`, with their opacity:
    /// the geometry renderer keeps each for a camera sample with that probability
    /// (stochastic transparency, its shadow and sky rays alike), as a mask of that
    /// opacity does. Every other flake is opaque.
    pub faded: Vec<FadedJson>,
}

/// One faded flake of [`SceneJson::faded`].
#[derive(Debug, Serialize)]
pub struct FadedJson {
    /// Its id, as in its `o flake_<id>` line or the PLY `flake` property.
    pub flake: u32,
    /// The share of camera samples that see it, in `(0, 1)`.
    pub opacity: f32,
}

#[derive(Debug, Serialize)]
pub struct Units {
    pub length: &'static str,
    pub angles: &'static str,
    pub colours: &'static str,
    pub up: [f32; 3],
    pub handedness: &'static str,
    pub note: &'static str,
}

#[derive(Debug, Serialize)]
pub struct CameraJson {
    pub position: [f32; 3],
    pub target: [f32; 3],
    /// The config's `up` as given.
    pub up: [f32; 3],
    /// Unit view direction, `normalize(target - position)`.
    pub forward: [f32; 3],
    /// Unit image right, `normalize(forward x up)`.
    pub right: [f32; 3],
    /// Unit image up, `right x forward`.
    pub image_up: [f32; 3],
    pub fov_y_deg: f32,
    pub width: u32,
    pub height: u32,
    pub near: f32,
    pub far: f32,
    pub note: &'static str,
}

#[derive(Debug, Serialize)]
pub struct LightJson {
    /// Unit direction the light travels in (from the light toward the scene).
    pub direction: [f32; 3],
    /// `-direction`: unit direction from a surface toward the light.
    pub to_light: [f32; 3],
    /// `I_0`.
    pub intensity: f32,
    /// `I_a`.
    pub ambient: f32,
    /// Whether flakes shadow one another (each flake always shadows itself).
    pub shadows: bool,
}

#[derive(Debug, Serialize)]
pub struct SkyJson {
    pub top: [f32; 3],
    pub bottom: [f32; 3],
    pub gradient: &'static str,
}

#[derive(Debug, Serialize)]
pub struct ShadingJson {
    pub c_iso: f32,
    pub c_diffuse: f32,
    pub c_specular: f32,
    pub phong_exponent: f32,
    pub albedo: [f32; 3],
    pub exposure: f32,
    pub gamma: f32,
    pub equation: &'static str,
}

#[derive(Debug, Serialize)]
pub struct MeshJson {
    pub file: String,
    pub format: &'static str,
    /// The MTL file (OBJ only).
    pub materials: Option<String>,
    pub flakes: usize,
    pub polygons: usize,
    pub triangles: usize,
    pub vertices: usize,
    pub size: &'static str,
    pub object_names: &'static str,
}

impl SceneJson {
    fn new(scene: &Scene, frame: u32, mesh: &str, format: Format, counts: Counts) -> SceneJson {
        let d = &scene.desc;
        let c = &scene.camera;
        let a = |v: Vec3| v.to_array();
        let direction = d.light.direction.normalize();
        SceneJson {
            format: "snowfall export 1",
            scene: d.name.clone(),
            frame,
            time_s: scene.time(frame),
            fps: d.output.fps,
            units: Units {
                length: "metre",
                angles: "degree",
                colours: "linear RGB radiance and reflectance",
                up: [0.0, 1.0, 0.0],
                handedness: "right-handed",
                note: "world axes: y up, right-handed (x cross y = z); the camera looks along -Z of its own right-handed frame (right, image_up, -forward), as OpenGL",
            },
            camera: CameraJson {
                position: a(d.camera.position),
                target: a(d.camera.target),
                up: a(d.camera.up),
                forward: a(c.forward),
                right: a(c.right),
                image_up: a(c.up),
                fov_y_deg: d.camera.fov_deg,
                width: d.output.width,
                height: d.output.height,
                near: d.camera.near,
                far: d.camera.far,
                note: "pinhole; pixel (x, y), (0, 0) the top-left corner, looks along forward + right (2 x / width - 1) tan(fov_y / 2) width / height + image_up (1 - 2 y / height) tan(fov_y / 2); pixel centres at half-integers; near and far bound the simulated flakes, not the view",
            },
            light: LightJson {
                direction: a(direction),
                to_light: a(-direction),
                intensity: d.light.intensity,
                ambient: d.light.ambient,
                shadows: d.light.shadows,
            },
            sky: SkyJson {
                top: a(d.sky.top),
                bottom: a(d.sky.bottom),
                gradient: "a ray of direction dir that hits nothing sees top + (bottom - top) v, v = clamp(0.5 - 0.5 (dir . image_up) / (max(dir . forward, 1e-6) tan(fov_y / 2)), 0, 1): linear in the image's vertical coordinate, 0 at the top edge, 1 at the bottom edge, (y + 0.5) / height at the centre of pixel row y",
            },
            shading: ShadingJson {
                c_iso: d.shading.c_iso,
                c_diffuse: d.shading.c_diffuse,
                c_specular: d.shading.c_specular,
                phong_exponent: d.shading.phong_exponent,
                albedo: a(d.shading.albedo),
                exposure: d.output.exposure,
                gamma: d.shading.gamma,
                equation: "the side facing the eye (normal N_s: the face normal and Kd for the front, its opposite and Kd_back for the back) sends albedo (I (Kd (c_iso + c_diffuse cos theta) + Ks cos^n alpha) + ambient c_diffuse Kd), cos theta = max(0, to_light . N_s), alpha the angle between the eye and to_light mirrored about N_s, Ks and n the material's Ks and Ns, I = intensity if the ray toward the light is free (else 0); pixels are exposure times radiance, sRGB-encoded; gamma is the volume renderer's attenuation and plays no part for surfaces",
            },
            mesh: MeshJson {
                file: mesh.to_string(),
                format: match format {
                    Format::Obj => "Wavefront OBJ with MTL (Kd_back: back colour)",
                    Format::Ply => "PLY binary little-endian",
                },
                materials: (format == Format::Obj).then(|| format!("{MESH_STEM}.mtl")),
                flakes: counts.flakes,
                polygons: counts.polygons,
                triangles: counts.triangles,
                vertices: counts.vertices,
                size: "true size (no widening of sub-pixel flakes)",
                object_names: "flake_<id>: id < the falling flakes' count is a falling flake, the rest are [[object]] entries in order",
            },
            faded: Vec::new(),
        }
    }
}

/// A material's numbers in the order the PLY faces store them (and the MTL table is
/// deduplicated by): front RGB, back RGB, specular, Phong exponent.
fn material_numbers(m: &Material) -> [f32; 8] {
    [
        m.front.x,
        m.front.y,
        m.front.z,
        m.back.x,
        m.back.y,
        m.back.z,
        m.specular,
        m.phong_exponent,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_frame_and_a_known_format_are_accepted() {
        assert_eq!(parse_frame("0", 0, 4).unwrap(), 0);
        assert_eq!(parse_frame(" 3 ", 0, 4).unwrap(), 3);
        assert_eq!(parse_frame("2..3", 0, 4).unwrap(), 2);
        for bad in ["4", "1..3", "..", "-1", "x", ""] {
            let e = parse_frame(bad, 0, 4).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            let m = e.to_string();
            assert!(m.starts_with("--frame: ") && m.contains("allowed"), "{m}");
        }
        assert_eq!(parse_format("obj").unwrap(), Format::Obj);
        assert_eq!(parse_format("ply").unwrap(), Format::Ply);
        let e = parse_format("OBJ").unwrap_err().to_string();
        assert!(
            e.starts_with("--format: \"OBJ\"") && e.contains("allowed"),
            "{e}"
        );
    }

    #[test]
    fn coordinates_round_to_the_nanometre() {
        assert_eq!(nanometre(1.234_567_890_4).to_string(), "1.23456789");
        assert_eq!(nanometre(-0.000_000_000_4).to_string(), "-0");
        assert_eq!(nanometre(1e9 + 0.25).to_string(), "1000000000.25");
    }
}
