//! Direction sets on the unit sphere: the sample directions `N_p` that the anisotropic
//! basic type's density sphere and shading sphere share (`docs/method.md` §5,
//! the source's section 5.5.1 and its figure 19), and the nearest-direction lookup that
//! registers a sub-polygon's normal at the shading-sphere point nearest to it.
//! It reads no configuration: callers pass the number of directions and a seed.
//!
//! # Figure 19, as implemented
//!
//! 0. `n` points; the virtual sphere is the unit sphere at the origin.
//! 1. Draw `n` directions uniformly at random from the stream
//!    `rng(seed, Stream::Prototype, &[0x53_5048_4552 ("SPHER"), n])`. A draw closer than
//!    1e-4 of the ideal spacing `sqrt(4 pi / n)` to an earlier one is drawn again (up to
//!    64 times), so no two points start at one place: coincident points would feel the
//!    same forces and never part.
//! 2. Point 0 is fixed: it keeps its random draw bit for bit.
//! 3. Every pair repels with the shifted-force Coulomb law: the force on `p` from `q`,
//!    at chord distance `r = |p - q|`, is `(p - q) / r * (1/r^2 - 1/R^2)` for `r < R`
//!    and zero beyond, the gradient of the potential `1/r + r/R^2 - 2/R`, which is
//!    zero with its slope at `R`. The cutoff `R` is twice the ideal spacing; when that
//!    reaches the sphere's diameter (n <= 12) the law is plain Coulomb over all pairs,
//!    the Thomson problem. `r^2` is softened by `(1e-3 sqrt(4 pi / n))^2`, so a pair's
//!    force is finite even at `r = 0` and a point's force on itself is exactly zero.
//!    A neighbour grid (cells of size `R`) makes one iteration `O(n)`.
//! 4. Each moving point turns within its tangent plane, along a velocity steered by the
//!    tangent part of its summed force, by its "correction angle" (at most half the
//!    ideal spacing, and at most 0.5 rad). The steering is FIRE (Bitzek et al. 2006,
//!    "Structural relaxation made simple"): plain force-following with inertia, whose
//!    time step grows by 1.1 while the motion goes downhill and halves, with the
//!    velocities zeroed, whenever the summed power `F . v` turns negative. Iterations
//!    stop when the largest correction angle of an iteration is below
//!    [`ANGLE_THRESHOLD`] = 1e-4 rad (counted only once the motion has been downhill
//!    for 5 iterations, so the tiny first step after a restart cannot end the run), or
//!    after [`MAX_ITERATIONS`] = 2000.
//!
//! Every force reads the previous iteration's positions only and sums its neighbours in
//! a fixed order (grid cell, then index), so the result is bit-identical on any number
//! of threads; rayon parallelises the forces from 512 points up.
//!
//! # What was measured (release, 2 cores)
//!
//! Every run converged by the angle test. Over seeds 0-19, n = 2, 3, 4, 6, 12 give the
//! antipodal pair, the equilateral great-circle triangle, the regular tetrahedron,
//! octahedron and icosahedron, every nearest-neighbour angle within 0.15 degree, in at
//! most 133 iterations. Over seeds 0-3 and n from 96 to 4096, the smallest
//! nearest-neighbour angle is at least 0.92 of `sqrt(4 pi / n)` and the mean 1.01 to
//! 1.03 of it; at n = 4096 the counts in 200 random caps of 20 degrees differ from `n`
//! times the cap's share of the sphere by 1.7-1.9 rms (the random start: about 11), and
//! a run takes 300-420 iterations of about 1 ms, 0.3-0.6 s in all (so
//! [`MAX_ITERATIONS`] bounds it near 2 s). The cutoff (`R` = 2 or 3 spacings, or all
//! pairs) changed neither the spacing nor the cap counts measurably, only the time at
//! n = 4096 (0.27 s, 0.7 s, 8 s); plain steepest descent, with a step chosen from the
//! slopes at both ends of each move, needed about 4 times the iterations (1044, 1.0 s)
//! for the same result.
//!
//! # Nearest-direction lookup
//!
//! [`DirectionSet`] keeps a cube map of about one cell per direction, each listing the
//! directions that can be nearest to a query inside it (bounded with the triangle
//! inequality on the sphere and a slack for `f32` rounding), so `nearest` scans one
//! short list and returns exactly what a scan of all directions returns.

use std::f64::consts::PI;

use glam::Vec3;
use rand::Rng;
use rayon::prelude::*;

