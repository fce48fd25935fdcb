//! The volume integrator: equations (16) and (17) of docs/method.md, made independent
//! of the marching step (§8 item 3).
//!
//! Along a ray every flake bound it crosses gives an interval; the ray is cut at every
//! interval end, and within each piece all flakes present are marched together, so
//! overlapping bounds composite correctly front to back. Per step of length `dt` (in
//! finest-voxel edges, `dt = step * 2^level`), with density `rho` (summed over the
//! flakes present) and emission `e = sum rho_f I_r,f` from (17):
//!
//! - optical depth `x = gamma * rho * dt`, transmittance across the step `exp(-x)`;
//! - radiance added `T * e * dt * (1 - exp(-x)) / x` (the exact integral for constant
//!   values across the step; `-> e dt` as `x -> 0`, so gamma 0 is finite, and bounded
//!   by `e / (gamma rho)` as `x` grows, so large gamma is finite).
//!
//! The light reaching a sample, `I(t) = I_0 exp(-gamma sum rho)` of (17), is marched
//! through the flake itself toward the light from every sample, and, with
//! `light.shadows`, through every other flake the shadow ray crosses, once per flake
//! per camera ray.
//!
//! A flake blended between two levels (`texture.lod_blend`, see `crate::scene`) is two
//! twin instances whose densities carry the weights; marched together they give the
//! blended density and emission. They are one flake for the light: the march toward
//! the light from a sample of either crosses both twins' densities (the point taken
//! into each one's grid), and the shadow ray to the other flakes skips both.
//!
//! With `[light] ambient_occlusion` the ambient term of every sample is multiplied by
//! the flake's own sky visibility, read from its level's table
//! ([`crate::texture::sky`]) about the mean normal facing the eye.
//!
//! TOML read (via `config`): `[shading]`, `[light]`, `[sky]`, `[texture] step`.

use glam::Vec3;

use rayon::prelude::*;

use super::{level_colour, RaySample};
use crate::accel::FlakeBvh;
use crate::math::Ray;
use crate::medium::{FarMedium, LightTable, STRETCHES};
use crate::scene::{Frame, Instance, Scene};
use crate::splat::{Crossing, Splat, SplatSet};

/// What a sample emits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Emit {
    Shaded,
    Level,
}

/// Per-thread buffers reused across rays.
#[derive(Default)]
pub struct Scratch {
    hits: Vec<Hit>,
    active: Vec<Active>,
    shadow_hits: Vec<Hit>,
    /// The view-direction weights of every flake on the current ray (basic type),
    /// each flake's at `Active::weights`.
    weights: Vec<(u32, f32)>,
    facing: Vec<(u32, f32)>,
    /// The splats a blurred pixel's pinhole ray crosses, nearest first, found once
    /// for all its samples ([`prime_splats`]), and that ray's direction.
    crossings: Vec<Primed>,
    crossings_dir: Option<Vec3>,
    /// The flakes whose bounds a blurred pixel's pinhole ray crosses, found once
    /// for all its samples ([`prime`]), and that ray (origin, direction).
    candidates: Vec<u32>,
    candidates_ray: Option<(Vec3, Vec3)>,
}

/// A splat a blurred pixel's pinhole ray crosses, with what compositing it needs
/// worked out once: `1 - exp(-x)` over `x` and `exp(-x)`, `x = gamma D`.
#[derive(Debug, Clone, Copy)]
struct Primed {
    splat: u32,
    crossing: Crossing,
    over: f32,
    transmittance: f32,
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    instance: u32,
    t_in: f32,
    t_out: f32,
    /// The ray in the instance's grid space (same parameter as the world ray).
    grid: Ray,
    /// Met by the pixel's pinhole ray instead of the sample's lens ray (a flake
    /// drawn still, [`CameraRays`]).
    pinhole: bool,
}

/// The rays of one camera sample: its own ray (from its lens point) and time, and
/// with a lens the pixel's pinhole ray, which draws every flake whose blur is not
/// sampled (they are drawn through the lens centre at the frame's time).
#[derive(Debug, Clone, Copy)]
struct CameraRays<'a> {
    ray: &'a Ray,
    shift: f32,
    pinhole: Option<Ray>,
}

impl CameraRays<'_> {
    /// The ray and time that meet instance `inst`, and whether that is the pinhole.
    fn for_instance(&self, inst: &Instance) -> (&Ray, f32, bool) {
        match &self.pinhole {
            Some(p) if inst.blur == 0.0 => (p, 0.0, true),
            _ => (self.ray, self.shift, false),
        }
    }

    /// The ray whose BVH candidates hold every flake either ray meets: the pinhole
    /// with a lens (sampled flakes' bounds reach as far as their lens rays).
    fn walked(&self) -> &Ray {
        self.pinhole.as_ref().unwrap_or(self.ray)
    }
}

/// A flake the ray is inside of, with its grid-space ray.
#[derive(Debug, Clone, Copy)]
struct Active {
    instance: u32,
    t_out: f32,
    origin: Vec3,
    dir: Vec3,
    /// Grid voxels per unit of world `t`.
    speed: f32,
    to_eye: Vec3,
    /// Range of this flake's view-direction weights in `Scratch::weights`.
    weights: (u32, u32),
    /// Transmittance toward the light through the other flakes, found at the first
    /// sample of this flake on this ray (negative: not yet).
    shadow: f32,
    /// The ray in the twin's grid space (origin, direction), for a blended flake.
    twin: Option<(Vec3, Vec3)>,
    /// This flake's optical depth at the current sample (with `RayContext::track`).
    sample_depth: f32,
    /// The opacity this flake added to the ray so far (with `RayContext::track`).
    cover: f32,
    /// Met by the pixel's pinhole ray, not the sample's own ([`Hit::pinhole`]).
    pinhole: bool,
}

