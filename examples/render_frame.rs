//! Render one frame of a small scene into an in-memory film, look at it, and save it
//! as a PNG.
//!
//! ```sh
//! cargo run --release --example render_frame            # writes a PNG in the temp folder
//! ```

use std::path::Path;

use snowfall::{parse_config, render_frame, Integrator, Scene};

/// A scene from a string: 160 x 90 pixels, 600 flakes within 4 m of the camera, the 3D
/// textures of the improved anisotropic method (every key is in docs/config.md).
const SCENE: &str = r#"
[scene]
name = "example"
seed = 7
[output]
width = 160
height = 90
frames = 24
[camera]
far = 4
[snow]
count = 600
[texture]
method = "improved"
resolution = 32
"#;

fn main() -> snowfall::Result<()> {
    // Step 1: the description, checked as a scene file would be.
    let desc = parse_config(SCENE, Path::new("example.toml"))?;
    // Step 2: the scene (prototypes, fall paths, texture cache; textures are built
    // when a frame first needs them).
    let scene = Scene::new(&desc)?;
    // Step 3: frame 12 (time 12 / fps): flakes in view, levels, BVH; then its pixels.
    let frame = scene.prepare_frame(12);
    let film = render_frame(&scene, &frame, Integrator::for_scene(&desc));
    let mean = film.pixels.iter().sum::<glam::Vec3>() / film.pixels.len() as f32;
    println!(
        "frame 12: {} flakes in view, {}x{} pixels, mean linear radiance [{:.4}, {:.4}, {:.4}]",
        frame.flakes_in_view(),
        film.width,
        film.height,
        mean.x,
        mean.y,
        mean.z
    );
    // Step 4: the film as an sRGB PNG (written to a temporary file, then renamed).
    let path = std::env::temp_dir().join("snowfall-example-frame12.png");
    film.write_png(&path, desc.output.exposure)?;
    println!("wrote {}", path.display());
    assert!(film.pixels.iter().all(|p| p.is_finite()));
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_example_runs() {
        super::main().expect("the render_frame example");
    }
}