use super::{rng, Stream};

/// Extra id word that keys the random stream of step 1 ("SPHER" in ASCII), so that these
/// draws never share numbers with a prototype's.
const STREAM_WORD: u64 = 0x53_5048_4552;

/// Stop when the largest correction angle of an iteration is below this (radians).
pub const ANGLE_THRESHOLD: f32 = 1e-4;

/// Stop after this many iterations (force evaluations) even if not converged.
pub const MAX_ITERATIONS: usize = 2000;

/// The force cutoff `R` in units of the ideal spacing `sqrt(4 pi / n)`.
const CUTOFF_RATIO: f64 = 2.0;

/// FIRE: downhill iterations before the time step may grow.
const FIRE_N_MIN: usize = 5;
/// FIRE: time step growth per downhill iteration and shrink on an uphill one.
const FIRE_GROW: f32 = 1.1;
const FIRE_SHRINK: f32 = 0.5;
/// FIRE: initial weight of the force direction in the velocity, and its decay.
const FIRE_ALPHA: f32 = 0.1;
const FIRE_ALPHA_DECAY: f32 = 0.99;

/// What one run of the repulsion did; for tests and reports.
#[derive(Debug, Clone)]
struct Relaxation {
    dirs: Vec<Vec3>,
    /// Force evaluations.
    iterations: usize,
    /// Largest correction angle of the last iteration.
    last_angle: f32,
    converged: bool,
}

/// n unit directions spread evenly over the sphere by the repulsion algorithm above;
/// deterministic in (n, seed); n >= 1 (n = 0 gives an empty set).
pub fn repulsion_directions(n: usize, seed: u64) -> Vec<Vec3> {
    relax(n, seed).dirs
}

/// The mean nearest-neighbour spacing of `n` points spread evenly: the side of a square
/// of area `4 pi / n`.
fn ideal_spacing(n: usize) -> f64 {
    (4.0 * PI / n.max(1) as f64).sqrt()
}

/// Step 1: `n` directions drawn uniformly at random from one stream; a draw closer than
/// 1e-4 of the ideal spacing to an earlier one is drawn again (at most 64 times).
fn random_dirs(n: usize, seed: u64) -> Vec<Vec3> {
    let mut r = rng(seed, Stream::Prototype, &[STREAM_WORD, n as u64]);
    let min_chord = (1e-4 * ideal_spacing(n)) as f32;
    let min_chord2 = min_chord * min_chord;
    let mut dirs: Vec<Vec3> = Vec::with_capacity(n);
    for _ in 0..n {
        let mut p = Vec3::Z;
        for _ in 0..64 {
            let z = 2.0 * r.random::<f64>() - 1.0;
            let phi = 2.0 * PI * r.random::<f64>();
            let s = (1.0 - z * z).max(0.0).sqrt();
            p = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32)
                .normalize_or_zero();
            if p != Vec3::ZERO && dirs.iter().all(|q| (p - *q).length_squared() >= min_chord2) {
                break;
            }
        }
        if p == Vec3::ZERO {
            p = Vec3::Z;
        }
        dirs.push(p);
    }
    dirs
}

/// The pair force law: the shifted-force Coulomb repulsion
/// `(p - q) (1/r^3 - 1/(r R^2))` for chord distance `r < R`, zero beyond; `R = inf`
/// gives plain Coulomb. `r^2` is softened by `eps2` so that no pair is ever infinite.
#[derive(Debug, Clone, Copy)]
struct Law {
    eps2: f32,
    /// Cutoff chord `R`, or infinity for all pairs.
    cutoff: f32,
}

impl Law {
    #[inline]
    fn pair(&self, d: Vec3) -> Vec3 {
        let r2 = d.length_squared() + self.eps2;
        if r2 >= self.cutoff * self.cutoff {
            return Vec3::ZERO;
        }
        let r = r2.sqrt();
        let inv_r2 = 1.0 / (self.cutoff * self.cutoff);
        d * ((1.0 / r2 - inv_r2) / r)
    }
}