pub use crate::math::one_minus_exp_over;

/// Collects the flakes of `bvh` that `ray` crosses within `[0, t_max]`, but those of
/// `exclude`, sorted by entry (then id).
fn collect_hits(
    frame: &Frame,
    bvh: &FlakeBvh,
    (ray, shift): (&Ray, f32),
    t_max: f32,
    exclude: &[u32],
    out: &mut Vec<Hit>,
) {
    out.clear();
    bvh.candidates(ray, t_max, |i| {
        if !exclude.contains(&i) {
            push_hit(frame, (ray, shift, false), t_max, i, out);
        }
    });
    sort_hits(out);
}

/// Instance `i`'s hit by `ray` at `shift` of the shutter, if the ray enters it
/// (`pinhole`: that ray is the pixel's pinhole ray).
fn push_hit(
    frame: &Frame,
    (ray, shift, pinhole): (&Ray, f32, bool),
    t_max: f32,
    i: u32,
    out: &mut Vec<Hit>,
) {
    if let Some((grid, t_in, t_out)) = frame.instances[i as usize].enter_at(ray, t_max, shift) {
        if t_out > t_in {
            out.push(Hit {
                instance: i,
                t_in,
                t_out,
                grid,
                pinhole,
            });
        }
    }
}

/// Instance `i`'s hit by the camera sample's rays ([`CameraRays::for_instance`]).
fn push_camera_hit(frame: &Frame, rays: &CameraRays, i: u32, out: &mut Vec<Hit>) {
    let inst = &frame.instances[i as usize];
    push_hit(frame, rays.for_instance(inst), f32::INFINITY, i, out);
}

/// Nearest entry first, then by instance: the same order whichever order the
/// candidates came in.
fn sort_hits(out: &mut [Hit]) {
    out.sort_by(|a, b| a.t_in.total_cmp(&b.t_in).then(a.instance.cmp(&b.instance)));
}

/// What the march carries along a ray: the light gathered so far and the
/// transmittance from the eye, where the opacity first reached 0.5, and the flake
/// that covers most of the ray so far.
#[derive(Debug, Clone, Copy)]
struct Gathered {
    radiance: Vec3,
    transmittance: f32,
    /// Ray parameter where the transmittance first fell to 0.5 (+inf: not yet).
    depth: f32,
    /// (opacity, level) of the flake that added the most opacity (with `track`).
    best: (f32, i32),
}

impl Gathered {
    /// Counts flake `a`'s opacity for the level channel; called once per flake when
    /// it leaves the ray.
    fn settle(&mut self, frame: &Frame, a: &Active) {
        if a.cover > self.best.0 {
            self.best = (a.cover, frame.instances[a.instance as usize].level as i32);
        }
    }
}

/// The sky behind the flakes (black in the level view).
fn background(scene: &Scene, ray: &Ray, emit: Emit) -> Vec3 {
    match emit {
        Emit::Shaded => {
            let sky = &scene.desc.sky;
            sky.top.lerp(sky.bottom, scene.camera.screen_v(ray.dir))
        }
        Emit::Level => Vec3::ZERO,
    }
}

/// The state of one flake on one ray, from its hit; its view-direction weights are
/// appended to `weights`.
fn activate(
    frame: &Frame,
    rays: &CameraRays,
    h: &Hit,
    weights: &mut Vec<(u32, f32)>,
    facing: &mut Vec<(u32, f32)>,
) -> Active {
    let dir = h.grid.dir;
    let speed = dir.length();
    let to_eye = -dir / speed;
    match &frame.instances[h.instance as usize].texture {
        Some(t) => t.facing(to_eye, facing),
        None => facing.clear(),
    }
    let first = weights.len() as u32;
    weights.extend_from_slice(facing);
    let (ray, shift, _) = rays.for_instance(&frame.instances[h.instance as usize]);
    let twin = frame.instances[h.instance as usize].twin.map(|j| {
        let twin = &frame.instances[j as usize];
        let m = twin.grid_from_world;
        let origin = ray.origin - twin.sweep * shift;
        (m.transform_point3(origin), m.transform_vector3(ray.dir))
    });
    Active {
        instance: h.instance,
        t_out: h.t_out,
        origin: h.grid.origin,
        dir,
        speed,
        to_eye,
        weights: (first, weights.len() as u32),
        shadow: -1.0,
        twin,
        sample_depth: 0.0,
        cover: 0.0,
        pinhole: h.pinhole,
    }
}

/// What a camera ray brings back: the flakes' light, the transmittance through
/// them and the sky behind ([`RaySample::composite`] is the pixel's radiance), the
/// ray parameter where the opacity first reaches 0.5, and, with `track`, the level
/// of the flake that adds the most opacity (-1 otherwise, or if none).
///
/// Flakes drawn at their pixel-sized blow-up (`Instance::blow_up > 1`, far away and
/// optically thin by construction) are composited one by one at their entry point;
/// all others present on a piece of the ray are marched together. Marching the
/// blown-up ones together too would cost the product of their counts on rays that
/// cross thousands of them (small images, deep views).
pub fn sample(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    emit: Emit,
    track: bool,
    scratch: &mut Scratch,
) -> RaySample {
    // Camera rays start at the camera, where the splats were binned from.
    let splat_dir = (ray.origin == Vec3::ZERO).then_some(ray.dir);
    sample_at(scene, frame, ray, (splat_dir, 0.0), emit, track, scratch)
}

