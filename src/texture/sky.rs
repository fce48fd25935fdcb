//! Sky visibility of a level (issue 11, item 8; `[light] ambient_occlusion` with the
//! volume renderer; docs/method.md §12): for every cell of the level that may hold
//! density, the transmittance of the level's own density toward each of
//! [`DIRECTIONS`] fixed directions on the full sphere, stored as one byte per
//! direction per cell. A shaded sample reads its cell's row and weighs it by the
//! cosine of each direction to the sample's mean normal facing the eye:
//!
//! ```text
//! V(g, n) = sum_d max(0, n . d) T_d(cell of g) / sum_d max(0, n . d)
//! T_d     = exp(-gamma c(d) sum rho_d ds)       from a point of the cell toward d, the
//!                                               march starting SKIP voxels out
//! ```
//!
//! `T_d` of a cell is the density-weighted mean over [`POINTS`] jittered points in it;
//! `rho_d` is the density along `d` (the anisotropic types), `ds` in finest-voxel
//! edges, `c(d)` the level's calibration factor (`texture.calibration`, 1 without).
//! The march starts [`SKIP`] of the level's voxels away from the point: a volume
//! sample sits inside the blurred surface it stands for, and the first voxel of that
//! surface's own density is the surface itself, which does not hide the hemisphere it
//! faces (the geometry renderer's open plate sees `V = 1`). Without a normal (no
//! surface at the sample) `V` is the mean over all directions.

use glam::Vec3;
use rayon::prelude::*;

use super::profile::{cell_corner, depth_toward, hash01, occupied_cells};
use super::Texture;
use crate::texture::calibrate::Calibration;

/// Directions of the table, a Fibonacci spiral over the full sphere.
pub const DIRECTIONS: usize = 24;
/// Jittered points per cell whose transmittances are averaged.
pub const POINTS: usize = 4;
/// Voxels of the level skipped at the start of each march (see the module text).
pub const SKIP: f32 = 1.5;
/// Step of the marches, in the level's voxels.
const STEP: f32 = 0.5;

/// The table's directions (unit, flake space), the same for every level.
pub fn directions() -> [Vec3; DIRECTIONS] {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    std::array::from_fn(|i| {
        let z = 1.0 - (2.0 * i as f32 + 1.0) / DIRECTIONS as f32;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = golden * i as f32;
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    })
}

/// A direction, its [`Texture::facing`] weights and its depth factor.
type Along = (Vec3, Vec<(u32, f32)>, f32);

/// One level's sky visibility table.
#[derive(Debug, Clone, PartialEq)]
pub struct SkyTable {
    /// Stored voxels per edge of the level (halo included).
    n: u32,
    /// Linear indices `i + n (j + n k)` of the cells in the table, increasing.
    cells: Vec<u32>,
    /// `DIRECTIONS` transmittances per cell, `round(255 T)`.
    values: Vec<u8>,
}

impl SkyTable {
    /// The table of `texture` (a level of `fine_per_voxel` finest edges per voxel) at
    /// `gamma`, its density scaled along each direction by `calibration`'s factor.
    /// Deterministic: the cells are split over threads in a fixed order.
    pub fn build(
        texture: &Texture,
        fine_per_voxel: f32,
        gamma: f32,
        calibration: Option<&Calibration>,
    ) -> SkyTable {
        let n = texture.resolution();
        let (cells, bounds) = occupied_cells(texture);
        let Some(bounds) = bounds else {
            return SkyTable {
                n,
                cells,
                values: Vec::new(),
            };
        };
        let dirs = directions();
        let per_dir: Vec<Along> = dirs
            .iter()
            .map(|d| {
                let mut w = Vec::new();
                texture.facing(*d, &mut w);
                let c = calibration.map_or(1.0, |c| c.factor(*d));
                (*d, w, gamma * c * fine_per_voxel)
            })
            .collect();
        let values: Vec<u8> = cells
            .par_chunks(64)
            .flat_map_iter(|chunk| {
                let mut out = Vec::with_capacity(chunk.len() * DIRECTIONS);
                for &cell in chunk {
                    let c = cell_corner(cell, n);
                    let points: [Vec3; POINTS] = std::array::from_fn(|p| {
                        let id = cell.wrapping_mul(POINTS as u32).wrapping_add(p as u32);
                        c + Vec3::new(hash01(id, 21), hash01(id, 22), hash01(id, 23))
                    });
                    for (d, weights, g) in &per_dir {
                        let (mut num, mut den) = (0.0f32, 0.0f32);
                        for p in &points {
                            let rho = texture.density(*p, *d, weights);
                            let depth = depth_toward(texture, *p, *d, weights, bounds, STEP, SKIP);
                            let t = (-g * depth).exp();
                            num += rho * t;
                            den += rho;
                        }
                        let t = if den > 0.0 {
                            num / den
                        } else {
                            // No density at the points: their plain mean would do, but
                            // nothing is emitted there either.
                            1.0
                        };
                        out.push((t.clamp(0.0, 1.0) * 255.0).round() as u8);
                    }
                }
                out
            })
            .collect();
        SkyTable { n, cells, values }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.cells.len() * 4 + self.values.len() + std::mem::size_of::<Self>()
    }

