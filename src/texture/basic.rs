//! The basic anisotropic 3D texture (docs/method.md §5): per voxel a density
//! sphere and a shading sphere sampled at the same `n` directions `N_p` (figure 19's
//! repulsion set, [`crate::math::sphere`]), registration by (18), rendering by (19)
//! and (20), density interpolation by (21) and (22).
//!
//! Settled here (§8):
//! - Item 1, the exponent `m` of (22): the source's `m = log k / log cos(4 / sqrt n)`
//!   with `k = 1/2` has no value for `n <= 6` (the angle `4 / sqrt n` reaches a right
//!   angle). The half-weight angle is capped: `theta_n = min(4 / sqrt n, pi / 3)`,
//!   `m = log(1/2) / log cos(theta_n)`. From `n = 15` up this is the source's `m`
//!   unchanged; below, `m = 1` (the weight is the cosine itself), finite for every `n`.
//! - Item 2, normalisation (`[texture] interpolation`): `"source"` is (21) as printed,
//!   `rho(V) = sum_i rho_i max(0, V . N_i)^m`, which does not give back a uniform
//!   sphere (it scales it by about `n / (2 (m + 1))`); `"normalised"` (the default)
//!   divides by the summed weights and, since (18) makes every density sphere
//!   symmetric (`rho(p) = rho(-p)`), lets each point serve its antipode too:
//!   `rho(V) = sum_i rho_i |V . N_i|^m / sum_i |V . N_i|^m`. A uniform sphere then
//!   interpolates to itself for every `n`, including `n = 1`.
//! - Weights below 1e-4 are dropped, so a lookup sums only the points near the view
//!   direction (found through a grid over the sphere); the weights depend only on the
//!   direction, so the integrator computes them once per flake per ray.
//! - Shading sphere: each side of a sub-polygon (§8 item 4) registers its
//!   relative area and its area-weighted colour, specular coefficient and Phong
//!   exponent at the point nearest its own normal (`N` for the front, `-N` for the
//!   back); the area enters the density sphere once, by (18).
//! - Storage is sparse: per occupied voxel `n` densities (4 bytes each) and the
//!   shading points that received area (point, area: 8 bytes; plus a 20-byte side
//!   when the mesh is not all snow).

use std::sync::Arc;

use glam::Vec3;

use super::aniso::{add_side, by_voxel, cut_level, AnisoSample, Side, SideTable};
use super::sparse::SparseIndex;
use super::GridFrame;
use crate::config::{Interpolation, ShadingDesc, TextureDesc};
use crate::flake::Prototype;
use crate::math::sphere::DirectionSet;

/// Seed of every direction set: textures depend on the geometry and the method only.
pub const DIRECTION_SEED: u64 = 1;

/// Interpolation weights below this are dropped.
const MIN_WEIGHT: f32 = 1e-4;

/// A direction set with the exponent of (22) and a grid for weight queries.
#[derive(Debug, Clone)]
pub struct SphereDirs {
    pub set: DirectionSet,
    /// Exponent `m` of (21).
    pub m: f32,
    /// Cosine below which a weight is under [`MIN_WEIGHT`].
    cos_cut: f32,
    /// Uniform grid over `[-1, 1]^3` with cells at least the cutoff chord long.
    cells: usize,
    pub(super) start: Vec<u32>,
    items: Vec<u32>,
}

/// The exponent `m` of (22) with the half-weight angle capped at `pi / 3` (item 1).
pub fn exponent(n: usize) -> f32 {
    let theta = (4.0 / (n.max(1) as f64).sqrt()).min(std::f64::consts::FRAC_PI_3);
    (0.5f64.ln() / theta.cos().ln()) as f32
}

