//! `snowfall study STUDY [--out DIR]`: renders a scene at every point of a sweep and
//! against a supersampled geometry reference, and writes what each setting costs and
//! gains (see [`crate::config::study`] for the file, docs/studies.md for the
//! outputs).
//!
//! Per point: the scene is built, one warm-up run over the study's frames builds what
//! it needs (texture build time and bytes from the cache's records; the geometry
//! renderer's triangle BVHs), then `repeats` timed runs; the median run gives the
//! per-frame times of the phases (prepare: fall paths and BVH; render: the pixels).
//! The last run's films are compared with the reference ([`crate::metrics`]).
//! Results are written to `points.csv` after every point; a rerun with the same study
//! keeps every row whose key (a hash of the point's whole scene, the frames, repeats
//! and reference) is still planned and whose images are on disk, and renders the rest.
//! A point's images (`images/`, `heat/`) are named from its label ([`image_names`]).
//!
//! On a farm (`--shard I/N` or `--claim`, [`StudyFarm`]) a worker measures only its
//! share of the points still missing, each into `points/NAME.csv` (one row, written
//! atomically) beside its images, and writes the references (the same bytes from
//! every worker); it makes no LOD table, gamma fit, points.csv or report. A later
//! plain run reads those rows as it reads points.csv, measures what is missing,
//! merges everything into points.csv (removing `points/`) and writes the report.

mod chart;
mod place;
pub mod plot;
mod raster;
mod report;
pub mod select;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use glam::Vec3;

use crate::accel::FlakeBvh;
use crate::config::study::StudyDesc;
use crate::config::{Method, Renderer, SceneDesc};
use crate::error::{Error, Result};
use crate::film::Film;
use crate::integrator::Integrator;
use crate::metrics::{compare, flicker, BucketErrors, ImageMetrics, ReferenceError, Shot};
use crate::render::{render_frame, render_frame_stream};
use crate::scene::{Frame, PrepareTimes, Scene};

/// How a study runs.
pub struct StudyOptions {
    /// The output folder (default `out/<study name>`).
    pub out_dir: PathBuf,
    /// Show a progress bar.
    pub progress: bool,
    /// Measure everything again, keeping nothing from a previous run.
    pub fresh: bool,
    /// On a farm (`study --shard` or `--claim`): compute only this worker's share of
    /// the points into `points/`, and leave the merge and the report to a later plain
    /// run.
    pub farm: Option<StudyFarm>,
}

/// A study worker's share of the points on a farm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StudyFarm {
    /// `--shard I/N`: the points at positions I, I+N, ... of the study's list.
    Shard(crate::farm::Shard),
    /// `--claim`: whichever points no other worker has done or claimed
    /// (`DIR/.claims/NAME`, made with O_EXCL), with this lease.
    Claim(Duration),
}

/// The folder of a study's per-point results on a farm: `points/NAME.csv`, one row
/// of `points.csv` each, written atomically by the worker that measured the point.
pub const POINT_FILES: &str = "points";

/// Removes the stale temporary files ([`crate::output::temp_is_stale`]) that killed
/// writers left in the study's folder `out` and its `images/`, `heat/` and
/// `points/`: those whose name carries a host and process (this program's own
/// temporary names). Returns how many.
fn remove_stale_study_temps(out: &Path, lease: Duration) -> usize {
    let mut removed = 0;
    for sub in ["", "images", "heat", POINT_FILES] {
        let dir = out.join(sub);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some((_, Some(writer))) = crate::film::parse_temp_name(&name) else {
                continue;
            };
            let age = e
                .metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|m| std::time::SystemTime::now().duration_since(m).ok())
                .unwrap_or_default();
            if crate::output::temp_is_stale(Some(&writer), age, lease)
                && std::fs::remove_file(e.path()).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// What one point measured (one CSV row).
#[derive(Debug, Clone, PartialEq)]
pub struct PointResult {
    pub key: String,
    pub label: String,
    /// The file stem of its images in `images/` and `heat/` ([`image_names`]; not in
    /// the CSV: a kept row takes this run's).
    pub image: String,
    pub renderer: Renderer,
    pub method: Method,
    /// Every axis value of the point, as written in the CSV (in `AXES` order).
    pub axes: Vec<String>,
    pub spp: u32,
    /// Texture build time (voxelization included), or the triangle BVH builds, ms.
    pub build_ms: f64,
    /// Texture bytes built, or the polygon models' bytes for geometry points.
    pub bytes: f64,
    /// Median per-frame time of the fall paths and BVH, ms.
    pub prepare_ms: f64,
    /// Median per-frame time of the pixels, ms.
    pub render_ms: f64,
    pub metrics: ImageMetrics,
    /// `(flicker, flicker_ratio)` over the study's frames, when it has two or more.
    pub flicker: Option<(f64, f64)>,
}

/// `v` as the CSV prints it, read back: a result measured now and the same result
/// read from `points.csv` are equal, and so are the rows written from either.
fn canonical(v: f64) -> f64 {
    report::g(v).parse().unwrap_or(v)
}

impl PointResult {
    /// Every number rounded as the CSV writes it.
    fn canonical(mut self) -> PointResult {
        for v in [
            &mut self.build_ms,
            &mut self.bytes,
            &mut self.prepare_ms,
            &mut self.render_ms,
        ] {
            *v = canonical(*v);
        }
        let m = &mut self.metrics;
        for v in [
            &mut m.rmse,
            &mut m.psnr,
            &mut m.rmse_flake,
            &mut m.psnr_flake,
            &mut m.bias,
            &mut m.light_ratio,
        ] {
            *v = canonical(*v);
        }
        m.rmse_flake_box = m.rmse_flake_box.map(canonical);
        m.rmse_bucket = m.rmse_bucket.map(|b| b.map(canonical));
        m.light = 0.0;
        m.reference_light = 0.0;
        self.flicker = self.flicker.map(|(a, b)| (canonical(a), canonical(b)));
        self
    }

    /// Per-frame time: prepare plus render, ms.
    pub fn frame_ms(&self) -> f64 {
        self.prepare_ms + self.render_ms
    }
}

/// What a point shares with its reference besides the study's base scene: its values
/// of the scene axes (`shadows`, `shutter`, `aperture_f`), by which the references
/// are made and kept, one per key in use.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceKey {
    /// `light.shadows`.
    pub shadows: bool,
    /// `camera.shutter`.
    pub shutter: f32,
    /// `camera.aperture_f`.
    pub aperture_f: f32,
}

impl ReferenceKey {
    /// The key of the scene `desc`.
    pub fn of(desc: &SceneDesc) -> ReferenceKey {
        ReferenceKey {
            shadows: desc.light.shadows,
            shutter: desc.camera.shutter,
            aperture_f: desc.camera.aperture_f,
        }
    }

    /// The values as `points.csv` writes them in the axes' columns, in the order of
    /// `SCENE_AXES`.
    pub fn values(&self) -> [String; 3] {
        [
            self.shadows.to_string(),
            self.shutter.to_string(),
            self.aperture_f.to_string(),
        ]
    }

    /// `shadows true`, and with `blur` also `, shutter 0.5, aperture_f 0`.
    pub fn describe(&self, blur: bool) -> String {
        if blur {
            format!(
                "shadows {}, shutter {}, aperture_f {}",
                self.shadows, self.shutter, self.aperture_f
            )
        } else {
            format!("shadows {}", self.shadows)
        }
    }

    /// The order of keys: shadows, then shutter, then aperture.
    fn order(&self, other: &ReferenceKey) -> std::cmp::Ordering {
        self.shadows
            .cmp(&other.shadows)
            .then(self.shutter.total_cmp(&other.shutter))
            .then(self.aperture_f.total_cmp(&other.aperture_f))
    }
}

