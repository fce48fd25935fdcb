//! docs/method.md §10, "Calibrated levels": one flake's reflected light and its
//! transmittance at every level, for every method, with and without
//! `texture.calibration` (issue 11 item 2).

mod common;

use snowfall::film::Film;
use snowfall::render::render_one;
use snowfall::scene::Scene;

/// One aggregate at 7 cm, 5 mm across, with `level` forced: lit on a black sky, or
/// unlit before a white one (each pixel then its transmittance). 1 / 128 of the view
/// is about 0.15 mm, twice the finest voxel, and even the one-voxel level, 15 mm
/// across with its halo, lies inside the 25 mm view: it is not widened.
fn text(
    method: &str,
    gamma: f32,
    level: u32,
    rotation: [f32; 3],
    lit: bool,
    calibration: &str,
) -> String {
    let (sky, light) = if lit {
        ("[0.0, 0.0, 0.0]", "")
    } else {
        ("[1.0, 1.0, 1.0]", "intensity = 0\nambient = 0")
    };
    format!(
        r#"
[output]
width = 128
height = 128
frames = 1
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 24
near = 0.01
far = 1.0
[sky]
top = {sky}
bottom = {sky}
[light]
{light}
[shading]
gamma = {gamma}
[snow]
count = 0
prototypes = 3
size_mm = [5.0, 5.0]
[texture]
method = "{method}"
resolution = 64
calibration = "{calibration}"
[[object]]
prototype = 2
position = [0.0, 0.0, 0.07]
rotation_deg = [{}, {}, {}]
level = {level}
"#,
        rotation[0], rotation[1], rotation[2]
    )
}

fn sum(film: &Film, f: impl Fn(glam::Vec3) -> f32) -> f64 {
    film.pixels.iter().map(|p| f(*p) as f64).sum()
}

/// (light, absorption) at each of `levels`.
fn measure(
    method: &str,
    gamma: f32,
    rotation: [f32; 3],
    calibration: &str,
    levels: &[u32],
) -> Vec<(f64, f64)> {
    let render = |l: u32, lit: bool| {
        let t = text(method, gamma, l, rotation, lit, calibration);
        render_one(&Scene::new(&common::scene(&t)).unwrap(), 0)
    };
    levels
        .iter()
        .map(|&l| {
            let light = sum(&render(l, true), |p| p.x + p.y + p.z);
            let absorbed = sum(&render(l, false), |p| 1.0 - p.x);
            (light, absorbed)
        })
        .collect()
}

/// The largest departure of the light and of the absorption from the finest level's
/// (the first of `levels`), as fractions.
fn worst(m: &[(f64, f64)]) -> (f64, f64) {
    let (l0, a0) = m[0];
    m.iter().fold((0.0f64, 0.0f64), |(l, a), (lv, av)| {
        (l.max((lv / l0 - 1.0).abs()), a.max((av / a0 - 1.0).abs()))
    })
}

const ROTATIONS: [[f32; 3]; 3] = [[35.0, 20.0, 0.0], [80.0, 10.0, 30.0], [10.0, 60.0, 45.0]];

#[test]
fn calibrated_levels_keep_the_light_and_the_transmittance_of_the_finest() {
    // The edge-on view (the third rotation) is where plain block averages differ
    // most. Measured (largest departure over levels 0, 2, 4, 6: light / absorption):
    //                 gamma 0.3                      gamma 3
    //              none          shadow           none            shadow
    //   isotropic  63.0 / 32.9    5.4 / 4.4       519.6 / 260.7    4.5 / 2.7
    //   basic      36.8 / 24.2    1.5 / 3.7       384.0 / 204.6   21.6 / 3.3
    //   improved   14.4 / 10.2    4.0 / 1.7       173.8 / 115.3    4.4 / 2.3
    let levels = [0, 2, 4, 6];
    let rotation = ROTATIONS[2];
    for (method, light_tolerance) in [("isotropic", 0.07), ("basic", 0.3), ("improved", 0.07)] {
        for gamma in [0.3f32, 3.0] {
            let (none_light, none_absorbed) =
                worst(&measure(method, gamma, rotation, "none", &levels));
            let (light, absorbed) = worst(&measure(method, gamma, rotation, "shadow", &levels));
            println!(
                "{method:9} gamma {gamma:<4}: none {:5.1} % / {:5.1} %, shadow {:5.1} % / {:5.1} %",
                100.0 * none_light,
                100.0 * none_absorbed,
                100.0 * light,
                100.0 * absorbed
            );
            assert!(
                absorbed < 0.06,
                "{method} gamma {gamma}: absorption {absorbed}"
            );
            assert!(
                light < light_tolerance,
                "{method} gamma {gamma}: light {light}"
            );
            assert!(
                light < none_light && absorbed < none_absorbed,
                "{method} gamma {gamma}: calibrated {light} / {absorbed}, plain {none_light} / {none_absorbed}"
            );
        }
    }
}

