//! Per-level calibration (docs/method.md §10, "Calibrated levels"): a coarse level
//! spreads a flake's mass over larger voxels, so that at a large `gamma` it absorbs
//! (and, emission being proportional to density, sends) more light than the finest
//! level: the exponential of an averaged density exceeds the average of the
//! exponentials. `texture.calibration = "coverage"` scales each coarse level's density
//! by a factor per view direction so that the level absorbs, over the flake's whole
//! projection, what the finest level absorbs along that direction:
//!
//! ```text
//! sum over rays of level l   (1 - exp(-c gamma tau_l)) a_l
//!     = sum over rays of level 0 (1 - exp(-gamma tau_0)) a_0        solved for c
//! ```
//!
//! `tau` is the optical depth of one ray at gamma 1 (finest-voxel edges), `a` the
//! image-plane area a ray stands for (finest-voxel faces). The rays of a direction
//! are a jittered square grid over the projection of the level's occupied box. `c`
//! is tabulated on a hemisphere of directions (an optical depth does not depend on
//! the sense in which a line is crossed), folded octahedrally onto a square grid and
//! read bilinearly, and computed once per prototype, level and scene (it depends on
//! `gamma`), when the level is built.
//!
//! The same mode also matches the self-shadowing. At the finest level a flake's thin
//! plates shade their own back layers; spread over a coarse level the same mass is
//! lit more evenly, so the light it reflects still grows with the level. For every
//! pair of directions toward the eye `e` and toward the light `l` (two full spheres
//! of [`FULL`]`^2` directions each), the emission-weighted mean self-transmittance
//!
//! ```text
//! R(e, l) = sum_p rho_e(p) T_e(p) T_l(p) / sum_p rho_e(p) T_e(p)
//! ```
//!
//! is summed over points `p` spread through the level's occupied cells (`rho_e` the
//! density along `e`, `T_d` the transmittance from `p` through the level toward `d`,
//! at the calibrated density). The direct light reaching a coarse level's samples is
//! multiplied by `R_0(e, l) / R_l(e, l)`, read quadrilinearly from the table.

use glam::{Vec2, Vec3};

use rayon::prelude::*;

use super::emission::{self, EmissionTable, Response};
use super::profile::{cell_corner, depth_toward, hash01, occupied_cells};
use super::{isotropic, Texture};
use crate::config::ShadingDesc;

/// Nodes per side of the direction table: `SIDE^2` directions on a hemisphere.
pub const SIDE: usize = 6;

/// Rays of at least this many per side of the projected box at a coarse level.
const MIN_RAYS: f32 = 24.0;

/// The direction of node `(i, j)` of the folded octahedral square `[-1, 1]^2`.
fn node_dir(i: usize, j: usize) -> Vec3 {
    let at = |k: usize| -1.0 + 2.0 * k as f32 / (SIDE - 1) as f32;
    dir_of(Vec2::new(at(i), at(j)))
}

/// Square coordinates `(u, w)` in `[-1, 1]^2` to a direction with `z >= 0`.
fn dir_of(q: Vec2) -> Vec3 {
    let (px, py) = (0.5 * (q.x + q.y), 0.5 * (q.x - q.y));
    Vec3::new(px, py, 1.0 - px.abs() - py.abs()).normalize()
}

/// A direction to square coordinates, folding `-v` onto `v` when `v.z < 0`.
fn square_of(v: Vec3) -> Vec2 {
    let v = if v.z < 0.0 { -v } else { v };
    let l1 = v.x.abs() + v.y.abs() + v.z.abs();
    if l1.is_nan() || l1 <= 0.0 {
        return Vec2::ZERO;
    }
    let (px, py) = (v.x / l1, v.y / l1);
    Vec2::new(px + py, px - py).clamp(Vec2::splat(-1.0), Vec2::splat(1.0))
}

/// Nodes per side of the full-sphere tables (toward the eye, toward the light).
pub const FULL: usize = 5;

/// Points spread through a level's occupied cells for the self-shadow table.
const POINTS: usize = 1000;

/// The full-sphere nodes: cell centres of an `FULL x FULL` square, row by row.
pub fn full_directions() -> Vec<Vec3> {
    super::octahedral::nodes(FULL)
}

