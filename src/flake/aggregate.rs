//! Aggregates: several crystals, each at a random orientation, stuck together so that
//! they touch (docs/method.md §3, step 0, "combined"). Millimetres throughout.
//!
//! Assembly: the first crystal sits at the origin. Each next one picks a target (the
//! centroid of a random polygon of a random crystal already placed), an anchor on
//! itself (the centroid of one of its own polygons) and a random approach direction;
//! it starts far out along that direction, anchor on the line through the target,
//! and moves toward the target by conservative advancement: each step is the
//! current gap to the cluster minus half the contact distance `eps` (1 % of the
//! moving crystal's radius), which no translation that short can close, until the
//! gap is at most `eps`. So every new crystal ends between `eps / 2` and `eps` from
//! the cluster: touching, never interpenetrating. The anchor reaches the target at
//! the end of the line, so the approach always stops.
//!
//! The gap is the exact distance between polygon sets (vertex to face, edge to edge,
//! edge through face), found by a dual descent of one bounding-box tree per crystal.
//!
//! Crystals are mostly dendrites: a crystal is a plate with probability
//! `0.4 * mix_plate / (mix_dendrite + mix_plate)` (0.2 when both weights are zero),
//! so an even mix gives one plate in five, and no plate weight gives none. Each
//! crystal's radius is drawn like a prototype's, from `size_mm / 2`.
//!
//! TOML read (via `config`):
//!
//! ```toml
//! [snow.aggregate]
//! crystals = [2, 4]     # per aggregate, inclusive range
//! ```

use glam::{Quat, Vec3};
use rand::Rng;

use super::{crystal_radius, dendrite, plate, recentre, uniform_u32, Mesh, Polygon};
use crate::config::SnowDesc;
use crate::math::Bounds;

/// Contact distance, fraction of the moving crystal's radius.
pub(crate) const TOUCH: f32 = 0.01;

/// Crystals per aggregate beyond this are ignored (the configuration allows 16).
const MAX_CRYSTALS: u32 = 64;

/// Bound on the approach steps of one crystal (each at least `eps / 2` long).
const MAX_STEPS: usize = 20_000;

/// Polygons per leaf of a crystal's bounding-box tree.
const LEAF_SIZE: usize = 2;

/// Several crystals that touch, recentred on their bounding box.
pub fn aggregate(snow: &SnowDesc, rng: &mut impl Rng) -> Mesh {
    let polygons = aggregate_parts(snow, rng)
        .into_iter()
        .flat_map(|body| body.mesh.polygons)
        .collect();
    let mut mesh = Mesh { polygons };
    recentre(&mut mesh);
    mesh
}

/// The crystals of one aggregate in assembly order, in aggregate space (before the
/// whole is recentred). `aggregate` merges them.
pub(crate) fn aggregate_parts(snow: &SnowDesc, rng: &mut impl Rng) -> Vec<Body> {
    let count = uniform_u32(rng, snow.aggregate.crystals.0, snow.aggregate.crystals.1)
        .clamp(1, MAX_CRYSTALS);
    let plates = snow.mix_plate.max(0.0);
    let both = snow.mix_dendrite.max(0.0) + plates;
    let plate_probability = if both > 0.0 && both.is_finite() {
        0.4 * plates / both
    } else {
        0.2
    };
    let mut placed: Vec<Body> = Vec::with_capacity(count as usize);
    let mut bounds = Bounds::EMPTY;
    for _ in 0..count {
        // Step 1: one crystal at a random orientation about its centre.
        let radius = crystal_radius(snow, rng);
        let is_plate = rng.random::<f32>() < plate_probability;
        let mut mesh = if is_plate {
            plate(&snow.plate, radius, rng)
        } else {
            dendrite(&snow.dendrite, radius, rng)
        };
        let rotation = random_rotation(rng);
        for v in mesh.polygons.iter_mut().flat_map(|p| p.verts.iter_mut()) {
            *v = rotation * *v;
        }
        if mesh.polygons.is_empty() {
            continue;
        }
        let mut body = Body::new(mesh);

        // Step 2: bring it into contact with the cluster.
        if !placed.is_empty() {
            let offset = approach(&placed, &body, bounds, rng);
            body.translate(offset);
        }
        bounds = bounds.union(body.bounds());
        placed.push(body);
    }
    placed
}

