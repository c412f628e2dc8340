//! The damped Gauss–Newton step of Levenberg–Marquardt on `E(u) = |r(u)|²`
//! (docs/method.md, "Solvers"):
//!
//! `du = −Jᵀ (J Jᵀ + λ I)⁻¹ r = −(Jᵀ J + λ I)⁻¹ Jᵀ r`.
//!
//! Both forms are the same step (the push-through identity); the first is the
//! minimum-norm form when there are fewer residuals than unknowns (a drag on a
//! 32-d latent: a handful of residuals), the second the usual one otherwise, so the
//! smaller of the two systems is solved. As λ → 0 the first moves the unknowns only
//! along directions that change the residuals, which is why a latent does not drift
//! where no constraint holds it; large λ turns the step into a short gradient step.
//!
//! The systems are at most a few hundred unknowns or residuals and symmetric
//! positive definite (λ > 0): a dense Cholesky factorisation
//! ([`idrag_model::dense::cholesky_solve`]) is all they need.

use idrag_model::dense::cholesky_solve;

/// `du` for the Jacobian `j` (row-major `[m, n]`), the residuals `r` (`m`) and the
/// damping `lambda`; `None` when the system is not numerically positive definite.
pub(crate) fn damped_step(
    j: &[f64],
    m: usize,
    n: usize,
    r: &[f64],
    lambda: f64,
) -> Option<Vec<f64>> {
    debug_assert_eq!(j.len(), m * n);
    if m <= n {
        // (J Jᵀ + λ I) y = r, du = −Jᵀ y.
        let mut a = vec![0.0; m * m];
        for p in 0..m {
            for q in 0..=p {
                let s: f64 = (0..n).map(|k| j[p * n + k] * j[q * n + k]).sum();
                a[p * m + q] = s;
                a[q * m + p] = s;
            }
            a[p * m + p] += lambda;
        }
        let y = cholesky_solve(&mut a, m, r.to_vec())?;
        Some(
            (0..n)
                .map(|k| -(0..m).map(|p| j[p * n + k] * y[p]).sum::<f64>())
                .collect(),
        )
    } else {
        // (Jᵀ J + λ I) du = −Jᵀ r.
        let mut a = vec![0.0; n * n];
        for p in 0..n {
            for q in 0..=p {
                let s: f64 = (0..m).map(|k| j[k * n + p] * j[k * n + q]).sum();
                a[p * n + q] = s;
                a[q * n + p] = s;
            }
            a[p * n + p] += lambda;
        }
        let g: Vec<f64> = (0..n)
            .map(|p| -(0..m).map(|k| j[k * n + p] * r[k]).sum::<f64>())
            .collect();
        cholesky_solve(&mut a, n, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both forms against the normal equations solved on a tiny problem by hand.
    #[test]
    fn both_forms_give_the_damped_step() {
        // J = [[1, 2, 0], [0, 1, 1]], r = [1, -1], λ = 0.5.
        let j = [1.0, 2.0, 0.0, 0.0, 1.0, 1.0];
        let r = [1.0, -1.0];
        let du = damped_step(&j, 2, 3, &r, 0.5).unwrap();
        // (JᵀJ + λI) du = −Jᵀ r must hold.
        let jtj = |p: usize, q: usize| (0..2).map(|k| j[k * 3 + p] * j[k * 3 + q]).sum::<f64>();
        for p in 0..3 {
            let lhs: f64 = (0..3).map(|q| jtj(p, q) * du[q]).sum::<f64>() + 0.5 * du[p];
            let rhs = -(0..2).map(|k| j[k * 3 + p] * r[k]).sum::<f64>();
            assert!((lhs - rhs).abs() < 1e-12, "{p}: {lhs} vs {rhs}");
        }
        // The transposed problem (3 residuals, 2 unknowns) takes the other form.
        let jt = [1.0, 0.0, 2.0, 1.0, 0.0, 1.0];
        let r3 = [1.0, 0.5, -2.0];
        let du = damped_step(&jt, 3, 2, &r3, 1e-3).unwrap();
        for p in 0..2 {
            let jtj: Vec<f64> = (0..2)
                .map(|q| (0..3).map(|k| jt[k * 2 + p] * jt[k * 2 + q]).sum())
                .collect();
            let lhs: f64 = jtj[0] * du[0] + jtj[1] * du[1] + 1e-3 * du[p];
            let rhs = -(0..3).map(|k| jt[k * 2 + p] * r3[k]).sum::<f64>();
            assert!((lhs - rhs).abs() < 1e-12);
        }
    }

    #[test]
    fn an_indefinite_system_is_refused() {
        let j = [f64::NAN, 1.0];
        assert!(damped_step(&j, 1, 2, &[1.0], 1e-3).is_none());
    }
}
