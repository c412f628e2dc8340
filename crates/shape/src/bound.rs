//! Slope bounds of a model's field, proven from its operators (Lipschitz arithmetic).
//!
//! For `f = g ∘ T`, `|∇f(p)| ≤ |∇g(T p)| · ‖J_T(p)‖` (chain rule, operator norm), so a
//! bound of the child over the region `T` maps the domain to, times the largest
//! stretch of `T` over the domain, bounds the node. The region is carried down the tree
//! as an axis-aligned box ([`Region`], interval arithmetic), so a warp's stretch, which
//! grows with the distance from its axis, is bounded where the field is evaluated
//! rather than everywhere. Per node (`L` the child's bound, numbers at θ):
//!
//! | node | bound | child's region |
//! |---|---|---|
//! | exact distances (primitives) | 1 | — |
//! | min/max, cubic smooth min/max | `max Lᵢ` (the smooth gradient is a convex combination) | same |
//! | translate, rotate, mirror, uniform scale `|s| g(p/s)` | `L` | moved |
//! | per-axis scale `min|sᵢ| · g(p/s)` | `L` (`min|sᵢ| · max 1/|sᵢ| = 1`) | divided |
//! | shear `x − k y` | `L σ(|k|)`, `σ(a) = (a + √(a² + 4)) / 2` (the singular value of `[[1, a], [0, 1]]`) | sheared |
//! | twist by `k y` | `L σ(|k| ρ)`, `ρ = max |(x, z)|` | `|x|, |z| ≤ ρ` |
//! | bend by `k x` | `L (1 + |k| r)`, `r = max |(x, y)|` | `|x|, |y| ≤ r` |
//! | offsets `f − r`, `|f| − t` | `L` | same |
//! | lerp `(1 − t) a + t b` | `|1 − t| La + |t| Lb` | same |
//! | mix `Σ wᵢ fᵢ / Σ wᵢ` | `Σ |wᵢ| Lᵢ / |Σ wᵢ|` | same |
//! | revolve `(|(x, z)| − o, y)`, extrude | `L`, `max(L, 1)` | profile plane |
//! | radial profile `|x| − r(y)` | `√(1 + r′²)`, `|r′| ≤ span(rᵢ, 0) · 2 max|y − hᵢ| / σ²` | — |
//!
//! A polar repetition is a rotation in each sector, but its field jumps at a sector's
//! edge unless the child is symmetric there, so it proves nothing: such trees fall
//! back to a measured bound (`idrag_mesh::AdaptiveOptions`).

use crate::Shape;

/// An axis-aligned box of points (a 2D region leaves z at 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Region {
    /// The cube `[−extent, extent]^dim`.
    pub fn cube(dim: u8, extent: f64) -> Self {
        let mut r = Region {
            lo: [-extent; 3],
            hi: [extent; 3],
        };
        if dim == 2 {
            r.lo[2] = 0.0;
            r.hi[2] = 0.0;
        }
        r
    }

    fn axis(&self, k: usize) -> (f64, f64) {
        (self.lo[k], self.hi[k])
    }

    fn set(mut self, k: usize, (lo, hi): (f64, f64)) -> Self {
        self.lo[k] = lo;
        self.hi[k] = hi;
        self
    }

    /// The largest `|v|` on axis `k`.
    fn reach(&self, k: usize) -> f64 {
        self.lo[k].abs().max(self.hi[k].abs())
    }

    /// The largest distance from the axis orthogonal to the plane of axes `a`, `b`.
    fn radius(&self, a: usize, b: usize) -> f64 {
        self.reach(a).hypot(self.reach(b))
    }

    /// The region swept by turning about that axis: `|u|, |v| ≤ radius`.
    fn turned(self, a: usize, b: usize) -> Self {
        let r = self.radius(a, b);
        self.set(a, (-r, r)).set(b, (-r, r))
    }
}

/// `[a] · s` for a number `s` of either sign.
fn times((lo, hi): (f64, f64), s: f64) -> (f64, f64) {
    let (a, b) = (lo * s, hi * s);
    (a.min(b), a.max(b))
}

/// The largest singular value of the shear `[[1, a], [0, 1]]`.
fn shear_stretch(a: f64) -> f64 {
    let a = a.abs();
    (a + (a * a + 4.0).sqrt()) / 2.0
}

/// The distance from 0 to the interval, and the farthest point of it from 0.
fn abs_range((lo, hi): (f64, f64)) -> (f64, f64) {
    let far = lo.abs().max(hi.abs());
    if lo <= 0.0 && hi >= 0.0 {
        (0.0, far)
    } else {
        (lo.abs().min(hi.abs()), far)
    }
}

