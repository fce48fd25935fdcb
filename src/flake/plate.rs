//! Hexagonal plates (docs/method.md §3, step 0, "hexagonal plates"), lying in
//! z = 0 with their corners at the tip radius. Millimetres throughout.
//!
//! - Plain: one hexagon of circumradius `R`, corners at 0, 60, ... degrees.
//! - Sectored (probability `sectored`): ridges from the centre to the six corners,
//!   the look of a sectored plate. The plate becomes 12 triangles, (centre, corner,
//!   edge midpoint) and (centre, edge midpoint, next corner); centre and corners stay
//!   in z = 0 while the edge midpoints sink, so each triangle is tilted by the same
//!   2 to 5 degrees (drawn per plate) about its ridge and the normals of neighbouring
//!   triangles differ by twice that. The surface has no cracks.
//! - Rim (probability `rim`): a band along the border, `rim_height_mm` high and 8 to
//!   15 % of `R` wide (drawn per plate): outer walls standing on the border, a flat
//!   hexagonal ring (six trapezoids) on top, inner walls down to the plate. The
//!   height is capped at a quarter of `R` so that a tiny plate stays a plate; a
//!   height of (almost) zero gives no rim. With ridges, each wall is split at the
//!   edge midpoint so that it stands on the sunken surface.
//!
//! Every polygon is convex and planar; at most 42 of them (sectored with a rim).
//!
//! TOML read (via `config`):
//!
//! ```toml
//! [snow.plate]
//! sectored = 0.4         # probability of ridges
//! rim = 0.3              # probability of a rim
//! rim_height_mm = 0.05
//! ```

use glam::Vec3;
use rand::Rng;

use super::{finite_or, recentre, uniform_f32, Mesh, Polygon};
use crate::config::PlateDesc;