/// Bilinear taps `(node, weight)` of a direction on the full-sphere square.
fn full_taps(v: Vec3) -> [(usize, f32); 4] {
    super::octahedral::taps(FULL, v)
}

/// Every node's direction, row by row (`j` slowest).
pub fn directions() -> Vec<Vec3> {
    (0..SIDE * SIDE)
        .map(|n| node_dir(n % SIDE, n / SIDE))
        .collect()
}

/// A level's density factors over the direction table, and its self-shadow factors.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// One factor per node of [`directions`].
    pub factors: Vec<f32>,
    /// `R_0 / R_l` per pair of [`full_directions`] nodes, `e + FULL^2 l`; empty: 1.
    pub light: Vec<f32>,
    /// `texture.calibration = "emission"`: the extinction and emission factors
    /// ([`super::emission`]), which then replace `factors` and `light`.
    pub emission: Option<EmissionTable>,
}

impl Calibration {
    /// The factor along the unit `dir` (flake space), bilinear between the nodes.
    pub fn factor(&self, dir: Vec3) -> f32 {
        if let Some(t) = &self.emission {
            // `dir` is the view, from the eye: the table is by direction to the eye.
            return t.extinction(-dir);
        }
        let q = (square_of(dir) + Vec2::ONE) * (0.5 * (SIDE - 1) as f32);
        let last = (SIDE - 1) as f32;
        let (x, y) = (q.x.clamp(0.0, last), q.y.clamp(0.0, last));
        let (i, j) = ((x as usize).min(SIDE - 2), (y as usize).min(SIDE - 2));
        let (tx, ty) = (x - i as f32, y - j as f32);
        let at = |i: usize, j: usize| self.factors[i + SIDE * j];
        (1.0 - ty) * ((1.0 - tx) * at(i, j) + tx * at(i + 1, j))
            + ty * ((1.0 - tx) * at(i, j + 1) + tx * at(i + 1, j + 1))
    }

    /// The factor on the direct light reaching the level's samples, for the unit
    /// directions `to_eye` and `to_light` (flake space).
    pub fn light_factor(&self, to_eye: Vec3, to_light: Vec3) -> f32 {
        if let Some(t) = &self.emission {
            return t.direct(to_eye, to_light);
        }
        if self.light.is_empty() {
            return 1.0;
        }
        let m = FULL * FULL;
        let mut out = 0.0;
        for (e, we) in full_taps(to_eye) {
            for (l, wl) in full_taps(to_light) {
                out += we * wl * self.light[e + m * l];
            }
        }
        out
    }

    /// The factor on the ambient light a level's samples send toward unit `to_eye`
    /// (flake space): 1 but with `"emission"`.
    pub fn ambient_factor(&self, to_eye: Vec3) -> f32 {
        self.emission.as_ref().map_or(1.0, |t| t.ambient(to_eye))
    }
}

/// Points spread through the occupied cells of `texture` (jittered, the same count
/// in every cell, about [`POINTS`] in all unless a cell would hold over 512), and
/// the number of occupied cells they stand for.
fn cell_points(texture: &Texture) -> (Vec<Vec3>, usize) {
    let n = texture.resolution();
    let (cells, _) = occupied_cells(texture);
    let mut cells: Vec<Vec3> = cells.into_iter().map(|c| cell_corner(c, n)).collect();
    if cells.is_empty() {
        return (Vec::new(), 0);
    }
    let occupied = cells.len();
    // More cells than points: every k-th cell (the cells are in grid order, so the
    // kept ones still spread through the whole flake).
    if cells.len() > POINTS {
        let k = cells.len().div_ceil(POINTS);
        cells = cells.into_iter().step_by(k).collect();
    }
    let per = POINTS.div_ceil(cells.len()).clamp(1, 512);
    let mut out = Vec::with_capacity(per * cells.len());
    for (ci, c) in cells.iter().enumerate() {
        for k in 0..per {
            let id = (ci * per + k) as u32;
            out.push(*c + Vec3::new(hash01(id, 11), hash01(id, 12), hash01(id, 13)));
        }
    }
    (out, occupied)
}

