//! The frame loop: prepare each frame (fall paths, textures, BVH), render its pixels in
//! parallel with rayon (one ray per pixel for the volume renderer; `[render] spp`
//! stratified samples averaged with a box filter for the geometry renderer, see
//! [`crate::integrator::geometry::sample_offsets`]; every pixel depends only on the
//! scene, the frame index and its own position, so the bytes do not depend on the
//! thread count or on which frames are rendered together), write the PNG, and keep
//! per-phase times.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::accel::FlakeBvh;
use crate::cache::BuildRecord;
use crate::config::{Background, Channel, OutputDesc};
use crate::error::{Error, Result};
use crate::film::{Extras, Film};
use crate::integrator::{Integrator, PixelSample, RaySample, Scratch};
use crate::scene::{Frame, PrepareTimes, Scene};

/// What a run did and how long each phase took.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// The frames rendered, by index (0 = the shot's first).
    pub frames: Vec<u32>,
    /// `output.first_frame`: frame index k is numbered `first_frame + k` in the report.
    pub first_frame: u32,
    pub flakes_total: usize,
    pub in_view: Vec<usize>,
    pub prepare: PrepareTimes,
    pub setup: Duration,
    pub rendering: Duration,
    pub writing: Duration,
    pub total: Duration,
    pub textures: Vec<BuildRecord>,
    pub voxelizations: Vec<(u32, usize, usize, Duration)>,
    /// Time spent calibrating coarse levels (`texture.calibration`), 0 when off.
    pub calibration: Duration,
    /// Sky visibility tables (`[light] ambient_occlusion`, volume renderer): count,
    /// bytes, build time; zeros when off.
    pub sky: (usize, usize, Duration),
    pub out_dir: PathBuf,
    /// Camera rays traced (pixels times samples per pixel, over all frames; shadow
    /// rays not counted).
    pub camera_rays: u64,
    /// Whether this run was a `--resume`.
    pub resumed: bool,
    /// `--resume`: frames found complete and skipped.
    pub skipped: Vec<u32>,
    /// `--resume`: frames on disk that failed the check (truncated, corrupt, or left
    /// by another scene) and were rendered again.
    pub rerendered: Vec<u32>,
    /// `--resume`: time spent verifying the frames on disk.
    pub verifying: Duration,
    /// Temporary files of a killed run removed before the first frame.
    pub stale_removed: usize,
    /// The file names this run wrote.
    pub written: Vec<String>,
    /// `--claim`: frames another worker held when this one came to them (and that
    /// this one did not render after all).
    pub others: Vec<u32>,
    /// Whether this run claimed its frames (`--claim`).
    pub claimed: bool,
    /// The far medium (`render.far_medium`): where it starts and where the flakes
    /// end (m), its extinction (1/m); `None` without one.
    pub medium: Option<(f32, f32, f32)>,
}

/// What the frames of `output` need beyond the colour.
pub fn extras_of(output: &OutputDesc) -> Extras {
    let transparent = output.background == Background::Transparent;
    Extras {
        transparent,
        coverage: transparent || output.channels.contains(&Channel::Coverage),
        depth: output.channels.contains(&Channel::Depth),
        level: output.channels.contains(&Channel::Level),
    }
}

/// Renders one prepared frame into a film, with the background and the extra
/// per-pixel values the scene's `[output]` asks for ([`extras_of`]).
pub fn render_frame(scene: &Scene, frame: &Frame, integrator: Integrator) -> Film {
    let extras = extras_of(&scene.desc.output);
    render_pixels(scene, frame, integrator, 0, false, extras, &|| {}).0
}

/// [`render_frame`] keeping `extras` whatever the scene's `[output]` says.
pub fn render_frame_with(
    scene: &Scene,
    frame: &Frame,
    integrator: Integrator,
    extras: Extras,
) -> Film {
    render_pixels(scene, frame, integrator, 0, false, extras, &|| {}).0
}

