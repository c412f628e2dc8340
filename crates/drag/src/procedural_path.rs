//! The edit energy of a procedural model by forward-mode jets
//! ([`idrag_field::hyperjet`]): the model's tree evaluated once per constraint
//! point on second-order jets in `x` whose entries are duals in θ (and in the point,
//! for floating constraints) gives `f`, `∇f`, `∇²f` with their derivatives; the
//! same `terms` formulas on those duals (`energy::dual_energy`) give `E` and
//! `∂E/∂(θ, x)` directly. Same numbers as [`crate::evaluate`]; tested against it.

use crate::constraint::{Constraint, Kind};
use crate::energy::{Evaluation, Residuals, dual_energy, dual_residuals};
use crate::path::{At, EnergyPath};
use idrag_field::dual::Dual;
use idrag_field::hyperjet::{Jet2, pair};
use idrag_shape::Model;

/// A procedural model ready for jets: which dual variable each θ entry and each
/// floating point's coordinates are.
pub struct ProceduralPath {
    model: Model,
    dim: usize,
    /// First variable of each floating constraint's point (θ takes `0..len θ`).
    slots: Vec<Option<usize>>,
    vars: usize,
}

impl ProceduralPath {
    pub fn new(model: &Model, constraints: &[Constraint]) -> ProceduralPath {
        let dim = model.dim as usize;
        let mut vars = model.params.len();
        let slots = constraints
            .iter()
            .map(|c| {
                (c.kind == Kind::Floating).then(|| {
                    vars += dim;
                    vars - dim
                })
            })
            .collect();
        ProceduralPath {
            model: model.clone(),
            dim,
            slots,
            vars,
        }
    }

    /// `f`, `∇f`, `∇²f` (row-major) at each constraint's point as duals in θ and in
    /// the floating points.
    fn jets<const N: usize>(&self, at: &At<'_>) -> Vec<(Dual<N>, Vec<Dual<N>>, Vec<Dual<N>>)> {
        assert!(self.vars <= N, "{} variables in duals of {N}", self.vars);
        let d = self.dim;
        let th: Vec<Jet2<N>> = at
            .theta
            .iter()
            .enumerate()
            .map(|(k, &t)| Jet2::constant(Dual::variable(t, k)))
            .collect();
        at.xs
            .iter()
            .zip(&self.slots)
            .map(|(x, slot)| {
                let p: [Jet2<N>; 3] = std::array::from_fn(|k| match (k < d, slot) {
                    (false, _) => Jet2::constant(Dual::constant(0.0)),
                    (true, Some(s)) => Jet2::coordinate_dual(Dual::variable(x[k], s + k), k),
                    (true, None) => Jet2::coordinate(x[k], k),
                });
                let j = self.model.eval(&th, &p);
                let h = (0..d * d).map(|k| j.h[pair(k / d, k % d)]).collect();
                (j.v, j.g[..d].to_vec(), h)
            })
            .collect()
    }

    fn residuals_n<const N: usize>(&self, at: At<'_>) -> Residuals {
        let (d, n) = (self.dim, at.theta.len());
        let mut out = Residuals::default();
        for (i, ((f, g, h), c)) in self.jets::<N>(&at).iter().zip(at.constraints).enumerate() {
            for r in dual_residuals(c, at.baseline, f, g, h) {
                out.values.push(r.v);
                out.owner.push(i);
                out.d_theta.extend_from_slice(&r.d[..n]);
                match self.slots[i] {
                    Some(s) => out.d_x.extend_from_slice(&r.d[s..s + d]),
                    None => out.d_x.extend(std::iter::repeat_n(0.0, d)),
                }
            }
        }
        out
    }

    fn eval<const N: usize>(&self, at: At<'_>) -> Evaluation {
        let d = self.dim;
        let mut ev = Evaluation {
            energy: 0.0,
            terms: Vec::new(),
            values: Vec::new(),
            gradients: Vec::new(),
            hessians: Vec::new(),
            curvatures: Vec::new(),
            grad_theta: vec![0.0; at.theta.len()],
            grad_x: Vec::new(),
        };
        for (((f, g, h), c), slot) in self
            .jets::<N>(&at)
            .into_iter()
            .zip(at.constraints)
            .zip(&self.slots)
        {
            let (total, terms, k) = dual_energy(c, at.baseline, &f, &g, &h);
            ev.energy += total.v;
            for (gt, dt) in ev.grad_theta.iter_mut().zip(&total.d) {
                *gt += dt;
            }
            ev.grad_x.push(match slot {
                Some(s) => total.d[*s..s + d].to_vec(),
                None => vec![0.0; d],
            });
            ev.terms.push(terms);
            ev.values.push(f.v);
            ev.gradients.push(g.iter().map(|x| x.v).collect());
            ev.hessians.push(h.iter().map(|x| x.v).collect());
            ev.curvatures.push(k);
        }
        ev
    }
}

/// Every term and curvature at any `full`: the jets carry them at no extra cost.
impl EnergyPath for ProceduralPath {
    /// `E` and its gradients at θ and the points `xs` (all terms and curvatures).
    fn evaluate(&mut self, at: At<'_>) -> Evaluation {
        // Duals as wide as needed, from a few fixed sizes.
        match self.vars {
            0..=8 => self.eval::<8>(at),
            9..=16 => self.eval::<16>(at),
            17..=32 => self.eval::<32>(at),
            _ => self.eval::<64>(at),
        }
    }
    /// The residuals with their derivatives in θ and the floating points, from the
    /// same jets (the Jacobian costs nothing extra).
    fn residuals(&mut self, at: At<'_>, _jacobian: bool) -> Residuals {
        match self.vars {
            0..=8 => self.residuals_n::<8>(at),
            9..=16 => self.residuals_n::<16>(at),
            17..=32 => self.residuals_n::<32>(at),
            _ => self.residuals_n::<64>(at),
        }
    }
}
