//! Fall paths: every flake's `world_from_flake` transform as a pure function of
//! (seed, flake id, time).
//!
//! This module owns how flakes move: their terminal fall speed, the steady wind, the
//! shared gusts, each flake's lateral sway and its tumble, and the box of world space
//! that flakes live in and wrap around ([`Region`]). Nothing here keeps state or steps
//! in time: [`FallModel::position`] and [`FallModel::rotation`] are closed-form in `t`,
//! so any frame can be evaluated alone and identically (docs/architecture.md, "Determinism").
//! Random numbers come from `math::rng(seed, Stream::Fall, [id])` per flake and
//! `math::rng(seed, Stream::Gust, [])` for the gusts that all flakes share.
//!
//! # Units
//!
//! World space is in metres with `y` up; flake space is in millimetres with the flake
//! centred on its origin; time is in seconds; speeds are in m/s; `tumble_deg_per_s` is
//! in degrees per second in the file and radians per second inside [`FallPath`].
//!
//! # Motion
//!
//! The unwrapped centre of flake `i` at time `t` is
//!
//! ```text
//! p_i(t) = p_i(0) + (wind - y * v_i * speed_scale) t + G(t + tau_i) - G(tau_i)
//!        + sway * (sin(w_i t + psi_i) - sin(psi_i)) d_i
//! ```
//!
//! - `v_i` is the flake's terminal velocity ([`terminal_velocity`]).
//! - `G` is the analytic integral of the gust velocity: per horizontal axis (x and z)
//!   a sum of [`GUSTS_PER_AXIS`] sinusoids `a_k sin(w_k s + phi_k)`, with amplitudes
//!   summing to `gust`, periods spread over `gust_period * 2^[-1, 1]` and seeded
//!   phases. All flakes share the sinusoids; flake `i` sees them shifted in time by
//!   `tau_i` (within ±10% of `gust_period`), so neighbouring flakes do not move as one
//!   rigid sheet.
//! - The sway is a lateral oscillation of amplitude `sway` along a seeded horizontal
//!   direction `d_i`, with period `sway_period * [0.8, 1.25)` and a seeded phase.
//!
//! Everything is computed in f64 and only then wrapped into the [`Region`] and rounded
//! to f32. Since the displacement of a flake does not depend on where it starts and
//! starts are uniform in the box, wrapped positions stay uniform in the box at every
//! time (a translation of the torus keeps the uniform density).
//!
//! The orientation is a uniform random rotation (Shoemake 1992, "Uniform random
//! rotations", Graphics Gems III) times a rotation about a uniform random flake-space
//! tumble axis by `rate * t`, with `rate = tumble_deg_per_s * [0.5, 1.5)`.
//!
//! # Terminal velocity
//!
//! See [`terminal_velocity`]: Locatelli & Hobbs (1974) for aggregates; for single
//! crystals the Heymsfield & Westbrook (2010) drag law fed with published mass and
//! area laws (Nakaya & Terada 1935 for plane dendrites, Mitchell 1996 for plates).
//!
//! # Configuration
//!
//! Reads the `[fall]` table through [`FallDesc`] (validated by `config`); the values
//! shown are the defaults:
//!
//! ```toml
//! [fall]
//! wind = [0.3, 0.0, 0.1]  # steady wind, m/s, world axes (y up)
//! gust = 0.3              # horizontal gust amplitude, m/s
//! gust_period = 4.0       # typical gust period, s
//! sway = 0.01             # lateral sway amplitude of each flake, m
//! sway_period = 1.5       # sway period, s
//! tumble_deg_per_s = 30.0 # tumble rate, degrees per second
//! speed_scale = 1.0       # multiplier on the terminal-velocity law
//! ```

use std::f64::consts::{PI, TAU};

