//! What the two anisotropic methods (docs/method.md §5 and §6) share: the
//! sub-polygons of one level cut straight from the polygons (no finest grid first),
//! the two sides of every polygon with their materials, and shading equation (20).
//!
//! # Units
//! A sub-polygon's relative area `S` is its area divided by the voxel's face area at
//! the finest level, and by the face area times the voxel's edge in finest edges
//! (`2^level`) at coarser ones. Then `S |V . N|` is an attenuation per unit length
//! measured in finest-voxel edges at every level, the unit the integrator marches in
//! (see [`super`]): a plate's optical depth across the flake is the same whichever
//! level draws it.
//!
//! # Two sides (§8 item 4)
//! Every polygon has two sides: the front (its normal `N`, the material's front colour)
//! and the back (`-N`, the back colour). Each side is its own shading entry, seen only
//! from its own half-space, so a polygon seen from behind shows its back colour; the
//! polygon's area enters the density once (`S |V . N|`).
//!
//! # Shading (20), with (17)'s isotropic term
//! A side of relative area `S` and unit normal `N_s` facing the eye adds
//! `S cos(beta) (I (Kd (C_i + C_d cos theta) + Ks cos^n alpha) + I_a C_d Kd)`, with
//! `cos beta = to_eye . N_s`, `cos theta = max(0, to_light . N_s)`, and `alpha` the
//! angle between the eye and the light mirrored about `N_s`. `Kd` is the side's colour
//! (white for snow) scaled by `[shading] c_diffuse`; `C_i` (`c_iso`) is the isotropic
//! scattering that (17) gives snow, kept so that the three methods shade snow with the
//! same terms. `Ks` and `n` are `[shading]`'s `c_specular` and `phong_exponent` for
//! snow, and the material's own (`Ks`, `Ns` of an MTL file) for other meshes.

use glam::Vec3;

use super::{clip, GridFrame};
use crate::config::ShadingDesc;
use crate::flake::{Material, Materials, Mesh};

/// One side's reflectance, resolved against `[shading]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Side {
    /// Linear RGB colour (the `Kd` of the side before `c_diffuse`).
    pub colour: Vec3,
    pub specular: f32,
    pub phong: f32,
}

impl Side {
    /// Bytes a stored side takes.
    pub const BYTES: usize = 20;
}

/// The distinct sides of a prototype's materials, and each material's (front, back)
/// side. Equal sides share an id, so that entries can merge by id.
#[derive(Debug, Clone)]
pub struct SideTable {
    /// Distinct sides; side 0 is the first material's front.
    pub sides: Vec<Side>,
    pub(super) of_material: Vec<(u32, u32)>,
    pub(super) of_polygon: Vec<u32>,
    /// Whether any side differs from snow's (so per-entry sides must be stored).
    pub coloured: bool,
}

impl SideTable {
    pub fn new(materials: &Materials, shading: &ShadingDesc) -> SideTable {
        let snow = Side {
            colour: Vec3::ONE,
            specular: shading.c_specular,
            phong: shading.phong_exponent,
        };
        let list: Vec<Material> = if materials.list.is_empty() {
            vec![Material::SNOW]
        } else {
            materials.list.clone()
        };
        let mut sides: Vec<Side> = Vec::new();
        let mut ids: std::collections::HashMap<[u32; 5], u32> = Default::default();
        let mut id = |s: Side| -> u32 {
            let key = [s.colour.x, s.colour.y, s.colour.z, s.specular, s.phong].map(f32::to_bits);
            *ids.entry(key).or_insert_with(|| {
                sides.push(s);
                sides.len() as u32 - 1
            })
        };
        let of_material = list
            .iter()
            .map(|m| {
                if *m == Material::SNOW {
                    (id(snow), id(snow))
                } else {
                    let side = |colour| Side {
                        colour,
                        specular: m.specular,
                        phong: m.phong_exponent,
                    };
                    (id(side(m.front)), id(side(m.back)))
                }
            })
            .collect();
        let coloured = sides.iter().any(|s| *s != snow);
        SideTable {
            sides,
            of_material,
            of_polygon: materials.of_polygon.clone(),
            coloured,
        }
    }

    /// Front and back side of polygon `p`.
    pub fn of(&self, p: u32) -> (u32, u32) {
        let m = self.of_polygon.get(p as usize).copied().unwrap_or(0) as usize;
        self.of_material
            .get(m)
            .copied()
            .unwrap_or(self.of_material[0])
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.sides.len() * Side::BYTES + self.of_material.len() * 8
    }
}

