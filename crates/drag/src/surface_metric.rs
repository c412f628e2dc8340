//! The surface metric of LM's step (docs/method.md, "Solvers", the step's metric): the
//! area-weighted squared normal motion of a decoder's surface that a change `Δz` of
//! its code causes, away from the dragged points,
//!
//! `|Δz|²_G = Σᵥ aᵥ (Jᵥ · Δz / |gᵥ|)²`, `G = Σᵥ aᵥ Jᵥ Jᵥᵀ / |gᵥ|²`,
//!
//! over the vertices `v` of the current surface farther than
//! [`SURFACE_RADIUS`](crate::spec::SURFACE_RADIUS) from every dragged point (`Jᵥ =
//! ∂f/∂z`, `gᵥ = ∇ₓf`, `aᵥ` a third of the area of the faces around `v`): a point on
//! the level set moves by `−(Jᵥ · Δz) / |gᵥ|` along its normal (boundary
//! sensitivity, Berzins et al., "Neural Implicit Shape Editing using Boundary
//! Sensitivity", ICLR 2023). The surface is meshed once, when the edit starts;
//! at each increment its vertices are carried to the current code's surface by one
//! clamped Newton step, `v ← v − f gᵥ / |gᵥ|²`, from the values that `G` is built
//! from.

use idrag_field::NeuralField;
use idrag_mesh::{MeshOptions, ZeroSet};
use idrag_model::{DecoderNet, ShapeDecoder};
use std::sync::Arc;

/// The grid the starting surface is meshed on: coarse (the metric needs the shape's
/// extent, not its detail), 20–60 ms on a shipped decoder.
const RESOLUTION: usize = 64;
/// At most this many vertices carry the metric (every k-th of the mesh's, their areas
/// summed into the kept ones).
const VERTICES: usize = 4000;
/// The longest Newton step that carries a vertex between increments.
const CARRY_STEP: f32 = 0.02;

/// A decoder's surface, carried from increment to increment.
pub struct SurfaceMotion {
    net: Arc<DecoderNet>,
    vertices: Vec<[f32; 3]>,
    areas: Vec<f64>,
}

impl SurfaceMotion {
    /// The surface of `field` at its starting code (`None` when it has none).
    pub fn of(field: &NeuralField) -> Option<SurfaceMotion> {
        let net = Arc::new(DecoderNet::from_plain(&field.mlp));
        let code: Vec<f32> = field.code.iter().map(|&v| v as f32).collect();
        let decoder = ShapeDecoder::new(net.clone(), &code);
        let meshed =
            idrag_mesh::mesh_zero_set(&decoder, &MeshOptions::at(RESOLUTION), &mut |_| {}).ok()?;
        let ZeroSet::Surface(mesh) = meshed.zero_set else {
            return None;
        };
        if mesh.faces.is_empty() {
            return None;
        }
        let mut area = vec![0.0f64; mesh.vertices.len()];
        for f in &mesh.faces {
            let [a, b, c] = f.map(|i| glam::Vec3::from(mesh.vertices[i as usize]));
            let third = f64::from((b - a).cross(c - a).length()) / 6.0;
            for &i in f {
                area[i as usize] += third;
            }
        }
        // Every k-th vertex, carrying the area of the k around it in the list
        // (marching cubes lists neighbours together).
        let every = mesh.vertices.len().div_ceil(VERTICES);
        let (vertices, areas) = mesh
            .vertices
            .chunks(every)
            .zip(area.chunks(every))
            .map(|(v, a)| (v[0], a.iter().sum::<f64>()))
            .unzip();
        Some(SurfaceMotion {
            net,
            vertices,
            areas,
        })
    }

    /// `G` (row-major `[p, p]`, `p` the code's length) at the code `theta`, over
    /// the vertices farther than `radius` from every point of `handles`; the
    /// vertices are then carried towards `theta`'s surface.
    pub fn metric(&mut self, theta: &[f64], handles: &[Vec<f64>], radius: f64) -> Vec<f64> {
        let p = theta.len();
        let n = self.vertices.len();
        let code: Vec<f32> = theta.iter().map(|&v| v as f32).collect();
        let decoder = ShapeDecoder::new(self.net.clone(), &code);
        let (mut values, mut gradients, mut jacobians) =
            (vec![0.0; n], vec![[0.0; 3]; n], vec![0.0; n * p]);
        decoder.values_gradients_and_code_jacobians(
            &self.vertices,
            &mut values,
            &mut gradients,
            &mut jacobians,
        );
        let mut g = vec![0.0; p * p];
        for v in 0..n {
            let x = self.vertices[v];
            let near = handles.iter().any(|h| {
                let d2: f64 = (0..3).map(|e| (f64::from(x[e]) - h[e]).powi(2)).sum();
                d2 < radius * radius
            });
            let grad = glam::Vec3::from(gradients[v]);
            let g2 = f64::from(grad.length_squared()).max(1e-12);
            if !near {
                let w = self.areas[v] / g2;
                let j = &jacobians[v * p..(v + 1) * p];
                for a in 0..p {
                    let wa = w * f64::from(j[a]);
                    for b in 0..p {
                        g[a * p + b] += wa * f64::from(j[b]);
                    }
                }
            }
            let step = grad * (values[v] / g2 as f32);
            let step = step.clamp_length_max(CARRY_STEP);
            self.vertices[v] = (glam::Vec3::from(x) - step).into();
        }
        g
    }
}
