//! The geometry reference renderer: the flakes' triangles ray-traced and shaded with
//! the terms of equations (17) and (20) of docs/method.md (§3 and §5) applied to
//! the surface itself, both sides. It is the truth the 3D textures are measured against.
//!
//! # Tracing
//! A camera ray takes its candidates from the per-frame BVH over flake bounds
//! (`frame.bvh`), nearest bound first; each candidate's ray enters the prototype's own
//! triangle BVH ([`crate::scene::PrototypeGeometry`], built once per prototype, by
//! `render::render_frame` before a frame's pixels when first in view) in flake
//! space (mm), starting at the bound's entry point so that a flake far from the camera
//! keeps its precision. The nearest triangle hit over all candidates wins (ties: the
//! lower instance id). Flakes are drawn at their true size: the pixel-sized blow-up
//! of far flakes is a texture-renderer device and does not apply.
//!
//! # Fading at the ends of the range
//! The texture renderer fades a flake in over `[near, 1.5 near]` and out over the
//! last tenth of `[near, far]` by scaling its density (`Scene::fade`). Here a flake
//! of fade `f < 1` is present for a camera sample with probability `f` (stochastic
//! transparency, stratified over the pixel's samples, see `present`), so over a
//! pixel's samples it covers `f` of what it would cover whole.
//! The shadow and sky rays of a sample see the same flakes as its camera ray. For
//! this renderer an instance's `density_scale` is its fade alone (no calibration,
//! widening or blending applies), 1 for placed objects.
//!
//! # Shading (per unit projected area, as (20))
//! At a hit the side facing the eye is seen: `N_s = N` (front, the material's front
//! colour) if `to_eye . N >= 0`, else `N_s = -N` (back colour). With `Kd` that side's
//! colour, `cos theta = max(0, to_light . N_s)` and `alpha` the angle between the eye
//! and the light mirrored about `N_s` ([`add_side`]'s convention):
//!
//! `L = albedo * ( I (Kd (C_i + C_d cos theta) + Ks cos^n alpha) + I_a C_d Kd )`
//!
//! which is what (20) gives a voxel per unit of projected area, so a pixel fully
//! covered by an opaque plate matches the texture's emission of that plate up to the
//! opacity `gamma` gives it. Surfaces are opaque: `[shading] gamma` plays no part.
//!
//! # Shadows
//! `I` is `[light] intensity` if the shadow ray from the hit toward the light is free,
//! else 0. The flake's own triangles always shadow it (self-shadowing, as the volume
//! integrator always self-shadows); with `[light] shadows = true` every other flake's
//! triangles do too. The triangle hit never shadows itself, so light reaching a side
//! from behind still feeds its isotropic term `C_i`, as in (17).
//!
//! # Sky visibility
//! With `[light] ambient_occlusion = true` the ambient term is multiplied by the share
//! of `[light] occlusion_rays` cosine-distributed rays about `N_s` that leave the hit
//! free (the flake's own triangles always, the others' with `shadows`; see
//! `sky_visibility`), which is what a constant sky of radiance `I_a` gives a
//! diffuse surface of reflectance `C_d Kd`. Off (the default), the ambient is never
//! occluded, as in (17).
//!
//! # Background and views
//! Rays that hit nothing see the sky gradient, as in the volume integrator. With
//! `[output] view = "level"` a hit shows its flake's level colour over black.
//!
//! TOML read (via `config`): `[render]`, `[shading]`, `[light]`, `[sky]`.

use glam::Vec3;
use rand::Rng;

use super::{level_colour, PixelSample, RaySample};
use crate::math::{rng, Ray, Stream};
use crate::scene::{Frame, Instance, Scene};
use crate::texture::aniso::{add_side, AnisoSample};

/// Per-thread buffers reused across rays.
#[derive(Default)]
pub struct Scratch {
    candidates: Vec<(f32, f32, u32)>,
    shadow: Vec<u32>,
}

/// Where a camera ray first meets a triangle.
#[derive(Debug, Clone, Copy)]
struct SurfaceHit {
    instance: u32,
    triangle: u32,
    /// World ray parameter (metres from the camera along the unit ray).
    t: f32,
    /// The flake's pose at the sample's time ([`Scene::pose_at`]): world to flake
    /// space, and the light's direction in flake space.
    pose: (glam::Affine3A, Vec3),
}

/// Instance `i`'s pose for camera sample `at` (the frame's without one).
fn pose(scene: &Scene, frame: &Frame, i: u32, at: Option<PixelSample>) -> (glam::Affine3A, Vec3) {
    let inst = &frame.instances[i as usize];
    scene.pose_at(inst, frame.index, at.map_or(0.0, |a| a.shift))
}

