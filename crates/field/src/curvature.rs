//! Normals and curvatures from the gradient `g = ∇ₓf` and the Hessian `H = ∇ₓ²f`
//! (docs/method.md, "Derivatives"), written once over [`Real`] so that the same formulas give plain
//! numbers (probe) and differentiable tensors (the editor's energies).
//!
//! - 3D (Kindlmann et al. 2003, convex positive): `P = I − n nᵀ`, `G = P H P / |g|`,
//!   `T = tr G`, `F² = Σ Gᵢⱼ²`, `D = max(2F² − T², 0)`, `κ₁,₂ = (T ± √(D + ε))/2`.
//! - 2D: `κ = (f_y² f_xx − 2 f_x f_y f_xy + f_x² f_yy) / |g|³`.
//!
//! `ε` under the square root keeps the derivative finite at umbilic points, and
//! `|g|` is floored at [`GRAD_FLOOR`] so that a vanishing gradient gives large but
//! finite numbers (reported by the probe), never NaN.

use idrag_shape::Real;

/// `ε` of the curvature formula (docs/method.md, "Derivatives").
pub const UMBILIC_EPS: f64 = 1e-12;
/// Smallest `|g|²` used in divisions.
pub const GRAD_FLOOR: f64 = 1e-24;

fn norm<R: Real>(g: &[R]) -> R {
    let s = g
        .iter()
        .cloned()
        .map(|v| v.sq())
        .reduce(|a, b| a + b)
        .expect("non-empty gradient");
    let floor = s.lit(GRAD_FLOOR);
    s.max(floor).sqrt()
}

/// `n = g / |g|`.
pub fn normal<R: Real>(g: &[R]) -> Vec<R> {
    let len = norm(g);
    g.iter().map(|v| v.clone() / len.clone()).collect()
}

/// Principal curvatures `[κ₁, κ₂]` (3D, `κ₁ ≥ κ₂`) or `[κ]` (2D); `h` row-major `dim × dim`.
pub fn curvatures<R: Real>(g: &[R], h: &[R]) -> Vec<R> {
    match g.len() {
        2 => vec![curvature_2d(g, h)],
        3 => {
            let (k1, k2) = curvatures_3d(g, h);
            vec![k1, k2]
        }
        d => panic!("curvatures in {d} dimensions"),
    }
}

/// `κ` of the level-set curve through the point.
pub fn curvature_2d<R: Real>(g: &[R], h: &[R]) -> R {
    let (fx, fy) = (g[0].clone(), g[1].clone());
    let (fxx, fxy, fyy) = (h[0].clone(), h[1].clone(), h[3].clone());
    let num = fy.clone().sq() * fxx - (fx.clone() * fy.clone() * fxy).mul_c(2.0) + fx.sq() * fyy;
    let len = norm(g);
    num / (len.clone() * len.clone() * len)
}

/// `(κ₁, κ₂)` of the level-set surface through the point.
pub fn curvatures_3d<R: Real>(g: &[R], h: &[R]) -> (R, R) {
    let len = norm(g);
    let n = normal(g);
    let one = len.lit(1.0);
    let zero = len.lit(0.0);
    // P = I − n nᵀ
    let p: Vec<R> = (0..9)
        .map(|k| {
            let (i, j) = (k / 3, k % 3);
            let d = if i == j { one.clone() } else { zero.clone() };
            d - n[i].clone() * n[j].clone()
        })
        .collect();
    let mul = |a: &[R], b: &[R]| -> Vec<R> {
        (0..9)
            .map(|k| {
                let (i, j) = (k / 3, k % 3);
                (0..3)
                    .map(|m| a[i * 3 + m].clone() * b[m * 3 + j].clone())
                    .reduce(|x, y| x + y)
                    .expect("3 terms")
            })
            .collect()
    };
    let gm: Vec<R> = mul(&mul(&p, h), &p)
        .into_iter()
        .map(|v| v / len.clone())
        .collect();
    let t = gm[0].clone() + gm[4].clone() + gm[8].clone();
    let f2 = gm
        .iter()
        .cloned()
        .map(|v| v.sq())
        .reduce(|a, b| a + b)
        .expect("9 terms");
    let d = (f2.mul_c(2.0) - t.clone().sq()).relu();
    let root = d.add_c(UMBILIC_EPS).sqrt();
    ((t.clone() + root.clone()).mul_c(0.5), (t - root).mul_c(0.5))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_and_circle_have_curvature_one_over_r() {
        // f = |x| − r at x = (0.3, 0.4, 0) (|x| = 0.5): H = (I − n nᵀ)/|x|.
        let x = [0.3, 0.4, 0.0];
        let r = 0.5f64;
        let n: Vec<f64> = x.iter().map(|v| v / r).collect();
        let h: Vec<f64> = (0..9)
            .map(|k| ((k / 3 == k % 3) as i32 as f64 - n[k / 3] * n[k % 3]) / r)
            .collect();
        let (k1, k2) = curvatures_3d(&n, &h);
        assert!(
            (k1 - 2.0).abs() < 1e-5 && (k2 - 2.0).abs() < 1e-5,
            "{k1} {k2}"
        );
        let h2 = [h[0], h[1], h[3], h[4]];
        assert!((curvature_2d(&n[..2], &h2) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_vanishing_gradient_gives_finite_numbers() {
        let (k1, k2) = curvatures_3d(&[0.0f64; 3], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        assert!(k1.is_finite() && k2.is_finite());
        assert!(normal(&[0.0f64, 0.0]).iter().all(|v| v.is_finite()));
    }
}