impl SphereDirs {
    pub fn new(n: usize) -> SphereDirs {
        let set = DirectionSet::new(n.max(1), DIRECTION_SEED);
        let m = exponent(set.len());
        let cos_cut = MIN_WEIGHT.powf(1.0 / m).clamp(0.0, 1.0);
        // Chord of the cutoff angle: 2 sin(theta / 2) = sqrt(2 (1 - cos)).
        let chord = (2.0 * (1.0 - cos_cut)).sqrt().max(1e-3);
        let cells = ((2.0 / chord).floor() as usize).clamp(1, 64);
        let cell_of = |v: Vec3| -> usize {
            let c = |x: f32| (((x + 1.0) * 0.5 * cells as f32) as usize).min(cells - 1);
            (c(v.z) * cells + c(v.y)) * cells + c(v.x)
        };
        let mut lists = vec![Vec::new(); cells * cells * cells];
        for (i, d) in set.dirs().iter().enumerate() {
            lists[cell_of(*d)].push(i as u32);
        }
        let mut start = vec![0u32];
        let mut items = Vec::with_capacity(set.len());
        for l in &lists {
            items.extend_from_slice(l);
            start.push(items.len() as u32);
        }
        SphereDirs {
            set,
            m,
            cos_cut,
            cells,
            start,
            items,
        }
    }

    pub fn len(&self) -> usize {
        self.set.len()
    }

    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }

    /// Visits every point within the cutoff angle of unit `v`.
    fn near(&self, v: Vec3, mut f: impl FnMut(u32, f32)) {
        let g = self.cells;
        if g <= 2 {
            for (i, d) in self.set.dirs().iter().enumerate() {
                let c = d.dot(v);
                if c >= self.cos_cut {
                    f(i as u32, c);
                }
            }
            return;
        }
        let c = |x: f32| (((x + 1.0) * 0.5 * g as f32) as usize).min(g - 1);
        let (cx, cy, cz) = (c(v.x), c(v.y), c(v.z));
        let dirs = self.set.dirs();
        for z in cz.saturating_sub(1)..(cz + 2).min(g) {
            for y in cy.saturating_sub(1)..(cy + 2).min(g) {
                let row = (z * g + y) * g;
                let a = self.start[row + cx.saturating_sub(1)] as usize;
                let b = self.start[row + (cx + 2).min(g)] as usize;
                for &i in &self.items[a..b] {
                    let d = dirs[i as usize].dot(v);
                    if d >= self.cos_cut {
                        f(i, d);
                    }
                }
            }
        }
    }

    /// The weights of (21) for unit direction `v`: `(point, weight)`, written to `out`.
    pub fn weights(&self, v: Vec3, interpolation: Interpolation, out: &mut Vec<(u32, f32)>) {
        out.clear();
        let m = self.m;
        match interpolation {
            Interpolation::Source => self.near(v, |i, d| out.push((i, d.powf(m)))),
            Interpolation::Normalised => {
                self.near(v, |i, d| out.push((i, d.powf(m))));
                self.near(-v, |i, d| out.push((i, d.powf(m))));
                let sum: f32 = out.iter().map(|w| w.1).sum();
                if sum > 0.0 {
                    for w in out.iter_mut() {
                        w.1 /= sum;
                    }
                } else if !self.set.is_empty() {
                    // No point within the cutoff on either side (only possible for
                    // degenerate sets): the nearest one (up to sign) alone.
                    let a = self.set.nearest(v);
                    let b = self.set.nearest(-v);
                    let dirs = self.set.dirs();
                    let i = if dirs[a].dot(v) >= dirs[b].dot(-v) {
                        a
                    } else {
                        b
                    };
                    out.push((i as u32, 1.0));
                }
            }
        }
        out.sort_unstable_by_key(|w| w.0);
    }
}

/// The largest sum of the source's weights (21) over the points of `dirs` (at least
/// 1): how far `"source"` interpolation can exceed a voxel's largest density.
pub(super) fn source_weight_bound(dirs: &SphereDirs) -> f32 {
    let mut w = Vec::new();
    dirs.set
        .dirs()
        .iter()
        .map(|&d| {
            dirs.weights(d, Interpolation::Source, &mut w);
            w.iter().map(|x| x.1).sum::<f32>()
        })
        .fold(1.0f32, f32::max)
}

/// One shading-sphere point that received area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ShadePoint {
    pub(super) point: u32,
    pub(super) area: f32,
}

/// One level of a basic texture.
#[derive(Debug, Clone)]
pub struct BasicLevel {
    /// Stored resolution (voxels per edge), halo included.
    pub n: u32,
    pub halo: u32,
    pub level: u32,
    pub dirs: Arc<SphereDirs>,
    pub interpolation: Interpolation,
    pub(super) index: SparseIndex,
    /// `dirs.len()` densities per slot.
    pub(super) density: Vec<f32>,
    /// Slot `s` owns `shade[start[s]..start[s + 1]]`.
    pub(super) start: Vec<u32>,
    pub(super) shade: Vec<ShadePoint>,
    /// Area-weighted side of each shading point, when the mesh is not all snow.
    pub(super) shade_sides: Option<Vec<Side>>,
    pub(super) snow: Side,
    pub(super) peak: f32,
}