/// What a camera ray (unit direction, camera-relative) brings back: the nearest
/// triangle's shaded light (opaque: transmittance 0, depth its distance, level its
/// flake's), or nothing before the sky. `level_view` colours a hit by its flake's
/// level of detail over black.
pub fn sample(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    at: PixelSample,
    level_view: bool,
    scratch: &mut Scratch,
) -> RaySample {
    let background = if level_view {
        Vec3::ZERO
    } else {
        let sky = &scene.desc.sky;
        sky.top.lerp(sky.bottom, scene.camera.screen_v(ray.dir))
    };
    let Some(hit) = nearest_hit(scene, frame, ray, Some(at), &mut scratch.candidates) else {
        return RaySample {
            light: Vec3::ZERO,
            transmittance: 1.0,
            background,
            depth: f32::INFINITY,
            level: -1,
        };
    };
    let inst = &frame.instances[hit.instance as usize];
    let light = if level_view {
        level_colour(inst.level)
    } else {
        shade(scene, frame, ray, hit, Some(at), &mut scratch.shadow)
    };
    // An opaque surface: nothing behind it is seen.
    RaySample {
        light,
        transmittance: 0.0,
        background,
        depth: hit.t,
        level: inst.level as i32,
    }
}

/// The index in `frame.instances` of the flake whose triangles `ray` meets first, if
/// any (the study's level buckets: which flake a pixel shows).
pub fn first_hit(scene: &Scene, frame: &Frame, ray: &Ray, scratch: &mut Scratch) -> Option<u32> {
    nearest_hit(scene, frame, ray, None, &mut scratch.candidates).map(|h| h.instance)
}

/// Whether `inst` is present for the camera sample `at` ([module notes](self)):
/// always at fade 1 or without a sample (`None`: every flake, as
/// [`first_hit`] asks); else for sample `i` of its pixel when `frac(u + i phi) < f`,
/// `u` hashed from the pixel's key and the flake's id and `phi` the golden ratio, so
/// that over a pixel's `n` samples it is present in `f n` of them to within a
/// sample or two, in an order unrelated to the samples' strata.
fn present(inst: &Instance, at: Option<PixelSample>) -> bool {
    let fade = inst.density_scale;
    let Some(at) = at else {
        return true;
    };
    if fade >= 1.0 {
        return true;
    }
    let h = crate::math::mix_seed(&[at.key, inst.flake as u64]);
    let u = (h >> 40) as f64 * (1.0 / (1u64 << 24) as f64);
    const GOLDEN: f64 = 0.618_033_988_749_894_8;
    ((u + at.index as f64 * GOLDEN).fract() as f32) < fade
}

/// The nearest triangle hit over every flake whose bound the ray crosses.
fn nearest_hit(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    at: Option<PixelSample>,
    candidates: &mut Vec<(f32, f32, u32)>,
) -> Option<SurfaceHit> {
    // Step 1: the flake bounds the ray crosses, nearest entry first, of the flakes
    // present for this sample.
    candidates.clear();
    frame.bvh.candidates(ray, f32::INFINITY, |i| {
        let inst = &frame.instances[i as usize];
        if let Some((t0, t1)) = inst.bounds.intersect(ray, 0.0, f32::INFINITY) {
            if present(inst, at) {
                candidates.push((t0, t1, i));
            }
        }
    });
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
    // Step 2: each flake's triangles in flake space, until the next bound starts
    // beyond the nearest hit found.
    let mut best: Option<SurfaceHit> = None;
    for &(t0, t1, i) in candidates.iter() {
        let t_best = best.map_or(f32::INFINITY, |b| b.t);
        if t0 > t_best {
            break;
        }
        let inst = &frame.instances[i as usize];
        let geo = scene.geometry(inst.prototype);
        let (flake_from_world, to_light) = pose(scene, frame, i, at);
        let o = flake_from_world.transform_point3(ray.at(t0));
        let d = flake_from_world.transform_vector3(ray.dir);
        let end = t1.min(t_best) - t0;
        if let Some((t, tri)) = geo.bvh.closest(o, d, (0.0, end), None) {
            let t = t0 + t;
            if best.is_none_or(|b| t < b.t) {
                best = Some(SurfaceHit {
                    instance: i,
                    triangle: tri,
                    t,
                    pose: (flake_from_world, to_light),
                });
            }
        }
    }
    best
}