impl PartialEq for ReferenceKey {
    fn eq(&self, other: &ReferenceKey) -> bool {
        self.order(other).is_eq()
    }
}

impl Eq for ReferenceKey {}

impl PartialOrd for ReferenceKey {
    fn partial_cmp(&self, other: &ReferenceKey) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for ReferenceKey {
    fn cmp(&self, other: &ReferenceKey) -> std::cmp::Ordering {
        self.order(other)
    }
}

/// The reference of one [`ReferenceKey`]: films and backgrounds per frame.
struct Reference {
    films: Vec<Film>,
    backgrounds: Vec<Film>,
    /// Per frame, per pixel and channel: the variance of the pixel's sample mean
    /// (before the exposure).
    variance: Vec<Vec<Vec3>>,
    /// Per frame, per pixel: its level bucket ([`pixel_buckets`]).
    buckets: Vec<Vec<u8>>,
    /// Its own standard error over the study's frames.
    error: ReferenceError,
    frame_ms: f64,
    spp: u32,
}

/// The sample stream of the study's reference ([`render_frame_stream`]): the
/// geometry points draw stream 0, so the reference's samples are independent of
/// every point it judges.
pub const REFERENCE_STREAM: u64 = 1;

/// What a study records of a reference (`references.csv`, the report, the summary).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceRecord {
    /// The scene-axis values its points share with it.
    pub scene: ReferenceKey,
    /// Prepare plus render, ms per frame.
    pub frame_ms: f64,
    pub spp: u32,
    /// Its RMS standard error per flake pixel ([`ReferenceError::rms`]), the mean
    /// and the largest per-pixel standard error over the flake pixels, and the RMS
    /// per level bucket.
    pub rms_se: f64,
    pub mean_se: f64,
    pub max_se: f64,
    pub bucket_se: [Option<f64>; 3],
}

impl Reference {
    fn record(&self, scene: ReferenceKey) -> ReferenceRecord {
        let c = canonical;
        ReferenceRecord {
            scene,
            frame_ms: self.frame_ms,
            spp: self.spp,
            rms_se: c(self.error.rms()),
            mean_se: c(self.error.mean()),
            max_se: c(self.error.se_max),
            bucket_se: [0, 1, 2].map(|b| self.error.bucket_rms(b).map(c)),
        }
    }
}

/// Each pixel's level bucket in one frame of the reference's scene, the same for
/// every point compared: the flake whose triangles the pixel's centre ray meets
/// first, else (an edge pixel the centre ray misses, or light a renderer spreads
/// beside a flake) the nearest flake whose projected bound, one pixel wider, covers
/// the pixel; else none ([`crate::metrics::NO_BUCKET`]). A flake's bucket is
/// [`crate::metrics::bucket_of_level`] of the level [`Scene::pick_level`] gives it at
/// its distance with the reference scene's settings (the study's scene with
/// `[base]`), widened flakes in the far bucket.
/// Each instance's level bucket: the level the footprint rule gives it at its
/// distance, or far when widened.
fn instance_buckets(scene: &Scene, frame: &Frame) -> Vec<u8> {
    frame
        .instances
        .iter()
        .map(|i| {
            let g = scene.cache.frame(i.prototype);
            let (level, k) = scene.pick_level(g.fine_voxel() * 1e-3, g.levels(), i.distance);
            crate::metrics::bucket_of_level(level, g.levels(), k > 1.0)
        })
        .collect()
}

fn pixel_buckets(scene: &Scene, frame: &Frame) -> Vec<u8> {
    use crate::metrics::NO_BUCKET;
    let cam = &scene.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let bucket = instance_buckets(scene, frame);
    // The bound rule: farthest first, so the nearest flake's bound wins.
    let mut owner = vec![u32::MAX; w * h];
    let mut order: Vec<usize> = (0..frame.instances.len()).collect();
    order.sort_by(|&a, &b| {
        frame.instances[b]
            .distance
            .total_cmp(&frame.instances[a].distance)
            .then(b.cmp(&a))
    });
    for i in order {
        if let Some((x0, y0, x1, y1)) = cam.window(&frame.instances[i].bounds, 1) {
            for y in y0 as usize..y1 as usize {
                owner[y * w + x0 as usize..y * w + x1 as usize].fill(i as u32);
            }
        }
    }
    let mut scratch = crate::integrator::Scratch::default();
    (0..w * h)
        .map(|p| {
            let ray = cam.ray((p % w) as f32 + 0.5, (p / w) as f32 + 0.5);
            let hit =
                crate::integrator::geometry::first_hit(scene, frame, &ray, &mut scratch.geometry);
            match hit.or((owner[p] != u32::MAX).then_some(owner[p])) {
                Some(i) => bucket[i as usize],
                None => NO_BUCKET,
            }
        })
        .collect()
}

/// Renders the reference `desc` (the geometry renderer) at `spp` over the study's
/// frames from [`REFERENCE_STREAM`], with its variance and its pixels' buckets.
fn render_reference(
    study: &StudyDesc,
    desc: &SceneDesc,
    spp: u32,
    exposure: f32,
) -> Result<Reference> {
    let mut desc = desc.clone();
    desc.render.spp = spp;
    let scene = Scene::new(&desc).map_err(|e| e.in_file(&study.scene_file))?;
    let integrator = Integrator::for_scene(&desc);
    let mut times = PrepareTimes::default();
    let mut render = Duration::ZERO;
    let mut bvh = FlakeBvh::new();
    let mut r = Reference {
        films: Vec::new(),
        backgrounds: Vec::new(),
        variance: Vec::new(),
        buckets: Vec::new(),
        error: ReferenceError::default(),
        frame_ms: 0.0,
        spp,
    };
    for k in study.frames.clone() {
        let frame = scene.prepare(k, bvh, &mut times);
        let mut protos: Vec<u32> = frame.instances.iter().map(|i| i.prototype).collect();
        protos.sort_unstable();
        protos.dedup();
        for p in protos {
            scene.geometry(p);
        }
        let t = Instant::now();
        let (film, variance) =
            render_frame_stream(&scene, &frame, integrator, REFERENCE_STREAM, true);
        render += t.elapsed();
        let variance = variance.unwrap_or_default();
        let nothing = Frame::empty(k);
        let bg = render_frame_stream(&scene, &nothing, integrator, REFERENCE_STREAM, false).0;
        let buckets = pixel_buckets(&scene, &frame);
        r.error.add(
            Shot {
                pixels: &film.pixels,
                background: &bg.pixels,
                width: film.width as usize,
            },
            &variance,
            &buckets,
            exposure,
        );
        r.films.push(film);
        r.backgrounds.push(bg);
        r.variance.push(variance);
        r.buckets.push(buckets);
        bvh = frame.bvh;
    }
    r.frame_ms = canonical(ms(render + times.fall + times.bvh) / study.frames.len().max(1) as f64);
    Ok(r)
}

/// `pixels` times `exposure`: what the PNG encodes, before sRGB.
fn scaled(pixels: &[Vec3], exposure: f32) -> Vec<Vec3> {
    pixels.iter().map(|p| *p * exposure).collect()
}

/// A stable key for a point's whole setup: [`crate::output::fnv1a`] in hex.
fn fnv(text: &str) -> String {
    format!("{:016x}", crate::output::fnv1a(text.as_bytes()))
}

/// The longest file stem [`image_names`] gives (before a collision suffix).
const NAME_MAX: usize = 120;

