//! Sparse voxel storage for the anisotropic textures: only voxels that hold geometry
//! get a slot, found through a two-level brick map, with a bit per voxel that says
//! whether a trilinear lookup there can see an occupied voxel (so that empty space is
//! skipped without touching the map).
//!
//! Grid conventions are those of [`super`]: stored grid `[0, n]^3` (halo included),
//! voxel `(i, j, k)` centred at `(i + 1/2, j + 1/2, k + 1/2)`, index `i + n (j + n k)`.
//! Trilinear lookups clamp to the edge voxels, which are empty (margin or halo).

use glam::Vec3;

/// Voxels per brick edge.
const BRICK: u32 = 4;
const BRICK_CELLS: usize = (BRICK * BRICK * BRICK) as usize;
pub(super) const EMPTY: u32 = u32::MAX;

/// Where each occupied voxel's data sits: slot `s` is the `s`-th occupied voxel in
/// index order.
#[derive(Debug, Clone)]
pub struct SparseIndex {
    n: u32,
    bricks_per_edge: u32,
    /// Brick id of each brick position, or `EMPTY`.
    top: Vec<u32>,
    /// Slot of each voxel of each stored brick, or `EMPTY`.
    bricks: Vec<[u32; BRICK_CELLS]>,
    /// Bit per voxel: 1 where the voxel or one of its 26 neighbours is occupied.
    near: Vec<u64>,
    slots: usize,
}

/// The 8 voxels and weights of a trilinear lookup (slots, `EMPTY` where unoccupied).
pub struct Corners {
    pub slot: [u32; 8],
    pub weight: [f32; 8],
}

impl Corners {
    /// The occupied corners with a non-zero weight.
    #[inline]
    pub fn occupied(&self) -> impl Iterator<Item = (usize, f32)> + '_ {
        (0..8).filter_map(|c| {
            let s = self.slot[c];
            let w = self.weight[c];
            (s != EMPTY && w != 0.0).then_some((s as usize, w))
        })
    }
}

impl SparseIndex {
    /// The index of a grid of `n^3` voxels whose occupied voxels are `cells` (linear
    /// indices, strictly ascending).
    pub fn new(n: u32, cells: &[u32]) -> SparseIndex {
        debug_assert!(cells.windows(2).all(|w| w[0] < w[1]));
        let bpe = n.div_ceil(BRICK);
        let mut top = vec![EMPTY; (bpe as usize).pow(3)];
        let mut bricks: Vec<[u32; BRICK_CELLS]> = Vec::new();
        let total = (n as usize).pow(3);
        let mut near = vec![0u64; total.div_ceil(64)];
        let ni = n as i64;
        for (slot, &c) in cells.iter().enumerate() {
            let (i, j, k) = (c % n, (c / n) % n, c / (n * n));
            let b = ((i / BRICK) + bpe * ((j / BRICK) + bpe * (k / BRICK))) as usize;
            if top[b] == EMPTY {
                top[b] = bricks.len() as u32;
                bricks.push([EMPTY; BRICK_CELLS]);
            }
            let local = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
            bricks[top[b] as usize][local as usize] = slot as u32;
            for dk in -1..=1 {
                for dj in -1..=1 {
                    for di in -1..=1 {
                        let (x, y, z) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                        if x >= 0 && y >= 0 && z >= 0 && x < ni && y < ni && z < ni {
                            let v = (x + ni * (y + ni * z)) as usize;
                            near[v / 64] |= 1 << (v % 64);
                        }
                    }
                }
            }
        }
        SparseIndex {
            n,
            bricks_per_edge: bpe,
            top,
            bricks,
            near,
            slots: cells.len(),
        }
    }

    /// Stored voxels per edge.
    pub fn n(&self) -> u32 {
        self.n
    }

    /// Occupied voxels.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// The occupied voxels' linear indices, ascending (slot `s` is entry `s`): the
    /// `cells` this index was made from.
    pub(super) fn cells(&self) -> Vec<u32> {
        let mut cells = vec![0u32; self.slots];
        let (n, bpe) = (self.n, self.bricks_per_edge);
        for (b, &id) in self.top.iter().enumerate() {
            if id == EMPTY {
                continue;
            }
            let b = b as u32;
            let (bi, bj, bk) = (b % bpe, (b / bpe) % bpe, b / (bpe * bpe));
            for (local, &slot) in self.bricks[id as usize].iter().enumerate() {
                if slot == EMPTY {
                    continue;
                }
                let local = local as u32;
                let i = bi * BRICK + local % BRICK;
                let j = bj * BRICK + (local / BRICK) % BRICK;
                let k = bk * BRICK + local / (BRICK * BRICK);
                cells[slot as usize] = i + n * (j + n * k);
            }
        }
        cells
    }