/// A uniform 3D grid of cells of size at least `R` over the sphere's bounding cube,
/// points sorted by cell (and by index within a cell), so that each point finds every
/// neighbour nearer than `R` in the 27 cells around its own.
struct Grid {
    g: usize,
    inv_cell: f32,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// A grid of cells no smaller than `reach`.
    fn new(p: &[Vec3], reach: f32) -> Grid {
        let g = ((2.002 / reach).floor() as usize).clamp(1, 512);
        let inv_cell = g as f32 / 2.002;
        let mut count = vec![0u32; g * g * g + 1];
        let mut grid = Grid {
            g,
            inv_cell,
            start: Vec::new(),
            items: vec![0; p.len()],
        };
        let cells: Vec<usize> = p.iter().map(|&v| grid.cell_of(v)).collect();
        for &c in &cells {
            count[c + 1] += 1;
        }
        for c in 0..g * g * g {
            count[c + 1] += count[c];
        }
        let mut next = count.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.items[next[c] as usize] = i as u32;
            next[c] += 1;
        }
        grid.start = count;
        grid
    }

    fn coord(&self, x: f32) -> usize {
        (((x + 1.001) * self.inv_cell) as usize).min(self.g - 1)
    }

    fn cell_of(&self, v: Vec3) -> usize {
        (self.coord(v.z) * self.g + self.coord(v.y)) * self.g + self.coord(v.x)
    }

    /// The summed force on point `v` from every point of `p` in the 27 cells around it.
    fn force_at(&self, v: Vec3, p: &[Vec3], law: &Law) -> Vec3 {
        let g = self.g;
        let (cx, cy, cz) = (self.coord(v.x), self.coord(v.y), self.coord(v.z));
        let mut f = Vec3::ZERO;
        for z in cz.saturating_sub(1)..(cz + 2).min(g) {
            for y in cy.saturating_sub(1)..(cy + 2).min(g) {
                let row = (z * g + y) * g;
                let a = self.start[row + cx.saturating_sub(1)] as usize;
                let b = self.start[row + (cx + 2).min(g)] as usize;
                for &j in &self.items[a..b] {
                    f += law.pair(v - p[j as usize]);
                }
            }
        }
        f
    }
}

/// Step 3: the tangent-plane part of the repulsive force on every point; zero for the
/// fixed point 0. Each point's force reads only `p` and sums in a fixed order, so the
/// result is the same on any number of threads.
fn tangent_forces(p: &[Vec3], law: &Law) -> Vec<Vec3> {
    let grid = if law.cutoff.is_finite() {
        Some(Grid::new(p, law.cutoff))
    } else {
        None
    };
    let one = |(i, &v): (usize, &Vec3)| {
        if i == 0 {
            return Vec3::ZERO;
        }
        let f = match &grid {
            Some(grid) => grid.force_at(v, p, law),
            None => p.iter().fold(Vec3::ZERO, |f, &q| f + law.pair(v - q)),
        };
        let t = f - v * f.dot(v);
        if t.is_finite() {
            t
        } else {
            Vec3::ZERO
        }
    };
    if p.len() >= 512 {
        p.par_iter().enumerate().map(one).collect()
    } else {
        p.iter().enumerate().map(one).collect()
    }
}