/// The file stems of the points' images, from their labels in plan order: every
/// character outside `[A-Za-z0-9._-]` replaced (a space by `_`, `=` and `/` by `-`,
/// others by `_`), cut to `NAME_MAX` characters, and made unique ignoring case
/// (`-2`, `-3`, ... on a collision; `reference`, the reference's image, is taken). A
/// pure function of the labels, so a rerun of the same study finds the same files.
pub fn image_names(labels: &[String]) -> Vec<String> {
    let mut taken: Vec<String> = vec!["reference".into()];
    labels
        .iter()
        .map(|label| {
            let mut stem: String = label
                .chars()
                .map(|c| match c {
                    'A'..='Z' | 'a'..='z' | '0'..='9' | '.' | '_' | '-' => c,
                    ' ' => '_',
                    '=' | '/' => '-',
                    _ => '_',
                })
                .take(NAME_MAX)
                .collect();
            if stem.is_empty() || stem.starts_with('.') {
                stem.insert_str(0, "point");
            }
            let mut name = stem.clone();
            let mut n = 1;
            while taken.iter().any(|t| t.eq_ignore_ascii_case(&name)) {
                n += 1;
                name = format!("{stem}-{n}");
            }
            taken.push(name.clone());
            name
        })
        .collect()
}

/// Bumped whenever what a study measures or how changes, so that a rerun after an
/// upgrade measures again instead of keeping results of the old definitions.
const MEASURE_VERSION: u32 = 4;

/// What a run's results depend on besides `desc`: the program, the thread count (the
/// times do) and the bytes of every mesh file the scene reads (`desc` holds only
/// their paths).
fn setting(desc: &SceneDesc) -> String {
    let mut meshes = String::new();
    for o in &desc.objects {
        if let crate::config::ObjectShape::Obj { path, .. } = &o.shape {
            let bytes = crate::files::read_capped(path, crate::flake::obj::MAX_FILE_BYTES)
                .unwrap_or_default();
            meshes += &fnv(&String::from_utf8_lossy(&bytes));
        }
    }
    format!(
        "{MEASURE_VERSION}|{}|{} threads|{meshes}",
        env!("CARGO_PKG_VERSION"),
        rayon::current_num_threads()
    )
}

/// The key of a run of `desc` over the study's frames and repeats.
fn run_key(study: &StudyDesc, desc: &SceneDesc) -> String {
    fnv(&format!(
        "{}|{desc:?}|{:?}|{}|{}",
        setting(desc),
        study.frames,
        study.repeats,
        reference_setting(study)
    ))
}

/// What the reference is, as the keys of the runs compared with it see it.
fn reference_setting(study: &StudyDesc) -> String {
    let spp = if study.reference_auto {
        format!(
            "auto from {} to {} spp",
            study.reference_spp, study.reference_max_spp
        )
    } else {
        format!("{} spp", study.reference_spp)
    };
    if study.reference_auto {
        format!(
            "{spp}, stream {REFERENCE_STREAM}, bound {}",
            study.standard_error_fraction
        )
    } else {
        format!("{spp}, stream {REFERENCE_STREAM}")
    }
}

/// The same frame with no flake: what each pixel shows behind the flakes, from the
/// same renderer (its samples included).
fn background(scene: &Scene, index: u32, integrator: Integrator) -> Film {
    render_frame(scene, &Frame::empty(index), integrator)
}

/// Per frame: (flake id, level, distance in metres) of every instance.
pub type FrameLevels = Vec<(u32, u32, f32)>;

/// Per frame: the metrics against the reference and the render time (ms); and the
/// instances' levels.
type PerFrame = (Vec<(ImageMetrics, f64)>, Vec<FrameLevels>);

/// What one run over the study's frames took, and its films.
struct Run {
    prepare: Duration,
    textures: Duration,
    render: Duration,
    films: Vec<Film>,
}

