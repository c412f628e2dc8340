//! A mesh of `f(θ₀, ·) = 0` carried to a nearby θ by the first-order change of `f`,
//! without evaluating the field: the live preview of a drag (`docs/studio.md`).
//!
//! Each vertex `b` keeps its linearisation in position and parameters,
//!
//! ```text
//! f(x, θ) ≈ f_b + g·(x − b) + J·(θ − θ_b),   g = ∇ₓf(b, θ_b),  J = ∂f/∂θ(b, θ_b),
//! ```
//!
//! stored as `g`, `J` and the offset `c = f_b − J·θ_b` (so that vertices linearised
//! at different θ need no θ of their own). Each vertex moves along one fixed unit
//! direction `d`, the normal it was meshed with (so that a front end sends one
//! number per vertex, its offset along `d`): at θ it goes to the linearisation's
//! zero on its line,
//!
//! ```text
//! b' = b − (c + J·θ) d / (g·d),
//! ```
//!
//! a move clamped to [`CarriedMesh::max_step`]: where the first order is poor (far
//! moves, vertices near a feature that changes), a clamped vertex lags the surface
//! rather than flying off. A vertex whose surface turns away from its line
//! (`g·d < FOLLOW |g|`) cannot follow it and stays (it is
//! [`lost`](CarriedMesh::lost)); a front end meshes afresh when such vertices, or
//! stretched faces, leave the surface. Re-linearising a vertex at its
//! carried position with exact values at the current θ
//! ([`CarriedMesh::relinearise`]) makes its next carry a Newton step on `f(·, θ)`
//! along its line; a front end does that round-robin on a subset of vertices as
//! time allows, or on all of them to refresh the mesh without changing its faces.
//! The faces never change: a topology change (a part separating or joining) appears
//! only when the field is meshed again.
//!
//! The cost of a carry is `n (p + 3)` multiply-adds for `n` vertices and `p`
//! parameters: well under a millisecond for 16k vertices and a 32-d latent.

use crate::{Mesh, MeshError};

/// Per point: `f`, `∇ₓf` and `∂f/∂θ` (row-major `[points, parameters]`) at θ.
#[derive(Clone, Debug, Default)]
pub struct Sensitivities {
    pub values: Vec<f32>,
    pub gradients: Vec<[f32; 3]>,
    pub jacobian: Vec<f32>,
    pub parameters: usize,
}

impl Sensitivities {
    pub fn len(&self) -> usize {
        self.values.len()
    }
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
    /// Checks the lengths agree.
    fn check(&self, points: usize) -> Result<(), MeshError> {
        let n = self.values.len();
        if n != points || self.gradients.len() != n || self.jacobian.len() != n * self.parameters {
            return Err(MeshError::Geometry(format!(
                "sensitivities of {n} points ({} gradients, {} Jacobian entries for {} parameters) for {points} vertices",
                self.gradients.len(),
                self.jacobian.len(),
                self.parameters
            )));
        }
        Ok(())
    }
}

/// The least `ĝ·d` (cosine between a vertex's line and its surface's normal) at
/// which the vertex still follows the surface along its line: at 75° the step
/// `f/(g·d)` is four times the distance to the surface, and beyond that the
/// line runs nearly along the surface.
pub const FOLLOW: f32 = 0.25;

/// A mesh with each vertex's linearisation (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct CarriedMesh {
    pub faces: Vec<[u32; 3]>,
    /// Where each vertex was linearised.
    base: Vec<[f32; 3]>,
    /// `d / (g·d)` per vertex (zero where the vertex cannot follow: it stays).
    step: Vec<[f32; 3]>,
    /// `d`, the unit direction each vertex moves along: the normal it was meshed with.
    normals: Vec<[f32; 3]>,
    /// Where each vertex was meshed: the faces' shape then.
    origin: Vec<[f32; 3]>,
    jacobian: Vec<f32>,
    offsets: Vec<f64>,
    parameters: usize,
    /// The farthest a carry moves a vertex from where it was linearised.
    pub max_step: f32,
}