/// Steps 2-4 of figure 19 on the draws of step 1 (see the module docs).
fn relax(n: usize, seed: u64) -> Relaxation {
    let mut p = random_dirs(n, seed);
    let mut out = Relaxation {
        dirs: Vec::new(),
        iterations: 0,
        last_angle: 0.0,
        converged: true,
    };
    if n < 2 {
        out.dirs = p;
        return out;
    }
    // Setup: the law, the largest turn per iteration, and FIRE's state. The first time
    // step moves a neighbour at the ideal spacing by about a tenth of it.
    let d = ideal_spacing(n).min(PI / 2.0);
    let reach = CUTOFF_RATIO * d;
    let law = Law {
        eps2: (1e-3 * d * 1e-3 * d) as f32,
        cutoff: if reach >= 2.0 {
            f32::INFINITY
        } else {
            reach as f32
        },
    };
    let cap = (0.5 * d).min(0.5) as f32;
    let dt0 = (0.1 * d * d * d).sqrt() as f32;
    let dt_max = 3.0 * dt0;
    let mut dt = dt0;
    let mut alpha = FIRE_ALPHA;
    let mut downhill = 0usize;
    let mut v = vec![Vec3::ZERO; n];
    out.converged = false;
    while out.iterations < MAX_ITERATIONS {
        // Forces, and whether the motion still goes downhill.
        let f = tangent_forces(&p, &law);
        out.iterations += 1;
        let power: f64 = f.iter().zip(&v).map(|(f, v)| f64::from(f.dot(*v))).sum();
        if power > 0.0 {
            downhill += 1;
            if downhill > FIRE_N_MIN {
                dt = (dt * FIRE_GROW).min(dt_max);
                alpha *= FIRE_ALPHA_DECAY;
            }
        } else {
            downhill = 0;
            dt *= FIRE_SHRINK;
            alpha = FIRE_ALPHA;
            v.iter_mut().for_each(|x| *x = Vec3::ZERO);
        }
        // Velocities: accelerate, then steer toward the force.
        let mut v2 = 0.0f64;
        let mut f2 = 0.0f64;
        for (vi, fi) in v.iter_mut().zip(&f) {
            *vi += *fi * dt;
            v2 += f64::from(vi.length_squared());
            f2 += f64::from(fi.length_squared());
        }
        if power > 0.0 && f2 > 0.0 {
            let k = (f64::from(alpha) * (v2 / f2).sqrt()) as f32;
            for (vi, fi) in v.iter_mut().zip(&f) {
                *vi = *vi * (1.0 - alpha) + *fi * k;
            }
        }
        // Corrections: turn each point by its angle, keep its velocity tangent.
        let mut max_angle = 0.0f32;
        for (pi, vi) in p.iter_mut().zip(v.iter_mut()) {
            let speed = vi.length();
            let angle = (speed * dt).min(cap);
            let movable = angle > 0.0 && speed > 0.0;
            if !movable {
                continue;
            }
            let (sin, cos) = angle.sin_cos();
            let moved = (*pi * cos + *vi * (sin / speed)).normalize_or_zero();
            if moved.is_finite() && moved != Vec3::ZERO {
                max_angle = max_angle.max(angle);
                *pi = moved;
                *vi -= moved * moved.dot(*vi);
            }
        }
        out.last_angle = max_angle;
        if max_angle < ANGLE_THRESHOLD && downhill > FIRE_N_MIN {
            out.converged = true;
            break;
        }
    }
    out.dirs = p;
    out
}

/// A direction set with fast nearest-direction lookup (for registering a normal at the
/// nearest sphere point).
///
/// The lookup is a cube map: each of the 6 faces is cut into `res x res` cells, and each
/// cell lists (in ascending index order) every direction that can be the nearest to some
/// query inside the cell, so that a query scans one short list and gets exactly the
/// brute-force answer.
#[derive(Debug, Clone)]
pub struct DirectionSet {
    dirs: Vec<Vec3>,
    res: usize,
    /// Cell `c` lists `items[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
}

/// Slack, in dot-product units, for the rounding of `f32` dot products of unit vectors
/// (each within 1e-6 of unit length): generous against about 4e-7 actual.
const DOT_SLACK: f64 = 1e-5;

impl DirectionSet {
    /// `n` directions from [`repulsion_directions`].
    pub fn new(n: usize, seed: u64) -> DirectionSet {
        DirectionSet::from_dirs(repulsion_directions(n, seed))
    }

    /// Any directions. Each is kept as given when within 1e-6 of unit length and is
    /// normalised otherwise; a zero or non-finite one becomes the zero vector (its dot
    /// product with every query is 0), keeping its index. Building the lists costs
    /// `O(n^2)`: 0.04 s at n = 4096 on 2 cores.
    pub fn from_dirs(dirs: Vec<Vec3>) -> DirectionSet {
        let dirs: Vec<Vec3> = dirs.into_iter().map(sanitise).collect();
        let n = dirs.len();
        // About one direction per cell, at most 6 * 64^2 cells.
        let res = ((n as f64 / 6.0).sqrt().ceil() as usize).clamp(1, 64);
        let unit: Vec<u32> = (0..n as u32)
            .filter(|&k| dirs[k as usize] != Vec3::ZERO)
            .collect();
        let zero: Vec<u32> = (0..n as u32)
            .filter(|&k| dirs[k as usize] == Vec3::ZERO)
            .collect();
        let cell = |c: usize| -> Vec<u32> {
            let mut list = candidates(&dirs, &unit, res, c);
            if !zero.is_empty() {
                list.extend_from_slice(&zero);
                list.sort_unstable();
            }
            list
        };
        let cells = 6 * res * res;
        let lists: Vec<Vec<u32>> = if n >= 256 {
            (0..cells).into_par_iter().map(cell).collect()
        } else {
            (0..cells).map(cell).collect()
        };
        let mut start = Vec::with_capacity(cells + 1);
        let mut items = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        start.push(0u32);
        for list in &lists {
            items.extend_from_slice(list);
            start.push(items.len() as u32);
        }
        DirectionSet {
            dirs,
            res,
            start,
            items,
        }
    }

