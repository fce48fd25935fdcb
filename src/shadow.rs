//! Shadows from many flakes (`light.shadow_method = "grid"`, docs/method.md §12): a
//! per-frame grid of optical depth toward the light, built from the flakes in view,
//! in place of a shadow ray marched through every flake between a sample and the
//! light.
//!
//! # The grid
//! Light space: `w` the unit direction toward the light, `(u, v)` completing it. The
//! grid covers the frame's flake centres: `SIDE x SIDE` columns across the light of
//! edge `cell` and `SLABS` slabs along it of thickness `slab`, neither smaller than
//! the largest flake's diameter (at true size). Each flake deposits its
//! *absorbed area* toward the light, `A = sum_rays (1 - exp(-gamma tau)) a` (the
//! flake's own level at its true size, [`AreaTable`]), divided by a column's area,
//! into the slab that holds its centre, spread bilinearly over the four columns
//! nearest its centre. Summed from the light side, a column's total above a slab is
//! the optical depth of the mean field of snow above it: a flake much smaller than a
//! column lets `1 - A / cell^2` of the column's light through, and many of them
//! `exp(-sum A / cell^2)` (Beer-Lambert for a random medium of opaque-ish particles).
//!
//! # Marched and widened flakes
//! A grid column is far wider than a flake, so the grid would smear a near flake's
//! sharp shadow over the column, and a marched flake (a pixel or more across) shows
//! that detail. So the marched flakes keep their exact shadows from one another: a
//! marched flake's sample marches its ray toward the light through every marched
//! flake it meets, as `light.shadow_method = "rays"` does. The widened flakes
//! (smaller than a pixel: the detail of the shadows they cast or receive is never
//! seen) are what the grid is for: they are deposited apart from the marched ones,
//! and a marched sample takes their shadow from the grid, read bilinearly across the
//! columns in the slab above its own. A widened flake takes its whole shadow, marched
//! and widened flakes alike, from the grid above its own slab, and marches nothing.
//! So no shadow ray walks the splatted flakes, and no second BVH over them is built.

//! Every value depends only on the frame's instances in their order: deposits are
//! summed per slab in instance order, so the grid is the same bytes whatever the
//! thread count.

use glam::Vec3;
use rayon::prelude::*;

use crate::texture::octahedral::{nodes, taps};
use crate::texture::Texture;

/// Columns per side of the grid across the light.
pub const SIDE: usize = 128;
/// Slabs along the light.
pub const SLABS: usize = 128;
/// Nodes per side of an [`AreaTable`]'s octahedral square of directions.
pub const AREA_SIDE: usize = 6;

/// One level's absorbed area toward a direction (flake space), at the scene's gamma:
/// `sum_rays (1 - exp(-gamma tau)) a` over a jittered 24 x 24 grid of parallel rays
/// across its occupied box, in finest-voxel faces, at the nodes of an `AREA_SIDE x AREA_SIDE` octahedral square,
/// read bilinearly.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaTable {
    values: Vec<f32>,
}

impl AreaTable {
    /// The table of `texture` (of `fine_per_voxel` finest edges per voxel) at `gamma`.
    pub fn build(texture: &Texture, fine_per_voxel: f32, gamma: f32) -> AreaTable {
        let bounds = crate::texture::profile::occupied_cells(texture).1;
        let values = nodes(AREA_SIDE)
            .into_iter()
            .map(|d| {
                // 24 x 24 jittered rays across the occupied box at any level (the
                // mean field needs the total, not the detail).
                let (taus, area) = crate::texture::calibrate::depths(
                    texture,
                    bounds,
                    fine_per_voxel,
                    d,
                    f32::INFINITY,
                );
                crate::texture::calibrate::absorbed(&taus, area, gamma, 1.0) as f32
            })
            .collect();
        AreaTable { values }
    }

    /// The absorbed area (finest-voxel faces) seen along unit `dir` (flake space).
    pub fn get(&self, dir: Vec3) -> f32 {
        taps(AREA_SIDE, dir)
            .iter()
            .map(|&(n, w)| w * self.values[n])
            .sum()
    }
}

