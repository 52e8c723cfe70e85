//! The three unit meshes every primitive is an instance of: an open cylinder along +y from 0 to 1 with
//! radius 1, a sphere of radius 1 and a cube of side 1, all centred on the origin except the cylinder,
//! whose base is there. Vertices carry a position and an outward unit normal.

use glam::Vec3;

/// One vertex: position and normal, both in the mesh's own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct MeshVertex {
    pub position: Vec3,
    pub normal: Vec3,
}

/// An indexed triangle list.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Mesh {
    pub vertices: Vec<MeshVertex>,
    pub indices: Vec<u32>,
}

impl Mesh {
    /// Appends `other`, shifting its indices, and returns the index range it occupies.
    pub fn append(&mut self, other: &Mesh) -> std::ops::Range<u32> {
        let base = self.vertices.len() as u32;
        let first = self.indices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.indices.extend(other.indices.iter().map(|i| i + base));
        first..self.indices.len() as u32
    }
}

/// Radius 1, axis +y from y = 0 to y = 1, no end caps (spheres close the capsules).
pub(crate) fn unit_cylinder(segments: u32) -> Mesh {
    let mut mesh = Mesh::default();
    for k in 0..=segments {
        let a = std::f32::consts::TAU * k as f32 / segments as f32;
        let n = Vec3::new(a.cos(), 0.0, a.sin());
        for y in [0.0, 1.0] {
            mesh.vertices.push(MeshVertex {
                position: n + Vec3::Y * y,
                normal: n,
            });
        }
    }
    for k in 0..segments {
        let i = 2 * k;
        // Counter-clockwise seen from outside.
        mesh.indices
            .extend_from_slice(&[i, i + 1, i + 2, i + 2, i + 1, i + 3]);
    }
    mesh
}

/// Radius 1 around the origin, as latitude rings.
pub(crate) fn unit_sphere(segments: u32, rings: u32) -> Mesh {
    let mut mesh = Mesh::default();
    for r in 0..=rings {
        let polar = std::f32::consts::PI * r as f32 / rings as f32;
        for k in 0..=segments {
            let a = std::f32::consts::TAU * k as f32 / segments as f32;
            let n = Vec3::new(polar.sin() * a.cos(), polar.cos(), polar.sin() * a.sin());
            mesh.vertices.push(MeshVertex {
                position: n,
                normal: n,
            });
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for k in 0..segments {
            let i = r * row + k;
            mesh.indices
                .extend_from_slice(&[i, i + 1, i + row, i + row, i + 1, i + row + 1]);
        }
    }
    mesh
}

/// Side 1 centred on the origin, flat-shaded (four vertices per face).
pub(crate) fn unit_cube() -> Mesh {
    let mut mesh = Mesh::default();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            // Two tangents with u × v = n, so the corners below wind counter-clockwise around n.
            let mut u = Vec3::ZERO;
            u[(axis + 1) % 3] = 1.0;
            let v = n.cross(u);
            let base = mesh.vertices.len() as u32;
            for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                mesh.vertices.push(MeshVertex {
                    position: 0.5 * (n + su * u + sv * v),
                    normal: n,
                });
            }
            mesh.indices
                .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle's winding must agree with its vertices' normals (front faces are culled-safe).
    fn assert_outward(mesh: &Mesh) {
        for t in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| mesh.vertices[t[k] as usize]);
            let face = (b.position - a.position).cross(c.position - a.position);
            if face.length() < 1e-5 {
                continue; // degenerate triangles at the sphere's poles
            }
            let n = a.normal + b.normal + c.normal;
            assert!(face.dot(n) > 0.0, "{t:?}");
        }
    }

    #[test]
    fn unit_meshes_wind_counter_clockwise_seen_from_outside() {
        assert_outward(&unit_cylinder(16));
        assert_outward(&unit_sphere(16, 8));
        assert_outward(&unit_cube());
        let cube = unit_cube();
        assert_eq!(cube.vertices.len(), 24);
        assert!(
            cube.vertices
                .iter()
                .all(|v| v.position.abs().max_element() == 0.5)
        );
    }
}
