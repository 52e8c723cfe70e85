//! TEMPORARY stub of the 3D hand view API (replaced by the real renderer from branch render3d).
use crate::kinematics::HandReconstruction;

#[derive(Clone, Debug)]
pub struct HandScene {
    centre: glam::Vec3,
}

impl HandScene {
    pub fn from_reconstruction(r: &HandReconstruction) -> HandScene {
        HandScene {
            centre: r.positions.wrist_m.as_vec3(),
        }
    }
    pub fn centre_m(&self) -> glam::Vec3 {
        self.centre
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub yaw_rad: f32,
    pub pitch_rad: f32,
    pub distance_m: f32,
    pub target_m: glam::Vec3,
}

impl Camera {
    pub fn default_for(scene: &HandScene) -> Camera {
        Camera {
            yaw_rad: 0.0,
            pitch_rad: 0.5,
            distance_m: 0.5,
            target_m: scene.centre_m(),
        }
    }
}

pub fn install(_render_state: &egui_wgpu::RenderState) {}

pub fn hand_view(
    ui: &mut egui::Ui,
    size: egui::Vec2,
    _scene: HandScene,
    _camera: &mut Camera,
) -> egui::Response {
    ui.allocate_response(size, egui::Sense::drag())
}
