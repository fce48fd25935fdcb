//! The pinhole camera: primary rays and the pixel footprint that picks a flake's level
//! of detail.
//!
//! Rendering happens in camera-relative world space: the camera sits at the origin and
//! every flake position is taken relative to it, so a scene placed at 1e6 m keeps the
//! precision of one placed at the origin.
//!
//! With `camera.aperture_f > 0` the camera is a thin lens (docs/method.md §18): a
//! ray of pixel `p` leaves a point of the lens disc of radius `R = focal_length / (2
//! aperture_f)` (in the plane of `right` and `up` through the eye) toward the point
//! where the pinhole ray of `p` crosses the plane in focus, `focus_distance` along
//! the view. A point at depth `z` is then blurred over a disc of world radius
//! `R |z - f| / f` about the pinhole ray, whose diameter in pixels is the thin lens's
//! circle of confusion `A |z - f| / (z f) * height / (2 tan(fov / 2))` (`A = 2R`,
//! with `fov_deg` the field of view when in focus).
//!
//! TOML read (via `config`): `[camera] position, target, up, fov_deg, aperture_f,
//! focal_length_mm, focus_distance`, `[output] width, height`.

use glam::{DVec3, Vec3};

use crate::config::{CameraDesc, OutputDesc};
use crate::math::Ray;

#[derive(Debug, Clone)]
pub struct Camera {
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub width: u32,
    pub height: u32,
    /// `tan(fov / 2)` of the vertical field of view.
    pub tan_half: f32,
    /// The thin lens's aperture radius, metres (0: the pinhole).
    pub lens_radius: f32,
    /// The distance in focus along `forward`, metres.
    pub focus: f32,
}

/// The camera's unit frame `(forward, right, up)`: `forward` along `target -
/// position`, `right = normalize(forward x up)`, `up = right x forward`. Computed in
/// f64 from the config's f32 values, so that any `up` the config allows (1e-23 or
/// 3e38 long) and a target a denormal away from the position give the same frame as
/// unit vectors would; the f32 result is the f64 frame rounded. A degenerate input
/// (refused by the config) falls back to looking along +z with y up.
pub fn frame(desc: &CameraDesc) -> (Vec3, Vec3, Vec3) {
    let forward = (desc.target.as_dvec3() - desc.position.as_dvec3())
        .try_normalize()
        .unwrap_or(DVec3::Z);
    let up = desc.up.as_dvec3().try_normalize().unwrap_or(DVec3::Y);
    let right = forward
        .cross(up)
        .try_normalize()
        .unwrap_or_else(|| crate::math::basis(forward.as_vec3()).0.as_dvec3());
    let up = right.cross(forward);
    (forward.as_vec3(), right.as_vec3(), up.as_vec3())
}

impl Camera {
    pub fn new(desc: &CameraDesc, output: &OutputDesc) -> Camera {
        let (forward, right, up) = frame(desc);
        Camera {
            forward,
            right,
            up,
            width: output.width,
            height: output.height,
            tan_half: (desc.fov_deg.to_radians() * 0.5).tan(),
            lens_radius: if desc.aperture_f > 0.0 {
                0.5e-3 * desc.focal_length_mm / desc.aperture_f
            } else {
                0.0
            },
            focus: desc.focus_distance,
        }
    }

    /// The ray of `pinhole` (a primary ray, [`Camera::ray`]) from the point `lens`
    /// of the unit disc (scaled to the aperture): toward where the pinhole ray
    /// meets the plane in focus. The pinhole ray itself without a lens or at the
    /// disc's centre.
    pub fn lens_ray(&self, pinhole: Ray, lens: glam::Vec2) -> Ray {
        if self.lens_radius <= 0.0 || lens == glam::Vec2::ZERO {
            return pinhole;
        }
        let focus = pinhole.dir * (self.focus / pinhole.dir.dot(self.forward));
        let origin = (self.right * lens.x + self.up * lens.y) * self.lens_radius;
        Ray::new(origin, (focus - origin).normalize())
    }

    /// World radius (metres) at depth `z` (along `forward`) of the disc that a
    /// pixel's lens rays cover about its pinhole ray: `R |z - f| / f`.
    pub fn blur_radius(&self, z: f32) -> f32 {
        self.lens_radius * (z - self.focus).abs() / self.focus
    }

    /// [`Camera::blur_radius`] at the depth of camera-relative point `p` (0 behind
    /// the camera's plane counts as depth 0; 0 everywhere without a lens).
    pub fn blur_radius_at(&self, p: Vec3) -> f32 {
        self.blur_radius(p.dot(self.forward).max(0.0))
    }

