//! Exact polygon clipping (docs/method.md §3, steps 1-1 and 1-3).
//!
//! - [`split_into_voxels`]: a convex polygon in grid space is cut by every grid plane
//!   it crosses (Sutherland-Hodgman against axis-aligned planes, one axis after the
//!   other), giving one convex sub-polygon per voxel it touches.
//! - [`union_area`]: the area of the union of convex 2D polygons (the "shadow" of the
//!   sub-polygons in a voxel seen along one axis), exactly: by inclusion-exclusion over
//!   convex intersections for a few polygons, by a sweep for more, so overlapping
//!   polygons count once (§8 item 6).

use glam::{Vec2, Vec3};

/// Polygons with fewer points or less area than this are dropped as empty.
const AREA_EPS: f32 = 1e-12;

/// Keeps the part of `poly` where `coord(axis) <= plane` (`keep_below`) or `>= plane`.
fn clip_axis(poly: &[Vec3], axis: usize, plane: f32, keep_below: bool, out: &mut Vec<Vec3>) {
    out.clear();
    let n = poly.len();
    if n == 0 {
        return;
    }
    let side = |p: &Vec3| {
        let d = p[axis] - plane;
        if keep_below {
            -d
        } else {
            d
        }
    };
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let da = side(&a);
        let db = side(&b);
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            let mut p = a + (b - a) * t;
            // Land exactly on the plane so that neighbouring voxels share the edge.
            p[axis] = plane;
            out.push(p);
        }
    }
}

/// One piece of a polygon inside one voxel.
#[derive(Debug, Clone)]
pub struct Piece {
    /// Voxel coordinates.
    pub voxel: [u32; 3],
    /// Index of the polygon it was cut from (set by the caller; 0 here).
    pub polygon: u32,
    /// Vertices in grid space (voxel edge = 1).
    pub verts: Vec<Vec3>,
}

/// Splits a convex polygon given in grid space (the grid is `[0, n]^3`, voxel edge 1)
/// into its pieces per voxel. Parts outside the grid are discarded.
pub fn split_into_voxels(poly: &[Vec3], n: u32, out: &mut Vec<Piece>) {
    if poly.len() < 3 {
        return;
    }
    let mut cur: Vec<(Vec<Vec3>, [u32; 3])> = vec![(poly.to_vec(), [0; 3])];
    let mut below = Vec::new();
    let mut above = Vec::new();
    let top = n as f32;
    for axis in 0..3 {
        let mut next = Vec::new();
        for (piece, mut vox) in cur.drain(..) {
            // Keep what lies inside the grid along this axis.
            clip_axis(&piece, axis, 0.0, false, &mut above);
            clip_axis(&above, axis, top, true, &mut below);
            if below.len() < 3 {
                continue;
            }
            let mut rest = std::mem::take(&mut below);
            let (lo, hi) = rest
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p[axis]), hi.max(p[axis]))
                });
            let first = (lo.floor().max(0.0) as u32).min(n - 1);
            let last = ((hi.ceil() as u32).max(1) - 1).clamp(first, n - 1);
            for cell in first..=last {
                if cell < last {
                    let plane = (cell + 1) as f32;
                    clip_axis(&rest, axis, plane, true, &mut below);
                    clip_axis(&rest, axis, plane, false, &mut above);
                    std::mem::swap(&mut rest, &mut above);
                } else {
                    below.clear();
                    below.extend_from_slice(&rest);
                }
                if below.len() >= 3 {
                    vox[axis] = cell;
                    next.push((below.clone(), vox));
                }
            }
        }
        cur = next;
    }
    for (verts, voxel) in cur {
        if area_vector(&verts).length() > AREA_EPS {
            out.push(Piece {
                voxel,
                polygon: 0,
                verts,
            });
        }
    }
}

/// Newell area vector of a planar polygon (length = area).
pub fn area_vector(poly: &[Vec3]) -> Vec3 {
    let mut a = Vec3::ZERO;
    if poly.len() < 3 {
        return a;
    }
    let o = poly[0];
    for i in 1..poly.len() - 1 {
        a += (poly[i] - o).cross(poly[i + 1] - o);
    }
    a * 0.5
}

