//! Property tests (proptest): clipping conserves area and stays inside the voxel;
//! texture density is non-negative and bounded by the level's peak; transmittance
//! stays in [0, 1] and never increases along a ray; radiance is non-negative and
//! finite; a direction set of any n is unit-length and deterministic.

mod common;

use std::sync::OnceLock;

use glam::Vec3;
use proptest::prelude::*;
use snowfall::accel::FlakeBvh;
use snowfall::integrator::{volume, Integrator, Scratch};
use snowfall::math::Ray;
use snowfall::scene::{Frame, PrepareTimes, Scene};
use snowfall::texture::clip::{area_vector, split_into_voxels};

fn vec3(range: f32) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn unit() -> impl Strategy<Value = Vec3> {
    vec3(1.0)
        .prop_filter("not too short", |v| v.length() > 0.05)
        .prop_map(|v| v.normalize())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// A triangle inside the grid is cut into pieces whose areas add up to its own
    /// and whose corners lie in their voxels.
    #[test]
    fn clipping_conserves_area_and_stays_in_the_voxel(
        a in vec3(1.0), b in vec3(1.0), c in vec3(1.0), n in 1u32..9,
    ) {
        let centre = Vec3::splat(n as f32 * 0.5);
        let scale = n as f32 * 0.49;
        let tri = [centre + a * scale, centre + b * scale, centre + c * scale];
        let area = area_vector(&tri).length();
        prop_assume!(area > 1e-4);
        let mut pieces = Vec::new();
        split_into_voxels(&tri, n, &mut pieces);
        let sum: f32 = pieces.iter().map(|p| area_vector(&p.verts).length()).sum();
        prop_assert!((sum - area).abs() <= 1e-4 * area.max(1.0), "{sum} vs {area}");
        for p in &pieces {
            let lo = Vec3::new(p.voxel[0] as f32, p.voxel[1] as f32, p.voxel[2] as f32);
            for v in &p.verts {
                let d = *v - lo;
                prop_assert!(d.min_element() >= -1e-4 && d.max_element() <= 1.0 + 1e-4,
                    "corner {v} outside voxel {:?}", p.voxel);
            }
        }
    }

    /// Every direction set is unit-length, of the size asked, and the same twice.
    #[test]
    fn direction_sets_are_unit_and_deterministic(n in 1usize..160, seed in 0u64..4) {
        let a = snowfall::math::sphere::repulsion_directions(n, seed);
        let b = snowfall::math::sphere::repulsion_directions(n, seed);
        prop_assert_eq!(a.len(), n);
        prop_assert_eq!(&a, &b);
        for d in &a {
            prop_assert!((d.length() - 1.0).abs() < 1e-5, "{d}");
        }
    }
}

/// One small scene per method (its frame 0 prepared), shared by the cases.
fn scenes() -> &'static Vec<(Scene, Frame)> {
    static S: OnceLock<Vec<(Scene, Frame)>> = OnceLock::new();
    S.get_or_init(|| {
        ["isotropic", "basic", "improved"]
            .iter()
            .map(|m| {
                let desc = common::small_with(&[
                    ("texture", &format!("method = \"{m}\"\nresolution = 16")),
                    ("light", "shadows = true"),
                ]);
                let scene = Scene::new(&desc).unwrap();
                let frame = scene.prepare(0, FlakeBvh::new(), &mut PrepareTimes::default());
                (scene, frame)
            })
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Density anywhere in (and around) a flake's grid, along any direction, is in
    /// [0, peak] for every method and level.
    #[test]
    fn density_is_non_negative_and_bounded(
        method in 0usize..3, which in 0usize..64, u in vec3(0.6), dir in unit(),
    ) {
        let (_, frame) = &scenes()[method];
        prop_assume!(!frame.instances.is_empty());
        let inst = &frame.instances[which % frame.instances.len()];
        let Some(texture) = &inst.texture else { return Ok(()) };
        let n = inst.n as f32;
        let g = Vec3::splat(n * 0.5) + u * n * 1.2;
        let mut weights = Vec::new();
        texture.facing(dir, &mut weights);
        let rho = texture.density(g, dir, &weights);
        let peak = texture.peak_density();
        prop_assert!(rho.is_finite() && rho >= 0.0, "{rho}");
        prop_assert!(rho <= peak * (1.0 + 1e-4) + 1e-6, "{rho} > peak {peak}");
    }

    /// Along any camera ray the transmittance is in [0, 1] and never increases, and
    /// the radiance is finite and non-negative, for the volume and geometry renderers.
    #[test]
    fn transmittance_falls_and_radiance_is_non_negative(
        method in 0usize..3, x in 0.0f32..64.0, y in 0.0f32..48.0, ts in proptest::collection::vec(0.0f32..3.0, 2..8),
    ) {
        let (scene, frame) = &scenes()[method];
        let ray = scene.camera.ray(x, y);
        let mut ts = ts;
        ts.sort_by(f32::total_cmp);
        let mut last = 1.0f32;
        for &t in &ts {
            let tr = volume::transmittance_to(scene, frame, &ray, t);
            prop_assert!((0.0..=1.0).contains(&tr), "T({t}) = {tr}");
            prop_assert!(tr <= last + 1e-6, "T rose from {last} to {tr} at {t}");
            last = tr;
        }
        let mut scratch = Scratch::default();
        for integrator in [Integrator::Volume, Integrator::Level] {
            let l = integrator.radiance(scene, frame, &ray, &mut scratch);
            prop_assert!(l.is_finite() && l.min_element() >= 0.0, "{l}");
        }
        let ray = Ray::new(ray.origin, ray.dir);
        let geo = Integrator::Geometry { spp: 1, level: false };
        for i in &frame.instances {
            scene.geometry(i.prototype);
        }
        let l = geo.radiance(scene, frame, &ray, &mut scratch);
        prop_assert!(l.is_finite() && l.min_element() >= 0.0, "{l}");
    }
}
