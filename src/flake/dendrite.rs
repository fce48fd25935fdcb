//! Dendrites: flat six-armed stars in the plane z = 0 (docs/method.md §3,
//! step 0, "dendritic six-armed stars"). Millimetres throughout.
//!
//! Shape, in the frame of one arm (arm along +x, `R` the radius, `w = arm_width * R`):
//! - a central hexagon of circumradius `w`, its flat sides facing the arms, so that
//!   each arm's base matches one side exactly (no overlap);
//! - each arm a thin strip of width `w` from that side to `R - tip`, ending in a
//!   pointed tip with a 60 degree apex at exactly `R`; strip and tip are emitted as
//!   one convex pentagon;
//! - on both sides of the arm, `branches` side branches (one count per crystal, drawn
//!   from the inclusive range), their bases evenly spaced from `branch_start * R` to
//!   near the tip, at `branch_angle_deg` from the arm, pointing outward. The longest is
//!   `branch_length * R`; lengths fall in proportion to the distance left to the tip,
//!   each jittered by up to 15 %. Each branch is one convex pentagon (a strip cut
//!   flush along the arm's edge, with a 60 degree pointed tip); branches are narrowed
//!   so that neighbouring ones never overlap, and shortened so that they stay inside
//!   their arm's 60 degree sector and within `0.97 R` of the centre (the arm tips
//!   alone set the tip-to-tip diameter `2 R`).
//!
//! The branch pattern is drawn once and repeated on all six arms, mirrored on the two
//! sides of each, so a crystal is exactly six-fold (and mirror) symmetric, like a
//! real one. Polygons: `1 + 6 * (1 + 2 * branches)` at most (55 for 4 branches).
//!
//! TOML read (via `config`):
//!
//! ```toml
//! [snow.dendrite]
//! arm_width = 0.08         # fraction of the radius
//! branches = [3, 6]        # per side of each arm, inclusive range
//! branch_start = 0.25      # fraction of the radius
//! branch_length = 0.35     # fraction of the radius, the innermost branch
//! branch_angle_deg = 60.0  # between arm and branch
//! ```

use glam::{Vec2, Vec3};
use rand::Rng;

use super::{finite_or, recentre, uniform_u32, Mesh, Polygon};
use crate::config::DendriteDesc;

const SQRT3: f32 = 1.732_050_8;

/// Branches per side beyond this are ignored (the configuration allows up to 32).
const MAX_BRANCHES: u32 = 64;

/// Farthest a branch vertex may reach from the centre, fraction of the radius.
const BRANCH_REACH: f32 = 0.97;

/// One flat six-armed star of tip radius `radius_mm`, centred on the origin in z = 0.
/// A radius that is not finite and positive (never, after validation) gives an empty
/// mesh.
pub fn dendrite(desc: &DendriteDesc, radius_mm: f32, rng: &mut impl Rng) -> Mesh {
    let r = radius_mm;
    if !(r.is_finite() && r > 0.0) {
        return Mesh::default();
    }
    // Step 1: parameters, guarded against stray values (config has validated them).
    let w = finite_or(desc.arm_width, 0.08).clamp(1e-3, 0.5) * r;
    let shape = ArmShape {
        r,
        w,
        apothem: 0.5 * SQRT3 * w,
        tip_base: r - (0.5 * SQRT3 * w).min(0.3 * (r - 0.5 * SQRT3 * w)),
    };
    let count = uniform_u32(rng, desc.branches.0, desc.branches.1).min(MAX_BRANCHES);
    let angle = finite_or(desc.branch_angle_deg, 60.0)
        .clamp(10.0, 90.0)
        .to_radians();
    let start = finite_or(desc.branch_start, 0.25).clamp(0.0, 1.0);
    let length = finite_or(desc.branch_length, 0.35).clamp(0.0, 1.0);

    // Step 2: the branch pattern of one side of one arm, drawn once.
    let pattern = shape.branches(count, angle, start * r, length * r, rng);

    // Step 3: the central hexagon, then six arms with their branches on both sides.
    let mut polygons = Vec::with_capacity(1 + 6 * (1 + 2 * pattern.len()));
    let hexagon = (0..6)
        .map(|k| {
            let a = (30.0 + 60.0 * k as f32).to_radians();
            Vec3::new(w * a.cos(), w * a.sin(), 0.0)
        })
        .collect();
    polygons.push(Polygon::new(hexagon));
    let arm = [
        Vec2::new(shape.apothem, -0.5 * w),
        Vec2::new(shape.tip_base, -0.5 * w),
        Vec2::new(r, 0.0),
        Vec2::new(shape.tip_base, 0.5 * w),
        Vec2::new(shape.apothem, 0.5 * w),
    ];
    for j in 0..6 {
        let (sin, cos) = (60.0 * j as f32).to_radians().sin_cos();
        let place = |v: Vec2| Vec3::new(v.x * cos - v.y * sin, v.x * sin + v.y * cos, 0.0);
        polygons.push(Polygon::new(arm.iter().map(|&v| place(v)).collect()));
        for branch in &pattern {
            polygons.push(Polygon::new(branch.iter().map(|&v| place(v)).collect()));
            // The mirror image (y -> -y), reversed to stay counter-clockwise.
            let mirrored = branch
                .iter()
                .rev()
                .map(|&v| place(Vec2::new(v.x, -v.y)))
                .collect();
            polygons.push(Polygon::new(mirrored));
        }
    }
    let mut mesh = Mesh { polygons };
    recentre(&mut mesh);
    mesh
}

