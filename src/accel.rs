//! The per-frame BVH over the flakes in view: the only user of obvhs.
//!
//! It is rebuilt every frame (flakes move and tumble; a PLOC rebuild of the
//! camera-relative bounds is cheaper than tracking refits, and the builder's buffers
//! are kept across frames). It hides obvhs' id remapping: after each build the slots
//! are mapped back to instance indices, so callers only see their own ids.
//!
//! obvhs' all-hit traversal hands over every leaf the ray's box test passes; the caller
//! tests each candidate exactly (in flake space) and sorts what it keeps.
//!
//! It also holds [`TriangleBvh`], the per-prototype triangle BVH (flake space, mm) that
//! the geometry reference renderer traces (`integrator::geometry`).

use glam::{Vec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::{bvh2_to_cwbvh::bvh2_to_cwbvh, CwBvh};
use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;

use crate::math::{Bounds, Ray};

/// A BVH over instance bounds, reused across frames.
pub struct FlakeBvh {
    builder: PlocBuilder,
    bvh: Bvh2,
    /// The wide BVH that rays traverse, converted from `bvh` after each build.
    cwbvh: CwBvh,
    aabbs: Vec<Aabb>,
    /// The instance index of each of `aabbs`.
    ids: Vec<u32>,
    /// Instance index of each wide-BVH primitive slot.
    slot_instance: Vec<u32>,
}

impl Default for FlakeBvh {
    fn default() -> Self {
        Self::new()
    }
}

impl FlakeBvh {
    pub fn new() -> Self {
        FlakeBvh {
            builder: PlocBuilder::new(),
            bvh: Bvh2::default(),
            cwbvh: CwBvh::default(),
            aabbs: Vec::new(),
            ids: Vec::new(),
            slot_instance: Vec::new(),
        }
    }

    /// Rebuilds over `bounds` (index = instance id).
    pub fn build(&mut self, bounds: &[Bounds]) {
        self.ids.clear();
        self.ids.extend(0..bounds.len() as u32);
        self.rebuild(bounds.iter());
    }

    /// Rebuilds over the instances `ids` only, of `bounds` (index = instance id).
    pub fn build_subset(&mut self, bounds: &[Bounds], ids: &[u32]) {
        self.ids.clear();
        self.ids.extend_from_slice(ids);
        self.rebuild(ids.iter().map(|&i| &bounds[i as usize]));
    }

    /// Rebuilds over `bounds`, those of `self.ids` in order.
    fn rebuild<'a>(&mut self, bounds: impl Iterator<Item = &'a Bounds>) {
        self.aabbs.clear();
        self.aabbs
            .extend(bounds.map(|b| Aabb::new(b.min.into(), b.max.into())));
        self.slot_instance.clear();
        if self.aabbs.is_empty() {
            self.bvh = Bvh2::default();
            self.cwbvh = CwBvh::default();
            return;
        }
        self.builder.build_with_bvh(
            &mut self.bvh,
            PlocSearchDistance::Minimum,
            &self.aabbs,
            (0..self.aabbs.len() as u32).collect(),
            SortPrecision::U64,
            0,
        );
        // A fresh tree: the leaf lookup of `refit` must be recomputed.
        self.bvh.primitives_to_nodes.clear();
        self.convert();
    }

    /// The wide BVH from the binary one, and the slot-to-instance map.
    fn convert(&mut self) {
        self.cwbvh = bvh2_to_cwbvh(&self.bvh, 3, true, false);
        self.slot_instance.clear();
        self.slot_instance.extend(
            self.cwbvh
                .primitive_indices
                .iter()
                .map(|&p| self.ids[p as usize]),
        );
    }

    /// Refits the last build to new `bounds` of the same instances (same count and
    /// order) instead of rebuilding. Kept for the benchmark that decides between the
    /// two: flakes that wrap around the region jump across it, so a refitted tree
    /// degrades within frames, and the rebuild measures cheap enough (docs/performance.md, "BVH: rebuild, not refit").
    pub fn refit(&mut self, bounds: &[Bounds]) {
        if bounds.len() != self.aabbs.len()
            || self.aabbs.is_empty()
            || self.ids.len() != bounds.len()
        {
            self.build(bounds);
            return;
        }
        self.bvh.init_primitives_to_nodes_if_uninit();
        for (i, b) in bounds.iter().enumerate() {
            let aabb = Aabb::new(b.min.into(), b.max.into());
            self.aabbs[i] = aabb;
            let node = self.bvh.primitives_to_nodes[i] as usize;
            self.bvh.nodes[node].set_aabb(aabb);
        }
        self.bvh.refit_all();
        self.convert();
    }

    pub fn len(&self) -> usize {
        self.aabbs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.aabbs.is_empty()
    }

    /// Calls `f(instance)` for every instance whose box the ray may cross within
    /// `[0, t_max]`. Order is unspecified; an instance is reported once.
    pub fn candidates(&self, ray: &Ray, t_max: f32, mut f: impl FnMut(u32)) {
        if self.aabbs.is_empty() {
            return;
        }
        let r = obvhs_ray(ray.origin, ray.dir, 0.0, t_max);
        self.cwbvh.ray_traverse_anyhit(r, |_, slot| {
            f(self.slot_instance[slot]);
        });
    }
}

