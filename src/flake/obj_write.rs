//! Wavefront OBJ writer: a prototype's polygons (and their two-sided materials) as
//! text that [`super::obj`] reads back to the same polygons, fan-triangulated.
//!
//! - Vertices are shared: equal positions (bit for bit) are written once, in first-
//!   seen order, each coordinate printed in the shortest form that parses back to the
//!   same `f32`.
//! - One `f` line per polygon, in the mesh's order and winding.
//! - Materials: when the mesh is not all snow and a material library is named, every
//!   change of material gets a `usemtl m<index>` line (`m<index>` is the entry of
//!   [`Materials::list`]); polygons before the first change are snow and need none.
//!   A polygon whose material index is missing is snow, written as `usemtl snow` when
//!   it follows a coloured one. Without a library name no `usemtl` is written (the
//!   reader refuses names no library defines), so every polygon reads back as snow.
//! - [`write_mtl`] writes each material's `Kd` (front), the reader's `Kd_back`
//!   extension (back), `Ks` (the specular coefficient on all three channels) and `Ns`
//!   (the Phong exponent), so the reader gives back the same [`Material`]; snow is
//!   `Kd 1 1 1`, `Ks 1 1 1`, `Ns 1`, which reads back as [`Material::SNOW`].
//! - The pieces are public for `snowfall export` (`crate::export`), which writes many
//!   placed flakes into one file: [`share_vertices`], [`write_faces`] (indices after
//!   the vertices already in the file) and [`write_material`].

use std::collections::HashMap;
use std::fmt::Write;

use glam::Vec3;

use super::{Material, Materials, Mesh};

/// A mesh's polygon corners with equal positions (bit for bit) shared: the distinct
/// positions in first-seen order, and each polygon's corners as 0-based indices into
/// them, in the mesh's order and winding.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SharedVertices {
    pub positions: Vec<Vec3>,
    pub faces: Vec<Vec<u32>>,
}

/// The shared vertices of `mesh` (see [`SharedVertices`]).
pub fn share_vertices(mesh: &Mesh) -> SharedVertices {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut faces = Vec::with_capacity(mesh.polygons.len());
    for p in &mesh.polygons {
        let mut face = Vec::with_capacity(p.verts.len());
        for v in &p.verts {
            let key = v.to_array().map(f32::to_bits);
            let i = *index.entry(key).or_insert_with(|| {
                positions.push(*v);
                positions.len() as u32 - 1
            });
            face.push(i);
        }
        faces.push(face);
    }
    SharedVertices { positions, faces }
}

/// Appends the `f` lines of `faces` (0-based indices, written 1-based after the
/// `offset` vertices earlier in the file). Before polygon `i`, `material(i, current)`
/// names the material it needs (`None`: no statement needed); a `usemtl` line is
/// written whenever that differs from the one in effect, `current`, which is updated.
pub fn write_faces<S: AsRef<str>>(
    out: &mut String,
    faces: &[Vec<u32>],
    offset: usize,
    current: &mut Option<String>,
    mut material: impl FnMut(usize, Option<&str>) -> Option<S>,
) {
    for (i, face) in faces.iter().enumerate() {
        if let Some(name) = material(i, current.as_deref()) {
            let name = name.as_ref();
            if current.as_deref() != Some(name) {
                let _ = writeln!(out, "usemtl {name}");
                *current = Some(name.to_string());
            }
        }
        out.push('f');
        for &v in face {
            let _ = write!(out, " {}", v as usize + offset + 1);
        }
        out.push('\n');
    }
}

/// The OBJ text of `mesh`; `mtl_name` is the material library to name (`mtllib`),
/// written by [`write_mtl`] next to the OBJ file.
pub fn write_obj(mesh: &Mesh, materials: &Materials, mtl_name: Option<&str>) -> String {
    let mut out = String::new();
    let corners = mesh.vertex_count();
    let _ = writeln!(
        out,
        "# snowfall prototype: {} polygons, {corners} polygon vertices",
        mesh.polygons.len()
    );
    let coloured = !materials.is_snow();
    let library = mtl_name.filter(|_| coloured);
    if let Some(name) = library {
        let _ = writeln!(out, "mtllib {name}");
    }
    let shared = share_vertices(mesh);
    for v in &shared.positions {
        let _ = writeln!(out, "v {} {} {}", v.x, v.y, v.z);
    }
    // `None` until the first usemtl: the reader's snow.
    let mut current: Option<String> = None;
    write_faces(&mut out, &shared.faces, 0, &mut current, |i, current| {
        library?;
        let m = materials
            .of_polygon
            .get(i)
            .copied()
            .filter(|&m| (m as usize) < materials.list.len());
        match m {
            Some(m) if materials.list[m as usize] != Material::SNOW || current.is_some() => {
                Some(format!("m{m}"))
            }
            None if current.is_some() => Some("snow".to_string()),
            _ => None,
        }
    });
    out
}