/// [`sample`] for one camera sample of a blurred pixel (`crate::blur`): `ray` from
/// its lens point, the sampled flakes where they are at `shift` of the shutter, and
/// the splats (their blur in closed form already) along the pixel's pinhole ray of
/// direction `splat_dir` (`None`: no splat is met).
pub fn sample_at(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    (splat_dir, shift): (Option<Vec3>, f32),
    emit: Emit,
    track: bool,
    scratch: &mut Scratch,
) -> RaySample {
    let Scratch {
        hits,
        active,
        shadow_hits,
        weights,
        facing,
        crossings,
        crossings_dir,
        candidates,
        candidates_ray,
    } = scratch;
    weights.clear();
    // A lens sample: the flakes drawn still are met by the pixel's pinhole ray.
    let pinhole = splat_dir
        .map(|d| Ray::new(Vec3::ZERO, d))
        .filter(|p| p.origin != ray.origin || p.dir != ray.dir);
    let rays = CameraRays {
        ray,
        shift,
        pinhole,
    };
    let walked = rays.walked();
    hits.clear();
    if *candidates_ray == Some((walked.origin, walked.dir)) {
        for &i in candidates.iter() {
            push_camera_hit(frame, &rays, i, hits);
        }
    } else {
        frame.bvh.candidates(walked, f32::INFINITY, |i| {
            push_camera_hit(frame, &rays, i, hits)
        });
    }
    sort_hits(hits);
    let splat_set = splats(scene, frame);
    let primed = splat_dir.is_some() && *crossings_dir == splat_dir;
    let mut cursor = SplatCursor {
        list: match splat_dir {
            Some(d) if !primed => splat_set.along(&scene.camera, d),
            _ => &[],
        },
        primed: if primed { crossings.as_slice() } else { &[] },
        dir: splat_dir.unwrap_or(ray.dir),
        next: 0,
        pending: None,
    };
    let min_transmittance = scene.desc.render.min_transmittance;
    let cx = RayContext {
        scene,
        frame,
        ray,
        pinhole: rays.pinhole,
        shift,
        emit,
        track,
    };
    let mut acc = Gathered {
        radiance: Vec3::ZERO,
        transmittance: 1.0,
        depth: f32::INFINITY,
        best: (0.0, -1),
    };
    let mut next_hit = 0;
    active.clear();
    let mut t = 0.0f32;
    let opaque = |acc: &Gathered| acc.transmittance <= 0.0 || acc.transmittance < min_transmittance;
    // The far medium, composited up to each flake or splat as the ray reaches it.
    let mut medium = scene
        .medium
        .as_ref()
        .filter(|_| frame.far_medium)
        .map(|m| MediumRay::new(m, &scene.camera, ray));
    'ray: while next_hit < hits.len() || !active.is_empty() || cursor.peek(splat_set).is_some() {
        // Step 1: bring in every flake that starts here, nearest first; composite
        // the splats and blown-up ones.
        loop {
            let hit_t = hits.get(next_hit).map(|h| h.t_in);
            let splat_t = cursor.peek(splat_set);
            let take_splat = match (hit_t, splat_t) {
                (_, Some(st)) if st <= t && hit_t.is_none_or(|ht| st <= ht) => true,
                (Some(ht), _) if ht <= t => false,
                _ => break,
            };
            if let Some(m) = medium.as_mut() {
                let at = if take_splat { splat_t } else { hit_t };
                m.advance(cx, at.unwrap_or(t), &mut acc);
                if opaque(&acc) {
                    acc.transmittance = 0.0;
                    break 'ray;
                }
            }
            if take_splat {
                let primed = cursor.primed.get(cursor.next.wrapping_sub(1)).copied();
                let (k, crossing) = cursor.take();
                let done = primed.map(|p| (p.over, p.transmittance));
                composite_splat_with(cx, &splat_set.splats[k as usize], crossing, done, &mut acc);
                if opaque(&acc) {
                    acc.transmittance = 0.0;
                    break 'ray;
                }
                continue;
            }
            let h = hits[next_hit];
            next_hit += 1;
            if let Some(blob) = sampled_blob(scene, frame, &h) {
                // A widened flake whose blur is sampled: crossed in closed form, as
                // its splat would be, where this sample's ray meets it.
                composite_splat(cx, &blob.0, blob.1, &mut acc);
                if opaque(&acc) {
                    acc.transmittance = 0.0;
                    break 'ray;
                }
                continue;
            }
            let a = activate(frame, &rays, &h, weights, facing);
            if frame.instances[h.instance as usize].blow_up > 1.0 {
                let mut alone = [a];
                march(
                    cx,
                    &mut alone,
                    (h.t_in, h.t_out),
                    &mut acc,
                    weights,
                    shadow_hits,
                );
                acc.settle(frame, &alone[0]);
                // Composited: its view weights are not needed again on this ray.
                weights.truncate(a.weights.0 as usize);
                if opaque(&acc) {
                    acc.transmittance = 0.0;
                    break 'ray;
                }
            } else {
                active.push(a);
            }
        }
        let next_event = match (hits.get(next_hit).map(|h| h.t_in), cursor.peek(splat_set)) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        if active.is_empty() {
            match next_event {
                Some(next) => {
                    t = next;
                    continue;
                }
                None => break,
            }
        }
        // Step 2: march the piece up to the next interval end or event.
        let piece_end = active
            .iter()
            .map(|a| a.t_out)
            .fold(f32::INFINITY, f32::min)
            .min(next_event.unwrap_or(f32::INFINITY));
        if let Some(m) = medium.as_mut() {
            m.advance(cx, t, &mut acc);
        }
        march(cx, active, (t, piece_end), &mut acc, weights, shadow_hits);
        if opaque(&acc) {
            acc.transmittance = 0.0;
            break;
        }
        // Step 3: drop the flakes that end here.
        t = piece_end;
        for a in active.iter().filter(|a| a.t_out <= t) {
            acc.settle(frame, a);
        }
        active.retain(|a| a.t_out > t);
    }
    for a in active.iter() {
        acc.settle(frame, a);
    }
    if let Some(m) = medium.as_mut() {
        if acc.transmittance > 0.0 {
            m.advance(cx, f32::INFINITY, &mut acc);
            if opaque(&acc) {
                acc.transmittance = 0.0;
            }
        }
    }
    RaySample {
        light: acc.radiance,
        transmittance: acc.transmittance,
        background: background(scene, ray, emit),
        depth: acc.depth,
        level: acc.best.1,
    }
}