/// `R(e, l)` of the module's notes for every pair of full-sphere nodes, at the
/// density scaled by `scale(e)` (the level's view calibration; 1 at the finest).
/// A point's emission toward `e` lit from `l` is taken as `rho_e (c_iso + c_diffuse
/// max(0, n . l))`, `n` the mean normal seen from `e` ([`Texture::normal`]): the
/// shading's dependence on which side is lit, without its colours and highlights.
/// The isotropic type's is its own bracket of (17) from the point's normal tensor,
/// and its table holds the total direct light `sum_p rho shade T_e T_l` (times the
/// volume a point stands for) rather than the mean: the ratio then also corrects
/// the brighter shading of its averaged tensors, which no transmittance carries.
fn self_shadow_means(
    texture: &Texture,
    fine_per_voxel: f32,
    gamma: f32,
    shading: &ShadingDesc,
    scale: impl Fn(Vec3) -> f32 + Sync,
) -> Vec<f64> {
    let dirs = full_directions();
    let (points, occupied) = cell_points(texture);
    // Finest-voxel volume each point stands for (the isotropic totals below).
    let volume = occupied as f64 * (fine_per_voxel as f64).powi(3) / points.len().max(1) as f64;
    let Some(bounds) = occupied_cells(texture).1 else {
        return vec![1.0; FULL.pow(4)];
    };
    let np = points.len();
    let tensors: Vec<[f32; 6]> = points.iter().map(|p| texture.normal_tensor(*p)).collect();
    // Per direction: the density along it at each point, the depth from each point
    // toward it through the level, and the mean normal seen from it.
    let per_dir: Vec<(Vec<f32>, Vec<f32>, Vec<Vec3>)> = dirs
        .par_iter()
        .map(|dir| {
            let mut weights = Vec::new();
            texture.facing(*dir, &mut weights);
            let mut rho = Vec::with_capacity(np);
            let mut depth = Vec::with_capacity(np);
            let mut normal = Vec::with_capacity(np);
            for (p, t) in points.iter().zip(&tensors) {
                rho.push(texture.density(*p, *dir, &weights));
                let d = depth_toward(texture, *p, *dir, &weights, bounds, 1.0, 0.0);
                depth.push(d * fine_per_voxel);
                let e = *dir;
                let v = Vec3::new(
                    t[0] * e.x + t[3] * e.y + t[4] * e.z,
                    t[3] * e.x + t[1] * e.y + t[5] * e.z,
                    t[4] * e.x + t[5] * e.y + t[2] * e.z,
                );
                normal.push(v.normalize_or_zero());
            }
            (rho, depth, normal)
        })
        .collect();
    let m = dirs.len();
    let (c_iso, c_d) = (shading.c_iso as f64, shading.c_diffuse as f64);
    let isotropic = texture.method() == crate::config::Method::Isotropic;
    // The anisotropic types' shading is only approximated here, and their totals
    // measured worse than their means (basic: 24-40 % against 3-34 % over levels).
    let totals = isotropic;
    let rows: Vec<Vec<f64>> = (0..m)
        .into_par_iter()
        .map(|e| {
            let g = gamma as f64 * scale(dirs[e]) as f64;
            let (re, de, ne) = &per_dir[e];
            let seen: Vec<f64> = re
                .iter()
                .zip(de)
                .map(|(&r, &d)| r as f64 * (-g * d as f64).exp())
                .collect();
            (0..m)
                .map(|l| {
                    let dl = &per_dir[l].1;
                    let (mut num, mut den) = (0.0f64, 0.0f64);
                    for i in 0..np {
                        let lit = if isotropic {
                            // The isotropic type's own bracket of (17), cheap to
                            // evaluate: it also carries the coarse tensors' shading.
                            isotropic::shade_tensor(
                                &tensors[i],
                                dirs[l],
                                dirs[e],
                                1.0,
                                0.0,
                                shading,
                            ) as f64
                        } else {
                            c_iso + c_d * ne[i].dot(dirs[l]).max(0.0) as f64
                        };
                        let w = seen[i] * lit;
                        den += w;
                        num += w * (-g * dl[i] as f64).exp();
                    }
                    if totals {
                        // The total direct light, emission scaled with the density.
                        num * volume * scale(dirs[e]) as f64
                    } else if den > 0.0 {
                        num / den
                    } else {
                        1.0
                    }
                })
                .collect()
        })
        .collect();
    // Laid out as e + m l.
    let mut out = vec![1.0f64; m * m];
    for (e, row) in rows.iter().enumerate() {
        for (l, v) in row.iter().enumerate() {
            out[e + m * l] = *v;
        }
    }
    out
}