/// The translation that brings `moving` from a random direction into contact with
/// the `cluster` (see the module docs).
fn approach(cluster: &[Body], moving: &Body, bounds: Bounds, rng: &mut impl Rng) -> Vec3 {
    let (radius, eps) = (moving.radius, moving.contact_distance());
    let host = &cluster[rng.random_range(0..cluster.len())];
    let target = host.random_centroid(rng);
    let anchor = moving.random_centroid(rng);
    let dir = random_direction(rng);
    // Far enough that no point of `moving` is within `eps` of the cluster's box.
    let mut t = (target - bounds.center()).length()
        + 0.5 * bounds.size().length()
        + 2.0 * radius
        + 2.0 * eps;
    let base = target - anchor;
    for _ in 0..MAX_STEPS {
        let gap = cluster_distance(cluster, moving, base + dir * t, eps);
        if gap <= eps {
            break;
        }
        // The gap never exceeds t (anchor to target), so t stays above eps / 2.
        t -= gap - 0.5 * eps;
    }
    base + dir * t
}

/// A uniformly distributed rotation (Shoemake's method).
fn random_rotation(rng: &mut impl Rng) -> Quat {
    let u1: f32 = rng.random();
    let (a, b) = (std::f32::consts::TAU * rng.random::<f32>()).sin_cos();
    let (c, d) = (std::f32::consts::TAU * rng.random::<f32>()).sin_cos();
    let (s, t) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(s * a, s * b, t * c, t * d).normalize()
}

/// A uniformly distributed unit vector.
fn random_direction(rng: &mut impl Rng) -> Vec3 {
    let z = 2.0 * rng.random::<f32>() - 1.0;
    let (sin, cos) = (std::f32::consts::TAU * rng.random::<f32>()).sin_cos();
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(s * cos, s * sin, z)
}

/// Smallest distance from `moving` translated by `offset` to any crystal of `cluster`,
/// or any distance at most `enough` once one is found. Nearest boxes are searched
/// first, so that the first good bound prunes the rest.
fn cluster_distance(cluster: &[Body], moving: &Body, offset: Vec3, enough: f32) -> f32 {
    let (Some(root), false) = (moving.nodes.first(), cluster.is_empty()) else {
        return f32::INFINITY;
    };
    let mut order: Vec<(f32, &Body)> = cluster
        .iter()
        .filter_map(|b| b.nodes.first().map(|n| (box_distance(root, offset, n), b)))
        .collect();
    order.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    let mut best = f32::INFINITY;
    for (gap, body) in order {
        if gap >= best || best <= enough {
            break;
        }
        best = body_distance(moving, offset, body, best, enough);
    }
    best
}

/// A crystal ready for distance queries: its polygons, their normals and boxes, and a
/// bounding-box tree over them.
pub(crate) struct Body {
    pub mesh: Mesh,
    /// Largest distance of a vertex from the crystal's centre (the origin when the
    /// body was made), millimetres.
    pub radius: f32,
    normals: Vec<Vec3>,
    /// Each polygon's bounding box, as a leaf-like node.
    boxes: Vec<Node>,
    nodes: Vec<Node>,
    /// Polygon indices, in leaf order.
    order: Vec<u32>,
}

/// A tree node: a leaf holds `order[first..first + count]`; an inner node
/// (`count == 0`) has its children at its own index + 1 and at `first`.
#[derive(Debug, Clone, Copy)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    first: u32,
    count: u32,
}

impl Node {
    fn is_leaf(&self) -> bool {
        self.count > 0
    }

    fn extent(&self) -> f32 {
        (self.hi - self.lo).length_squared()
    }
}

impl Body {
    /// Builds the tree (median split on the widest axis of the polygon centroids).
    pub(crate) fn new(mesh: Mesh) -> Body {
        let normals = mesh.polygons.iter().map(Polygon::normal).collect();
        let boxes = mesh
            .polygons
            .iter()
            .map(|p| {
                let b = Bounds::from_points(p.verts.iter().copied());
                Node {
                    lo: b.min,
                    hi: b.max,
                    first: 0,
                    count: 1,
                }
            })
            .collect();
        let mut body = Body {
            radius: mesh.radius(),
            order: (0..mesh.polygons.len() as u32).collect(),
            mesh,
            normals,
            boxes,
            nodes: Vec::new(),
        };
        if !body.mesh.polygons.is_empty() {
            let centroids: Vec<Vec3> = body.mesh.polygons.iter().map(centroid).collect();
            body.build(0, body.order.len(), &centroids);
        }
        body
    }