/// One hexagonal plate of circumradius `radius_mm`, recentred on its bounding box.
/// A radius that is not finite and positive (never, after validation) gives an empty
/// mesh.
pub fn plate(desc: &PlateDesc, radius_mm: f32, rng: &mut impl Rng) -> Mesh {
    let r = radius_mm;
    if !(r.is_finite() && r > 0.0) {
        return Mesh::default();
    }
    // Step 1: every random choice, always drawn in this order.
    let sectored = rng.random::<f32>() < finite_or(desc.sectored, 0.0);
    let has_rim = rng.random::<f32>() < finite_or(desc.rim, 0.0);
    let tilt = uniform_f32(rng, 2.0, 5.0).to_radians();
    let band = uniform_f32(rng, 0.08, 0.15);
    let height = finite_or(desc.rim_height_mm, 0.0).clamp(0.0, 0.25 * r);

    // Step 2: the plate's surface, as a function of a border point (corner k or the
    // midpoint after it) scaled by `scale` toward the centre.
    let sink = if sectored {
        0.25 * 3f32.sqrt() * r * tilt.tan()
    } else {
        0.0
    };
    let corner = |k: usize, scale: f32| {
        let a = (60.0 * (k % 6) as f32).to_radians();
        Vec3::new(scale * r * a.cos(), scale * r * a.sin(), 0.0)
    };
    let midpoint = |k: usize, scale: f32| {
        let m = 0.5 * (corner(k, scale) + corner(k + 1, scale));
        Vec3::new(m.x, m.y, -scale * sink)
    };
    let mut polygons = Vec::with_capacity(42);
    if sectored {
        for k in 0..6 {
            polygons.push(Polygon::new(vec![
                Vec3::ZERO,
                corner(k, 1.0),
                midpoint(k, 1.0),
            ]));
            polygons.push(Polygon::new(vec![
                Vec3::ZERO,
                midpoint(k, 1.0),
                corner(k + 1, 1.0),
            ]));
        }
    } else {
        polygons.push(Polygon::new((0..6).map(|k| corner(k, 1.0)).collect()));
    }

    // Step 3: the rim, walls standing on the surface up to a flat ring at `height`.
    if has_rim && height > 1e-3 * r {
        let inner = 1.0 - band;
        let up = |v: Vec3| Vec3::new(v.x, v.y, height);
        // The border at `scale`, as segments lying on the surface.
        let border = |scale: f32| -> Vec<(Vec3, Vec3)> {
            (0..6)
                .flat_map(|k| {
                    if sectored {
                        vec![
                            (corner(k, scale), midpoint(k, scale)),
                            (midpoint(k, scale), corner(k + 1, scale)),
                        ]
                    } else {
                        vec![(corner(k, scale), corner(k + 1, scale))]
                    }
                })
                .collect()
        };
        for (a, b) in border(1.0) {
            polygons.push(Polygon::new(vec![a, b, up(b), up(a)]));
        }
        for k in 0..6 {
            polygons.push(Polygon::new(vec![
                up(corner(k, 1.0)),
                up(corner(k + 1, 1.0)),
                up(corner(k + 1, inner)),
                up(corner(k, inner)),
            ]));
        }
        for (a, b) in border(inner) {
            polygons.push(Polygon::new(vec![b, a, up(a), up(b)]));
        }
    }
    let mut mesh = Mesh { polygons };
    recentre(&mut mesh);
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::tests::check_mesh;
    use crate::math::{rng, Stream};

    fn desc(sectored: f32, rim: f32) -> PlateDesc {
        PlateDesc {
            sectored,
            rim,
            rim_height_mm: 0.1,
        }
    }

    #[test]
    fn plate_variants_have_their_polygons() {
        for (sectored, rim, count) in [
            (0.0, 0.0, 1),
            (1.0, 0.0, 12),
            (0.0, 1.0, 19),
            (1.0, 1.0, 42),
        ] {
            for i in 0..20 {
                let mesh = plate(
                    &desc(sectored, rim),
                    1.5,
                    &mut rng(1, Stream::Crystal, &[i]),
                );
                check_mesh(&mesh);
                assert_eq!(mesh.polygons.len(), count, "sectored {sectored}, rim {rim}");
                let tip = mesh
                    .polygons
                    .iter()
                    .flat_map(|p| &p.verts)
                    .map(|v| v.truncate().length())
                    .fold(0.0, f32::max);
                assert!((tip - 1.5).abs() < 1e-5, "tip radius {tip}");
            }
        }
    }

    #[test]
    fn sectors_are_tilted_a_few_degrees() {
        let mesh = plate(&desc(1.0, 0.0), 1.0, &mut rng(2, Stream::Crystal, &[0]));
        for k in 0..12 {
            let (a, b) = (
                mesh.polygons[k].normal(),
                mesh.polygons[(k + 1) % 12].normal(),
            );
            let tilt = a.z.acos().to_degrees();
            assert!((2.0..=5.0).contains(&tilt), "tilt {tilt}");
            let between = a.dot(b).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(
                (3.9..=10.1).contains(&between),
                "normals {between} degrees apart"
            );
        }
    }

    #[test]
    fn rim_height_is_respected() {
        for (height, r, expected) in [(0.1, 1.0, 0.1), (1.0, 0.4, 0.1), (0.0, 1.0, 0.0)] {
            let d = PlateDesc {
                rim_height_mm: height,
                ..desc(0.0, 1.0)
            };
            let mesh = plate(&d, r, &mut rng(3, Stream::Crystal, &[0]));
            let (lo, hi) = mesh
                .polygons
                .iter()
                .flat_map(|p| &p.verts)
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v.z), hi.max(v.z))
                });
            assert!((hi - lo - expected).abs() < 1e-6, "height {}", hi - lo);
            assert_eq!(mesh.polygons.len(), if expected > 0.0 { 19 } else { 1 });
        }
    }

    #[test]
    fn probabilities_pick_the_variants() {
        let n = 2000;
        let sectored = (0..n)
            .filter(|&i| {
                plate(&desc(0.3, 0.0), 1.0, &mut rng(4, Stream::Crystal, &[i]))
                    .polygons
                    .len()
                    == 12
            })
            .count();
        let f = sectored as f64 / n as f64;
        assert!((f - 0.3).abs() < 0.045, "{f}");
    }
}
