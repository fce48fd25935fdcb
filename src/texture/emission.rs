//! `texture.calibration = "emission"` (docs/method.md §10, "Calibrated levels"): a
//! coarse level is matched to the finest one by two separate corrections, both found
//! from the renderer's own march of each level along the table's directions:
//!
//! - an EXTINCTION factor `c(e)` on the level's density (and so on its attenuation):
//!   along every eye direction `e`, the level's mean transmittance over its projection
//!   is the finest level's, `sum_rays (1 - T_l(c)) a_l = sum_rays (1 - T_0) a_0`;
//! - two EMISSION factors, applied after `c`: `E_d(e, l)` on the direct light reaching
//!   the level's samples and `E_a(e)` on the ambient light, so that the light the
//!   level sends toward `e` when lit from `l`, direct and ambient apart, is the finest
//!   level's: `E_d = L_0(e, l) / L_l(e, l)`, `E_a = A_0(e) / A_l(e)`.
//!
//! Each `L` and `A` is what the volume march (`src/integrator/volume.rs`) gathers: a
//! jittered grid of parallel rays along `-e` over the projection of the level's
//! occupied box, each entering the level's grid `[0, n]^3` and cut into
//! `ceil(len / texture.step)` equal steps whose midpoints are looked up and shaded
//! with the method's own [`Texture::lookup`] and [`Texture::shade`], composited as
//! the integrator composites, the light reaching a sample attenuated by the march
//! toward `l` through the level (one-voxel midpoint steps to the grid's exit, as
//! `self_depth`). Marching the renderer's steps matters: at `texture.step = 0.5` a
//! coarse level's smooth trilinear hat is integrated by steps locked to the grid's
//! faces, and its absorption came out up to 5 % above the line integral (level 6, one
//! edge-on view), which a continuous integral would not see.
//!
//! Directions: the extinction and ambient factors are tabulated at the cell centres of
//! a full-sphere octahedral square of [`EYE_SIDE`]` x `[`EYE_SIDE`] eye directions, the
//! direct factors at pairs of the cell centres of [`SIDE`]` x `[`SIDE`] squares of eye
//! and light directions (each pair's extinction solved at its own eye direction); read
//! bilinearly (clamped at the squares' edges), the direct factors quadrilinearly over
//! (eye, light).
//!
//! Every node is computed independently (rayon over the eye nodes, sequential sums
//! inside a node), so the tables are the same bytes whatever the thread count.

use glam::Vec3;

use super::octahedral::{nodes, taps};
use rayon::prelude::*;

use super::calibrate::solve;
use super::profile::{hash01, occupied_cells};
use super::Texture;
use crate::config::ShadingDesc;
use crate::math::{Bounds, Ray};

/// Cells per side of the octahedral square of eye directions of the extinction and
/// ambient factors (one march each).
pub const EYE_SIDE: usize = 12;

/// Cells per side of the squares of eye and of light directions of the direct-light
/// factors (a march toward each light from every pick of every eye direction).
pub const SIDE: usize = 5;

/// Samples per eye direction at which the direct light's dependence on the light
/// direction is evaluated (systematic resampling, see [`eye_row`]).
const PICKS: usize = 500;

/// Ray spacing at every level, in finest-voxel edges (jittered).
const SPACING: f32 = 2.0;
/// At least this many rays per side of the projected occupied box.
const MIN_RAYS: f32 = 24.0;

/// A level's emission calibration: per eye node of the [`EYE_SIDE`] square its
/// extinction and ambient factors, per (eye, light) pair of the [`SIDE`] squares its
/// direct-light factor (`e + SIDE^2 l`).
#[derive(Debug, Clone, PartialEq)]
pub struct EmissionTable {
    pub extinction: Vec<f32>,
    pub ambient: Vec<f32>,
    pub direct: Vec<f32>,
}

impl EmissionTable {
    /// The extinction factor for a flake seen from unit `to_eye`.
    pub fn extinction(&self, to_eye: Vec3) -> f32 {
        taps(EYE_SIDE, to_eye)
            .iter()
            .map(|&(n, w)| w * self.extinction[n])
            .sum()
    }

    /// The ambient emission factor seen from unit `to_eye`.
    pub fn ambient(&self, to_eye: Vec3) -> f32 {
        taps(EYE_SIDE, to_eye)
            .iter()
            .map(|&(n, w)| w * self.ambient[n])
            .sum()
    }