    fn build(&mut self, first: usize, count: usize, centroids: &[Vec3]) -> usize {
        let index = self.nodes.len();
        let items = &mut self.order[first..first + count];
        let polygons = &self.mesh.polygons;
        let bounds = Bounds::from_points(
            items
                .iter()
                .flat_map(|&i| polygons[i as usize].verts.iter().copied()),
        );
        self.nodes.push(Node {
            lo: bounds.min,
            hi: bounds.max,
            first: first as u32,
            count: count as u32,
        });
        if count <= LEAF_SIZE {
            return index;
        }
        let spread = Bounds::from_points(items.iter().map(|&i| centroids[i as usize])).size();
        let axis = if spread.x >= spread.y && spread.x >= spread.z {
            0
        } else if spread.y >= spread.z {
            1
        } else {
            2
        };
        items.sort_unstable_by(|&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        let half = count / 2;
        self.build(first, half, centroids);
        let right = self.build(first + half, count - half, centroids);
        self.nodes[index].first = right as u32;
        self.nodes[index].count = 0;
        index
    }

    /// Distance at which this crystal counts as touching another.
    pub(crate) fn contact_distance(&self) -> f32 {
        TOUCH * self.radius
    }

    fn translate(&mut self, offset: Vec3) {
        for v in self
            .mesh
            .polygons
            .iter_mut()
            .flat_map(|p| p.verts.iter_mut())
        {
            *v += offset;
        }
        for node in self.nodes.iter_mut().chain(self.boxes.iter_mut()) {
            node.lo += offset;
            node.hi += offset;
        }
    }

    fn bounds(&self) -> Bounds {
        self.nodes
            .first()
            .map_or(Bounds::EMPTY, |n| Bounds::new(n.lo, n.hi))
    }

    fn random_centroid(&self, rng: &mut impl Rng) -> Vec3 {
        match self.mesh.polygons.len() {
            0 => Vec3::ZERO,
            n => centroid(&self.mesh.polygons[rng.random_range(0..n)]),
        }
    }
}

fn centroid(p: &Polygon) -> Vec3 {
    p.verts.iter().copied().sum::<Vec3>() / p.verts.len().max(1) as f32
}

/// Distance between two boxes, `a` translated by `offset`.
fn box_distance(a: &Node, offset: Vec3, b: &Node) -> f32 {
    let gap = (b.lo - (a.hi + offset))
        .max((a.lo + offset) - b.hi)
        .max(Vec3::ZERO);
    gap.length()
}

/// Smallest distance between the polygons of `a` translated by `offset` and those of
/// `b`, or `best` if none is closer than `best`; the search stops at the first
/// distance at most `enough` (0 for the exact distance).
pub(crate) fn body_distance(a: &Body, offset: Vec3, b: &Body, mut best: f32, enough: f32) -> f32 {
    if a.nodes.is_empty() || b.nodes.is_empty() {
        return best;
    }
    let mut stack = vec![(0usize, 0usize)];
    while let Some((ia, ib)) = stack.pop() {
        let (na, nb) = (&a.nodes[ia], &b.nodes[ib]);
        if box_distance(na, offset, nb) >= best {
            continue;
        }
        if na.is_leaf() && nb.is_leaf() {
            for &pa in &a.order[na.first as usize..(na.first + na.count) as usize] {
                let (pa, box_a) = (pa as usize, &a.boxes[pa as usize]);
                if box_distance(box_a, offset, nb) >= best {
                    continue;
                }
                for &pb in &b.order[nb.first as usize..(nb.first + nb.count) as usize] {
                    let pb = pb as usize;
                    if box_distance(box_a, offset, &b.boxes[pb]) >= best {
                        continue;
                    }
                    let d = polygon_distance(
                        &a.mesh.polygons[pa].verts,
                        a.normals[pa],
                        offset,
                        &b.mesh.polygons[pb].verts,
                        b.normals[pb],
                        best,
                    );
                    best = best.min(d);
                }
            }
            if best <= enough {
                return best;
            }
            continue;
        }
        // Descend the larger node; visit the nearer child first.
        let pairs = if nb.is_leaf() || (!na.is_leaf() && na.extent() >= nb.extent()) {
            [(ia + 1, ib), (na.first as usize, ib)]
        } else {
            [(ia, ib + 1), (ia, nb.first as usize)]
        };
        let gap = |(i, j): (usize, usize)| box_distance(&a.nodes[i], offset, &b.nodes[j]);
        if gap(pairs[0]) <= gap(pairs[1]) {
            stack.push(pairs[1]);
            stack.push(pairs[0]);
        } else {
            stack.push(pairs[0]);
            stack.push(pairs[1]);
        }
    }
    best
}

/// Exact distance between two convex planar polygons, `a` translated by `offset`;
/// `na`, `nb` their unit normals (the polygons counter-clockwise about them). When
/// one lies wholly at least `best` away from the other's plane, returns `best`
/// without the exact distance.
fn polygon_distance(a: &[Vec3], na: Vec3, offset: Vec3, b: &[Vec3], nb: Vec3, best: f32) -> f32 {
    let at = |i: usize| a[i % a.len()] + offset;
    let bt = |i: usize| b[i % b.len()];
    // Step 0: a plane separating them by at least `best`.
    let (b0, a0) = (b[0], at(0));
    if plane_gap((0..a.len()).map(|i| nb.dot(at(i) - b0))) >= best
        || plane_gap(b.iter().map(|v| na.dot(*v - a0))) >= best
    {
        return best;
    }
    // Step 1: an edge of one through the other means they intersect.
    for i in 0..a.len() {
        if segment_crosses(at(i), at(i + 1), b, Vec3::ZERO, nb) {
            return 0.0;
        }
    }
    for i in 0..b.len() {
        if segment_crosses(bt(i), bt(i + 1), a, offset, na) {
            return 0.0;
        }
    }
    // Step 2: otherwise the closest pair is vertex to face or edge to edge.
    let mut best = f32::INFINITY;
    for i in 0..a.len() {
        for j in 0..b.len() {
            best = best.min(segment_distance_squared(at(i), at(i + 1), bt(j), bt(j + 1)));
        }
    }
    let mut best = best.sqrt();
    for i in 0..a.len() {
        let v = at(i);
        let h = nb.dot(v - b[0]);
        if inside(v - h * nb, b, Vec3::ZERO, nb) {
            best = best.min(h.abs());
        }
    }
    for v in b {
        let h = na.dot(*v - at(0));
        if inside(*v - h * na, a, offset, na) {
            best = best.min(h.abs());
        }
    }
    best
}

/// The smallest of `heights` above a plane when all lie on one side, else zero.
fn plane_gap(heights: impl Iterator<Item = f32>) -> f32 {
    let (lo, hi) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), h| {
        (lo.min(h), hi.max(h))
    });
    lo.max(-hi).max(0.0)
}