impl CarriedMesh {
    /// `mesh`, a mesh of `f(θ, ·) = 0`, with the sensitivities at its vertices; each
    /// vertex moves along its field normal `g/|g|` there.
    pub fn new(
        mesh: &Mesh,
        theta: &[f64],
        s: &Sensitivities,
        max_step: f32,
    ) -> Result<CarriedMesh, MeshError> {
        let unit = |g: [f32; 3]| {
            let l = g.iter().map(|c| c * c).sum::<f32>().sqrt();
            if l.is_finite() && l > 1e-6 {
                g.map(|c| c / l)
            } else {
                [0.0; 3]
            }
        };
        let directions: Vec<[f32; 3]> = s.gradients.iter().map(|&g| unit(g)).collect();
        Self::along(mesh, theta, s, &directions, max_step)
    }

    /// As [`new`](Self::new), each vertex moving along `directions` (unit vectors;
    /// e.g. the normals a front end has sent for the mesh).
    pub fn along(
        mesh: &Mesh,
        theta: &[f64],
        s: &Sensitivities,
        directions: &[[f32; 3]],
        max_step: f32,
    ) -> Result<CarriedMesh, MeshError> {
        s.check(mesh.vertices.len())?;
        if s.parameters != theta.len() {
            return Err(MeshError::Geometry(format!(
                "sensitivities to {} parameters for a θ of {}",
                s.parameters,
                theta.len()
            )));
        }
        let n = mesh.vertices.len();
        if directions.len() != n {
            return Err(MeshError::Geometry(format!(
                "{} directions for {n} vertices",
                directions.len()
            )));
        }
        let mut carried = CarriedMesh {
            faces: mesh.faces.clone(),
            base: mesh.vertices.clone(),
            step: vec![[0.0; 3]; n],
            normals: directions.to_vec(),
            origin: mesh.vertices.clone(),
            jacobian: s.jacobian.clone(),
            offsets: vec![0.0; n],
            parameters: s.parameters,
            max_step,
        };
        for i in 0..n {
            carried.set(i, mesh.vertices[i], theta, s, i);
        }
        Ok(carried)
    }

    /// Vertex `i` linearised at `at`, from row `row` of `s` (taken at θ).
    fn set(&mut self, i: usize, at: [f32; 3], theta: &[f64], s: &Sensitivities, row: usize) {
        let p = self.parameters;
        let jrow = &s.jacobian[row * p..(row + 1) * p];
        let (g, d) = (s.gradients[row], self.normals[i]);
        let gd = g[0] * d[0] + g[1] * d[1] + g[2] * d[2];
        let g_len = g.iter().map(|c| c * c).sum::<f32>().sqrt();
        let follows = g_len.is_finite() && g_len > 1e-6 && gd >= FOLLOW * g_len;
        let jdot: f64 = jrow.iter().zip(theta).map(|(&j, &t)| j as f64 * t).sum();
        self.base[i] = at;
        if follows && s.values[row].is_finite() && jdot.is_finite() {
            self.step[i] = d.map(|c| c / gd);
            self.jacobian[i * p..(i + 1) * p].copy_from_slice(jrow);
            self.offsets[i] = s.values[row] as f64 - jdot;
        } else {
            // Nothing to go by, or a surface that turned away from the line: the
            // vertex stays where it is.
            self.step[i] = [0.0; 3];
            self.jacobian[i * p..(i + 1) * p].fill(0.0);
            self.offsets[i] = 0.0;
        }
    }

    /// Whether vertex `i` follows the surface along its line (else it stays where
    /// it is: its surface turned away from the line, or its gradient vanished).
    pub fn follows(&self, i: usize) -> bool {
        self.step[i] != [0.0; 3]
    }