impl Shape {
    /// A bound on `|∇f|` over `region` at parameter values `theta` (see the module
    /// docs), or `None` where the tree proves nothing (a polar repetition) or a number
    /// is not finite.
    pub fn slope_bound(&self, theta: &[f64], region: &Region) -> Option<f64> {
        use Shape::*;
        let s = |v: &crate::Scalar| v.eval(theta, &0.0f64);
        let all = |cs: &[Shape]| {
            cs.iter()
                .map(|c| c.slope_bound(theta, region))
                .try_fold(0.0f64, |m, b| b.map(|b| m.max(b)))
        };
        let bound = match self {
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
            | Plane { .. } => 1.0,
            Union { children }
            | Intersection { children }
            | SmoothUnion { children, .. }
            | SmoothIntersection { children, .. } => all(children)?,
            Difference { a, b } | SmoothDifference { a, b, .. } => a
                .slope_bound(theta, region)?
                .max(b.slope_bound(theta, region)?),
            Round { child, .. } | Shell { child, .. } => child.slope_bound(theta, region)?,
            Translate { by, child } => {
                let mut r = *region;
                for (k, t) in by.iter().enumerate() {
                    let t = s(t);
                    r = r.set(k, (region.lo[k] - t, region.hi[k] - t));
                }
                child.slope_bound(theta, &r)?
            }
            Rotate { axis, child, .. } => {
                let (a, b) = plane_of(axis);
                child.slope_bound(theta, &region.turned(a, b))?
            }
            Mirror { axis, child } => {
                let k = axis_index(axis);
                child.slope_bound(theta, &region.set(k, abs_range(region.axis(k))))?
            }
            Scale { by, child } => {
                let f: Vec<f64> = by.iter().map(s).collect();
                let dim = if f.len() == 1 { 3 } else { f.len() };
                let mut r = *region;
                for k in 0..dim {
                    let fk = f[k.min(f.len() - 1)];
                    r = r.set(k, times(region.axis(k), 1.0 / fk));
                }
                child.slope_bound(theta, &r)?
            }
            Shear { k, child } => {
                let k = s(k);
                let (ylo, yhi) = times(region.axis(1), k);
                let (xlo, xhi) = region.axis(0);
                let r = region.set(0, (xlo - yhi, xhi - ylo));
                child.slope_bound(theta, &r)? * shear_stretch(k)
            }
            Twist { k, child } => {
                let rho = region.radius(0, 2);
                child.slope_bound(theta, &region.turned(0, 2))? * shear_stretch(s(k) * rho)
            }
            Bend { k, child } => {
                let r = region.radius(0, 1);
                child.slope_bound(theta, &region.turned(0, 1))? * (1.0 + s(k).abs() * r)
            }
            PolarRepeat { .. } => return None,
            Lerp { a, b, t } => {
                let t = s(t);
                (1.0 - t).abs() * a.slope_bound(theta, region)?
                    + t.abs() * b.slope_bound(theta, region)?
            }
            Mix { children, weights } => {
                let mut num = 0.0;
                let mut den = 1e-12;
                for (c, w) in children.iter().zip(weights) {
                    let w = s(w);
                    num += w.abs() * c.slope_bound(theta, region)?;
                    den += w;
                }
                num / den.abs()
            }
            Revolve { offset, profile } => {
                let o = s(offset);
                let (near, far) = (
                    distance_to_axis(region.axis(0), region.axis(2)),
                    region.radius(0, 2),
                );
                let r = region.set(0, (near - o, far - o)).set(2, (0.0, 0.0));
                profile.slope_bound(theta, &r)?
            }
            Extrude { profile, .. } => profile
                .slope_bound(theta, &region.set(2, (0.0, 0.0)))?
                .max(1.0),
            RadialProfile {
                heights,
                radii,
                spread,
            } => {
                let sp = s(spread);
                let r: Vec<f64> = radii.iter().map(s).collect();
                let h: Vec<f64> = heights.iter().map(s).collect();
                (1.0 + radial_slope(&r, &h, sp, region.axis(1)).powi(2)).sqrt()
            }
        };
        bound.is_finite().then_some(bound)
    }
}

/// A bound on `|r′(y)|` for `y` in `ys`, where `r = Σ rᵢ wᵢ / (ε + W)`, `wᵢ =
/// exp(−(y − hᵢ)² / σ²)`, `W = Σ wᵢ`, `ε = 10⁻³⁰` (the radial profile's blend).
///
/// Writing `r = (W / (ε + W)) r̄` with the weighted mean `r̄ = Σ rᵢ wᵢ / W`:
/// `r̄′ = −(2/σ²) Cov_w(r, y − h) = (2/σ²) Cov_w(r, h)`, at most
/// `(2/σ²)(span r / 2)(span h / 2)` (a covariance of values in intervals); the ε part
/// adds `|r̄| · (2 far / σ²) · ε W / (ε + W)²`, with `far = max |y − hᵢ|`, which is
/// negligible while some weight is large (`W ≥ exp(−gap² / σ²)`, `gap` the farthest
/// `y` gets from its nearest height) and at most `|r̄| · (2 far / σ²) / 4` otherwise.
fn radial_slope(r: &[f64], h: &[f64], sigma: f64, (ylo, yhi): (f64, f64)) -> f64 {
    let spread = |v: &[f64]| {
        v.iter().fold(f64::MIN, |m, x| m.max(*x)) - v.iter().fold(f64::MAX, |m, x| m.min(*x))
    };
    if r.is_empty() {
        return 0.0;
    }
    let s2 = sigma * sigma + 1e-12;
    let mean = spread(r) * spread(h) / (2.0 * s2);
    let far = h
        .iter()
        .map(|hi| (ylo - hi).abs().max((yhi - hi).abs()))
        .fold(0.0, f64::max);
    let nearest = |y: f64| h.iter().map(|hi| (y - hi).abs()).fold(f64::MAX, f64::min);
    // The farthest from its nearest height a y of the range gets: at an end, or
    // midway between two neighbouring heights inside the range.
    let mut sorted = h.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut gap = nearest(ylo).max(nearest(yhi));
    for w in sorted.windows(2) {
        let mid = (w[0] + w[1]) / 2.0;
        if (ylo..=yhi).contains(&mid) {
            gap = gap.max(nearest(mid));
        }
    }
    let rmax = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let w_min = (-gap * gap / s2).exp();
    let eps = 1e-30;
    let share = if w_min > 0.0 {
        (eps * w_min / (eps + w_min).powi(2)).min(0.25)
    } else {
        0.25
    };
    mean + rmax * 2.0 * far / s2 * share
}