/// The optical depths (gamma 1, finest-voxel edges) of a jittered grid of parallel
/// rays along `dir` through `texture` of `fine_per_voxel` finest edges per voxel,
/// over the projection of `bounds` (its occupied box); and the area in finest-voxel
/// faces that one ray stands for. `spacing` caps the grid's spacing in the level's
/// voxels.
pub fn depths(
    texture: &Texture,
    bounds: Option<(Vec3, Vec3)>,
    fine_per_voxel: f32,
    dir: Vec3,
    spacing: f32,
) -> (Vec<f32>, f32) {
    let Some((lo, hi)) = bounds else {
        return (Vec::new(), 1.0);
    };
    let (e1, e2) = dir.any_orthonormal_pair();
    let centre = 0.5 * (lo + hi);
    let half = 0.5 * (hi - lo);
    // The box's half extents across the rays and along them.
    let reach = |e: Vec3| half.x * e.x.abs() + half.y * e.y.abs() + half.z * e.z.abs();
    let (r1, r2, along) = (reach(e1), reach(e2), reach(dir));
    let h = spacing.min(2.0 * r1.max(r2) / MIN_RAYS).max(1e-3);
    let (m1, m2) = ((2.0 * r1 / h).ceil() as u32, (2.0 * r2 / h).ceil() as u32);
    let steps = ((2.0 * along / STEP).ceil() as u32).max(1);
    let dt = 2.0 * along / steps as f32;
    let mut weights = Vec::new();
    texture.facing(dir, &mut weights);
    let mut out = Vec::with_capacity((m1 * m2) as usize);
    for b in 0..m2 {
        for a in 0..m1 {
            let ray = a + m1 * b;
            let u = -r1 + h * (a as f32 + hash01(ray, 1));
            let v = -r2 + h * (b as f32 + hash01(ray, 2));
            let offset = hash01(ray, 3);
            let start = centre + e1 * u + e2 * v - dir * along;
            let mut sum = 0.0f32;
            for s in 0..steps {
                let p = start + dir * ((s as f32 + offset) * dt);
                if texture.maybe_occupied(p) {
                    sum += texture.density(p, dir, &weights);
                }
            }
            if sum > 0.0 {
                out.push(sum * dt * fine_per_voxel);
            }
        }
    }
    let area = (h * fine_per_voxel) * (h * fine_per_voxel);
    (out, area)
}

/// What rays of optical depths `depths` (gamma 1), each standing for `area`, absorb
/// at `gamma`, with their density scaled by `c`.
pub fn absorbed(depths: &[f32], area: f32, gamma: f32, c: f64) -> f64 {
    let g = gamma as f64 * c;
    depths
        .iter()
        .map(|&d| -(-g * d as f64).exp_m1())
        .sum::<f64>()
        * area as f64
}

/// The factor `c` with `absorbed(depths, area, gamma, c) = target`: found by bisection
/// with Newton steps on the increasing, concave function; `target` above what the
/// rays can absorb gives the largest factor tried (`1e3`), none gives 1.
pub fn solve(depths: &[f32], area: f32, gamma: f32, target: f64) -> f32 {
    if depths.is_empty() || target.is_nan() || target <= 0.0 || gamma.is_nan() || gamma <= 0.0 {
        return 1.0;
    }
    let f = |c: f64| absorbed(depths, area, gamma, c) - target;
    let slope = |c: f64| {
        let g = gamma as f64;
        depths
            .iter()
            .map(|&d| g * d as f64 * (-g * c * d as f64).exp())
            .sum::<f64>()
            * area as f64
    };
    let (mut lo, mut hi) = (0.0f64, 1e3f64);
    if f(hi) < 0.0 {
        return hi as f32;
    }
    let mut c = 1.0f64;
    for _ in 0..80 {
        let v = f(c);
        if v.abs() <= 1e-10 * target {
            break;
        }
        if v > 0.0 {
            hi = c;
        } else {
            lo = c;
        }
        let s = slope(c);
        let next = if s > 0.0 { c - v / s } else { f64::NAN };
        c = if next > lo && next < hi {
            next
        } else {
            0.5 * (lo + hi)
        };
    }
    c as f32
}