/// Prepares and renders every frame of `frames` once.
fn run_once(scene: &Scene, frames: std::ops::Range<u32>) -> Run {
    let integrator = Integrator::for_scene(&scene.desc);
    let mut times = PrepareTimes::default();
    let mut run = Run {
        prepare: Duration::ZERO,
        textures: Duration::ZERO,
        render: Duration::ZERO,
        films: Vec::new(),
    };
    let mut bvh = FlakeBvh::new();
    for k in frames {
        let frame = scene.prepare(k, bvh, &mut times);
        if let Integrator::Geometry { .. } = integrator {
            // The triangle BVHs are a build, not a render: made before the clock.
            let mut protos: Vec<u32> = frame.instances.iter().map(|i| i.prototype).collect();
            protos.sort_unstable();
            protos.dedup();
            let t = Instant::now();
            for p in protos {
                scene.geometry(p);
            }
            run.textures += t.elapsed();
        }
        let t = Instant::now();
        run.films.push(render_frame(scene, &frame, integrator));
        run.render += t.elapsed();
        bvh = frame.bvh;
    }
    run.prepare = times.fall + times.bvh;
    run.textures += times.textures;
    run
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Pooled metrics of a sequence of frames against the reference's.
fn sequence_metrics(
    films: &[Film],
    backgrounds: &[Film],
    reference: &Reference,
    exposure: f32,
) -> (ImageMetrics, Option<(f64, f64)>) {
    let per: Vec<ImageMetrics> = films
        .iter()
        .zip(backgrounds)
        .zip(reference.films.iter().zip(&reference.backgrounds))
        .map(|((f, b), (r, rb))| {
            compare(
                Shot {
                    pixels: &f.pixels,
                    background: &b.pixels,
                    width: f.width as usize,
                },
                Shot {
                    pixels: &r.pixels,
                    background: &rb.pixels,
                    width: r.width as usize,
                },
                exposure,
            )
        })
        .collect();
    let pixels = films.first().map_or(1, |f| f.pixels.len()) as f64;
    let n = per.len().max(1) as f64;
    let mse = per.iter().map(|m| m.rmse * m.rmse).sum::<f64>() / n;
    // Every frame's squared error over every frame's reference flake pixels (the
    // per-frame definition, pooled).
    let flake_px: usize = per.iter().map(|m| m.flake_pixels).sum();
    // No reference flake pixel in any frame: no flake-pixel error (NaN, an empty field).
    let mse_flake = if flake_px > 0 {
        mse * n * pixels / (flake_px as f64).min(n * pixels)
    } else {
        f64::NAN
    };
    // The block-averaged errors pooled the same way: each frame's squared error over
    // its own flake pixels, weighted back by them (frames without any count nothing).
    let weight = |m: &ImageMetrics| (m.flake_pixels as f64).min(pixels);
    let weights: f64 = per.iter().map(weight).sum::<f64>();
    let rmse_flake_box = [0, 1, 2].map(|b| {
        if weights <= 0.0 {
            return f64::NAN;
        }
        (per.iter()
            .filter(|m| m.flake_pixels > 0)
            .map(|m| m.rmse_flake_box[b] * m.rmse_flake_box[b] * weight(m))
            .sum::<f64>()
            / weights)
            .sqrt()
    });
    let light: f64 = per.iter().map(|m| m.light).sum();
    let reference_light: f64 = per.iter().map(|m| m.reference_light).sum();
    let light_ratio = if reference_light.abs() > 1e-12 {
        light / reference_light
    } else {
        1.0
    };
    let pooled = ImageMetrics {
        rmse: mse.sqrt(),
        psnr: crate::metrics::psnr(mse),
        rmse_flake: mse_flake.sqrt(),
        psnr_flake: crate::metrics::psnr(mse_flake),
        rmse_flake_box,
        flake_pixels: (flake_px as f64 / n).round() as usize,
        bias: per.iter().map(|m| m.bias).sum::<f64>() / n,
        light_ratio,
        light,
        reference_light,
        rmse_bucket: [None; 3],
    };
    let mut buckets = BucketErrors::default();
    for (j, f) in films.iter().enumerate() {
        let (Some(r), Some(rb), Some(b)) = (
            reference.films.get(j),
            reference.backgrounds.get(j),
            reference.buckets.get(j),
        ) else {
            continue;
        };
        let shot = Shot {
            pixels: &r.pixels,
            background: &rb.pixels,
            width: r.width as usize,
        };
        buckets.add(&f.pixels, shot, b, exposure);
    }
    let pooled = ImageMetrics {
        rmse_bucket: [0, 1, 2].map(|b| buckets.rmse(b)),
        ..pooled
    };
    let images: Vec<&[Vec3]> = films.iter().map(|f| f.pixels.as_slice()).collect();
    let refs: Vec<&[Vec3]> = reference
        .films
        .iter()
        .map(|f| f.pixels.as_slice())
        .collect();
    let fl = flicker(&images, &refs, exposure).map(|f| (f.flicker, f.flicker_ratio));
    (pooled, fl)
}

/// Bytes of what a point built: its textures, or (geometry) its polygon models.
fn built_bytes(scene: &Scene) -> usize {
    match scene.desc.render.renderer {
        Renderer::Volume => scene.cache.records().iter().map(|r| r.bytes).sum(),
        Renderer::Geometry => scene
            .prototypes
            .iter()
            .map(crate::inspect::mesh_bytes)
            .sum(),
    }
}

/// Everything a study produced, for the report and the summary.
pub struct StudyOutcome {
    pub results: Vec<PointResult>,
    /// Points measured now (the others came from a previous run).
    pub measured: usize,
    /// On a farm: how many of the study's points no worker had put in place when
    /// this one ended (`None` for a plain run, which leaves none).
    pub farm_missing: Option<usize>,
    pub references: Vec<ReferenceRecord>,
    /// One line per reference: spp, time, its standard error and its bound.
    pub reference_summary: Vec<String>,
    pub lod: Option<report::LodTables>,
    pub gamma: Option<Vec<report::GammaRow>>,
    /// Keys of the LOD tables and the gamma fit (their CSVs' first column).
    pub lod_key: String,
    pub gamma_key: String,
    pub out_dir: PathBuf,
    pub phases: Vec<(&'static str, Duration)>,
}

/// Prints `text` as one line when progress is shown and stderr is not a terminal
/// (a farm log; in a terminal the bar shows it), as `render` does per frame.
fn log_line(show: bool, text: &str) {
    if show && crate::progress::Mode::detect(false) == crate::progress::Mode::Lines {
        eprintln!("{text}");
    }
}

/// A progress bar, or a hidden one.
fn bar(total: u64, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>10} [{bar:30}] {pos}/{len} {msg}  {elapsed} elapsed, {eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar
}

/// Runs `study` into `opts.out_dir`.
pub fn run(study: &StudyDesc, opts: &StudyOptions) -> Result<StudyOutcome> {
    let mut phases = Vec::new();
    // Step 1: the plan (every point validated when the study was loaded).
    let points = study.points();
    let descs: Vec<SceneDesc> = points
        .iter()
        .map(|p| study.point_desc(p))
        .collect::<Result<_>>()?;
    let keys: Vec<String> = descs.iter().map(|d| run_key(study, d)).collect();
    let labels: Vec<String> = points.iter().map(|p| study.label(p)).collect();
    let names = image_names(&labels);
    let out = &opts.out_dir;
    let csv_path = out.join("points.csv");
    // A farm worker's point, as `points/NAME.csv`.
    let point_file = |i: usize| out.join(POINT_FILES).join(format!("{}.csv", names[i]));
    let previous = if opts.fresh {
        Vec::new()
    } else {
        // points.csv first: a row measured again by a plain run wins over a farm
        // worker's older one of the same key.
        let mut rows = report::read_csv(&csv_path);
        for (i, key) in keys.iter().enumerate() {
            rows.extend(
                report::read_csv(&point_file(i))
                    .into_iter()
                    .filter(|r| r.key == *key),
            );
        }
        rows
    };
    let lease = match opts.farm {
        Some(StudyFarm::Claim(lease)) => lease,
        _ => crate::farm::DEFAULT_LEASE,
    };
    remove_stale_study_temps(out, lease);
    let exposure = descs.first().map_or(1.0, |d| d.output.exposure);

    let nframes = study.frames.len() as u64;
    let methods = study_methods(&descs);
    // The LOD tables and the gamma fit start from the study's own scene (the scene
    // file with [base] and the single-valued axes), drawn with each method in turn.
    let base = if methods.is_empty() {
        None
    } else {
        Some(study.point_desc(&study.base_point())?)
    };
    // One reference per scene (shadows, shutter, aperture) in use.
    let mut scene_modes: Vec<ReferenceKey> = descs.iter().map(ReferenceKey::of).collect();
    if let (Some(b), true) = (
        &base,
        study.lod_blend.is_some() || study.gamma_range.is_some(),
    ) {
        scene_modes.push(ReferenceKey::of(b));
    }
    scene_modes.sort_unstable();
    scene_modes.dedup();
    let reference_of = |scene: ReferenceKey| -> Result<SceneDesc> {
        let p = points
            .iter()
            .zip(&descs)
            .find(|(_, d)| ReferenceKey::of(d) == scene)
            .map(|(p, _)| p.clone())
            .unwrap_or_else(|| study.base_point());
        study.reference_desc(&p)
    };
    let blur = study.sweeps_blur();
    let reference_keys: Vec<(ReferenceKey, String)> = scene_modes
        .iter()
        .map(|&s| Ok((s, run_key(study, &reference_of(s)?))))
        .collect::<Result<_>>()?;
    // The references a previous run recorded. With "auto" a kept result is valid
    // only against the reference it was compared with: the one recorded, which this
    // run starts from.
    let recorded = if opts.fresh {
        Vec::new()
    } else {
        report::read_references(&out.join("references.csv"), &reference_keys, blur)
    };
    let recorded_spp =
        |s: ReferenceKey| -> Option<u32> { recorded.iter().find(|r| r.scene == s).map(|r| r.spp) };
    let done_before = |i: usize| {
        previous.iter().any(|r| r.key == keys[i])
            && ["images", "heat"]
                .iter()
                .all(|d| out.join(d).join(format!("{}.png", names[i])).is_file())
            && (!study.reference_auto || recorded_spp(ReferenceKey::of(&descs[i])).is_some())
    };
    let todo: Vec<usize> = (0..points.len()).filter(|&i| !done_before(i)).collect();
    // On a farm, this worker's share of what is left: by position in the study's
    // list of points (the same for every worker, whatever is done), or all of it to
    // claim point by point.
    let todo: Vec<usize> = match opts.farm {
        Some(StudyFarm::Shard(shard)) => todo
            .into_iter()
            .filter(|&i| i as u64 % shard.count as u64 == shard.index as u64)
            .collect(),
        _ => todo,
    };
    // Whether another worker put point `i` in place (its row and its images).
    let done_elsewhere = |i: usize| {
        report::read_csv(&point_file(i))
            .iter()
            .any(|r| r.key == keys[i])
            && ["images", "heat"]
                .iter()
                .all(|d| out.join(d).join(format!("{}.png", names[i])).is_file())
    };
    let levels = base
        .as_ref()
        .map_or(0, |b| b.texture.resolution.trailing_zeros() as u64 + 1);
    let nm = methods.len() as u64;
    let lod_blends = study.lod_blend.as_ref().map(|b| {
        // The unblended run is always made: the switches are found on it.
        let mut all = vec![0.0f32];
        all.extend(b.iter().copied().filter(|&v| v != 0.0));
        all
    });
    let lod_units = lod_blends
        .as_ref()
        .map_or(0, |b| nm * (b.len() as u64 + levels) * nframes);
    let gamma_units = study
        .gamma_range
        .map_or(0, |_| nm * levels * (17 + levels) * nframes);
    let base_key = |what: &str, setting_of: String| {
        base.as_ref().map_or(String::new(), |b| {
            fnv(&format!(
                "{}|{what}|{b:?}|{methods:?}|{setting_of}|{:?}|{}",
                setting(b),
                study.frames,
                reference_setting(study)
            ))
        })
    };
    let lod_key = base_key("lod", format!("{lod_blends:?}"));
    let gamma_key = base_key("gamma", format!("{:?}", study.gamma_range));
    let (lod_cached, gamma_cached) = if opts.fresh || (study.reference_auto && recorded.is_empty())
    {
        (None, None)
    } else {
        (
            report::read_lod(&out.join("lod.csv"), &lod_key),
            report::read_gamma(&out.join("gamma.csv"), &gamma_key),
        )
    };
    // A farm worker measures points only; the plain run that merges them makes the
    // tables, the fit and the report.
    let farm = opts.farm.is_some();
    let lod_todo = !farm && study.lod_blend.is_some() && base.is_some() && lod_cached.is_none();
    let gamma_todo =
        !farm && study.gamma_range.is_some() && base.is_some() && gamma_cached.is_none();
    let need_references = !todo.is_empty() || lod_todo || gamma_todo;
    let total = if need_references {
        scene_modes.len() as u64 * nframes
    } else {
        0
    } + todo
        .iter()
        .map(|_| (1 + study.repeats as u64) * nframes)
        .sum::<u64>()
        + if lod_todo { lod_units } else { 0 }
        + if gamma_todo { gamma_units } else { 0 };

    // Every scene the run will build is built once now, before anything is written:
    // the checks of Scene::new (memory, flake count, meshes) fail here, not after
    // half the study has been saved.
    let check = |d: &SceneDesc| {
        Scene::new(d)
            .map(|_| ())
            .map_err(|e| e.in_file(&study.scene_file))
    };
    for &i in &todo {
        check(&descs[i])?;
    }
    if need_references {
        for &scene in &scene_modes {
            check(&reference_of(scene)?)?;
        }
    }
    if let (Some(b), true) = (&base, lod_todo || gamma_todo) {
        for &m in &methods {
            let mut d = b.clone();
            d.texture.method = m;
            d.texture.methods = vec![m];
            check(&d)?;
        }
    }
    for sub in ["", "images", "heat"]
        .into_iter()
        .chain(farm.then_some(POINT_FILES))
    {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, &e))?;
    }
    let bar = bar(total, opts.progress);
    bar.set_prefix(study.name.clone());
    let start = Instant::now();
    let mut references: BTreeMap<ReferenceKey, Reference> = BTreeMap::new();
    for &scene in scene_modes.iter().filter(|_| need_references) {
        let spp = match recorded_spp(scene) {
            Some(n) if study.reference_auto => n,
            _ => study.reference_spp,
        };
        bar.set_message(format!("reference ({spp} spp)"));
        let t = Instant::now();
        let r = render_reference(study, &reference_of(scene)?, spp, exposure)?;
        bar.inc(nframes);
        log_line(
            opts.progress,
            &format!("reference ({spp} spp) {:.2} s", t.elapsed().as_secs_f64()),
        );
        references.insert(scene, r);
    }
    phases.push(("references", start.elapsed()));
    let write_references = |references: &BTreeMap<ReferenceKey, Reference>| -> Result<()> {
        let records: Vec<ReferenceRecord> = references.iter().map(|(&s, r)| r.record(s)).collect();
        report::write_references(&out.join("references.csv"), &reference_keys, &records, blur)?;
        report::write_reference_error(
            &out.join("reference_error.csv"),
            references.iter().map(|(&s, r)| {
                (
                    s,
                    r.films.as_slice(),
                    r.backgrounds.as_slice(),
                    r.variance.as_slice(),
                    r.buckets.as_slice(),
                )
            }),
            study.frames.start,
            exposure,
            blur,
        )?;
        if let Some(r) = references.values().next() {
            let first = &r.films[0];
            plot::write_png(
                &plot::film_image(&first.pixels, first.width, first.height, exposure),
                &out.join("images").join("reference.png"),
            )?;
        }
        Ok(())
    };
    if need_references {
        write_references(&references)?;
    }
    // The heat maps share one scale: a quarter of the brightest flake pixel of the
    // first reference frame above its background.
    let heat_scale = |references: &BTreeMap<ReferenceKey, Reference>| {
        references
            .values()
            .next()
            .map(|r| {
                r.films[0]
                    .pixels
                    .iter()
                    .zip(&r.backgrounds[0].pixels)
                    .map(|(p, b)| crate::metrics::luminance((*p - *b).abs() * exposure))
                    .fold(0.0f64, f64::max)
                    * 0.25
            })
            .unwrap_or(0.1)
            .max(1e-6) as f32
    };
    let mut heat_max = heat_scale(&references);
    // A point's first frame and its heat map against the reference.
    let write_images = |i: usize, first: &Film, reference: &Reference, heat_max: f32| {
        plot::write_png(
            &plot::film_image(&first.pixels, first.width, first.height, exposure),
            &out.join("images").join(format!("{}.png", names[i])),
        )?;
        plot::write_png(
            &plot::heat_map(
                &scaled(&reference.films[0].pixels, exposure),
                &scaled(&first.pixels, exposure),
                first.width,
                first.height,
                heat_max,
            ),
            &out.join("heat").join(format!("{}.png", names[i])),
        )
    };

    // Step 3: every point not measured before.
    let start = Instant::now();
    // Kept rows take the labels of this run (an axis may have gained values).
    let mut results: Vec<Option<PointResult>> = (0..points.len())
        .map(|i| {
            let kept = previous.iter().find(|r| r.key == keys[i]).cloned();
            kept.filter(|_| done_before(i)).map(|mut r| {
                r.label = labels[i].clone();
                r.image = names[i].clone();
                r
            })
        })
        .collect();
    let mut measured = 0;
    let claims = match opts.farm {
        Some(StudyFarm::Claim(lease)) => Some(crate::farm::Claims::new(out, lease)?),
        _ => None,
    };
    // With claims, a point another worker holds is looked at again after the others
    // (and taken over if its holder's lease runs out), until it is in place.
    let mut pending: std::collections::VecDeque<usize> = todo.iter().copied().collect();
    let mut held_elsewhere: Vec<usize> = Vec::new();
    while let Some(i) = pending.pop_front() {
        let mut claim = None;
        if let Some(claims) = &claims {
            if done_elsewhere(i) {
                continue;
            }
            match claims.try_claim(&names[i])? {
                Some(c) => claim = Some(c),
                None => {
                    if !held_elsewhere.contains(&i) {
                        held_elsewhere.push(i);
                    }
                    if pending.iter().all(|j| held_elsewhere.contains(j)) {
                        std::thread::sleep(claims.poll());
                    }
                    pending.push_back(i);
                    continue;
                }
            }
            if done_elsewhere(i) {
                continue;
            }
        }
        let desc = &descs[i];
        let label = labels[i].clone();
        bar.set_message(label.clone());
        let point_start = Instant::now();
        let scene = Scene::new(desc).map_err(|e| e.in_file(&study.scene_file))?;
        let warm = run_once(&scene, study.frames.clone());
        bar.inc(nframes);
        let voxelization: Duration = scene.cache.voxelization_records().iter().map(|v| v.3).sum();
        let build_ms = match desc.render.renderer {
            Renderer::Volume => ms(scene
                .cache
                .records()
                .iter()
                .map(|r| r.time)
                .sum::<Duration>()
                + voxelization
                + scene.cache.calibration_time()
                + scene
                    .cache
                    .direction_records()
                    .iter()
                    .map(|d| d.2)
                    .sum::<Duration>()),
            Renderer::Geometry => ms(warm.textures),
        };
        let mut prepare = Vec::new();
        let mut render = Vec::new();
        let mut last = warm;
        for _ in 0..study.repeats {
            let run = run_once(&scene, study.frames.clone());
            prepare.push(ms(run.prepare) / nframes as f64);
            render.push(ms(run.render) / nframes as f64);
            last = run;
            bar.inc(nframes);
        }
        let integrator = Integrator::for_scene(desc);
        let backgrounds: Vec<Film> = study
            .frames
            .clone()
            .map(|k| background(&scene, k, integrator))
            .collect();
        let reference = &references[&ReferenceKey::of(desc)];
        let (metrics, fl) = sequence_metrics(&last.films, &backgrounds, reference, exposure);
        write_images(i, &last.films[0], reference, heat_max)?;
        results[i] = Some(
            PointResult {
                key: keys[i].clone(),
                label,
                image: names[i].clone(),
                renderer: desc.render.renderer,
                method: desc.texture.method,
                axes: report::axis_values(study, &points[i], desc),
                spp: if desc.render.renderer == Renderer::Geometry {
                    desc.render.spp
                } else {
                    1
                },
                build_ms,
                bytes: built_bytes(&scene) as f64,
                prepare_ms: median(prepare),
                render_ms: median(render),
                metrics,
                flicker: fl,
            }
            .canonical(),
        );
        measured += 1;
        log_line(
            opts.progress,
            &format!(
                "point {} ({measured}/{}) {:.2} s",
                labels[i],
                todo.len(),
                point_start.elapsed().as_secs_f64()
            ),
        );
        if farm {
            // A worker's points go to files of their own; points.csv is the merge's.
            if let Some(r) = &results[i] {
                report::write_csv(&point_file(i), std::slice::from_ref(r), nframes >= 2)?;
            }
            drop(claim);
        } else {
            let done: Vec<PointResult> = results.iter().flatten().cloned().collect();
            report::write_csv(&csv_path, &done, nframes >= 2)?;
        }
    }
    phases.push(("points", start.elapsed()));
    if farm {
        if let Some(c) = &claims {
            c.tidy();
        }
        bar.finish_and_clear();
        let missing = (0..points.len())
            .filter(|&i| results[i].is_none() && !done_elsewhere(i))
            .count();
        return Ok(StudyOutcome {
            results: results.into_iter().flatten().collect(),
            measured,
            farm_missing: Some(missing),
            reference_summary: Vec::new(),
            references: Vec::new(),
            lod: None,
            gamma: None,
            lod_key,
            gamma_key,
            out_dir: out.clone(),
            phases,
        });
    }

    // Step 3b, `reference.spp = "auto"`: while a reference's RMS standard error is
    // above its bound (a share of the smallest rmse_flake compared with it), its spp
    // grows by the power of two the spp^-1/2 law asks for (at least doubled, at most
    // reference.max_spp); it is rendered again and every point compared with it is
    // rendered once more (untimed: the images are the same bits) and compared anew.
    let start = Instant::now();
    let mut reference_changed = false;
    // Each pass at least doubles a reference's spp up to its cap, so a few passes end
    // it; the count only bounds the loop.
    let auto = study.reference_auto && need_references;
    for _ in 0..if auto { 64 } else { 0 } {
        let mut grow = Vec::new();
        for (&s, r) in &references {
            let smallest = results
                .iter()
                .zip(&descs)
                .filter(|(p, d)| p.is_some() && ReferenceKey::of(d) == s)
                .filter_map(|(p, _)| p.as_ref().map(|p| p.metrics.rmse_flake))
                .fold(f64::INFINITY, f64::min);
            if !smallest.is_finite() || r.spp >= study.reference_max_spp {
                continue;
            }
            let bound = study.standard_error_fraction * smallest;
            let rms = r.error.rms();
            // Within its bound, or no error measured (no flake pixel).
            if rms.is_nan() || rms <= bound {
                continue;
            }
            let factor = (rms / bound.max(1e-12)).powi(2);
            let mut spp = r.spp * 2;
            while (spp as f64) < r.spp as f64 * factor && spp < study.reference_max_spp {
                spp *= 2;
            }
            grow.push((s, spp.min(study.reference_max_spp)));
        }
        if grow.is_empty() {
            break;
        }
        reference_changed = true;
        for &(s, spp) in &grow {
            bar.set_message(format!("reference ({spp} spp)"));
            bar.inc_length(nframes);
            let r = render_reference(study, &reference_of(s)?, spp, exposure)?;
            bar.inc(nframes);
            references.insert(s, r);
        }
        write_references(&references)?;
        heat_max = heat_scale(&references);
        for i in 0..points.len() {
            let desc = &descs[i];
            if results[i].is_none() || !grow.iter().any(|&(s, _)| s == ReferenceKey::of(desc)) {
                continue;
            }
            bar.set_message(format!("again: {}", labels[i]));
            bar.inc_length(nframes);
            let scene = Scene::new(desc).map_err(|e| e.in_file(&study.scene_file))?;
            let run = run_once(&scene, study.frames.clone());
            let integrator = Integrator::for_scene(desc);
            let backgrounds: Vec<Film> = study
                .frames
                .clone()
                .map(|k| background(&scene, k, integrator))
                .collect();
            let reference = &references[&ReferenceKey::of(desc)];
            let (metrics, fl) = sequence_metrics(&run.films, &backgrounds, reference, exposure);
            write_images(i, &run.films[0], reference, heat_max)?;
            if let Some(r) = results[i].take() {
                results[i] = Some(
                    PointResult {
                        metrics,
                        flicker: fl,
                        ..r
                    }
                    .canonical(),
                );
            }
            bar.inc(nframes);
        }
    }
    if reference_changed {
        phases.push(("reference doubling", start.elapsed()));
    }
    let results: Vec<PointResult> = results.into_iter().flatten().collect();
    report::write_csv(&csv_path, &results, nframes >= 2)?;
    // The farm workers' rows are in points.csv now.
    for i in 0..points.len() {
        let _ = std::fs::remove_file(point_file(i));
    }
    let _ = std::fs::remove_dir(out.join(POINT_FILES));
    let reference_records: Vec<ReferenceRecord> = if need_references {
        references.iter().map(|(&s, r)| r.record(s)).collect()
    } else {
        recorded
    };
    let (lod_cached, gamma_cached) = if reference_changed {
        (None, None)
    } else {
        (lod_cached, gamma_cached)
    };

    // Step 4: the level-of-detail tables and the gamma fit.
    let start = Instant::now();
    let lod = match (&lod_blends, &base) {
        _ if lod_cached.is_some() => lod_cached,
        (Some(blends), Some(base)) => Some(lod_tables(
            study,
            base,
            &methods,
            blends,
            &references,
            exposure,
            &bar,
        )?),
        _ => None,
    };
    if lod.is_some() {
        phases.push(("level of detail", start.elapsed()));
    }
    let start = Instant::now();
    let gamma = match (study.gamma_range, &base) {
        _ if gamma_cached.is_some() => gamma_cached,
        (Some(range), Some(base)) => Some(gamma_fit(
            study,
            base,
            &methods,
            range,
            &references,
            exposure,
            &bar,
        )?),
        _ => None,
    };
    if gamma.is_some() {
        phases.push(("gamma fit", start.elapsed()));
    }
    bar.finish_and_clear();

    // Step 5: plots, images and the report.
    let start = Instant::now();
    let reference_summary = report::reference_lines(study, &results, &reference_records);
    let outcome = StudyOutcome {
        results,
        measured,
        farm_missing: None,
        reference_summary,
        references: reference_records,
        lod,
        gamma,
        lod_key,
        gamma_key,
        out_dir: out.clone(),
        phases: phases.clone(),
    };
    report::write_all(study, &outcome)?;
    phases.push(("report", start.elapsed()));
    Ok(StudyOutcome { phases, ..outcome })
}

