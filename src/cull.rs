//! Which flakes a frame may see, without placing every simulated flake.
//!
//! Flakes start uniformly in the region (a box around the view frustum) and wrap
//! around it, so at any time about two thirds of them lie outside the frustum. Every
//! flake of one prototype falls with the same drift, and its displacement from its
//! start departs from the displacement all of them share
//! ([`FallModel::shared_displacement`]) by at most [`FallModel::shared_deviation`]:
//! so the flakes are binned once, per prototype, by the cell of the region their start
//! lies in, and a frame looks only at the cells that, moved by the shared displacement
//! and grown by that bound and by the largest bound a flake's level can have there,
//! may meet the frustum. The flakes of those cells are then placed exactly, as before,
//! so the same flakes are in view: the cells only spare the others.

use glam::DVec3;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::fall::FallModel;

/// The flakes of a scene binned by prototype and by the cell of their start.
#[derive(Debug, Default)]
pub struct FlakeCells {
    /// Cells per axis of the region (right, up, forward).
    dims: [usize; 3],
    /// Per prototype, the flakes of cell `c` are
    /// `ids[offsets[p * cells + c]..offsets[p * cells + c + 1]]`, in increasing order.
    offsets: Vec<u32>,
    ids: Vec<u32>,
    /// Per prototype, its flakes' drift (m/s).
    drifts: Vec<DVec3>,
    /// Every flake, when the cells cannot be used (a region or a setting that is
    /// not finite): the frame then places all of them.
    all: bool,
    count: u32,
}

/// Flakes per cell that the grid aims at.
const PER_CELL: f64 = 6.0;
/// Most cells per axis.
const MAX_DIM: usize = 128;

impl FlakeCells {
    /// Bins `count` flakes, flake `id` being of prototype `prototype_of(id).0` with
    /// its start (world) at `prototype_of(id).1`; `drifts[p]` is prototype `p`'s.
    pub fn new(
        fall: &FallModel,
        count: u32,
        drifts: Vec<DVec3>,
        start_of: impl Fn(u32) -> (u32, DVec3) + Sync,
    ) -> FlakeCells {
        let region = fall.region();
        let half = region.half.as_dvec3();
        let usable = half.is_finite()
            && half.min_element() > 0.0
            && fall.shared_deviation().is_finite()
            && drifts.iter().all(|d| d.is_finite())
            && count > 0;
        if !usable {
            return FlakeCells {
                all: true,
                count,
                ..FlakeCells::default()
            };
        }
        let prototypes = drifts.len().max(1);
        // Cells per axis in proportion to the region's extent.
        let cells_wanted = (count as f64 / (prototypes as f64 * PER_CELL)).max(1.0);
        let mean = (half.x * half.y * half.z).cbrt();
        let dims = [0, 1, 2]
            .map(|a| ((cells_wanted.cbrt() * half[a] / mean).round() as usize).clamp(1, MAX_DIM));
        let cells = dims[0] * dims[1] * dims[2];
        let axes = region.axes.as_dmat3().transpose();
        let center = region.center;
        let key_of = |id: u32| -> u32 {
            let (p, start) = start_of(id);
            let local = axes * (start - center);
            let mut cell = 0usize;
            for a in (0..3).rev() {
                let u = ((local[a] + half[a]) / (2.0 * half[a]) * dims[a] as f64).floor();
                let i = if u.is_finite() {
                    (u.max(0.0) as usize).min(dims[a] - 1)
                } else {
                    0
                };
                cell = cell * dims[a] + i;
            }
            (p as usize * cells + cell) as u32
        };
        let keys: Vec<u32> = (0..count)
            .into_par_iter()
            .with_min_len(4096)
            .map(key_of)
            .collect();
        // A counting sort by key: the ids of each cell in increasing order.
        let mut offsets = vec![0u32; prototypes * cells + 1];
        for &k in &keys {
            offsets[k as usize + 1] += 1;
        }
        for i in 0..prototypes * cells {
            offsets[i + 1] += offsets[i];
        }
        let mut next = offsets.clone();
        let mut ids = vec![0u32; count as usize];
        for (id, &k) in keys.iter().enumerate() {
            ids[next[k as usize] as usize] = id as u32;
            next[k as usize] += 1;
        }
        FlakeCells {
            dims,
            offsets,
            ids,
            drifts,
            all: false,
            count,
        }
    }

    /// How many flakes each prototype has, from the bins; `None` when the flakes
    /// are not binned (every one is placed).
    pub fn prototype_counts(&self) -> Option<Vec<u64>> {
        if self.all {
            return None;
        }
        let cells = self.dims.iter().product::<usize>();
        Some(
            (0..self.drifts.len())
                .map(|p| (self.offsets[(p + 1) * cells] - self.offsets[p * cells]) as u64)
                .collect(),
        )
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        (self.offsets.len() + self.ids.len()) * 4 + self.drifts.len() * 24
    }