    /// The directions, indexed as `nearest` answers.
    pub fn dirs(&self) -> &[Vec3] {
        &self.dirs
    }

    pub fn len(&self) -> usize {
        self.dirs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.dirs.is_empty()
    }

    /// Index of the direction with the largest dot product with unit `v` (ties: lowest
    /// index); the same answer as a scan of every direction, for any `v`. A zero or
    /// non-finite `v` takes that full scan; an empty set gives 0.
    pub fn nearest(&self, v: Vec3) -> usize {
        match cell_of(v, self.res) {
            Some(c) => {
                let list = &self.items[self.start[c] as usize..self.start[c + 1] as usize];
                nearest_among(&self.dirs, list.iter().map(|&k| k as usize), v)
            }
            None => nearest_among(&self.dirs, 0..self.dirs.len(), v),
        }
    }

    /// Nearest-neighbour angular spacing: (min, mean) in radians over all points
    /// (0, 0 for n < 2). `O(n^2)`, for tests and reports.
    pub fn spacing(&self) -> (f32, f32) {
        spacing(&self.dirs)
    }

    /// The mean length of the cells' candidate lists (for tests and reports).
    #[cfg(test)]
    fn mean_candidates(&self) -> f64 {
        self.items.len() as f64 / (self.start.len() - 1).max(1) as f64
    }
}

/// A direction kept as given when within 1e-6 of unit length, normalised otherwise;
/// zero or non-finite becomes zero.
fn sanitise(v: Vec3) -> Vec3 {
    if !v.is_finite() {
        return Vec3::ZERO;
    }
    if (v.length_squared() - 1.0).abs() <= 2e-6 {
        v
    } else {
        v.normalize_or_zero()
    }
}

/// The first index in `ks` whose direction has the largest dot product with `v`
/// (strictly larger wins, so ties keep the lowest index when `ks` ascends); 0 when
/// `ks` is empty.
fn nearest_among(dirs: &[Vec3], ks: impl Iterator<Item = usize>, v: Vec3) -> usize {
    let mut best = None::<(usize, f32)>;
    for k in ks {
        let d = v.dot(dirs[k]);
        if best.is_none_or(|(_, b)| d > b) {
            best = Some((k, d));
        }
    }
    best.map_or(0, |(k, _)| k)
}

/// Face `0..6`: its axis `f / 2`, the two other axes in order, and its sign (negative
/// when `f` is odd).
fn face_axes(face: usize) -> (usize, usize, usize, f32) {
    let axis = face / 2;
    let sign = if face.is_multiple_of(2) { 1.0 } else { -1.0 };
    let (a, b) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    (axis, a, b, sign)
}

/// The cube-map cell `(face * res + row) * res + column` that a non-zero finite `v`
/// falls in (ties between faces go to the lowest axis); `None` otherwise.
fn cell_of(v: Vec3, res: usize) -> Option<usize> {
    if !v.is_finite() {
        return None;
    }
    let m = v.abs();
    let axis = if m.x >= m.y && m.x >= m.z {
        0
    } else if m.y >= m.z {
        1
    } else {
        2
    };
    if m[axis] <= 0.0 {
        return None;
    }
    let face = 2 * axis + usize::from(v[axis] < 0.0);
    let (_, a, b, _) = face_axes(face);
    let to_cell = |x: f32| (((x / m[axis] + 1.0) * 0.5 * res as f32) as usize).min(res - 1);
    Some((face * res + to_cell(v[b])) * res + to_cell(v[a]))
}

/// The unit vector through face `face` at face coordinates `(u, w)` in `[-1, 1]`.
fn face_point(face: usize, u: f64, w: f64) -> [f64; 3] {
    let (axis, a, b, sign) = face_axes(face);
    let mut p = [0.0f64; 3];
    p[axis] = f64::from(sign);
    p[a] = u;
    p[b] = w;
    let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    [p[0] / l, p[1] / l, p[2] / l]
}

fn dot64(p: [f64; 3], v: Vec3) -> f64 {
    p[0] * f64::from(v.x) + p[1] * f64::from(v.y) + p[2] * f64::from(v.z)
}