/// [`render_frame`] with the geometry renderer's sample positions drawn from another
/// stream, and each pixel's sampling variance.
///
/// `stream` 0 is [`render_frame`]'s (the same bytes); any other value draws every
/// pixel's jitter from the seed `mix_seed([seed, SAMPLE_STREAM_SALT, stream])` in
/// place of the scene's seed, so its samples are independent of stream 0's (the
/// study's reference against the geometry points it judges). The flakes, their
/// motion and everything else keep the scene's seed.
///
/// With `variance`, the second film holds per pixel and channel the variance of the
/// pixel's mean, `s^2 / n` with `s^2` the unbiased sample variance of its `n` samples
/// (Welford's update in f64; 0 where `n < 2`; before the exposure). The sampler
/// stratifies the pixel, whose estimator has at most the variance of `n` independent
/// samples, so `s^2 / n` is an upper estimate of the mean's true variance.
pub fn render_frame_stream(
    scene: &Scene,
    frame: &Frame,
    integrator: Integrator,
    stream: u64,
    variance: bool,
) -> (Film, Option<Vec<glam::Vec3>>) {
    render_pixels(
        scene,
        frame,
        integrator,
        stream,
        variance,
        Extras::default(),
        &|| {},
    )
}

/// Mixed into the seed of a sample stream other than 0 ([`render_frame_stream`]).
pub const SAMPLE_STREAM_SALT: u64 = 0x5EED_5A3F_11E5_0001;

/// One pixel's values beyond its colour (see [`Film`]).
#[derive(Debug, Clone, Copy, Default)]
struct PixelExtras {
    coverage: f32,
    depth: f32,
    level: i32,
}

