//! Issue 3: the anisotropic textures (docs/method.md §5, §6 and §8) checked
//! against what a user relies on: the improved type's density is the exact projected
//! area of its sub-polygons, the basic type converges to it as orientations grow,
//! geometry with no preferred direction looks as it does with the isotropic texture,
//! the helix of figures 27 to 29 shows direction-dependent colour and density, the
//! data reduction keeps the area and changes the image gradually, and every
//! orientation count renders finite pixels.
//!
//! Every tolerance below says what was measured (release build) and why the bound is
//! where it is.

mod common;

use std::path::Path;
use std::sync::Arc;

use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use snowfall::config::{
    self, CrystalKind, Interpolation, Method, ReductionDesc, SceneDesc, ShadingDesc, Storage,
    TextureDesc,
};
use snowfall::film::Film;
use snowfall::flake::{Materials, Mesh, Polygon, Prototype};
use snowfall::render::render_one;
use snowfall::scene::Scene;
use snowfall::texture::basic::{BasicLevel, SphereDirs};
use snowfall::texture::improved::ImprovedLevel;
use snowfall::texture::isotropic::IsoLevel;
use snowfall::texture::{voxelize, GridFrame};

// ---------------------------------------------------------------------------
// Helpers

fn rng(seed: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(seed)
}

/// A uniformly random unit vector (rejection from the cube).
fn random_unit(r: &mut Pcg64Mcg) -> Vec3 {
    loop {
        let v = random_in_cube(r, 1.0);
        let l = v.length();
        if l > 0.1 && l <= 1.0 {
            return v / l;
        }
    }
}

fn random_in_cube(r: &mut Pcg64Mcg, h: f32) -> Vec3 {
    Vec3::new(
        r.random_range(-h..h),
        r.random_range(-h..h),
        r.random_range(-h..h),
    )
}

/// A texture description with merging and reduction off: every distinct normal is
/// its own entry and every entry is kept.
fn texture_desc(method: Method) -> TextureDesc {
    TextureDesc {
        method,
        methods: vec![method],
        orientations: vec![24],
        interpolation: Interpolation::Normalised,
        storage: Storage::Float,
        merge_angle_deg: 0.0,
        reduction: ReductionDesc {
            max_entries: vec![1 << 20],
            kept_fraction: 1.0,
            c1: 0.5,
            c2: 0.5,
            c3: 0.5,
        },
        resolution: 1,
        lod_bias: 0.0,
        step: 0.5,
        level: None,
        lod_blend: 0.0,
        calibration: snowfall::config::Calibration::None,
        memory_budget: 8 << 30,
    }
}

/// Diffuse white shading, no specular or isotropic term.
fn diffuse() -> ShadingDesc {
    ShadingDesc {
        c_iso: 0.0,
        c_diffuse: 1.0,
        c_specular: 0.0,
        phong_exponent: 10.0,
        gamma: 1.0,
        albedo: Vec3::ONE,
    }
}

fn snow_proto(polygons: Vec<Polygon>) -> Prototype {
    Prototype {
        kind: CrystalKind::Mesh,
        mesh: Mesh { polygons },
        size_mm: 1.0,
        materials: Materials::snow(),
    }
}

fn parse(text: &str) -> SceneDesc {
    config::parse(text, Path::new("anisotropic.toml")).unwrap_or_else(|e| panic!("{e}"))
}

fn scene(desc: &SceneDesc) -> Scene {
    Scene::new(desc).unwrap_or_else(|e| panic!("{e}"))
}

fn assert_finite(film: &Film, what: &str) {
    let bad = film.pixels.iter().filter(|p| !p.is_finite()).count();
    assert_eq!(bad, 0, "{what}: {bad} pixels not finite");
}

/// Summed R + G + B of a film rendered over a black sky: the light the object adds.
fn total_light(film: &Film) -> f32 {
    film.pixels
        .iter()
        .map(|p| p.max(Vec3::ZERO).element_sum())
        .sum()
}

/// Mean over pixels and channels of the absolute difference of two films.
fn mean_abs_diff(a: &Film, b: &Film) -> f32 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (*p - *q).abs().element_sum() / 3.0)
        .sum::<f32>()
        / a.pixels.len() as f32
}

fn median(v: &[f32]) -> f32 {
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    s[s.len() / 2]
}

/// Centres (grid coordinates) of the voxels of `t` that hold geometry. Trilinear
/// lookups at a voxel centre return that voxel's value alone, and a polygon of unit
/// normal N has |N.x| + |N.y| + |N.z| >= 1, so the summed axis densities are
/// positive exactly where there is area.
fn occupied_centres(t: &ImprovedLevel) -> Vec<Vec3> {
    let n = t.n;
    let mut out = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let g = Vec3::new(i as f32, j as f32, k as f32) + Vec3::splat(0.5);
                let d = t.density(g, Vec3::X) + t.density(g, Vec3::Y) + t.density(g, Vec3::Z);
                if d > 0.0 {
                    out.push(g);
                }
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------
// 1. Density (23) is the exact projected area of the voxel's sub-polygons.

/// Keeps the part of convex `poly` where `n . p <= d` (one Sutherland-Hodgman pass).
fn clip_plane(poly: &[Vec3], n: Vec3, d: f32) -> Vec<Vec3> {
    let mut out = Vec::new();
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        let (da, db) = (n.dot(a) - d, n.dot(b) - d);
        if da <= 0.0 {
            out.push(a);
        }
        if (da <= 0.0) != (db <= 0.0) {
            out.push(a + (b - a) * (da / (da - db)));
        }
    }
    out
}

/// The part of convex `poly` inside the cube `[-h, h]^3`.
fn clip_to_cube(poly: &[Vec3], h: f32) -> Vec<Vec3> {
    let mut p = poly.to_vec();
    for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
        p = clip_plane(&p, axis, h);
        p = clip_plane(&p, -axis, h);
    }
    p
}

fn polygon_area(poly: &[Vec3]) -> f32 {
    let mut a = Vec3::ZERO;
    for i in 1..poly.len().saturating_sub(1) {
        a += (poly[i] - poly[0]).cross(poly[i + 1] - poly[0]);
    }
    0.5 * a.length()
}

