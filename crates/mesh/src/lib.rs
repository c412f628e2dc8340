//! Triangle meshes: OBJ in and out, exact distances through a BVH, the
//! generalised winding number for the sign, marching cubes and squares, and
//! shape metrics.
//!
//! The sign of a mesh's distance field comes from the generalised winding
//! number `w(q) = Σ Ω_t(q) / 4π` (Jacobson et al. 2013), evaluated
//! hierarchically as Barill et al. 2018 do: a BVH node far from the query
//! contributes through its dipole `N·(c − q) / (4π |c − q|³)`, with `N` the sum
//! of its area-weighted normals and `c` their area centroid. `w` is 1 inside a
//! closed mesh and degrades gracefully on meshes with holes, so "inside" is `w > ½`.
//!
//! ```
//! use idrag_mesh::{Mesh, MeshDistance};
//! // A unit tetrahedron-like closed mesh: the signed distance is negative inside.
//! let m = Mesh::new(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
//!     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
//! )
//! .unwrap();
//! let sdf = MeshDistance::new(&m);
//! assert!(sdf.signed_distance([0.1, 0.1, 0.1]) < 0.0);
//! assert!(sdf.signed_distance([1.0, 1.0, 1.0]) > 0.0);
//! ```

mod adaptive;
mod bvh;
mod carry;
mod marching;
mod metrics;
mod obj;
mod zero_set;

pub use adaptive::{
    AdaptiveOptions, AdaptiveStats, Bound, BoundSource, MeshProgress, marching_cubes_adaptive,
    marching_cubes_traced, marching_squares_adaptive,
};
pub use bvh::{Bvh, Closest, MeshDistance};
pub use carry::{CarriedMesh, Sensitivities};
pub use marching::{Grid, MarchingSquaresOutput, icosphere, marching_cubes, marching_squares};
pub use metrics::{
    ChamferReport, Contours, Sampling, SurfaceSamples, chamfer, contour_metrics, iou_from_inside,
    normal_consistency, sample_surface, uniform_points,
};
pub use obj::{LoadReport, Normalisation};
pub use zero_set::{
    MeshOptions, Meshed, Meshing, ZeroSet, mesh_surface, mesh_zero_set, sample_grid, sample_square,
};

use std::path::PathBuf;

/// What can go wrong with a mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("cannot read `{path}`: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write `{path}`: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("`{path}` is not a readable OBJ file: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("`{path}`: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("invalid mesh: {0}")]
    Geometry(String),
}

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
    /// Per-vertex normals, when known.
    pub normals: Option<Vec<[f32; 3]>>,
}

impl Mesh {
    /// A mesh from vertices and faces; indices and coordinates are checked.
    pub fn new(vertices: Vec<[f32; 3]>, faces: Vec<[u32; 3]>) -> Result<Mesh, MeshError> {
        if let Some(i) = vertices
            .iter()
            .position(|v| v.iter().any(|c| !c.is_finite()))
        {
            return Err(MeshError::Geometry(format!(
                "vertex {i} has a non-finite coordinate"
            )));
        }
        let n = vertices.len() as u32;
        if let Some(f) = faces.iter().position(|f| f.iter().any(|&i| i >= n)) {
            return Err(MeshError::Geometry(format!(
                "face {f} refers to a vertex past the {n} vertices"
            )));
        }
        Ok(Mesh {
            vertices,
            faces,
            normals: None,
        })
    }

    pub fn triangle(&self, f: usize) -> [[f32; 3]; 3] {
        self.faces[f].map(|i| self.vertices[i as usize])
    }

    /// Twice the area vector of face `f`: `(b − a) × (c − a)`.
    pub fn face_cross(&self, f: usize) -> [f32; 3] {
        let [a, b, c] = self.triangle(f);
        cross(sub(b, a), sub(c, a))
    }

    pub fn area(&self) -> f64 {
        (0..self.faces.len())
            .map(|f| 0.5 * len(self.face_cross(f)) as f64)
            .sum()
    }