impl BasicLevel {
    /// Level `level`, cut straight from the prototype's polygons, on `dirs`.
    pub fn build(
        proto: &Prototype,
        frame: GridFrame,
        level: u32,
        dirs: Arc<SphereDirs>,
        texture: &TextureDesc,
        shading: &ShadingDesc,
    ) -> BasicLevel {
        let sides = SideTable::new(&proto.materials, shading);
        let cut = cut_level(&proto.mesh, frame, level);
        let np = dirs.len();
        let points = dirs.set.dirs();
        let mut cells = Vec::new();
        let mut density = Vec::new();
        let mut start = vec![0u32];
        let mut shade = Vec::new();
        let mut shade_sides = sides.coloured.then(Vec::new);
        let mut peak = 0.0f32;
        // Per point: area, area * colour, area * specular, area * phong.
        let mut acc: Vec<(f32, Vec3, f32, f32)> = vec![(0.0, Vec3::ZERO, 0.0, 0.0); np];
        let mut touched: Vec<u32> = Vec::new();
        for voxel in by_voxel(&cut.pieces) {
            cells.push(voxel[0].voxel);
            let base = density.len();
            density.resize(base + np, 0.0);
            let sphere = &mut density[base..];
            touched.clear();
            for p in voxel {
                // (18): the density sphere, the polygon's area once.
                for (d, q) in sphere.iter_mut().zip(points) {
                    *d += p.area * p.normal.dot(*q).abs();
                }
                // The shading sphere: each side at the point nearest its normal.
                let (f, b) = sides.of(p.polygon);
                for (normal, side) in [(p.normal, f), (-p.normal, b)] {
                    let k = dirs.set.nearest(normal);
                    let s = &sides.sides[side as usize];
                    let a = &mut acc[k];
                    if a.0 == 0.0 {
                        touched.push(k as u32);
                    }
                    a.0 += p.area;
                    a.1 += s.colour * p.area;
                    a.2 += s.specular * p.area;
                    a.3 += s.phong * p.area;
                }
            }
            peak = peak.max(sphere.iter().copied().fold(0.0, f32::max));
            touched.sort_unstable();
            for &k in &touched {
                let a = std::mem::replace(&mut acc[k as usize], (0.0, Vec3::ZERO, 0.0, 0.0));
                shade.push(ShadePoint {
                    point: k,
                    area: a.0,
                });
                if let Some(ss) = shade_sides.as_mut() {
                    ss.push(Side {
                        colour: a.1 / a.0,
                        specular: a.2 / a.0,
                        phong: a.3 / a.0,
                    });
                }
            }
            start.push(shade.len() as u32);
        }
        if texture.interpolation == Interpolation::Source {
            // The source's weights sum to more than 1 (see the module docs).
            peak *= source_weight_bound(&dirs);
        }
        BasicLevel {
            n: cut.n,
            halo: cut.halo,
            level,
            interpolation: texture.interpolation,
            index: SparseIndex::new(cut.n, &cells),
            dirs,
            density,
            start,
            shade,
            shade_sides,
            snow: sides.sides[0],
            peak,
        }
    }

