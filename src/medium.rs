//! Far snow as a medium (`render.far_medium`, docs/method.md §19): beyond the distance
//! where a pixel's footprint holds many flakes, the explicit flakes give way to a
//! homogeneous participating medium of the same mean extinction and the same light.
//!
//! # Where it starts
//! With `n` flakes per cubic metre (the simulated count over the simulated region)
//! and `p` the edge of a pixel one metre away, the pixel's footprint over the depth
//! slab `[z, 2z]` holds `n p^2 (8 z^3 - z^3) / 3 = 7 n p^2 z^3 / 3` flakes on
//! average. The medium starts where that is `K` (`render.far_medium_flakes`):
//! `start = (3 K / (7 n p^2))^(1/3)`, at least `1.5 near` (past the near fade). There
//! the flakes fade out and the medium fades in, with complementary smoothsteps over
//! `[start, 1.25 start]` (the band); farther flakes are not simulated. If `start` is
//! at `far` or beyond, there is no medium.
//!
//! # What it is
//! A flake of absorbed area `A(d)` toward a view direction `d` (its one-voxel level's
//! hat at true size, as the widening keeps it:
//! [`crate::texture::blob::WideningTable::absorbed_area`]) that
//! sends `c` per unit density (the colour its splat would carry, lit by the light
//! through itself, without the other flakes' shadow) adds `c A / gamma` of light and
//! `A` of opacity to the pixels it covers (the splat's closed form summed over its
//! footprint). So a random field of them, `n` per cubic metre, is a medium of
//! extinction `sigma = n E[A]` and emission `eta(d) = n E[c A] / gamma` per metre
//! along a ray, `E` the mean over the flakes and their orientations: its phase
//! function and albedo are the textures' own, through the same shading. `eta` is
//! split into the direct light's part (which the shadows scale) and the ambient
//! part, and kept per view direction at the nodes of a 3 x 3 grid across the frame,
//! read bilinearly. The means are over every snow prototype, weighted by its share
//! of the simulated flakes (each flake draws one at random: with a few prototypes
//! the shares differ from equal by a few per cent, and a large prototype carries
//! much of the light), at 2048 rotations spread evenly over the rotations (flakes
//! are oriented uniformly), each at the distance below which half of the medium's depth range lies by volume
//! (`((start^3 + far^3) / 2)^(1/3)`), drawn as far flakes are: their one-voxel level
//! widened to the pixel footprint there (at least a little).
//!
//! # Along a camera ray
//! The medium's weight at distance `s` is the band's fade-in times the scene's fade at
//! `far`, the flakes' density carries the rest (`1 - fade-in`), so the two sum to
//! what every flake had. `W(s) = int_start^s w` is tabulated once over
//! `[start, far]` (f64). A stretch `[a, b]` of ray, `dW = W(b) - W(a)`, is a slab of
//! optical depth `x = sigma dW` whose emission is proportional to its extinction, so
//! it adds `T eta dW (1 - exp(-x)) / x` and multiplies the transmittance `T` by
//! `exp(-x)`, exactly (the splat's composite), in depth order with the flakes
//! (docs/method.md §19). With `light.shadows`, the direct part of `eta` is
//! scaled at the middle of each of 8 stretches of `[start, far]` by the light's
//! transmittance there: through the explicit flakes (the shadow grid, or shadow rays)
//! and through the medium itself within the view ([`FarMedium::light_through`]),
//! the mean of 4 points along the stretch, tabulated once per frame over a grid of view directions 16 pixels apart
//! and the 8 stretches ([`FarMedium::light_table`]), read bilinearly.
//! The medium casts no shadow on the explicit flakes.
//!
//! Every value depends on the scene alone, so frames are the same bytes whatever the
//! thread count and whichever frames are rendered together.