/// The radiance leaving the side of the hit triangle that faces the eye.
fn shade(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    hit: SurfaceHit,
    at: Option<PixelSample>,
    shadow: &mut Vec<u32>,
) -> Vec3 {
    let shading = &scene.desc.shading;
    let light = &scene.desc.light;
    let inst = &frame.instances[hit.instance as usize];
    let geo = scene.geometry(inst.prototype);
    // Step 1: the side seen, in flake space (`inst.to_light` is flake-space too: the
    // grid's axes are the flake's, uniformly scaled).
    let normal = geo.normals[hit.triangle as usize];
    let (flake_from_world, to_light) = hit.pose;
    let to_eye = -flake_from_world.transform_vector3(ray.dir).normalize();
    let (front, back) = geo.sides.of(geo.polygon[hit.triangle as usize]);
    let (n_s, side) = if to_eye.dot(normal) >= 0.0 {
        (normal, front)
    } else {
        (-normal, back)
    };
    let side = &geo.sides.sides[side as usize];
    let cos_beta = to_eye.dot(n_s);
    let cos_theta = to_light.dot(n_s);
    // Step 2: the light reaching the point, and the sky it sees.
    let lit = if light.intensity > 0.0 && !in_shadow(scene, frame, ray, hit, at, shadow) {
        light.intensity
    } else {
        0.0
    };
    let ambient = if light.ambient_occlusion && light.ambient > 0.0 {
        light.ambient * sky_visibility(scene, frame, ray, hit, n_s, at, shadow)
    } else {
        light.ambient
    };
    // Step 3: (20)'s terms for one side of unit projected area.
    let mut sample = AnisoSample::default();
    add_side(
        &mut sample,
        1.0,
        cos_beta,
        cos_theta,
        to_eye.dot(to_light),
        side,
        shading,
    );
    sample.emission(lit, ambient) * shading.albedo
}

/// The share of `light.occlusion_rays` cosine-distributed rays about the seen side's
/// normal `n_s` (flake space) that leave the hit without meeting a triangle: the
/// flake's own always, every other flake's with `light.shadows`. The rays are
/// stratified in `cos^2 theta` and spread in azimuth by the golden angle, the whole
/// set shifted by two draws from the stream keyed by (frame, instance, triangle,
/// hit distance), so a hit's visibility does not depend on threads.
fn sky_visibility(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    hit: SurfaceHit,
    n_s: Vec3,
    at: Option<PixelSample>,
    shadow: &mut Vec<u32>,
) -> f32 {
    let inst = &frame.instances[hit.instance as usize];
    let geo = scene.geometry(inst.prototype);
    let world = ray.at(hit.t);
    let p = hit.pose.0.transform_point3(world);
    let eps = 1e-5 * scene.prototypes[inst.prototype as usize].size_mm.max(1e-3);
    let world_from_flake = hit.pose.0.inverse();
    let (t, b) = crate::math::basis(n_s);
    let n = scene.desc.light.occlusion_rays.max(1);
    let mut r = rng(
        scene.desc.seed,
        Stream::Occlusion,
        &[
            frame.index as u64,
            hit.instance as u64,
            hit.triangle as u64,
            hit.t.to_bits() as u64,
        ],
    );
    let (s0, s1): (f32, f32) = (r.random(), r.random());
    const GOLDEN: f32 = 0.618_034;
    let mut open = 0u32;
    for i in 0..n {
        let u = ((i as f32 + s0) / n as f32).min(1.0);
        let v = (i as f32 * GOLDEN + s1).fract();
        let (sin_phi, cos_phi) = (std::f32::consts::TAU * v).sin_cos();
        let radial = u.sqrt();
        let d =
            (n_s * (1.0 - u).max(0.0).sqrt() + (t * cos_phi + b * sin_phi) * radial).normalize();
        if geo
            .bvh
            .occluded(p, d, (eps, f32::INFINITY), Some(hit.triangle))
        {
            continue;
        }
        if scene.desc.light.shadows {
            let dir = world_from_flake.transform_vector3(d).normalize();
            let sray = Ray::new(world, dir);
            if blocked_by_others(scene, frame, &sray, hit.instance, at, shadow) {
                continue;
            }
        }
        open += 1;
    }
    open as f32 / n as f32
}

/// Whether the light is blocked from the hit: by the flake's own other triangles
/// always, by other flakes' triangles with `light.shadows`.
fn in_shadow(
    scene: &Scene,
    frame: &Frame,
    ray: &Ray,
    hit: SurfaceHit,
    at: Option<PixelSample>,
    shadow: &mut Vec<u32>,
) -> bool {
    let inst = &frame.instances[hit.instance as usize];
    let geo = scene.geometry(inst.prototype);
    // Step 1: the flake itself, from the hit point in flake space (mm).
    let world = ray.at(hit.t);
    let p = hit.pose.0.transform_point3(world);
    let eps = 1e-5 * scene.prototypes[inst.prototype as usize].size_mm.max(1e-3);
    if geo
        .bvh
        .occluded(p, hit.pose.1, (eps, f32::INFINITY), Some(hit.triangle))
    {
        return true;
    }
    if !scene.desc.light.shadows {
        return false;
    }
    // Step 2: every other flake whose bound the shadow ray crosses.
    blocked_by_others(
        scene,
        frame,
        &Ray::new(world, scene.to_light),
        hit.instance,
        at,
        shadow,
    )
}

