//! 3D textures of flakes (docs/method.md §3): voxelization of a prototype's
//! polygons, the multi-resolution chain, and the texture methods behind one enum.
//!
//! # Grid conventions (written once, here)
//! - A prototype's texture covers the cube `[-h, h]^3` of flake space (millimetres),
//!   `h` = [`GridFrame::half_extent`]. Normalised coordinates `u = (p + h) / 2h` lie in
//!   `[0, 1]^3`; a level of resolution `n` uses grid coordinates `g = u * n`, so a voxel
//!   edge is 1 and voxel `(i, j, k)` spans `[i, i+1] x [j, j+1] x [k, k+1]` with its
//!   centre at `(i + 1/2) / n` in `u`.
//! - Index order: x fastest, `index = i + n * (j + n * k)`.
//! - Lookups are trilinear between voxel centres, clamped to the edge voxels (which
//!   are empty: margin or halo, below); outside the grid every value is 0.
//! - Level `l` has resolution `n0 >> l` (`n0` the finest resolution, a power of two),
//!   down to level `log2(n0)`, a single voxel. Every level whose edge voxels may hold
//!   geometry is stored with one empty voxel around it on every side (the halo, see
//!   [`GridFrame::halo`]): its grid coordinates then span `[0, n + 2]^3` and cover a
//!   correspondingly larger cube, so the reconstruction falls softly to 0 outside the
//!   texture and keeps the level's total mass.
//!
//! # Units (§8 item 3)
//! Density `rho` is the method's projected-area density in `[0, 1]` at every level.
//! The integrator turns it into attenuation and emission per unit length measured in
//! edges of the *finest* voxel, so that marching a level with voxels `2^l` times larger
//! gives the same optical depth: a block average of `rho` keeps the integral of `rho`
//! along any axis-aligned path, hence brightness does not change when the level or the
//! marching step changes.
//!
//! TOML read (via `config`): `[texture] method, resolution`.

pub mod aniso;
pub mod basic;
pub mod blob;
pub mod calibrate;
pub mod clip;
pub mod emission;
pub mod encode;
pub mod improved;
pub mod isotropic;
pub(crate) mod octahedral;
pub mod profile;
pub mod quant;
pub mod sky;
pub mod sparse;

use std::time::{Duration, Instant};

use glam::Vec3;

use crate::config::{Method, ShadingDesc, Storage};
use crate::flake::{Materials, Mesh};

/// Where a prototype's texture sits in flake space, and its finest resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridFrame {
    /// Half the cube's edge, millimetres.
    pub half_extent: f32,
    /// Finest resolution `n0` (voxels per edge, a power of two).
    pub resolution: u32,
}

impl GridFrame {
    /// The frame for a mesh: the cube around its largest coordinate, plus a margin of
    /// one finest voxel so the outermost polygons are not cut by the zero border.
    pub fn for_mesh(mesh: &Mesh, resolution: u32) -> Self {
        let max_abs = mesh
            .polygons
            .iter()
            .flat_map(|p| p.verts.iter())
            .map(|v| v.abs().max_element())
            .fold(0.0f32, f32::max)
            .max(1e-3);
        let n = resolution.max(1) as f32;
        // Solve h = max_abs + 2.02 h / n (one voxel of margin and a hundredth more,
        // so that a face on the mesh's own bound lies inside voxel 1, not on the
        // boundary of the empty voxel 0), for n >= 4; small grids keep a 10 % margin.
        let half_extent = if n >= 4.0 {
            max_abs / (1.0 - 2.02 / n)
        } else {
            max_abs * 1.1
        };
        GridFrame {
            half_extent,
            resolution: resolution.max(1),
        }
    }

    /// Number of levels: `log2(n0) + 1`.
    pub fn levels(&self) -> u32 {
        self.resolution.trailing_zeros() + 1
    }

    /// Resolution of level `l`.
    pub fn level_resolution(&self, level: u32) -> u32 {
        (self.resolution >> level).max(1)
    }

    /// Empty voxels stored around level `level` on each side: 0 at the finest level
    /// (whose outer voxels are empty by the margin of [`GridFrame::for_mesh`]), 1 for
    /// every coarser level and for grids too small to have that margin.
    pub fn halo(&self, level: u32) -> u32 {
        u32::from(level > 0 || self.resolution < 4)
    }