#[test]
fn emission_calibrated_levels_keep_the_light_and_the_transmittance_of_the_finest() {
    // `texture.calibration = "emission"`, the edge-on view, levels 0, 2, 4, 6.
    // Measured (largest departure, light / absorption):
    //                 gamma 0.3                      gamma 3
    //              none          emission         none            emission
    //   isotropic  63.0 / 32.9    4.6 / 2.9       519.6 / 260.6   10.1 / 3.4
    //   basic      36.8 / 24.2    3.2 / 1.5       384.0 / 204.6    5.8 / 2.6
    //   improved   14.4 / 10.2    5.0 / 2.6       173.8 / 115.3    8.7 / 3.6
    // The absorption is matched by the extinction factors; what is left of the light
    // is the direct-light table's interpolation between its directions
    // (docs/method.md §10).
    let levels = [0, 2, 4, 6];
    let rotation = ROTATIONS[2];
    for (method, light_tolerance) in [("isotropic", 0.13), ("basic", 0.08), ("improved", 0.11)] {
        for gamma in [0.3f32, 3.0] {
            let (none_light, none_absorbed) =
                worst(&measure(method, gamma, rotation, "none", &levels));
            let (light, absorbed) = worst(&measure(method, gamma, rotation, "emission", &levels));
            println!(
                "{method:9} gamma {gamma:<4}: none {:5.1} % / {:5.1} %, emission {:5.1} % / {:5.1} %",
                100.0 * none_light,
                100.0 * none_absorbed,
                100.0 * light,
                100.0 * absorbed
            );
            assert!(
                absorbed < 0.05,
                "{method} gamma {gamma}: absorption {absorbed}"
            );
            assert!(
                light < light_tolerance,
                "{method} gamma {gamma}: light {light}"
            );
            assert!(
                light < none_light && absorbed < none_absorbed,
                "{method} gamma {gamma}: calibrated {light} / {absorbed}, plain {none_light} / {none_absorbed}"
            );
        }
    }
}

/// The "emission" tables, built and drawn on one thread and on two, are the same bytes.
#[test]
fn emission_tables_are_the_same_bytes_on_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let t = text("improved", 3.0, 3, ROTATIONS[0], true, "emission");
            let scene = Scene::new(&common::scene(&t)).unwrap();
            let film = render_one(&scene, 0);
            let table = scene
                .cache
                .level(2, 3)
                .calibration
                .as_ref()
                .and_then(|c| c.emission.clone())
                .expect("a calibrated coarse level");
            (film.pixels, table)
        })
    };
    let (one, two) = (run(1), run(2));
    assert!(
        one.1.direct.iter().any(|&f| f != 1.0),
        "the table is not trivial"
    );
    assert_eq!(one.1, two.1);
    assert_eq!(one.0, two.0);
}

/// The full table of docs/method.md §10 (three orientations, seven levels, four
/// gammas, the four calibrations): `cargo test --release --test levels --
/// --ignored --nocapture` (about 5 minutes on 2 cores).
#[test]
#[ignore]
fn level_consistency_table() {
    let levels: Vec<u32> = (0..7).collect();
    println!("| calibration | method | gamma | light | absorption |");
    println!("| --- | --- | --- | --- | --- |");
    // ONLY=basic (or shadow, ...) keeps the rows whose method or calibration it names.
    let only = std::env::var("ONLY").unwrap_or_default();
    for calibration in ["none", "coverage", "shadow", "emission"] {
        for method in ["isotropic", "basic", "improved"] {
            if !only.is_empty() && !only.contains(calibration) && !only.contains(method) {
                continue;
            }
            for gamma in [0.02f32, 0.3, 3.0, 10.0] {
                let (mut light, mut absorbed) = (0.0f64, 0.0f64);
                for rotation in ROTATIONS {
                    let (l, a) = worst(&measure(method, gamma, rotation, calibration, &levels));
                    light = light.max(l);
                    absorbed = absorbed.max(a);
                }
                println!(
                    "| {calibration} | {method} | {gamma} | {:.1} % | {:.1} % |",
                    100.0 * light,
                    100.0 * absorbed
                );
            }
        }
    }
}