/// The texture methods the study's points use, in first-seen order.
fn study_methods(descs: &[SceneDesc]) -> Vec<Method> {
    let mut methods = Vec::new();
    for d in descs {
        if d.render.renderer == Renderer::Volume && !methods.contains(&d.texture.method) {
            methods.push(d.texture.method);
        }
    }
    methods
}

/// Renders `desc` over the study's frames once and compares each frame with the
/// reference: per frame (metrics, render ms), and the instances' levels.
fn per_frame(
    study: &StudyDesc,
    desc: &SceneDesc,
    references: &BTreeMap<ReferenceKey, Reference>,
    exposure: f32,
    tracked: Option<u32>,
) -> Result<PerFrame> {
    let scene = Scene::new(desc).map_err(|e| e.in_file(&study.scene_file))?;
    // Warm: textures built outside the timed run.
    let _ = run_once(&scene, study.frames.clone());
    let integrator = Integrator::for_scene(desc);
    let reference = &references[&ReferenceKey::of(desc)];
    let mut rows = Vec::new();
    let mut levels = Vec::new();
    let mut times = PrepareTimes::default();
    let mut bvh = FlakeBvh::new();
    for (j, k) in study.frames.clone().enumerate() {
        let frame = scene.prepare(k, bvh, &mut times);
        let t = Instant::now();
        let film = render_frame(&scene, &frame, integrator);
        let render_ms = ms(t.elapsed());
        let bg = background(&scene, k, integrator);
        let mut m = compare(
            Shot {
                pixels: &film.pixels,
                background: &bg.pixels,
                width: film.width as usize,
            },
            Shot {
                pixels: &reference.films[j].pixels,
                background: &reference.backgrounds[j].pixels,
                width: reference.films[j].width as usize,
            },
            exposure,
        );
        // The tracked flake's own light: in the pixels its bound covers (with a
        // pixel's margin), so the other flakes' switches do not swamp its own.
        if let Some(id) = tracked {
            let window = frame
                .instances
                .iter()
                .filter(|i| i.flake == id)
                .filter_map(|i| scene.camera.window(&i.bounds, 1))
                .reduce(|a, b| (a.0.min(b.0), a.1.min(b.1), a.2.max(b.2), a.3.max(b.3)));
            let light_in = |p: &[Vec3], b: &[Vec3]| -> f64 {
                let Some((x0, y0, x1, y1)) = window else {
                    return 0.0;
                };
                let w = film.width as usize;
                let mut sum = 0.0;
                for y in y0..y1 {
                    for x in x0..x1 {
                        let k = y as usize * w + x as usize;
                        sum += crate::metrics::luminance((p[k] - b[k]) * exposure);
                    }
                }
                sum
            };
            m.light = light_in(&film.pixels, &bg.pixels);
            m.reference_light =
                light_in(&reference.films[j].pixels, &reference.backgrounds[j].pixels);
            m.light_ratio = crate::metrics::ratio(m.light, m.reference_light);
        }
        rows.push((m, render_ms));
        levels.push(
            frame
                .instances
                .iter()
                .map(|i| (i.flake, i.level, i.distance))
                .collect(),
        );
        bvh = frame.bvh;
    }
    Ok((rows, levels))
}