/// A frame's grid of optical depth toward the light (see the module notes).
#[derive(Debug, Clone)]
pub struct ShadowGrid {
    /// Light-space axes (world, camera-relative): `w` toward the light.
    u: Vec3,
    v: Vec3,
    w: Vec3,
    /// Light-space coordinates of the grid's lowest corner.
    origin: Vec3,
    /// Column edge and slab thickness (m).
    cell: f32,
    slab: f32,
    /// Per `k` in `0..=SLABS` and column `(i, j)`, `k * SIDE^2 + j * SIDE + i`: the
    /// optical depth of the marched flakes' deposits in slabs `k` and above (0 at
    /// `k = SLABS`), and of the widened flakes' in `widened`.
    marched: Vec<f32>,
    widened: Vec<f32>,
}

impl ShadowGrid {
    /// The grid of `centres` (camera-relative world) with their absorbed areas (m^2)
    /// `areas`, `widened` for those drawn widened, for unit `to_light`; no column or
    /// slab is narrower than `min_cell` (the largest flake's diameter, so that a
    /// flake is smaller than a column).
    pub fn build(
        centres: &[Vec3],
        areas: &[f32],
        widened: &[bool],
        to_light: Vec3,
        min_cell: f32,
    ) -> ShadowGrid {
        let w = to_light.normalize();
        let (u, v) = crate::math::basis(w);
        let local = |p: Vec3| Vec3::new(p.dot(u), p.dot(v), p.dot(w));
        let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for c in centres {
            let l = local(*c);
            lo = lo.min(l);
            hi = hi.max(l);
        }
        if centres.is_empty() {
            (lo, hi) = (Vec3::ZERO, Vec3::ONE);
        }
        // Square columns over the wider of the two spans across the light; a margin of
        // one cell so that bilinear taps of every centre fall inside.
        let span = (hi.x - lo.x).max(hi.y - lo.y);
        let cell = (span / (SIDE - 2) as f32).max(min_cell).max(1e-6);
        let depth = hi.z - lo.z;
        let slab = (depth / (SLABS - 1) as f32).max(min_cell).max(1e-6);
        let origin = Vec3::new(lo.x - cell, lo.y - cell, lo.z - 0.5 * slab);
        // Deposits per slab, then summed from the top: the slabs in parallel, each
        // slab's deposits in instance order.
        let mut slab_of: Vec<Vec<u32>> = vec![Vec::new(); SLABS];
        for (i, c) in centres.iter().enumerate() {
            let l = local(*c) - origin;
            let k = ((l.z / slab) as usize).min(SLABS - 1);
            slab_of[k].push(i as u32);
        }
        let inv_area = 1.0 / (cell * cell);
        let per_slab = SIDE * SIDE;
        // Each slab's deposits straight into its own layer of the table (the slabs in
        // parallel, each slab's deposits in instance order), then summed in place
        // from the top: no second copy of the layers.
        let sums = |far: bool| {
            let mut above = vec![0.0f32; per_slab * (SLABS + 1)];
            above
                .par_chunks_mut(per_slab)
                .zip(slab_of.par_iter())
                .for_each(|(layer, ids)| {
                    for &i in ids {
                        let i = i as usize;
                        let a = areas[i] * inv_area;
                        if widened[i] != far || a.is_nan() || a <= 0.0 {
                            continue;
                        }
                        let l = local(centres[i]) - origin;
                        for (n, wt) in column_taps(l.x / cell, l.y / cell) {
                            layer[n] += a * wt;
                        }
                    }
                });
            for k in (0..SLABS).rev() {
                let (below, top) = above.split_at_mut((k + 1) * per_slab);
                for (here, up) in below[k * per_slab..].iter_mut().zip(&top[..per_slab]) {
                    *here += *up;
                }
            }
            above
        };
        ShadowGrid {
            u,
            v,
            w,
            origin,
            cell,
            slab,
            marched: sums(false),
            widened: sums(true),
        }
    }