fn render_pixels(
    scene: &Scene,
    frame: &Frame,
    integrator: Integrator,
    stream: u64,
    variance: bool,
    extras: Extras,
    row_done: &(dyn Fn() + Sync),
) -> (Film, Option<Vec<glam::Vec3>>) {
    let (w, h) = (scene.camera.width, scene.camera.height);
    let mut film = Film::new(w, h);
    film.transparent = extras.transparent;
    if let Integrator::Geometry { .. } = integrator {
        // The triangle BVHs of the prototypes in view, built (on first use) before
        // the pixels run: obvhs builds in parallel, and a pixel task stolen by a
        // building thread must not wait on the build it interrupted.
        let mut protos: Vec<u32> = frame.instances.iter().map(|i| i.prototype).collect();
        protos.sort_unstable();
        protos.dedup();
        for p in protos {
            scene.geometry(p);
        }
    }
    if matches!(integrator, Integrator::Volume | Integrator::Level) {
        // The splats are binned (in parallel) before the pixels run, for the same
        // reason.
        crate::integrator::volume::splats(scene, frame);
        // And the far medium's light table (in parallel too; the level view reads
        // none).
        if integrator == Integrator::Volume {
            crate::integrator::volume::medium_light(scene, frame);
        }
    }
    let spp = integrator.samples_per_pixel();
    let seed = if stream == 0 {
        scene.desc.seed
    } else {
        crate::math::mix_seed(&[scene.desc.seed, SAMPLE_STREAM_SALT, stream])
    };
    let n = film.pixels.len();
    let mut var = vec![glam::Vec3::ZERO; if variance { n } else { 0 }];
    let mut var_rows: Vec<&mut [glam::Vec3]> = if variance {
        var.chunks_mut(w as usize).collect()
    } else {
        (0..h).map(|_| &mut [][..]).collect()
    };
    let any_extra = extras.coverage || extras.depth || extras.level;
    let mut more = vec![PixelExtras::default(); if any_extra { n } else { 0 }];
    let mut more_rows: Vec<&mut [PixelExtras]> = if any_extra {
        more.chunks_mut(w as usize).collect()
    } else {
        (0..h).map(|_| &mut [][..]).collect()
    };
    // The colour a sample adds: over the sky, or the flakes' light alone.
    let colour = |s: &RaySample| {
        if extras.transparent {
            s.light
        } else {
            s.composite()
        }
    };
    // Motion blur and depth of field (crate::blur): the geometry renderer draws a
    // time and a lens point for each of its samples; the volume renderer takes
    // several samples only in the pixels whose ray meets a flake whose blur it
    // samples, one ray elsewhere.
    let (blur_time, blur_lens) = (
        scene.desc.camera.shutter > 0.0,
        scene.camera.lens_radius > 0.0,
    );
    let geometry = matches!(integrator, Integrator::Geometry { .. });
    let volume_blur = !geometry && frame.instances.iter().any(|i| i.blur > 0.0);
    let geometry_blur = geometry && (blur_time || blur_lens);
    let cap = scene.desc.render.max_blur_samples;
    film.pixels
        .par_chunks_mut(w as usize)
        .zip(var_rows.par_iter_mut().zip(more_rows.par_iter_mut()))
        .enumerate()
        .for_each_init(
            || (Scratch::default(), Vec::new(), Vec::new(), Vec::new()),
            |(scratch, offsets, samples, blurs), (y, (row, (var_row, more_row)))| {
                for (x, px) in row.iter_mut().enumerate() {
                    let pixel = (x as u32, y as u32);
                    let centre = scene.camera.ray(x as f32 + 0.5, y as f32 + 0.5);
                    let n = if spp > 1 {
                        spp
                    } else if volume_blur {
                        // One walk of the BVH for the pixel: its candidates, kept for
                        // its samples, and the largest blur among them.
                        let most =
                            crate::integrator::volume::prime(frame, &centre, &mut scratch.volume);
                        crate::blur::count_for(most, scene.desc.render.blur_sample_factor, cap)
                    } else {
                        1
                    };
                    if n == 1 && !geometry_blur {
                        let at = PixelSample::new(seed, frame.index, pixel, 0);
                        let s = integrator.sample(
                            scene,
                            frame,
                            (&centre, None),
                            at,
                            extras.level,
                            scratch,
                        );
                        *px = colour(&s);
                        if any_extra {
                            more_row[x] = PixelExtras {
                                coverage: 1.0 - s.transmittance,
                                depth: s.depth,
                                level: s.level,
                            };
                        }
                        if volume_blur {
                            crate::integrator::volume::unprime(&mut scratch.volume);
                        }
                        continue;
                    }
                    crate::integrator::geometry::sample_offsets(
                        seed,
                        frame.index,
                        pixel,
                        spp,
                        offsets,
                    );
                    if blur_time || blur_lens {
                        crate::blur::samples(
                            seed,
                            frame.index,
                            pixel,
                            n,
                            (blur_time, blur_lens),
                            blurs,
                        );
                    } else {
                        blurs.clear();
                        blurs.resize(n as usize, crate::blur::BlurSample::STILL);
                    }
                    if volume_blur {
                        // The splats along the pinhole ray: once for the pixel's
                        // samples.
                        crate::integrator::volume::prime_splats(
                            scene,
                            frame,
                            &centre,
                            &mut scratch.volume,
                        );
                    }
                    let mut sum = glam::Vec3::ZERO;
                    let mut moments = crate::metrics::Moments::default();
                    samples.clear();
                    for (i, &b) in blurs.iter().enumerate() {
                        // The geometry renderer's samples spread over the pixel; the
                        // volume renderer's stay on its centre (one ray per pixel,
                        // several only in time and on the lens).
                        let (u, v) = offsets
                            .get(i)
                            .copied()
                            .filter(|_| spp > 1)
                            .unwrap_or((0.5, 0.5));
                        let (fx, fy) = (x as f32 + u, y as f32 + v);
                        let through = scene.camera.ray(fx, fy);
                        let ray = scene.camera.lens_ray(through, b.lens);
                        let pinhole = through.dir;
                        let mut at = PixelSample::new(seed, frame.index, pixel, i as u32);
                        at.shift = b.shift;
                        let s = integrator.sample(
                            scene,
                            frame,
                            (&ray, Some(pinhole)),
                            at,
                            extras.level,
                            scratch,
                        );
                        let l = colour(&s);
                        sum += l;
                        if variance {
                            moments.push(l);
                        }
                        if any_extra {
                            samples.push(s);
                        }
                    }
                    if volume_blur {
                        crate::integrator::volume::unprime(&mut scratch.volume);
                    }
                    *px = sum / n as f32;
                    if variance {
                        var_row[x] = moments.variance_of_mean();
                    }
                    if any_extra {
                        more_row[x] = pixel_extras(samples);
                    }
                }
                row_done();
            },
        );
    if extras.coverage {
        film.coverage = more.iter().map(|m| m.coverage).collect();
    }
    if extras.depth {
        film.depth = more.iter().map(|m| m.depth).collect();
    }
    if extras.level {
        film.level = more.iter().map(|m| m.level).collect();
    }
    (film, variance.then_some(var))
}

