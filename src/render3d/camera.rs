//! An orbit camera around a target point in the ENU world frame (z up).

use glam::{Mat4, Vec3, Vec4};

use super::HandScene;

/// Vertical field of view.
const FOV_Y_RAD: f32 = 35.0 * std::f32::consts::PI / 180.0;
const MIN_DISTANCE_M: f32 = 0.08;
const MAX_DISTANCE_M: f32 = 4.0;
/// Pitch stays short of the poles, where the up vector would be undefined.
const MAX_PITCH_RAD: f32 = 1.45;
/// Radians per pixel dragged.
const ORBIT_RAD_PER_PX: f32 = 0.008;
/// Zoom factor per scroll point: `distance *= exp(-scroll * ZOOM_PER_POINT)`.
const ZOOM_PER_POINT: f32 = 0.0025;

/// Where the eye is: `distance_m` from `target_m`, at azimuth `yaw_rad` (from east, counter-clockwise)
/// and elevation `pitch_rad` above the horizontal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub yaw_rad: f32,
    pub pitch_rad: f32,
    pub distance_m: f32,
    pub target_m: Vec3,
}

impl Camera {
    /// Looks at the scene's centre from above, on the south-west (thumb side of a right hand lying palm
    /// down with its fingers to the north), far enough for the whole scene to fit.
    pub fn default_for(scene: &HandScene) -> Camera {
        let radius = scene.radius_m().max(0.05);
        Camera {
            yaw_rad: -2.45,
            pitch_rad: 0.62,
            distance_m: (radius / (0.5 * FOV_Y_RAD).sin()).clamp(MIN_DISTANCE_M, MAX_DISTANCE_M),
            target_m: scene.centre_m(),
        }
    }

    /// Turns the camera around its target: horizontal drag changes the azimuth, vertical the elevation.
    pub fn orbit(&mut self, dx_px: f32, dy_px: f32) {
        if !(dx_px.is_finite() && dy_px.is_finite()) {
            return;
        }
        self.yaw_rad = (self.yaw_rad - dx_px * ORBIT_RAD_PER_PX).rem_euclid(std::f32::consts::TAU);
        self.pitch_rad =
            (self.pitch_rad + dy_px * ORBIT_RAD_PER_PX).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
    }

    /// Moves closer for positive `scroll` (points), farther for negative; the distance is clamped.
    pub fn zoom(&mut self, scroll: f32) {
        if !scroll.is_finite() {
            return;
        }
        self.distance_m = (self.distance_m * (-scroll * ZOOM_PER_POINT).exp())
            .clamp(MIN_DISTANCE_M, MAX_DISTANCE_M);
    }

    /// Unit vector from the target towards the eye.
    pub fn back(&self) -> Vec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self
            .pitch_rad
            .clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD)
            .sin_cos();
        Vec3::new(cp * cy, cp * sy, sp)
    }

    /// Eye position (m, world).
    pub fn eye_m(&self) -> Vec3 {
        self.target_m + self.distance_m.max(MIN_DISTANCE_M) * self.back()
    }

    /// Clip from world, for wgpu's clip space (depth 0..1), `aspect` = width / height.
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let d = self.distance_m.max(MIN_DISTANCE_M);
        let aspect = if aspect.is_finite() && aspect > 1e-3 {
            aspect
        } else {
            1.0
        };
        perspective(FOV_Y_RAD, aspect, 0.02 * d, 20.0 * d) * look_at(self.eye_m(), self.target_m)
    }

    /// Direction towards the light (world): from above, in front of and a little right of the eye, so
    /// the lit side always faces the viewer.
    pub fn light_dir(&self) -> Vec3 {
        let back = self.back();
        let right = Vec3::Z.cross(back).normalize_or(Vec3::X);
        (0.8 * back + 1.0 * Vec3::Z + 0.35 * right).normalize()
    }
}

/// Right-handed perspective projection onto wgpu's clip space (depth 0 at `near`, 1 at `far`).
fn perspective(fov_y_rad: f32, aspect: f32, near: f32, far: f32) -> Mat4 {
    let f = 1.0 / (0.5 * fov_y_rad).tan();
    Mat4::from_cols(
        Vec4::new(f / aspect, 0.0, 0.0, 0.0),
        Vec4::new(0.0, f, 0.0, 0.0),
        Vec4::new(0.0, 0.0, far / (near - far), -1.0),
        Vec4::new(0.0, 0.0, near * far / (near - far), 0.0),
    )
}

/// View from world: the eye at the origin looking down −z, world z up on screen.
fn look_at(eye: Vec3, target: Vec3) -> Mat4 {
    let forward = (target - eye).normalize_or(Vec3::NEG_Z);
    let side = forward.cross(Vec3::Z).normalize_or(Vec3::X);
    let up = side.cross(forward);
    Mat4::from_cols(
        Vec4::new(side.x, up.x, -forward.x, 0.0),
        Vec4::new(side.y, up.y, -forward.y, 0.0),
        Vec4::new(side.z, up.z, -forward.z, 0.0),
        Vec4::new(-side.dot(eye), -up.dot(eye), forward.dot(eye), 1.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera {
            yaw_rad: 0.3,
            pitch_rad: 0.5,
            distance_m: 0.5,
            target_m: Vec3::new(0.1, 0.2, 0.9),
        }
    }

    #[test]
    fn the_target_projects_to_the_centre_and_orbit_and_zoom_clamp() {
        let c = cam();
        let p = c.view_proj(4.0 / 3.0).project_point3(c.target_m);
        assert!(
            p.x.abs() < 1e-5 && p.y.abs() < 1e-5 && p.z > 0.0 && p.z < 1.0,
            "{p}"
        );
        let mut c = cam();
        c.orbit(0.0, 1e6);
        assert_eq!(c.pitch_rad, MAX_PITCH_RAD);
        c.zoom(1e6);
        assert_eq!(c.distance_m, MIN_DISTANCE_M);
        c.zoom(-1e6);
        assert_eq!(c.distance_m, MAX_DISTANCE_M);
        c.orbit(f32::NAN, 0.0);
        assert!(c.yaw_rad.is_finite());
        // World up stays up on screen.
        let c = cam();
        let vp = c.view_proj(1.0);
        let above = vp.project_point3(c.target_m + Vec3::Z * 0.01);
        assert!(above.y > 0.0);
    }
}