    /// Edge of the finest voxel, millimetres.
    pub fn fine_voxel(&self) -> f32 {
        2.0 * self.half_extent / self.resolution as f32
    }

    /// Flake space (mm) to the coordinates of a grid of `n` voxels spanning the cube,
    /// without halo (`[0, n]^3`): what voxelization cuts against.
    pub fn core_from_flake(&self, p: Vec3, n: u32) -> Vec3 {
        (p + Vec3::splat(self.half_extent)) * (n as f32 / (2.0 * self.half_extent))
    }

    /// Flake space (mm) to the stored grid coordinates of level `level`, halo
    /// included: what a texture lookup of that level takes.
    pub fn grid_from_flake(&self, p: Vec3, level: u32) -> Vec3 {
        let core = self.level_resolution(level);
        self.core_from_flake(p, core) + Vec3::splat(self.halo(level) as f32)
    }
}

/// One voxel of the finest grid that holds geometry: the method's per-voxel values
/// before any averaging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FineVoxel {
    /// Linear index in the finest grid.
    pub index: u32,
    /// Projected-area density: mean over x, y, z of the shadow ratio, in `[0, 1]`.
    pub density: f32,
    /// Area-weighted normal tensor `sum A n n^T` (A in voxel-face units):
    /// `[xx, yy, zz, xy, xz, yz]`. Sign-free, so opposite-facing polygons add up
    /// instead of cancelling (§8 item 5).
    pub tensor: [f32; 6],
    /// Summed polygon area in the voxel, voxel-face units.
    pub area: f32,
    /// Area-weighted sum of the mean of each polygon's two side colours (linear RGB).
    pub colour: [f32; 3],
}

/// A prototype voxelized at the finest resolution: only the voxels that hold geometry.
#[derive(Debug, Clone)]
pub struct Voxelization {
    pub frame: GridFrame,
    /// Whether any polygon is not snow, so that levels must store colour.
    pub coloured: bool,
    /// Sorted by `index`.
    pub voxels: Vec<FineVoxel>,
    pub build_time: Duration,
}

impl Voxelization {
    /// Bytes held by this sparse voxel list.
    pub fn bytes(&self) -> usize {
        self.voxels.len() * std::mem::size_of::<FineVoxel>()
    }
}

/// Step 1-1 of §3 for every polygon of `mesh` against a grid of `n` voxels
/// spanning the frame's cube (no halo): calls `f(polygon index, its pieces)` polygon
/// by polygon, with one buffer reused (the callee may drain it).
pub fn cut_polygons(
    mesh: &Mesh,
    frame: GridFrame,
    n: u32,
    f: impl FnMut(usize, &mut Vec<clip::Piece>),
) {
    cut_polygons_where(mesh, frame, n, |_| true, f)
}

/// [`cut_polygons`] of the polygons `keep` accepts (by index) only.
pub fn cut_polygons_where(
    mesh: &Mesh,
    frame: GridFrame,
    n: u32,
    keep: impl Fn(usize) -> bool,
    mut f: impl FnMut(usize, &mut Vec<clip::Piece>),
) {
    let mut cut = Vec::new();
    let mut grid_poly = Vec::new();
    for (i, poly) in mesh.polygons.iter().enumerate() {
        if !keep(i) {
            continue;
        }
        grid_poly.clear();
        grid_poly.extend(poly.verts.iter().map(|&v| frame.core_from_flake(v, n)));
        cut.clear();
        clip::split_into_voxels(&grid_poly, n, &mut cut);
        f(i, &mut cut);
    }
}

/// Steps 1-1 to 1-3 of §3 at the finest resolution: clip every polygon to every
/// voxel it touches, combine the normals per voxel, and take the mean of the three
/// axis shadow ratios as the density.
pub fn voxelize(mesh: &Mesh, frame: GridFrame) -> Voxelization {
    voxelize_with(mesh, &Materials::snow(), frame)
}