/// Per method: the automatic pick at every blend value, and every level forced.
fn lod_tables(
    study: &StudyDesc,
    base: &SceneDesc,
    methods: &[Method],
    blends: &[f32],
    references: &BTreeMap<ReferenceKey, Reference>,
    exposure: f32,
    bar: &indicatif::ProgressBar,
) -> Result<report::LodTables> {
    let nframes = study.frames.len() as u64;
    let mut tables = report::LodTables::default();
    // The tracked flake: the first placed object, else none.
    let tracked = if base.objects.is_empty() {
        None
    } else {
        Some(Scene::new(base)?.flake_count() as u32)
    };
    tables.tracked = tracked.is_some();
    let levels = base.texture.resolution.trailing_zeros() + 1;
    for &method in methods {
        let mut desc = base.clone();
        desc.texture.method = method;
        desc.texture.methods = vec![method];
        desc.texture.level = None;
        for &b in blends {
            bar.set_message(format!(
                "lod: {} blend {b}",
                crate::config::method_name(method)
            ));
            desc.texture.lod_blend = b;
            let (rows, lv) = per_frame(study, &desc, references, exposure, tracked)?;
            bar.inc(nframes);
            tables.push(method, report::LodMode::Blend(b), study, rows, lv, tracked);
        }
        desc.texture.lod_blend = 0.0;
        for l in 0..levels {
            bar.set_message(format!(
                "lod: {} level {l}",
                crate::config::method_name(method)
            ));
            desc.texture.level = Some(l);
            let (rows, lv) = per_frame(study, &desc, references, exposure, tracked)?;
            tables.push(method, report::LodMode::Level(l), study, rows, lv, tracked);
            bar.inc(nframes);
        }
    }
    Ok(tables)
}

