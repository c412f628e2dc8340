//! Value fields: what meshing, rendering, picking and evaluation need of a shape.
//!
//! A value field answers `f(p)` for batches of points ([`Sdf::eval_batch`]); batches
//! matter because a neural field costs little per point in a large batch and much per
//! call. It may also give
//! - gradients ([`Sdf::gradient_batch`]; by default central differences of values), for
//!   shading and for moving a point onto the surface, and
//! - a Lipschitz bound `|f(p) − f(q)| ≤ L |p − q|` ([`Sdf::lipschitz`]), which lets the
//!   adaptive mesher of `idrag-mesh` skip a cell of radius `r` around `c` when
//!   `|f(c)| > L r`: no zero can be inside.
//!
//! This crate sits at the bottom of the workspace: the procedural models, meshes and
//! decoders implement [`Sdf`] next to their types, and the mesher, the renderer and the
//! studio read it.
//!
//! ```
//! use idrag_sdf::{FnSdf, Sdf};
//! let ball = FnSdf::new(3, |p: [f32; 3]| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.5);
//! let mut v = [0.0; 2];
//! ball.eval_batch(&[[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]], &mut v);
//! assert_eq!(v, [0.0, -0.5]);
//! ```

mod newton;
mod ray;

pub use newton::{Newton, NewtonEnd, NewtonPoint, ValueGradient, newton};
pub use ray::{Bracket, first_entry, first_sign_change};

/// What a field can promise about its slope.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lipschitz {
    /// `|∇f| ≤ L` everywhere, proven by the field's construction (exact distances,
    /// and the operators that keep them 1-Lipschitz).
    Proven(f32),
    /// A bound measured already (a live drag's, from the shape it started at): a
    /// starting point, not a proof; users check it and widen it where values
    /// contradict it, as they do their own measured bound.
    Measured(f32),
    /// No proof: users of the bound measure one (see `idrag_mesh::AdaptiveOptions`).
    Unknown,
}

/// The step of the default central-difference gradient.
pub const GRADIENT_STEP: f32 = 1e-3;

/// A field evaluated in batches: values at points (2D fields read x, y).
pub trait Sdf: Sync {
    /// 2 or 3.
    fn dim(&self) -> u8;
    /// Writes `f(p)` for every point into `out` (same length).
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]);
    /// Values and gradients at every point (a 2D field's gradient has z = 0).
    ///
    /// The default takes central differences of [`eval_batch`](Self::eval_batch) with
    /// step [`GRADIENT_STEP`] (one batch of `2·dim + 1` points per point); fields that
    /// have their derivatives override it.
    fn gradient_batch(&self, points: &[[f32; 3]], values: &mut [f32], gradients: &mut [[f32; 3]]) {
        central_differences(self, points, values, gradients, GRADIENT_STEP)
    }
    /// What bounds the field's slope on the cube `[−extent, extent]^dim`;
    /// [`Lipschitz::Unknown`] unless the type proves one.
    fn lipschitz(&self, _extent: f32) -> Lipschitz {
        Lipschitz::Unknown
    }
}

/// Values and central-difference gradients `(f(p + e_k h) − f(p − e_k h)) / 2h`, in one
/// batch of `2·dim + 1` points per point.
pub fn central_differences<S: Sdf + ?Sized>(
    sdf: &S,
    points: &[[f32; 3]],
    values: &mut [f32],
    gradients: &mut [[f32; 3]],
    h: f32,
) {
    let dim = sdf.dim() as usize;
    let per = 2 * dim + 1;
    let mut probe = Vec::with_capacity(points.len() * per);
    for p in points {
        probe.push(*p);
        for k in 0..dim {
            for s in [h, -h] {
                let mut q = *p;
                q[k] += s;
                probe.push(q);
            }
        }
    }
    let mut v = vec![0.0; probe.len()];
    sdf.eval_batch(&probe, &mut v);
    for (i, (val, g)) in values.iter_mut().zip(gradients.iter_mut()).enumerate() {
        let row = &v[i * per..(i + 1) * per];
        *val = row[0];
        *g = [0.0; 3];
        for k in 0..dim {
            g[k] = (row[1 + 2 * k] - row[2 + 2 * k]) / (2.0 * h);
        }
    }
}

impl<T: Sdf + ?Sized> Sdf for &T {
    fn dim(&self) -> u8 {
        (**self).dim()
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        (**self).eval_batch(points, out)
    }
    fn gradient_batch(&self, points: &[[f32; 3]], values: &mut [f32], gradients: &mut [[f32; 3]]) {
        (**self).gradient_batch(points, values, gradients)
    }
    fn lipschitz(&self, extent: f32) -> Lipschitz {
        (**self).lipschitz(extent)
    }
}

/// An [`Sdf`] from a closure, evaluated point by point on all cores.
pub struct FnSdf<F> {
    dim: u8,
    f: F,
    lipschitz: Lipschitz,
}

impl<F: Fn([f32; 3]) -> f32 + Sync> FnSdf<F> {
    pub fn new(dim: u8, f: F) -> Self {
        FnSdf {
            dim,
            f,
            lipschitz: Lipschitz::Unknown,
        }
    }

    /// The same field, with a slope bound its author proves.
    pub fn with_lipschitz(mut self, bound: f32) -> Self {
        self.lipschitz = Lipschitz::Proven(bound);
        self
    }
}

impl<F: Fn([f32; 3]) -> f32 + Sync> Sdf for FnSdf<F> {
    fn dim(&self) -> u8 {
        self.dim
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        use rayon::prelude::*;
        out.par_iter_mut()
            .zip(points.par_iter())
            .with_min_len(512)
            .for_each(|(o, p)| *o = (self.f)(*p));
    }
    fn lipschitz(&self, _extent: f32) -> Lipschitz {
        self.lipschitz
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn central_differences_give_a_sphere_its_radial_gradient() {
        let ball = FnSdf::new(3, |p: [f32; 3]| {
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.5
        });
        let pts = [[0.3, 0.4, 0.0], [0.0, 0.0, -0.8]];
        let (mut v, mut g) = ([0.0; 2], [[0.0; 3]; 2]);
        ball.gradient_batch(&pts, &mut v, &mut g);
        assert!((v[0] - 0.0).abs() < 1e-6 && (v[1] - 0.3).abs() < 1e-6);
        for (gk, ek) in g[0].iter().zip([0.6, 0.8, 0.0]) {
            assert!((gk - ek).abs() < 1e-3, "{g:?}");
        }
        assert!((g[1][2] + 1.0).abs() < 1e-3, "{g:?}");
        let disc = FnSdf::new(2, |p: [f32; 3]| p[0].hypot(p[1]) - 0.5);
        disc.gradient_batch(&pts[..1], &mut v[..1], &mut g[..1]);
        assert_eq!(g[0][2], 0.0);
    }
}