/// [`voxelize`] for polygons with their own materials: each voxel also sums the
/// area-weighted mean colour of its polygons' two sides (the isotropic method has
/// no direction, so it sees both sides mixed).
pub fn voxelize_with(mesh: &Mesh, materials: &Materials, frame: GridFrame) -> Voxelization {
    let start = Instant::now();
    let n = frame.resolution;
    // Exact copies of one polygon (the same vertices from any start, in either
    // winding) are cut once: their pieces are the same, so they count once in the
    // shadows, as overlapping polygons do, and `copies` times in the area, the normal
    // tensor and the colour (10,000 copies of one triangle would otherwise be cut
    // into 10,000 times its pieces). A mesh without copies sums the same numbers.
    let (copies, colour_of) = polygon_copies(mesh, materials);
    // Step 1-1: clip every polygon into per-voxel pieces (on every thread; the
    // pieces come out in polygon order, as one thread would make them).
    use rayon::prelude::*;
    let mut pieces: Vec<clip::Piece> = (0..mesh.polygons.len())
        .into_par_iter()
        .with_min_len(256)
        .filter(|&i| copies[i] > 0)
        .flat_map_iter(|i| {
            let grid_poly: Vec<Vec3> = mesh.polygons[i]
                .verts
                .iter()
                .map(|&v| frame.core_from_flake(v, n))
                .collect();
            let mut cut = Vec::new();
            clip::split_into_voxels(&grid_poly, n, &mut cut);
            for p in &mut cut {
                p.polygon = i as u32;
            }
            cut
        })
        .collect();
    let index_of = |v: [u32; 3]| v[0] + n * (v[1] + n * v[2]);
    pieces.par_sort_by_key(|p| index_of(p.voxel));

    // Steps 1-2 and 1-3 per voxel, the voxels on every thread, kept in index order.
    let mut runs = Vec::new();
    let mut start_i = 0;
    while start_i < pieces.len() {
        let index = index_of(pieces[start_i].voxel);
        let mut end = start_i;
        while end < pieces.len() && index_of(pieces[end].voxel) == index {
            end += 1;
        }
        runs.push((start_i, end));
        start_i = end;
    }
    let voxels: Vec<FineVoxel> = runs
        .into_par_iter()
        .with_min_len(16)
        .filter_map(|(start_i, end)| {
            let index = index_of(pieces[start_i].voxel);
            let corner = Vec3::from_array(pieces[start_i].voxel.map(|c| c as f32));
            let mut tensor = [0.0f32; 6];
            let mut area = 0.0;
            let mut colour = Vec3::ZERO;
            let mut shadow: [Vec<Vec<glam::Vec2>>; 3] = Default::default();
            for piece in &pieces[start_i..end] {
                let av = clip::area_vector(&piece.verts);
                let a = av.length();
                if a <= 0.0 {
                    continue;
                }
                let nrm = av / a;
                let w = copies[piece.polygon as usize] as f32;
                area += w * a;
                colour += colour_of[piece.polygon as usize] * (0.5 * a);
                add_outer(&mut tensor, nrm, w * a);
                for (axis, s) in shadow.iter_mut().enumerate() {
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    s.push(
                        piece
                            .verts
                            .iter()
                            .map(|p| glam::Vec2::new(p[u] - corner[u], p[v] - corner[v]))
                            .collect(),
                    );
                }
            }
            (area > 0.0).then(|| {
                let density = shadow
                    .iter()
                    .map(|s| clip::union_area(s).clamp(0.0, 1.0))
                    .sum::<f32>()
                    / 3.0;
                FineVoxel {
                    index,
                    density,
                    tensor,
                    area,
                    colour: colour.to_array(),
                }
            })
        })
        .collect();
    Voxelization {
        frame,
        coloured: !materials.is_snow(),
        voxels,
        build_time: start.elapsed(),
    }
}

/// Per polygon of `mesh`, how many exact copies of it the mesh holds if it is the
/// first of them (0 for the later ones), and the summed front and back colours of
/// those copies.
fn polygon_copies(mesh: &Mesh, materials: &Materials) -> (Vec<u32>, Vec<Vec3>) {
    let count = mesh.polygons.len();
    let mut copies = vec![0u32; count];
    let mut colour = vec![Vec3::ZERO; count];
    let mut first: std::collections::HashMap<Vec<[u32; 3]>, usize> =
        std::collections::HashMap::with_capacity(count);
    for (i, poly) in mesh.polygons.iter().enumerate() {
        let mut key: Vec<[u32; 3]> = poly
            .verts
            .iter()
            .map(|v| v.to_array().map(f32::to_bits))
            .collect();
        if let Some(start) = (0..key.len()).min_by_key(|&k| key[k]) {
            key.rotate_left(start);
            // One winding: the smaller of the second and last vertices follows.
            if key.len() > 2 && key[key.len() - 1] < key[1] {
                key[1..].reverse();
            }
        }
        let rep = *first.entry(key).or_insert(i);
        copies[rep] += 1;
        let m = materials.of(i);
        colour[rep] += m.front + m.back;
    }
    (copies, colour)
}

