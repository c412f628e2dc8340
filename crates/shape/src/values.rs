//! A model at fixed parameters as a value field ([`idrag_sdf::Sdf`]) for meshing,
//! rendering and picking, and the slope bound its tree proves ([`crate::bound`]).

use crate::{Model, Region};
use idrag_sdf::{Lipschitz, Sdf};
use rayon::prelude::*;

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
    fn lipschitz(&self, extent: f32) -> Lipschitz {
        let theta: Vec<f64> = self.theta.iter().map(|&t| t as f64).collect();
        let region = Region::cube(self.model.dim, extent as f64);
        match self.model.tree().slope_bound(&theta, &region) {
            Some(b) => Lipschitz::Proven(b as f32),
            None => Lipschitz::Unknown,
        }
    }
}
