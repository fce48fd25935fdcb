//! `light.shadow_method = "grid"` (src/shadow.rs, docs/method.md §12 "Shadows from
//! many flakes") against the exact shadow rays of `"rays"`: two stacked flakes,
//! near and far, and a dense field lit from above; the same bytes whatever the
//! thread count.

mod common;

use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

fn render(text: &str) -> Film {
    render_one(&Scene::new(&common::scene(text)).unwrap(), 0)
}

fn light(film: &Film) -> f64 {
    film.pixels.iter().map(|p| (p.x + p.y + p.z) as f64).sum()
}

/// Two 6 mm plates at `distance`, the second `gap` metres above the first (the light
/// comes straight down), both faced up; the camera looks down at them at about 22
/// degrees.
fn stacked(distance: f32, gap: f32, method: &str, shadows: bool) -> String {
    format!(
        r#"
[output]
width = 48
height = 48
frames = 1
[camera]
position = [0.0, {}, 0.0]
target = [0.0, {}, {distance}]
fov_deg = {}
near = 0.01
far = 100.0
[sky]
top = [0.0, 0.0, 0.0]
bottom = [0.0, 0.0, 0.0]
[light]
direction = [0.0, -1.0, 0.0]
ambient = 0.0
shadows = {shadows}
shadow_method = "{method}"
[shading]
gamma = 3
[snow]
count = 0
prototypes = 1
size_mm = [6.0, 6.0]
mix = {{ plate = 1.0 }}
[[object]]
prototype = 0
position = [0.0, 0.0, {distance}]
rotation_deg = [90, 0, 0]
[[object]]
prototype = 0
position = [0.0, {gap}, {distance}]
rotation_deg = [90, 0, 0]
"#,
        0.4 * distance,
        0.5 * gap,
        (4.0 * gap / distance).atan().to_degrees().max(0.5)
    )
}

#[test]
fn near_flakes_keep_their_exact_shadows() {
    // Marched flakes shadow one another by rays in either mode: the same bytes.
    let rays = render(&stacked(0.3, 0.02, "rays", true));
    let grid = render(&stacked(0.3, 0.02, "grid", true));
    let off = render(&stacked(0.3, 0.02, "rays", false));
    assert!(
        light(&rays) < 0.9 * light(&off),
        "the upper plate shadows the lower"
    );
    assert_eq!(rays.pixels, grid.pixels);
}

#[test]
fn far_flakes_stacked_take_a_spread_shadow_from_the_grid() {
    // At 40 m both plates are widened (sub-pixel). With rays the lower one's shadow
    // is the upper one's widened blob marched; the grid spreads the upper one's
    // absorbed area over the columns about it (at least one flake wide, read
    // bilinearly): the shadow is there but thinner, as the mean field of a column
    // holding one flake. Measured: the lower pair's light 0.681 of the unshadowed
    // with rays, 0.994 with the grid. What the grid is for, a field, is below.
    let (d, gap) = (40.0, 0.05);
    let off = light(&render(&stacked(d, gap, "rays", false)));
    let rays = light(&render(&stacked(d, gap, "rays", true)));
    let grid = light(&render(&stacked(d, gap, "grid", true)));
    println!(
        "stacked far: rays {:.3}, grid {:.3} of unshadowed",
        rays / off,
        grid / off
    );
    assert!(rays < 0.8 * off, "rays: {rays} vs {off}");
    assert!(
        grid < off && grid > rays,
        "grid {grid}, rays {rays}, off {off}"
    );
}

/// A dense field of 8-9 mm plates from 6 m to `far`, lit from straight above at
/// gamma 3: most flakes are widened.
fn field(method: &str, shadows: bool) -> String {
    format!(
        r#"
[output]
width = 96
height = 54
frames = 1
exposure = 1.5
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 10
near = 6.0
far = 9.0
[sky]
top = [0.0, 0.0, 0.0]
bottom = [0.0, 0.0, 0.0]
[light]
direction = [0.0, -1.0, 0.0]
ambient = 0.0
shadows = {shadows}
shadow_method = "{method}"
[shading]
gamma = 3
[snow]
density = 2500
prototypes = 4
size_mm = [8.0, 9.0]
mix = {{ plate = 1.0 }}
[fall]
wind = [0.0, 0.0, 0.0]
"#
    )
}

#[test]
fn a_dense_field_keeps_its_shadow_with_the_grid() {
    // Measured: shadows take 8.40 % of the light with rays and 6.85 % with the grid;
    // RMS grid against rays 8.4e-4 on a mean pixel of 0.014 (ratio of the two
    // darkenings 0.82). The geometry reference of a larger field (6-20 m, 212k
    // flakes) is darkened 3.6 % by its shadows, rays 8.7 %, the grid 7.4 %.
    let off = render(&field("rays", false));
    let rays = render(&field("rays", true));
    let grid = render(&field("grid", true));
    let (lo, lr, lg) = (light(&off), light(&rays), light(&grid));
    let (dr, dg) = (1.0 - lr / lo, 1.0 - lg / lo);
    let rms = (rays
        .pixels
        .iter()
        .zip(&grid.pixels)
        .map(|(a, b)| (*a - *b).length_squared() as f64)
        .sum::<f64>()
        / rays.pixels.len() as f64)
        .sqrt();
    println!(
        "field: darkening rays {:.2} %, grid {:.2} %, rms {rms:.2e}, mean {:.3}",
        100.0 * dr,
        100.0 * dg,
        lr / (3 * rays.pixels.len()) as f64
    );
    assert!(dr > 0.02, "the field must shadow itself: {dr}");
    assert!((dg / dr - 1.0).abs() < 0.3, "grid {dg} against rays {dr}");
}

#[test]
fn the_grid_gives_the_same_bytes_on_one_and_two_threads() {
    let desc = common::scene(&field("grid", true));
    let at = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| render_one(&Scene::new(&desc).unwrap(), 0))
    };
    assert_eq!(at(1).pixels, at(2).pixels);
}