/// A pixel's extras from its samples: the mean coverage; the distance where the
/// coverage, as the samples' opacities are added nearest first, reaches half the
/// pixel (+inf if it never does); the level whose samples cover the most (ties: the
/// finer level; -1 if no sample meets a flake).
fn pixel_extras(samples: &mut [RaySample]) -> PixelExtras {
    let n = samples.len().max(1) as f32;
    let coverage = samples.iter().map(|s| 1.0 - s.transmittance).sum::<f32>() / n;
    samples.sort_by(|a, b| a.depth.total_cmp(&b.depth));
    let mut covered = 0.0;
    let mut depth = f32::INFINITY;
    for s in samples.iter() {
        covered += (1.0 - s.transmittance) / n;
        if covered >= 0.5 && s.depth.is_finite() {
            depth = s.depth;
            break;
        }
    }
    let mut by_level: Vec<(i32, f32)> = Vec::new();
    for s in samples.iter().filter(|s| s.level >= 0) {
        match by_level.iter_mut().find(|(l, _)| *l == s.level) {
            Some(e) => e.1 += 1.0 - s.transmittance,
            None => by_level.push((s.level, 1.0 - s.transmittance)),
        }
    }
    by_level.sort_by_key(|e| e.0);
    let level = by_level
        .iter()
        .fold(
            (-1, 0.0f32),
            |best, &(l, c)| if c > best.1 { (l, c) } else { best },
        )
        .0;
    PixelExtras {
        coverage,
        depth,
        level,
    }
}

/// Renders frame `index` from scratch (prepare and render), e.g. for tests.
pub fn render_one(scene: &Scene, index: u32) -> Film {
    let mut times = PrepareTimes::default();
    let frame = scene.prepare(index, FlakeBvh::new(), &mut times);
    render_frame(scene, &frame, Integrator::for_scene(&scene.desc))
}

/// What a sequence render reports as it goes.
#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    /// One row of the current frame's pixels is done (from any worker thread).
    Row,
    /// A frame is written, or (`kept`) was found complete by `--resume`.
    Frame {
        /// Its number (`output.first_frame` + index).
        number: u32,
        /// Frames of the range done, this one included, and in the range.
        done: u64,
        total: u64,
        /// Time this frame took (prepare, render and write).
        seconds: f64,
        path: &'a Path,
        kept: bool,
    },
}

/// Options of a sequence render.
pub struct SequenceOptions<'a> {
    /// The frames (indices, 0 = the shot's first) in the order they are rendered.
    pub frames: Vec<u32>,
    pub out_dir: &'a Path,
    /// Called as the render goes ([`Event`]).
    pub progress: &'a (dyn Fn(Event) + Sync),
    /// `--resume`: frames already on disk that this plan trusts and that verify as
    /// complete ([`crate::output::frame_is_complete`]) are skipped.
    pub resume: Option<&'a crate::output::OutputPlan>,
    /// `--claim`: each frame is rendered only once this worker claims it
    /// ([`crate::farm::Claims`]); frames done (verified as `resume` verifies) or
    /// claimed by another worker are passed over, and the run ends once every frame
    /// of `frames` is in place, taking over the claims whose lease runs out.
    pub claims: Option<&'a crate::farm::Claims>,
}

/// The claim name of frame file `file` of frame index `k`: its number, with the
/// method when the scene renders several (`0007`, `0007_basic`).
pub fn claim_name(scene: &Scene, k: u32) -> String {
    let number = scene.desc.output.first_frame as u64 + k as u64;
    if scene.desc.texture.methods.len() > 1 {
        format!(
            "{number:04}_{}",
            crate::config::method_name(scene.desc.texture.method)
        )
    } else {
        format!("{number:04}")
    }
}