    /// Axis-aligned bounds (min, max); None for a mesh without vertices.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let mut it = self.vertices.iter();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), v| {
            (
                [0, 1, 2].map(|k| lo[k].min(v[k])),
                [0, 1, 2].map(|k| hi[k].max(v[k])),
            )
        }))
    }

    /// Area-weighted vertex normals.
    pub fn compute_normals(&mut self) {
        let mut n = vec![[0.0f32; 3]; self.vertices.len()];
        for (f, face) in self.faces.iter().enumerate() {
            let c = {
                let [a, b, cc] = face.map(|i| self.vertices[i as usize]);
                cross(sub(b, a), sub(cc, a))
            };
            let _ = f;
            for &i in face {
                for k in 0..3 {
                    n[i as usize][k] += c[k];
                }
            }
        }
        self.normals = Some(n.into_iter().map(normalise).collect());
    }

    /// How many faces use each edge (vertex pair, lower index first).
    fn edge_uses(&self) -> std::collections::HashMap<(u32, u32), u32> {
        let mut count: std::collections::HashMap<(u32, u32), u32> = Default::default();
        for f in &self.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        count
    }

    /// Boundary edges (used by one face only) and edges used by more than two faces.
    pub fn edge_report(&self) -> (usize, usize) {
        let count = self.edge_uses();
        let boundary = count.values().filter(|&&c| c == 1).count();
        let non_manifold = count.values().filter(|&&c| c > 2).count();
        (boundary, non_manifold)
    }

    /// Boundary edges that do not lie on a face of the cube `[−extent, extent]³`: a
    /// mesh of a field cut by the domain is open only there, so these are holes.
    pub fn open_edges_inside(&self, extent: f32) -> usize {
        let count = self.edge_uses();
        let on_side = |v: u32, k: usize, side: f32| {
            (self.vertices[v as usize][k] - side).abs() <= 1e-5 * extent.max(1.0)
        };
        count
            .iter()
            .filter(|&(&(a, b), &c)| {
                c == 1
                    && !(0..3).any(|k| {
                        [-extent, extent]
                            .iter()
                            .any(|&side| on_side(a, k, side) && on_side(b, k, side))
                    })
            })
            .count()
    }

    /// Connected components: faces joined through shared vertices.
    pub fn components(&self) -> usize {
        self.component_sizes().len()
    }

    /// The faces of each connected component, largest first.
    pub fn component_sizes(&self) -> Vec<usize> {
        let mut parent: Vec<u32> = (0..self.vertices.len() as u32).collect();
        fn root(parent: &mut [u32], mut i: u32) -> u32 {
            while parent[i as usize] != i {
                parent[i as usize] = parent[parent[i as usize] as usize];
                i = parent[i as usize];
            }
            i
        }
        for f in &self.faces {
            let a = root(&mut parent, f[0]);
            for &v in &f[1..] {
                let b = root(&mut parent, v);
                parent[b as usize] = a;
            }
        }
        let mut sizes: std::collections::HashMap<u32, usize> = Default::default();
        for f in &self.faces {
            *sizes.entry(root(&mut parent, f[0])).or_default() += 1;
        }
        let mut sizes: Vec<usize> = sizes.into_values().collect();
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        sizes
    }

    /// Its [`Topology`].
    pub fn topology(&self) -> Topology {
        let mut used = vec![false; self.vertices.len()];
        for f in &self.faces {
            for &v in f {
                used[v as usize] = true;
            }
        }
        let v = used.iter().filter(|u| **u).count() as i64;
        let e = self.edge_uses().len() as i64;
        Topology {
            parts: self.component_sizes().len(),
            euler: v - e + self.faces.len() as i64,
        }
    }

    /// Whether every edge is shared by exactly two faces (closed, manifold).
    pub fn is_watertight(&self) -> bool {
        !self.faces.is_empty() && self.edge_report() == (0, 0)
    }
}

/// A mesh's topology as counted on its faces: connected parts and the Euler
/// characteristic `χ = V − E + F` (2 for each closed sphere-like part, 2 less for
/// each handle). Two meshes of one surface at one resolution agree on both; a
/// live preview that keeps its faces shows a new topology only when this changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topology {
    pub parts: usize,
    pub euler: i64,
}

pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub(crate) fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub(crate) fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(crate) fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub(crate) fn len(a: [f32; 3]) -> f32 {
    dot(a, a).sqrt()
}
pub(crate) fn normalise(a: [f32; 3]) -> [f32; 3] {
    let l = len(a);
    if l > 0.0 {
        scale(a, 1.0 / l)
    } else {
        [0.0, 0.0, 0.0]
    }
}
