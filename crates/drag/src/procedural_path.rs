//! The edit energy of a procedural model by forward-mode jets
//! ([`idrag_field::hyperjet`]): the model's tree evaluated once per constraint
//! point on second-order jets in `x` whose entries are duals in θ (and in the point,
//! for floating constraints) gives `f`, `∇f`, `∇²f` with their derivatives; the
//! same `terms` formulas on those duals (`energy::dual_energy`) give `E` and
//! `∂E/∂(θ, x)` directly. Same numbers as [`crate::evaluate`]; tested against it.

use crate::constraint::{Constraint, Kind};
use crate::energy::{Evaluation, dual_energy};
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

    fn eval<const N: usize>(&self, at: At<'_>) -> Evaluation {
        let At {
            constraints,
            theta,
            xs,
            baseline,
            ..
        } = at;
        assert!(self.vars <= N, "{} variables in duals of {N}", self.vars);
        let d = self.dim;
        let th: Vec<Jet2<N>> = theta
            .iter()
            .enumerate()
            .map(|(k, &t)| Jet2::constant(Dual::variable(t, k)))
            .collect();
        let mut ev = Evaluation {
            energy: 0.0,
            terms: Vec::new(),
            values: Vec::new(),
            gradients: Vec::new(),
            hessians: Vec::new(),
            curvatures: Vec::new(),
            grad_theta: vec![0.0; theta.len()],
            grad_x: Vec::new(),
        };
        for ((c, x), slot) in constraints.iter().zip(xs).zip(&self.slots) {
            let p: [Jet2<N>; 3] = std::array::from_fn(|k| match (k < d, slot) {
                (false, _) => Jet2::constant(Dual::constant(0.0)),
                (true, Some(s)) => Jet2::coordinate_dual(Dual::variable(x[k], s + k), k),
                (true, None) => Jet2::coordinate(x[k], k),
            });
            let j = self.model.eval(&th, &p);
            let g: Vec<Dual<N>> = j.g[..d].to_vec();
            let h: Vec<Dual<N>> = (0..d * d).map(|k| j.h[pair(k / d, k % d)]).collect();
            let (total, terms, k) = dual_energy(c, baseline, &j.v, &g, &h);
            ev.energy += total.v;
            for (gt, dt) in ev.grad_theta.iter_mut().zip(&total.d) {
                *gt += dt;
            }
            ev.grad_x.push(match slot {
                Some(s) => total.d[*s..s + d].to_vec(),
                None => vec![0.0; d],
            });
            ev.terms.push(terms);
            ev.values.push(j.v.v);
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
}