/// Projected area along `v` of the part of triangle `t` inside the cube `[-h, h]^3`,
/// counted with an `m x m` grid of rays along `v` over a square that covers the
/// cube's shadow. No clipping: each ray is tested against the triangle and the cube.
fn rasterised_shadow(t: &[Vec3; 3], v: Vec3, h: f32, m: usize) -> f32 {
    let u = v.any_orthonormal_vector();
    let w = v.cross(u);
    let n = (t[1] - t[0]).cross(t[2] - t[0]);
    let nv = n.dot(v);
    if nv.abs() < 1e-9 {
        return 0.0;
    }
    let r = h * 3f32.sqrt();
    let pitch = 2.0 * r / m as f32;
    let mut hits = 0usize;
    for i in 0..m {
        for j in 0..m {
            let q = u * (-r + (i as f32 + 0.5) * pitch) + w * (-r + (j as f32 + 0.5) * pitch);
            let x = q + v * (n.dot(t[0] - q) / nv);
            if x.abs().max_element() > h {
                continue;
            }
            let inside = (0..3).all(|k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                (b - a).cross(x - a).dot(n) >= 0.0
            });
            hits += usize::from(inside);
        }
    }
    hits as f32 * pitch * pitch
}

#[test]
fn improved_density_is_the_exact_projected_area_of_the_sub_polygons() {
    let desc = texture_desc(Method::Improved);
    let (mut worst_exact, mut worst_raster, mut worst_scaled) = (0.0f32, 0.0f32, 0.0f32);
    let (mut cut, mut outside) = (0, 0);
    for seed in 0..6u64 {
        let mut r = rng(100 + seed);
        // Five triangles with vertices in [-0.8, 0.8]^3, so most are cut by the
        // voxel's faces.
        let tris: Vec<[Vec3; 3]> = (0..5)
            .map(|_| [(); 3].map(|_| random_in_cube(&mut r, 0.8)))
            .collect();
        let proto = snow_proto(tris.iter().map(|t| Polygon::new(t.to_vec())).collect());
        // One voxel of edge 1 mm: S is the area in mm^2 (the voxel's face is 1).
        let frame = GridFrame {
            half_extent: 0.5,
            resolution: 1,
        };
        let t = ImprovedLevel::build(&proto, frame, 0, &desc, &diffuse());
        // The same triangles 3 times larger in a voxel of edge 3 mm: S is normalised
        // by the voxel's face area, so the density must not change.
        let big = snow_proto(
            tris.iter()
                .map(|t| Polygon::new(t.iter().map(|v| *v * 3.0).collect()))
                .collect(),
        );
        let big_frame = GridFrame {
            half_extent: 1.5,
            resolution: 1,
        };
        let tb = ImprovedLevel::build(&big, big_frame, 0, &desc, &diffuse());
        assert_eq!(t.entry_count(), 5, "merge angle 0: one entry per triangle");
        for tri in &tris {
            let inside = polygon_area(&clip_to_cube(tri, 0.5));
            cut += usize::from(inside < 0.999 * polygon_area(tri));
            outside += usize::from(inside == 0.0);
        }
        // The stored grid is 3^3 (a halo of 1 around the voxel): the voxel's centre is
        // (1.5, 1.5, 1.5), where the trilinear lookup returns its own value alone.
        let g = Vec3::splat(1.5);
        for _ in 0..4 {
            let v = random_unit(&mut r);
            let got = t.density(g, v);
            // (23) sums |V . N_i| S_i: overlapping triangles count twice, so the
            // references sum each triangle's own projected area.
            let exact: f32 = tris
                .iter()
                .map(|tri| {
                    let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize();
                    polygon_area(&clip_to_cube(tri, 0.5)) * n.dot(v).abs()
                })
                .sum();
            let raster: f32 = tris
                .iter()
                .map(|tri| rasterised_shadow(tri, v, 0.5, 600))
                .sum();
            assert!(got > 0.0);
            assert_eq!(
                t.lookup(g, v, Vec3::Y, &diffuse()).density,
                got,
                "lookup and density agree"
            );
            worst_exact = worst_exact.max((got - exact).abs() / exact);
            worst_raster = worst_raster.max((got - raster).abs());
            worst_scaled = worst_scaled.max((tb.density(g, v) - got).abs() / got);
        }
    }
    // The test must exercise the clipping: measured, 29 of the 30 triangles are cut
    // by the voxel's faces (none lies wholly outside).
    assert!(cut >= 20 && outside < 30, "{cut} of 30 triangles cut");
    // Against the clipped area times |V.N|: f32 rounding only (measured at most
    // 3.6e-7 relative, and 2.7e-7 for the scaled voxel); 1e-5 leaves room for a
    // different summation order.
    assert!(worst_exact < 1e-5, "relative error {worst_exact}");
    assert!(
        worst_scaled < 1e-5,
        "scaled voxel: relative error {worst_scaled}"
    );
    // Against ray counting on a 600 x 600 grid (pitch 2.9e-3 mm, 8.3e-6 mm^2 per ray):
    // the count errs only along the 5 projected outlines, at most about
    // perimeter x pitch = 0.04 if every boundary ray fell the same way; the errors
    // cancel and the measured worst is 2.4e-4 mm^2 on densities of 0.3 to 1.6. The
    // bound 2e-3 is 8 times that, and 100 times below a wrong normalisation or a
    // missed triangle.
    assert!(
        worst_raster < 2e-3,
        "rasterised: absolute error {worst_raster}"
    );
}

// ---------------------------------------------------------------------------
// 2. The basic type converges to the improved one as the orientation count grows.

/// An aggregate snowflake prototype (several crystals at different tilts), as the
/// scene's generator makes it.
fn aggregate_flake() -> Prototype {
    let desc = parse("[snow]\nprototypes = 1\nsize_mm = [4.0, 4.0]\nmix = { aggregate = 1 }\n");
    snowfall::flake::generate_prototypes(&desc.snow, desc.seed).remove(0)
}

