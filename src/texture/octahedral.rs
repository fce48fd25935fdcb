//! The full sphere of directions on an octahedral square `[-1, 1]^2`, with nodes at
//! the centres of a `side x side` grid of cells and bilinear taps between them: the
//! direction tables of the level calibrations (`calibrate.rs`, `emission.rs`) and of
//! the one-voxel level (`blob.rs`) share it.

use glam::{Vec2, Vec3};

/// Full-sphere octahedral coordinates in `[-1, 1]^2` of a direction.
pub fn square(v: Vec3) -> Vec2 {
    let l1 = v.x.abs() + v.y.abs() + v.z.abs();
    if l1.is_nan() || l1 <= 0.0 {
        return Vec2::ZERO;
    }
    let (x, y) = (v.x / l1, v.y / l1);
    let q = if v.z >= 0.0 {
        Vec2::new(x, y)
    } else {
        Vec2::new((1.0 - y.abs()) * x.signum(), (1.0 - x.abs()) * y.signum())
    };
    q.clamp(Vec2::splat(-1.0), Vec2::splat(1.0))
}

/// The unit direction of full-sphere coordinates `q`.
pub fn direction(q: Vec2) -> Vec3 {
    let z = 1.0 - q.x.abs() - q.y.abs();
    let (x, y) = if z >= 0.0 {
        (q.x, q.y)
    } else {
        (
            (1.0 - q.y.abs()) * q.x.signum(),
            (1.0 - q.x.abs()) * q.y.signum(),
        )
    };
    Vec3::new(x, y, z).normalize()
}

/// Node `n` of a `side x side` square: the centre of cell `(n % side, n / side)`.
pub fn node(n: usize, side: usize) -> Vec3 {
    let at = |k: usize| -1.0 + (2 * k + 1) as f32 / side as f32;
    direction(Vec2::new(at(n % side), at(n / side)))
}

/// Every node of a `side x side` square, row by row.
pub fn nodes(side: usize) -> Vec<Vec3> {
    (0..side * side).map(|n| node(n, side)).collect()
}

/// Bilinear taps `(node, weight)` of a direction on a `side x side` square (clamped
/// at the square's edges).
pub fn taps(side: usize, v: Vec3) -> [(usize, f32); 4] {
    let q = (square(v) + Vec2::ONE) * (0.5 * side as f32) - Vec2::splat(0.5);
    let last = (side - 1) as f32;
    let (x, y) = (q.x.clamp(0.0, last), q.y.clamp(0.0, last));
    let (i, j) = ((x as usize).min(side - 2), (y as usize).min(side - 2));
    let (tx, ty) = (x - i as f32, y - j as f32);
    let n = |i: usize, j: usize| i + side * j;
    [
        (n(i, j), (1.0 - tx) * (1.0 - ty)),
        (n(i + 1, j), tx * (1.0 - ty)),
        (n(i, j + 1), (1.0 - tx) * ty),
        (n(i + 1, j + 1), tx * ty),
    ]
}