/// Signed area of a 2D polygon (positive when counter-clockwise).
pub fn signed_area_2d(poly: &[Vec2]) -> f32 {
    let n = poly.len();
    let mut s = 0.0;
    for i in 0..n {
        s += poly[i].perp_dot(poly[(i + 1) % n]);
    }
    0.5 * s
}

/// The part of convex `subject` inside convex, counter-clockwise `clip`.
fn intersect_convex(subject: &[Vec2], clip: &[Vec2], out: &mut Vec<Vec2>) {
    out.clear();
    out.extend_from_slice(subject);
    let mut tmp = Vec::with_capacity(subject.len() + clip.len());
    let m = clip.len();
    for i in 0..m {
        if out.len() < 3 {
            out.clear();
            return;
        }
        let a = clip[i];
        let e = clip[(i + 1) % m] - a;
        tmp.clear();
        let n = out.len();
        for j in 0..n {
            let p = out[j];
            let q = out[(j + 1) % n];
            let dp = e.perp_dot(p - a);
            let dq = e.perp_dot(q - a);
            if dp >= 0.0 {
                tmp.push(p);
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                tmp.push(p + (q - p) * (dp / (dp - dq)));
            }
        }
        std::mem::swap(out, &mut tmp);
    }
}

/// Most polygons whose union is computed by inclusion-exclusion (2^k - 1 terms at
/// most, pruned where intersections vanish); beyond this a sweep does it, also exactly.
const INCLUSION_EXCLUSION_MAX: usize = 8;

/// Area of the union of convex 2D polygons (any orientation; degenerate ones ignored).
pub fn union_area(polys: &[Vec<Vec2>]) -> f32 {
    let mut ccw: Vec<Vec<Vec2>> = Vec::with_capacity(polys.len());
    for p in polys {
        let a = signed_area_2d(p);
        if a.abs() <= AREA_EPS {
            continue;
        }
        let mut q = p.clone();
        if a < 0.0 {
            q.reverse();
        }
        ccw.push(q);
    }
    if ccw.len() > EXACT_SWEEP_MAX {
        return union_area_many(ccw);
    }
    union_area_ccw(&ccw)
}

/// The union of at most [`EXACT_SWEEP_MAX`] counter-clockwise polygons, exactly: by
/// inclusion-exclusion up to [`INCLUSION_EXCLUSION_MAX`], else by the event sweep
/// (more polygons take its fixed slabs).
fn union_area_ccw(ccw: &[Vec<Vec2>]) -> f32 {
    match ccw.len() {
        0 => 0.0,
        1 => signed_area_2d(&ccw[0]),
        k if k <= INCLUSION_EXCLUSION_MAX => {
            let mut total = 0.0;
            for (i, p) in ccw.iter().enumerate() {
                inclusion_exclusion(p, &ccw[i + 1..], 1.0, &mut total);
            }
            total
        }
        _ => union_area_sweep(ccw),
    }
}