/// Dimensions of one arm, in its own frame (arm along +x), millimetres.
struct ArmShape {
    /// Tip radius.
    r: f32,
    /// Arm width (also the central hexagon's circumradius).
    w: f32,
    /// Where the arm starts: the central hexagon's apothem.
    apothem: f32,
    /// Where the pointed tip starts.
    tip_base: f32,
}

impl ArmShape {
    /// The side branches on the +y side of the arm, each a convex pentagon listed
    /// counter-clockwise; `angle` in radians, `start` and `length` in millimetres.
    fn branches(
        &self,
        count: u32,
        angle: f32,
        start: f32,
        length: f32,
        rng: &mut impl Rng,
    ) -> Vec<[Vec2; 5]> {
        if count == 0 {
            return Vec::new();
        }
        let (sin, cos) = angle.sin_cos();
        let dir = Vec2::new(cos, sin);
        let side = Vec2::new(-sin, cos);
        // The sector's boundary at +30 degrees, as an outward normal.
        let wedge = Vec2::new(-0.5, 0.5 * SQRT3);
        let margin = 2e-3 * self.r;

        // Step 1: spacing and half-width, so that neighbouring footprints on the arm's
        // edge (each `2 half / sin` long) never overlap, nor the first one the hexagon.
        let first = start.clamp(self.apothem, 0.9 * self.tip_base);
        let n = count as f32;
        let mut half = (0.3 * self.w).min(0.4 * (self.tip_base - first) / n * sin);
        let first = first.max(self.apothem + half / sin + 4.0 * margin);
        let spacing = (self.tip_base - first).max(0.0) / n;
        half = half.min(0.4 * spacing * sin);
        let tip = SQRT3 * half;
        let front = half * cos / sin;

        // Step 2: one branch per base position, as long as asked or as fits.
        let mut out = Vec::with_capacity(count as usize);
        for i in 0..count {
            let s = first + i as f32 * spacing;
            let jitter = 0.85 + 0.3 * rng.random::<f32>();
            let base = Vec2::new(s, 0.5 * self.w);
            let verts = |len: f32| {
                [
                    base + front * dir - half * side,
                    base + len * dir - half * side,
                    base + (len + tip) * dir,
                    base + len * dir + half * side,
                    base - front * dir + half * side,
                ]
            };
            let fits = |len: f32| {
                verts(len)
                    .iter()
                    .all(|v| v.length() <= BRANCH_REACH * self.r && wedge.dot(*v) <= -margin)
            };
            let shortest = front + half;
            if half.is_nan() || half <= 0.0 || !fits(shortest) {
                continue;
            }
            let wanted = (length * (self.r - s) / (self.r - first) * jitter).max(shortest);
            let len = if fits(wanted) {
                wanted
            } else {
                let (mut lo, mut hi) = (shortest, wanted);
                for _ in 0..24 {
                    let mid = 0.5 * (lo + hi);
                    if fits(mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                lo
            };
            out.push(verts(len));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::tests::check_mesh;
    use crate::math::{rng, Stream};

    fn desc() -> DendriteDesc {
        DendriteDesc {
            arm_width: 0.08,
            branches: (3, 6),
            branch_start: 0.25,
            branch_length: 0.35,
            branch_angle_deg: 60.0,
        }
    }

    /// The configured defaults and the corners of every range.
    fn table() -> Vec<DendriteDesc> {
        let mut out = vec![desc()];
        for arm_width in [0.01, 0.5] {
            for branches in [(0, 0), (1, 1), (32, 32)] {
                for (branch_start, branch_length) in [(0.01, 0.99), (0.99, 0.01), (0.5, 0.5)] {
                    for branch_angle_deg in [10.0, 45.0, 90.0] {
                        out.push(DendriteDesc {
                            arm_width,
                            branches,
                            branch_start,
                            branch_length,
                            branch_angle_deg,
                        });
                    }
                }
            }
        }
        out
    }

    /// Overlap depth of two convex polygons in z = 0 (separating axis test); zero or
    /// negative when they are disjoint or only touch.
    fn overlap(a: &Polygon, b: &Polygon) -> f32 {
        let mut depth = f32::INFINITY;
        for p in [a, b] {
            for i in 0..p.verts.len() {
                let e = p.verts[(i + 1) % p.verts.len()] - p.verts[i];
                let axis = Vec2::new(-e.y, e.x).normalize();
                let range = |q: &Polygon| {
                    q.verts
                        .iter()
                        .map(|v| axis.dot(v.truncate()))
                        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), x| {
                            (lo.min(x), hi.max(x))
                        })
                };
                let ((lo_a, hi_a), (lo_b, hi_b)) = (range(a), range(b));
                depth = depth.min(hi_a.min(hi_b) - lo_a.max(lo_b));
            }
        }
        depth
    }

    #[test]
    fn dendrites_are_valid_flat_and_sized() {
        for (case, d) in table().iter().enumerate() {
            let mut g = rng(1, Stream::Crystal, &[case as u64]);
            let r = 2.5;
            let mesh = dendrite(d, r, &mut g);
            check_mesh(&mesh);
            assert!(
                (mesh.radius() - r).abs() <= 1e-5 * r,
                "case {case}: {}",
                mesh.radius()
            );
            assert!(mesh
                .polygons
                .iter()
                .flat_map(|p| &p.verts)
                .all(|v| v.z == 0.0));
            let branches = (mesh.polygons.len() - 7) / 12;
            assert_eq!(mesh.polygons.len(), 7 + 12 * branches, "case {case}");
            assert!(branches as u32 <= d.branches.1);
            assert!(mesh.polygons.len() <= 1 + 6 * (1 + 2 * 32));
        }
    }

    #[test]
    fn default_dendrites_have_all_their_branches() {
        for i in 0..50 {
            let mesh = dendrite(&desc(), 1.0, &mut rng(2, Stream::Crystal, &[i]));
            let branches = (mesh.polygons.len() - 7) / 12;
            assert!((3..=6).contains(&branches), "{branches} branches per side");
        }
    }

    #[test]
    fn no_two_polygons_overlap() {
        let unit = |x: f32| {
            Polygon::new(vec![
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(x + 1.0, 0.0, 0.0),
                Vec3::new(x + 1.0, 1.0, 0.0),
                Vec3::new(x, 1.0, 0.0),
            ])
        };
        assert!((overlap(&unit(0.0), &unit(0.75)) - 0.25).abs() < 1e-6);
        assert!(overlap(&unit(0.0), &unit(1.0)) <= 0.0);
        for (case, d) in table().iter().enumerate() {
            let mesh = dendrite(d, 1.0, &mut rng(3, Stream::Crystal, &[case as u64]));
            let p = &mesh.polygons;
            for i in 0..p.len() {
                for j in 0..i {
                    let depth = overlap(&p[i], &p[j]);
                    assert!(
                        depth <= 1e-4,
                        "case {case}: polygons {j} and {i} overlap by {depth}"
                    );
                }
            }
        }
    }

    #[test]
    fn dendrites_are_six_fold_symmetric() {
        for (case, d) in table().iter().enumerate() {
            let mesh = dendrite(d, 3.0, &mut rng(4, Stream::Crystal, &[case as u64]));
            // Area of the polygons around each arm (the central hexagon excluded).
            let mut sectors = [0.0f64; 6];
            for p in &mesh.polygons[1..] {
                let c = p.verts.iter().copied().sum::<Vec3>() / p.verts.len() as f32;
                let k = (c.y.atan2(c.x).to_degrees() / 60.0).round().rem_euclid(6.0) as usize;
                sectors[k] += f64::from(p.area());
            }
            for s in sectors {
                assert!(
                    (s - sectors[0]).abs() <= 1e-5 * sectors[0],
                    "case {case}: {sectors:?}"
                );
            }
        }
    }

    #[test]
    fn same_stream_same_dendrite() {
        let a = dendrite(&desc(), 1.0, &mut rng(5, Stream::Crystal, &[0]));
        let b = dendrite(&desc(), 1.0, &mut rng(5, Stream::Crystal, &[0]));
        let c = dendrite(&desc(), 1.0, &mut rng(5, Stream::Crystal, &[1]));
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn bad_radius_gives_an_empty_mesh() {
        for r in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            let mesh = dendrite(&desc(), r, &mut rng(6, Stream::Crystal, &[0]));
            assert!(mesh.polygons.is_empty());
        }
    }
}