    /// How many vertices do not [`follow`](Self::follows).
    pub fn lost(&self) -> usize {
        (0..self.step.len()).filter(|&i| !self.follows(i)).count()
    }

    /// How far each face at `positions` is from its shape when meshed: the ratio
    /// of its longest edge now to then (1 when nothing stretched). Marching cubes'
    /// faces are about a cell across; a stretched face spans more of the surface,
    /// and where the surface curves along it its middle leaves the surface.
    pub fn face_stretch(&self, positions: &[[f32; 3]]) -> Vec<f32> {
        let longest = |v: &[[f32; 3]], f: &[u32; 3]| {
            (0..3)
                .map(|k| {
                    let (a, b) = (v[f[k] as usize], v[f[(k + 1) % 3] as usize]);
                    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>()
                })
                .fold(0.0f32, f32::max)
                .sqrt()
        };
        self.faces
            .iter()
            .map(|f| {
                let then = longest(&self.origin, f);
                if then > 1e-7 {
                    longest(positions, f) / then
                } else {
                    1.0
                }
            })
            .collect()
    }

    pub fn vertex_count(&self) -> usize {
        self.base.len()
    }
    pub fn is_empty(&self) -> bool {
        self.base.is_empty()
    }
    /// The unit directions the vertices move along (the normals they were meshed
    /// with; zero where the gradient vanished then).
    pub fn normals(&self) -> &[[f32; 3]] {
        &self.normals
    }

    /// Where each vertex was last linearised or corrected (the mesh as meshed, until
    /// a correction).
    pub fn linearised_at(&self) -> &[[f32; 3]] {
        &self.base
    }

    /// The vertices carried to θ: `b − clamp((c + J·θ)/(g·d)) d`.
    pub fn positions(&self, theta: &[f64]) -> Vec<[f32; 3]> {
        assert_eq!(
            theta.len(),
            self.parameters,
            "θ has the parameters the mesh was linearised in"
        );
        (0..self.base.len())
            .map(|i| self.position(i, theta))
            .collect()
    }

    /// Vertex `i` carried to θ.
    pub fn position(&self, i: usize, theta: &[f64]) -> [f32; 3] {
        let p = self.parameters;
        let j = &self.jacobian[i * p..(i + 1) * p];
        let f = self.offsets[i]
            + j.iter()
                .zip(theta)
                .map(|(&j, &t)| j as f64 * t)
                .sum::<f64>();
        let mut m = self.step[i].map(|c| (f as f32) * c);
        let len = m.iter().map(|c| c * c).sum::<f32>().sqrt();
        if len > self.max_step {
            m = m.map(|c| c * self.max_step / len);
        }
        let b = self.base[i];
        [b[0] - m[0], b[1] - m[1], b[2] - m[2]]
    }

    /// Re-linearises the vertices `indices` at `positions` (where they were carried
    /// to) with `s`, the sensitivities there at θ (row `k` for `indices[k]`): their
    /// next carry to θ is a Newton step on `f(·, θ)` along their lines.
    pub fn relinearise(
        &mut self,
        indices: &[usize],
        positions: &[[f32; 3]],
        theta: &[f64],
        s: &Sensitivities,
    ) -> Result<(), MeshError> {
        s.check(indices.len())?;
        if positions.len() != indices.len() || s.parameters != self.parameters {
            return Err(MeshError::Geometry(
                "re-linearising: one position and one sensitivity row per vertex".into(),
            ));
        }
        for (k, &i) in indices.iter().enumerate() {
            if i >= self.base.len() {
                return Err(MeshError::Geometry(format!(
                    "vertex {i} past the {} vertices",
                    self.base.len()
                )));
            }
            self.set(i, positions[k], theta, s, k);
        }
        Ok(())
    }