#[test]
fn the_basic_type_converges_to_the_improved_one_as_orientations_grow() {
    let proto = aggregate_flake();
    let frame = GridFrame::for_mesh(&proto.mesh, 16);
    let shading = diffuse();
    let desc = texture_desc(Method::Basic);
    let mut r = rng(7);
    let views: Vec<(Vec3, Vec3)> = (0..48)
        .map(|_| (random_unit(&mut r), random_unit(&mut r)))
        .collect();
    let counts = [6usize, 24, 96, 384, 1536];
    let dirs: Vec<Arc<SphereDirs>> = counts
        .iter()
        .map(|&n| Arc::new(SphereDirs::new(n)))
        .collect();
    let mut w = Vec::new();
    // Level 0 (16^3, 461 occupied voxels) and level 2 (4^3 and its halo, 40 voxels
    // holding many sub-polygons each).
    for level in [0u32, 2] {
        let improved = ImprovedLevel::build(&proto, frame, level, &desc, &shading);
        let centres = occupied_centres(&improved);
        assert_eq!(centres.len(), improved.voxels());
        // Per count: the summed |basic - improved| over occupied voxel centres and 48
        // random (eye, light) pairs, divided by the summed improved value (a mean
        // relative difference that near-zero densities, edge-on plates, cannot blow
        // up), for the density and the direct and ambient emission of (20).
        let mut errors: Vec<[f64; 3]> = Vec::new();
        for d in &dirs {
            let basic = BasicLevel::build(&proto, frame, level, d.clone(), &desc, &shading);
            assert_eq!(basic.voxels(), improved.voxels());
            let (mut diff, mut sum) = ([0.0f64; 3], [0.0f64; 3]);
            for &(to_eye, to_light) in &views {
                d.weights(to_eye, Interpolation::Normalised, &mut w);
                for &g in &centres {
                    let b = basic.lookup(g, to_eye, &w, to_light, &shading);
                    let i = improved.lookup(g, to_eye, to_light, &shading);
                    assert_eq!(b.density, basic.density(g, &w));
                    let pairs = [
                        (b.density, i.density),
                        (b.lit.element_sum(), i.lit.element_sum()),
                        (b.ambient.element_sum(), i.ambient.element_sum()),
                    ];
                    for (k, (b, i)) in pairs.into_iter().enumerate() {
                        diff[k] += (b - i).abs() as f64;
                        sum[k] += i as f64;
                    }
                }
            }
            errors.push([0, 1, 2].map(|k| diff[k] / sum[k]));
        }
        // Measured (level 0 / level 2), n = 6, 24, 96, 384, 1536:
        //   density 0.366 0.300 0.145 0.049 0.015 / 0.347 0.282 0.137 0.047 0.014
        //   lit     0.859 0.471 0.243 0.146 0.071 / 0.824 0.438 0.220 0.130 0.067
        //   ambient 0.474 0.249 0.126 0.074 0.040 / 0.456 0.232 0.111 0.064 0.037
        // Each step must not grow by more than 10 % (room for noise; every measured
        // step shrinks by 18 % or more), and 1536 must be below a fifth of 6
        // (measured: a twenty-fifth for the density, a twelfth for the emission)
        // and below twice its measured value.
        let names = ["density", "lit", "ambient"];
        let at_1536 = [0.03, 0.14, 0.08];
        for k in 0..3 {
            let e: Vec<f64> = errors.iter().map(|e| e[k]).collect();
            for (i, pair) in e.windows(2).enumerate() {
                assert!(
                    pair[1] < 1.1 * pair[0],
                    "level {level} {}: error grows from n = {} to n = {}: {e:?}",
                    names[k],
                    counts[i],
                    counts[i + 1]
                );
            }
            assert!(
                e[4] < 0.2 * e[0] && e[4] < at_1536[k],
                "level {level} {}: {e:?}",
                names[k]
            );
        }
    }
}

// ---------------------------------------------------------------------------
// 3. Geometry with no preferred direction looks as with the isotropic texture.

/// `count` small equilateral triangles (circumradius `size`) with uniformly random
/// orientations, their centres uniform in the ball of `radius`.
fn fur_ball(seed: u64, count: usize, radius: f32, size: f32) -> Vec<Polygon> {
    let mut r = rng(seed);
    (0..count)
        .map(|_| {
            let c = loop {
                let p = random_in_cube(&mut r, radius);
                if p.length() <= radius {
                    break p;
                }
            };
            let n = random_unit(&mut r);
            let u = n.any_orthonormal_vector();
            let w = n.cross(u);
            let phase: f32 = r.random_range(0.0..std::f32::consts::TAU);
            Polygon::new(
                (0..3)
                    .map(|k| {
                        let a = phase + k as f32 * std::f32::consts::TAU / 3.0;
                        c + (u * a.cos() + w * a.sin()) * size
                    })
                    .collect(),
            )
        })
        .collect()
}

/// The fur ball of the tests: 1500 triangles of 0.21 mm edge in a ball of 2.5 mm
/// radius, sparse enough that few of them overlap in a voxel's shadow.
fn the_fur_ball() -> Vec<Polygon> {
    fur_ball(5, 1500, 2.5, 0.12)
}