/// Adds `w n n^T` to the symmetric tensor `t` (`[xx, yy, zz, xy, xz, yz]`).
fn add_outer(t: &mut [f32; 6], n: Vec3, w: f32) {
    t[0] += w * n.x * n.x;
    t[1] += w * n.y * n.y;
    t[2] += w * n.z * n.z;
    t[3] += w * n.x * n.y;
    t[4] += w * n.x * n.z;
    t[5] += w * n.y * n.z;
}

/// What a texture holds at one point for one view, by method.
#[derive(Debug, Clone, Copy)]
pub enum Lookup {
    Isotropic(isotropic::IsoSample),
    /// Basic and improved types: density along the view, emission per unit light.
    Anisotropic(aniso::AnisoSample),
}

impl Lookup {
    /// The density along the view (attenuation per finest-voxel edge at gamma 1).
    #[inline]
    pub fn density(&self) -> f32 {
        match self {
            Lookup::Isotropic(s) => s.density,
            Lookup::Anisotropic(s) => s.density,
        }
    }
}

/// A texture at one level of detail, by method.
#[derive(Debug, Clone)]
pub enum Texture {
    Isotropic(isotropic::IsoLevel),
    Basic(basic::BasicLevel),
    Improved(improved::ImprovedLevel),
    /// Any method's level in quantised storage (`texture.storage = "quantized"`).
    Quantized(quant::QLevel),
}

impl Texture {
    pub fn method(&self) -> Method {
        match self {
            Texture::Isotropic(_) => Method::Isotropic,
            Texture::Basic(_) => Method::Basic,
            Texture::Improved(_) => Method::Improved,
            Texture::Quantized(t) => t.method(),
        }
    }

    /// How this level stores its values.
    pub fn storage(&self) -> Storage {
        match self {
            Texture::Quantized(_) => Storage::Quantized,
            _ => Storage::Float,
        }
    }

    /// This level in `storage`: the float level itself, or its quantised form
    /// (docs/method.md §17). A quantised level stays quantised.
    pub fn into_storage(self, storage: Storage) -> Texture {
        match (storage, self) {
            (Storage::Float, t) | (Storage::Quantized, t @ Texture::Quantized(_)) => t,
            (Storage::Quantized, Texture::Isotropic(t)) => {
                Texture::Quantized(quant::QLevel::Isotropic(quant::QIso::from_float(&t)))
            }
            (Storage::Quantized, Texture::Basic(t)) => {
                Texture::Quantized(quant::QLevel::Basic(quant::QBasic::from_float(&t)))
            }
            (Storage::Quantized, Texture::Improved(t)) => {
                Texture::Quantized(quant::QLevel::Improved(quant::QImproved::from_float(&t)))
            }
        }
    }

    /// Stored voxels per edge, halo included: the grid space is `[0, n]^3`.
    pub fn resolution(&self) -> u32 {
        match self {
            Texture::Isotropic(t) => t.n,
            Texture::Basic(t) => t.n,
            Texture::Improved(t) => t.n,
            Texture::Quantized(t) => t.placement().n,
        }
    }

    /// Empty voxels stored around the level on each side (see [`GridFrame::halo`]).
    pub fn halo(&self) -> u32 {
        match self {
            Texture::Isotropic(t) => t.halo,
            Texture::Basic(t) => t.halo,
            Texture::Improved(t) => t.halo,
            Texture::Quantized(t) => t.placement().halo,
        }
    }

    /// Level index (0 = finest).
    pub fn level(&self) -> u32 {
        match self {
            Texture::Isotropic(t) => t.level,
            Texture::Basic(t) => t.level,
            Texture::Improved(t) => t.level,
            Texture::Quantized(t) => t.placement().level,
        }
    }

    /// Voxels that hold geometry: those with a positive density (isotropic), the
    /// sparse slots (anisotropic methods).
    pub fn occupied_voxels(&self) -> usize {
        match self {
            Texture::Isotropic(t) => t.density.iter().filter(|&&d| d > 0.0).count(),
            Texture::Basic(t) => t.voxels(),
            Texture::Improved(t) => t.voxels(),
            Texture::Quantized(t) => t.store().index.slots(),
        }
    }