/// Ray spacing at the finest level, in its voxels.
pub const FINE_SPACING: f32 = 1.5;
/// Step along the coverage rays, in the level's voxels.
const STEP: f32 = 1.0;
/// Ray spacing at a coarse level: [`FINE_SPACING`] finest voxels, and at least this
/// many of its own voxels (the grid is also at least `MIN_RAYS` wide).
pub const MIN_SPACING: f32 = 0.1;

/// What the finest level gives the calibration of its coarser levels.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// What it absorbs along every node of [`directions`], at `gamma`.
    pub absorbed: Vec<f64>,
    /// Its `R(e, l)` (empty: the self-shadow is not matched).
    pub self_light: Vec<f64>,
    /// `"emission"`: its response ([`emission::response`]) and the marching step.
    pub emission: Option<(Response, f32)>,
}

/// What the finest level absorbs along every direction of the table, and its mean
/// self-transmittances, at `gamma`.
pub fn targets(fine: &Texture, gamma: f32, shading: &ShadingDesc, shadow: bool) -> Targets {
    Targets {
        emission: None,
        ..coverage_targets(fine, gamma, shading, shadow)
    }
}

/// The targets of `"emission"`: the finest level's response marched at `step`.
pub fn emission_targets(fine: &Texture, shading: &ShadingDesc, step: f32) -> Targets {
    Targets {
        absorbed: Vec::new(),
        self_light: Vec::new(),
        emission: Some((emission::response(fine, 1.0, shading, step, None), step)),
    }
}

fn coverage_targets(fine: &Texture, gamma: f32, shading: &ShadingDesc, shadow: bool) -> Targets {
    let bounds = occupied_cells(fine).1;
    let absorbed = directions()
        .into_par_iter()
        .map(|d| {
            let (taus, area) = depths(fine, bounds, 1.0, d, FINE_SPACING);
            absorbed(&taus, area, gamma, 1.0)
        })
        .collect();
    Targets {
        emission: None,
        absorbed,
        self_light: if shadow {
            self_shadow_means(fine, 1.0, gamma, shading, |_| 1.0)
        } else {
            Vec::new()
        },
    }
}

