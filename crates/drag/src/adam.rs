//! Adam, the paper's optimiser (Kingma & Ba 2015, with Optax's defaults), on the
//! energy's gradient: one set of moments for θ and one for the floating points
//! (docs/method.md, "Solvers").

use crate::DragError;
use crate::constraint::Kind;
use crate::report::StopReason;
use crate::solver::{Optimiser, SolverCore, largest_step};

/// Adam's moments for a vector (β₁ 0.9, β₂ 0.999, ε 1e-8, as Optax).
struct Moments {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Moments {
    fn new(n: usize) -> Moments {
        Moments {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }
    /// One Adam update of `x` by the gradient `g` at step size `lr`.
    fn step(&mut self, x: &mut [f64], g: &[f64], lr: f64) {
        self.t += 1;
        let (b1, b2) = (0.9f64, 0.999f64);
        let (c1, c2) = (1.0 - b1.powi(self.t), 1.0 - b2.powi(self.t));
        for i in 0..x.len() {
            self.m[i] = b1 * self.m[i] + (1.0 - b1) * g[i];
            self.v[i] = b2 * self.v[i] + (1.0 - b2) * g[i] * g[i];
            x[i] -= lr * (self.m[i] / c1) / ((self.v[i] / c2).sqrt() + 1e-8);
        }
    }
}

/// Adam within one increment: fixed iterations at the edit file's learning rate.
pub(crate) struct AdamSolver {
    theta: Moments,
    x: Moments,
}

impl AdamSolver {
    pub(crate) fn new(core: &SolverCore<'_>) -> AdamSolver {
        AdamSolver {
            theta: Moments::new(core.theta.len()),
            x: Moments::new(core.xs.len() * core.dim),
        }
    }
}

impl Optimiser for AdamSolver {
    fn trace_every(&self) -> usize {
        10
    }

    fn iterate(&mut self, core: &mut SolverCore<'_>) -> Result<f64, DragError> {
        let ev = core.evaluate(false);
        let s = core.spec.clone();
        core.record(
            ev.energy,
            s.stop_energy,
            s.stop_tolerance,
            "lower the solver's learning_rate, or keep the points away from sharp edges and symmetry axes",
        )?;
        if core.stop_reason != StopReason::Iterations {
            return Ok(ev.energy);
        }
        let mut g = ev.grad_theta.clone();
        for (gi, f) in g.iter_mut().zip(&core.frozen) {
            if *f {
                *gi = 0.0;
            }
        }
        let previous = s.stop_step.map(|_| core.theta.clone());
        self.theta.step(&mut core.theta, &g, s.learning_rate);
        let mut flat: Vec<f64> = core.xs.iter().flatten().copied().collect();
        let gx: Vec<f64> = ev.grad_x.iter().flatten().copied().collect();
        self.x.step(&mut flat, &gx, s.learning_rate);
        core.keep_in_bounds();
        if let (Some(tol), Some(prev)) = (s.stop_step, &previous)
            && largest_step(prev, &core.theta, core.bounds.as_deref()) <= tol
        {
            core.stop_reason = StopReason::SmallStep;
            return Ok(ev.energy);
        }
        let d = core.dim;
        for (i, c) in core.constraints.iter().enumerate() {
            if c.kind == Kind::Floating {
                core.xs[i] = flat[i * d..(i + 1) * d].to_vec();
            }
        }
        Ok(ev.energy)
    }
}
