//! A model at fixed parameters as a value field ([`idrag_sdf::Sdf`]) for meshing,
//! rendering and picking, and the slope bound its tree proves.

use crate::{Model, Shape};
use idrag_sdf::{Lipschitz, Sdf};
use rayon::prelude::*;

impl Shape {
    /// A bound on `|∇f|` that holds for every parameter value, if the tree proves one.
    ///
    /// Exact distances are 1-Lipschitz, and so are min/max (the Booleans), the cubic
    /// smooth minimum (its gradient is a convex combination of the children's), rigid
    /// motions, mirrors, uniform scales (`s f(p/s)`), offsets (`f − r`, `|f| − t`),
    /// revolutions (ρ = |(x, z)| is 1-Lipschitz) and exact extrusions. Warps (shear,
    /// bend, twist, polar repetition), per-axis scales, interpolations whose weights
    /// may leave [0, 1], and the radial profile `|x| − r(y)` (slope `√(1 + r′²)`) prove
    /// nothing.
    pub fn lipschitz_bound(&self) -> Option<f32> {
        use Shape::*;
        let all = |cs: &[Shape]| {
            cs.iter()
                .map(Shape::lipschitz_bound)
                .try_fold(0.0f32, |m, b| b.map(|b| m.max(b)))
        };
        match self {
            Circle { .. }
            | Rect { .. }
            | RoundedRect { .. }
            | Segment { .. }
            | Polygon { .. }
            | Sphere { .. }
            | Box { .. }
            | RoundedBox { .. }
            | Capsule { .. }
            | Cylinder { .. }
            | CappedCylinder { .. }
            | Cone { .. }
            | Torus { .. }
            | Plane { .. } => Some(1.0),
            Union { children }
            | Intersection { children }
            | SmoothUnion { children, .. }
            | SmoothIntersection { children, .. } => all(children),
            Difference { a, b } | SmoothDifference { a, b, .. } => {
                Some(a.lipschitz_bound()?.max(b.lipschitz_bound()?))
            }
            Translate { child, .. }
            | Rotate { child, .. }
            | Mirror { child, .. }
            | Round { child, .. }
            | Shell { child, .. } => child.lipschitz_bound(),
            Scale { by, child } if by.len() == 1 => child.lipschitz_bound(),
            Revolve { profile, .. } | Extrude { profile, .. } => profile.lipschitz_bound(),
            RadialProfile { .. }
            | Scale { .. }
            | Shear { .. }
            | Bend { .. }
            | Twist { .. }
            | PolarRepeat { .. }
            | Lerp { .. }
            | Mix { .. } => None,
        }
    }
}

/// A procedural model at parameters θ, evaluated in `f32` on all cores.
pub struct ProceduralSdf<'a> {
    pub model: &'a Model,
    pub theta: Vec<f32>,
}

impl<'a> ProceduralSdf<'a> {
    pub fn new(model: &'a Model, theta: &[f64]) -> Self {
        ProceduralSdf {
            model,
            theta: theta.iter().map(|&t| t as f32).collect(),
        }
    }
}

impl Sdf for ProceduralSdf<'_> {
    fn dim(&self) -> u8 {
        self.model.dim
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        out.par_iter_mut()
            .zip(points.par_iter())
            .with_min_len(256)
            .for_each(|(o, p)| *o = self.model.eval_f32(&self.theta, *p));
    }
    fn lipschitz(&self) -> Lipschitz {
        match self.model.tree().lipschitz_bound() {
            Some(b) => Lipschitz::Proven(b),
            None => Lipschitz::Unknown,
        }
    }
}