#[test]
fn a_fur_ball_has_the_isotropic_density_along_every_direction() {
    let proto = snow_proto(the_fur_ball());
    let frame = GridFrame::for_mesh(&proto.mesh, 32);
    let shading = diffuse();
    let desc = texture_desc(Method::Improved);
    let vox = voxelize(&proto.mesh, frame);
    let dirs = Arc::new(SphereDirs::new(96));
    let mut r = rng(9);
    let views: Vec<Vec3> = (0..64).map(|_| random_unit(&mut r)).collect();
    let mut w = Vec::new();
    for level in [0u32, 2, 4] {
        let iso = IsoLevel::build(&vox, level);
        let imp = ImprovedLevel::build(&proto, frame, level, &desc, &shading);
        let basic = BasicLevel::build(&proto, frame, level, dirs.clone(), &desc, &shading);
        let centres = occupied_centres(&imp);
        // Summed voxel density: isotropic; improved and basic averaged over 64
        // random directions; improved averaged over the three axes (the isotropic
        // definition without the union, so that iso / axes = 1 - overlap loss).
        let iso_total: f64 = centres.iter().map(|&g| iso.density(g) as f64).sum();
        let (mut imp_total, mut basic_total) = (0.0f64, 0.0f64);
        for &v in &views {
            dirs.weights(v, Interpolation::Normalised, &mut w);
            for &g in &centres {
                imp_total += imp.density(g, v) as f64 / views.len() as f64;
                basic_total += basic.density(g, &w) as f64 / views.len() as f64;
            }
        }
        let axes: f64 = centres
            .iter()
            .map(|&g| {
                [Vec3::X, Vec3::Y, Vec3::Z]
                    .iter()
                    .map(|&a| imp.density(g, a) as f64)
                    .sum::<f64>()
                    / 3.0
            })
            .sum();
        let overlap = 1.0 - iso_total / axes;
        // Measured at every level: overlap loss 2.0 % (the isotropic shadow counts
        // overlapping triangles once, (23) twice), improved / axes 0.9959 and basic /
        // improved 1.0003; improved / iso 1.0165.
        // - The overlap loss must be positive (a union is never larger than the sum)
        //   and small for this sparse soup: below 4 %.
        assert!(
            overlap > 0.0 && overlap < 0.04,
            "level {level}: overlap loss {overlap}"
        );
        // - The direction mean of (23) against the axis mean: both are sum S_i times
        //   a mean of |N_i . d|, which for 1500 random normals and 64 random
        //   directions agree to within sampling noise (about 0.5 %): bound 1.5 %.
        assert!(
            (imp_total / axes - 1.0).abs() < 0.015,
            "level {level}: improved {imp_total} vs axis mean {axes}"
        );
        // - Basic (96 orientations, normalised) against improved: the density
        //   sphere of a near-isotropic voxel is near uniform, which the normalised
        //   interpolation gives back: bound 1 % (measured 0.03 %).
        assert!(
            (basic_total / imp_total - 1.0).abs() < 0.01,
            "level {level}: basic {basic_total} vs improved {imp_total}"
        );
        // - So against the isotropic texture: within the overlap loss plus the
        //   sampling bound.
        assert!(
            (imp_total / iso_total - 1.0).abs() < 0.04 + 0.015,
            "level {level}: improved {imp_total} vs isotropic {iso_total}"
        );

        // Optical depth along 400 random rays through the ball (midpoint rule, a
        // quarter voxel per step, in finest-voxel edges).
        let n = imp.n as f32;
        let centre = Vec3::splat(0.5 * n);
        let mut rr = rng(11);
        let (mut si, mut sm, mut sb) = (0.0f64, 0.0f64, 0.0f64);
        let rays = 400;
        for _ in 0..rays {
            let d = random_unit(&mut rr);
            let (u, wv) = (
                d.any_orthonormal_vector(),
                d.cross(d.any_orthonormal_vector()),
            );
            let (a, b) = loop {
                let a: f32 = rr.random_range(-1.0..1.0);
                let b: f32 = rr.random_range(-1.0..1.0);
                if a * a + b * b <= 1.0 {
                    break (a, b);
                }
            };
            let start = centre + (u * a + wv * b) * (0.45 * n) - d * n;
            dirs.weights(d, Interpolation::Normalised, &mut w);
            let (mut di, mut dm, mut db) = (0.0f32, 0.0f32, 0.0f32);
            for s in 0..(8.0 * n) as usize {
                let g = start + d * ((s as f32 + 0.5) * 0.25);
                di += iso.density(g);
                dm += imp.density(g, d);
                db += basic.density(g, &w);
            }
            let k = (0.25 * (1u32 << level) as f32) as f64;
            si += di as f64 * k;
            sm += dm as f64 * k;
            sb += db as f64 * k;
        }
        // Measured: improved / iso 1.026, 1.019, 1.019 at levels 0, 2, 4; basic /
        // improved 0.995, 0.999, 0.999. Bounds: the volume bound above, and 1 % for
        // basic.
        assert!(si > 0.0);
        assert!(
            (sm / si - 1.0).abs() < 0.055,
            "level {level}: mean optical depth improved {sm} vs isotropic {si}"
        );
        assert!(
            (sb / sm - 1.0).abs() < 0.01,
            "level {level}: mean optical depth basic {sb} vs improved {sm}"
        );
    }
}

