//! The two-sided triangle helix of the source's figures 27 to 29 (docs/method.md
//! §7): small horizontal triangles along a helix around the flake-space y axis,
//! green on their upper (front) side and red below, the radius growing downward. Seen
//! from the side, the upper turns show their red undersides, the lower turns their
//! green tops, and the turns at eye level are edge-on: the test shape for direction-
//! dependent density and colour. An isotropic texture mixes both sides everywhere.
//!
//! Units: millimetres; the helix fits in a cube of edge `size_mm`.

use glam::Vec3;

use super::{Material, Materials, Mesh, Polygon};

/// Green on top (the side the normal, +y, points to), red below.
pub const HELIX_MATERIAL: Material = Material {
    front: Vec3::new(0.1, 0.8, 0.1),
    back: Vec3::new(0.8, 0.1, 0.1),
    specular: 0.0,
    phong_exponent: 1.0,
};

/// Triangles per turn and turns of the helix.
const PER_TURN: usize = 24;
const TURNS: usize = 4;

/// The helix mesh and its materials, fitting a cube of edge `size_mm`.
pub fn helix(size_mm: f32) -> (Mesh, Materials) {
    let half = 0.5 * size_mm;
    let count = PER_TURN * TURNS;
    let (r_top, r_bottom) = (0.35 * half, 0.9 * half);
    let mut polygons = Vec::with_capacity(count);
    for i in 0..count {
        let s = i as f32 / (count - 1) as f32;
        let y = half * 0.9 * (1.0 - 2.0 * s);
        let r = r_top + (r_bottom - r_top) * s;
        let theta = i as f32 * std::f32::consts::TAU / PER_TURN as f32;
        let d = 0.5 * std::f32::consts::TAU / PER_TURN as f32;
        let at = |radius: f32, angle: f32| Vec3::new(radius * angle.cos(), y, radius * angle.sin());
        // Counter-clockwise seen from above (+y): the normal points up.
        polygons.push(Polygon::new(vec![
            at(r * 0.55, theta),
            at(r, theta - d),
            at(r, theta + d),
        ]));
        if polygons.last().is_some_and(|p| p.normal().y < 0.0) {
            if let Some(p) = polygons.last_mut() {
                p.verts.reverse();
            }
        }
    }
    let materials = Materials {
        list: vec![HELIX_MATERIAL],
        of_polygon: vec![0; polygons.len()],
    };
    (Mesh { polygons }, materials)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangles_face_up_fit_the_cube_and_widen_downward() {
        let (mesh, materials) = helix(8.0);
        assert_eq!(mesh.polygons.len(), PER_TURN * TURNS);
        assert!(super::super::validate_mesh(&mesh).is_ok());
        for p in &mesh.polygons {
            assert!((p.normal() - Vec3::Y).length() < 1e-5);
            assert!(p.verts.iter().all(|v| v.abs().max_element() <= 4.0));
        }
        let radius = |p: &Polygon| p.verts[1].x.hypot(p.verts[1].z);
        assert!(radius(&mesh.polygons[0]) < radius(&mesh.polygons[mesh.polygons.len() - 1]));
        assert!(!materials.is_snow());
        assert_eq!(materials.of(5).front, HELIX_MATERIAL.front);
    }
}