    /// The chord (simplified Newton) update of the vertices `indices` from values
    /// alone: each is re-based at `positions[k]`, where `f(·, θ) = values[k]`, keeping
    /// its `g` and `J`, so that its next carry to θ is the step
    /// `−f d/(g·d)` with the old gradient. A third of the cost of
    /// [`relinearise`](Self::relinearise) on a decoder (no backward passes), and it
    /// converges as long as the old gradient points near the new one.
    pub fn correct(
        &mut self,
        indices: &[usize],
        positions: &[[f32; 3]],
        theta: &[f64],
        values: &[f32],
    ) -> Result<(), MeshError> {
        if positions.len() != indices.len() || values.len() != indices.len() {
            return Err(MeshError::Geometry(
                "correcting: one position and one value per vertex".into(),
            ));
        }
        let p = self.parameters;
        for (k, &i) in indices.iter().enumerate() {
            if i >= self.base.len() {
                return Err(MeshError::Geometry(format!(
                    "vertex {i} past the {} vertices",
                    self.base.len()
                )));
            }
            if !values[k].is_finite() || self.step[i] == [0.0; 3] {
                continue;
            }
            let j = &self.jacobian[i * p..(i + 1) * p];
            let jdot: f64 = j.iter().zip(theta).map(|(&j, &t)| j as f64 * t).sum();
            self.base[i] = positions[k];
            self.offsets[i] = values[k] as f64 - jdot;
        }
        Ok(())
    }

    /// The faces' [`Topology`](crate::Topology).
    pub fn topology(&self) -> crate::Topology {
        Mesh {
            vertices: self.origin.clone(),
            faces: self.faces.clone(),
            normals: None,
        }
        .topology()
    }