/// Renders `frames` of `scene` into `out_dir` (created if missing).
pub fn render_sequence(scene: &Scene, opts: &SequenceOptions) -> Result<RunSummary> {
    let start = Instant::now();
    std::fs::create_dir_all(opts.out_dir).map_err(|e| Error::io(opts.out_dir, &e))?;
    let integrator = Integrator::for_scene(&scene.desc);
    let encoding = crate::output::encoding(&scene.desc.output);
    let mut summary = RunSummary {
        flakes_total: scene.flake_count(),
        first_frame: scene.desc.output.first_frame,
        out_dir: opts.out_dir.to_path_buf(),
        resumed: opts.resume.is_some(),
        medium: scene.medium.as_ref().map(|m| (m.start, m.full, m.sigma)),
        ..Default::default()
    };
    let mut bvh = FlakeBvh::new();
    let total = opts.frames.len() as u64;
    let file_of = |k: u32| crate::output::scene_frame_file_name(&scene.desc, k);
    // Whether frame `k` is in place and trusted (as `--resume` verifies).
    let verified = |file: &str, path: &Path| {
        opts.resume.is_some_and(|plan| plan.trusts(file))
            && path.exists()
            && crate::output::frame_is_complete(path, &scene.desc.output)
    };
    // Claim mode: the frames left to look at, in order; with claims, a frame another
    // worker holds is looked at again once the others are done.
    let mut pending: std::collections::VecDeque<u32> = opts.frames.iter().copied().collect();
    let mut done = 0u64;
    while let Some(k) = pending.pop_front() {
        let file = file_of(k);
        let path = opts.out_dir.join(&file);
        let number = scene.desc.output.first_frame + k;
        if let Some(folder) = path.parent() {
            std::fs::create_dir_all(folder).map_err(|e| Error::io(folder, &e))?;
        }
        // A frame found in place, reported as kept.
        let kept = |done: u64, seconds: f64| {
            (opts.progress)(Event::Frame {
                number,
                done,
                total,
                seconds,
                path: &path,
                kept: true,
            })
        };
        let mut claim = None;
        if let Some(claims) = opts.claims {
            let t = Instant::now();
            let in_place = verified(&file, &path);
            summary.verifying += t.elapsed();
            if in_place {
                if path.exists() && !summary.others.contains(&k) {
                    summary.skipped.push(k);
                }
                done += 1;
                kept(done, t.elapsed().as_secs_f64());
                continue;
            }
            match claims.try_claim(&claim_name(scene, k))? {
                Some(c) => claim = Some(c),
                None => {
                    // Another worker renders it: look again after the others, waiting
                    // a little when nothing else is left.
                    if !summary.others.contains(&k) {
                        summary.others.push(k);
                    }
                    if pending.iter().all(|&j| summary.others.contains(&j)) {
                        std::thread::sleep(claims.poll());
                    }
                    pending.push_back(k);
                    continue;
                }
            }
            // Claimed: if another worker put the frame in place meanwhile, keep it.
            if verified(&file, &path) {
                drop(claim);
                done += 1;
                kept(done, 0.0);
                continue;
            }
        } else if let Some(plan) = opts.resume {
            // Step: a verified frame is kept; one that fails the check is redone.
            let t = Instant::now();
            let exists = path.exists();
            let complete = exists
                && plan.trusts(&file)
                && crate::output::frame_is_complete(&path, &scene.desc.output);
            summary.verifying += t.elapsed();
            if complete {
                summary.skipped.push(k);
                done += 1;
                kept(done, t.elapsed().as_secs_f64());
                continue;
            }
            if exists {
                summary.rerendered.push(k);
            }
        }
        let frame_start = Instant::now();
        let frame = scene.prepare(k, bvh, &mut summary.prepare);
        let t = Instant::now();
        let extras = extras_of(&scene.desc.output);
        let row_done = || (opts.progress)(Event::Row);
        let (film, _) = render_pixels(scene, &frame, integrator, 0, false, extras, &row_done);
        summary.rendering += t.elapsed();
        let t = Instant::now();
        film.write_frame(&path, &encoding)?;
        // The frame is in place: the claim goes.
        drop(claim);
        summary.writing += t.elapsed();
        summary.frames.push(k);
        summary.written.push(file);
        summary.camera_rays += scene.camera.width as u64
            * scene.camera.height as u64
            * integrator.samples_per_pixel() as u64;
        summary.in_view.push(frame.flakes_in_view());
        bvh = frame.bvh;
        done += 1;
        (opts.progress)(Event::Frame {
            number,
            done,
            total,
            seconds: frame_start.elapsed().as_secs_f64(),
            path: &path,
            kept: false,
        });
    }
    summary.others.retain(|k| !summary.frames.contains(k));
    summary.frames.sort_unstable();
    summary.textures = scene.cache.records();
    summary.voxelizations = scene.cache.voxelization_records();
    summary.calibration = scene.cache.calibration_time();
    summary.sky = scene.cache.sky_record();
    summary.total = start.elapsed();
    Ok(summary)
}

/// Sorted frame indices as ranges: `0..3, 5..6`; `none` if empty.
fn frame_ranges(frames: &[u32]) -> String {
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for &k in frames {
        match runs.last_mut() {
            Some((_, end)) if *end == k => *end = k + 1,
            _ => runs.push((k, k + 1)),
        }
    }
    if runs.is_empty() {
        return "none".into();
    }
    let parts: Vec<String> = runs.iter().map(|(a, b)| format!("{a}..{b}")).collect();
    parts.join(", ")
}

fn secs(d: Duration) -> String {
    format!("{:.2} s", d.as_secs_f64())
}