/// [`union_area`] of more than [`EXACT_SWEEP_MAX`] counter-clockwise polygons (a
/// fine mesh or a pile of copies in one voxel). Exact copies count once (they are
/// dropped first: 10,000 copies of one triangle are one triangle); the rest are split
/// into groups that overlap (polygons whose interiors meet, through a sweep over
/// their bounding boxes), and each group's union is added: a polygon that overlaps
/// none (the usual case for the pieces of one surface, which only share edges) is
/// its own area, small groups go to inclusion-exclusion or the exact sweep, and
/// only a group of more than [`EXACT_SWEEP_MAX`] polygons takes the fixed slabs, over
/// its own polygons alone.
fn union_area_many(mut polys: Vec<Vec<Vec2>>) -> f32 {
    // Exact copies: the same vertices in the same cyclic order, from any start.
    for p in polys.iter_mut() {
        let first = (0..p.len())
            .min_by(|&a, &b| {
                (p[a].x, p[a].y)
                    .partial_cmp(&(p[b].x, p[b].y))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or(0);
        p.rotate_left(first);
    }
    let cmp = |a: &Vec<Vec2>, b: &Vec<Vec2>| {
        a.len().cmp(&b.len()).then_with(|| {
            a.iter()
                .map(|v| (v.x.to_bits(), v.y.to_bits()))
                .cmp(b.iter().map(|v| (v.x.to_bits(), v.y.to_bits())))
        })
    };
    polys.sort_by(cmp);
    polys.dedup_by(|a, b| cmp(a, b) == std::cmp::Ordering::Equal);
    if polys.len() <= EXACT_SWEEP_MAX {
        return union_area_ccw(&polys);
    }
    // Groups of overlapping polygons (union-find over the pairs whose boxes meet).
    let boxes: Vec<(Vec2, Vec2)> = polys
        .iter()
        .map(|p| {
            p.iter().fold(
                (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY)),
                |(lo, hi), v| (lo.min(*v), hi.max(*v)),
            )
        })
        .collect();
    let mut order: Vec<usize> = (0..polys.len()).collect();
    order.sort_by(|&a, &b| boxes[a].0.x.total_cmp(&boxes[b].0.x));
    let mut parent: Vec<usize> = (0..polys.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut inter = Vec::new();
    for (k, &a) in order.iter().enumerate() {
        for &b in &order[k + 1..] {
            if boxes[b].0.x >= boxes[a].1.x {
                break;
            }
            if boxes[b].0.y >= boxes[a].1.y || boxes[a].0.y >= boxes[b].1.y {
                continue;
            }
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            if ra == rb || apart(&polys[a], &polys[b]) {
                continue;
            }
            intersect_convex(&polys[a], &polys[b], &mut inter);
            if inter.len() >= 3 && signed_area_2d(&inter) > AREA_EPS {
                parent[ra] = rb;
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<Vec<Vec2>>> = Default::default();
    for (i, p) in polys.into_iter().enumerate() {
        let r = root(&mut parent, i);
        groups.entry(r).or_default().push(p);
    }
    let mut total = 0.0f64;
    for group in groups.into_values() {
        total += union_area_ccw(&group) as f64;
    }
    total as f32
}

/// Adds `sign * area(inter)` and recurses into every intersection with a later polygon.
fn inclusion_exclusion(inter: &[Vec2], rest: &[Vec<Vec2>], sign: f32, total: &mut f32) {
    let a = signed_area_2d(inter);
    if a <= AREA_EPS {
        return;
    }
    *total += sign * a;
    let mut next = Vec::new();
    for (i, p) in rest.iter().enumerate() {
        intersect_convex(inter, p, &mut next);
        if next.len() >= 3 {
            let owned = next.clone();
            inclusion_exclusion(&owned, &rest[i + 1..], -sign, total);
        }
    }
}

/// Whether two convex counter-clockwise polygons have interiors that cannot meet: an
/// edge of one has the other on its outer side, up to 1e-6 of the voxel (pieces of
/// one surface that share an edge, the usual neighbours, are told apart by it
/// without clipping one by the other). `false` decides nothing: the caller clips.
fn apart(a: &[Vec2], b: &[Vec2]) -> bool {
    let outside = |p: &[Vec2], q: &[Vec2]| {
        (0..p.len()).any(|i| {
            let (u, v) = (p[i], p[(i + 1) % p.len()]);
            let e = v - u;
            let len = e.length();
            len > 0.0 && q.iter().all(|&w| e.perp_dot(w - u) <= 1e-6 * len)
        })
    };
    outside(a, b) || outside(b, a)
}

/// Most polygons whose union the sweep finds with exact events; beyond, it uses
/// fixed slabs (see [`union_area_sweep`]).
const EXACT_SWEEP_MAX: usize = 32;

/// Fixed slabs of the sweep for many polygons.
const FIXED_SLABS: usize = 1024;

/// Union area of convex counter-clockwise polygons by a sweep along x. Between
/// consecutive event abscissae (every vertex, every crossing of edges of two
/// polygons) each polygon's cross-section is one interval whose ends move linearly
/// and keep their order, so the length of the union of the intervals is linear in x
/// and its integral over the slab is its value at the slab's middle times the slab's
/// width: exact. The crossings cost the square of the edge count, so above
/// `EXACT_SWEEP_MAX` polygons (a triangle soup in one coarse voxel) the sweep takes
/// 1024 equal slabs instead: the same midpoint rule, exact except in the slabs that
/// hold an event, an error below 1e-5 of the voxel face for a few hundred polygons.
pub fn union_area_sweep(polys: &[Vec<Vec2>]) -> f32 {
    let (lo, hi) = polys
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v.x as f64), hi.max(v.x as f64))
        });
    if hi.is_nan() || hi <= lo {
        return 0.0;
    }
    let xs: Vec<f64> = if polys.len() <= EXACT_SWEEP_MAX {
        sweep_events(polys)
    } else {
        (0..=FIXED_SLABS)
            .map(|i| lo + (hi - lo) * i as f64 / FIXED_SLABS as f64)
            .collect()
    };
    let mut intervals: Vec<(f64, f64)> = Vec::with_capacity(polys.len());
    let mut area = 0.0f64;
    if polys.len() <= EXACT_SWEEP_MAX {
        for w in xs.windows(2) {
            let (x0, x1) = (w[0], w[1]);
            if x1 > x0 {
                area += union_length(polys, 0.5 * (x0 + x1), &mut intervals) * (x1 - x0);
            }
        }
        return area as f32;
    }
    // The fixed slabs: each slab's middle meets only the polygons whose x-range holds
    // it, found by a sweep over the polygons sorted by their left end.
    let ranges: Vec<(f64, f64)> = polys
        .iter()
        .map(|p| {
            p.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v.x as f64), hi.max(v.x as f64))
                })
        })
        .collect();
    let mut order: Vec<usize> = (0..polys.len()).collect();
    order.sort_by(|&a, &b| ranges[a].0.total_cmp(&ranges[b].0));
    let mut next = 0;
    let mut active: Vec<usize> = Vec::new();
    let mut slab_polys: Vec<&Vec<Vec2>> = Vec::new();
    for w in xs.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        if x1 <= x0 {
            continue;
        }
        let x = 0.5 * (x0 + x1);
        while next < order.len() && ranges[order[next]].0 <= x {
            active.push(order[next]);
            next += 1;
        }
        active.retain(|&i| ranges[i].1 >= x);
        intervals.clear();
        slab_polys.clear();
        slab_polys.extend(active.iter().map(|&i| &polys[i]));
        intervals.extend(slab_polys.iter().filter_map(|p| cross_section(p, x)));
        area += merged_length(&mut intervals) * (x1 - x0);
    }
    area as f32
}

