//! Splatting: the flakes widened to the pixel footprint, drawn by projection instead
//! of through the BVH (docs/method.md §10, "Splatting").
//!
//! A widened flake is its one-voxel level, `v(d) tent(g)` in closed form
//! ([`crate::texture::blob`]), and it sends a fixed colour per unit of density (its
//! shading is found once, at its centre, as the march does for it). So along a camera
//! ray it adds the density integral `D = v s f |d| int tent` (in finest-voxel edges)
//! and the light `c D (1 - exp(-gamma D)) / (gamma D)`: no march. Each frame, every
//! splat is binned into the screen tiles its bound covers, and each tile keeps its
//! splats nearest first; a camera ray walks its tile's list in that order, merged
//! with the flakes the BVH returns (which no longer hold the splats), so a near
//! marched flake hides the splats behind it.

use glam::{Mat3, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::math::Bounds;
use crate::texture::blob;

/// Pixels per side of a screen tile.
pub const TILE: u32 = 2;

/// One widened flake as a camera ray sees it (76 bytes).
#[derive(Debug, Clone, Copy)]
pub struct Splat {
    /// Camera-relative world directions to grid space (the instance's linear part).
    pub linear: Mat3,
    /// The camera (the world origin) in grid coordinates.
    pub origin: Vec3,
    /// `v s f`: density (per finest-voxel edge) at the hat's peak, times the finest
    /// voxels per voxel, so `D = peak |d| int tent dt`.
    pub peak: f32,
    /// Light sent per unit of `D` (shaded view).
    pub colour: Vec3,
    /// Index in `Frame::instances`.
    pub instance: u32,
    /// The instance's level (for the level view and the coverage channels), so that
    /// compositing a splat reads no instance record.
    pub level: u32,
    /// Distance from the camera to the flake's centre, metres.
    pub depth: f32,
}

/// What a splat adds to one ray: its density integral and where along the ray its
/// support starts and ends.
#[derive(Debug, Clone, Copy)]
pub struct Crossing {
    pub depth: f32,
    pub t_in: f32,
    pub t_out: f32,
}

impl Splat {
    /// Along the camera ray of unit world direction `dir`, if it meets the splat.
    #[inline]
    pub fn cross(&self, dir: Vec3, t_max: f32) -> Option<Crossing> {
        let d = self.linear * dir;
        let (integral, t_in, t_out) = blob::line_integral_span(self.origin, d, 0.0, t_max);
        let depth = self.peak * d.length() * integral;
        (depth > 0.0).then_some(Crossing { depth, t_in, t_out })
    }
}

/// Interleaves the bits of `x` and `y` (16 each).
fn morton(x: u32, y: u32) -> u64 {
    let spread = |v: u32| {
        let mut v = v as u64 & 0xffff;
        v = (v | (v << 8)) & 0x00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333;
        (v | (v << 1)) & 0x5555_5555
    };
    spread(x) | (spread(y) << 1)
}

/// The splats of one frame, binned by screen tile.
#[derive(Debug, Default)]
pub struct SplatSet {
    pub splats: Vec<Splat>,
    tiles_x: u32,
    tiles_y: u32,
    /// Tile `i`'s splats are `items[start[i]..start[i + 1]]`, nearest first.
    start: Vec<u32>,
    items: Vec<u32>,
}

impl SplatSet {
    /// Bins `splats` by the tiles that their instances' bounds (`bounds(instance)`)
    /// cover. The records are first put in screen order (the Morton order of the
    /// tile of their centre, then by instance), so that the splats of one tile, and
    /// of its neighbours, lie together in memory.
    pub fn new(
        camera: &Camera,
        bounds: impl Fn(u32) -> Bounds + Sync,
        mut splats: Vec<Splat>,
    ) -> SplatSet {
        let tiles_x = camera.width.div_ceil(TILE);
        let tiles_y = camera.height.div_ceil(TILE);
        let tiles = (tiles_x * tiles_y) as usize;
        splats.par_sort_by_cached_key(|s| {
            let at = camera
                .project(bounds(s.instance).center())
                .filter(|(x, y)| x.is_finite() && y.is_finite());
            let key = at.map_or(u64::MAX >> 32, |(x, y)| {
                let clamp = |v: f32| (v.max(0.0) as u32 / TILE).min(0xffff);
                morton(clamp(x), clamp(y))
            });
            (key, s.instance)
        });
        // Every tile a splat covers, by a counting sort on the tile (count, offsets,
        // place; O(entries), in the splats' order within a tile); then each tile's
        // list is sorted nearest first, ties by splat (so by instance), for the same
        // order on every thread count.
        let windows: Vec<Option<(u32, u32, u32, u32)>> = splats
            .par_iter()
            .with_min_len(4096)
            .map(|s| {
                camera
                    .window(&bounds(s.instance), 0)
                    .map(|(x0, y0, x1, y1)| {
                        (x0 / TILE, y0 / TILE, (x1 - 1) / TILE, (y1 - 1) / TILE)
                    })
            })
            .collect();
        let tiles_of = |w: &(u32, u32, u32, u32)| {
            let &(tx0, ty0, tx1, ty1) = w;
            (ty0..=ty1).flat_map(move |ty| (tx0..=tx1).map(move |tx| (ty * tiles_x + tx) as usize))
        };
        let mut start = vec![0u32; tiles + 1];
        for w in windows.iter().flatten() {
            for i in tiles_of(w) {
                start[i + 1] += 1;
            }
        }
        for i in 0..tiles {
            start[i + 1] += start[i];
        }
        let mut next = start.clone();
        let mut items = vec![0u32; start[tiles] as usize];
        for (k, w) in windows.iter().enumerate() {
            if let Some(w) = w {
                for i in tiles_of(w) {
                    items[next[i] as usize] = k as u32;
                    next[i] += 1;
                }
            }
        }
        drop((windows, next));
        // Nearest first within each tile.
        let mut lists: Vec<&mut [u32]> = Vec::with_capacity(tiles);
        let mut rest = items.as_mut_slice();
        for i in 0..tiles {
            let (list, tail) = rest.split_at_mut((start[i + 1] - start[i]) as usize);
            lists.push(list);
            rest = tail;
        }
        lists.par_iter_mut().with_min_len(64).for_each(|list| {
            list.sort_unstable_by_key(|&k| (splats[k as usize].depth.to_bits(), k));
        });
        SplatSet {
            splats,
            tiles_x,
            tiles_y,
            start,
            items,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.splats.is_empty()
    }

    /// The splats that the camera ray of unit direction `dir` may meet, nearest
    /// first.
    pub fn along(&self, camera: &Camera, dir: Vec3) -> &[u32] {
        if self.splats.is_empty() {
            return &[];
        }
        let Some((x, y)) = camera.project(dir) else {
            return &[];
        };
        if !(x >= 0.0 && y >= 0.0) {
            return &[];
        }
        let (tx, ty) = (x as u32 / TILE, y as u32 / TILE);
        if tx >= self.tiles_x || ty >= self.tiles_y {
            return &[];
        }
        let i = (ty * self.tiles_x + tx) as usize;
        &self.items[self.start[i] as usize..self.start[i + 1] as usize]
    }

    /// Bytes held (splats and bins).
    pub fn bytes(&self) -> usize {
        self.splats.len() * std::mem::size_of::<Splat>()
            + (self.start.len() + self.items.len()) * std::mem::size_of::<u32>()
    }
}