    /// The mesh at `positions` (from [`positions`](Self::positions)).
    pub fn mesh(&self, positions: Vec<[f32; 3]>) -> Mesh {
        Mesh {
            vertices: positions,
            faces: self.faces.clone(),
            normals: Some(self.normals.clone()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh_surface;
    use idrag_sdf::FnSdf;

    /// A sphere of radius `r` about `(cx, 0, 0)`: θ = (r, cx).
    fn sphere(theta: &[f64], p: [f32; 3]) -> f32 {
        let (r, cx) = (theta[0] as f32, theta[1] as f32);
        ((p[0] - cx).powi(2) + p[1] * p[1] + p[2] * p[2]).sqrt() - r
    }

    /// Exact sensitivities of [`sphere`]: ∇ₓf = (p − c)/|p − c|, ∂f/∂r = −1,
    /// ∂f/∂cx = −(x − cx)/|p − c|.
    fn sensitivities(theta: &[f64], points: &[[f32; 3]]) -> Sensitivities {
        let cx = theta[1] as f32;
        let mut s = Sensitivities {
            parameters: 2,
            ..Default::default()
        };
        for p in points {
            let d = [p[0] - cx, p[1], p[2]];
            let l = d.iter().map(|c| c * c).sum::<f32>().sqrt();
            s.values.push(sphere(theta, *p));
            s.gradients.push(d.map(|c| c / l));
            s.jacobian.extend([-1.0, -d[0] / l]);
        }
        s
    }

    fn meshed(theta: &[f64]) -> Mesh {
        let t = theta.to_vec();
        mesh_surface(&FnSdf::new(3, move |p| sphere(&t, p)), 48).unwrap()
    }

    fn worst(theta: &[f64], points: &[[f32; 3]]) -> f32 {
        points
            .iter()
            .map(|p| sphere(theta, *p).abs())
            .fold(0.0, f32::max)
    }

    #[test]
    fn a_carried_sphere_lands_on_the_grown_and_moved_sphere() {
        let (t0, t1) = ([0.5, 0.0], [0.56, 0.04]);
        let mesh = meshed(&t0);
        let carried =
            CarriedMesh::new(&mesh, &t0, &sensitivities(&t0, &mesh.vertices), 1.0).unwrap();
        // At θ₀ the carry is one Newton step from the marching-cubes vertices.
        assert!(worst(&t0, &carried.positions(&t0)) < worst(&t0, &mesh.vertices));
        let moved = carried.positions(&t1);
        let before = worst(&t1, &mesh.vertices);
        let after = worst(&t1, &moved);
        // First order in θ: the error is second order in the move (0.06 radius, 0.04
        // shift of a sphere whose sides move by cx's cosine).
        assert!(before > 0.05, "{before}");
        assert!(after < 0.004, "{after}");
        // The faces are the mesh's.
        assert_eq!(carried.mesh(moved).faces, mesh.faces);
    }

    #[test]
    fn relinearised_vertices_take_a_newton_step_and_the_clamp_holds_the_rest() {
        let (t0, t1) = ([0.5, 0.0], [0.5, 0.25]);
        let mesh = meshed(&t0);
        let mut carried =
            CarriedMesh::new(&mesh, &t0, &sensitivities(&t0, &mesh.vertices), 0.05).unwrap();
        let first = carried.positions(&t1);
        // No vertex moved farther than the clamp.
        for (a, b) in first.iter().zip(&mesh.vertices) {
            let d = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt();
            assert!(d <= 0.05 + 1e-6, "{d}");
        }
        // Re-linearise every vertex where it is now: clamped steps of 0.05, then
        // Newton converges.
        let all: Vec<usize> = (0..mesh.vertices.len()).collect();
        let mut at = first.clone();
        for _ in 0..8 {
            let s = sensitivities(&t1, &at);
            carried.relinearise(&all, &at, &t1, &s).unwrap();
            at = carried.positions(&t1);
        }
        assert!(worst(&t1, &first) > 0.05);
        assert!(worst(&t1, &at) < 1e-4, "{}", worst(&t1, &at));
    }

    /// The distance of `p` from the line through `o` along `d`.
    fn off_line(p: [f32; 3], o: [f32; 3], d: [f32; 3]) -> f32 {
        let v = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let t = v[0] * d[0] + v[1] * d[1] + v[2] * d[2];
        (0..3)
            .map(|k| (v[k] - t * d[k]).powi(2))
            .sum::<f32>()
            .sqrt()
    }

    #[test]
    fn vertices_stay_on_their_lines_and_a_grown_sphere_stretches_the_faces() {
        // The sphere moves sideways and grows: the field normals turn at every
        // vertex, the vertices still move only along the normals they were meshed with.
        let (t0, t1) = ([0.5, 0.0], [0.75, 0.1]);
        let mesh = meshed(&t0);
        let mut carried =
            CarriedMesh::new(&mesh, &t0, &sensitivities(&t0, &mesh.vertices), 0.1).unwrap();
        let all: Vec<usize> = (0..mesh.vertices.len()).collect();
        let mut at = carried.positions(&t1);
        for _ in 0..6 {
            carried
                .relinearise(&all, &at, &t1, &sensitivities(&t1, &at))
                .unwrap();
            at = carried.positions(&t1);
        }
        assert!(worst(&t1, &at) < 1e-4, "{}", worst(&t1, &at));
        let d = carried.normals().to_vec();
        for (i, p) in at.iter().enumerate() {
            assert!(off_line(*p, mesh.vertices[i], d[i]) < 1e-5, "vertex {i}");
        }
        assert_eq!(carried.lost(), 0);
        // Radius 0.5 → 0.75 with the lines from near the old centre: the faces are
        // about 1.5 times as long (more on the side the sphere moved to).
        let most = |p: &[[f32; 3]]| carried.face_stretch(p).into_iter().fold(0.0, f32::max);
        let stretch = most(&at);
        assert!((1.45..1.9).contains(&stretch), "{stretch}");
        assert!((most(&mesh.vertices) - 1.0).abs() < 1e-6);
        assert_eq!(carried.topology().parts, 1);
        assert_eq!(carried.topology().euler, 2);
    }

    fn first_row(s: &Sensitivities) -> Sensitivities {
        Sensitivities {
            values: s.values[..1].to_vec(),
            gradients: s.gradients[..1].to_vec(),
            jacobian: s.jacobian[..s.parameters].to_vec(),
            parameters: s.parameters,
        }
    }

    #[test]
    fn a_vertex_whose_surface_turns_away_from_its_line_stays() {
        let t0 = [0.5, 0.0];
        let mesh = meshed(&t0);
        let mut s = sensitivities(&t0, &mesh.vertices);
        let mut carried = CarriedMesh::new(&mesh, &t0, &s, 1.0).unwrap();
        // Vertex 0's surface now runs along its line (a gradient at 80° to it).
        let d = carried.normals()[0];
        let side = if d[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let dot = side[0] * d[0] + side[1] * d[1] + side[2] * d[2];
        let perp = [0, 1, 2].map(|k| side[k] - dot * d[k]);
        let l = perp.iter().map(|c| c * c).sum::<f32>().sqrt();
        let (c80, s80) = (80f32.to_radians().cos(), 80f32.to_radians().sin());
        s.gradients[0] = [0, 1, 2].map(|k| c80 * d[k] + s80 * perp[k] / l);
        s.values[0] = 0.05;
        carried
            .relinearise(&[0], &mesh.vertices[..1], &t0, &first_row(&s))
            .unwrap();
        assert_eq!(carried.lost(), 1);
        assert_eq!(carried.positions(&t0)[0], mesh.vertices[0]);
        // At 70° it still follows: the step is f/(g·d) along the line.
        s.gradients[0] = [0, 1, 2]
            .map(|k| 70f32.to_radians().cos() * d[k] + 70f32.to_radians().sin() * perp[k] / l);
        carried
            .relinearise(&[0], &mesh.vertices[..1], &t0, &first_row(&s))
            .unwrap();
        assert_eq!(carried.lost(), 0);
        let p = carried.positions(&t0)[0];
        let moved = (0..3)
            .map(|k| (p[k] - mesh.vertices[0][k]).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!(
            (moved - 0.05 / 70f32.to_radians().cos()).abs() < 1e-4,
            "{moved}"
        );
    }

    #[test]
    fn mismatched_sensitivities_are_refused() {
        let t0 = [0.5, 0.0];
        let mesh = meshed(&t0);
        let mut s = sensitivities(&t0, &mesh.vertices);
        s.values.pop();
        let e = CarriedMesh::new(&mesh, &t0, &s, 1.0).unwrap_err();
        assert!(e.to_string().contains("sensitivities of"), "{e}");
        let s = sensitivities(&t0, &mesh.vertices);
        assert!(CarriedMesh::new(&mesh, &[0.5], &s, 1.0).is_err());
        // A vertex whose gradient vanished stays where it is.
        let mut s = sensitivities(&t0, &mesh.vertices);
        s.gradients[0] = [0.0; 3];
        let c = CarriedMesh::new(&mesh, &t0, &s, 1.0).unwrap();
        assert_eq!(c.positions(&[0.7, 0.1])[0], mesh.vertices[0]);
    }

    #[test]
    fn chord_corrections_from_values_converge_to_the_new_surface() {
        let (t0, t1) = ([0.5, 0.0], [0.55, 0.08]);
        let mesh = meshed(&t0);
        let mut carried =
            CarriedMesh::new(&mesh, &t0, &sensitivities(&t0, &mesh.vertices), 1.0).unwrap();
        let all: Vec<usize> = (0..mesh.vertices.len()).collect();
        let mut at = carried.positions(&t1);
        let first = worst(&t1, &at);
        for _ in 0..4 {
            let values: Vec<f32> = at.iter().map(|p| sphere(&t1, *p)).collect();
            carried.correct(&all, &at, &t1, &values).unwrap();
            at = carried.positions(&t1);
        }
        let last = worst(&t1, &at);
        assert!(last < first / 10.0 && last < 2e-4, "{first} → {last}");
        assert!(carried.correct(&[0], &at[..2], &t1, &[0.0]).is_err());
    }
}
