//! Turn an OBJ mesh into 3D textures and query one: the density a ray meets along two
//! directions, and the surface normal the texture holds, at every level of detail.
//!
//! ```sh
//! cargo run --release --example mesh_texture
//! ```

use std::sync::Arc;

use glam::Vec3;
use snowfall::config::Method;
use snowfall::{mesh_prototype, parse_config, TextureCache};

/// A square plate in the z = 0 plane (two triangles), as an OBJ file would hold it.
const PLATE_OBJ: &str = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n";

fn main() -> snowfall::Result<()> {
    // Step 1: the mesh, scaled so its largest dimension is 4 mm and centred.
    let dir = std::env::temp_dir().join("snowfall-example-mesh");
    std::fs::create_dir_all(&dir).map_err(|e| snowfall::Error::io(&dir, &e))?;
    let obj = dir.join("plate.obj");
    std::fs::write(&obj, PLATE_OBJ).map_err(|e| snowfall::Error::io(&obj, &e))?;
    let prototype = mesh_prototype(&obj, 4.0)?;
    println!(
        "{}: {} polygons, {:.2} mm^2",
        obj.display(),
        prototype.mesh.polygons.len(),
        prototype.mesh.area()
    );

    // Step 2: a cache of its textures for each method, at a finest resolution of 16.
    let desc = parse_config("[texture]\nresolution = 16", &dir.join("scene.toml"))?;
    for method in [Method::Isotropic, Method::Basic, Method::Improved] {
        let mut texture_desc = desc.texture.clone();
        texture_desc.method = method;
        let cache = TextureCache::new(
            Arc::new(vec![prototype.clone()]),
            &texture_desc,
            &desc.shading,
        );
        let frame = cache.frame(0);
        println!("{}:", snowfall::config::method_name(method));
        // Step 3: every level, queried at the plate's centre (flake space, mm).
        for level in 0..frame.levels() {
            let texture = cache.get(0, level);
            let g = frame.grid_from_flake(Vec3::ZERO, level);
            let mut weights = Vec::new();
            let mut density = |dir: Vec3| {
                texture.facing(dir, &mut weights);
                texture.density(g, dir, &weights)
            };
            let (face_on, edge_on) = (density(Vec3::Z), density(Vec3::X));
            let normal = texture.normal(g, Vec3::new(0.3, 0.2, 1.0).normalize());
            println!(
                "  level {level} ({:>2}^3): density face-on {face_on:.3}, edge-on {edge_on:.3}, normal {}",
                frame.level_resolution(level),
                normal.map_or("none".to_string(), |n| format!("[{:.2}, {:.2}, {:.2}]", n.x, n.y, n.z)),
            );
            // What a user relies on: the plate's normal is +z from above (the basic
            // type registers it at the nearest of its 24 sphere points, within about
            // 25 degrees). The improved type sees a plate edge-on as empty; the basic
            // type, interpolating between 24 directions, as thinner; the isotropic
            // method sees no direction at all.
            let min_z = if method == Method::Basic { 0.9 } else { 0.99 };
            assert!(normal.is_some_and(|n| n.z > min_z), "{normal:?}");
            match method {
                Method::Improved => assert!(edge_on < 1e-3 * face_on, "{edge_on} vs {face_on}"),
                Method::Basic => assert!(edge_on < 0.7 * face_on, "{edge_on} vs {face_on}"),
                Method::Isotropic => assert_eq!(edge_on, face_on),
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_example_runs() {
        super::main().expect("the mesh_texture example");
    }
}