/// Every unit direction that can be nearest to a query in cell `c`, ascending.
///
/// With `c0` the cell's centre, `r` the angle from it to its farthest corner (the cell
/// is a convex spherical quadrilateral, so a corner is farthest) and `a` the angle from
/// `c0` to its nearest direction: a query `q` in the cell is within `a + r` of that
/// direction, so `q`'s winner is within `acos(cos(a + r) - DOT_SLACK)` of `q` and, by
/// the triangle inequality, within that plus `r` of `c0`.
fn candidates(dirs: &[Vec3], unit: &[u32], res: usize, c: usize) -> Vec<u32> {
    if unit.is_empty() {
        return Vec::new();
    }
    // The cell's centre and angular radius (plus the rounding of placing a query).
    let face = c / (res * res);
    let (j, i) = ((c / res) % res, c % res);
    let edge = |k: usize| -1.0 + 2.0 * k as f64 / res as f64;
    let centre = face_point(
        face,
        -1.0 + (2 * i + 1) as f64 / res as f64,
        -1.0 + (2 * j + 1) as f64 / res as f64,
    );
    let mut r = 0.0f64;
    for (ci, cj) in [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)] {
        let q = face_point(face, edge(ci), edge(cj));
        let cos = centre[0] * q[0] + centre[1] * q[1] + centre[2] * q[2];
        r = r.max(cos.clamp(-1.0, 1.0).acos());
    }
    r += 1e-5;
    // The bound on the winner's angle from the centre.
    let best = unit
        .iter()
        .map(|&k| dot64(centre, dirs[k as usize]))
        .fold(f64::NEG_INFINITY, f64::max);
    let a = (best - 1e-9).clamp(-1.0, 1.0).acos();
    let to_query = ((a + r).min(PI).cos() - DOT_SLACK).max(-1.0).acos();
    let reach = to_query + r;
    if reach >= PI {
        return unit.to_vec();
    }
    let threshold = reach.cos() - 1e-9;
    unit.iter()
        .copied()
        .filter(|&k| dot64(centre, dirs[k as usize]) >= threshold)
        .collect()
}