/// The far medium along one camera ray ([`crate::medium`]): how far it is
/// composited so far, the light it sends per metre toward this ray's eye, and the
/// light's transmittance at each of its stretches (negative: not found yet).
struct MediumRay<'a> {
    medium: &'a FarMedium,
    t: f32,
    direct: Vec3,
    ambient: Vec3,
    light: [f32; STRETCHES],
}

impl<'a> MediumRay<'a> {
    fn new(medium: &'a FarMedium, camera: &crate::camera::Camera, ray: &Ray) -> MediumRay<'a> {
        let (direct, ambient) = medium.emission(camera, ray.dir);
        MediumRay {
            medium,
            t: 0.0,
            direct,
            ambient,
            light: [-1.0; STRETCHES],
        }
    }

    /// The light's transmittance at the middle of stretch `k` along the ray: through
    /// the explicit flakes and the medium itself, from the frame's table (1 without
    /// shadows).
    fn light_at(&mut self, cx: RayContext, k: usize) -> f32 {
        if self.light[k] < 0.0 {
            self.light[k] = match medium_light(cx.scene, cx.frame) {
                Some(table) => self.medium.light_at(&cx.scene.camera, table, cx.ray.dir, k),
                None => 1.0,
            };
        }
        self.light[k]
    }

    /// Composites the medium from where it stopped to `to` onto `acc`, stretch by
    /// stretch: a slab of optical depth `x = sigma dW` whose emission is
    /// proportional to its extinction, as a splat.
    fn advance(&mut self, cx: RayContext, to: f32, acc: &mut Gathered) {
        let m = self.medium;
        let end = to.min(m.far());
        let mut a = self.t.max(m.start);
        self.t = self.t.max(to);
        while a < end && acc.transmittance > 0.0 {
            let mut k = m.stretch(a);
            let mut b = m.stretch_bounds(k).1.min(end);
            if b <= a {
                // At a stretch's end by rounding: the next one.
                k = (k + 1).min(STRETCHES - 1);
                b = m.stretch_bounds(k).1.min(end);
                if b <= a {
                    break;
                }
            }
            let dw = (m.at(b) - m.at(a)) as f32;
            if dw > 0.0 {
                let colour = match cx.emit {
                    Emit::Shaded => self.ambient + self.direct * self.light_at(cx, k),
                    Emit::Level => level_colour(u32::MAX) * m.mass(),
                };
                let x = m.sigma * dw;
                let before = acc.transmittance;
                acc.radiance += colour * (dw * before * one_minus_exp_over(x));
                acc.transmittance *= (-x).exp();
                if before > 0.5 && acc.transmittance <= 0.5 && x > 0.0 {
                    let f = ((2.0 * before).ln() / x).clamp(0.0, 1.0);
                    acc.depth = a + f * (b - a);
                }
            }
            a = b;
        }
    }
}

/// One camera ray and what it is marched through.
#[derive(Clone, Copy)]
struct RayContext<'a> {
    scene: &'a Scene,
    frame: &'a Frame,
    ray: &'a Ray,
    /// With a lens, the pixel's pinhole ray, which meets the flakes drawn still.
    pinhole: Option<Ray>,
    /// The camera sample's time in the shutter (`crate::blur`).
    shift: f32,
    emit: Emit,
    /// Whether each flake's opacity is kept for the level channel.
    track: bool,
}

