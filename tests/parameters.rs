//! Parameters at their edges (issue 5, item 1): resolutions 1, 2 and 256 render
//! finite images and 3 is refused; the light exactly along the view and exactly
//! against it; a flake straddling the near plane; degenerate meshes (zero-area
//! triangles, duplicate vertices) render, a mesh with NaN is an error naming its line;
//! a one-frame shot.

mod common;

use snowfall::config;
use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

fn assert_finite(film: &Film, what: &str) {
    for (i, p) in film.pixels.iter().enumerate() {
        assert!(
            p.is_finite() && p.min_element() >= 0.0,
            "{what}: pixel {i}: {p:?}"
        );
    }
}

/// One flake object 0.25 m ahead, no falling snow.
const ONE: &str = r#"
[output]
width = 48
height = 32
frames = 1
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 8
near = 0.05
far = 2.0
[snow]
count = 0
prototypes = 1
size_mm = [5.0, 5.0]
mix = { dendrite = 1.0 }
[[object]]
position = [0.0, 0.0, 0.25]
rotation_deg = [20, 30, 0]
"#;

fn render(edits: &[(&str, &str)]) -> Film {
    let desc = common::scene(&common::edit(ONE, edits));
    render_one(&Scene::new(&desc).unwrap_or_else(|e| panic!("{e}")), 0)
}

/// Light over the sky: the same scene without its object.
fn excess(edits: &[(&str, &str)]) -> f32 {
    let film = render(edits);
    let mut desc = common::scene(&common::edit(ONE, edits));
    desc.objects.clear();
    let sky = render_one(&Scene::new(&desc).unwrap(), 0);
    film.pixels
        .iter()
        .zip(&sky.pixels)
        .map(|(p, s)| (*p - *s).element_sum())
        .sum()
}

#[test]
fn resolutions_one_two_and_256_render_and_three_is_refused() {
    for (res, method) in [
        (1, "isotropic"),
        (2, "isotropic"),
        (1, "improved"),
        (2, "basic"),
        (256, "improved"),
    ] {
        let edits = [(
            "texture",
            format!("resolution = {res}\nmethod = \"{method}\""),
        )];
        let edits: Vec<(&str, &str)> = edits.iter().map(|(s, k)| (*s, k.as_str())).collect();
        let film = render(&edits);
        assert_finite(&film, &format!("{method} at {res}^3"));
        let light = excess(&edits);
        assert!(light > 0.0, "{method} at {res}^3: no flake light ({light})");
    }
    let e = config::parse(
        &common::edit(ONE, &[("texture", "resolution = 3")]),
        std::path::Path::new("r.toml"),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("texture.resolution") && e.to_string().contains("power of two"),
        "{e}"
    );
}

#[test]
fn light_along_the_view_and_against_it() {
    for method in ["isotropic", "basic", "improved"] {
        let m = format!("method = \"{method}\"");
        // The light travelling with the view ray (from behind the camera) lights the
        // side the camera sees; against it, the flake is lit from behind.
        for dir in ["[0.0, 0.0, 1.0]", "[0.0, 0.0, -1.0]"] {
            let l = format!("direction = {dir}\nshadows = true");
            let edits = [("texture", m.as_str()), ("light", l.as_str())];
            assert_finite(&render(&edits), &format!("{method}, light {dir}"));
            assert!(excess(&edits).is_finite());
        }
        let edits = [
            ("render", "renderer = \"geometry\""),
            ("light", "direction = [0.0, 0.0, 1.0]"),
        ];
        assert_finite(&render(&edits), "geometry, light along the view");
    }
}

#[test]
fn a_flake_straddling_the_near_plane_is_finite() {
    // near = 0.05: the flake's 2.5 mm radius reaches from 4.9 to 5.2 cm.
    for method in ["isotropic", "improved"] {
        let m = format!("method = \"{method}\"");
        let edits = [("texture", m.as_str())];
        let mut desc = common::scene(&common::edit(ONE, &edits));
        desc.objects[0].position = glam::Vec3::new(0.0, 0.0, 0.0505);
        let film = render_one(&Scene::new(&desc).unwrap(), 0);
        assert_finite(&film, &format!("{method} across the near plane"));
    }
}