/// Length of the union of `intervals` (sorted here).
fn merged_length(intervals: &mut [(f64, f64)]) -> f64 {
    intervals.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut length = 0.0;
    let mut cur: Option<(f64, f64)> = None;
    for &(lo, hi) in intervals.iter() {
        match cur {
            Some((clo, chi)) if lo <= chi => cur = Some((clo, chi.max(hi))),
            Some((clo, chi)) => {
                length += chi - clo;
                cur = Some((lo, hi));
            }
            None => cur = Some((lo, hi)),
        }
    }
    if let Some((clo, chi)) = cur {
        length += chi - clo;
    }
    length
}

/// Every vertex abscissa and every crossing of edges of two different polygons,
/// sorted and without repeats.
fn sweep_events(polys: &[Vec<Vec2>]) -> Vec<f64> {
    let edges: Vec<(usize, Vec2, Vec2)> = polys
        .iter()
        .enumerate()
        .flat_map(|(k, p)| (0..p.len()).map(move |i| (k, p[i], p[(i + 1) % p.len()])))
        .collect();
    let mut xs: Vec<f64> = polys.iter().flatten().map(|v| v.x as f64).collect();
    for (i, &(pa, a, b)) in edges.iter().enumerate() {
        for &(pc, c, d) in &edges[i + 1..] {
            // Edges of one convex polygon meet only at its vertices.
            if pa == pc || a.x.max(b.x) < c.x.min(d.x) || c.x.max(d.x) < a.x.min(b.x) {
                continue;
            }
            let r = b - a;
            let q = d - c;
            let den = r.perp_dot(q);
            if den.abs() < 1e-20 {
                continue;
            }
            let t = (c - a).perp_dot(q) / den;
            let u = (c - a).perp_dot(r) / den;
            if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
                xs.push((a.x + r.x * t) as f64);
            }
        }
    }
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs
}