    /// The direct-light factor for unit `to_eye` and `to_light`.
    pub fn direct(&self, to_eye: Vec3, to_light: Vec3) -> f32 {
        let m = SIDE * SIDE;
        let mut out = 0.0;
        for (e, we) in taps(SIDE, to_eye) {
            for (l, wl) in taps(SIDE, to_light) {
                out += we * wl * self.direct[e + m * l];
            }
        }
        out
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        4 * (self.extinction.len() + self.ambient.len() + self.direct.len())
    }
}

/// What a level sends and absorbs along every node, at its extinction factors.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// `sum_rays (1 - T) a` per [`EYE_SIDE`] node (finest-voxel faces).
    pub absorbed: Vec<f64>,
    /// Ambient light sent toward each [`EYE_SIDE`] node per unit ambient intensity.
    pub ambient: Vec<f64>,
    /// The extinction factors used per [`EYE_SIDE`] node (1 at the finest level).
    pub extinction: Vec<f32>,
    /// `sum_rays (1 - T) a` per [`SIDE`] node.
    pub direct_absorbed: Vec<f64>,
    /// Direct light sent toward [`SIDE`] node `e` lit from node `l`, `e + SIDE^2 l`,
    /// per unit intensity, at the extinction solved for `e`.
    pub direct: Vec<f64>,
}

/// One sample of a ray: where, its optical depth at gamma 1 (finest edges), its
/// step's length in finest edges, and its ray.
struct Sample {
    p: Vec3,
    depth: f32,
    fine: f32,
    ray: u32,
}

/// The samples of the renderer-like march of `texture` along `view` (unit), over a
/// jittered grid of rays, ray by ray; and the area (finest faces) a ray stands for.
fn march_samples(
    texture: &Texture,
    fine_per_voxel: f32,
    view: Vec3,
    step: f32,
    bounds: (Vec3, Vec3),
    shading: &ShadingDesc,
) -> (Vec<Sample>, f32) {
    let (lo, hi) = bounds;
    let n = texture.resolution() as f32;
    let cube = Bounds::new(Vec3::ZERO, Vec3::splat(n));
    let (e1, e2) = view.any_orthonormal_pair();
    let centre = 0.5 * (lo + hi);
    let half = 0.5 * (hi - lo);
    let reach = |e: Vec3| half.x * e.x.abs() + half.y * e.y.abs() + half.z * e.z.abs();
    let (r1, r2) = (reach(e1), reach(e2));
    let h = (SPACING / fine_per_voxel)
        .min(2.0 * r1.max(r2) / MIN_RAYS)
        .max(1e-3);
    let (m1, m2) = ((2.0 * r1 / h).ceil() as u32, (2.0 * r2 / h).ceil() as u32);
    let to_eye = -view;
    let mut weights = Vec::new();
    texture.facing(to_eye, &mut weights);
    let mut samples = Vec::new();
    for b in 0..m2 {
        for a in 0..m1 {
            let ray = a + m1 * b;
            let u = -r1 + h * (a as f32 + hash01(ray, 21));
            let v = -r2 + h * (b as f32 + hash01(ray, 22));
            let origin = centre + e1 * u + e2 * v - view * (2.0 * n);
            let Some((t0, t1)) = cube.intersect(&Ray::new(origin, view), 0.0, f32::INFINITY) else {
                continue;
            };
            let len = t1 - t0;
            let steps = ((len / step).ceil() as u32).clamp(1, 1 << 20);
            let dt = len / steps as f32;
            for s in 0..steps {
                let p = origin + view * (t0 + (s as f32 + 0.5) * dt);
                if !texture.maybe_occupied(p) {
                    continue;
                }
                let rho = texture
                    .lookup(p, to_eye, &weights, to_eye, shading)
                    .density();
                if rho > 0.0 {
                    samples.push(Sample {
                        p,
                        depth: rho * dt * fine_per_voxel,
                        fine: dt * fine_per_voxel,
                        ray,
                    });
                }
            }
        }
    }
    let area = (h * fine_per_voxel).powi(2);
    (samples, area)
}

/// The depth (gamma 1, finest edges) from `p` toward unit `dir` to the grid's exit, as
/// the integrator's `self_depth` marches it (one-voxel midpoint steps).
fn depth_toward(texture: &Texture, p: Vec3, dir: Vec3, weights: &[(u32, f32)], f: f32) -> f32 {
    let n = texture.resolution() as f32;
    let exit = Bounds::new(Vec3::ZERO, Vec3::splat(n))
        .intersect(&Ray::new(p, dir), 0.0, f32::INFINITY)
        .map_or(0.0, |(_, t1)| t1);
    if exit <= 0.0 {
        return 0.0;
    }
    let steps = (exit.ceil() as u32).clamp(1, 4096);
    let dt = exit / steps as f32;
    let mut sum = 0.0;
    for s in 0..steps {
        let q = p + dir * ((s as f32 + 0.5) * dt);
        if texture.maybe_occupied(q) {
            sum += texture.density(q, dir, weights);
        }
    }
    sum * dt * f
}