impl RunSummary {
    /// The short report printed at the end of a run.
    pub fn report(&self, scene_name: &str) -> String {
        let mut s = String::new();
        let n = self.frames.len().max(1);
        let numbers: Vec<u32> = self.frames.iter().map(|k| k + self.first_frame).collect();
        let range = frame_ranges(&numbers);
        s += &format!(
            "rendered {} frame(s) {} of '{}' into {} in {}\n",
            self.frames.len(),
            range,
            scene_name,
            self.out_dir.display(),
            secs(self.total)
        );
        let (min, max) = (
            self.in_view.iter().min().copied().unwrap_or(0),
            self.in_view.iter().max().copied().unwrap_or(0),
        );
        let mean = self.in_view.iter().sum::<usize>() as f64 / n as f64;
        if self.resumed {
            s += &format!(
                "resume: skipped {} complete frame(s), re-rendered {} (truncated, corrupt or another scene's); verified in {:.1} ms\n",
                self.skipped.len(),
                self.rerendered.len(),
                self.verifying.as_secs_f64() * 1e3
            );
        }
        if self.claimed {
            s += &format!(
                "claims: {} frame(s) of the list were another worker's\n",
                self.others.len()
            );
        }
        if self.stale_removed > 0 {
            s += &format!(
                "removed {} stale temporary file(s) of an interrupted run\n",
                self.stale_removed
            );
        }
        s += &format!(
            "flakes: {} simulated; in view per frame min {} / mean {:.0} / max {}\n",
            self.flakes_total, min, mean, max
        );
        if let Some((start, full, sigma)) = self.medium {
            s += &format!(
                "far medium: from {start:.1} m, the flakes gone past {full:.1} m (extinction {sigma:.2e} per m)\n"
            );
        }
        let vox_bytes: usize = self.voxelizations.iter().map(|v| v.2).sum();
        let vox_time: Duration = self.voxelizations.iter().map(|v| v.3).sum();
        s += &format!(
            "voxelized {} prototype(s): {:.1} KiB sparse, {} of work\n",
            self.voxelizations.len(),
            vox_bytes as f64 / 1024.0,
            secs(vox_time)
        );
        let tex_bytes: usize = self.textures.iter().map(|t| t.bytes).sum();
        s += &format!(
            "textures built: {} ({:.1} MiB)",
            self.textures.len(),
            tex_bytes as f64 / (1024.0 * 1024.0)
        );
        let mut by_level: std::collections::BTreeMap<u32, Vec<&BuildRecord>> = Default::default();
        for t in &self.textures {
            by_level.entry(t.level).or_default().push(t);
        }
        for (level, records) in by_level {
            let bytes: usize = records.iter().map(|r| r.bytes).sum();
            let time: Duration = records.iter().map(|r| r.time).sum();
            let protos: Vec<String> = records.iter().map(|r| r.prototype.to_string()).collect();
            s += &format!(
                "\n  level {level} ({}^3): {:.1} KiB each, built in {:.1} ms in all, for prototype(s) {}",
                records[0].resolution,
                bytes as f64 / 1024.0 / records.len() as f64,
                time.as_secs_f64() * 1e3,
                protos.join(", ")
            );
        }
        if !self.calibration.is_zero() {
            s += &format!(
                "\n  calibrated against the finest levels in {}",
                secs(self.calibration)
            );
        }
        if self.sky.0 > 0 {
            s += &format!(
                "\n  sky visibility of {} level(s): {:.1} KiB, built in {}",
                self.sky.0,
                self.sky.1 as f64 / 1024.0,
                secs(self.sky.2)
            );
        }
        s += "\n";
        s += &format!(
            "phases: setup {}, fall paths {}, textures {}, BVH {}, rendering {}, writing {}\n",
            secs(self.setup),
            secs(self.prepare.fall),
            secs(self.prepare.textures),
            secs(self.prepare.bvh),
            secs(self.rendering),
            secs(self.writing)
        );
        let frame_ms = (self.total.as_secs_f64() * 1e3) / n as f64;
        let render_ms = self.rendering.as_secs_f64() * 1e3 / n as f64;
        s += &format!("per frame: {frame_ms:.1} ms in all, {render_ms:.1} ms rendering\n");
        let rate = self.camera_rays as f64 / self.rendering.as_secs_f64().max(1e-9);
        s += &format!(
            "camera rays: {} ({:.2} Mray/s of rendering)",
            self.camera_rays,
            rate * 1e-6
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_are_compact() {
        assert_eq!(frame_ranges(&[]), "none");
        assert_eq!(frame_ranges(&[1, 2, 3]), "1..4");
        assert_eq!(frame_ranges(&[1, 3, 4, 5]), "1..2, 3..6");
    }
}