/// Per method and level (forced): the gamma in `range` minimising the pooled flake-pixel
/// RMSE against the reference (golden-section search on log gamma), and the error of
/// one gamma shared by every level.
fn gamma_fit(
    study: &StudyDesc,
    base: &SceneDesc,
    methods: &[Method],
    (lo, hi): (f32, f32),
    references: &BTreeMap<ReferenceKey, Reference>,
    exposure: f32,
    bar: &indicatif::ProgressBar,
) -> Result<Vec<report::GammaRow>> {
    let levels = base.texture.resolution.trailing_zeros() + 1;
    let reference = &references[&ReferenceKey::of(base)];
    let mut rows = Vec::new();
    for &method in methods {
        // One scene per level; its gamma changed between evaluations (the textures do
        // not depend on gamma).
        let mut scenes = Vec::new();
        for l in 0..levels {
            let mut desc = base.clone();
            desc.texture.method = method;
            desc.texture.methods = vec![method];
            desc.texture.level = Some(l);
            desc.texture.lod_blend = 0.0;
            // Every flake at the level, none replaced by the far medium (whose
            // extinction is gamma's, fixed when the scene is built).
            desc.render.far_medium = false;
            scenes.push(Scene::new(&desc).map_err(|e| e.in_file(&study.scene_file))?);
        }
        let backgrounds: Vec<Film> = {
            let integrator = Integrator::for_scene(&scenes[0].desc);
            study
                .frames
                .clone()
                .map(|k| background(&scenes[0], k, integrator))
                .collect()
        };
        let mut error = |l: usize, g: f32| -> f64 {
            scenes[l].desc.shading.gamma = g;
            let run = run_once(&scenes[l], study.frames.clone());
            bar.inc(study.frames.len() as u64);
            sequence_metrics(&run.films, &backgrounds, reference, exposure)
                .0
                .rmse_flake
        };
        let mut best = Vec::new();
        for l in 0..levels as usize {
            bar.set_message(format!(
                "gamma: {} level {l}",
                crate::config::method_name(method)
            ));
            let at_base = error(l, base.shading.gamma);
            let (g, e) = golden_log(|g| error(l, g), lo, hi, 14);
            best.push((g, e, at_base));
        }
        // One gamma for every level: the candidate (each level's best) with the least
        // summed error.
        // An error without a value (NaN: no flake pixel, or a pixel not finite) never
        // wins, and the first candidate stands when none has one.
        let mut shared = (base.shading.gamma, f64::NAN, Vec::new());
        for &(g, _, _) in &best {
            let errs: Vec<f64> = (0..levels as usize).map(|l| error(l, g)).collect();
            let sum: f64 = errs.iter().sum();
            if shared.2.is_empty() || sum < shared.1 || (shared.1.is_nan() && !sum.is_nan()) {
                shared = (g, sum, errs);
            }
        }
        for (l, &(g, e, at_base)) in best.iter().enumerate() {
            let c32 = |v: f32| canonical(v as f64) as f32;
            // A gamma chosen by no measured error has no value either.
            let (g, shared_g) = (
                if e.is_nan() { f32::NAN } else { g },
                if shared.1.is_nan() {
                    f32::NAN
                } else {
                    shared.0
                },
            );
            rows.push(report::GammaRow {
                method,
                level: l as u32,
                resolution: base.texture.resolution >> l,
                best_gamma: c32(g),
                best_rmse: canonical(e),
                base_gamma: base.shading.gamma,
                base_rmse: canonical(at_base),
                shared_gamma: c32(shared_g),
                shared_rmse: canonical(shared.2.get(l).copied().unwrap_or(f64::NAN)),
            });
        }
    }
    Ok(rows)
}