#[test]
fn degenerate_meshes_render_and_a_nan_is_an_error() {
    let dir = common::temp_dir("snowfall-parameters", "meshes");
    // A square plate, plus a zero-area triangle (three collinear points), a triangle
    // with a repeated vertex, and duplicate vertices.
    std::fs::write(
        dir.join("bad.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv 0 0 0\nv 0.5 0.5 0\nv -1 -1 0\n\
         f 1 2 3 4\nf 1 5 6\nf 2 2 3\nf 7 2 3\n",
    )
    .unwrap();
    let scene = format!(
        "{ONE}[[object]]\nshape = \"obj\"\npath = \"bad.obj\"\nsize_mm = 4\nposition = [0.004, 0.0, 0.3]\n"
    );
    std::fs::write(dir.join("scene.toml"), &scene).unwrap();
    for method in ["isotropic", "basic", "improved"] {
        let mut desc = config::load(&dir.join("scene.toml")).unwrap();
        desc.texture.method = config::METHODS
            .iter()
            .find(|(n, _)| *n == method)
            .unwrap()
            .1;
        let film = render_one(&Scene::new(&desc).unwrap_or_else(|e| panic!("{e}")), 0);
        assert_finite(&film, &format!("{method}, degenerate mesh"));
    }
    std::fs::write(
        dir.join("bad.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 NaN 0\nf 1 2 3\n",
    )
    .unwrap();
    let e = config::load(&dir.join("scene.toml"))
        .and_then(|d| Scene::new(&d).map(|_| ()))
        .unwrap_err();
    let m = e.to_string();
    assert!(m.contains("bad.obj") && m.contains("line 3"), "{m}");
    assert_eq!(e.exit_code(), 2);
}

/// A block of 3 x 33 square plates stacked along each axis fills every voxel of its
/// grid to the isotropic method's saturation (density 1): at gamma 0, 1 and 1e6 every pixel stays finite and
/// the block stays bounded by the light it can send.
#[test]
fn saturated_voxels_stay_finite() {
    let dir = common::temp_dir("snowfall-parameters", "saturated");
    let mut obj = String::new();
    let mut b = 1;
    for axis in 0..3 {
        for k in 0..33 {
            let c = -1.0 + 2.0 * k as f32 / 32.0;
            for (u, v) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let p = match axis {
                    0 => [c, u, v],
                    1 => [u, c, v],
                    _ => [u, v, c],
                };
                obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
            }
            obj += &format!("f {} {} {} {}\n", b, b + 1, b + 2, b + 3);
            b += 4;
        }
    }
    std::fs::write(dir.join("block.obj"), obj).unwrap();
    let scene = format!(
        "{ONE}[[object]]\nshape = \"obj\"\npath = \"block.obj\"\nsize_mm = 6\nposition = [0.0, 0.0, 0.3]\n"
    );
    std::fs::write(dir.join("scene.toml"), &scene).unwrap();
    for gamma in [0.0f32, 1.0, 1e6] {
        for method in ["isotropic", "improved"] {
            let mut desc = config::load(&dir.join("scene.toml")).unwrap();
            desc.shading.gamma = gamma;
            desc.texture.resolution = 16;
            desc.texture.method = config::METHODS
                .iter()
                .find(|(n, _)| *n == method)
                .unwrap()
                .1;
            let scene = Scene::new(&desc).unwrap();
            if method == "isotropic" {
                let t = scene.cache.get(1, 0);
                assert!(
                    t.peak_density() >= 0.99,
                    "peak {} (not saturated)",
                    t.peak_density()
                );
            }
            let film = render_one(&scene, 0);
            assert_finite(&film, &format!("{method}, gamma {gamma}"));
            let max = film
                .pixels
                .iter()
                .map(|p| p.max_element())
                .fold(0.0, f32::max);
            assert!(max < 100.0, "{method}, gamma {gamma}: {max}");
        }
    }
}