    /// The shadow at `p` (camera-relative world) of a sample of a flake, `widened`
    /// or marched: how far toward the light the marched flakes are still to be
    /// marched exactly (0 for a widened sample, all the way for a marched one), and
    /// the optical depth the grid gives: above `p`'s own slab, the widened flakes'
    /// and, for a widened sample, the marched flakes' too.
    pub fn beyond(&self, p: Vec3, widened: bool) -> (f32, f32) {
        let l = Vec3::new(p.dot(self.u), p.dot(self.v), p.dot(self.w)) - self.origin;
        // The first slab above `p`'s (every slab below the grid, none above it).
        let k = (l.z / self.slab).floor();
        let first = if k.is_nan() || k >= SLABS as f32 {
            SLABS
        } else if k < 0.0 {
            0
        } else {
            k as usize + 1
        };
        let base = first * SIDE * SIDE;
        let taps = column_taps(l.x / self.cell, l.y / self.cell);
        let read =
            |above: &[f32]| -> f32 { taps.iter().map(|&(n, wt)| wt * above[base + n]).sum() };
        if widened {
            (0.0, read(&self.marched) + read(&self.widened))
        } else {
            (f32::INFINITY, read(&self.widened))
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        4 * (self.marched.len() + self.widened.len())
    }
}

/// Bilinear taps `(column, weight)` at column coordinates `(x, y)` (cell units from
/// the grid's corner, centres at half-integers), clamped to the grid.
fn column_taps(x: f32, y: f32) -> [(usize, f32); 4] {
    let last = (SIDE - 1) as f32;
    let (x, y) = ((x - 0.5).clamp(0.0, last), (y - 0.5).clamp(0.0, last));
    let (i, j) = ((x as usize).min(SIDE - 2), (y as usize).min(SIDE - 2));
    let (tx, ty) = (x - i as f32, y - j as f32);
    let n = |i: usize, j: usize| i + SIDE * j;
    [
        (n(i, j), (1.0 - tx) * (1.0 - ty)),
        (n(i + 1, j), tx * (1.0 - ty)),
        (n(i, j + 1), (1.0 - tx) * ty),
        (n(i + 1, j + 1), tx * ty),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_above_holds_what_was_put_in_it_and_nothing_below() {
        // Ten flakes stacked along the light, two far corners to widen the grid.
        let to_light = Vec3::new(0.0, 1.0, 0.0);
        let centres: Vec<Vec3> = (0..10).map(|k| Vec3::new(0.3, k as f32, 0.1)).collect();
        let mut all = centres.clone();
        all.push(Vec3::new(5.0, 0.0, 5.0));
        all.push(Vec3::new(-5.0, 9.0, -5.0));
        let mut areas = vec![0.01f32; 10];
        areas.extend([0.0, 0.0]);
        let g = ShadowGrid::build(&all, &areas, &[true; 12], to_light, 0.0);
        // Mass: the depth below everything, integrated across the light, is the
        // absorbed area put in (bilinear deposits and reads keep it).
        let h = 0.25 * g.cell;
        let mut sum = 0.0f64;
        for a in -60..60 {
            for b in -60..60 {
                let p = Vec3::new(0.3 + a as f32 * h, -100.0, 0.1 + b as f32 * h);
                sum += g.beyond(p, true).1 as f64 * (h * h) as f64;
            }
        }
        assert!((sum - 0.1).abs() < 1e-3, "{sum}");
        // A widened sample marches nothing; a marched one marches all the way and
        // takes only widened flakes from the grid.
        let bottom = g.beyond(Vec3::new(0.3, -100.0, 0.1), true);
        assert_eq!(bottom.0, 0.0);
        assert!(bottom.1 > 0.0);
        assert_eq!(
            g.beyond(Vec3::new(0.3, -100.0, 0.1), false).0,
            f32::INFINITY
        );
        // Each flake's own deposit is not above itself: the k-th sees 9 - k of ten.
        for (k, c) in centres.iter().enumerate() {
            let d = g.beyond(*c, true).1 / bottom.1;
            let want = (9 - k) as f32 / 10.0;
            assert!((d - want).abs() < 1e-4, "{k}: {d} {want}");
        }
        // Monotone along the column.
        let mut last = f32::INFINITY;
        for k in 0..40 {
            let (_, d) = g.beyond(Vec3::new(0.3, -1.0 + k as f32 * 0.3, 0.1), true);
            assert!(d <= last + 1e-6);
            last = d;
        }
        // Far to the side: nothing.
        let (_, d) = g.beyond(Vec3::new(4.9, -100.0, -4.9), true);
        assert!(d < 1e-6 * bottom.1, "{d}");
    }

    #[test]
    fn widened_and_marched_deposits_are_kept_apart() {
        let to_light = Vec3::Y;
        let centres = [
            Vec3::ZERO,
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
        ];
        let widened = [false, true, false];
        let g = ShadowGrid::build(&centres, &[0.01, 0.02, 0.04], &widened, to_light, 0.05);
        // At the bottom flake: a marched sample takes only the widened one (0.02)
        // from the grid, a widened sample both above it (0.06).
        let marched = g.beyond(centres[0], false).1;
        let both = g.beyond(centres[0], true).1;
        assert!(
            marched > 0.0 && (marched / both - 1.0 / 3.0).abs() < 1e-4,
            "{marched} {both}"
        );
    }
}