use glam::{Affine3A, DVec3, Mat3, Quat, Vec3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use crate::config::{CameraDesc, CrystalKind, FallDesc};
use crate::math::{rng, Stream};

/// Sinusoids per horizontal axis that make up the shared gusts.
pub const GUSTS_PER_AXIS: usize = 3;

/// Air density (kg/m^3) at -10 °C and 1000 hPa, used by the single-crystal law.
const AIR_DENSITY: f64 = 1.32;
/// Dynamic viscosity of air (Pa s) at -10 °C.
const AIR_VISCOSITY: f64 = 1.67e-5;
/// Gravitational acceleration, m/s^2.
const GRAVITY: f64 = 9.81;
/// Projected area of a plane dendrite over its circumscribed disk (our assumption:
/// six arms with side branches cover roughly a third of the disk).
const DENDRITE_AREA_RATIO: f64 = 0.3;

/// Terminal fall speed in m/s of a flake of this kind whose largest dimension is
/// `size_mm` millimetres, in still air near the ground. Returns 0 for a size that is
/// not a positive finite number.
///
/// - [`CrystalKind::Aggregate`]: Locatelli & Hobbs (1974), "Fall speeds and masses of
///   solid precipitation particles", J. Geophys. Res. 79(15), 2185–2197, Table 1,
///   aggregates of unrimed radiating assemblages of dendrites (or dendrites):
///   `v = 0.8 D^0.16` (m/s, D in mm; fitted over 2–10 mm). This gives 0.8 m/s at 1 mm
///   and 1.29 m/s at 20 mm.
/// - [`CrystalKind::Dendrite`] and [`CrystalKind::Plate`]: the fall-speed relation of
///   Heymsfield & Westbrook (2010), "Advances in the estimation of ice particle fall
///   speeds using laboratory and field measurements", J. Atmos. Sci. 67, 2469–2482:
///   modified Best number `X* = 8 rho_a m g / (pi eta^2 A_r^0.5)`, Reynolds number
///   `Re = (d0^2 / 4) ((1 + 4 X*^0.5 / (d0^2 C0^0.5))^0.5 - 1)^2` with `d0 = 8.0`,
///   `C0 = 0.35`, and `v = eta Re / (rho_a D)`; air at -10 °C and 1000 hPa
///   (`rho_a = 1.32 kg/m^3`, `eta = 1.67e-5 Pa s`). `A_r` is the projected area over
///   that of the circumscribed disk. The mass `m` and `A_r` of each kind come from:
///   - dendrite: Nakaya & Terada (1935), "Simultaneous observations of the mass,
///     falling velocity and form of individual snow crystals", J. Fac. Sci. Hokkaido
///     Imp. Univ. Ser. II 1, 191–200, plane dendrites `m = 3.8e-3 D^2` (mg, D in mm),
///     with `A_r = 0.3` (our assumption). This gives 0.21 m/s at 1 mm, 0.28 at 2 mm,
///     0.37 at 5 mm, close to the nearly size-independent 0.3 m/s that Nakaya and
///     Terada measured for plane dendrites.
///   - plate: Mitchell (1996), "Use of mass- and area-dimensional power laws for
///     determining precipitation particle terminal velocities", J. Atmos. Sci. 53,
///     1710–1723, Table 1, crystals with sector-like branches (P1b, 40 µm–2 mm):
///     `m = 0.00142 D^2.02` (g, D in cm), `A = 0.55 D^1.97` (cm^2). Mitchell's law for
///     solid hexagonal plates (`m = 0.00739 D^2.45`) makes plates of a few millimetres
///     90 µm thick and faster than aggregates; large natural plates are thin and
///     often sectored, so the sectored law is used at every size. This gives
///     0.37 m/s at 1 mm, 0.49 at 2 mm, 0.63 at 5 mm.
///
/// Every branch increases with size. Above the fitted ranges the laws are
/// extrapolated.
pub fn terminal_velocity(kind: CrystalKind, size_mm: f32) -> f32 {
    if !(size_mm.is_finite() && size_mm > 0.0) {
        return 0.0;
    }
    let d_mm = f64::from(size_mm);
    let v = match kind {
        // A placed mesh does not fall by itself; give it the aggregate law should a
        // caller ask.
        CrystalKind::Aggregate | CrystalKind::Mesh => 0.8 * d_mm.powf(0.16),
        CrystalKind::Dendrite => {
            let mass_kg = 3.8e-3 * d_mm * d_mm * 1e-6;
            heymsfield_westbrook(mass_kg, d_mm * 1e-3, DENDRITE_AREA_RATIO)
        }
        CrystalKind::Plate => {
            let d_cm = d_mm * 0.1;
            let mass_kg = 0.00142 * d_cm.powf(2.02) * 1e-3;
            let area_cm2 = 0.55 * d_cm.powf(1.97);
            let area_ratio = area_cm2 / (0.25 * PI * d_cm * d_cm);
            heymsfield_westbrook(mass_kg, d_mm * 1e-3, area_ratio)
        }
    };
    v as f32
}

/// Heymsfield & Westbrook (2010) terminal velocity (m/s) of a particle of mass
/// `mass_kg`, maximum dimension `d_m` metres and area ratio `area_ratio`.
fn heymsfield_westbrook(mass_kg: f64, d_m: f64, area_ratio: f64) -> f64 {
    const DELTA0: f64 = 8.0;
    const C0: f64 = 0.35;
    let best = 8.0 * AIR_DENSITY * mass_kg * GRAVITY
        / (PI * area_ratio.sqrt() * AIR_VISCOSITY * AIR_VISCOSITY);
    let c1 = 4.0 / (DELTA0 * DELTA0 * C0.sqrt());
    let bracket = (1.0 + c1 * best.sqrt()).sqrt() - 1.0;
    let reynolds = 0.25 * DELTA0 * DELTA0 * bracket * bracket;
    AIR_VISCOSITY * reynolds / (AIR_DENSITY * d_m)
}

/// An oriented box in world space (metres) that flakes live in and wrap around.
///
/// A point's local coordinates are `axes^T (p - center)`; the box is
/// `|local| <= half` on each axis. `axes` has orthonormal columns but need not be a
/// rotation: [`Region::around_view`] gives (right, up, forward), a left-handed frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// World position of the box's centre, f64 so that it keeps its place relative
    /// to the camera anywhere in the world.
    pub center: DVec3,
    pub axes: Mat3,
    pub half: Vec3,
}