/// Marches `[t0, t1]` of the ray through the flakes in `active` together, with the
/// finest step any of them asks for, and adds what it gathers to `acc`.
fn march(
    cx: RayContext,
    active: &mut [Active],
    (t0, t1): (f32, f32),
    acc: &mut Gathered,
    weights: &[(u32, f32)],
    shadow_hits: &mut Vec<Hit>,
) {
    let RayContext {
        scene,
        frame,
        ray,
        pinhole,
        shift,
        emit,
        track,
    } = cx;
    let shading = &scene.desc.shading;
    let gamma = shading.gamma;
    let step = scene.desc.texture.step;
    let dt_target = active
        .iter()
        .map(|a| step / a.speed)
        .fold(f32::INFINITY, f32::min);
    let len = t1 - t0;
    if !(len > 0.0 && dt_target > 0.0) {
        return;
    }
    let steps = ((len / dt_target).ceil() as u32).clamp(1, 1 << 20);
    let dt = len / steps as f32;
    for s in 0..steps {
        let ts = t0 + (s as f32 + 0.5) * dt;
        let mut depth = 0.0f32;
        let mut emission = Vec3::ZERO;
        // Depth toward the light of the twin pairs met at this sample, by the pair's
        // lower instance id.
        let mut pairs = [(u32::MAX, 0.0f32); 4];
        let mut n_pairs = 0;
        for a in active.iter_mut() {
            let inst = &frame.instances[a.instance as usize];
            // Every instance of a volume frame has its texture (see Instance::texture).
            let Some(texture) = &inst.texture else {
                continue;
            };
            let g = a.origin + a.dir * ts;
            if !texture.maybe_occupied(g) {
                continue;
            }
            let eye_weights = &weights[a.weights.0 as usize..a.weights.1 as usize];
            let sample = texture.lookup(g, a.to_eye, eye_weights, inst.to_light, shading);
            let rho = sample.density() * inst.density_scale;
            if rho <= 0.0 {
                continue;
            }
            // Length of this step in finest-voxel edges.
            let fine = dt * a.speed * inst.fine_per_voxel;
            let emitted = match emit {
                Emit::Shaded => {
                    if a.shadow < 0.0 {
                        a.shadow = if inst.blow_up > 1.0 {
                            *inst.shadow.get_or_init(|| {
                                let centre = inst.bounds.center();
                                shadow_transmittance(
                                    scene,
                                    frame,
                                    (a.instance, 0.0),
                                    centre,
                                    &mut Vec::new(),
                                )
                            })
                        } else {
                            let own = match pinhole {
                                Some(p) if a.pinhole => p,
                                _ => *ray,
                            };
                            shadow_transmittance(
                                scene,
                                frame,
                                (a.instance, shift),
                                own.at(ts),
                                shadow_hits,
                            )
                        };
                    }
                    let depth_to_light = match (inst.twin, a.twin) {
                        // Twins: through both, the same sum for either (found once).
                        (Some(j), Some((o, d))) => {
                            let key = a.instance.min(j);
                            match pairs[..n_pairs].iter().find(|p| p.0 == key) {
                                Some(&(_, depth)) => depth,
                                None => {
                                    let twin = &frame.instances[j as usize];
                                    let depth = self_depth(inst, g, inst.to_light)
                                        + self_depth(twin, o + d * ts, twin.to_light);
                                    if n_pairs < pairs.len() {
                                        pairs[n_pairs] = (key, depth);
                                        n_pairs += 1;
                                    }
                                    depth
                                }
                            }
                        }
                        _ if inst.blow_up > 1.0 => 0.0,
                        _ => self_depth(inst, g, inst.to_light),
                    };
                    let self_light = if inst.blow_up > 1.0 {
                        inst.self_light
                    } else {
                        (-gamma * depth_to_light).exp()
                    };
                    emitted(scene, inst, &sample, g, a.to_eye, a.shadow * self_light)
                }
                Emit::Level => level_colour(inst.level) * rho,
            };
            if track {
                // Back to 0 once counted below, so 0 at every sample's start.
                a.sample_depth = gamma * rho * fine;
            }
            depth += gamma * rho * fine;
            emission += emitted * fine;
        }
        if depth > 0.0 || emission != Vec3::ZERO {
            let before = acc.transmittance;
            acc.radiance += emission * (acc.transmittance * one_minus_exp_over(depth));
            acc.transmittance *= (-depth).exp();
            if track && depth > 0.0 {
                // Each flake's share of the opacity this step added.
                let per_depth = before * one_minus_exp_over(depth);
                for a in active.iter_mut() {
                    a.cover += a.sample_depth * per_depth;
                    a.sample_depth = 0.0;
                }
            }
            if before > 0.5 && acc.transmittance <= 0.5 {
                // Within the step, T = before * exp(-depth * f) reaches 0.5 at f.
                let f = ((2.0 * before).ln() / depth).clamp(0.0, 1.0);
                acc.depth = t0 + (s as f32 + f) * dt;
            }
        }
    }
}

/// What a sample of `inst` at grid point `g` emits per finest-voxel edge (the
/// shaded view), lit by the light's intensity times `light_in` (the transmittance
/// toward it through the other flakes and the flake itself).
fn emitted(
    scene: &Scene,
    inst: &Instance,
    sample: &crate::texture::Lookup,
    g: Vec3,
    to_eye: Vec3,
    light_in: f32,
) -> Vec3 {
    let shading = &scene.desc.shading;
    let Some(texture) = &inst.texture else {
        return Vec3::ZERO;
    };
    let (lit, ambient) = inst.light_terms(scene, texture, g, to_eye, light_in);
    texture.shade(sample, inst.to_light, to_eye, lit, ambient, shading)
        * shading.albedo
        * inst.density_scale
}

/// The frame's table of the light's transmittance at the far medium's stretches
/// (through the explicit flakes, as a widened sample sees them, and the medium
/// itself), made by the first caller; `None` without a medium or without shadows.
pub fn medium_light<'f>(scene: &Scene, frame: &'f Frame) -> Option<&'f LightTable> {
    frame
        .medium_light
        .get_or_init(|| {
            let medium = scene.medium.as_ref().filter(|_| frame.far_medium)?;
            if !(scene.desc.light.shadows && scene.desc.shading.gamma > 0.0) {
                return None;
            }
            let cam = &scene.camera;
            let nodes = |px: u32| (px.div_ceil(crate::medium::LIGHT_CELL_PX) + 1) as usize;
            let none = [u32::MAX; 2];
            Some(medium.light_table(
                cam,
                (nodes(cam.width), nodes(cam.height)),
                scene.to_light,
                |p| shadow_through(scene, frame, (none, true, 0.0), p, &mut Vec::new()),
            ))
        })
        .as_ref()
}