/// Whether the segment `p0 p1` meets the polygon `poly + offset` (normal `n`) at a
/// single point; a segment in the polygon's plane counts as not crossing.
fn segment_crosses(p0: Vec3, p1: Vec3, poly: &[Vec3], offset: Vec3, n: Vec3) -> bool {
    let o = poly[0] + offset;
    let (d0, d1) = (n.dot(p0 - o), n.dot(p1 - o));
    if (d0 > 0.0 && d1 > 0.0) || (d0 < 0.0 && d1 < 0.0) || d0 == d1 {
        return false;
    }
    let x = p0 + (p1 - p0) * (d0 / (d0 - d1));
    inside(x, poly, offset, n)
}

/// Whether `x`, a point in the plane of the convex polygon `poly + offset` (normal
/// `n`, counter-clockwise about it), lies inside it or on its border.
fn inside(x: Vec3, poly: &[Vec3], offset: Vec3, n: Vec3) -> bool {
    let k = poly.len();
    (0..k).all(|i| {
        let v0 = poly[i] + offset;
        let v1 = poly[(i + 1) % k] + offset;
        n.dot((v1 - v0).cross(x - v0)) >= 0.0
    })
}

/// Squared distance between the segments `p1 q1` and `p2 q2` (Ericson, Real-Time
/// Collision Detection, 5.1.9).
fn segment_distance_squared(p1: Vec3, q1: Vec3, p2: Vec3, q2: Vec3) -> f32 {
    const TINY: f32 = 1e-30;
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    let (s, t) = if a <= TINY && e <= TINY {
        (0.0, 0.0)
    } else if a <= TINY {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(r);
        if e <= TINY {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let s = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let t = (b * s + f) / e;
            if t < 0.0 {
                ((-c / a).clamp(0.0, 1.0), 0.0)
            } else if t > 1.0 {
                (((b - c) / a).clamp(0.0, 1.0), 1.0)
            } else {
                (s, t)
            }
        }
    };
    (p1 + d1 * s - (p2 + d2 * t)).length_squared()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flake::tests::{check_mesh, snow};
    use crate::math::{rng, Stream};

    fn square(z: f32) -> Vec<Vec3> {
        vec![
            Vec3::new(0.0, 0.0, z),
            Vec3::new(1.0, 0.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(0.0, 1.0, z),
        ]
    }

    fn distance(a: &[Vec3], offset: Vec3, b: &[Vec3]) -> f32 {
        let n = |p: &[Vec3]| Polygon::new(p.to_vec()).normal();
        polygon_distance(a, n(a), offset, b, n(b), f32::INFINITY)
    }

    #[test]
    fn polygon_distance_on_known_cases() {
        let s = square(0.0);
        // Parallel, one above the other; shifted sideways, the corner gap.
        assert!((distance(&s, Vec3::Z, &s) - 1.0).abs() < 1e-6);
        assert!((distance(&s, Vec3::new(2.0, 0.0, 1.0), &s) - 2f32.sqrt()).abs() < 1e-6);
        // Coplanar, side by side; overlapping.
        assert!((distance(&s, Vec3::new(1.5, 0.0, 0.0), &s) - 0.5).abs() < 1e-6);
        assert_eq!(distance(&s, Vec3::new(0.5, 0.5, 0.0), &s), 0.0);
        // A vertical square piercing the middle, and one hovering 0.25 above it.
        let wall = vec![
            Vec3::new(0.5, -1.0, -1.0),
            Vec3::new(0.5, 2.0, -1.0),
            Vec3::new(0.5, 2.0, 1.0),
            Vec3::new(0.5, -1.0, 1.0),
        ];
        assert_eq!(distance(&wall, Vec3::ZERO, &s), 0.0);
        assert!((distance(&wall, Vec3::new(0.0, 0.0, 1.25), &s) - 0.25).abs() < 1e-6);
        // Skew edges: a vertical wall beside the square, 0.5 away.
        assert!((distance(&wall, Vec3::new(1.0, 0.0, 0.0), &s) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn tree_distance_matches_brute_force() {
        let snow = snow();
        for i in 0..6u64 {
            let mut g = rng(1, Stream::Crystal, &[i]);
            let body = |g: &mut _| {
                let mut m = dendrite(&snow.dendrite, 1.0, g);
                let q = random_rotation(g);
                for v in m.polygons.iter_mut().flat_map(|p| p.verts.iter_mut()) {
                    *v = q * *v;
                }
                Body::new(m)
            };
            let (a, b) = (body(&mut g), body(&mut g));
            for _ in 0..10 {
                let offset = random_direction(&mut g) * (0.5 + 2.0 * g.random::<f32>());
                let fast = body_distance(&a, offset, &b, f32::INFINITY, 0.0);
                let mut slow = f32::INFINITY;
                for (pa, na) in a.mesh.polygons.iter().zip(&a.normals) {
                    for (pb, nb) in b.mesh.polygons.iter().zip(&b.normals) {
                        let d = polygon_distance(&pa.verts, *na, offset, &pb.verts, *nb, slow);
                        slow = slow.min(d);
                    }
                }
                assert!((fast - slow).abs() <= 1e-6, "tree {fast}, all pairs {slow}");
            }
        }
    }

    #[test]
    fn crystals_touch_and_do_not_interpenetrate() {
        let snow = SnowDesc {
            aggregate: crate::config::AggregateDesc { crystals: (2, 16) },
            ..snow()
        };
        for i in 0..12u64 {
            let parts = aggregate_parts(&snow, &mut rng(2, Stream::Aggregate, &[i]));
            let (lo, hi) = snow.aggregate.crystals;
            assert!((lo as usize..=hi as usize).contains(&parts.len()));
            let n = parts.len();
            let mut gap = vec![vec![0.0f32; n]; n];
            for a in 0..n {
                for b in 0..a {
                    gap[a][b] = body_distance(&parts[a], Vec3::ZERO, &parts[b], f32::INFINITY, 0.0);
                    gap[b][a] = gap[a][b];
                }
            }
            for a in 1..n {
                let eps = parts[a].contact_distance();
                // Touching the cluster built before it...
                let nearest = (0..a).map(|b| gap[a][b]).fold(f32::INFINITY, f32::min);
                assert!(
                    nearest <= eps * 1.0001,
                    "aggregate {i}, crystal {a}: gap {nearest} > {eps}"
                );
                // ...without entering any crystal.
                for (b, g) in gap[a][..a].iter().enumerate() {
                    assert!(*g >= 0.49 * eps, "aggregate {i}: crystals {a}, {b} at {g}");
                }
            }
            // Connected: every crystal reachable through touching pairs.
            let mut seen = vec![false; n];
            let mut stack = vec![0];
            seen[0] = true;
            while let Some(a) = stack.pop() {
                for b in 0..n {
                    let eps = parts[a].contact_distance().max(parts[b].contact_distance());
                    if !seen[b] && gap[a][b] <= eps * 1.0001 {
                        seen[b] = true;
                        stack.push(b);
                    }
                }
            }
            assert!(seen.iter().all(|s| *s), "aggregate {i} falls apart");
        }
    }

    #[test]
    fn aggregates_are_valid_and_deterministic() {
        let snow = snow();
        for i in 0..8u64 {
            let a = aggregate(&snow, &mut rng(3, Stream::Aggregate, &[i]));
            check_mesh(&a);
            let b = aggregate(&snow, &mut rng(3, Stream::Aggregate, &[i]));
            assert_eq!(a, b);
        }
    }

    #[test]
    #[ignore = "timing report: cargo test --release --lib timing -- --ignored --nocapture"]
    fn timing() {
        use std::time::Instant;
        let base = snow();
        let report = |name: &str, mut make: Box<dyn FnMut(u64) -> Mesh>| {
            let n = 200;
            let (mut polys, mut worst) = (Vec::new(), 0.0f64);
            let start = Instant::now();
            for i in 0..n {
                let t = Instant::now();
                polys.push(make(i).polygons.len());
                worst = worst.max(t.elapsed().as_secs_f64());
            }
            let mean = start.elapsed().as_secs_f64() / n as f64;
            polys.sort_unstable();
            println!(
                "{name:<28} polygons min {} median {} max {}; time mean {:.3} ms, worst {:.3} ms",
                polys[0],
                polys[n as usize / 2],
                polys[n as usize - 1],
                mean * 1e3,
                worst * 1e3
            );
        };
        let d = base.dendrite.clone();
        report(
            "dendrite (defaults)",
            Box::new(move |i| dendrite(&d, 2.0, &mut rng(4, Stream::Crystal, &[i]))),
        );
        let d = crate::config::DendriteDesc {
            branches: (32, 32),
            ..base.dendrite.clone()
        };
        report(
            "dendrite (32 branches)",
            Box::new(move |i| dendrite(&d, 2.0, &mut rng(4, Stream::Crystal, &[i]))),
        );
        let p = crate::config::PlateDesc {
            sectored: 1.0,
            rim: 1.0,
            rim_height_mm: 0.1,
        };
        report(
            "plate (sectored, rim)",
            Box::new(move |i| plate(&p, 2.0, &mut rng(4, Stream::Crystal, &[i]))),
        );
        let s = base.clone();
        report(
            "aggregate (2-8)",
            Box::new(move |i| aggregate(&s, &mut rng(4, Stream::Aggregate, &[i]))),
        );
        let s = SnowDesc {
            aggregate: crate::config::AggregateDesc { crystals: (16, 16) },
            ..base.clone()
        };
        report(
            "aggregate (16)",
            Box::new(move |i| aggregate(&s, &mut rng(4, Stream::Aggregate, &[i]))),
        );
        let s = SnowDesc {
            aggregate: crate::config::AggregateDesc { crystals: (16, 16) },
            dendrite: crate::config::DendriteDesc {
                branches: (32, 32),
                ..base.dendrite.clone()
            },
            ..base.clone()
        };
        report(
            "aggregate (16, 32 branches)",
            Box::new(move |i| aggregate(&s, &mut rng(4, Stream::Aggregate, &[i]))),
        );
    }
}