    /// Bytes held by the index itself.
    pub fn bytes(&self) -> usize {
        self.top.len() * 4 + self.bricks.len() * BRICK_CELLS * 4 + self.near.len() * 8
    }

    /// Slot of voxel `(i, j, k)` (inside the grid), or `EMPTY`.
    #[inline]
    pub fn slot(&self, i: u32, j: u32, k: u32) -> u32 {
        let bpe = self.bricks_per_edge;
        let b = self.top[((i / BRICK) + bpe * ((j / BRICK) + bpe * (k / BRICK))) as usize];
        if b == EMPTY {
            return EMPTY;
        }
        let local = (i % BRICK) + BRICK * ((j % BRICK) + BRICK * (k % BRICK));
        self.bricks[b as usize][local as usize]
    }

    /// Whether a trilinear lookup at grid point `g` can see an occupied voxel.
    #[inline]
    pub fn maybe_occupied(&self, g: Vec3) -> bool {
        let n = self.n as f32;
        if !(g.x >= 0.0 && g.y >= 0.0 && g.z >= 0.0 && g.x < n && g.y < n && g.z < n) {
            return false;
        }
        let v = (g.x as u32 + self.n * (g.y as u32 + self.n * g.z as u32)) as usize;
        self.near[v / 64] & (1 << (v % 64)) != 0
    }

    /// The trilinear corners of grid point `g`, clamped to the edge voxels.
    #[inline]
    pub fn corners(&self, g: Vec3) -> Corners {
        corners_in(g, self.n, |i, j, k| self.slot(i, j, k))
    }
}

/// The trilinear corners of grid point `g` in a grid of `n` voxels per edge, clamped
/// to the edge voxels, each corner's slot given by `slot(i, j, k)`: the one
/// reconstruction every sparse store (float or quantised) shares.
#[inline]
pub fn corners_in(g: Vec3, n: u32, slot: impl Fn(u32, u32, u32) -> u32) -> Corners {
    let p = g - Vec3::splat(0.5);
    let f = p.floor();
    let t = p - f;
    let (i0, j0, k0) = (f.x as i64, f.y as i64, f.z as i64);
    let n = n as i64;
    let mut slots = [EMPTY; 8];
    let mut weight = [0.0f32; 8];
    for c in 0..8 {
        let (di, dj, dk) = ((c & 1) as i64, ((c >> 1) & 1) as i64, ((c >> 2) & 1) as i64);
        let i = (i0 + di).clamp(0, n - 1) as u32;
        let j = (j0 + dj).clamp(0, n - 1) as u32;
        let k = (k0 + dk).clamp(0, n - 1) as u32;
        let wx = if di == 1 { t.x } else { 1.0 - t.x };
        let wy = if dj == 1 { t.y } else { 1.0 - t.y };
        let wz = if dk == 1 { t.z } else { 1.0 - t.z };
        slots[c] = slot(i, j, k);
        weight[c] = wx * wy * wz;
    }
    Corners {
        slot: slots,
        weight,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_follow_the_cells_and_empty_space_is_skipped() {
        let n = 9;
        let cells = [0u32, 40, 41, 9 * 9 * 9 - 1];
        let idx = SparseIndex::new(n, &cells);
        for (s, &c) in cells.iter().enumerate() {
            assert_eq!(idx.slot(c % n, (c / n) % n, c / (n * n)), s as u32);
        }
        assert_eq!(idx.slot(4, 4, 4), EMPTY);
        assert!(idx.maybe_occupied(Vec3::splat(0.5)));
        assert!(!idx.maybe_occupied(Vec3::splat(4.5)));
        assert!(!idx.maybe_occupied(Vec3::splat(-0.1)));
        let c = idx.corners(Vec3::new(4.75, 4.5, 0.5));
        let total: f32 = c.weight.iter().sum();
        assert!((total - 1.0).abs() < 1e-6);
        // Voxel 40 = (4, 4, 0) and 41 = (5, 4, 0) hold weights 0.75 and 0.25.
        let got: Vec<(usize, f32)> = c.occupied().collect();
        assert_eq!(got, vec![(1, 0.75), (2, 0.25)]);
        assert_eq!(idx.cells(), cells);
    }
}