/// What a level sends toward one eye direction, at its extinction factor `c`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `sum_rays (1 - T) a` (finest-voxel faces).
    pub absorbed: f64,
    /// Ambient light sent per unit ambient intensity.
    pub ambient: f64,
    /// Direct light sent per unit intensity, lit from each of the `lights`.
    pub direct: Vec<f64>,
    /// The extinction factor used.
    pub c: f32,
}

/// What `texture` (of `fine_per_voxel` finest edges per voxel, its occupied box
/// `bounds`) sends toward unit `to_eye`, lit from each of the unit `lights`: with
/// `target` what the finest level absorbs along it, the extinction factor is solved
/// to absorb as much (`None`: a factor of 1).
#[allow(clippy::too_many_arguments)]
pub fn eye_row(
    texture: &Texture,
    fine_per_voxel: f32,
    shading: &ShadingDesc,
    step: f32,
    bounds: (Vec3, Vec3),
    to_eye: Vec3,
    lights: &[Vec3],
    target: Option<f64>,
) -> Row {
    let gamma = shading.gamma;
    let albedo = shading.albedo;
    let light_weights: Vec<Vec<(u32, f32)>> = lights
        .iter()
        .map(|d| {
            let mut w = Vec::new();
            texture.facing(*d, &mut w);
            w
        })
        .collect();
    let view = -to_eye;
    let (samples, area) = march_samples(texture, fine_per_voxel, view, step, bounds, shading);
    // Per ray optical depth at gamma 1 (samples come ray by ray).
    let mut taus: Vec<f32> = Vec::new();
    let mut last = u32::MAX;
    for s in &samples {
        if s.ray != last {
            taus.push(0.0);
            last = s.ray;
        }
        *taus.last_mut().unwrap() += s.depth;
    }
    let c = match target {
        Some(t) => solve(&taus, area, gamma, t) as f64,
        None => 1.0,
    };
    let g = gamma as f64 * c;
    let absorbed: f64 = taus.iter().map(|&t| -(-g * t as f64).exp_m1()).sum::<f64>() * area as f64;
    let mut eye_weights = Vec::new();
    texture.facing(to_eye, &mut eye_weights);
    // Every sample's weight in the integrator (transmittance from the eye, the step's
    // integral, the density factor, the step, the ray's area), and its ambient light,
    // exactly.
    let mut ambient = 0.0f64;
    let mut picks: Vec<f64> = Vec::with_capacity(samples.len());
    let mut weight: Vec<f64> = Vec::with_capacity(samples.len());
    let mut transmittance = 1.0f64;
    let mut last = u32::MAX;
    for s in &samples {
        if s.ray != last {
            transmittance = 1.0;
            last = s.ray;
        }
        let x = g * s.depth as f64;
        let w = transmittance
            * crate::math::one_minus_exp_over(x as f32) as f64
            * c
            * s.fine as f64
            * area as f64;
        let base = texture.lookup(s.p, to_eye, &eye_weights, to_eye, shading);
        let amb = texture.shade(&base, to_eye, to_eye, 0.0, 1.0, shading);
        ambient += w * (albedo * amb).element_sum() as f64;
        let rho = base.density() as f64;
        weight.push(w);
        picks.push(w * rho);
        transmittance *= (-x).exp();
    }
    // The direct light: its dependence on the light (the method's shading and the
    // march toward the light) is evaluated at PICKS samples chosen by systematic
    // resampling in proportion to weight * density (in ray order, so spread over the
    // projection), each standing for `total / PICKS` of it.
    let total: f64 = picks.iter().sum();
    let mut direct = vec![0.0f64; lights.len()];
    if total > 0.0 {
        let per = total / PICKS as f64;
        let mut next = 0.5 * per;
        let mut cum = 0.0f64;
        for (k, s) in samples.iter().enumerate() {
            cum += picks[k];
            let mut count = 0u32;
            while next < cum && count < PICKS as u32 {
                count += 1;
                next += per;
            }
            if count == 0 {
                continue;
            }
            let rho = picks[k] / weight[k];
            let share = count as f64 * per / rho;
            for (l, to_light) in lights.iter().enumerate() {
                let sample = texture.lookup(s.p, to_eye, &eye_weights, *to_light, shading);
                let lit = texture.shade(&sample, *to_light, to_eye, 1.0, 0.0, shading);
                let d = depth_toward(texture, s.p, *to_light, &light_weights[l], fine_per_voxel);
                direct[l] += share * (albedo * lit).element_sum() as f64 * (-g * d as f64).exp();
            }
        }
    }
    Row {
        absorbed,
        ambient,
        direct,
        c: c as f32,
    }
}