/// Nearest-neighbour angles (min, mean), from chord lengths in `f64`; `O(n^2)`.
fn spacing(dirs: &[Vec3]) -> (f32, f32) {
    let n = dirs.len();
    if n < 2 {
        return (0.0, 0.0);
    }
    let p: Vec<[f64; 3]> = dirs
        .iter()
        .map(|v| [f64::from(v.x), f64::from(v.y), f64::from(v.z)])
        .collect();
    let nearest_angle = |i: usize| -> f64 {
        let a = p[i];
        let mut best = f64::INFINITY;
        for (j, b) in p.iter().enumerate() {
            if j != i {
                let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                best = best.min(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            }
        }
        2.0 * (best.sqrt() * 0.5).min(1.0).asin()
    };
    let angles: Vec<f64> = if n >= 256 {
        (0..n).into_par_iter().map(nearest_angle).collect()
    } else {
        (0..n).map(nearest_angle).collect()
    };
    let min = angles.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = angles.iter().sum::<f64>() / n as f64;
    (min as f32, mean as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
        v.iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect()
    }

    /// The reference: every direction, largest dot product, ties to the lowest index.
    fn brute_nearest(dirs: &[Vec3], v: Vec3) -> usize {
        let mut best = 0;
        for k in 1..dirs.len() {
            if v.dot(dirs[k]) > v.dot(dirs[best]) {
                best = k;
            }
        }
        best
    }

    fn random_unit(r: &mut impl Rng) -> Vec3 {
        let z = 2.0 * r.random::<f32>() - 1.0;
        let phi = std::f32::consts::TAU * r.random::<f32>();
        let s = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(s * phi.cos(), s * phi.sin(), z)
    }

    fn all_pair_dots(d: &[Vec3]) -> Vec<f32> {
        let mut out = Vec::new();
        for i in 0..d.len() {
            for j in i + 1..d.len() {
                out.push(d[i].dot(d[j]));
            }
        }
        out
    }

    #[test]
    fn unit_length_and_deterministic_in_n_and_seed() {
        for n in [1usize, 2, 3, 5, 17, 300, 700] {
            let a = repulsion_directions(n, 11);
            assert_eq!(a.len(), n);
            for p in &a {
                assert!(
                    p.is_finite() && (p.length() - 1.0).abs() < 1e-5,
                    "n={n}: {p}"
                );
            }
            assert_eq!(bits(&a), bits(&repulsion_directions(n, 11)), "n={n}");
            assert_ne!(bits(&a), bits(&repulsion_directions(n, 12)), "n={n}");
        }
        assert!(repulsion_directions(0, 3).is_empty());
    }

    #[test]
    fn same_bits_on_one_thread_and_on_many() {
        // 1000 points take the parallel force path.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
        let Ok(pool) = pool else {
            return;
        };
        let one = pool.install(|| repulsion_directions(1000, 5));
        assert_eq!(bits(&one), bits(&repulsion_directions(1000, 5)));
    }

    #[test]
    fn the_fixed_vector_keeps_its_random_draw() {
        for n in [2usize, 4, 12, 100, 1000] {
            let start = random_dirs(n, 9);
            let end = repulsion_directions(n, 9);
            assert_eq!(bits(&start[..1]), bits(&end[..1]), "n={n}");
            let moved = start
                .iter()
                .zip(&end)
                .skip(1)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(moved, n - 1, "n={n}: every other point moves");
        }
    }

    #[test]
    fn small_sets_are_the_ideal_polyhedra() {
        let tol = 0.5f32.to_radians();
        // (n, nearest-neighbour angle of the ideal configuration in degrees)
        let ideal: [(usize, f32); 5] = [
            (2, 180.0),
            (3, 120.0),
            (4, 109.4712),
            (6, 90.0),
            (12, 63.4349),
        ];
        for (n, angle) in ideal {
            for seed in 0..4 {
                let d = repulsion_directions(n, seed);
                let (min, mean) = DirectionSet::from_dirs(d.clone()).spacing();
                let want = angle.to_radians();
                assert!((min - want).abs() < tol, "n={n} seed={seed}: min {min}");
                assert!((mean - want).abs() < tol, "n={n} seed={seed}: mean {mean}");
                let dots = all_pair_dots(&d);
                match n {
                    // Every pair of a tetrahedron meets at -1/3.
                    4 => assert!(dots.iter().all(|&c| (c + 1.0 / 3.0).abs() < 0.01)),
                    // An octahedron: 3 antipodal pairs, the rest at right angles.
                    6 => {
                        assert_eq!(dots.iter().filter(|&&c| c < -0.999).count(), 3);
                        assert_eq!(dots.iter().filter(|&&c| c.abs() < 0.01).count(), 12);
                    }
                    // An icosahedron: 6 antipodal pairs, 30 edges at 1/sqrt(5).
                    12 => {
                        assert_eq!(dots.iter().filter(|&&c| c < -0.999).count(), 6);
                        let edge = 1.0 / 5f32.sqrt();
                        let edges = dots.iter().filter(|&&c| (c - edge).abs() < 0.01);
                        assert_eq!(edges.count(), 30);
                    }
                    _ => {}
                }
            }
        }
    }

    #[test]
    fn large_sets_are_even() {
        for (n, seed) in [(4096usize, 1u64), (4096, 2), (1536, 3)] {
            let r = relax(n, seed);
            assert!(r.converged, "n={n}: {} iterations", r.iterations);
            let (min, mean) = spacing(&r.dirs);
            let ideal = ideal_spacing(n) as f32;
            assert!(min >= 0.6 * ideal, "n={n}: min {min} vs {ideal}");
            assert!(
                mean >= 0.95 * ideal && mean <= 1.1 * ideal,
                "n={n}: mean {mean} vs {ideal}"
            );
        }
    }

    /// The rms difference between the count of points in 200 random caps of 20 degrees
    /// and `n` times the caps' share of the sphere.
    fn cap_rms(dirs: &[Vec3]) -> f64 {
        let mut r = rng(99, Stream::Pixel, &[2]);
        let cos = 20f64.to_radians().cos();
        let expect = dirs.len() as f64 * (1.0 - cos) / 2.0;
        let mut sum = 0.0;
        for _ in 0..200 {
            let c = random_unit(&mut r);
            let count = dirs.iter().filter(|d| f64::from(d.dot(c)) >= cos).count();
            sum += (count as f64 - expect).powi(2);
        }
        (sum / 200.0).sqrt()
    }

    #[test]
    fn large_sets_are_even_at_every_scale() {
        // Poisson points would give about sqrt(123.5) = 11; measured 1.8.
        let dirs = repulsion_directions(4096, 1);
        assert!(cap_rms(&dirs) < 4.0, "{}", cap_rms(&dirs));
        assert!(cap_rms(&random_dirs(4096, 1)) > 8.0);
    }

    #[test]
    fn every_n_up_to_16_is_finite_and_spread() {
        for n in 1..=16usize {
            let d = repulsion_directions(n, 7);
            assert_eq!(d.len(), n);
            assert!(d
                .iter()
                .all(|p| p.is_finite() && (p.length() - 1.0).abs() < 1e-5));
            let (min, mean) = spacing(&d);
            assert!(min.is_finite() && mean.is_finite());
            if n >= 2 {
                let ideal = (ideal_spacing(n) as f32).min(std::f32::consts::PI);
                assert!(min >= 0.7 * ideal, "n={n}: min {min} vs {ideal}");
            }
        }
    }

    #[test]
    fn nearest_equals_brute_force() {
        let mut r = rng(42, Stream::Pixel, &[0]);
        for n in [1usize, 7, 96, 1536, 4096] {
            let set = DirectionSet::new(n, 3);
            assert_eq!(set.len(), n);
            let dirs = set.dirs();
            for _ in 0..10_000 {
                let v = random_unit(&mut r);
                assert_eq!(set.nearest(v), brute_nearest(dirs, v), "n={n} v={v}");
            }
            // The directions themselves, their opposites, scaled ones, cube edges and
            // corners, and degenerate queries.
            let mut special: Vec<Vec3> = dirs.iter().flat_map(|&d| [d, -d, d * 7.5]).collect();
            for x in [-1.0f32, 0.0, 1.0] {
                for y in [-1.0f32, 0.0, 1.0] {
                    for z in [-1.0f32, 0.0, 1.0] {
                        special.push(Vec3::new(x, y, z));
                    }
                }
            }
            special.extend([Vec3::splat(f32::NAN), Vec3::new(f32::INFINITY, 0.0, 1.0)]);
            for v in special {
                assert_eq!(set.nearest(v), brute_nearest(dirs, v), "n={n} v={v}");
            }
        }
    }

    #[test]
    fn nearest_on_awkward_sets_equals_brute_force() {
        let mut r = rng(43, Stream::Pixel, &[1]);
        // Directions crowded into one cap, with duplicates, non-unit, zero and NaN ones.
        let mut dirs: Vec<Vec3> = (0..300)
            .map(|_| (Vec3::Z * 4.0 + random_unit(&mut r)).normalize())
            .collect();
        dirs.extend(dirs[..20].to_vec());
        dirs.extend([
            Vec3::ZERO,
            Vec3::new(0.0, 3.0, 0.0),
            Vec3::splat(f32::NAN),
            -Vec3::Z,
        ]);
        let set = DirectionSet::from_dirs(dirs);
        assert_eq!(set.len(), 324);
        assert!(set.dirs().iter().all(|d| d.is_finite()));
        for _ in 0..10_000 {
            let v = random_unit(&mut r);
            assert_eq!(set.nearest(v), brute_nearest(set.dirs(), v), "v={v}");
        }
        let lonely = DirectionSet::from_dirs(vec![Vec3::ZERO, Vec3::X]);
        assert_eq!(lonely.nearest(-Vec3::X), 0);
        assert_eq!(lonely.nearest(Vec3::X), 1);
    }

    #[test]
    fn empty_and_single_sets() {
        let empty = DirectionSet::new(0, 1);
        assert!(empty.is_empty());
        assert_eq!(empty.len(), 0);
        assert_eq!(empty.nearest(Vec3::X), 0);
        assert_eq!(empty.spacing(), (0.0, 0.0));
        let one = DirectionSet::new(1, 1);
        assert_eq!(one.nearest(-one.dirs()[0]), 0);
        assert_eq!(one.spacing(), (0.0, 0.0));
    }

    /// `cargo test --release --lib sphere -- --ignored --nocapture` prints the table in
    /// the module docs.
    #[test]
    #[ignore]
    fn report_table() {
        println!(
            "n | iterations | converged | s | min deg | mean deg | ideal deg | build s | per cell"
        );
        for n in [4usize, 6, 24, 96, 384, 1536, 4096] {
            let t = std::time::Instant::now();
            let r = relax(n, 1);
            let dt = t.elapsed().as_secs_f64();
            let (min, mean) = spacing(&r.dirs);
            let t = std::time::Instant::now();
            let set = DirectionSet::from_dirs(r.dirs.clone());
            let build = t.elapsed().as_secs_f64();
            println!(
                "{n} | {} | {} | {dt:.3} | {:.2} | {:.2} | {:.2} | {build:.3} | {:.1}",
                r.iterations,
                r.converged,
                min.to_degrees(),
                mean.to_degrees(),
                ideal_spacing(n).to_degrees(),
                set.mean_candidates()
            );
        }
    }
}