impl Region {
    /// The box aligned with the camera (axes: right, up, forward) that bounds the view
    /// frustum from `near` to `far` for this aspect ratio (width/height), grown by
    /// `margin` metres on every side.
    ///
    /// Inputs are expected validated; an aspect ratio that is not positive and finite
    /// counts as 1, a negative or non-finite margin as 0, and the field of view is
    /// clamped to [1e-3, 179] degrees so the box is always finite.
    pub fn around_view(camera: &CameraDesc, aspect: f32, margin: f32) -> Region {
        // Step 1: the camera frame.
        let (forward, right, up) = crate::camera::frame(camera);

        // Step 2: the frustum's extent at the far plane, plus the margin.
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let margin = if margin.is_finite() {
            margin.max(0.0)
        } else {
            0.0
        };
        let fov_deg = if camera.fov_deg.is_finite() {
            camera.fov_deg.clamp(1e-3, 179.0)
        } else {
            60.0
        };
        let near = camera.near.min(camera.far).max(0.0);
        let far = camera.near.max(camera.far).max(near);
        let tan_half = (0.5 * fov_deg).to_radians().tan();
        let half_y = far * tan_half;
        let half_x = half_y * aspect;
        let half_z = 0.5 * (far - near);

        Region {
            center: camera.position.as_dvec3() + forward.as_dvec3() * (0.5 * (near + far)) as f64,
            axes: Mat3::from_cols(right, up, forward),
            half: Vec3::new(half_x, half_y, half_z) + Vec3::splat(margin),
        }
    }

    pub fn volume(&self) -> f32 {
        8.0 * self.half.x * self.half.y * self.half.z
    }

    /// Wraps a world point into the box (each local coordinate taken modulo the box
    /// size); f64 in, so large unwrapped coordinates keep precision. The result is
    /// inside the box up to the f32 rounding of world coordinates (see
    /// [`Region::contains`]). An axis of zero or non-finite size maps to its centre.
    pub fn wrap(&self, p: DVec3) -> Vec3 {
        self.wrap_relative(p, DVec3::ZERO)
    }

    /// [`Region::wrap`], returned relative to `origin` (the camera, for rendering):
    /// the subtraction happens in f64, so a scene far from the world origin keeps
    /// the precision of one at it.
    pub fn wrap_relative(&self, p: DVec3, origin: DVec3) -> Vec3 {
        let local = self.axes.as_dmat3().transpose() * (p - self.center);
        self.wrap_local(local, origin)
    }

    /// [`Region::wrap_relative`] of the point at box-local coordinates `local`.
    pub fn wrap_local(&self, local: DVec3, origin: DVec3) -> Vec3 {
        let axes = self.axes.as_dmat3();
        let center = self.center;
        let half = self.half.as_dvec3();
        let mut wrapped = DVec3::ZERO;
        for a in 0..3 {
            let size = 2.0 * half[a];
            if !(size.is_finite() && size > 0.0 && local[a].is_finite()) {
                continue;
            }
            let u = local[a] + half[a];
            let u = (u - size * (u / size).floor()).clamp(0.0, size);
            wrapped[a] = u - half[a];
        }
        ((center - origin) + axes * wrapped).as_vec3()
    }

    /// Whether `p` is in the box, allowing for the f32 rounding of world coordinates
    /// (a few units in the last place of the box's largest coordinate).
    pub fn contains(&self, p: Vec3) -> bool {
        let axes = self.axes.as_dmat3();
        let center = self.center;
        let half = self.half.as_dvec3();
        let local = axes.transpose() * (p.as_dvec3() - center);
        let scale = center.abs().max_element() + half.max_element();
        let tol = 4.0 * f64::from(f32::EPSILON) * scale;
        local.abs().cmple(half + DVec3::splat(tol)).all()
    }
}

/// Per-flake constants derived from (seed, id): start position (uniform in the
/// region), initial orientation (uniform random rotation), tumble axis and rate, sway
/// phase, period and direction, gust time offset.
#[derive(Debug, Clone, Copy)]
pub struct FallPath {
    /// The flake id it was made for.
    pub id: u32,
    /// World position (metres) at t = 0, uniform in the region.
    pub start: DVec3,
    /// Steady velocity (m/s): wind plus the scaled terminal velocity downwards.
    pub drift: DVec3,
    /// The draws of the orientation at t = 0 ([`FallPath::orientation`]): kept as
    /// drawn, so that placing a flake that turns out not to be in view costs no
    /// trigonometry.
    orientation_draws: [f64; 3],
    /// The draws of the tumble axis ([`FallPath::tumble_axis`]).
    tumble_draws: [f64; 2],
    /// Tumble rate, radians per second.
    pub tumble_rate: f64,
    /// Unit horizontal direction of the sway.
    pub sway_dir: DVec3,
    /// Sway angular frequency, radians per second.
    pub sway_omega: f64,
    /// Sway phase, radians.
    pub sway_phase: f64,
    /// Time offset (seconds) at which this flake sees the shared gusts.
    pub gust_offset: f64,
}

impl FallPath {
    /// Orientation at t = 0 (flake space to world), uniform over rotations.
    pub fn orientation(&self) -> Quat {
        uniform_rotation(self.orientation_draws)
    }

    /// Unit tumble axis in flake space, uniform over directions.
    pub fn tumble_axis(&self) -> Vec3 {
        uniform_direction(self.tumble_draws)
    }
}

/// One sinusoid `amplitude * sin(omega * t + phase)` of the gust velocity (m/s).
#[derive(Debug, Clone, Copy)]
struct Gust {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

/// The fall of every flake of one scene: the fall settings, the master seed, the
/// region flakes wrap around and the gusts they share.
#[derive(Debug, Clone)]
pub struct FallModel {
    desc: FallDesc,
    seed: u64,
    region: Region,
    /// Gust sinusoids along world x (index 0) and z (index 1).
    gusts: [[Gust; GUSTS_PER_AXIS]; 2],
}

impl FallModel {
    pub fn new(desc: &FallDesc, seed: u64, region: Region) -> Self {
        let mut r = rng(seed, Stream::Gust, &[]);
        let gust_period = f64::from(positive_or(desc.gust_period, 1.0));
        let gust = f64::from(finite_or(desc.gust, 0.0));
        let gusts = [0, 1].map(|_| {
            let weights: [f64; GUSTS_PER_AXIS] = std::array::from_fn(|_| r.random_range(0.5..1.0));
            let total: f64 = weights.iter().sum();
            weights.map(|w| {
                let period = gust_period * r.random_range(-1.0f64..1.0).exp2();
                Gust {
                    amplitude: gust * w / total,
                    omega: TAU / period,
                    phase: r.random_range(0.0..TAU),
                }
            })
        });
        FallModel {
            desc: desc.clone(),
            seed,
            region,
            gusts,
        }
    }