/// Whether `sray` (camera-relative world, unit direction) meets a triangle of a flake
/// other than `instance` that is present for the camera sample `at`.
fn blocked_by_others(
    scene: &Scene,
    frame: &Frame,
    sray: &Ray,
    instance: u32,
    at: Option<PixelSample>,
    shadow: &mut Vec<u32>,
) -> bool {
    shadow.clear();
    frame.bvh.candidates(sray, f32::INFINITY, |j| {
        if j != instance {
            shadow.push(j);
        }
    });
    shadow.sort_unstable();
    shadow.iter().any(|&j| {
        let other = &frame.instances[j as usize];
        if !present(other, at) {
            return false;
        }
        let Some((t0, t1)) = other.bounds.intersect(sray, 0.0, f32::INFINITY) else {
            return false;
        };
        let (flake_from_world, _) = pose(scene, frame, j, at);
        let o = flake_from_world.transform_point3(sray.at(t0));
        let d = flake_from_world.transform_vector3(sray.dir);
        scene
            .geometry(other.prototype)
            .bvh
            .occluded(o, d, (0.0, t1 - t0), None)
    })
}

/// The `spp` sample positions in pixel `(x, y)` of frame `frame`, as offsets in
/// `[0, 1)^2` from the pixel's top-left corner (a box filter over the pixel):
/// - 1 sample: the pixel centre (as the volume renderer);
/// - `spp = m^2`: one jittered sample in each cell of an `m x m` grid;
/// - otherwise: N-rooks, sample `s` jittered in column `s` and in row `perm(s)` of an
///   `spp x spp` grid, `perm` a random permutation.
///
/// Jitter and permutation come from the stream keyed by `(seed, frame, x, y)`, one
/// draw per sample in order (docs/architecture.md, "Determinism"), so a pixel's samples do not
/// depend on threads or on the other frames rendered.
pub fn sample_offsets(
    seed: u64,
    frame: u32,
    (x, y): (u32, u32),
    spp: u32,
    out: &mut Vec<(f32, f32)>,
) {
    out.clear();
    if spp <= 1 {
        out.push((0.5, 0.5));
        return;
    }
    let mut r = rng(seed, Stream::Sample, &[frame as u64, x as u64, y as u64]);
    let m = (spp as f64).sqrt().round() as u32;
    if m * m == spp {
        let cell = 1.0 / m as f32;
        for j in 0..m {
            for i in 0..m {
                let (u, v): (f32, f32) = (r.random(), r.random());
                out.push(((i as f32 + u) * cell, (j as f32 + v) * cell));
            }
        }
        return;
    }
    let cell = 1.0 / spp as f32;
    let mut rows: Vec<u32> = (0..spp).collect();
    for s in (1..spp as usize).rev() {
        let k = r.random_range(0..=s);
        rows.swap(s, k);
    }
    for (s, &row) in rows.iter().enumerate() {
        let (u, v): (f32, f32) = (r.random(), r.random());
        out.push(((s as f32 + u) * cell, (row as f32 + v) * cell));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_stratified_in_the_pixel_and_repeatable() {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for spp in [1, 2, 3, 4, 7, 16, 64] {
            sample_offsets(5, 3, (10, 20), spp, &mut a);
            sample_offsets(5, 3, (10, 20), spp, &mut b);
            assert_eq!(a, b);
            assert_eq!(a.len(), spp as usize);
            assert!(a
                .iter()
                .all(|&(u, v)| (0.0..1.0).contains(&u) && (0.0..1.0).contains(&v)));
            // Every column of the stratification holds exactly one sample.
            let m = if spp == 1 {
                1
            } else if spp.isqrt().pow(2) == spp {
                spp.isqrt()
            } else {
                spp
            };
            let mut columns = vec![0; m as usize];
            for &(u, _) in &a {
                columns[(u * m as f32) as usize] += 1;
            }
            let per = spp / m;
            assert!(columns.iter().all(|&c| c == per), "spp {spp}: {columns:?}");
        }
        sample_offsets(5, 4, (10, 20), 16, &mut b);
        sample_offsets(5, 3, (10, 20), 16, &mut a);
        assert_ne!(a, b, "another frame draws other jitter");
    }
}