/// The frame's splats ([`crate::splat`]), made and binned by the first caller: each
/// widened instance's record, its colour per unit density found at its centre as
/// the march finds it for every sample of a widened flake (the same light toward
/// it, the same view).
pub fn splats<'f>(scene: &Scene, frame: &'f Frame) -> &'f SplatSet {
    frame.splats.get_or_init(|| {
        let records = frame
            .splat_ids
            .par_iter()
            .with_min_len(1024)
            .map(|&i| splat_of(scene, frame, i))
            .collect();
        SplatSet::new(
            &scene.camera,
            |i| frame.instances[i as usize].bounds,
            records,
        )
    })
}

/// The splat of widened instance `i`.
fn splat_of(scene: &Scene, frame: &Frame, i: u32) -> Splat {
    let inst = &frame.instances[i as usize];
    let origin: Vec3 = inst.grid_from_world.translation.into();
    let linear = glam::Mat3::from(inst.grid_from_world.matrix3);
    let centre = Vec3::splat(0.5 * inst.n as f32);
    let to_eye = (origin - centre).normalize_or_zero();
    let (peak, colour) = match &inst.texture {
        Some(texture) => {
            let mut weights = Vec::new();
            texture.facing(to_eye, &mut weights);
            let sample =
                texture.lookup(centre, to_eye, &weights, inst.to_light, &scene.desc.shading);
            let rho = sample.density() * inst.density_scale;
            let shadow = *inst.shadow.get_or_init(|| {
                shadow_transmittance(
                    scene,
                    frame,
                    (i, 0.0),
                    inst.bounds.center(),
                    &mut Vec::new(),
                )
            });
            let e = emitted(
                scene,
                inst,
                &sample,
                centre,
                to_eye,
                shadow * inst.self_light,
            );
            let colour = if rho > 0.0 { e / rho } else { Vec3::ZERO };
            (rho * inst.fine_per_voxel, colour)
        }
        None => (0.0, Vec3::ZERO),
    };
    Splat {
        linear,
        origin,
        peak,
        colour,
        instance: i,
        level: inst.level,
        depth: inst.distance,
    }
}

/// For a widened flake at its one-voxel level whose blur is sampled, its splat and
/// how the hit's ray (its grid-space line: this sample's lens point and time)
/// crosses it: the hat's exact line integral, the same reconstruction as a splat,
/// so that sampling a blob's blur and drawing it in closed form differ by the blur
/// alone. `None` for every other flake, or if the ray misses the hat.
fn sampled_blob(scene: &Scene, frame: &Frame, h: &Hit) -> Option<(Splat, Crossing)> {
    let inst = &frame.instances[h.instance as usize];
    if !(inst.blur > 0.0 && inst.widened_blob()) {
        return None;
    }
    let d = h.grid.dir;
    let (integral, t_in, t_out) =
        crate::texture::blob::line_integral_span(h.grid.origin, d, 0.0, f32::INFINITY);
    let splat = splat_of(scene, frame, h.instance);
    let depth = splat.peak * d.length() * integral;
    (depth > 0.0).then_some((splat, Crossing { depth, t_in, t_out }))
}

/// Walks the BVH once for a pixel of a frame with sampled blur, along its pinhole
/// `ray`: keeps the flakes whose bounds it crosses, of which every sample of the
/// pixel meets its own (a sampled flake's bound reaches as far as its lens rays,
/// and flakes drawn still are met by the pinhole ray), and returns the largest
/// relative blur ([`Instance::blur`]) among the sampled flakes whose path passes
/// within reach of the ray (0 if none), which sets the pixel's sample count
/// (`crate::blur::count_for`). A sampled flake out of reach is met by no sample
/// and is dropped. [`unprime`] after the pixel.
pub fn prime(frame: &Frame, ray: &Ray, scratch: &mut Scratch) -> f32 {
    scratch.candidates.clear();
    let candidates = &mut scratch.candidates;
    let mut most = 0.0f32;
    frame.bvh.candidates(ray, f32::INFINITY, |i| {
        let inst = &frame.instances[i as usize];
        if inst.blur == 0.0 {
            candidates.push(i);
        } else if meets_swept(inst, ray) {
            candidates.push(i);
            most = most.max(inst.blur);
        }
    });
    scratch.candidates_ray = Some((ray.origin, ray.dir));
    most
}

/// With [`prime`], for a pixel that takes several samples: the splats its pinhole
/// `ray` crosses (nearest first), which every sample crosses along that ray, found
/// once for all of them.
pub fn prime_splats(scene: &Scene, frame: &Frame, ray: &Ray, scratch: &mut Scratch) {
    let dir = ray.dir;
    let set = splats(scene, frame);
    let gamma = scene.desc.shading.gamma;
    scratch.crossings.clear();
    for &k in set.along(&scene.camera, dir) {
        if let Some(c) = set.splats[k as usize].cross(dir, f32::INFINITY) {
            let x = gamma * c.depth;
            scratch.crossings.push(Primed {
                splat: k,
                crossing: c,
                over: one_minus_exp_over(x),
                transmittance: (-x).exp(),
            });
        }
    }
    scratch.crossings_dir = Some(dir);
}

/// Forgets what [`prime`] and [`prime_splats`] found.
pub fn unprime(scratch: &mut Scratch) {
    scratch.crossings.clear();
    scratch.crossings_dir = None;
    scratch.candidates.clear();
    scratch.candidates_ray = None;
}