    pub fn region(&self) -> &Region {
        &self.region
    }

    /// `speed` is the flake's terminal velocity (m/s) before speed_scale.
    pub fn path(&self, id: u32, speed: f32) -> FallPath {
        let mut r = rng(self.seed, Stream::Fall, &[u64::from(id)]);
        let d = &self.desc;

        // Step 1: start, uniform in the region.
        let start = self.draw_start(&mut r);

        // Step 2: steady drift.
        let drift = self.drift(speed);

        // Step 3: orientation and tumble (drawn now, turned into a rotation and an
        // axis when asked).
        let orientation_draws = [
            r.random(),
            r.random_range(0.0..TAU),
            r.random_range(0.0..TAU),
        ];
        let tumble_draws = [r.random_range(-1.0..1.0), r.random_range(0.0..TAU)];
        let tumble_rate =
            f64::from(finite_or(d.tumble_deg_per_s, 0.0)).to_radians() * r.random_range(0.5..1.5);

        // Step 4: sway and gust offset.
        let sway_period = f64::from(positive_or(d.sway_period, 1.0)) * r.random_range(0.8..1.25);
        let sway_phase = r.random_range(0.0..TAU);
        let theta: f64 = r.random_range(0.0..TAU);
        let gust_offset = f64::from(positive_or(d.gust_period, 1.0)) * r.random_range(-0.1..0.1);

        FallPath {
            id,
            start,
            drift,
            orientation_draws,
            tumble_draws,
            tumble_rate,
            sway_dir: DVec3::new(theta.cos(), 0.0, theta.sin()),
            sway_omega: TAU / sway_period,
            sway_phase,
            gust_offset,
        }
    }

    /// Flake `id`'s start ([`FallPath::start`]) alone, without the rest of its path.
    pub fn start(&self, id: u32) -> DVec3 {
        self.draw_start(&mut rng(self.seed, Stream::Fall, &[u64::from(id)]))
    }

    /// The first draws of a flake's stream: its start, uniform in the region.
    fn draw_start(&self, r: &mut Pcg64Mcg) -> DVec3 {
        let local = DVec3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        ) * self.region.half.as_dvec3();
        self.region.center + self.region.axes.as_dmat3() * local
    }

    /// Wrapped world position of the flake centre at time t (seconds).
    pub fn position(&self, path: &FallPath, t: f64) -> Vec3 {
        self.position_relative(path, t, DVec3::ZERO)
    }

    /// [`FallModel::position`] relative to `origin` (the camera), subtracted in f64.
    ///
    /// Until the steady drift has carried the flake [`REDUCE_BEYOND`] metres this is
    /// the unwrapped position wrapped into the region. Beyond, `drift t` alone would
    /// have lost the precision of the flake's place in the box (at t = 1e16 s a
    /// metre-per-second drift is known to about a metre, and the wrapped positions of
    /// every flake collapse onto the box's faces), so each of its box-local
    /// coordinates `v t` is first reduced modulo the box's size exactly: `v t` is split
    /// into its f64 product and the product's rounding error (a fused multiply-add),
    /// the product reduced by the exact f64 remainder. The wrapped position is then a
    /// function of (seed, id, t) as exact as at small times, uniform in the box.
    pub fn position_relative(&self, path: &FallPath, t: f64, origin: DVec3) -> Vec3 {
        let drifted = path.drift.length() * t.abs();
        if drifted.is_nan() || drifted <= REDUCE_BEYOND {
            return self
                .region
                .wrap_relative(self.position_unwrapped(path, t), origin);
        }
        let r = &self.region;
        let to_local = r.axes.as_dmat3().transpose();
        let tau = path.gust_offset;
        let gust = self.gust_integral(t + tau) - self.gust_integral(tau);
        let sway_amplitude = f64::from(finite_or(self.desc.sway, 0.0));
        let sway = sway_amplitude
            * ((path.sway_omega * t + path.sway_phase).sin() - path.sway_phase.sin());
        let offset = path.start + gust + path.sway_dir * sway;
        let mut local = to_local * (offset - r.center);
        let drift = to_local * path.drift;
        for a in 0..3 {
            local[a] += reduced_product(drift[a], t, 2.0 * f64::from(r.half[a]));
        }
        r.wrap_local(local, origin)
    }

    /// Unwrapped position (for tests of continuity).
    pub fn position_unwrapped(&self, path: &FallPath, t: f64) -> DVec3 {
        let tau = path.gust_offset;
        let gust = self.gust_integral(t + tau) - self.gust_integral(tau);
        let sway_amplitude = f64::from(finite_or(self.desc.sway, 0.0));
        let sway = sway_amplitude
            * ((path.sway_omega * t + path.sway_phase).sin() - path.sway_phase.sin());
        path.start + path.drift * t + gust + path.sway_dir * sway
    }