/// One polygon's piece inside one voxel of a level.
#[derive(Debug, Clone, Copy)]
pub struct SubPolygon {
    /// Linear index in the stored grid (halo included).
    pub voxel: u32,
    /// The polygon's unit normal (its front side's).
    pub normal: Vec3,
    /// Relative area `S` (see the module's units).
    pub area: f32,
    pub polygon: u32,
}

/// A level's stored grid and its sub-polygons, sorted by voxel then polygon.
pub struct LevelCut {
    /// Stored voxels per edge, halo included.
    pub n: u32,
    pub halo: u32,
    pub pieces: Vec<SubPolygon>,
}

/// Clips every polygon of `mesh` against the voxels of level `level` directly.
pub fn cut_level(mesh: &Mesh, frame: GridFrame, level: u32) -> LevelCut {
    let level = level.min(frame.levels() - 1);
    let core = frame.level_resolution(level);
    let halo = frame.halo(level);
    let n = core + 2 * halo;
    // Area in this level's face units, then per finest edge: divide by 2^level.
    let to_s = 1.0 / (1u64 << level) as f32;
    let mut pieces = Vec::new();
    super::cut_polygons(mesh, frame, core, |i, cut| {
        let normal = mesh.polygons[i].area_vector().normalize_or_zero();
        if normal == Vec3::ZERO {
            return;
        }
        for piece in cut.iter() {
            let area = clip::area_vector(&piece.verts).length() * to_s;
            if area.is_nan() || area <= 0.0 {
                continue;
            }
            let [x, y, z] = piece.voxel.map(|c| c + halo);
            pieces.push(SubPolygon {
                voxel: x + n * (y + n * z),
                normal,
                area,
                polygon: i as u32,
            });
        }
    });
    pieces.sort_by_key(|p| (p.voxel, p.polygon));
    LevelCut { n, halo, pieces }
}

/// Runs of `pieces` that share a voxel.
pub fn by_voxel(pieces: &[SubPolygon]) -> impl Iterator<Item = &[SubPolygon]> {
    pieces.chunk_by(|a, b| a.voxel == b.voxel)
}

/// What an anisotropic texture gives at one point for one view: the density along
/// the view and the emission per unit of incoming light and of ambient light.
#[derive(Debug, Clone, Copy, Default)]
pub struct AnisoSample {
    pub density: f32,
    /// Emission per unit direct light `I` (RGB).
    pub lit: Vec3,
    /// Emission per unit ambient light `I_a` (RGB).
    pub ambient: Vec3,
}

impl AnisoSample {
    /// The emission of (20) for light `light` reaching the point and ambient `ambient`.
    #[inline]
    pub fn emission(&self, light: f32, ambient: f32) -> Vec3 {
        self.lit * light + self.ambient * ambient
    }
}

/// Adds one side's term of (20), weighted by `w = S cos(beta)` (times any
/// interpolation weight), to `out`. `cos_theta = to_light . N_s` (signed),
/// `e_dot_l = to_eye . to_light`, `cos_beta = to_eye . N_s > 0`.
#[inline]
pub fn add_side(
    out: &mut AnisoSample,
    w: f32,
    cos_beta: f32,
    cos_theta: f32,
    e_dot_l: f32,
    side: &Side,
    shading: &ShadingDesc,
) {
    let diffuse = cos_theta.max(0.0);
    // to_eye . R with R the light direction mirrored about N_s.
    let cos_alpha = 2.0 * cos_theta * cos_beta - e_dot_l;
    let spec = if side.specular > 0.0 && cos_theta > 0.0 && cos_alpha > 0.0 {
        side.specular * cos_alpha.min(1.0).powf(side.phong)
    } else {
        0.0
    };
    out.lit +=
        w * (side.colour * (shading.c_iso + shading.c_diffuse * diffuse) + Vec3::splat(spec));
    out.ambient += w * shading.c_diffuse * side.colour;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::Polygon;

    #[test]
    fn a_level_cut_keeps_the_area_in_finest_units() {
        let mesh = Mesh {
            polygons: vec![Polygon::new(vec![
                Vec3::new(-1.0, -1.0, 0.1),
                Vec3::new(1.0, -1.0, 0.1),
                Vec3::new(1.0, 1.0, 0.3),
            ])],
        };
        let frame = GridFrame::for_mesh(&mesh, 16);
        let fine_face = frame.fine_voxel().powi(2);
        let exact = mesh.area() / fine_face;
        for level in 0..frame.levels() {
            let cut = cut_level(&mesh, frame, level);
            // S = A / L^3 with A in finest faces and L = 2^level finest edges.
            let total: f32 =
                cut.pieces.iter().map(|p| p.area).sum::<f32>() * (1u64 << (3 * level)) as f32;
            assert!(
                (total - exact).abs() < 1e-3 * exact,
                "level {level}: {total} vs {exact}"
            );
        }
    }
}