/// The response of `texture` (of `fine_per_voxel` finest edges per voxel) along
/// every node: with `target` the finest level's, the extinction factor of each eye
/// node is solved to absorb what it absorbs (`None`: factors of 1).
pub fn response(
    texture: &Texture,
    fine_per_voxel: f32,
    shading: &ShadingDesc,
    step: f32,
    target: Option<&Response>,
) -> Response {
    let eyes = nodes(EYE_SIDE);
    let dirs = nodes(SIDE);
    let (k, m) = (eyes.len(), dirs.len());
    let Some(bounds) = occupied_cells(texture).1 else {
        return Response {
            absorbed: vec![0.0; k],
            ambient: vec![0.0; k],
            extinction: vec![1.0; k],
            direct_absorbed: vec![0.0; m],
            direct: vec![0.0; m * m],
        };
    };
    let row = |to_eye: Vec3, lights: &[Vec3], target: Option<f64>| {
        eye_row(
            texture,
            fine_per_voxel,
            shading,
            step,
            bounds,
            to_eye,
            lights,
            target,
        )
    };
    let eye_rows: Vec<Row> = (0..k)
        .into_par_iter()
        .map(|e| row(eyes[e], &[], target.map(|t| t.absorbed[e])))
        .collect();
    let direct_rows: Vec<Row> = (0..m)
        .into_par_iter()
        .map(|e| row(dirs[e], &dirs, target.map(|t| t.direct_absorbed[e])))
        .collect();
    let mut direct = vec![0.0; m * m];
    for (e, r) in direct_rows.iter().enumerate() {
        for (l, v) in r.direct.iter().enumerate() {
            direct[e + m * l] = *v;
        }
    }
    Response {
        absorbed: eye_rows.iter().map(|r| r.absorbed).collect(),
        ambient: eye_rows.iter().map(|r| r.ambient).collect(),
        extinction: eye_rows.iter().map(|r| r.c).collect(),
        direct_absorbed: direct_rows.iter().map(|r| r.absorbed).collect(),
        direct,
    }
}

/// The table of a coarse level's `response` against the finest level's.
pub fn table(fine: &Response, level: &Response) -> EmissionTable {
    let ratio = |a: f64, b: f64| {
        let r = a / b;
        if r.is_finite() && r > 0.0 {
            r.min(8.0) as f32
        } else {
            1.0
        }
    };
    EmissionTable {
        extinction: level.extinction.clone(),
        ambient: fine
            .ambient
            .iter()
            .zip(&level.ambient)
            .map(|(&a, &b)| ratio(a, b))
            .collect(),
        direct: fine
            .direct
            .iter()
            .zip(&level.direct)
            .map(|(&a, &b)| ratio(a, b))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taps_are_a_partition_of_unity_and_exact_at_the_nodes() {
        for side in [SIDE, EYE_SIDE] {
            for (n, d) in nodes(side).into_iter().enumerate() {
                let taps = taps(side, d);
                let sum: f32 = taps.iter().map(|t| t.1).sum();
                assert!((sum - 1.0).abs() < 1e-5, "side {side} node {n}: {sum}");
                let at: f32 = taps.iter().filter(|t| t.0 == n).map(|t| t.1).sum();
                assert!((at - 1.0).abs() < 1e-4, "side {side} node {n}: {taps:?}");
            }
            for v in [Vec3::X, -Vec3::Y, Vec3::new(0.3, -0.5, -0.8).normalize()] {
                let sum: f32 = taps(side, v).iter().map(|t| t.1).sum();
                assert!((sum - 1.0).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn a_table_reads_its_node_values_back() {
        let m = SIDE * SIDE;
        let t = EmissionTable {
            extinction: (0..EYE_SIDE * EYE_SIDE).map(|n| n as f32).collect(),
            ambient: vec![1.5; EYE_SIDE * EYE_SIDE],
            direct: (0..m * m).map(|n| n as f32).collect(),
        };
        for (n, d) in nodes(EYE_SIDE).into_iter().enumerate() {
            assert!((t.extinction(d) - n as f32).abs() < 1e-2);
            assert!((t.ambient(d) - 1.5).abs() < 1e-5);
        }
        let dirs = nodes(SIDE);
        for (e, de) in dirs.iter().enumerate() {
            for (l, dl) in dirs.iter().enumerate() {
                let want = (e + m * l) as f32;
                assert!((t.direct(*de, *dl) - want).abs() < 0.5, "{e} {l}");
            }
        }
    }
}