    /// The part of [`FallModel::position_unwrapped`] that every flake of one drift
    /// shares at time `t`: `drift t + G(t) - G(0)`, `G` the gusts' antiderivative.
    /// A flake's own displacement from its start differs from it by at most
    /// [`FallModel::shared_deviation`] (its gust offset and its sway).
    pub fn shared_displacement(&self, drift: DVec3, t: f64) -> DVec3 {
        drift * t + self.gust_integral(t) - self.gust_integral(0.0)
    }

    /// A bound (metres) on how far a flake's displacement departs from
    /// [`FallModel::shared_displacement`] of its drift: the gusts seen up to a tenth of
    /// their period early or late (`|G(t + tau) - G(t)| + |G(tau) - G(0)|`, each at
    /// most `|tau|` times the gusts' peak speed, `sqrt 2` times the larger axis's sum
    /// of amplitudes) and the sway (at most twice its amplitude), on each axis of any
    /// frame. Infinite when a setting is not finite.
    pub fn shared_deviation(&self) -> f64 {
        let tau = 0.1 * f64::from(positive_or(self.desc.gust_period, 1.0));
        let axis = |a: usize| -> f64 { self.gusts[a].iter().map(|g| g.amplitude.abs()).sum() };
        let peak = std::f64::consts::SQRT_2 * axis(0).max(axis(1));
        let sway = 2.0 * f64::from(finite_or(self.desc.sway, 0.0)).abs();
        let bound = 2.0 * tau * peak + sway;
        if bound.is_finite() {
            bound
        } else {
            f64::INFINITY
        }
    }

    /// A bound (m/s) on the speed of a flake of steady `drift`: the drift, the
    /// gusts' peak on both axes and the fastest sway.
    pub fn speed_bound(&self, drift: DVec3) -> f64 {
        let axis = |a: usize| -> f64 { self.gusts[a].iter().map(|g| g.amplitude.abs()).sum() };
        let sway = f64::from(finite_or(self.desc.sway, 0.0)).abs() * TAU
            / (0.8 * f64::from(positive_or(self.desc.sway_period, 1.0)));
        let bound = drift.length() + axis(0) + axis(1) + sway;
        if bound.is_finite() {
            bound
        } else {
            f64::INFINITY
        }
    }

    /// A bound (m/s^2) on any flake's acceleration: the gusts' (amplitude times
    /// angular frequency, both axes) and the fastest sway's (amplitude times the
    /// square of its angular frequency). Over an interval of `T` seconds a path
    /// departs from its chord by at most this times `T^2 / 8`.
    pub fn acceleration_bound(&self) -> f64 {
        let gusts: f64 = self
            .gusts
            .iter()
            .flatten()
            .map(|g| (g.amplitude * g.omega).abs())
            .sum();
        let omega = TAU / (0.8 * f64::from(positive_or(self.desc.sway_period, 1.0)));
        let sway = f64::from(finite_or(self.desc.sway, 0.0)).abs() * omega * omega;
        let bound = gusts + sway;
        if bound.is_finite() {
            bound
        } else {
            f64::INFINITY
        }
    }

    /// The steady drift (m/s) of a flake of terminal velocity `speed` (before
    /// `speed_scale`): the wind plus its fall.
    pub fn drift(&self, speed: f32) -> DVec3 {
        let d = &self.desc;
        let speed = f64::from(finite_or(speed, 0.0)) * f64::from(finite_or(d.speed_scale, 1.0));
        let wind = if d.wind.is_finite() {
            d.wind.as_dvec3()
        } else {
            DVec3::ZERO
        };
        wind - DVec3::Y * speed
    }

    /// Velocity (m/s) of the flake centre at time t: the time derivative of
    /// [`FallModel::position_unwrapped`].
    pub fn velocity(&self, path: &FallPath, t: f64) -> DVec3 {
        let s = t + path.gust_offset;
        let [gx, gz] = self.gusts.map(|axis| {
            axis.iter()
                .map(|g| g.amplitude * (g.omega * s + g.phase).sin())
                .sum::<f64>()
        });
        let sway_amplitude = f64::from(finite_or(self.desc.sway, 0.0));
        let sway = sway_amplitude * path.sway_omega * (path.sway_omega * t + path.sway_phase).cos();
        path.drift + DVec3::new(gx, 0.0, gz) + path.sway_dir * sway
    }

    /// Flake-to-world rotation at time t; always a unit quaternion.
    pub fn rotation(&self, path: &FallPath, t: f64) -> Quat {
        // The tumble angle is reduced modulo 4 pi in f64 (the period of the quaternion,
        // not only of the rotation) so that late times keep full f32 precision.
        let angle = (path.tumble_rate * t).rem_euclid(2.0 * TAU);
        let angle = if angle.is_finite() { angle as f32 } else { 0.0 };
        (path.orientation() * Quat::from_axis_angle(path.tumble_axis(), angle)).normalize()
    }

    /// Maps flake space (MILLIMETRES, flake centred on origin) to world (metres): scale
    /// 0.001, rotation, translation to position().
    pub fn world_from_flake(&self, path: &FallPath, t: f64) -> Affine3A {
        Affine3A::from_scale_rotation_translation(
            Vec3::splat(1e-3),
            self.rotation(path, t),
            self.position(path, t),
        )
    }