/// The splats of one camera ray's tile, nearest first, and the next one the ray
/// meets.
struct SplatCursor<'a> {
    list: &'a [u32],
    /// Or the crossings found once for the pixel ([`prime`]).
    primed: &'a [Primed],
    /// The pixel's pinhole direction, along which the splats are crossed.
    dir: Vec3,
    next: usize,
    pending: Option<(u32, Crossing)>,
}

impl SplatCursor<'_> {
    /// Where the next splat the ray meets starts along it.
    #[inline]
    fn peek(&mut self, set: &SplatSet) -> Option<f32> {
        if !self.primed.is_empty() {
            if self.pending.is_none() && self.next < self.primed.len() {
                let p = self.primed[self.next];
                self.pending = Some((p.splat, p.crossing));
                self.next += 1;
            }
            return self.pending.map(|(_, c)| c.t_in);
        }
        while self.pending.is_none() && self.next < self.list.len() {
            let k = self.list[self.next];
            self.next += 1;
            if let Some(c) = set.splats[k as usize].cross(self.dir, f32::INFINITY) {
                self.pending = Some((k, c));
            }
        }
        self.pending.map(|(_, c)| c.t_in)
    }

    /// That splat, taken off the list ([`SplatCursor::peek`] found one).
    fn take(&mut self) -> (u32, Crossing) {
        self.pending.take().expect("peeked")
    }
}

/// Composites splat `s`, crossed as `c`, onto the ray: density integral `D`, light
/// `colour D (1 - exp(-gamma D)) / (gamma D)` through the transmittance so far, the
/// exact integral of a medium whose emission is proportional to its density.
fn composite_splat(cx: RayContext, s: &Splat, c: Crossing, acc: &mut Gathered) {
    composite_splat_with(cx, s, c, None, acc);
}

/// [`composite_splat`], with `(1 - exp(-x)) / x` and `exp(-x)` given when worked
/// out already ([`prime`]): the same numbers.
fn composite_splat_with(
    cx: RayContext,
    s: &Splat,
    c: Crossing,
    done: Option<(f32, f32)>,
    acc: &mut Gathered,
) {
    let gamma = cx.scene.desc.shading.gamma;
    let colour = match cx.emit {
        Emit::Shaded => s.colour,
        Emit::Level => level_colour(s.level),
    };
    let x = gamma * c.depth;
    let (over, transmittance) = done.unwrap_or_else(|| (one_minus_exp_over(x), (-x).exp()));
    let before = acc.transmittance;
    acc.radiance += colour * (c.depth * before * over);
    acc.transmittance *= transmittance;
    if cx.track {
        let cover = before - acc.transmittance;
        if cover > acc.best.0 {
            acc.best = (cover, s.level as i32);
        }
    }
    if before > 0.5 && acc.transmittance <= 0.5 && x > 0.0 {
        let f = ((2.0 * before).ln() / x).clamp(0.0, 1.0);
        acc.depth = c.t_in + f * (c.t_out - c.t_in);
    }
}

/// `exp(-gamma * sum rho)` from the world point `world` toward the light through every
/// flake but `instance` and its twin (1 when `light.shadows` is off). It is evaluated once per flake
/// per camera ray, at the first sample where the ray meets the flake's density: the
/// shadow another flake casts varies over millimetres, a pixel's footprint on the
/// flake, not along the few voxels the ray crosses inside it.
fn shadow_transmittance(
    scene: &Scene,
    frame: &Frame,
    (instance, shift): (u32, f32),
    world: Vec3,
    shadow_hits: &mut Vec<Hit>,
) -> f32 {
    let exclude = match frame.instances[instance as usize].twin {
        Some(twin) => [instance, twin],
        None => [instance, instance],
    };
    let widened = frame.instances[instance as usize].blow_up > 1.0;
    shadow_through(scene, frame, (exclude, widened, shift), world, shadow_hits)
}

/// [`shadow_transmittance`] from `world` through every flake but those of
/// `exclude`, for a sample of a flake drawn `widened` or not, at `shift` of the
/// shutter (1 when `light.shadows` is off).
fn shadow_through(
    scene: &Scene,
    frame: &Frame,
    (exclude, widened, shift): ([u32; 2], bool, f32),
    world: Vec3,
    shadow_hits: &mut Vec<Hit>,
) -> f32 {
    let gamma = scene.desc.shading.gamma;
    if gamma == 0.0 || !scene.desc.light.shadows {
        return 1.0;
    }
    let ray = Ray::new(world, scene.to_light);
    // With the shadow grid (src/shadow.rs): the widened flakes from the grid, and
    // for a widened sample the marched ones too; the rest marched as below.
    let (t_max, mut depth) = match &frame.shadow_grid {
        Some(grid) => {
            let (split, beyond) = grid.beyond(world, widened);
            (split, beyond / gamma)
        }
        None => (f32::INFINITY, 0.0),
    };
    if gamma * depth > 30.0 {
        return 0.0;
    }
    let bvh = frame.shadow_bvh.as_ref().unwrap_or(&frame.bvh);
    collect_hits(frame, bvh, (&ray, shift), t_max, &exclude, shadow_hits);
    for h in shadow_hits.iter() {
        let other = &frame.instances[h.instance as usize];
        if frame.shadow_grid.is_some() && other.blow_up > 1.0 {
            // In the grid (without splats the camera's BVH still holds them).
            continue;
        }
        let d = h.grid.dir;
        let speed = d.length();
        let len = (h.t_out - h.t_in) * speed;
        depth += march_depth(
            other,
            h.grid.at(h.t_in),
            d / speed,
            len,
            other.density_scale,
        );
        if gamma * depth > 30.0 {
            return 0.0;
        }
    }
    (-gamma * depth).exp()
}