/// The nearest a point of the rectangle `[x] × [z]` comes to the y axis.
fn distance_to_axis(x: (f64, f64), z: (f64, f64)) -> f64 {
    abs_range(x).0.hypot(abs_range(z).0)
}

fn axis_index(axis: &crate::Axis) -> usize {
    match axis {
        crate::Axis::X => 0,
        crate::Axis::Y => 1,
        crate::Axis::Z => 2,
    }
}

/// The two axes a rotation about `axis` turns.
fn plane_of(axis: &crate::Axis) -> (usize, usize) {
    match axis {
        crate::Axis::X => (1, 2),
        crate::Axis::Y => (0, 2),
        crate::Axis::Z => (0, 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Model;
    use crate::builder::*;

    /// The steepest central-difference slope on a fine lattice of the region: a lower
    /// estimate of the true bound, which the proven one must not undercut.
    fn measured(model: &Model, region: &Region, n: usize) -> f64 {
        let theta = model.defaults();
        let h = 1e-4;
        let mut worst = 0.0f64;
        let dim = model.dim as usize;
        let at = |i: usize, k: usize| {
            let t = (i as f64 + 0.5) / n as f64;
            region.lo[k] + t * (region.hi[k] - region.lo[k])
        };
        let count = n.pow(dim as u32);
        for idx in 0..count {
            let mut p = [0.0; 3];
            let mut rest = idx;
            for k in 0..dim {
                p[k] = at(rest % n, k);
                rest /= n;
            }
            let mut g2 = 0.0;
            for k in 0..dim {
                let (mut a, mut b) = (p, p);
                a[k] += h;
                b[k] -= h;
                let d = (model.eval_f64(&theta, &a) - model.eval_f64(&theta, &b)) / (2.0 * h);
                g2 += d * d;
            }
            worst = worst.max(g2.sqrt());
        }
        worst
    }

    fn model(shape: Shape) -> Model {
        Model::new("m", "m", vec![], shape).unwrap()
    }

    #[test]
    fn warps_are_bounded_by_their_stretch_over_the_region() {
        let cases = [
            cuboid([0.8, 0.8, 0.02]).twist(40.0),
            cuboid([0.8, 0.02, 0.3]).bend(6.0),
            sphere(0.3).shear(5.0),
            sphere(0.4).stretch([2.0, 0.5, 1.0]),
            sphere(0.3).lerp(cuboid([0.2, 0.2, 0.2]), 1.7),
            sphere(0.3).translate([0.2, 0.1, 0.0]).twist(3.0).bend(2.0),
        ];
        for shape in cases {
            let m = model(shape);
            let region = Region::cube(3, 1.0);
            let proven = m.tree().slope_bound(&m.defaults(), &region).unwrap();
            let seen = measured(&m, &region, 24);
            assert!(
                proven >= seen * 0.999,
                "{m:?}: proven {proven} < measured {seen}"
            );
            // Not vacuous: within a modest factor of what the field does.
            assert!(proven < 50.0 * seen.max(1.0), "{proven} vs {seen}");
        }
    }

    #[test]
    fn every_builtin_model_is_bounded_where_it_is_meshed() {
        for f in crate::families::all() {
            let m = (f.build)();
            let region = Region::cube(m.dim, 1.0);
            let Some(proven) = m.tree().slope_bound(&m.defaults(), &region) else {
                continue;
            };
            let seen = measured(&m, &region, if m.dim == 3 { 24 } else { 200 });
            assert!(
                proven >= seen * 0.999,
                "{}: proven {proven} < measured {seen}",
                f.name
            );
        }
    }

    #[test]
    fn a_polar_repetition_proves_nothing() {
        let m = model(sphere(0.1).translate([0.5, 0.0, 0.0]).polar_repeat(5));
        assert_eq!(m.tree().slope_bound(&[], &Region::cube(3, 1.0)), None);
    }
}
