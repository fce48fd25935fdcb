//! The snowflake-specific (isotropic) 3D texture of docs/method.md §3: per voxel
//! a projected-area density and a combined normal, the mip chain by 2x2x2 averaging,
//! shading by (17).
//!
//! Settled here (§8):
//! - item 5, normals that survive averaging: a voxel stores the area-weighted normal
//!   tensor `M = sum A n n^T` instead of a signed normal sum. `n` and `-n` add up
//!   instead of cancelling, and averaging `M` is linear, so the mip chain and trilinear
//!   lookups keep a usable normal direction. Shading reads the normalised tensor
//!   `T = M / tr(M)`: `cos phi = sqrt(L^T T L)` (exactly `|n . L|` for one normal: both
//!   sides of a thin crystal reflect) and `cos zeta = 2 H^T T H - 1` with `H` the half
//!   vector of light and eye (exactly the Phong angle between mirrored light and eye
//!   for a normal in the plane of light and eye).
//! - item 6: each axis shadow counts overlapping polygons once (see `clip::union_area`),
//!   so a density never exceeds 1.
//! - Level `l` is the mean of `2^l x 2^l x 2^l` blocks of the finest grid, which is the
//!   repeated 2x2x2 averaging of figure 17 done in one pass; it keeps the mean density.

use glam::Vec3;

use super::Voxelization;
use crate::config::ShadingDesc;

/// One level of an isotropic texture: dense grids of density and normal tensor.
///
/// Coarse levels are stored with a halo of one empty voxel on every side (see
/// [`super::GridFrame::halo`]): the trilinear reconstruction then falls to 0 over one voxel
/// outside the texture instead of ending in a hard edge, and integrates to exactly
/// the voxels' total. Sampled by one ray per pixel, such a soft texture a few pixels
/// wide adds the same light wherever it falls between pixel centres, where a hard
/// edge would be hit by more or fewer pixel centres (see `scene`).
#[derive(Debug, Clone)]
pub struct IsoLevel {
    /// Stored resolution (voxels per edge), halo included.
    pub n: u32,
    /// Empty voxels around the texture on each side.
    pub halo: u32,
    /// Level index (0 = finest).
    pub level: u32,
    pub(super) density: Vec<f32>,
    pub(super) tensor: Vec<[f32; 6]>,
    /// 1 where a trilinear lookup in this voxel can see a non-zero voxel (the
    /// occupancy dilated by one voxel): lets the march skip empty space cheaply.
    pub(super) occupied: Vec<u8>,
    pub(super) peak: f32,
    /// Area-weighted colour sums per voxel, for meshes that are not all snow.
    pub(super) colour: Option<Vec<[f32; 3]>>,
}

/// Bytes one stored voxel takes: density, normal tensor, occupancy flag.
pub const BYTES_PER_VOXEL: usize = 4 + 24 + 1;

/// The 8 voxels and weights of a trilinear lookup, clamped to the grid's edge voxels.
struct Corners {
    index: [usize; 8],
    weight: [f32; 8],
}

impl IsoLevel {
    /// Level `level` from the finest voxelization (block mean over `2^level` voxels).
    pub fn build(vox: &Voxelization, level: u32) -> IsoLevel {
        let n0 = vox.frame.resolution;
        let level = level.min(vox.frame.levels() - 1);
        let halo = vox.frame.halo(level);
        let core = n0 >> level;
        let n = core + 2 * halo;
        let cells = (n as usize).pow(3);
        let mut density = vec![0.0f32; cells];
        let mut tensor = vec![[0.0f32; 6]; cells];
        let mut colour = vox.coloured.then(|| vec![[0.0f32; 3]; cells]);
        let scale = 1.0 / (1u64 << (3 * level)) as f32;
        for v in &vox.voxels {
            let i = v.index % n0;
            let j = (v.index / n0) % n0;
            let k = v.index / (n0 * n0);
            let (ci, cj, ck) = (
                (i >> level) + halo,
                (j >> level) + halo,
                (k >> level) + halo,
            );
            let c = (ci + n * (cj + n * ck)) as usize;
            density[c] += v.density * scale;
            for (t, s) in tensor[c].iter_mut().zip(v.tensor) {
                *t += s * scale;
            }
            if let Some(colour) = colour.as_mut() {
                for (t, s) in colour[c].iter_mut().zip(v.colour) {
                    *t += s * scale;
                }
            }
        }
        IsoLevel::from_parts(n, halo, level, density, tensor, colour)
    }

    /// A level from its stored grids (`n^3` voxels each, index order of [`super`]);
    /// the occupancy and the peak density are derived from them.
    pub(super) fn from_parts(
        n: u32,
        halo: u32,
        level: u32,
        density: Vec<f32>,
        tensor: Vec<[f32; 6]>,
        colour: Option<Vec<[f32; 3]>>,
    ) -> IsoLevel {
        let occupied = dilated_occupancy(&density, n);
        let peak = density.iter().copied().fold(0.0, f32::max);
        IsoLevel {
            n,
            halo,
            peak,
            colour,
            level,
            density,
            tensor,
            occupied,
        }
    }