fn write_obj(path: &Path, polygons: &[Polygon]) {
    let mut s = String::from("# a fur ball of random triangles\n");
    for v in polygons.iter().flat_map(|p| p.verts.iter()) {
        s += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for i in 0..polygons.len() {
        let b = 3 * i + 1;
        s += &format!("f {} {} {}\n", b, b + 1, b + 2);
    }
    std::fs::write(path, s).unwrap();
}

/// The fur ball (as `ball.obj`) 3 cm in front of the camera, 5 mm across, about 40
/// pixels wide, drawn at its finest level over a black sky; the light comes from
/// behind the camera.
const FUR_SCENE: &str = r#"
[output]
width = 64
height = 64
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 16
near = 0.004
far = 1.0
[sky]
top = [0, 0, 0]
bottom = [0, 0, 0]
[light]
direction = [0.3, -0.2, 1.0]
[shading]
[snow]
count = 0
[texture]
resolution = 32
orientations = 96
lod_bias = -8
[reduction]
[[object]]
shape = "obj"
path = "ball.obj"
size_mm = 5
position = [0.0, 0.0, 0.03]
"#;

fn fur_render(dir: &Path, edits: &[(&str, &str)]) -> Film {
    let path = dir.join("scene.toml");
    std::fs::write(&path, common::edit(FUR_SCENE, edits)).unwrap();
    let desc = config::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let film = render_one(&scene(&desc), 0);
    assert_finite(&film, &format!("{edits:?}"));
    film
}

#[test]
fn a_fur_ball_renders_alike_with_every_method() {
    let dir = common::temp_dir("snowfall-aniso", "fur");
    write_obj(&dir.join("ball.obj"), &the_fur_ball());
    // What the two shading models predict for randomly oriented normals, per unit
    // of summed sub-polygon area S, seen along `to_eye`, lit along `to_light`:
    // - anisotropic (20), two-sided: c_iso I E|E.N| + c_d I E[max(0, (E.N)(L.N))]
    //   + c_d I_a E|E.N|, with E|E.N| = 1/2;
    // - isotropic (17): rho (I (c_iso + c_d cos phi) + I_a c_d) with rho = S / 2 and
    //   cos phi = sqrt(L^T T L) = sqrt(1/3) for the normal tensor T = 1/3 of many
    //   random normals (1/2, the mean |L.N|, for a voxel holding one triangle).
    // They agree for the isotropic-scattering and the ambient terms; the diffuse
    // terms differ (1/3 against 0.289 for light along the view).
    let to_light = -Vec3::new(0.3, -0.2, 1.0).normalize();
    let to_eye = -Vec3::Z;
    let mut r = rng(3);
    let samples = 200_000;
    let mut d = 0.0f64;
    for _ in 0..samples {
        let n = random_unit(&mut r);
        d += (n.dot(to_eye) * n.dot(to_light)).max(0.0) as f64;
    }
    let d = (d / samples as f64) as f32;
    let predict = |c_iso: f32, c_d: f32, i: f32, i_a: f32, cos_phi: f32| {
        let aniso = c_iso * i * 0.5 + c_d * i * d + c_d * i_a * 0.5;
        let iso = 0.5 * (i * (c_iso + c_d * cos_phi) + i_a * c_d);
        aniso / iso
    };
    for (name, shading, light, c_iso, c_d, i, i_a) in [
        (
            "isotropic scattering",
            "c_iso = 1\nc_diffuse = 0\nc_specular = 0",
            "intensity = 1\nambient = 0",
            1.0,
            0.0,
            1.0,
            0.0,
        ),
        (
            "ambient",
            "c_iso = 0\nc_diffuse = 1\nc_specular = 0",
            "intensity = 0\nambient = 1",
            0.0,
            1.0,
            0.0,
            1.0,
        ),
        // The default shading without its specular term, which the isotropic
        // tensor model gives nothing for random normals (2 H^T T H - 1 < 0).
        (
            "default diffuse",
            "c_specular = 0",
            "",
            0.15,
            0.6,
            1.0,
            0.25,
        ),
    ] {
        let mut totals = Vec::new();
        for method in ["isotropic", "basic", "improved"] {
            let m = format!("method = \"{method}\"");
            let film = fur_render(
                &dir,
                &[("texture", &m), ("shading", shading), ("light", light)],
            );
            totals.push(total_light(&film));
        }
        let (lo, hi) = (
            predict(c_iso, c_d, i, i_a, 3f32.sqrt().recip()),
            predict(c_iso, c_d, i, i_a, 0.5),
        );
        // Measured ratios to the isotropic render (basic, improved):
        //   isotropic scattering 0.979, 0.991; ambient 0.993, 0.999 (predicted 1;
        //   the isotropic totals are 717, 1167 and 504);
        //   default diffuse 1.061, 1.063 (predicted 1.048 to 1.129).
        // The light added differs by the overlap loss of the isotropic density (2 %,
        // partly made up by its lower attenuation) and, for the basic type, the
        // shading sphere's quantised normals (1 to 2 % at 96 orientations): the
        // ratio must lie within 4 % of the predicted range.
        assert!(totals[0] > 100.0, "{name}: the ball is drawn: {totals:?}");
        for (k, method) in [(1, "basic"), (2, "improved")] {
            let ratio = totals[k] / totals[0];
            assert!(
                ratio > lo * 0.96 && ratio < hi * 1.04,
                "{name}: {method} / isotropic = {ratio}, predicted {lo} to {hi} ({totals:?})"
            );
        }
    }
}

// ---------------------------------------------------------------------------
// 4. The helix of figures 27 to 29.

/// configs/helix.toml over a black sky, `size` pixels square, with `method` alone
/// and `edits` on top.
fn helix_desc(method: &str, size: u32, edits: &[(&str, &str)]) -> SceneDesc {
    let output = format!("width = {size}\nheight = {size}");
    let texture = format!("method = \"{method}\"");
    let mut all: Vec<(&str, &str)> = vec![
        ("output", &output),
        ("texture", &texture),
        ("sky", "top = [0, 0, 0]\nbottom = [0, 0, 0]"),
    ];
    all.extend_from_slice(edits);
    parse(&common::edit(include_str!("../configs/helix.toml"), &all))
}

/// The light summed over the 9 rows around rows h/4, h/2 and 3h/4 of the image.
fn bands(film: &Film) -> [f32; 3] {
    let (w, h) = (film.width as usize, film.height as usize);
    [h / 4, h / 2, 3 * h / 4].map(|c| {
        film.pixels[(c - 4) * w..(c + 5) * w]
            .iter()
            .map(|p| p.max(Vec3::ZERO).element_sum())
            .sum()
    })
}

#[test]
fn the_helix_shows_red_undersides_above_green_tops_below_and_a_thin_middle() {
    // The camera is level with the helix's middle: the upper turns are seen from
    // below (their red backs), the lower ones from above (green fronts), the middle
    // ones edge-on. Red is (0.8, 0.1, 0.1), so a pixel that shows one side alone
    // has (R - G) / (R + G) = +-0.778; both sides mixed give 0.
    for method in ["basic", "improved"] {
        let film = render_one(&scene(&helix_desc(method, 96, &[])), 0);
        assert_finite(&film, method);
        let (top, bottom, _) = common::red_green_balance(&film, None);
        // Measured +0.778 and -0.778 for both methods (each pixel sees one side).
        assert!(
            top > 0.6 && bottom < -0.6,
            "{method}: red-green balance top {top}, bottom {bottom}"
        );
        // Measured light in the 9-row bands at a quarter, half and three quarters
        // of the height: basic 11.3, 1.2, 8.6; improved 11.0, 2.3, 26.7 (the middle
        // has 0.14 and 0.21 of the dimmer quarter band). Bound: half.
        let [q1, mid, q3] = bands(&film);
        assert!(
            mid < 0.5 * q1.min(q3),
            "{method}: middle band {mid}, quarter bands {q1}, {q3}"
        );
    }
    // Figure 29: the isotropic texture mixes both sides everywhere, and its density
    // does not thin out in the middle (measured bands 24.1, 36.2, 45.7: the middle
    // has 1.5 times the dimmer quarter band). Bound: above 0.7 times.
    let film = render_one(&scene(&helix_desc("isotropic", 96, &[])), 0);
    assert_finite(&film, "isotropic");
    let (top, bottom, _) = common::red_green_balance(&film, None);
    // Measured 0.000 in both halves; bound as in tests/objects.rs.
    assert!(
        top.abs() < 0.05 && bottom.abs() < 0.05,
        "isotropic: red-green balance top {top}, bottom {bottom}"
    );
    let [q1, mid, q3] = bands(&film);
    assert!(
        mid > 0.7 * q1.min(q3),
        "isotropic: middle band {mid}, quarter bands {q1}, {q3}"
    );
}

// ---------------------------------------------------------------------------
// 5. The data reduction keeps the area and changes the image gradually.

/// Per slot of `t`: kept area plus `S_a`.
fn slot_areas(t: &ImprovedLevel) -> Vec<f32> {
    (0..t.voxels())
        .map(|s| {
            let (e, s_a) = t.voxel(s);
            e.iter().map(|e| e.area).sum::<f32>() + s_a
        })
        .collect()
}

#[test]
fn reduction_keeps_every_voxels_area() {
    let shading = diffuse();
    let ball = snow_proto(the_fur_ball());
    let flake = aggregate_flake();
    for (what, proto, levels) in [
        ("fur ball", &ball, [1u32, 3]),
        ("aggregate", &flake, [0, 2]),
    ] {
        let frame = GridFrame::for_mesh(&proto.mesh, 16);
        for level in levels {
            let desc = texture_desc(Method::Improved);
            let full = ImprovedLevel::build(proto, frame, level, &desc, &shading);
            let totals = slot_areas(&full);
            // The voxels hold the mesh's whole area (S = A / L^3 in finest faces, with
            // L = 2^level finest edges). f32 sums of thousands of pieces: measured
            // 1.5e-5 relative for the fur ball, 8e-7 for the aggregate; bound 1e-4.
            let scale = frame.fine_voxel().powi(2) * (1u64 << (3 * level)) as f32;
            let sum = totals.iter().sum::<f32>() * scale;
            let area = proto.mesh.area();
            assert!(
                (sum - area).abs() < 1e-4 * area,
                "{what} level {level}: {sum} vs {area}"
            );
            let most = (0..full.voxels()).map(|s| full.voxel(s).0.len()).max();
            if level > 0 {
                // So that the reduction has something to choose from (measured: 26
                // and 228 for the fur ball, 15 for the aggregate).
                assert!(
                    most >= Some(6),
                    "{what} level {level}: {most:?} entries at most"
                );
            }
            for (max_entries, kept_fraction) in [
                (1 << 20, 0.7),
                (1 << 20, 0.3),
                (1 << 20, 0.0),
                (4, 1.0),
                (1, 1.0),
                (0, 1.0),
                (3, 0.5),
            ] {
                let mut desc = texture_desc(Method::Improved);
                desc.reduction.max_entries = vec![max_entries];
                desc.reduction.kept_fraction = kept_fraction;
                let t = ImprovedLevel::build(proto, frame, level, &desc, &shading);
                assert_eq!(t.voxels(), full.voxels(), "the same voxels hold geometry");
                for (s, (&total, got)) in totals.iter().zip(slot_areas(&t)).enumerate() {
                    // The same areas summed in another order: measured 2.4e-6
                    // relative at most (228 entries); bound 2e-5, the worst case of
                    // 228 roundings of 6e-8 each plus a margin.
                    assert!(
                        (got - total).abs() <= 2e-5 * total,
                        "{what} level {level}, max_entries {max_entries}, kept_fraction {kept_fraction}, slot {s}: kept + lumped {got} vs {total}"
                    );
                    assert!(t.voxel(s).0.len() <= max_entries as usize);
                }
            }
        }
    }
}

#[test]
fn kept_fraction_one_without_an_entry_limit_keeps_every_entry() {
    // The default `kept_fraction = 1.0` documents no reduction by area: every voxel
    // must keep all its entries and lump nothing. Checked over every level of the
    // fur ball and the aggregate flake at resolution 32.
    let shading = diffuse();
    let ball = snow_proto(the_fur_ball());
    let flake = aggregate_flake();
    let desc = texture_desc(Method::Improved);
    let mut lumped = Vec::new();
    for (what, proto) in [("fur ball", &ball), ("aggregate", &flake)] {
        let frame = GridFrame::for_mesh(&proto.mesh, 32);
        for level in 0..frame.levels() {
            let t = ImprovedLevel::build(proto, frame, level, &desc, &shading);
            for (s, total) in slot_areas(&t).into_iter().enumerate() {
                let s_a = t.voxel(s).1;
                if s_a != 0.0 {
                    lumped.push(format!(
                        "{what} level {level} slot {s}: S_a {s_a:e} of {total}"
                    ));
                }
            }
        }
    }
    assert!(
        lumped.is_empty(),
        "kept_fraction 1 lumped area in {} voxels: {lumped:?}",
        lumped.len()
    );
}

#[test]
fn lowering_kept_fraction_changes_the_image_gradually() {
    let fractions: Vec<String> = (0..=10)
        .rev()
        .map(|k| format!("{:.1}", k as f32 / 10.0))
        .collect();
    let reduction = |f: &str| format!("max_entries = 100000\nkept_fraction = {f}");

    // The fur ball on an 8^3 grid (up to 26 distinct normals per voxel), improved.
    let dir = common::temp_dir("snowfall-aniso", "reduction");
    write_obj(&dir.join("ball.obj"), &the_fur_ball());
    let films: Vec<Film> = fractions
        .iter()
        .map(|f| {
            fur_render(
                &dir,
                &[
                    ("texture", "method = \"improved\"\nresolution = 8"),
                    ("reduction", &reduction(f)),
                ],
            )
        })
        .collect();
    let steps: Vec<f32> = films
        .windows(2)
        .map(|w| mean_abs_diff(&w[0], &w[1]))
        .collect();
    let mean_pixel = total_light(&films[0]) / (3 * films[0].pixels.len()) as f32;
    let m = median(&steps);
    // Measured: mean pixel 0.055; mean absolute differences between successive
    // images, kept_fraction 1.0 -> 0.9 -> ... -> 0.0, in units of 1e-3:
    // 1.51 1.48 1.82 1.71 1.57 1.87 1.70 1.34 1.59 2.91 (median 1.70, largest 1.7
    // times it, the last step, where each voxel's largest entry is lumped too).
    // Bounds: every step below 3 times the median and below a tenth of the mean
    // pixel (measured: a nineteenth).
    assert!(m > 0.0, "the reduction changes the image: {steps:?}");
    for (k, s) in steps.iter().enumerate() {
        assert!(
            *s < 3.0 * m && *s < 0.1 * mean_pixel,
            "kept_fraction {} -> {}: step {s}, median {m}, mean pixel {mean_pixel}; all {steps:?}",
            fractions[k],
            fractions[k + 1]
        );
    }

    // The helix (configs/helix.toml, improved): its triangles are all horizontal
    // and merge, so each voxel holds one entry and every fraction above 0 keeps it;
    // the image cannot change gradually, only at 0, where everything is lumped.
    let (mesh, materials) = snowfall::flake::helix::helix(8.0);
    let helix = Prototype {
        kind: CrystalKind::Mesh,
        size_mm: 8.0,
        mesh,
        materials,
    };
    let mut desc = texture_desc(Method::Improved);
    desc.merge_angle_deg = 0.25;
    let frame = GridFrame::for_mesh(&helix.mesh, 32);
    let t = ImprovedLevel::build(&helix, frame, 0, &desc, &diffuse());
    assert_eq!(t.entry_count(), t.voxels(), "one entry per helix voxel");
    let films: Vec<Film> = fractions
        .iter()
        .map(|f| {
            let desc = helix_desc("improved", 64, &[("reduction", &reduction(f))]);
            render_one(&scene(&desc), 0)
        })
        .collect();
    for (f, film) in fractions.iter().zip(&films) {
        assert_finite(film, &format!("helix, kept_fraction {f}"));
    }
    for (f, film) in fractions.iter().zip(&films).take(10) {
        assert_eq!(
            film.pixels, films[0].pixels,
            "helix: kept_fraction {f} keeps the one entry per voxel, as 1.0 does"
        );
    }
    // Lumped (kept_fraction 0), the helix loses its direction: one mixed colour
    // (Kd_a is the mean of both sides; measured balance 0.000 in both halves), and
    // its density and light no longer depend on the view, so the edge-on turns are
    // as dense as any (measured: bands 27.2, 41.2, 53.7, the middle 1.5 times the
    // dimmer quarter; 3.2 times the light of kept_fraction 0.1; a mean absolute step
    // of 0.0154, 2.2 times the mean pixel). Bounds as for the isotropic helix.
    let lumped = films.last().unwrap();
    let (top, bottom, _) = common::red_green_balance(lumped, None);
    assert!(
        top.abs() < 0.05 && bottom.abs() < 0.05,
        "lumped helix: red-green balance top {top}, bottom {bottom}"
    );
    let [q1, mid, q3] = bands(lumped);
    assert!(
        mid > 0.7 * q1.min(q3),
        "lumped helix: middle band {mid}, quarter bands {q1}, {q3}"
    );
}

// ---------------------------------------------------------------------------
// 6. Every orientation count and entry limit renders finite pixels.

#[test]
fn every_orientation_count_and_entry_limit_renders_finite_pixels() {
    let sky = parse(include_str!("../configs/helix.toml")).sky;
    let with_sky = |mut d: SceneDesc| {
        d.sky = sky.clone();
        d
    };
    let sky_only = {
        let mut d = with_sky(helix_desc("basic", 48, &[]));
        d.objects.clear();
        render_one(&scene(&d), 0)
    };
    // Pixels the helix changes against the sky (by emission or by absorption).
    let drawn = |film: &Film| {
        film.pixels
            .iter()
            .zip(&sky_only.pixels)
            .filter(|(p, s)| (**p - **s).abs().max_element() > 1e-3)
            .count()
    };
    // Measured 572 to 819 of the 2304 pixels for every count and interpolation
    // (with 4 or 10 orientations the helix sends no light at all: the points
    // nearest +y and -y face away from the eye, so it shows as a dark silhouette).
    // Improved with max_entries 0 to 3: 785, then 742 (every helix voxel holds one
    // entry). Bound: 400.
    for n in (1..=16).chain([4096]) {
        for interpolation in ["normalised", "source"] {
            let tex = format!("orientations = {n}\ninterpolation = \"{interpolation}\"");
            let film = render_one(
                &scene(&with_sky(helix_desc("basic", 48, &[("texture", &tex)]))),
                0,
            );
            let what = format!("basic, {n} orientations, {interpolation}");
            assert_finite(&film, &what);
            assert!(drawn(&film) > 400, "{what}: {} pixels", drawn(&film));
        }
    }
    for max_entries in 0..=3 {
        let red = format!("max_entries = {max_entries}");
        let film = render_one(
            &scene(&with_sky(helix_desc(
                "improved",
                48,
                &[("reduction", &red)],
            ))),
            0,
        );
        let what = format!("improved, max_entries {max_entries}");
        assert_finite(&film, &what);
        assert!(drawn(&film) > 400, "{what}: {} pixels", drawn(&film));
    }
}

// ---------------------------------------------------------------------------
// §8 item 2: the source's (21) against the normalised interpolation.

#[test]
fn the_normalised_interpolation_is_nearer_the_exact_density_than_the_source_one() {
    let proto = aggregate_flake();
    let frame = GridFrame::for_mesh(&proto.mesh, 16);
    let shading = diffuse();
    let improved =
        ImprovedLevel::build(&proto, frame, 0, &texture_desc(Method::Improved), &shading);
    let centres = occupied_centres(&improved);
    let mut r = rng(11);
    let views: Vec<Vec3> = (0..48).map(|_| random_unit(&mut r)).collect();
    let mut w = Vec::new();
    let mut report = Vec::new();
    for n in [6usize, 24, 96, 384, 1536] {
        let dirs = Arc::new(SphereDirs::new(n));
        let mut err = [0.0f64; 2];
        let mut sum = 0.0f64;
        for (k, interpolation) in [Interpolation::Source, Interpolation::Normalised]
            .into_iter()
            .enumerate()
        {
            let mut desc = texture_desc(Method::Basic);
            desc.interpolation = interpolation;
            let basic = BasicLevel::build(&proto, frame, 0, dirs.clone(), &desc, &shading);
            for &v in &views {
                dirs.weights(v, interpolation, &mut w);
                for &g in &centres {
                    let exact = improved.density(g, v) as f64;
                    err[k] += (basic.density(g, &w) as f64 - exact).abs();
                    if k == 0 {
                        sum += exact;
                    }
                }
            }
        }
        report.push((n, err[0] / sum, err[1] / sum));
    }
    // Measured (summed |basic - exact| over summed exact density, source /
    // normalised), n = 6, 24, 96, 384, 1536:
    //   source     0.458 3.136 4.244 4.637 4.732 (its weights sum to ~n / (2 (m + 1)))
    //   normalised 0.368 0.309 0.146 0.050 0.015
    // The normalised form must be below the source one at every n, the source one
    // off by more than 100 % from 24 up, and the normalised one below 3 % at 1536.
    for &(n, source, normalised) in &report {
        assert!(
            normalised < source,
            "n = {n}: normalised {normalised} not below source {source}: {report:?}"
        );
        if n >= 24 {
            assert!(source > 1.0, "n = {n}: {report:?}");
        }
    }
    assert!(report[4].2 < 0.03, "{report:?}");
}

// ---------------------------------------------------------------------------
// §8 item 3 for the anisotropic methods: switching levels keeps the light.

#[test]
fn a_flake_keeps_its_light_at_every_level_with_every_method() {
    let text = |method: &str, level: u32| {
        format!(
            r#"
[output]
width = 96
height = 96
frames = 1
[camera]
position = [0.0, 0.0, 0.0]
target = [0.0, 0.0, 1.0]
fov_deg = 24
near = 0.01
far = 1.0
[sky]
top = [0.0, 0.0, 0.0]
bottom = [0.0, 0.0, 0.0]
[shading]
gamma = 0.02
[snow]
count = 0
prototypes = 3
size_mm = [5.0, 5.0]
[texture]
method = "{method}"
resolution = 64
[[object]]
prototype = 2
position = [0.0, 0.0, 0.07]
rotation_deg = [35, 20, 0]
level = {level}
"#
        )
    };
    // Measured (light at levels 1..6 over level 0, optically thin, gamma 0.02):
    //   isotropic 1.016 1.021 1.036 1.040 1.044 1.014
    //   basic     1.010 1.014 1.024 1.028 1.023 1.052
    //   improved  1.000 0.996 1.004 1.006 1.004 0.999
    // (the improved type is cut exactly at every level; the isotropic one averages
    // blocks of the finest grid; the basic one also re-registers its normals).
    for (method, tolerance) in [("isotropic", 0.07), ("basic", 0.08), ("improved", 0.015)] {
        let light: Vec<f32> = (0..7)
            .map(|l| {
                let film = render_one(&scene(&parse(&text(method, l))), 0);
                assert_finite(&film, method);
                total_light(&film)
            })
            .collect();
        assert!(light[0] > 1.0, "{method}: the flake is drawn: {light:?}");
        for (l, v) in light.iter().enumerate() {
            let r = v / light[0];
            assert!(
                (r - 1.0).abs() < tolerance,
                "{method} level {l}: {r} of level 0 ({light:?})"
            );
        }
    }
}

/// `1 - transmittance` summed over the 9 rows around h/4, h/2 and 3h/4: the helix
/// rendered unlit in front of a white sky, so that each pixel is its transmittance.
fn absorption_bands(method: &str) -> [f32; 3] {
    let texture = format!("method = \"{method}\"");
    let desc = parse(&common::edit(
        include_str!("../configs/helix.toml"),
        &[
            ("output", "width = 96\nheight = 96"),
            ("texture", &texture),
            ("sky", "top = [1, 1, 1]\nbottom = [1, 1, 1]"),
            ("light", "intensity = 0\nambient = 0"),
        ],
    ));
    let film = render_one(&scene(&desc), 0);
    assert_finite(&film, method);
    let (w, h) = (film.width as usize, film.height as usize);
    [h / 4, h / 2, 3 * h / 4].map(|c| {
        film.pixels[(c - 4) * w..(c + 5) * w]
            .iter()
            .map(|p| 1.0 - p.x)
            .sum()
    })
}

#[test]
fn the_helix_is_thinner_in_the_middle_only_with_the_anisotropic_methods() {
    // The density itself, not the light: the middle turns are seen edge-on, so an
    // anisotropic texture absorbs less there than the isotropic one, which does not
    // depend on the direction. Measured absorption (quarter, middle, three-quarter
    // band): isotropic 65.3 102.0 126.0, basic 41.6 51.3 83.6, improved 36.6 6.8
    // 72.4. Relative to the isotropic texture the middle keeps 0.067 (improved)
    // against 0.56 and 0.57 in the quarter bands, and 0.50 (basic) against 0.64 and
    // 0.66: the basic type's interpolation (half weight at 11.7 degrees for its 384
    // points) spreads the edge-on dip, a few degrees wide here, over its
    // neighbours. Bounds: improved below 0.2 and half its quarter bands, basic
    // below 0.6 and 0.9 times its quarter bands.
    let iso = absorption_bands("isotropic");
    for (method, bound, of_quarters) in [("improved", 0.2, 0.5), ("basic", 0.6, 0.9)] {
        let a = absorption_bands(method);
        let rel: Vec<f32> = a.iter().zip(&iso).map(|(a, i)| a / i).collect();
        assert!(
            rel[1] < bound && rel[1] < of_quarters * rel[0].min(rel[2]),
            "{method}: absorption relative to isotropic, by band: {rel:?} ({a:?} vs {iso:?})"
        );
    }
}