    /// The circle of confusion's diameter in pixels of a point at depth `z`.
    pub fn coc_px(&self, z: f32) -> f32 {
        if self.lens_radius <= 0.0 {
            return 0.0;
        }
        2.0 * self.blur_radius(z) / self.footprint(z.max(1e-9))
    }

    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }

    /// The primary ray through image point `(x, y)` in pixels (`(0, 0)` the top-left
    /// corner, pixel centres at half-integers); unit direction, origin at the camera.
    pub fn ray(&self, x: f32, y: f32) -> Ray {
        let sx = (2.0 * x / self.width as f32 - 1.0) * self.tan_half * self.aspect();
        let sy = (1.0 - 2.0 * y / self.height as f32) * self.tan_half;
        Ray::new(
            Vec3::ZERO,
            (self.forward + self.right * sx + self.up * sy).normalize(),
        )
    }

    /// Edge of one pixel at `distance` metres, in metres.
    pub fn footprint(&self, distance: f32) -> f32 {
        distance * 2.0 * self.tan_half / self.height as f32
    }

    /// Vertical position in the frame of a direction, 0 at the top, 1 at the bottom.
    pub fn screen_v(&self, dir: Vec3) -> f32 {
        let z = dir.dot(self.forward).max(1e-6);
        (0.5 - 0.5 * dir.dot(self.up) / (z * self.tan_half)).clamp(0.0, 1.0)
    }

    /// The image position (pixels, `(0, 0)` the top-left corner) of a camera-relative
    /// point in front of the camera; the inverse of [`Camera::ray`].
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let z = p.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let sx = p.dot(self.right) / (z * self.tan_half * self.aspect());
        let sy = p.dot(self.up) / (z * self.tan_half);
        Some((
            (sx + 1.0) * 0.5 * self.width as f32,
            (1.0 - sy) * 0.5 * self.height as f32,
        ))
    }

    /// The pixels `(x0, y0, x1, y1)` (half-open, clamped to the image) that a
    /// camera-relative box covers, widened by `margin` pixels; `None` if any corner
    /// is behind the camera or the box is outside the image.
    pub fn window(&self, b: &crate::math::Bounds, margin: u32) -> Option<(u32, u32, u32, u32)> {
        let (mut lo, mut hi) = (
            glam::Vec2::splat(f32::INFINITY),
            glam::Vec2::splat(f32::NEG_INFINITY),
        );
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { b.min.x } else { b.max.x },
                if i & 2 == 0 { b.min.y } else { b.max.y },
                if i & 4 == 0 { b.min.z } else { b.max.z },
            );
            let (x, y) = self.project(c)?;
            lo = lo.min(glam::Vec2::new(x, y));
            hi = hi.max(glam::Vec2::new(x, y));
        }
        let m = margin as f32;
        let clamp = |v: f32, n: u32| v.clamp(0.0, n as f32) as u32;
        let (x0, y0) = (
            clamp((lo.x - m).floor(), self.width),
            clamp((lo.y - m).floor(), self.height),
        );
        let (x1, y1) = (
            clamp((hi.x + m).ceil(), self.width),
            clamp((hi.y + m).ceil(), self.height),
        );
        (x0 < x1 && y0 < y1).then_some((x0, y0, x1, y1))
    }

    /// Whether a sphere (camera-relative centre, radius) can be seen.
    pub fn sees_sphere(&self, center: Vec3, radius: f32) -> bool {
        let z = center.dot(self.forward);
        if z < -radius {
            return false;
        }
        let x = center.dot(self.right);
        let y = center.dot(self.up);
        let th = self.tan_half;
        let tw = th * self.aspect();
        // Distance to each side plane of the frustum (planes through the origin).
        let side = |a: f32, t: f32| (a.abs() - t * z) / (1.0 + t * t).sqrt();
        side(x, tw) <= radius && side(y, th) <= radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default output at `width x height`.
    fn output(width: u32, height: u32) -> OutputDesc {
        let mut o = crate::config::parse("", std::path::Path::new("t.toml"))
            .expect("the empty file is valid")
            .output;
        o.width = width;
        o.height = height;
        o
    }

    #[test]
    fn project_inverts_ray() {
        let cam = super::Camera::new(
            &crate::config::CameraDesc {
                position: glam::Vec3::ZERO,
                target: glam::Vec3::new(0.3, 0.1, 1.0),
                up: glam::Vec3::Y,
                fov_deg: 30.0,
                near: 0.01,
                far: 10.0,
                shutter: 0.0,
                aperture_f: 0.0,
                focal_length_mm: 50.0,
                focus_distance: 1.0,
            },
            &output(64, 48),
        );
        for (x, y) in [(0.5f32, 0.5f32), (10.25, 40.0), (63.5, 1.0)] {
            let r = cam.ray(x, y);
            let (px, py) = cam.project(r.dir * 3.0).unwrap();
            assert!(
                (px - x).abs() < 1e-3 && (py - y).abs() < 1e-3,
                "{x} {y} -> {px} {py}"
            );
        }
        assert!(cam.project(-cam.forward).is_none());
    }

    fn cam() -> Camera {
        Camera::new(
            &CameraDesc {
                position: Vec3::new(3.0, 1.0, 2.0),
                target: Vec3::new(3.0, 1.0, 5.0),
                up: Vec3::Y,
                fov_deg: 90.0,
                near: 0.1,
                far: 10.0,
                shutter: 0.0,
                aperture_f: 0.0,
                focal_length_mm: 50.0,
                focus_distance: 1.0,
            },
            &output(200, 100),
        )
    }

    #[test]
    fn centre_ray_looks_at_the_target_and_corners_span_the_fov() {
        let c = cam();
        let r = c.ray(100.0, 50.0);
        assert!((r.dir - Vec3::Z).length() < 1e-6);
        let top = c.ray(100.0, 0.0).dir;
        assert!((top.y / top.z - 1.0).abs() < 1e-5, "90 degree vertical fov");
        let left = c.ray(0.0, 50.0).dir;
        assert!(
            (left.x / left.z - 2.0).abs() < 1e-5,
            "aspect 2, x to the right is +x"
        );
        assert!((c.footprint(1.0) - 0.02).abs() < 1e-6);
    }

    #[test]
    fn frustum_test_keeps_visible_spheres() {
        let c = cam();
        assert!(c.sees_sphere(Vec3::new(0.0, 0.0, 5.0), 0.01));
        assert!(!c.sees_sphere(Vec3::new(0.0, 0.0, -5.0), 0.01));
        assert!(!c.sees_sphere(Vec3::new(0.0, 6.0, 5.0), 0.01));
        assert!(c.sees_sphere(Vec3::new(0.0, 5.005, 5.0), 0.01));
    }
}
