//! An orbit camera around a target point in the ENU world frame (z up).

use glam::{Mat4, Vec3, Vec4};
use handmocap_core::anatomy::Side;

use super::HandScene;

/// The preset views, named from where the clinician looks at the hand.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub enum ViewPreset {
    /// The back of the hand.
    Dorsal,
    /// The palm.
    Palmar,
    /// From the thumb side.
    Radial,
    /// From the little-finger side.
    Ulnar,
    /// From above the back of the hand and the thumb side (the default).
    #[default]
    ThreeQuarter,
}

impl ViewPreset {
    pub const ALL: [ViewPreset; 5] = [
        ViewPreset::Dorsal,
        ViewPreset::Palmar,
        ViewPreset::Radial,
        ViewPreset::Ulnar,
        ViewPreset::ThreeQuarter,
    ];

    pub fn words(self) -> &'static str {
        match self {
            ViewPreset::Dorsal => "Dorsal",
            ViewPreset::Palmar => "Palmar",
            ViewPreset::Radial => "Radial",
            ViewPreset::Ulnar => "Ulnar",
            ViewPreset::ThreeQuarter => "Three-quarter",
        }
    }

    /// The name on the command line (`--view`).
    pub fn name(self) -> &'static str {
        match self {
            ViewPreset::Dorsal => "dorsal",
            ViewPreset::Palmar => "palmar",
            ViewPreset::Radial => "radial",
            ViewPreset::Ulnar => "ulnar",
            ViewPreset::ThreeQuarter => "three-quarter",
        }
    }

    /// Direction from the hand towards the eye in the hand's ISB frame (x volar, y proximal,
    /// z = x × y, which is radial on a right hand and ulnar on a left one).
    fn eye_in_hand(self, side: Side) -> Vec3 {
        let radial = match side {
            Side::Right => Vec3::Z,
            Side::Left => Vec3::NEG_Z,
        };
        match self {
            ViewPreset::Dorsal => Vec3::NEG_X,
            ViewPreset::Palmar => Vec3::X,
            ViewPreset::Radial => radial,
            ViewPreset::Ulnar => -radial,
            ViewPreset::ThreeQuarter => {
                (-0.78 * Vec3::X + 0.55 * radial + 0.3 * Vec3::Y).normalize()
            }
        }
    }
}

/// Fraction of the view's half-width and half-height that framing fills at most.
const FRAME_FILL: f32 = 0.86;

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
    /// The three-quarter view of the scene's hand, framed for a 4:3 view.
    pub fn default_for(scene: &HandScene) -> Camera {
        Camera::framed(scene, ViewPreset::ThreeQuarter, 4.0 / 3.0)
    }

    /// The preset view of the scene's hand, framed so that the hand (not the forearm) fills the view
    /// of `aspect` (width / height) up to a small margin.
    pub fn framed(scene: &HandScene, preset: ViewPreset, aspect: f32) -> Camera {
        let q = scene.world_from_hand();
        let mut eye = (q * preset.eye_in_hand(scene.side())).normalize_or(Vec3::Z);
        // Near the vertical the azimuth decides what is up on screen: put the eye on the proximal
        // side so the fingers point up.
        let horizontal = eye.truncate().length();
        let proximal = (q * Vec3::Y).truncate();
        let yaw_rad = if horizontal < 0.3 && proximal.length() > 1e-3 {
            proximal.y.atan2(proximal.x)
        } else {
            eye.y.atan2(eye.x)
        };
        eye.z = eye.z.clamp(-1.0, 1.0);
        let mut camera = Camera {
            yaw_rad,
            pitch_rad: eye.z.asin().clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD),
            distance_m: 0.4,
            target_m: scene.centre_m(),
        };
        camera.fit(scene, aspect);
        camera
    }

    /// Keeps the direction and moves target and distance so the scene's frame points fill the view.
    pub fn fit(&mut self, scene: &HandScene, aspect: f32) {
        let pts = scene.frame_points();
        if pts.is_empty() {
            return;
        }
        let aspect = if aspect.is_finite() && aspect > 1e-3 {
            aspect
        } else {
            1.0
        };
        let back = self.back();
        let side = (-back).cross(Vec3::Z).normalize_or(Vec3::X);
        let up = side.cross(-back);
        let tan_y = (0.5 * FOV_Y_RAD).tan() * FRAME_FILL;
        let tan_x = tan_y * aspect;
        let lo = pts
            .iter()
            .fold(Vec3::INFINITY, |m, (p, r)| m.min(*p - Vec3::splat(*r)));
        let hi = pts
            .iter()
            .fold(Vec3::NEG_INFINITY, |m, (p, r)| m.max(*p + Vec3::splat(*r)));
        self.target_m = 0.5 * (lo + hi);
        let local = |target: Vec3, p: Vec3| {
            let rel = p - target;
            (rel.dot(side), rel.dot(up), rel.dot(back))
        };
        // Nearest distance at which every point (with its radius) is inside the filled part.
        let distance = |target: Vec3| {
            pts.iter().fold(MIN_DISTANCE_M, |d, (p, r)| {
                let (x, y, z) = local(target, *p);
                d.max(z + (x.abs() + r) / tan_x)
                    .max(z + (y.abs() + r) / tan_y)
            })
        };
        for _ in 0..4 {
            let d = distance(self.target_m);
            let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
            for (p, r) in pts {
                let (x, y, z) = local(self.target_m, *p);
                let depth = (d - z).max(1e-3);
                x_lo = x_lo.min((x - r) / depth);
                x_hi = x_hi.max((x + r) / depth);
                y_lo = y_lo.min((y - r) / depth);
                y_hi = y_hi.max((y + r) / depth);
            }
            // Centre the projected extent: move the target across the view by its offset.
            self.target_m += (side * (0.5 * (x_lo + x_hi)) + up * (0.5 * (y_lo + y_hi))) * d;
        }
        self.distance_m = distance(self.target_m).clamp(MIN_DISTANCE_M, MAX_DISTANCE_M);
    }

    /// Moves the target across the view: `dx_px`, `dy_px` dragged in a view `height_px` tall.
    pub fn pan(&mut self, dx_px: f32, dy_px: f32, height_px: f32) {
        if !(dx_px.is_finite() && dy_px.is_finite() && height_px > 1.0) {
            return;
        }
        let back = self.back();
        let side = (-back).cross(Vec3::Z).normalize_or(Vec3::X);
        let up = side.cross(-back);
        let m_per_px = 2.0 * self.distance_m * (0.5 * FOV_Y_RAD).tan() / height_px;
        self.target_m += (-side * dx_px + up * dy_px) * m_per_px;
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

    /// Directions towards the key light and the fill light (world). The key comes from above, in front
    /// of and left of the eye, so the lit side faces the viewer and the form shows; the fill from the
    /// other side and lower.
    pub fn lights(&self) -> (Vec3, Vec3) {
        let back = self.back();
        let right = Vec3::Z.cross(back).normalize_or(Vec3::X);
        let key = (0.75 * back + 0.9 * Vec3::Z - 0.45 * right).normalize();
        let fill = (0.6 * back - 0.1 * Vec3::Z + 0.8 * right).normalize();
        (key, fill)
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