/// Appends one MTL entry: `newmtl name`, `Kd` (front), `Kd_back` (back, the reader's
/// extension), `Ks` (the specular coefficient on all three channels) and `Ns`.
pub fn write_material(out: &mut String, name: &str, m: &Material) {
    let _ = writeln!(out, "newmtl {name}");
    let _ = writeln!(out, "Kd {} {} {}", m.front.x, m.front.y, m.front.z);
    let _ = writeln!(out, "Kd_back {} {} {}", m.back.x, m.back.y, m.back.z);
    let s = m.specular;
    let _ = writeln!(out, "Ks {s} {s} {s}");
    let _ = writeln!(out, "Ns {}", m.phong_exponent);
}

/// The MTL text of `materials`: `newmtl m<index>` per entry of the list, then `snow`.
pub fn write_mtl(materials: &Materials) -> String {
    let mut out = String::from(MTL_HEADER);
    for (i, m) in materials.list.iter().enumerate() {
        write_material(&mut out, &format!("m{i}"), m);
    }
    write_material(&mut out, "snow", &Material::SNOW);
    out
}

/// The first line of every MTL file written here.
pub const MTL_HEADER: &str = "# snowfall materials: Kd front, Kd_back back (snowfall extension)\n";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::obj::parse_obj;
    use crate::flake::Polygon;
    use glam::Vec3;
    use std::path::Path;

    /// Writes `mesh`, reads it back, and checks every polygon's fan triangles (same
    /// vertices bit for bit, same area) and material.
    fn round_trip(mesh: &Mesh, materials: &Materials) {
        let obj = write_obj(mesh, materials, Some("m.mtl"));
        let mtl = write_mtl(materials);
        let model = parse_obj(&obj, Path::new("p.obj"), &mut |name| {
            assert_eq!(name, "m.mtl");
            Ok(mtl.clone())
        })
        .unwrap_or_else(|e| panic!("{e}\n{obj}"));
        assert_eq!(model.dropped_degenerate, 0);
        let triangles: usize = mesh.polygons.iter().map(|p| p.verts.len() - 2).sum();
        assert_eq!(model.mesh.polygons.len(), triangles);
        let mut t = 0;
        for (i, p) in mesh.polygons.iter().enumerate() {
            let mut area = 0.0;
            for k in 1..p.verts.len() - 1 {
                let tri = &model.mesh.polygons[t];
                assert_eq!(tri.verts, vec![p.verts[0], p.verts[k], p.verts[k + 1]]);
                let read = match model.material[t] {
                    Some(m) => {
                        let m = &model.materials[m as usize];
                        Material {
                            front: m.front,
                            back: m.back,
                            specular: m.specular,
                            phong_exponent: m.phong_exponent,
                        }
                    }
                    None => Material::SNOW,
                };
                assert_eq!(&read, materials.of(i), "polygon {i}");
                area += tri.area();
                t += 1;
            }
            assert!((area - p.area()).abs() <= 1e-5 * p.area(), "polygon {i}");
        }
        assert!((model.mesh.area() - mesh.area()).abs() <= 1e-5 * mesh.area());
    }

    #[test]
    fn written_meshes_read_back_to_the_same_polygons_and_materials() {
        let desc = crate::config::parse(
            "[snow]\nprototypes = 3\n[snow.mix]\ndendrite = 1\nplate = 1\naggregate = 1",
            Path::new("t.toml"),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        for p in crate::flake::generate_prototypes(&desc.snow, desc.seed) {
            assert!(p.mesh.polygons.iter().any(|q| q.verts.len() > 3));
            round_trip(&p.mesh, &p.materials);
            assert!(!write_obj(&p.mesh, &p.materials, Some("m.mtl")).contains("usemtl"));
        }
        let (mesh, materials) = crate::flake::helix::helix(8.0);
        round_trip(&mesh, &materials);
        let obj = write_obj(&mesh, &materials, Some("helix.mtl"));
        assert!(obj.contains("mtllib helix.mtl\n") && obj.contains("usemtl m0\n"));
        assert!(write_mtl(&materials).contains("Kd_back 0.8 0.1 0.1\n"));
    }

    #[test]
    fn snow_after_a_coloured_polygon_switches_back_to_snow() {
        let tri = |x: f32| {
            Polygon::new(vec![
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(x + 1.0, 0.0, 0.1),
                Vec3::new(x, 1.0, 1e-7),
            ])
        };
        let red = Material {
            front: Vec3::new(1.0, 0.0, 0.0),
            back: Vec3::new(0.0, 0.0, 1.0 / 3.0),
            specular: 0.25,
            phong_exponent: 12.5,
        };
        let mesh = Mesh {
            polygons: (0..5).map(|i| tri(i as f32 * 0.1)).collect(),
        };
        // Snow (by index), red, snow (an index past the list), red, snow (no entry).
        let materials = Materials {
            list: vec![Material::SNOW, red],
            of_polygon: vec![0, 1, 7, 1],
        };
        round_trip(&mesh, &materials);
        let obj = write_obj(&mesh, &materials, Some("m.mtl"));
        assert_eq!(obj.matches("usemtl").count(), 4, "{obj}");
        // Without a library every polygon is written as snow.
        assert!(!write_obj(&mesh, &materials, None).contains("usemtl"));
    }
}