    /// Antiderivative of the gust velocity at time s (metres; horizontal).
    fn gust_integral(&self, s: f64) -> DVec3 {
        let [x, z] = self.gusts.map(|axis| {
            axis.iter()
                .map(|g| -g.amplitude / g.omega * (g.omega * s + g.phase).cos())
                .sum::<f64>()
        });
        DVec3::new(x, 0.0, z)
    }
}

/// Displacement (metres) past which [`FallModel::position_relative`] reduces the
/// drift modulo the region: below it the f64 product `drift t` is exact to 1.5e-8 m.
pub const REDUCE_BEYOND: f64 = (1u64 << 26) as f64;

/// `v t` modulo `size` (any sign), as exactly as f64 holds `v` and `t`: the product's
/// exact remainder plus its rounding error. `v t` itself where `size` is not a
/// positive finite number (an axis that does not wrap) or the product is not finite.
fn reduced_product(v: f64, t: f64, size: f64) -> f64 {
    let p = v * t;
    if !(size.is_finite() && size > 0.0 && p.is_finite()) {
        return p;
    }
    let e = v.mul_add(t, -p);
    p % size + e
}

/// `x` if it is finite, else `fallback`.
fn finite_or(x: f32, fallback: f32) -> f32 {
    if x.is_finite() {
        x
    } else {
        fallback
    }
}

/// `x` if it is positive and finite, else `fallback`.
fn positive_or(x: f32, fallback: f32) -> f32 {
    if x.is_finite() && x > 0.0 {
        x
    } else {
        fallback
    }
}

/// A uniform random rotation (Shoemake 1992, Graphics Gems III).
pub(crate) fn uniform_rotation([u1, a, b]: [f64; 3]) -> Quat {
    let (s1, s2) = ((1.0 - u1).sqrt(), u1.sqrt());
    Quat::from_xyzw(
        (s1 * a.sin()) as f32,
        (s1 * a.cos()) as f32,
        (s2 * b.sin()) as f32,
        (s2 * b.cos()) as f32,
    )
    .normalize()
}