use glam::{Quat, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;

/// The band over which the flakes fade out and the medium fades in, as a fraction of
/// the start distance.
pub const BAND: f32 = 0.25;
/// Stretches of `[start, far]`, each lit by one transmittance toward the light along
/// a ray (with shadows; tabulated per frame, [`FarMedium::light_table`]).
pub const STRETCHES: usize = 8;
/// Rotations of each prototype averaged for the medium's extinction and light.
pub const ROTATIONS: u32 = 2048;
/// Nodes per side of the grid of view directions across the frame.
pub const NODES: usize = 3;
/// Entries of the depth table over `[start, far]`.
const ENTRIES: usize = 1025;
/// Steps of the medium's own shadow toward the light.
const LIGHT_STEPS: u32 = 8;
/// Pixels per cell of the per-frame grid of view directions the light's
/// transmittance at the stretches is tabulated at.
pub const LIGHT_CELL_PX: u32 = 16;

/// The smoothstep of `x` clamped to `[0, 1]`.
pub fn smooth(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The factor that fades flakes in and out at the ends of the simulated distance
/// range `[near, far]`, so none pops in or out: a smoothstep over `[near, 1.5 near]`
/// and over the last 10 % before `far`.
pub fn range_fade(near: f32, far: f32, distance: f32) -> f32 {
    let fade_in = smooth((distance - near) / (0.5 * near));
    let fade_out = smooth((far - distance) / (0.1 * (far - near)));
    fade_in * fade_out
}

/// The distance where the medium starts by its rule (see the module notes), for
/// `n` flakes per cubic metre, a pixel edge of `pixel` metres at 1 m and `k`
/// expected flakes; +inf when there is no snow.
pub fn start_distance(n: f64, pixel: f64, k: f64) -> f64 {
    if !(n > 0.0 && pixel > 0.0) {
        return f64::INFINITY;
    }
    (3.0 * k / (7.0 * n * pixel * pixel)).cbrt()
}

/// One sampled flake seen along one view direction: its absorbed area over gamma
/// (m^2) and its light per unit density, direct (before any shadow) and ambient.
#[derive(Debug, Clone, Copy, Default)]
pub struct FlakeLight {
    /// Its weight in the means: proportional to its prototype's share of the
    /// simulated flakes (every prototype is sampled at as many rotations).
    pub weight: f64,
    pub area_over_gamma: f64,
    pub direct: Vec3,
    pub ambient: Vec3,
}

/// A frame's light transmittance at the medium's stretches over a grid of view
/// directions ([`FarMedium::light_table`]).
#[derive(Debug, Clone)]
pub struct LightTable {
    nx: usize,
    ny: usize,
    /// Per node (row by row from the top left) and stretch.
    values: Vec<f32>,
}

/// The far medium of a scene (see the module notes).
#[derive(Debug, Clone)]
pub struct FarMedium {
    /// Where the flakes begin to fade out and the medium in (m).
    pub start: f32,
    /// Where the flakes are gone (m): none is simulated beyond.
    pub full: f32,
    near: f32,
    far: f32,
    /// Extinction at full weight (1/m).
    pub sigma: f32,
    /// `n E[A / gamma]` (m^-1 per unit of gamma): the level view's emission.
    mass: f32,
    /// Per entry over `[start, far]`: `W`, the integral of the weight from `start`.
    table: Vec<f64>,
    /// Per view-direction node (`NODES x NODES`, row by row from the top left):
    /// the emission per metre `eta`, direct light's part and ambient part.
    emission: Vec<(Vec3, Vec3)>,
}

impl FarMedium {
    /// The medium from `start` to `far` for `n` flakes per cubic metre, each view
    /// node's flakes in `light[node][flake]` (see [`FlakeLight`]), the scene's
    /// `gamma`, with the scene's `near`.
    pub fn new(
        (start, near, far): (f32, f32, f32),
        n: f64,
        light: &[Vec<FlakeLight>],
        gamma: f32,
    ) -> FarMedium {
        let full = (start * (1.0 + BAND)).min(far);
        let (mut mass_sum, mut weight_sum) = (0.0f64, 0.0f64);
        let emission = light
            .iter()
            .map(|flakes| {
                let (mut direct, mut ambient) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
                let mut weights = 0.0f64;
                for f in flakes {
                    let a = f.weight * f.area_over_gamma;
                    mass_sum += a;
                    direct += f.direct.as_dvec3() * a;
                    ambient += f.ambient.as_dvec3() * a;
                    weights += f.weight;
                }
                weight_sum += weights;
                let per = if weights > 0.0 { n / weights } else { 0.0 };
                ((direct * per).as_vec3(), (ambient * per).as_vec3())
            })
            .collect();
        let mass = if weight_sum > 0.0 {
            (n * mass_sum / weight_sum) as f32
        } else {
            0.0
        };
        let sigma = gamma * mass;
        let mut m = FarMedium {
            start,
            full,
            near,
            far,
            sigma,
            mass,
            table: Vec::new(),
            emission,
        };
        m.table = m.tabulate();
        m
    }

    /// The explicit flakes' share of their density at `distance`: 1 before the band,
    /// 0 past it.
    pub fn flake_weight(&self, distance: f32) -> f32 {
        1.0 - self.fade_in(distance)
    }

    /// The band's fade-in at `distance`.
    fn fade_in(&self, distance: f32) -> f32 {
        if self.full > self.start {
            smooth((distance - self.start) / (self.full - self.start))
        } else {
            (distance >= self.start) as u8 as f32
        }
    }

    /// The medium's weight at `distance`: its fade-in times the scene's fade at the
    /// ends of the range.
    pub fn weight(&self, distance: f32) -> f32 {
        self.fade_in(distance) * range_fade(self.near, self.far, distance)
    }

    /// `W` at the entries over `[start, far]`, each interval integrated by 16
    /// midpoint steps (the weight is smooth).
    fn tabulate(&self) -> Vec<f64> {
        const SUB: usize = 16;
        let len = (self.far - self.start) as f64;
        let h = len / (ENTRIES - 1) as f64 / SUB as f64;
        let mut out = Vec::with_capacity(ENTRIES);
        let mut w_sum = 0.0f64;
        out.push(w_sum);
        for e in 1..ENTRIES {
            for s in 0..SUB {
                let d = self.start as f64 + ((e - 1) * SUB + s) as f64 * h + 0.5 * h;
                w_sum += self.weight(d as f32) as f64 * h;
            }
            out.push(w_sum);
        }
        out
    }

    /// `W(s) = int_start^s w` (metres of full-weight medium), linear between entries.
    pub fn at(&self, s: f32) -> f64 {
        let len = (self.far - self.start) as f64;
        if len <= 0.0 {
            return 0.0;
        }
        let x = ((s - self.start) as f64 / len).clamp(0.0, 1.0) * (ENTRIES - 1) as f64;
        let i = (x.floor() as usize).min(ENTRIES - 2);
        let f = x - i as f64;
        self.table[i] + (self.table[i + 1] - self.table[i]) * f
    }

    /// The far end of the medium (the scene's `far`).
    pub fn far(&self) -> f32 {
        self.far
    }

    /// Where unit `dir` falls on a grid of `nx x ny` nodes across `camera`'s
    /// frame (its corners the frame's): the cell's corner node `(i, j)` and the
    /// fractions across it.
    fn cell(camera: &Camera, dir: Vec3, (nx, ny): (usize, usize)) -> (usize, usize, f32, f32) {
        let (px, py) = camera
            .project(dir)
            .unwrap_or((0.5 * camera.width as f32, 0.5 * camera.height as f32));
        let x = (px / camera.width as f32).clamp(0.0, 1.0) * (nx - 1) as f32;
        let y = (py / camera.height as f32).clamp(0.0, 1.0) * (ny - 1) as f32;
        let (i, j) = (
            (x.floor() as usize).min(nx - 2),
            (y.floor() as usize).min(ny - 2),
        );
        (i, j, x - i as f32, y - j as f32)
    }

    /// The light the medium sends per metre at full weight along unit view direction `dir`:
    /// `(direct, ambient)`, bilinear over the view nodes.
    pub fn emission(&self, camera: &Camera, dir: Vec3) -> (Vec3, Vec3) {
        let (i, j, fx, fy) = Self::cell(camera, dir, (NODES, NODES));
        let at = |i: usize, j: usize| self.emission[j * NODES + i];
        let mix = |a: (Vec3, Vec3), b: (Vec3, Vec3), t: f32| (a.0.lerp(b.0, t), a.1.lerp(b.1, t));
        let top = mix(at(i, j), at(i + 1, j), fx);
        let bottom = mix(at(i, j + 1), at(i + 1, j + 1), fx);
        mix(top, bottom, fy)
    }

    /// `n E[A / gamma]`: the emission per metre the level view gives the medium.
    pub fn mass(&self) -> f32 {
        self.mass
    }

    /// The unit view directions of the nodes, row by row from the top left.
    pub fn node_directions(camera: &Camera) -> Vec<Vec3> {
        Self::grid_directions(camera, (NODES, NODES))
    }

    /// The unit view directions of an `nx x ny` grid across the frame, row by row
    /// from the top left.
    fn grid_directions(camera: &Camera, (nx, ny): (usize, usize)) -> Vec<Vec3> {
        let (w, h) = (camera.width as f32, camera.height as f32);
        (0..nx * ny)
            .map(|k| {
                let (i, j) = ((k % nx) as f32, (k / nx) as f32);
                camera
                    .ray(i / (nx - 1) as f32 * w, j / (ny - 1) as f32 * h)
                    .dir
            })
            .collect()
    }

    /// The light's transmittance over each stretch (the mean of 4 points along it)
    /// along the view directions of an `nx x ny` grid across the frame (row by row from the top
    /// left): `shadow(p)` (through the explicit flakes) times the medium's own
    /// ([`FarMedium::light_through`]) toward unit `to_light`, in parallel over the
    /// nodes. [`FarMedium::light_at`] reads it bilinearly.
    pub fn light_table(
        &self,
        camera: &Camera,
        (nx, ny): (usize, usize),
        to_light: Vec3,
        shadow: impl Fn(Vec3) -> f32 + Sync,
    ) -> LightTable {
        let (nx, ny) = (nx.max(2), ny.max(2));
        let values = Self::grid_directions(camera, (nx, ny))
            .par_iter()
            .flat_map_iter(|&d| {
                let shadow = &shadow;
                (0..STRETCHES).map(move |k| {
                    // The mean of 4 points spread along the stretch.
                    let (a, b) = self.stretch_bounds(k);
                    (0..4)
                        .map(|i| {
                            let p = d * (a + (b - a) * (i as f32 + 0.5) / 4.0);
                            shadow(p) * self.light_through(camera, p, to_light)
                        })
                        .sum::<f32>()
                        / 4.0
                })
            })
            .collect();
        LightTable { nx, ny, values }
    }

    /// `table`'s transmittance at stretch `k` along unit view direction `dir`.
    pub fn light_at(&self, camera: &Camera, table: &LightTable, dir: Vec3, k: usize) -> f32 {
        let (i, j, fx, fy) = Self::cell(camera, dir, (table.nx, table.ny));
        let at = |i: usize, j: usize| table.values[(j * table.nx + i) * STRETCHES + k];
        let top = at(i, j) + (at(i + 1, j) - at(i, j)) * fx;
        let bottom = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * fx;
        top + (bottom - top) * fy
    }

    /// The light's transmittance through the medium itself from camera-relative `p`
    /// toward unit `to_light`, within the view and the range: `exp(-sigma int w)`
    /// along the ray to where it leaves the sphere of radius `far`, by
    /// `LIGHT_STEPS` midpoint steps, counting only points in view.
    pub fn light_through(&self, camera: &Camera, p: Vec3, to_light: Vec3) -> f32 {
        if self.sigma <= 0.0 {
            return 1.0;
        }
        // |p + l s| = far: s = -p.l + sqrt((p.l)^2 - |p|^2 + far^2).
        let b = p.dot(to_light);
        let c = p.length_squared() - self.far * self.far;
        let disc = b * b - c;
        if disc <= 0.0 {
            return 1.0;
        }
        let exit = -b + disc.sqrt();
        if exit <= 0.0 {
            return 1.0;
        }
        let h = exit / LIGHT_STEPS as f32;
        let mut depth = 0.0f32;
        for k in 0..LIGHT_STEPS {
            let q = p + to_light * ((k as f32 + 0.5) * h);
            if camera.sees_sphere(q, 0.0) {
                depth += self.weight(q.length());
            }
        }
        (-self.sigma * depth * h).exp()
    }

    /// The stretch of `[start, far]` that distance `s` lies in (`0..STRETCHES`).
    pub fn stretch(&self, s: f32) -> usize {
        let len = self.far - self.start;
        let x = ((s - self.start) / len * STRETCHES as f32).floor();
        (x.max(0.0) as usize).min(STRETCHES - 1)
    }

    /// The bounds of stretch `k`.
    pub fn stretch_bounds(&self, k: usize) -> (f32, f32) {
        let len = self.far - self.start;
        let a = self.start + len * k as f32 / STRETCHES as f32;
        let b = if k + 1 == STRETCHES {
            self.far
        } else {
            self.start + len * (k + 1) as f32 / STRETCHES as f32
        };
        (a, b)
    }
}

/// The sampled flakes: each snow prototype at `ROTATIONS` rotations, uniform over
/// rotations and evenly spread (a 3-D golden-ratio sequence through
/// the fall model's uniform-rotation map, as it draws orientations), as
/// `(flake id 0, prototype, rotation)`; each is weighted by its prototype's share of
/// the simulated flakes ([`FlakeLight::weight`]).
pub fn samples(prototypes: u32) -> Vec<(u32, u32, Quat)> {
    // The 3-D golden ratio (the plastic number's generalisation), phi^3 = phi + 1.
    const PHI: f64 = 1.220_744_084_605_759_5;
    let step = [1.0 / PHI, 1.0 / (PHI * PHI), 1.0 / (PHI * PHI * PHI)];
    let tau = std::f64::consts::TAU;
    (0..prototypes)
        .flat_map(|p| {
            (0..ROTATIONS).map(move |r| {
                let u = step.map(|a| (0.5 + a * r as f64).fract());
                let q = crate::fall::uniform_rotation([u[0], tau * u[1], tau * u[2]]);
                (0, p, q)
            })
        })
        .collect()
}

/// For each view node direction in `dirs`, each sampled flake `(id, prototype,
/// rotation)` seen by `look` at that direction: the per-node lists
/// [`FarMedium::new`] takes, made in parallel over the nodes (each list in the
/// flakes' order, so the same whatever the thread count).
pub fn gather(
    dirs: &[Vec3],
    flakes: &[(u32, u32, Quat)],
    look: impl Fn(Vec3, (u32, u32, Quat)) -> FlakeLight + Sync,
) -> Vec<Vec<FlakeLight>> {
    dirs.par_iter()
        .map(|&d| flakes.iter().map(|&f| look(d, f)).collect())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_puts_k_flakes_in_the_octave_slab() {
        let (n, p, k) = (146.0, 5.9e-4, 2.0);
        let z = start_distance(n, p, k);
        let held = n * p * p * (8.0 * z * z * z - z * z * z) / 3.0;
        assert!((held - k).abs() < 1e-9 * k, "{held}");
        assert!(start_distance(0.0, p, k).is_infinite());
    }

    #[test]
    fn weights_add_up_to_the_range_fade() {
        let light = vec![
            vec![FlakeLight {
                weight: 1.0,
                area_over_gamma: 1e-5,
                direct: Vec3::ONE,
                ambient: Vec3::ZERO,
            }];
            NODES * NODES
        ];
        let m = FarMedium::new((20.0, 0.08, 40.0), 100.0, &light, 0.3);
        for k in 0..=400 {
            let d = 0.08 + k as f32 * 0.1;
            let flakes = m.flake_weight(d) * range_fade(0.08, 40.0, d);
            let sum = flakes + m.weight(d);
            assert!((sum - range_fade(0.08, 40.0, d)).abs() < 1e-6, "{d}");
        }
        assert_eq!(m.flake_weight(19.9), 1.0);
        assert_eq!(m.flake_weight(25.0), 0.0);
        // sigma = gamma n E[a]; W at far: the weight's integral, 1 from the band's
        // end to the far fade, so between those lengths.
        assert!((m.sigma - 0.3 * 100.0 * 1e-5).abs() < 1e-9);
        let w = m.at(40.0);
        assert!(w > 40.0 - 25.0 - 0.1 * 39.92 && w < 40.0 - 20.0, "{w}");
        assert_eq!(m.at(10.0), 0.0);
    }
}