    /// Bytes held in memory.
    pub fn bytes(&self) -> usize {
        match self {
            Texture::Isotropic(t) => t.bytes(),
            Texture::Basic(t) => t.bytes(),
            Texture::Improved(t) => t.bytes(),
            Texture::Quantized(t) => t.bytes(),
        }
    }

    /// The orientation count: the basic type's sphere points, the most entries an
    /// improved voxel keeps, 0 for the isotropic method.
    pub fn orientations(&self) -> u32 {
        match self {
            Texture::Isotropic(_) => 0,
            Texture::Basic(t) => t.dirs.len() as u32,
            Texture::Improved(t) => t.max_entries,
            Texture::Quantized(quant::QLevel::Isotropic(_)) => 0,
            Texture::Quantized(quant::QLevel::Basic(t)) => t.dirs.len() as u32,
            Texture::Quantized(quant::QLevel::Improved(t)) => t.max_entries,
        }
    }

    /// What a lookup along unit `dir` needs that depends on the direction alone: the
    /// basic type's interpolation weights (empty for the other methods). Computed once
    /// per flake per ray.
    pub fn facing(&self, dir: Vec3, out: &mut Vec<(u32, f32)>) {
        match self {
            Texture::Basic(t) => t.dirs.weights(dir, t.interpolation, out),
            Texture::Quantized(quant::QLevel::Basic(t)) => {
                t.dirs.weights(dir, t.interpolation, out)
            }
            _ => out.clear(),
        }
    }

    /// Density at grid point `g` seen along unit `dir` (flake space; ignored by the
    /// isotropic method), with `weights` from [`Texture::facing`] for `dir`.
    #[inline]
    pub fn density(&self, g: Vec3, dir: Vec3, weights: &[(u32, f32)]) -> f32 {
        match self {
            Texture::Isotropic(t) => t.density(g),
            Texture::Basic(t) => t.density(g, weights),
            Texture::Improved(t) => t.density(g, dir),
            Texture::Quantized(quant::QLevel::Isotropic(t)) => t.density(g),
            Texture::Quantized(quant::QLevel::Basic(t)) => t.density(g, weights),
            Texture::Quantized(quant::QLevel::Improved(t)) => t.density(g, dir),
        }
    }

    /// Everything the texture holds at grid point `g` seen from `to_eye` (with its
    /// [`Texture::facing`] weights) and lit from `to_light`, interpolated once for both
    /// the density and the shading.
    #[inline]
    pub fn lookup(
        &self,
        g: Vec3,
        to_eye: Vec3,
        eye_weights: &[(u32, f32)],
        to_light: Vec3,
        shading: &ShadingDesc,
    ) -> Lookup {
        match self {
            Texture::Isotropic(t) => Lookup::Isotropic(t.lookup(g)),
            Texture::Basic(t) => {
                Lookup::Anisotropic(t.lookup(g, to_eye, eye_weights, to_light, shading))
            }
            Texture::Improved(t) => Lookup::Anisotropic(t.lookup(g, to_eye, to_light, shading)),
            Texture::Quantized(quant::QLevel::Isotropic(t)) => Lookup::Isotropic(t.lookup(g)),
            Texture::Quantized(quant::QLevel::Basic(t)) => {
                Lookup::Anisotropic(t.lookup(g, to_eye, eye_weights, to_light, shading))
            }
            Texture::Quantized(quant::QLevel::Improved(t)) => {
                Lookup::Anisotropic(t.lookup(g, to_eye, to_light, shading))
            }
        }
    }

    /// The emission per finest-voxel edge of a lookup (per colour channel), with
    /// `light` the light reaching the point (`I`) and `to_light`, `to_eye` unit vectors
    /// in flake (grid) space: `rho` times the bracket of (17) times the voxel's colour
    /// for the isotropic method, `psi` of (20) (with the lumped term of (24)) for the
    /// anisotropic ones.
    #[inline]
    pub fn shade(
        &self,
        sample: &Lookup,
        to_light: Vec3,
        to_eye: Vec3,
        light: f32,
        ambient: f32,
        shading: &ShadingDesc,
    ) -> Vec3 {
        match sample {
            Lookup::Isotropic(s) => {
                s.colour
                    * (s.density
                        * isotropic::shade_tensor(
                            &s.tensor, to_light, to_eye, light, ambient, shading,
                        ))
            }
            Lookup::Anisotropic(s) => s.emission(light, ambient),
        }
    }

