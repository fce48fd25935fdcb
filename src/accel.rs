//! The per-frame BVH over the flakes in view: the only user of obvhs.
//!
//! It is rebuilt every frame (flakes move and tumble; a PLOC rebuild of the
//! camera-relative bounds is cheaper than tracking refits, and the builder's buffers
//! are kept across frames). It hides obvhs' id remapping: after each build the slots
//! are mapped back to instance indices, so callers only see their own ids.
//!
//! obvhs' all-hit traversal hands over every leaf the ray's box test passes; the caller
//! tests each candidate exactly (in flake space) and sorts what it keeps.

use glam::Vec3A;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::{bvh2_to_cwbvh::bvh2_to_cwbvh, CwBvh};
use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};

use crate::math::{Bounds, Ray};

/// A BVH over instance bounds, reused across frames.
pub struct FlakeBvh {
    builder: PlocBuilder,
    bvh: Bvh2,
    /// The wide BVH that rays traverse, converted from `bvh` after each build.
    cwbvh: CwBvh,
    aabbs: Vec<Aabb>,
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
            slot_instance: Vec::new(),
        }
    }

    /// Rebuilds over `bounds` (index = instance id).
    pub fn build(&mut self, bounds: &[Bounds]) {
        self.aabbs.clear();
        self.aabbs
            .extend(bounds.iter().map(|b| Aabb::new(b.min.into(), b.max.into())));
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
        self.slot_instance
            .extend(self.cwbvh.primitive_indices.iter().copied());
    }

    /// Refits the last build to new `bounds` of the same instances (same count and
    /// order) instead of rebuilding. Kept for the benchmark that decides between the
    /// two: flakes that wrap around the region jump across it, so a refitted tree
    /// degrades within frames, and the rebuild measures cheap enough (README.md).
    pub fn refit(&mut self, bounds: &[Bounds]) {
        if bounds.len() != self.aabbs.len() || self.aabbs.is_empty() {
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
        let r = obvhs::ray::Ray::new(Vec3A::from(ray.origin), Vec3A::from(ray.dir), 0.0, t_max);
        self.cwbvh.ray_traverse_anyhit(r, |_, slot| {
            f(self.slot_instance[slot]);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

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
    fn empty_bvh_reports_nothing() {
        let mut bvh = FlakeBvh::new();
        bvh.build(&[]);
        let mut n = 0;
        bvh.candidates(&Ray::new(Vec3::ZERO, Vec3::Z), 1.0, |_| n += 1);
        assert_eq!(n, 0);
    }
}