/// The calibration of `level` (a coarse texture of `fine_per_voxel` finest edges per
/// voxel) against the finest level's `targets`.
pub fn calibrate(
    level: &Texture,
    fine_per_voxel: f32,
    shading: &ShadingDesc,
    targets: &Targets,
) -> Calibration {
    if let Some((fine, step)) = &targets.emission {
        let response = emission::response(level, fine_per_voxel, shading, *step, Some(fine));
        return Calibration {
            factors: vec![1.0; SIDE * SIDE],
            light: Vec::new(),
            emission: Some(emission::table(fine, &response)),
        };
    }
    let gamma = shading.gamma;
    let bounds = occupied_cells(level).1;
    let factors: Vec<f32> = directions()
        .into_par_iter()
        .zip(targets.absorbed.par_iter())
        .map(|(d, &target)| {
            let spacing = (FINE_SPACING / fine_per_voxel).max(MIN_SPACING);
            let (taus, area) = depths(level, bounds, fine_per_voxel, d, spacing);
            solve(&taus, area, gamma, target)
        })
        .collect();
    let mut c = Calibration {
        factors,
        light: Vec::new(),
        emission: None,
    };
    if !targets.self_light.is_empty() {
        let means = self_shadow_means(level, fine_per_voxel, gamma, shading, |e| c.factor(e));
        c.light = targets
            .self_light
            .iter()
            .zip(&means)
            .map(|(&fine, &coarse)| {
                let r = fine / coarse;
                if r.is_finite() && r > 0.0 {
                    r.min(8.0) as f32
                } else {
                    1.0
                }
            })
            .collect();
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_folded_square_is_a_bijection_of_the_hemisphere() {
        for v in directions() {
            assert!(v.z >= -1e-6 && (v.length() - 1.0).abs() < 1e-5);
            let back = dir_of(square_of(v));
            // On the rim a node and its antipode are the same line.
            let same =
                (back - v).length() < 1e-4 || (v.z.abs() < 1e-5 && (back + v).length() < 1e-4);
            assert!(same, "{v} -> {back}");
            // The antipode folds onto the same point.
            assert!((dir_of(square_of(-v)) - v).length() < 1e-4 || v.z.abs() < 1e-6);
        }
    }

    #[test]
    fn the_factor_interpolates_the_nodes_and_constants_stay_constant() {
        let c = Calibration {
            factors: vec![0.7; SIDE * SIDE],
            light: vec![1.3; FULL.pow(4)],
            emission: None,
        };
        assert!((c.light_factor(Vec3::X, -Vec3::Z) - 1.3).abs() < 1e-6);
        for v in [Vec3::X, Vec3::Y, -Vec3::Z, Vec3::new(0.3, -0.5, 0.2)] {
            assert!((c.factor(v.normalize()) - 0.7).abs() < 1e-6);
        }
        let ramp = Calibration {
            factors: (0..SIDE * SIDE).map(|n| n as f32).collect(),
            light: Vec::new(),
            emission: None,
        };
        for (n, d) in full_directions().into_iter().enumerate() {
            let taps = full_taps(d);
            let at_node: f32 = taps.iter().filter(|t| t.0 == n).map(|t| t.1).sum();
            assert!((at_node - 1.0).abs() < 1e-4, "node {n} {d}: {taps:?}");
        }
        for (n, d) in directions().into_iter().enumerate() {
            if d.z > 1e-3 {
                assert!((ramp.factor(d) - n as f32).abs() < 1e-3, "node {n}");
            }
        }
    }

    #[test]
    fn the_solved_factor_absorbs_the_target() {
        let taus: Vec<f32> = (0..50).map(|i| 0.1 * (i % 7) as f32).collect();
        for gamma in [0.02f32, 1.0, 10.0] {
            let full = absorbed(&taus, 2.0, gamma, 1.0);
            // Rays of depth 0 absorb nothing, whatever the factor.
            let most = taus.iter().filter(|t| **t > 0.0).count() as f64 * 2.0;
            for want in [0.2 * full, full, (1.5 * full).min(0.99 * most)] {
                let c = solve(&taus, 2.0, gamma, want);
                let got = absorbed(&taus, 2.0, gamma, c as f64);
                assert!(
                    (got / want - 1.0).abs() < 1e-5,
                    "gamma {gamma}: {got} {want}"
                );
            }
        }
        assert_eq!(solve(&[], 1.0, 1.0, 1.0), 1.0);
    }

    #[test]
    fn the_finest_level_calibrated_against_itself_is_unchanged_and_coarse_ones_darken() {
        let desc = crate::config::parse(
            "[snow]\nprototypes = 3\n[texture]\nmethod = \"improved\"\nresolution = 16\n[shading]\ngamma = 3",
            std::path::Path::new("t.toml"),
        )
        .unwrap();
        let protos = std::sync::Arc::new(crate::flake::generate_prototypes(&desc.snow, desc.seed));
        let cache = crate::cache::TextureCache::new(protos, &desc.texture, &desc.shading);
        let fine = cache.get(2, 0);
        let targets = targets(&fine, 3.0, &desc.shading, true);
        let same = calibrate(&fine, 1.0, &desc.shading, &targets);
        for f in same.factors.iter().chain(&same.light) {
            assert!((f - 1.0).abs() < 1e-4, "{f}");
        }
        // A coarse level absorbs more than the finest at gamma 3: its factors are
        // below 1 along every direction.
        let coarse = calibrate(&cache.get(2, 2), 4.0, &desc.shading, &targets);
        assert!(
            coarse.factors.iter().all(|f| *f > 0.0 && *f < 1.0),
            "{:?}",
            coarse.factors
        );
    }
}