    pub fn bytes(&self) -> usize {
        self.density.len() * BYTES_PER_VOXEL + self.colour.as_ref().map_or(0, |c| c.len() * 12)
    }

    /// Voxels per edge without the halo.
    pub fn core(&self) -> u32 {
        self.n - 2 * self.halo
    }

    /// Mean density over the voxels of this level (the halo, always empty, excluded).
    pub fn mean_density(&self) -> f64 {
        self.density.iter().map(|&d| d as f64).sum::<f64>() / (self.core() as f64).powi(3)
    }

    /// Density of voxel `(i, j, k)` of the level (halo excluded from the indexing).
    pub fn voxel_density(&self, i: u32, j: u32, k: u32) -> f32 {
        let h = self.halo;
        self.density[((i + h) + self.n * ((j + h) + self.n * (k + h))) as usize]
    }

    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        let n = self.n as f32;
        if !(g.x >= 0.0 && g.y >= 0.0 && g.z >= 0.0 && g.x < n && g.y < n && g.z < n) {
            return false;
        }
        let (i, j, k) = (g.x as u32, g.y as u32, g.z as u32);
        self.occupied[(i + self.n * (j + self.n * k)) as usize] != 0
    }

    #[inline]
    fn corners(&self, g: Vec3) -> Corners {
        let p = g - Vec3::splat(0.5);
        let f = p.floor();
        let t = p - f;
        let (i0, j0, k0) = (f.x as i64, f.y as i64, f.z as i64);
        let n = self.n as i64;
        let mut index = [0usize; 8];
        let mut weight = [0.0f32; 8];
        for c in 0..8 {
            let (di, dj, dk) = ((c & 1) as i64, ((c >> 1) & 1) as i64, ((c >> 2) & 1) as i64);
            // Clamp to the edge voxels, which are empty (halo or margin): the outer half
            // voxel reads 0 and the interpolant integrates to the voxels' total.
            let i = (i0 + di).clamp(0, n - 1);
            let j = (j0 + dj).clamp(0, n - 1);
            let k = (k0 + dk).clamp(0, n - 1);
            let wx = if di == 1 { t.x } else { 1.0 - t.x };
            let wy = if dj == 1 { t.y } else { 1.0 - t.y };
            let wz = if dk == 1 { t.z } else { 1.0 - t.z };
            index[c] = (i + n * (j + n * k)) as usize;
            weight[c] = wx * wy * wz;
        }
        Corners { index, weight }
    }

    /// Trilinear density alone at grid point `g` (0 outside the grid): what the march
    /// toward the light needs, without the tensor and colour of [`IsoLevel::lookup`].
    #[inline]
    pub fn density(&self, g: Vec3) -> f32 {
        if !self.maybe_occupied(g) {
            return 0.0;
        }
        let c = self.corners(g);
        let mut density = 0.0;
        for i in 0..8 {
            let w = c.weight[i];
            if w != 0.0 {
                density += self.density[c.index[i]] * w;
            }
        }
        density
    }

    /// Trilinear density and normal tensor at grid point `g` (0 outside the grid).
    #[inline]
    pub fn lookup(&self, g: Vec3) -> IsoSample {
        let mut out = IsoSample {
            density: 0.0,
            tensor: [0.0; 6],
            colour: Vec3::ONE,
        };
        if !self.maybe_occupied(g) {
            return out;
        }
        let c = self.corners(g);
        for i in 0..8 {
            let w = c.weight[i];
            if w == 0.0 {
                continue;
            }
            out.density += self.density[c.index[i]] * w;
            for (a, b) in out.tensor.iter_mut().zip(self.tensor[c.index[i]]) {
                *a += b * w;
            }
        }
        if let Some(colour) = &self.colour {
            // Area-weighted sums over the interpolated area (the tensor's trace).
            let mut sum = Vec3::ZERO;
            for i in 0..8 {
                sum += Vec3::from_array(colour[c.index[i]]) * c.weight[i];
            }
            let area = out.tensor[0] + out.tensor[1] + out.tensor[2];
            out.colour = if area > 0.0 { sum / area } else { Vec3::ONE };
        }
        out
    }

    /// The largest voxel density (found once, when the level is built).
    pub fn peak_density(&self) -> f32 {
        self.peak
    }
}

/// 1 where a voxel of the `n^3` grid `density` or one of its 26 neighbours has a
/// positive density.
fn dilated_occupancy(density: &[f32], n: u32) -> Vec<u8> {
    let mut occupied = vec![0u8; density.len()];
    let ni = n as i64;
    for k in 0..ni {
        for j in 0..ni {
            for i in 0..ni {
                if density[(i + ni * (j + ni * k)) as usize] <= 0.0 {
                    continue;
                }
                for dk in -1..=1 {
                    for dj in -1..=1 {
                        for di in -1..=1 {
                            let (x, y, z) = (i + di, j + dj, k + dk);
                            if x >= 0 && y >= 0 && z >= 0 && x < ni && y < ni && z < ni {
                                occupied[(x + ni * (y + ni * z)) as usize] = 1;
                            }
                        }
                    }
                }
            }
        }
    }
    occupied
}