/// Length of the union of the polygons' cross-sections on the vertical line at `x`.
fn union_length(polys: &[Vec<Vec2>], x: f64, intervals: &mut Vec<(f64, f64)>) -> f64 {
    intervals.clear();
    intervals.extend(polys.iter().filter_map(|p| cross_section(p, x)));
    merged_length(intervals)
}

/// The interval `[y_lo, y_hi]` where the vertical line at `x` crosses convex `poly`.
fn cross_section(poly: &[Vec2], x: f64) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i].as_dvec2(), poly[(i + 1) % n].as_dvec2());
        if (a.x <= x && x <= b.x) || (b.x <= x && x <= a.x) {
            let (y0, y1) = if b.x == a.x {
                (a.y.min(b.y), a.y.max(b.y))
            } else {
                let y = a.y + (b.y - a.y) * (x - a.x) / (b.x - a.x);
                (y, y)
            };
            lo = lo.min(y0);
            hi = hi.max(y1);
        }
    }
    (hi > lo).then_some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f32, y0: f32, s: f32) -> Vec<Vec2> {
        vec![
            Vec2::new(x0, y0),
            Vec2::new(x0 + s, y0),
            Vec2::new(x0 + s, y0 + s),
            Vec2::new(x0, y0 + s),
        ]
    }

    #[test]
    fn union_counts_overlap_once() {
        let a = square(0.0, 0.0, 1.0);
        assert!((union_area(&[a.clone(), a.clone(), a.clone()]) - 1.0).abs() < 1e-5);
        let b = square(0.5, 0.0, 1.0);
        assert!((union_area(&[a.clone(), b]) - 1.5).abs() < 1e-5);
        let c = square(3.0, 3.0, 1.0);
        assert!((union_area(&[a.clone(), c]) - 2.0).abs() < 1e-5);
        // Clockwise input is accepted.
        let mut cw = a.clone();
        cw.reverse();
        assert!((union_area(&[cw]) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn many_polygons_union_is_exact() {
        let polys: Vec<Vec<Vec2>> = (0..12).map(|i| square(i as f32 * 0.05, 0.0, 0.5)).collect();
        let exact = 0.5 * (0.5 + 11.0 * 0.05);
        assert!(
            (union_area(&polys) - exact).abs() < 1e-5,
            "{}",
            union_area(&polys)
        );
    }

    #[test]
    fn a_triangle_soup_in_one_voxel_is_close_to_a_fine_estimate() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let mut tri = |_| -> Vec<Vec2> {
            let c = Vec2::new(r.random_range(0.1..0.9), r.random_range(0.1..0.9));
            let a = r.random_range(0.0..std::f32::consts::TAU);
            (0..3)
                .map(|i| {
                    let t = a + i as f32 * std::f32::consts::TAU / 3.0;
                    c + 0.08 * Vec2::new(t.cos(), t.sin())
                })
                .collect()
        };
        let soup: Vec<Vec<Vec2>> = (0..2000).map(&mut tri).collect();
        let start = std::time::Instant::now();
        let fast = union_area(&soup);
        eprintln!("union of 2000 triangles: {:?}", start.elapsed());
        // Compared with a fine point estimate of the union.
        let n = 600;
        let inside = |p: &Vec<Vec2>, q: Vec2| {
            (0..3).all(|i| (p[(i + 1) % 3] - p[i]).perp_dot(q - p[i]) >= 0.0)
        };
        let mut hits = 0;
        for y in 0..n {
            for x in 0..n {
                let q = Vec2::new((x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32);
                hits += usize::from(soup.iter().any(|p| inside(p, q)));
            }
        }
        let estimate = hits as f32 / (n * n) as f32;
        assert!((fast - estimate).abs() < 2e-3, "{fast} vs {estimate}");
    }

    #[test]
    fn ten_thousand_copies_of_one_triangle_are_one_triangle_in_well_under_a_second() {
        let tri = [
            Vec2::new(0.1, 0.2),
            Vec2::new(0.9, 0.3),
            Vec2::new(0.4, 0.8),
        ];
        // Copies from every start and in both windings.
        let soup: Vec<Vec<Vec2>> = (0..10_000)
            .map(|i| {
                let mut p = tri.to_vec();
                p.rotate_left(i % 3);
                if i % 2 == 1 {
                    p.reverse();
                }
                p
            })
            .collect();
        let start = std::time::Instant::now();
        let a = union_area(&soup);
        let took = start.elapsed();
        assert!((a - signed_area_2d(&tri)).abs() < 1e-6, "{a}");
        assert!(took.as_secs_f64() < 1.0, "{took:?}");
    }

    #[test]
    fn a_tiled_patch_of_many_triangles_is_its_exact_area() {
        // 20 x 20 squares, each two triangles sharing the diagonal: 800 polygons that
        // only share edges, covering [0.1, 0.9]^2 less one missing square.
        let (n, s0, w) = (20, 0.1f32, 0.04f32);
        let mut soup = Vec::new();
        for j in 0..n {
            for i in 0..n {
                if (i, j) == (7, 11) {
                    continue;
                }
                let p = |a: usize, b: usize| Vec2::new(s0 + a as f32 * w, s0 + b as f32 * w);
                soup.push(vec![p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                soup.push(vec![p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        let start = std::time::Instant::now();
        let a = union_area(&soup);
        let took = start.elapsed();
        let exact = 0.8f32 * 0.8 - w * w;
        assert!((a - exact).abs() < 1e-5, "{a} vs {exact}");
        assert!(took.as_secs_f64() < 0.5, "{took:?}");
    }

    #[test]
    fn sweep_agrees_with_inclusion_exclusion() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        for case in 0..200 {
            let k = 1 + case % 7;
            let polys: Vec<Vec<Vec2>> = (0..k)
                .map(|_| {
                    // A random convex polygon: points on an ellipse, in angle order.
                    let c = Vec2::new(r.random_range(0.0..1.0), r.random_range(0.0..1.0));
                    let (rx, ry) = (r.random_range(0.05..0.6), r.random_range(0.05..0.6));
                    let m = r.random_range(3..7);
                    let mut angles: Vec<f32> = (0..m)
                        .map(|_| r.random_range(0.0..std::f32::consts::TAU))
                        .collect();
                    angles.sort_by(f32::total_cmp);
                    angles
                        .iter()
                        .map(|a| c + Vec2::new(rx * a.cos(), ry * a.sin()))
                        .collect()
                })
                .collect();
            let ie = union_area(&polys);
            let sweep = union_area_sweep(
                &polys
                    .iter()
                    .filter(|p| signed_area_2d(p) > AREA_EPS)
                    .cloned()
                    .collect::<Vec<_>>(),
            );
            assert!(
                (ie - sweep).abs() < 1e-4 * ie.max(1e-3),
                "case {case}: {ie} vs {sweep}"
            );
        }
    }

    #[test]
    fn split_conserves_area_and_stays_in_voxels() {
        let tri = [
            Vec3::new(0.3, 0.2, 0.7),
            Vec3::new(5.6, 1.1, 2.9),
            Vec3::new(2.2, 6.3, 4.1),
        ];
        let mut pieces = Vec::new();
        split_into_voxels(&tri, 8, &mut pieces);
        let total: f32 = pieces.iter().map(|p| area_vector(&p.verts).length()).sum();
        assert!((total - area_vector(&tri).length()).abs() < 1e-4 * total);
        for p in &pieces {
            for v in &p.verts {
                for a in 0..3 {
                    let c = p.voxel[a] as f32;
                    assert!(
                        v[a] >= c - 1e-4 && v[a] <= c + 1.0 + 1e-4,
                        "{v:?} outside {:?}",
                        p.voxel
                    );
                }
            }
        }
    }

    #[test]
    fn split_discards_outside_the_grid() {
        let quad = [
            Vec3::new(-1.0, -1.0, 0.5),
            Vec3::new(3.0, -1.0, 0.5),
            Vec3::new(3.0, 3.0, 0.5),
            Vec3::new(-1.0, 3.0, 0.5),
        ];
        let mut pieces = Vec::new();
        split_into_voxels(&quad, 2, &mut pieces);
        let total: f32 = pieces.iter().map(|p| area_vector(&p.verts).length()).sum();
        assert!((total - 4.0).abs() < 1e-5, "{total}");
        assert_eq!(pieces.len(), 4);
    }
}