/// Golden-section search of `f` over `[lo, hi]` in log space (`iterations` narrowing
/// steps after the two probes); the best argument seen and its value.
fn golden_log(mut f: impl FnMut(f32) -> f64, lo: f32, hi: f32, iterations: u32) -> (f32, f64) {
    // A value that is NaN (no error measured) counts as the worst, and comes back NaN.
    let mut f = |g: f32| {
        let v = f(g);
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    };
    let (g, v) = golden_log_inner(&mut f, lo, hi, iterations);
    (g, if v == f64::INFINITY { f64::NAN } else { v })
}

fn golden_log_inner(
    f: &mut impl FnMut(f32) -> f64,
    lo: f32,
    hi: f32,
    iterations: u32,
) -> (f32, f64) {
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = ((lo as f64).ln(), (hi as f64).ln());
    let mut c = b - phi * (b - a);
    let mut d = a + phi * (b - a);
    let mut fc = f(c.exp() as f32);
    let mut fd = f(d.exp() as f32);
    let mut best = if fc <= fd { (c, fc) } else { (d, fd) };
    for _ in 0..iterations {
        if fc <= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = f(c.exp() as f32);
            if fc < best.1 {
                best = (c, fc);
            }
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = f(d.exp() as f32);
            if fd < best.1 {
                best = (d, fd);
            }
        }
    }
    (best.0.exp() as f32, best.1)
}

/// The folder a study writes to when `--out` is not given.
pub fn default_out(study: &StudyDesc) -> PathBuf {
    Path::new("out").join(&study.name)
}

impl StudyOutcome {
    /// The short summary printed at the end.
    pub fn summary(&self) -> String {
        if let Some(missing) = self.farm_missing {
            return format!(
                "study, a farm worker's share: {} point(s) measured now into {}; {missing} point(s) of the study not yet in place\n\
                 merge: `snowfall study STUDY` with the same --out (no --shard, no --claim) measures what is missing, and writes points.csv and the report",
                self.measured,
                self.out_dir.join(POINT_FILES).display()
            );
        }
        let mut s = format!(
            "study: {} point(s) ({} measured now, {} kept from a previous run) into {}\n",
            self.results.len(),
            self.measured,
            self.results.len() - self.measured,
            self.out_dir.display()
        );
        let phases: Vec<String> = self
            .phases
            .iter()
            .map(|(n, d)| format!("{n} {:.2} s", d.as_secs_f64()))
            .collect();
        s += &format!("phases: {}\n", phases.join(", "));
        for line in &self.reference_summary {
            s += line;
            s += "\n";
        }
        s += &format!("report: {}", self.out_dir.join("report.md").display());
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_search_finds_a_log_minimum() {
        let (g, e) = golden_log(|g| ((g as f64).ln() - 0.7f64.ln()).powi(2), 0.01, 100.0, 30);
        assert!((g - 0.7).abs() < 1e-3 && e < 1e-6, "{g} {e}");
    }

    #[test]
    fn image_names_are_sanitised_unique_labels() {
        let labels: Vec<String> = [
            "improved resolution=32 orientations=6/24",
            "geometry spp=4",
            "Geometry spp=4",
            "geometry spp=4",
            "reference",
            "",
            ".hidden",
            "a\u{e9}b:c*d",
        ]
        .map(String::from)
        .into();
        let names = image_names(&labels);
        assert_eq!(
            names,
            [
                "improved_resolution-32_orientations-6-24",
                "geometry_spp-4",
                "Geometry_spp-4-2",
                "geometry_spp-4-3",
                "reference-2",
                "point",
                "point.hidden",
                "a_b_c_d",
            ]
        );
        for n in &names {
            assert!(n
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)));
        }
        // A pure function of the labels.
        assert_eq!(image_names(&labels), names);
        let long = vec!["x".repeat(500)];
        assert_eq!(image_names(&long)[0].len(), NAME_MAX);
    }

    /// Two objects by hand: a near one (level 0 or 1 at 64^3) and a far one drawn
    /// at a coarse level or widened, side by side; every pixel their triangles
    /// cover is in their bucket, pixels beside them within their bound (one pixel
    /// wider) too, and the sky far from both in none.
    #[test]
    fn pixels_take_the_bucket_of_the_flake_they_show() {
        use crate::metrics::NO_BUCKET;
        let text = r#"
[output]
width = 64
height = 32
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 10
near = 0.01
far = 100.0
[render]
renderer = "geometry"
[snow]
count = 0
prototypes = 1
mix = { plate = 1.0 }
size_mm = [4.0, 4.0]
[texture]
resolution = 64
[[object]]
position = [-0.004, 0.0, 0.025]
[[object]]
position = [0.8, 0.0, 8.0]
"#;
        let desc = crate::config::parse(text, Path::new("t.toml")).unwrap();
        let scene = Scene::new(&desc).unwrap();
        let frame = scene.prepare_frame(0);
        assert_eq!(frame.instances.len(), 2);
        let buckets = pixel_buckets(&scene, &frame);
        let expect = instance_buckets(&scene, &frame);
        assert_eq!(expect, [0, 2], "near plate near, far plate far");
        let cam = &scene.camera;
        let w = cam.width as usize;
        let mut scratch = crate::integrator::Scratch::default();
        let mut shown = [0usize; 2];
        for (p, &b) in buckets.iter().enumerate() {
            let ray = cam.ray((p % w) as f32 + 0.5, (p / w) as f32 + 0.5);
            match crate::integrator::geometry::first_hit(
                &scene,
                &frame,
                &ray,
                &mut scratch.geometry,
            ) {
                Some(i) => {
                    assert_eq!(b, expect[i as usize], "pixel {p}");
                    shown[i as usize] += 1;
                }
                None => {
                    let inside = frame.instances.iter().enumerate().find(|(_, inst)| {
                        cam.window(&inst.bounds, 1).is_some_and(|(x0, y0, x1, y1)| {
                            let (x, y) = ((p % w) as u32, (p / w) as u32);
                            (x0..x1).contains(&x) && (y0..y1).contains(&y)
                        })
                    });
                    assert_eq!(b, inside.map_or(NO_BUCKET, |(i, _)| expect[i]), "pixel {p}");
                }
            }
        }
        assert!(shown[0] > 20, "{shown:?}");
        assert!(buckets.contains(&2), "the far plate's pixels");
        assert!(buckets.contains(&NO_BUCKET), "the sky");
    }

    #[test]
    fn medians() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