/// A uniform random unit vector, from `z` uniform in [-1, 1) and `phi` in [0, 2 pi).
fn uniform_direction([z, phi]: [f64; 2]) -> Vec3 {
    let s = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32).normalize_or(Vec3::Z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc() -> FallDesc {
        FallDesc {
            wind: Vec3::new(0.7, 0.05, -0.3),
            gust: 0.5,
            gust_period: 4.0,
            sway: 0.04,
            sway_period: 1.5,
            tumble_deg_per_s: 45.0,
            speed_scale: 1.2,
        }
    }

    fn camera() -> CameraDesc {
        CameraDesc {
            position: Vec3::new(1.0, 1.6, 5.0),
            target: Vec3::new(0.0, 1.0, 0.0),
            up: Vec3::Y,
            fov_deg: 50.0,
            near: 0.2,
            far: 12.0,
            shutter: 0.0,
            aperture_f: 0.0,
            focal_length_mm: 50.0,
            focus_distance: 1.0,
        }
    }

    fn model(seed: u64) -> FallModel {
        FallModel::new(
            &desc(),
            seed,
            Region::around_view(&camera(), 16.0 / 9.0, 0.1),
        )
    }

    /// An upper bound on the flake's speed: steady drift plus every gust and sway
    /// amplitude at once.
    fn speed_bound(m: &FallModel, p: &FallPath) -> f64 {
        let [gx, gz] = m
            .gusts
            .map(|axis| axis.iter().map(|g| g.amplitude.abs()).sum::<f64>());
        p.drift.length() + gx.hypot(gz) + f64::from(m.desc.sway.abs()) * p.sway_omega
    }

    /// Angle (radians) of the rotation taking `a` to `b`, accurate for small angles.
    fn angle(a: Quat, b: Quat) -> f32 {
        let q = a.inverse() * b;
        2.0 * q.xyz().length().atan2(q.w.abs())
    }

    #[test]
    fn same_key_same_transform_other_seed_other_transform() {
        let (a, b, c) = (model(11), model(11), model(12));
        for id in [0u32, 1, 77, u32::MAX] {
            for t in [0.0, 0.04, 3.7, 1e5] {
                let pa = a.path(id, 0.9);
                let ta = a.world_from_flake(&pa, t).to_cols_array();
                let tb = b.world_from_flake(&b.path(id, 0.9), t).to_cols_array();
                let tc = c.world_from_flake(&c.path(id, 0.9), t).to_cols_array();
                assert!(ta.iter().zip(&tb).all(|(x, y)| x.to_bits() == y.to_bits()));
                assert_ne!(ta, tc, "seed must change flake {id} at t = {t}");
                // Evaluating other flakes or times in between changes nothing.
                let _ = a.world_from_flake(&a.path(id.wrapping_add(1), 0.5), t + 1.0);
                let again = a.world_from_flake(&pa, t).to_cols_array();
                assert!(ta
                    .iter()
                    .zip(&again)
                    .all(|(x, y)| x.to_bits() == y.to_bits()));
            }
        }
        assert_ne!(a.path(1, 0.9).start, a.path(2, 0.9).start);
    }

    #[test]
    fn motion_is_continuous_in_time() {
        let m = model(3);
        let dt = 1e-3;
        for id in 0..200u32 {
            let speed = 0.3 + 0.005 * id as f32;
            let p = m.path(id, speed);
            let v_max = speed_bound(&m, &p);
            for &t in &[0.0, 0.5, 17.25, 999.9, 1e5] {
                let step =
                    (m.position_unwrapped(&p, t + dt) - m.position_unwrapped(&p, t)).length();
                assert!(
                    step <= v_max * dt + 1e-9,
                    "id {id} t {t}: {step} > {}",
                    v_max * dt
                );
                let turn = angle(m.rotation(&p, t), m.rotation(&p, t + dt));
                let limit = p.tumble_rate * dt;
                assert!(
                    f64::from(turn) <= limit + 2e-5,
                    "id {id} t {t}: {turn} > {limit}"
                );
            }
        }
    }

    #[test]
    fn velocity_is_the_derivative_of_position() {
        let m = model(5);
        let h = 1e-4;
        for id in 0..50u32 {
            let p = m.path(id, 1.0);
            for &t in &[0.0, 2.3, 640.0] {
                let fd =
                    (m.position_unwrapped(&p, t + h) - m.position_unwrapped(&p, t - h)) / (2.0 * h);
                let v = m.velocity(&p, t);
                assert!((fd - v).length() < 1e-6, "id {id} t {t}: {fd} vs {v}");
                assert!(v.length() <= speed_bound(&m, &p) + 1e-12);
            }
        }
    }

    #[test]
    fn without_gusts_and_sway_the_flake_drifts_in_a_line() {
        let d = FallDesc {
            gust: 0.0,
            sway: 0.0,
            ..desc()
        };
        let m = FallModel::new(&d, 9, Region::around_view(&camera(), 1.5, 0.0));
        let p = m.path(4, 1.0);
        let t = 12.5;
        let moved = m.position_unwrapped(&p, t) - m.position_unwrapped(&p, 0.0);
        let expected = d.wind.as_dvec3() - DVec3::Y * (1.0 * f64::from(d.speed_scale));
        assert!((moved - expected * t).length() < 1e-9);
    }

    #[test]
    fn flakes_do_not_move_as_one_rigid_sheet() {
        let m = model(8);
        let (a, b) = (m.path(1, 1.0), m.path(2, 1.0));
        let rel = |t: f64| m.position_unwrapped(&a, t) - m.position_unwrapped(&b, t);
        let spread = (0..40)
            .map(|k| (rel(k as f64) - rel(0.0)).length())
            .fold(0.0, f64::max);
        assert!(spread > 1e-3, "relative position must change: {spread}");
    }

    #[test]
    fn rotations_are_unit_quaternions() {
        let m = model(21);
        for id in 0..100u32 {
            let p = m.path(id, 0.8);
            for &t in &[0.0, 0.3, 7.0, 1e5, 1e7] {
                let q = m.rotation(&p, t);
                assert!(q.is_finite() && (q.length() - 1.0).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn wrapped_positions_stay_in_the_region() {
        let m = model(2);
        for id in 0..500u32 {
            let p = m.path(id, 0.4 + 0.002 * id as f32);
            for k in 0..40 {
                let t = k as f64 * 2.7;
                let x = m.position(&p, t);
                assert!(m.region().contains(x), "id {id} t {t}: {x}");
            }
        }
    }

    #[test]
    fn wrap_is_periodic_and_keeps_inside_points() {
        let region = Region::around_view(&camera(), 1.5, 0.3);
        let inside =
            region.center.as_vec3() + region.axes * (region.half * Vec3::new(0.3, -0.8, 0.5));
        let w = region.wrap(inside.as_dvec3());
        assert!((w - inside).length() < 1e-5);
        let size = (region.half * 2.0).as_dvec3();
        let axes = region.axes.as_dmat3();
        for k in [-3.0, -1.0, 1.0, 1e4] {
            let shifted = inside.as_dvec3() + axes * (size * DVec3::new(k, -k, 2.0 * k));
            // f32 axes are orthonormal to about 1e-7, so the error grows with the shift.
            let tol = 1e-4 + 1e-6 * (shifted - inside.as_dvec3()).length() as f32;
            assert!((region.wrap(shifted) - inside).length() < tol, "k {k}");
        }
    }

    /// Pearson's chi-square of counts against a uniform expectation.
    fn chi_square(counts: &[u32]) -> f64 {
        let n: u32 = counts.iter().sum();
        let e = f64::from(n) / counts.len() as f64;
        counts.iter().map(|&c| (f64::from(c) - e).powi(2) / e).sum()
    }

    #[test]
    fn wrapping_keeps_the_density_uniform() {
        let m = model(13);
        let region = *m.region();
        let axes = region.axes.as_dmat3();
        let paths: Vec<FallPath> = (0..16_000u32)
            .map(|id| {
                m.path(
                    id,
                    terminal_velocity(CrystalKind::Aggregate, 1.0 + (id % 9) as f32),
                )
            })
            .collect();
        for t in [0.0, 100.0] {
            let mut octants = [0u32; 8];
            let mut cells = [0u32; 64];
            for p in &paths {
                let x = m.position(p, t).as_dvec3();
                let u = (axes.transpose() * (x - region.center)) / region.half.as_dvec3();
                let bin = |c: f64, n: usize| (((c + 1.0) * 0.5 * n as f64) as usize).min(n - 1);
                octants[bin(u.x, 2) + 2 * bin(u.y, 2) + 4 * bin(u.z, 2)] += 1;
                cells[bin(u.x, 4) + 4 * bin(u.y, 4) + 16 * bin(u.z, 4)] += 1;
            }
            // 99.9% points of chi-square: 24.3 for 7 degrees of freedom, 103.4 for 63.
            let (c8, c64) = (chi_square(&octants), chi_square(&cells));
            assert!(c8 < 24.3, "t {t}: octants {octants:?}, chi2 {c8}");
            assert!(c64 < 103.4, "t {t}: 64 cells chi2 {c64}");
        }
    }

    #[test]
    fn terminal_velocities_follow_the_laws() {
        // Locatelli & Hobbs: 0.8 D^0.16 exactly, in 0.5..1.5 m/s for 1..20 mm.
        for d in [1.0f32, 2.0, 5.0, 10.0, 20.0] {
            let v = terminal_velocity(CrystalKind::Aggregate, d);
            assert!((v - 0.8 * d.powf(0.16)).abs() < 1e-6);
            assert!((0.5..=1.5).contains(&v), "aggregate {d} mm: {v}");
        }
        let table = [
            (CrystalKind::Dendrite, 1.0, 0.15, 0.3),
            (CrystalKind::Dendrite, 5.0, 0.25, 0.5),
            (CrystalKind::Plate, 1.0, 0.25, 0.5),
            (CrystalKind::Plate, 2.0, 0.35, 0.65),
            (CrystalKind::Plate, 5.0, 0.45, 0.8),
        ];
        for (kind, d, lo, hi) in table {
            let v = terminal_velocity(kind, d);
            assert!((lo..=hi).contains(&v), "{kind:?} {d} mm: {v}");
        }
        for kind in [
            CrystalKind::Dendrite,
            CrystalKind::Plate,
            CrystalKind::Aggregate,
        ] {
            let mut last = 0.0;
            for i in 1..=500 {
                let v = terminal_velocity(kind, 0.05 * i as f32);
                assert!(v.is_finite() && v > last, "{kind:?} not increasing at {i}");
                last = v;
            }
            for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
                assert_eq!(terminal_velocity(kind, bad), 0.0);
            }
        }
        // Single crystals fall slower than aggregates of the same size.
        for d in [1.0, 3.0, 8.0] {
            let agg = terminal_velocity(CrystalKind::Aggregate, d);
            assert!(terminal_velocity(CrystalKind::Dendrite, d) < agg);
            assert!(terminal_velocity(CrystalKind::Plate, d) < agg);
        }
    }

    #[test]
    fn around_view_bounds_the_frustum() {
        let cam = camera();
        let aspect = 16.0 / 9.0;
        let margin = 0.25;
        let region = Region::around_view(&cam, aspect, margin);

        // Axes: orthonormal, forward along the view.
        let a = region.axes;
        let view = (cam.target - cam.position).normalize();
        assert!((a.z_axis - view).length() < 1e-6);
        assert!((a.transpose() * a - Mat3::IDENTITY).abs_diff_eq(Mat3::ZERO, 1e-6));
        assert!(a.y_axis.dot(Vec3::Y) > 0.0 && a.x_axis.dot(Vec3::Y).abs() < 1e-6);

        // Points inside the frustum, near to far, corners included.
        let tan_half = (0.5 * cam.fov_deg).to_radians().tan();
        let mut r = rng(1, Stream::Fall, &[999]);
        let mut samples: Vec<(f32, f32, f32)> = (0..5000)
            .map(|_| {
                (
                    r.random_range(-1.0..=1.0),
                    r.random_range(-1.0..=1.0),
                    r.random_range(cam.near..=cam.far),
                )
            })
            .collect();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                samples.push((sx, sy, cam.near));
                samples.push((sx, sy, cam.far));
            }
        }
        for (sx, sy, d) in samples {
            let p = cam.position
                + a.z_axis * d
                + a.x_axis * (sx * d * tan_half * aspect)
                + a.y_axis * (sy * d * tan_half);
            assert!(region.contains(p), "({sx}, {sy}, {d}) outside");
        }
        // Points beyond the margin are not inside.
        assert!(!region.contains(cam.position - view * (margin + 0.5)));
        assert!(!region.contains(cam.position + view * (cam.far + margin + 0.5)));

        // Volume: the box around the frustum, no bigger than it must be.
        let hy = cam.far * tan_half;
        let expected =
            8.0 * (hy * aspect + margin) * (hy + margin) * (0.5 * (cam.far - cam.near) + margin);
        assert!((region.volume() - expected).abs() < 1e-3 * expected);
        let frustum =
            4.0 * aspect * tan_half * tan_half * (cam.far.powi(3) - cam.near.powi(3)) / 3.0;
        assert!(region.volume() > frustum && region.volume() < 4.0 * frustum);

        // Degenerate inputs give a finite box, not a panic.
        let odd = Region::around_view(&cam, f32::NAN, -1.0);
        assert!(odd.half.is_finite() && odd.volume() > 0.0);
    }

    #[test]
    fn late_times_and_far_regions_stay_inside_and_finite() {
        let region = Region {
            center: DVec3::new(1e6, 250.0, -1e6),
            axes: Region::around_view(&camera(), 1.0, 0.0).axes,
            half: Vec3::new(6.0, 4.0, 5.0),
        };
        let m = FallModel::new(&desc(), 77, region);
        for id in 0..300u32 {
            let p = m.path(
                id,
                terminal_velocity(CrystalKind::Dendrite, 2.0 + (id % 5) as f32),
            );
            for t in [0.0, 1e3, 1e5, 1e5 + 1.0 / 24.0] {
                let x = m.position(&p, t);
                let w = m.world_from_flake(&p, t);
                assert!(x.is_finite() && w.is_finite(), "id {id} t {t}");
                assert!(m.region().contains(x), "id {id} t {t}: {x}");
            }
        }
    }
}