/// An isotropic texture's values at one point.
#[derive(Debug, Clone, Copy)]
pub struct IsoSample {
    pub density: f32,
    /// Area-weighted normal tensor, `[xx, yy, zz, xy, xz, yz]`.
    pub tensor: [f32; 6],
    /// Mean colour of the polygons here, both sides mixed (white for snow).
    pub colour: Vec3,
}

/// `v^T M v` for a symmetric tensor stored as `[xx, yy, zz, xy, xz, yz]`.
#[inline]
pub fn quadratic_form(m: &[f32; 6], v: Vec3) -> f32 {
    m[0] * v.x * v.x
        + m[1] * v.y * v.y
        + m[2] * v.z * v.z
        + 2.0 * (m[3] * v.x * v.y + m[4] * v.x * v.z + m[5] * v.y * v.z)
}

/// The bracket of (17) for a normal distribution given by tensor `m`:
/// `I (C_i + C_d cos phi + C_r cos^n zeta) + I_a C_d`.
#[inline]
pub fn shade_tensor(
    m: &[f32; 6],
    to_light: Vec3,
    to_eye: Vec3,
    light: f32,
    ambient: f32,
    s: &ShadingDesc,
) -> f32 {
    let trace = m[0] + m[1] + m[2];
    let (cos_phi, cos_zeta) = if trace > 0.0 {
        let inv = 1.0 / trace;
        let cos_phi = (quadratic_form(m, to_light) * inv).max(0.0).sqrt();
        let h = (to_light + to_eye).normalize_or_zero();
        let cos_zeta = (2.0 * quadratic_form(m, h) * inv - 1.0).max(0.0);
        (cos_phi.min(1.0), cos_zeta.min(1.0))
    } else {
        (0.0, 0.0)
    };
    // For n = 0 this is 1 where cos zeta > 0 and 0 elsewhere: the limit n -> 0+.
    let spec = if s.c_specular > 0.0 && cos_zeta > 0.0 {
        cos_zeta.powf(s.phong_exponent)
    } else {
        0.0
    };
    light * (s.c_iso + s.c_diffuse * cos_phi + s.c_specular * spec) + ambient * s.c_diffuse
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::{Mesh, Polygon};
    use crate::texture::{voxelize, GridFrame};

    fn plate(z: f32, flip: bool) -> Polygon {
        let mut v = vec![
            Vec3::new(-1.0, -1.0, z),
            Vec3::new(1.0, -1.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(-1.0, 1.0, z),
        ];
        if flip {
            v.reverse();
        }
        Polygon::new(v)
    }

    fn shading() -> ShadingDesc {
        ShadingDesc {
            c_iso: 0.0,
            c_diffuse: 1.0,
            c_specular: 0.0,
            phong_exponent: 10.0,
            gamma: 1.0,
            albedo: Vec3::ONE,
        }
    }

    #[test]
    fn opposite_plates_keep_a_usable_normal() {
        // Two plates a hair apart, facing opposite ways, land in the same voxels.
        let mesh = Mesh {
            polygons: vec![plate(0.01, false), plate(0.02, true)],
        };
        let frame = GridFrame {
            half_extent: 2.0,
            resolution: 8,
        };
        let vox = voxelize(&mesh, frame);
        for level in 0..frame.levels() {
            let t = IsoLevel::build(&vox, level);
            let g = frame.grid_from_flake(Vec3::new(0.9, -0.7, 0.015), level);
            let s = shading();
            let sample = t.lookup(g);
            assert!(sample.density > 0.0, "level {level}");
            let lit = shade_tensor(&sample.tensor, Vec3::Z, Vec3::Z, 1.0, 0.0, &s);
            // Light along the normal: full diffuse; edge-on: none.
            assert!((lit - 1.0).abs() < 1e-4, "level {level}: {lit}");
            let edge = shade_tensor(&sample.tensor, Vec3::X, Vec3::Z, 1.0, 0.0, &s);
            assert!(edge.abs() < 1e-4, "level {level}: {edge}");
        }
    }

    #[test]
    fn quadratic_form_of_one_normal_is_its_cosine_squared() {
        let n = Vec3::new(0.3, -0.5, 0.8).normalize();
        let m = [
            n.x * n.x,
            n.y * n.y,
            n.z * n.z,
            n.x * n.y,
            n.x * n.z,
            n.y * n.z,
        ];
        let l = Vec3::new(-0.2, 0.9, 0.1).normalize();
        assert!((quadratic_form(&m, l) - n.dot(l).powi(2)).abs() < 1e-6);
    }
}