    /// A level from its stored parts: `cells` the occupied voxels' linear indices
    /// (ascending), `density` `dirs.len()` values per cell, `start` the cells' ranges
    /// of `shade` (`cells.len() + 1` values), `shade_sides` one side per shading point
    /// when coloured, `snow` the side of uncoloured points. The sparse index and the
    /// peak density are derived, as [`BasicLevel::build`] derives them.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn from_parts(
        n: u32,
        halo: u32,
        level: u32,
        dirs: Arc<SphereDirs>,
        interpolation: Interpolation,
        cells: &[u32],
        density: Vec<f32>,
        start: Vec<u32>,
        shade: Vec<ShadePoint>,
        shade_sides: Option<Vec<Side>>,
        snow: Side,
    ) -> BasicLevel {
        let mut peak = density.iter().copied().fold(0.0, f32::max);
        if interpolation == Interpolation::Source {
            peak *= source_weight_bound(&dirs);
        }
        BasicLevel {
            n,
            halo,
            level,
            dirs,
            interpolation,
            index: SparseIndex::new(n, cells),
            density,
            start,
            shade,
            shade_sides,
            snow,
            peak,
        }
    }

    /// Bytes held in memory (the direction set, shared by every level that uses the
    /// same count, not included).
    pub fn bytes(&self) -> usize {
        self.index.bytes()
            + self.density.len() * 4
            + self.start.len() * 4
            + self.shade.len() * std::mem::size_of::<ShadePoint>()
            + self
                .shade_sides
                .as_ref()
                .map_or(0, |s| s.len() * Side::BYTES)
    }

    /// Occupied voxels.
    pub fn voxels(&self) -> usize {
        self.index.slots()
    }

    /// Shading-sphere points that received area, over all voxels.
    pub fn shade_points(&self) -> usize {
        self.shade.len()
    }

    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        self.index.maybe_occupied(g)
    }

    /// The largest density any voxel reaches along any direction (an upper bound).
    pub fn peak_density(&self) -> f32 {
        self.peak
    }

    /// The density sphere of slot `s` (for tests).
    pub fn sphere(&self, s: usize) -> &[f32] {
        let np = self.dirs.len();
        &self.density[s * np..(s + 1) * np]
    }

    #[inline]
    fn slot_density(&self, s: usize, weights: &[(u32, f32)]) -> f32 {
        let sphere = self.sphere(s);
        weights.iter().map(|&(i, w)| sphere[i as usize] * w).sum()
    }

    /// Trilinear density (21) at `g` for the weights of the view direction.
    #[inline]
    pub fn density(&self, g: Vec3, weights: &[(u32, f32)]) -> f32 {
        if !self.index.maybe_occupied(g) {
            return 0.0;
        }
        let c = self.index.corners(g);
        c.occupied()
            .map(|(s, w)| w * self.slot_density(s, weights))
            .sum()
    }

    /// The trilinear area-weighted tensor `sum S N_p N_p^T` of the shading-sphere
    /// points around `g`, stored as `[xx, yy, zz, xy, xz, yz]` (see
    /// [`super::Texture::normal`]).
    pub fn normal_tensor(&self, g: Vec3) -> [f32; 6] {
        let mut t = [0.0f32; 6];
        if !self.index.maybe_occupied(g) {
            return t;
        }
        let points = self.dirs.set.dirs();
        for (s, w) in self.index.corners(g).occupied() {
            let r = self.start[s] as usize..self.start[s + 1] as usize;
            for e in &self.shade[r] {
                super::add_outer(&mut t, points[e.point as usize], w * e.area);
            }
        }
        t
    }

    /// Trilinear density (21) and shading (20) at `g`, seen from `to_eye` (whose
    /// weights are `weights`), lit from `to_light`.
    #[inline]
    pub fn lookup(
        &self,
        g: Vec3,
        to_eye: Vec3,
        weights: &[(u32, f32)],
        to_light: Vec3,
        shading: &ShadingDesc,
    ) -> AnisoSample {
        let mut out = AnisoSample::default();
        if !self.index.maybe_occupied(g) {
            return out;
        }
        let e_dot_l = to_eye.dot(to_light);
        let points = self.dirs.set.dirs();
        let c = self.index.corners(g);
        for (s, w) in c.occupied() {
            out.density += w * self.slot_density(s, weights);
            let r = self.start[s] as usize..self.start[s + 1] as usize;
            for (k, e) in self.shade[r.clone()].iter().enumerate() {
                let normal = points[e.point as usize];
                let cos_beta = normal.dot(to_eye);
                if cos_beta <= 0.0 {
                    continue;
                }
                let side = match &self.shade_sides {
                    Some(ss) => &ss[r.start + k],
                    None => &self.snow,
                };
                add_side(
                    &mut out,
                    w * e.area * cos_beta,
                    cos_beta,
                    normal.dot(to_light),
                    e_dot_l,
                    side,
                    shading,
                );
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exponent_is_finite_for_every_count_and_the_source_one_from_15() {
        for n in 1..=20000 {
            let m = exponent(n);
            assert!(m.is_finite() && m > 0.0, "n = {n}: m = {m}");
        }
        for n in 1..=14 {
            assert!((exponent(n) - 1.0).abs() < 1e-5, "n = {n}");
        }
        let source = |n: usize| (0.5f64.ln() / (4.0 / (n as f64).sqrt()).cos().ln()) as f32;
        for n in [15, 24, 96, 384, 1536, 4096] {
            assert!(
                (exponent(n) - source(n)).abs() < 1e-4 * source(n),
                "n = {n}"
            );
        }
    }

    #[test]
    fn normalised_weights_give_back_a_uniform_sphere_and_the_source_ones_do_not() {
        let mut w = Vec::new();
        for n in [1usize, 2, 3, 6, 7, 16, 96, 1536] {
            let dirs = SphereDirs::new(n);
            let mut worst_source = 0.0f32;
            for k in 0..50 {
                let t = k as f32 * 0.37;
                let v = Vec3::new(t.cos() * (1.3 * t).sin(), t.sin(), (0.7 * t).cos()).normalize();
                dirs.weights(v, Interpolation::Normalised, &mut w);
                let sum: f32 = w.iter().map(|x| x.1).sum();
                assert!((sum - 1.0).abs() < 1e-5, "n = {n}: {sum}");
                dirs.weights(v, Interpolation::Source, &mut w);
                let sum: f32 = w.iter().map(|x| x.1).sum();
                assert!(sum.is_finite());
                worst_source = worst_source.max((sum - 1.0).abs());
            }
            if n >= 16 {
                assert!(
                    worst_source > 0.2,
                    "n = {n}: the source form is off by {worst_source}"
                );
            }
        }
    }

    #[test]
    fn weight_queries_find_every_point_above_the_cutoff() {
        let dirs = SphereDirs::new(4096);
        let mut w = Vec::new();
        let v = Vec3::new(0.2, -0.9, 0.3).normalize();
        dirs.weights(v, Interpolation::Source, &mut w);
        let brute: Vec<u32> = dirs
            .set
            .dirs()
            .iter()
            .enumerate()
            .filter(|(_, d)| d.dot(v) >= dirs.cos_cut)
            .map(|(i, _)| i as u32)
            .collect();
        let got: Vec<u32> = w.iter().map(|x| x.0).collect();
        assert_eq!(got, brute);
        assert!(got.len() > 10 && got.len() < 400, "{}", got.len());
    }
}

#[cfg(test)]
mod side_tests {
    use super::*;
    use crate::config::CrystalKind;
    use crate::flake::{Material, Materials, Mesh, Polygon};
    use crate::texture::improved::tests::{shading, texture_desc};

    #[test]
    fn each_side_shows_its_own_colour() {
        let red_green = Material {
            front: Vec3::new(0.0, 1.0, 0.0),
            back: Vec3::new(1.0, 0.0, 0.0),
            specular: 0.0,
            phong_exponent: 1.0,
        };
        let sq = Polygon::new(vec![
            Vec3::new(-0.3, -0.3, 0.0),
            Vec3::new(0.3, -0.3, 0.0),
            Vec3::new(0.3, 0.3, 0.0),
            Vec3::new(-0.3, 0.3, 0.0),
        ]);
        let p = Prototype {
            kind: CrystalKind::Mesh,
            mesh: Mesh { polygons: vec![sq] },
            size_mm: 1.0,
            materials: Materials {
                list: vec![red_green],
                of_polygon: vec![0],
            },
        };
        let frame = GridFrame {
            half_extent: 0.5,
            resolution: 1,
        };
        let dirs = Arc::new(SphereDirs::new(96));
        let t = BasicLevel::build(&p, frame, 0, dirs.clone(), &texture_desc(), &shading());
        let g = Vec3::splat(1.5);
        let s = shading();
        let mut w = Vec::new();
        for (eye, colour) in [(Vec3::Z, Vec3::Y), (-Vec3::Z, Vec3::X)] {
            dirs.weights(eye, Interpolation::Normalised, &mut w);
            let out = t.lookup(g, eye, &w, eye, &s);
            let c = out.lit / out.lit.max_element();
            assert!(
                (c - colour).length() < 1e-3,
                "seen from {eye}: {:?}",
                out.lit
            );
            assert!(out.density > 0.2, "{}", out.density);
        }
    }
}