/// Whether the line of `ray` passes within reach of a sampled flake's path over the
/// shutter: the segment of its sweep about its bound's centre, the reach being the
/// radius of its bound less the sweep (its still bound, bend and lens blur). Tighter
/// than its box for a slanted streak.
fn meets_swept(inst: &Instance, ray: &Ray) -> bool {
    let half = 0.5 * (inst.bounds.max - inst.bounds.min);
    let reach = (half - 0.5 * inst.sweep.abs()).max(Vec3::ZERO).length();
    let c = inst.bounds.center() - ray.origin;
    let d = ray.dir;
    let w = c - d * c.dot(d);
    let u = inst.sweep - d * inst.sweep.dot(d);
    let uu = u.length_squared();
    let s = if uu > 0.0 {
        (-w.dot(u) / uu).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    (w + u * s).length_squared() <= reach * reach
}

/// The transmittance `exp(-gamma sum rho)` from the camera along `ray` (a camera
/// ray: from the camera, unit direction, so `t` is the distance, as the far medium
/// reads it) to parameter `t` through every flake of `frame` and the far medium: each flake's density sampled at the middle of
/// one-voxel steps from its entry (the steps do not depend on `t`; the last one
/// counts the part before `t`), so it is non-increasing in `t` by construction. For
/// the property tests and tools; the renderer's march composites as it goes.
pub fn transmittance_to(scene: &Scene, frame: &Frame, ray: &Ray, t: f32) -> f32 {
    let gamma = scene.desc.shading.gamma;
    let mut hits = Vec::new();
    collect_hits(frame, &frame.bvh, (ray, 0.0), f32::INFINITY, &[], &mut hits);
    let mut weights = Vec::new();
    let mut depth = 0.0f32;
    for h in &hits {
        let inst = &frame.instances[h.instance as usize];
        let Some(texture) = &inst.texture else {
            continue;
        };
        let d = h.grid.dir;
        let speed = d.length();
        let dir = d / speed;
        texture.facing(-dir, &mut weights);
        let total = (h.t_out - h.t_in) * speed;
        let limit = ((t.min(h.t_out) - h.t_in) * speed).min(total);
        let start = h.grid.at(h.t_in);
        let steps = (total.ceil() as u32).clamp(1, 4096);
        for k in 0..steps {
            let part = (limit - k as f32).clamp(0.0, 1.0);
            if part <= 0.0 {
                break;
            }
            let p = start + dir * (k as f32 + 0.5);
            if texture.maybe_occupied(p) {
                depth += texture.density(p, -dir, &weights)
                    * part
                    * inst.fine_per_voxel
                    * inst.density_scale;
            }
        }
    }
    // The splatted flakes (which the BVH no longer holds), in closed form.
    for s in &splats(scene, frame).splats {
        let inst = &frame.instances[s.instance as usize];
        let o = inst.grid_from_world.transform_point3(ray.origin);
        let d = s.linear * ray.dir;
        let (integral, _, _) = crate::texture::blob::line_integral_span(o, d, 0.0, t);
        depth += s.peak * d.length() * integral;
    }
    // And the far medium's optical depth up to t.
    let medium = scene
        .medium
        .as_ref()
        .filter(|_| frame.far_medium)
        .map_or(0.0, |m| {
            let s = if t.is_finite() { t } else { m.far() };
            m.sigma * m.at(s) as f32
        });
    (-gamma * depth - medium).exp()
}

/// Summed `rho * length` (finest-voxel edges) from `g` to the grid's exit along `dir`,
/// through the flake at its true size (a widened flake's light is attenuated as
/// inside the flake it stands for, so its widening factor is left out).
fn self_depth(inst: &Instance, g: Vec3, dir: Vec3) -> f32 {
    let n = inst.n as f32;
    let exit = crate::math::Bounds::new(Vec3::ZERO, Vec3::splat(n))
        .intersect(&Ray::new(g, dir), 0.0, f32::INFINITY)
        .map_or(0.0, |(_, t1)| t1);
    march_depth(inst, g, dir, exit, inst.density_scale / inst.widening)
}

/// Midpoint-rule `sum rho * length` in finest-voxel edges along a grid-space segment of
/// `len` voxels from `start` along the unit `dir`, one voxel per step, the density
/// multiplied by `scale`.
fn march_depth(inst: &Instance, start: Vec3, dir: Vec3, len: f32, scale: f32) -> f32 {
    if len <= 0.0 {
        return 0.0;
    }
    let steps = (len.ceil() as u32).clamp(1, 4096);
    let dt = len / steps as f32;
    let Some(texture) = &inst.texture else {
        return 0.0;
    };
    let mut sum = 0.0;
    inst.with_light_facing(|weights| {
        for s in 0..steps {
            let p = start + dir * ((s as f32 + 0.5) * dt);
            if texture.maybe_occupied(p) {
                sum += texture.density(p, dir, weights);
            }
        }
    });
    sum * dt * inst.fine_per_voxel * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_integral_is_finite_and_exact_at_the_limits() {
        assert_eq!(one_minus_exp_over(0.0), 1.0);
        assert!((one_minus_exp_over(1.0) - (1.0 - (-1.0f32).exp())).abs() < 1e-6);
        assert!(one_minus_exp_over(1e30).is_finite());
        assert!((one_minus_exp_over(1e-5) - 1.0).abs() < 1e-5);
    }
}