    /// Cells in the table.
    pub fn cells(&self) -> usize {
        self.cells.len()
    }

    /// The transmittances of the cell holding grid point `g`, if it is in the table.
    fn row(&self, g: Vec3) -> Option<&[u8]> {
        let n = self.n as i64;
        let (i, j, k) = (g.x.floor() as i64, g.y.floor() as i64, g.z.floor() as i64);
        if i < 0 || j < 0 || k < 0 || i >= n || j >= n || k >= n {
            return None;
        }
        let key = (i + n * (j + n * k)) as u32;
        let at = self.cells.binary_search(&key).ok()?;
        Some(&self.values[at * DIRECTIONS..(at + 1) * DIRECTIONS])
    }

    /// `V(g, n)` of the module text: the cosine-weighted mean transmittance about the
    /// unit `normal` (flake space), or the plain mean without one; 1 outside the
    /// table's cells.
    pub fn visibility(&self, g: Vec3, normal: Option<Vec3>) -> f32 {
        let Some(row) = self.row(g) else {
            return 1.0;
        };
        let (mut num, mut den) = (0.0f32, 0.0f32);
        match normal {
            Some(nrm) => {
                for (d, &v) in directions().iter().zip(row) {
                    let w = nrm.dot(*d).max(0.0);
                    num += w * v as f32;
                    den += w;
                }
            }
            None => {
                for &v in row {
                    num += v as f32;
                    den += 1.0;
                }
            }
        }
        if den > 0.0 {
            num / (255.0 * den)
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_directions_are_unit_and_balanced() {
        let d = directions();
        let sum: Vec3 = d.iter().copied().sum();
        assert!(sum.length() < 0.05 * DIRECTIONS as f32, "{sum}");
        for v in d {
            assert!((v.length() - 1.0).abs() < 1e-5);
        }
        // The cosine weights about any axis cover about half the set.
        for nrm in [
            Vec3::X,
            Vec3::Y,
            -Vec3::Z,
            Vec3::new(0.3, 0.5, -0.8).normalize(),
        ] {
            let up = d.iter().filter(|v| v.dot(nrm) > 0.0).count();
            assert!((9..=15).contains(&up), "{nrm}: {up}");
        }
    }

    #[test]
    fn a_table_is_deterministic_and_bounded() {
        let desc = crate::config::parse(
            "[snow]\nprototypes = 2\n[texture]\nmethod = \"improved\"\nresolution = 16\n[shading]\ngamma = 3",
            std::path::Path::new("t.toml"),
        )
        .unwrap();
        let protos = std::sync::Arc::new(crate::flake::generate_prototypes(&desc.snow, desc.seed));
        let cache = crate::cache::TextureCache::new(protos, &desc.texture, &desc.shading);
        let fine = cache.get(1, 0);
        let a = SkyTable::build(&fine, 1.0, 3.0, None);
        let b = SkyTable::build(&fine, 1.0, 3.0, None);
        assert_eq!(a, b);
        assert!(a.cells() > 0 && a.bytes() > a.cells() * DIRECTIONS);
        // Some directions are hidden somewhere; at gamma 0 none is.
        assert!(a.values.iter().any(|&v| v < 255));
        let clear = SkyTable::build(&fine, 1.0, 0.0, None);
        assert!(clear.values.iter().all(|&v| v == 255));
        let g = Vec3::splat(0.5 * fine.resolution() as f32);
        for nrm in [None, Some(Vec3::Z), Some(-Vec3::X)] {
            let v = a.visibility(g, nrm);
            assert!((0.0..=1.0).contains(&v), "{v}");
        }
        assert_eq!(a.visibility(Vec3::splat(-3.0), Some(Vec3::Z)), 1.0);
    }
}