    /// The mean surface normal at grid point `g` as seen from unit `to_eye` (flake
    /// space), or `None` where the texture holds no surface. It is `T e` normalised,
    /// where `T = sum S n n^T` is the area-weighted tensor of the normals around `g`
    /// (trilinear, as every lookup) and `e = to_eye`: for a single plane it is that
    /// plane's normal on the side facing the eye, and for several it leans toward the
    /// ones the eye sees face-on. The isotropic method stores `T`; the anisotropic ones
    /// form it from their entries (improved) or shading-sphere points (basic).
    pub fn normal(&self, g: Vec3, to_eye: Vec3) -> Option<Vec3> {
        let t = self.normal_tensor(g);
        let e = to_eye;
        let v = Vec3::new(
            t[0] * e.x + t[3] * e.y + t[4] * e.z,
            t[3] * e.x + t[1] * e.y + t[5] * e.z,
            t[4] * e.x + t[5] * e.y + t[2] * e.z,
        );
        let n = v.normalize_or_zero();
        (n != Vec3::ZERO).then_some(n)
    }

    /// The area-weighted tensor `T = sum S n n^T` of the normals around grid point `g`
    /// (trilinear; `[xx, yy, zz, xy, xz, yz]`), as [`Texture::normal`] reads it.
    pub fn normal_tensor(&self, g: Vec3) -> [f32; 6] {
        match self {
            Texture::Isotropic(t) => t.lookup(g).tensor,
            Texture::Basic(t) => t.normal_tensor(g),
            Texture::Improved(t) => t.normal_tensor(g),
            Texture::Quantized(t) => t.normal_tensor(g),
        }
    }

    /// The largest voxel density of this level (along any direction).
    pub fn peak_density(&self) -> f32 {
        match self {
            Texture::Isotropic(t) => t.peak_density(),
            Texture::Basic(t) => t.peak_density(),
            Texture::Improved(t) => t.peak_density(),
            Texture::Quantized(t) => t.peak_density(),
        }
    }