    /// The ids, in increasing order, of the flakes that may be in view at time `t`:
    /// every flake whose centre is within `far` of the camera (at `eye`, world) and
    /// whose bound, of radius at most `radius(p, d)` for prototype `p` at distance `d`, meets the
    /// frustum, and perhaps others.
    pub fn candidates(
        &self,
        fall: &FallModel,
        camera: &Camera,
        eye: DVec3,
        far: f32,
        t: f64,
        radius: impl Fn(usize, f64) -> f64 + Sync,
    ) -> Vec<u32> {
        if self.all {
            return (0..self.count).collect();
        }
        let region = fall.region();
        let half = region.half.as_dvec3();
        let size = 2.0 * half;
        let axes = region.axes.as_dmat3();
        let to_local = axes.transpose();
        let centre = region.center - eye;
        let cells = self.dims[0] * self.dims[1] * self.dims[2];
        let edge = DVec3::new(
            size.x / self.dims[0] as f64,
            size.y / self.dims[1] as f64,
            size.z / self.dims[2] as f64,
        );
        let forward = camera.forward.as_dvec3();
        let right = camera.right.as_dvec3();
        let up = camera.up.as_dvec3();
        let th = camera.tan_half as f64;
        let tw = th * camera.aspect() as f64;
        let far = far as f64;
        // Whether a box (region-local, [lo, hi]) may hold a visible flake centre.
        let may_see = |p: usize, lo: DVec3, hi: DVec3| -> bool {
            // Its nearest point to the camera must be within `far`.
            let eye_local = -(to_local * centre);
            let nearest = eye_local.clamp(lo, hi);
            if (nearest - eye_local).length() > far {
                return false;
            }
            let corners = (0..8).map(|i| {
                let l = DVec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                );
                let p = centre + axes * l;
                (p.dot(right), p.dot(up), p.dot(forward), p.length())
            });
            let corners: [(f64, f64, f64, f64); 8] = {
                let mut out = [(0.0, 0.0, 0.0, 0.0); 8];
                for (o, c) in out.iter_mut().zip(corners) {
                    *o = c;
                }
                out
            };
            let r = radius(p, corners.iter().map(|c| c.3).fold(0.0, f64::max));
            // Behind the camera, or outside one of the four side planes grown by
            // the radius (the test of `Camera::sees_sphere`, for every corner).
            if corners.iter().all(|c| c.2 < -r) {
                return false;
            }
            let outside = |sign: f64, axis: usize, tan: f64| {
                let grow = r * (1.0 + tan * tan).sqrt();
                corners.iter().all(|c| {
                    let a = if axis == 0 { c.0 } else { c.1 };
                    sign * a - tan * c.2 > grow
                })
            };
            !(outside(1.0, 0, tw)
                || outside(-1.0, 0, tw)
                || outside(1.0, 1, th)
                || outside(-1.0, 1, th))
        };
        let mut out: Vec<u32> = (0..self.drifts.len())
            .into_par_iter()
            .flat_map_iter(|p| {
                let shift = to_local * fall.shared_displacement(self.drifts[p], t);
                // The bound, and a margin for the rounding of the exact placement.
                let deviation = fall.shared_deviation() + 1e-3 + 1e-9 * shift.length();
                // Per axis, the one or two wrapped intervals each cell's starts reach.
                let spans: [Vec<Vec<(f64, f64)>>; 3] = [0, 1, 2].map(|a| {
                    (0..self.dims[a])
                        .map(|i| {
                            let len = edge[a] + 2.0 * deviation;
                            if len >= size[a] {
                                return vec![(-half[a], half[a])];
                            }
                            let lo = -half[a] + i as f64 * edge[a] + shift[a] - deviation;
                            let u = (lo + half[a]).rem_euclid(size[a]) - half[a];
                            let mut v = vec![(u, u + len)];
                            if u + len > half[a] {
                                v.push((u - size[a], u - size[a] + len));
                            }
                            v
                        })
                        .collect()
                });
                let mut ids = Vec::new();
                for k in 0..self.dims[2] {
                    for j in 0..self.dims[1] {
                        for i in 0..self.dims[0] {
                            let seen = spans[0][i].iter().any(|&(x0, x1)| {
                                spans[1][j].iter().any(|&(y0, y1)| {
                                    spans[2][k].iter().any(|&(z0, z1)| {
                                        may_see(p, DVec3::new(x0, y0, z0), DVec3::new(x1, y1, z1))
                                    })
                                })
                            });
                            if seen {
                                let c = p * cells + i + self.dims[0] * (j + self.dims[1] * k);
                                let range = self.offsets[c] as usize..self.offsets[c + 1] as usize;
                                ids.extend_from_slice(&self.ids[range]);
                            }
                        }
                    }
                }
                ids
            })
            .collect();
        out.par_sort_unstable();
        out
    }
}

/// The largest bound a flake of half extent `half_extent_m` (metres, its finest
/// level's) whose coarsest voxel is `coarsest_m` can have at distance `d`: its
/// level's grid with a one-voxel halo (at most three times the core, so
/// `3 sqrt 3` half extents), widened `k = footprint / coarsest` times when it is
/// smaller than a pixel.
pub fn bound_radius(camera: &Camera, half_extent_m: f64, coarsest_m: f64, d: f64) -> f64 {
    let footprint = camera.footprint(d.max(1e-9) as f32) as f64;
    let k = (footprint / coarsest_m).max(1.0);
    3.0 * 3f64.sqrt() * half_extent_m * k
}
