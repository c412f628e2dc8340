//! Adam, the paper's optimiser (Kingma & Ba 2015, with Optax's defaults): the moments
//! of one vector of unknowns. The solver keeps one for θ and one for the floating
//! points and steps them on the energy's gradient (docs/method.md, "Solvers").

/// Adam's moments for a vector (β₁ 0.9, β₂ 0.999, ε 1e-8, as Optax).
pub(crate) struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    pub(crate) fn new(n: usize) -> Adam {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }
    /// One Adam update of `x` by the gradient `g` at step size `lr`.
    pub(crate) fn step(&mut self, x: &mut [f64], g: &[f64], lr: f64) {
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