    /// Whether the trilinear cell around `g` can hold any density (cheap test).
    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        match self {
            Texture::Isotropic(t) => t.maybe_occupied(g),
            Texture::Basic(t) => t.maybe_occupied(g),
            Texture::Improved(t) => t.maybe_occupied(g),
            Texture::Quantized(t) => t.maybe_occupied(g),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::Polygon;
    use rand::{Rng, SeedableRng};

    fn random_mesh(seed: u64, count: usize) -> Mesh {
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let mut polygons = Vec::new();
        for _ in 0..count {
            let c = Vec3::new(
                r.random_range(-2.0..2.0),
                r.random_range(-2.0..2.0),
                r.random_range(-2.0..2.0),
            );
            let a = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            let b = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            polygons.push(Polygon::new(vec![c, c + a, c + b]));
        }
        Mesh { polygons }
    }

    #[test]
    fn clipped_areas_sum_to_the_polygon_area() {
        let mesh = random_mesh(1, 40);
        let frame = GridFrame::for_mesh(&mesh, 16);
        let vox = voxelize(&mesh, frame);
        let voxel_area = frame.fine_voxel().powi(2);
        let clipped: f32 = vox.voxels.iter().map(|v| v.area).sum::<f32>() * voxel_area;
        let exact = mesh.area();
        assert!(
            (clipped - exact).abs() < 1e-3 * exact,
            "{clipped} vs {exact}"
        );
    }

    #[test]
    fn density_stays_in_unit_range_even_where_polygons_stack() {
        // Ten copies of the same square in one voxel: each axis shadow counts once.
        let sq = Polygon::new(vec![
            Vec3::new(-0.4, -0.4, 0.0),
            Vec3::new(0.4, -0.4, 0.0),
            Vec3::new(0.4, 0.4, 0.0),
            Vec3::new(-0.4, 0.4, 0.0),
        ]);
        let mesh = Mesh {
            polygons: vec![sq; 10],
        };
        let frame = GridFrame {
            half_extent: 0.5,
            resolution: 1,
        };
        let vox = voxelize(&mesh, frame);
        assert_eq!(vox.voxels.len(), 1);
        let d = vox.voxels[0].density;
        assert!((d - 0.64 / 3.0).abs() < 1e-4, "{d}");
        for v in voxelize(
            &random_mesh(2, 200),
            GridFrame::for_mesh(&random_mesh(2, 200), 32),
        )
        .voxels
        {
            assert!((0.0..=1.0).contains(&v.density), "{}", v.density);
        }
    }

    #[test]
    fn each_mip_level_keeps_the_mean_density() {
        let mesh = random_mesh(3, 60);
        let frame = GridFrame::for_mesh(&mesh, 32);
        let vox = voxelize(&mesh, frame);
        let fine = isotropic::IsoLevel::build(&vox, 0).mean_density();
        assert!(fine > 0.0);
        for level in 1..frame.levels() {
            let t = isotropic::IsoLevel::build(&vox, level);
            assert_eq!(t.core(), 32 >> level);
            let m = t.mean_density();
            assert!(
                (m - fine).abs() < 1e-5 * fine,
                "level {level}: {m} vs {fine}"
            );
            // Every level equals 2x2x2 averaging of the level above.
            if level == 1 {
                let up = isotropic::IsoLevel::build(&vox, 0);
                let mut s = 0.0;
                for (di, dj, dk) in (0..8).map(|c| (c & 1, (c >> 1) & 1, c >> 2)) {
                    s += up.voxel_density(6 + di, 8 + dj, 10 + dk);
                }
                assert!((t.voxel_density(3, 4, 5) - s / 8.0).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn grid_frame_covers_the_mesh_with_a_margin() {
        let mesh = random_mesh(4, 10);
        let frame = GridFrame::for_mesh(&mesh, 64);
        let n = frame.resolution;
        for p in mesh.polygons.iter().flat_map(|p| p.verts.iter()) {
            let g = frame.core_from_flake(*p, n);
            assert!(g.min_element() >= 1.0 - 1e-3 && g.max_element() <= n as f32 - 1.0 + 1e-3);
        }
    }
}

#[cfg(test)]
mod margin_tests {
    use super::*;
    use crate::flake::Polygon;

    #[test]
    fn a_mesh_with_faces_on_its_own_bound_leaves_the_outer_voxels_empty() {
        // The six faces of a cube: every face lies on the mesh's bounding box.
        let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let faces = [
            [
                c(-1., -1., -1.),
                c(1., -1., -1.),
                c(1., 1., -1.),
                c(-1., 1., -1.),
            ],
            [
                c(-1., -1., 1.),
                c(1., -1., 1.),
                c(1., 1., 1.),
                c(-1., 1., 1.),
            ],
            [
                c(-1., -1., -1.),
                c(1., -1., -1.),
                c(1., -1., 1.),
                c(-1., -1., 1.),
            ],
            [
                c(-1., 1., -1.),
                c(1., 1., -1.),
                c(1., 1., 1.),
                c(-1., 1., 1.),
            ],
            [
                c(-1., -1., -1.),
                c(-1., 1., -1.),
                c(-1., 1., 1.),
                c(-1., -1., 1.),
            ],
            [
                c(1., -1., -1.),
                c(1., 1., -1.),
                c(1., 1., 1.),
                c(1., -1., 1.),
            ],
        ];
        let mesh = Mesh {
            polygons: faces.iter().map(|f| Polygon::new(f.to_vec())).collect(),
        };
        for n in [4u32, 8, 16, 32, 64, 128] {
            let frame = GridFrame::for_mesh(&mesh, n);
            let vox = voxelize(&mesh, frame);
            assert!(!vox.voxels.is_empty());
            for v in &vox.voxels {
                let ijk = [v.index % n, (v.index / n) % n, v.index / (n * n)];
                assert!(
                    ijk.iter().all(|&c| c >= 1 && c <= n - 2),
                    "n = {n}: voxel {ijk:?} on the outer layer"
                );
            }
            let cut = aniso::cut_level(&mesh, frame, 0);
            for p in &cut.pieces {
                let ijk = [p.voxel % n, (p.voxel / n) % n, p.voxel / (n * n)];
                assert!(
                    ijk.iter().all(|&c| c >= 1 && c <= n - 2),
                    "n = {n}: {ijk:?}"
                );
            }
        }
    }
}
