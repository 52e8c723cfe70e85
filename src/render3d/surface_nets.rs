//! Surface nets: meshes the zero set of a signed distance sampled on a regular grid, one vertex per
//! grid cell the surface crosses (the mean of its edges' crossings) and one quad per grid edge with a
//! sign change, joining the four cells around it, wound counter-clockwise seen from outside. It knows
//! nothing of hands: the distance comes from the caller.

use glam::DVec3;
use rayon::prelude::*;

/// A cube's corners as (x, y, z) offsets, and its twelve edges as pairs of corners.
const CORNERS: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
    [1, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [0, 1, 1],
    [1, 1, 1],
];
const EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [2, 3],
    [4, 5],
    [6, 7],
    [0, 2],
    [1, 3],
    [4, 6],
    [5, 7],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

/// The sampling grid: its first point, its points per axis and its spacing (m).
struct Grid {
    origin: DVec3,
    n: [usize; 3],
    cell_m: f64,
}

impl Grid {
    fn at(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.origin + DVec3::new(i as f64, j as f64, k as f64) * self.cell_m
    }

    fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n[1] + j) * self.n[0] + i
    }

    fn cells(&self) -> [usize; 3] {
        [self.n[0] - 1, self.n[1] - 1, self.n[2] - 1]
    }

    fn cell_idx(&self, i: usize, j: usize, k: usize) -> usize {
        let cells = self.cells();
        (k * cells[1] + j) * cells[0] + i
    }

    /// The distance at every grid point, one z slice per task.
    fn sample(&self, distance: &(impl Fn(DVec3) -> f64 + Sync)) -> Vec<f64> {
        let n = self.n;
        let mut values = vec![0.0f64; n[0] * n[1] * n[2]];
        values
            .par_chunks_mut(n[0] * n[1])
            .enumerate()
            .for_each(|(k, slice)| {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        slice[j * n[0] + i] = distance(self.at(i, j, k));
                    }
                }
            });
        values
    }

    /// One vertex per cell the surface crosses; each cell's vertex index (`u32::MAX`: none).
    fn cell_vertices(&self, values: &[f64]) -> (Vec<u32>, Vec<DVec3>) {
        let cells = self.cells();
        let mut cell_vertex = vec![u32::MAX; cells[0] * cells[1] * cells[2]];
        let mut positions = Vec::new();
        for k in 0..cells[2] {
            for j in 0..cells[1] {
                for i in 0..cells[0] {
                    let v = CORNERS.map(|[a, b, c]| values[self.idx(i + a, j + b, k + c)]);
                    let inside = v.iter().filter(|&&x| x < 0.0).count();
                    if inside == 0 || inside == 8 {
                        continue;
                    }
                    cell_vertex[self.cell_idx(i, j, k)] = positions.len() as u32;
                    positions.push(self.at(i, j, k) + mean_crossing(&v) * self.cell_m);
                }
            }
        }
        (cell_vertex, positions)
    }

    /// Two triangles per grid edge with a sign change, from the four cells around it.
    fn quads(&self, values: &[f64], cell_vertex: &[u32], positions: &[DVec3]) -> Vec<u32> {
        let n = self.n;
        let mut indices = Vec::new();
        // Edges along axis `a` from grid point (i, j, k); the four cells around it lie in the other
        // two axes.
        for axis in 0..3 {
            for k in 1..n[2] - 1 {
                for j in 1..n[1] - 1 {
                    for i in 1..n[0] - 1 {
                        let Some(quad) = self.quad_at([i, j, k], axis, values, cell_vertex) else {
                            continue;
                        };
                        split_quad(quad, positions, &mut indices);
                    }
                }
            }
        }
        indices
    }

    /// The quad across the grid edge from `p` along `axis`, wound to face outside, if the surface
    /// crosses the edge and all four cells have a vertex.
    fn quad_at(
        &self,
        p: [usize; 3],
        axis: usize,
        values: &[f64],
        cell_vertex: &[u32],
    ) -> Option<[u32; 4]> {
        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
        let mut q = p;
        q[axis] += 1;
        if q[axis] >= self.n[axis] {
            return None;
        }
        let a = values[self.idx(p[0], p[1], p[2])];
        let b = values[self.idx(q[0], q[1], q[2])];
        if (a < 0.0) == (b < 0.0) {
            return None;
        }
        // Cells (p − e_u − e_w), (p − e_w), (p), (p − e_u): counter-clockwise around +axis.
        let cell = |du: usize, dw: usize| {
            let mut c = p;
            c[u] -= du;
            c[w] -= dw;
            cell_vertex[self.cell_idx(c[0], c[1], c[2])]
        };
        let quad = [cell(1, 1), cell(0, 1), cell(0, 0), cell(1, 0)];
        if quad.contains(&u32::MAX) {
            return None;
        }
        // Inside at p: the surface faces +axis; otherwise −axis (reverse the winding).
        Some(if a < 0.0 {
            quad
        } else {
            [quad[0], quad[3], quad[2], quad[1]]
        })
    }
}

/// The mean of a cell's edge crossings, in cell units from its first corner.
fn mean_crossing(v: &[f64; 8]) -> DVec3 {
    let mut sum = DVec3::ZERO;
    let mut count = 0.0;
    for [e0, e1] in EDGES {
        let (a, b) = (v[e0], v[e1]);
        if (a < 0.0) != (b < 0.0) {
            let t = a / (a - b);
            let pa = DVec3::from(CORNERS[e0].map(|x| x as f64));
            let pb = DVec3::from(CORNERS[e1].map(|x| x as f64));
            sum += pa.lerp(pb, t);
            count += 1.0;
        }
    }
    sum / count
}

/// A quad as two triangles, split along its shorter diagonal.
fn split_quad(quad: [u32; 4], positions: &[DVec3], indices: &mut Vec<u32>) {
    let pos = |v: u32| positions[v as usize];
    let d02 = (pos(quad[0]) - pos(quad[2])).length_squared();
    let d13 = (pos(quad[1]) - pos(quad[3])).length_squared();
    if d02 <= d13 {
        indices.extend_from_slice(&[quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]);
    } else {
        indices.extend_from_slice(&[quad[0], quad[1], quad[3], quad[1], quad[2], quad[3]]);
    }
}

/// Meshes the zero set of `distance` within the box `lo`..`hi` (with a margin of two cells) on a
/// grid of `cell_m`: vertex positions and triangle indices.
pub(super) fn mesh(
    distance: impl Fn(DVec3) -> f64 + Sync,
    lo: DVec3,
    hi: DVec3,
    cell_m: f64,
) -> (Vec<DVec3>, Vec<u32>) {
    let margin = DVec3::splat(2.0 * cell_m);
    let origin = lo - margin;
    let size = hi + margin - origin;
    let grid = Grid {
        origin,
        n: [
            (size.x / cell_m).ceil() as usize + 1,
            (size.y / cell_m).ceil() as usize + 1,
            (size.z / cell_m).ceil() as usize + 1,
        ],
        cell_m,
    };
    let values = grid.sample(&distance);
    let (cell_vertex, positions) = grid.cell_vertices(&values);
    let indices = grid.quads(&values, &cell_vertex, &positions);
    (positions, indices)
}