/// obvhs' wide-BVH node test (`cwbvh::node::EPSILON`) clamps the entry of every
/// child box to at least 1e-4 of the ray's parameter, whatever the ray's `tmin`: a
/// box that the ray leaves before that is never opened. The parameter of the rays
/// traced here is world metres (flake-space directions have length 1000), so without
/// a remedy every triangle within 0.1 mm of a ray's origin is lost: a shadow ray from
/// one plate missed the plate crossing it near their common line, and a camera ray
/// the triangles just inside the bound it enters at (issue 11, item 7).
const NODE_EPSILON: f32 = 1e-4;

/// How far back along the ray the traversal starts, in the ray's parameter: every
/// box the ray meets at a parameter `>= 0` is met at `>= SHIFT > NODE_EPSILON` from
/// the shifted origin. The primitives are still tested against the caller's ray.
const SHIFT: f32 = 4.0 * NODE_EPSILON;

/// The obvhs ray that traverses for `origin + t dir`, `t` in `[t_min, t_max]`: its
/// origin moved back by [`SHIFT`] (so its parameter is `t + SHIFT`). A direction
/// component of -0.0 is made +0.0: obvhs takes the traversal octant from the sign
/// bits but inverts -0.0 to a positive value, and such a ray (e.g. exactly along -z)
/// misses every node.
fn obvhs_ray(origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> obvhs::ray::Ray {
    let dir = dir + Vec3::ZERO;
    obvhs::ray::Ray::new(
        Vec3A::from(origin - dir * SHIFT),
        Vec3A::from(dir),
        t_min + SHIFT,
        t_max + SHIFT,
    )
}

/// The caller's ray, which the primitives are tested against (`tmin`, `tmax` in its
/// own parameter).
fn exact_ray(origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> obvhs::ray::Ray {
    obvhs::ray::Ray::new(
        Vec3A::from(origin),
        Vec3A::from(dir + Vec3::ZERO),
        t_min,
        t_max,
    )
}

/// Möller-Trumbore: `t` in the ray's `[tmin, tmax]` where it crosses `tri`, else
/// infinity. Barycentrics within a hair (1e-6) outside the triangle count as inside, so
/// a ray through an edge shared by two triangles is not lost between them (obvhs'
/// own test rejects a barycentric of -0.0).
#[inline]
fn intersect(tri: &Triangle, ray: &obvhs::ray::Ray) -> f32 {
    const EDGE: f32 = 1e-6;
    let e1 = tri.v1 - tri.v0;
    let e2 = tri.v2 - tri.v0;
    let p = ray.direction.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return f32::INFINITY;
    }
    let inv = 1.0 / det;
    let s = ray.origin - tri.v0;
    let u = s.dot(p) * inv;
    if !(-EDGE..=1.0 + EDGE).contains(&u) {
        return f32::INFINITY;
    }
    let q = s.cross(e1);
    let v = ray.direction.dot(q) * inv;
    if v < -EDGE || u + v > 1.0 + EDGE {
        return f32::INFINITY;
    }
    let t = e2.dot(q) * inv;
    if t >= ray.tmin && t <= ray.tmax {
        t
    } else {
        f32::INFINITY
    }
}

/// A BVH over one prototype's triangles in flake space (mm), built once. Triangle ids
/// are the caller's (positions in the slice given to [`TriangleBvh::new`]).
pub struct TriangleBvh {
    cwbvh: CwBvh,
    /// Triangles in wide-BVH primitive slot order.
    tris: Vec<Triangle>,
    /// Caller's id of each slot.
    slot_tri: Vec<u32>,
}

impl TriangleBvh {
    /// Builds over `tris` (each `[v0, v1, v2]`, flake mm).
    pub fn new(tris: &[[Vec3; 3]]) -> TriangleBvh {
        let input: Vec<Triangle> = tris
            .iter()
            .map(|t| Triangle {
                v0: t[0].into(),
                v1: t[1].into(),
                v2: t[2].into(),
            })
            .collect();
        if input.is_empty() {
            return TriangleBvh {
                cwbvh: CwBvh::default(),
                tris: Vec::new(),
                slot_tri: Vec::new(),
            };
        }
        let mut time = std::time::Duration::ZERO;
        let cwbvh = build_cwbvh_from_tris(&input, BvhBuildParams::medium_build(), &mut time);
        let slot_tri = cwbvh.primitive_indices.clone();
        let tris = slot_tri.iter().map(|&i| input[i as usize]).collect();
        TriangleBvh {
            cwbvh,
            tris,
            slot_tri,
        }
    }

    /// The nearest triangle `origin + t dir` hits with `t` in `[t_min, t_max]`, other
    /// than `skip`: `(t, id)`. `dir` need not be unit.
    pub fn closest(
        &self,
        origin: Vec3,
        dir: Vec3,
        (t_min, t_max): (f32, f32),
        skip: Option<u32>,
    ) -> Option<(f32, u32)> {
        if self.tris.is_empty() {
            return None;
        }
        let exact = exact_ray(origin, dir, t_min, t_max);
        let mut best: Option<(f32, u32)> = None;
        let mut hit = RayHit::none();
        self.cwbvh
            .ray_traverse(obvhs_ray(origin, dir, t_min, t_max), &mut hit, |_, slot| {
                let id = self.slot_tri[slot];
                if Some(id) == skip {
                    return f32::INFINITY;
                }
                let t = intersect(&self.tris[slot], &exact);
                if t < best.map_or(f32::INFINITY, |b| b.0) {
                    best = Some((t, id));
                }
                // The traversal's own parameter, to prune the boxes beyond the hit
                // (rounded up: a box is never pruned before the hit).
                best.map_or(f32::INFINITY, |b| (b.0 + SHIFT).next_up())
            });
        best
    }

    /// Whether any triangle but `skip` is hit with `t` in `[t_min, t_max]`.
    pub fn occluded(
        &self,
        origin: Vec3,
        dir: Vec3,
        (t_min, t_max): (f32, f32),
        skip: Option<u32>,
    ) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let exact = exact_ray(origin, dir, t_min, t_max);
        // Any hit of the caller's ray ends the traversal: 0 is below every `tmax`.
        !self
            .cwbvh
            .ray_traverse_miss(obvhs_ray(origin, dir, t_min, t_max), |_, slot| {
                if Some(self.slot_tri[slot]) == skip {
                    return f32::INFINITY;
                }
                if intersect(&self.tris[slot], &exact).is_finite() {
                    0.0
                } else {
                    f32::INFINITY
                }
            })
    }

    /// Triangles held.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_exactly_the_boxes_a_ray_crosses() {
        let mut bounds = Vec::new();
        for i in 0..1000 {
            let c = Vec3::new((i % 10) as f32, ((i / 10) % 10) as f32, (i / 100) as f32);
            bounds.push(Bounds::new(c - Vec3::splat(0.2), c + Vec3::splat(0.2)));
        }
        let mut bvh = FlakeBvh::new();
        bvh.build(&bounds);
        let ray = Ray::new(Vec3::new(3.0, 4.0, -5.0), Vec3::Z);
        let mut hits = Vec::new();
        bvh.candidates(&ray, f32::INFINITY, |i| {
            if bounds[i as usize]
                .intersect(&ray, 0.0, f32::INFINITY)
                .is_some()
            {
                hits.push(i);
            }
        });
        hits.sort();
        let expected: Vec<u32> = (0..10).map(|z| 3 + 10 * 4 + 100 * z).collect();
        assert_eq!(hits, expected);
        // A ray starting inside a box still reports it.
        let inside = Ray::new(Vec3::new(3.0, 4.0, 0.0), Vec3::X);
        let mut found = false;
        bvh.candidates(&inside, f32::INFINITY, |i| found |= i == 43);
        assert!(found);
    }

    #[test]
    fn triangle_bvh_finds_the_nearest_hit_and_skips() {
        // Ten unit squares (two triangles each) at z = 0..10.
        let mut tris = Vec::new();
        for z in 0..10 {
            let z = z as f32;
            let (a, b, c, d) = (
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, -1.0, z),
                Vec3::new(1.0, 1.0, z),
                Vec3::new(-1.0, 1.0, z),
            );
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
        let bvh = TriangleBvh::new(&tris);
        let o = Vec3::new(0.3, 0.2, -5.0);
        let (t, id) = bvh.closest(o, Vec3::Z, (0.0, f32::INFINITY), None).unwrap();
        assert!((t - 5.0).abs() < 1e-5 && id / 2 == 0, "{t} {id}");
        let (t, id2) = bvh
            .closest(o, Vec3::Z, (0.0, f32::INFINITY), Some(id))
            .unwrap();
        assert!((t - 6.0).abs() < 1e-5 && id2 / 2 == 1, "{t} {id2}");
        assert!(bvh
            .closest(o, -Vec3::Z, (0.0, f32::INFINITY), None)
            .is_none());
        assert!(bvh.occluded(o, Vec3::Z, (0.0, 5.5), None));
        assert!(!bvh.occluded(o, Vec3::Z, (0.0, 4.5), None));
        // A ray exactly along the shared diagonal of a square's two triangles hits.
        let o = Vec3::new(0.0, 0.0, -5.0);
        assert!(bvh
            .closest(o, Vec3::Z, (0.0, f32::INFINITY), None)
            .is_some());
        let o = Vec3::new(0.3, 0.3, 9.5);
        let (t, _) = bvh
            .closest(o, -Vec3::Z, (0.0, f32::INFINITY), None)
            .unwrap();
        assert!((t - 0.5).abs() < 1e-5);
        assert!(TriangleBvh::new(&[])
            .closest(o, Vec3::Z, (0.0, 1.0), None)
            .is_none());
    }

    #[test]
    fn triangles_and_boxes_right_at_the_origin_are_found() {
        // obvhs opens no box that the ray leaves within 1e-4 of its parameter: a
        // plate 1e-5 ahead of the origin along a direction of length 1000 (flake mm
        // per world metre, as the geometry renderer traces) is found all the same.
        let tris = [
            [
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
            ],
            [
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
        ];
        let bvh = TriangleBvh::new(&tris);
        let dir = Vec3::new(0.0, 0.0, 1000.0);
        for gap in [1e-2, 1e-3, 1e-5] {
            let o = Vec3::new(0.2, 0.1, -gap);
            let (t, _) = bvh
                .closest(o, dir, (0.0, f32::INFINITY), None)
                .unwrap_or_else(|| panic!("plate {gap} mm ahead missed"));
            assert!((t * 1000.0 - gap).abs() < 1e-3 * gap, "{t} {gap}");
            assert!(bvh.occluded(o, dir, (0.0, f32::INFINITY), None));
            assert!(!bvh.occluded(o, -dir, (0.0, f32::INFINITY), None));
        }
        // A box the ray leaves 1e-5 after its origin is reported.
        let mut flakes = FlakeBvh::new();
        flakes.build(&[Bounds::new(Vec3::splat(-1.0), Vec3::splat(1.0))]);
        let ray = Ray::new(Vec3::new(0.0, 0.0, 1.0 - 1e-5), Vec3::Z);
        let mut n = 0;
        flakes.candidates(&ray, f32::INFINITY, |_| n += 1);
        assert_eq!(n, 1);
    }

    #[test]
    fn empty_bvh_reports_nothing() {
        let mut bvh = FlakeBvh::new();
        bvh.build(&[]);
        let mut n = 0;
        bvh.candidates(&Ray::new(Vec3::ZERO, Vec3::Z), 1.0, |_| n += 1);
        assert_eq!(n, 0);
    }
}
