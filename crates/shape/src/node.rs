//! The shape tree: primitives and operators over signed distance fields.
//!
//! Conventions (docs/method.md, "Fields"): negative inside, zero on the surface. Points are
//! evaluated as three coordinates; 2D shapes read only `x` and `y`. Primitives
//! give exact Euclidean distances; CSG, smooth blends, non-uniform scales and
//! warps (bend, twist) give bounds or smooth approximations, which is why the
//! dataset generator re-distances a model's zero set (datasets-gen).
//!
//! Formulas follow Inigo Quilez's distance-function catalogue; the smooth
//! minimum is the cubic one, `min(a, b) − h³k/6` with `h = max(k − |a − b|, 0)/k`,
//! which is C² so that curvatures (docs/method.md, "Derivatives") stay continuous across blends.

use crate::ShapeError;
use crate::expr::Scalar;
use crate::real::Real;
use serde::{Deserialize, Serialize};

/// `scale.by`: one scalar (`2`, `"k"`) or a list of them.
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<Scalar>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        Many(Vec<Scalar>),
        One(Scalar),
    }
    match Raw::deserialize(d).map_err(|_| {
        serde::de::Error::custom("expected a factor (a number or an expression) or a list of them")
    })? {
        Raw::Many(v) => Ok(v),
        Raw::One(s) => Ok(vec![s]),
    }
}

/// A point (or a batch of points) with three coordinates.
pub type P3<R> = [R; 3];

/// A coordinate axis, for rotations and mirrors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    X,
    Y,
    Z,
}

/// A node of a procedural implicit model. Every number is a [`Scalar`] over the
/// model's parameters; vectors have 2 entries in 2D and 3 in 3D.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    // ---- 2D primitives -------------------------------------------------
    /// Disc of `radius` about the origin.
    Circle {
        radius: Scalar,
    },
    /// Axis-aligned rectangle with half sizes `half`.
    Rect {
        half: Vec<Scalar>,
    },
    /// Rectangle with half sizes `half` whose corners are rounded by `radius`.
    RoundedRect {
        half: Vec<Scalar>,
        radius: Scalar,
    },
    /// 2D capsule: the points within `radius` of the segment `a`–`b`.
    Segment {
        a: Vec<Scalar>,
        b: Vec<Scalar>,
        radius: Scalar,
    },
    /// Simple polygon (any winding), exact distance with the even-odd sign.
    Polygon {
        points: Vec<Vec<Scalar>>,
    },
    /// `|x| − r(y)`: a profile for [`Shape::Revolve`] whose radius `r(y)` is a smooth
    /// (Gaussian-weighted) blend of `radii` placed at `heights`, spread `spread`.
    RadialProfile {
        heights: Vec<Scalar>,
        radii: Vec<Scalar>,
        spread: Scalar,
    },
    // ---- 3D primitives -------------------------------------------------
    Sphere {
        radius: Scalar,
    },
    /// Axis-aligned box with half sizes `half`.
    Box {
        half: Vec<Scalar>,
    },
    /// Box with half sizes `half` (outer), edges rounded by `radius`.
    RoundedBox {
        half: Vec<Scalar>,
        radius: Scalar,
    },
    /// The points within `radius` of the segment `a`–`b`.
    Capsule {
        a: Vec<Scalar>,
        b: Vec<Scalar>,
        radius: Scalar,
    },
    /// Infinite cylinder of `radius` along the y axis.
    Cylinder {
        radius: Scalar,
    },
    /// Cylinder of `radius` along y, from `-half_height` to `half_height`.
    CappedCylinder {
        radius: Scalar,
        half_height: Scalar,
    },
    /// Truncated cone along y: radius `bottom` at `-half_height`, `top` at `half_height`.
    Cone {
        bottom: Scalar,
        top: Scalar,
        half_height: Scalar,
    },
    /// Torus about the y axis: its equator, of radius `major`, lies in the plane y = 0.
    Torus {
        major: Scalar,
        minor: Scalar,
    },
    /// Half-space `n·p ≤ offset` with `n = normal/|normal|` (2 or 3 entries).
    Plane {
        normal: Vec<Scalar>,
        offset: Scalar,
    },
    // ---- Booleans ------------------------------------------------------
    Union {
        children: Vec<Shape>,
    },
    Intersection {
        children: Vec<Shape>,
    },
    Difference {
        a: Box<Shape>,
        b: Box<Shape>,
    },
    SmoothUnion {
        children: Vec<Shape>,
        k: Scalar,
    },
    SmoothIntersection {
        children: Vec<Shape>,
        k: Scalar,
    },
    SmoothDifference {
        a: Box<Shape>,
        b: Box<Shape>,
        k: Scalar,
    },
    // ---- Transforms and warps -----------------------------------------
    Translate {
        by: Vec<Scalar>,
        child: Box<Shape>,
    },
    /// Rotation by `angle` radians about `axis` (2D shapes: `z`).
    Rotate {
        axis: Axis,
        angle: Scalar,
        child: Box<Shape>,
    },
    /// Scale by one factor (exact) or per axis (a distance bound). A model file gives
    /// the factor as a number or expression, or a list.
    Scale {
        #[serde(deserialize_with = "one_or_many")]
        by: Vec<Scalar>,
        child: Box<Shape>,
    },
    /// Shear `x += k y` (2D slant, italics).
    Shear {
        k: Scalar,
        child: Box<Shape>,
    },
    /// Bend in the xy plane: the x axis curls with curvature `k`.
    Bend {
        k: Scalar,
        child: Box<Shape>,
    },
    /// Twist about the y axis by `k` radians per unit of height.
    Twist {
        k: Scalar,
        child: Box<Shape>,
    },
    /// Mirror: the child sees `|coordinate|` along `axis`.
    Mirror {
        axis: Axis,
        child: Box<Shape>,
    },
    /// `count` copies of the child around the y axis (the child's copy 0 sits on +x).
    PolarRepeat {
        count: u32,
        child: Box<Shape>,
    },
    // ---- Field operators ----------------------------------------------
    /// Offset outward by `radius` (rounds edges).
    Round {
        radius: Scalar,
        child: Box<Shape>,
    },
    /// A shell of half thickness `thickness` around the child's surface.
    Shell {
        thickness: Scalar,
        child: Box<Shape>,
    },
    /// `(1 − t) a + t b`.
    Lerp {
        a: Box<Shape>,
        b: Box<Shape>,
        t: Scalar,
    },
    /// `Σ wᵢ fᵢ / Σ wᵢ`: interpolation between several fields.
    Mix {
        children: Vec<Shape>,
        weights: Vec<Scalar>,
    },
    // ---- Dimension changes --------------------------------------------
    /// 3D solid of revolution about y of a 2D profile in the (ρ − offset, y) plane.
    Revolve {
        offset: Scalar,
        profile: Box<Shape>,
    },
    /// 3D extrusion along z, from `-half_height` to `half_height`, of a 2D profile.
    Extrude {
        half_height: Scalar,
        profile: Box<Shape>,
    },
}

/// `sqrt(Σ vᵢ² + ε)`; the ε keeps the derivative finite at 0.
fn length<R: Real>(v: &[R]) -> R {
    let mut s = v[0].clone().sq();
    for x in &v[1..] {
        s = s + x.clone().sq();
    }
    s.add_c(1e-12).sqrt()
}

fn dot<R: Real>(a: &[R], b: &[R]) -> R {
    let mut s = a[0].clone() * b[0].clone();
    for (x, y) in a[1..].iter().zip(&b[1..]) {
        s = s + x.clone() * y.clone();
    }
    s
}

/// Cubic smooth minimum (C²), `k` the blend radius.
pub fn smin<R: Real>(a: R, b: R, k: R) -> R {
    let k6 = k.abs().add_c(1e-9).mul_c(6.0);
    let h = (k6.clone() - (a.clone() - b.clone()).abs()).relu() / k6.clone();
    a.min(b) - h.clone() * h.clone() * h * k6.mul_c(1.0 / 6.0)
}

/// Cubic smooth maximum.
pub fn smax<R: Real>(a: R, b: R, k: R) -> R {
    -smin(-a, -b, k)
}

/// `(lo, x, hi)` clamp with tensor bounds.
fn clamp01<R: Real>(x: R) -> R {
    x.clamp(0.0, 1.0)
}

/// `d` of a box with half sizes given by `q = |p| − b`: exact outside and inside.
fn box_from_q<R: Real>(q: &[R]) -> R {
    let outside: Vec<R> = q.iter().map(|v| v.clone().relu()).collect();
    let mut inner = q[0].clone();
    for v in &q[1..] {
        inner = inner.max(v.clone());
    }
    let zero = inner.lit(0.0);
    length(&outside) + inner.min(zero)
}

impl Shape {
    /// Evaluates the field at `p` with parameter values `theta`.
    pub fn eval<R: Real>(&self, theta: &[R], p: &P3<R>) -> R {
        let like = &p[0];
        let s = |v: &Scalar| v.eval(theta, like);
        let vecn = |v: &[Scalar]| -> Vec<R> { v.iter().map(|x| x.eval(theta, like)).collect() };
        let [x, y, z] = p.clone();
        match self {
            Shape::Circle { radius } => length(&[x, y]) - s(radius),
            Shape::Rect { half } => {
                let b = vecn(half);
                box_from_q(&[x.abs() - b[0].clone(), y.abs() - b[1].clone()])
            }
            Shape::RoundedRect { half, radius } => {
                let (b, r) = (vecn(half), s(radius));
                box_from_q(&[
                    x.abs() - b[0].clone() + r.clone(),
                    y.abs() - b[1].clone() + r.clone(),
                ]) - r
            }
            Shape::Segment { a, b, radius } => segment(&[x, y], &vecn(a), &vecn(b)) - s(radius),
            Shape::Polygon { points } => {
                let pts: Vec<Vec<R>> = points.iter().map(|q| vecn(q)).collect();
                polygon(&x, &y, &pts)
            }
            Shape::RadialProfile {
                heights,
                radii,
                spread,
            } => {
                let sp = s(spread);
                let inv = (sp.clone() * sp).add_c(1e-12);
                let mut num = x.lit(0.0);
                let mut den = x.lit(1e-30);
                for (h, r) in heights.iter().zip(radii) {
                    let w = (-(y.clone() - s(h)).sq() / inv.clone()).exp();
                    num = num + w.clone() * s(r);
                    den = den + w;
                }
                x.abs() - num / den
            }
            Shape::Sphere { radius } => length(&[x, y, z]) - s(radius),
            Shape::Box { half } => {
                let b = vecn(half);
                box_from_q(&[
                    x.abs() - b[0].clone(),
                    y.abs() - b[1].clone(),
                    z.abs() - b[2].clone(),
                ])
            }
            Shape::RoundedBox { half, radius } => {
                let (b, r) = (vecn(half), s(radius));
                box_from_q(&[
                    x.abs() - b[0].clone() + r.clone(),
                    y.abs() - b[1].clone() + r.clone(),
                    z.abs() - b[2].clone() + r.clone(),
                ]) - r
            }
            Shape::Capsule { a, b, radius } => segment(&[x, y, z], &vecn(a), &vecn(b)) - s(radius),
            Shape::Cylinder { radius } => length(&[x, z]) - s(radius),
            Shape::CappedCylinder {
                radius,
                half_height,
            } => box_from_q(&[length(&[x, z]) - s(radius), y.abs() - s(half_height)]),
            Shape::Cone {
                bottom,
                top,
                half_height,
            } => cone(length(&[x, z]), y, s(bottom), s(top), s(half_height)),
            Shape::Torus { major, minor } => length(&[length(&[x, z]) - s(major), y]) - s(minor),
            Shape::Plane { normal, offset } => {
                let n = vecn(normal);
                let pts: Vec<R> = [x, y, z].into_iter().take(n.len()).collect();
                dot(&pts, &n) / length(&n) - s(offset)
            }
            Shape::Union { children } => fold(children, theta, p, |a, b| a.min(b)),
            Shape::Intersection { children } => fold(children, theta, p, |a, b| a.max(b)),
            Shape::Difference { a, b } => a.eval(theta, p).max(-b.eval(theta, p)),
            Shape::SmoothUnion { children, k } => {
                let k = s(k);
                fold(children, theta, p, |a, b| smin(a, b, k.clone()))
            }
            Shape::SmoothIntersection { children, k } => {
                let k = s(k);
                fold(children, theta, p, |a, b| smax(a, b, k.clone()))
            }
            Shape::SmoothDifference { a, b, k } => smax(a.eval(theta, p), -b.eval(theta, p), s(k)),
            Shape::Translate { by, child } => {
                let t = vecn(by);
                let mut q = p.clone();
                for (qi, ti) in q.iter_mut().zip(t) {
                    *qi = qi.clone() - ti;
                }
                child.eval(theta, &q)
            }
            Shape::Rotate { axis, angle, child } => {
                // The child sees the point rotated by −angle.
                let a = s(angle);
                let (c, sn) = (a.clone().cos(), a.sin());
                let rot = |u: R, v: R| {
                    (
                        c.clone() * u.clone() + sn.clone() * v.clone(),
                        c.clone() * v - sn.clone() * u,
                    )
                };
                let q = match axis {
                    Axis::Z => {
                        let (u, v) = rot(x, y);
                        [u, v, z]
                    }
                    Axis::X => {
                        let (u, v) = rot(y, z);
                        [x, u, v]
                    }
                    Axis::Y => {
                        let (u, v) = rot(z, x);
                        [v, y, u]
                    }
                };
                child.eval(theta, &q)
            }
            Shape::Scale { by, child } => {
                let f = vecn(by);
                // A negative factor mirrors: the child sees `p / s`, and distances
                // scale by `|s|` (by the smallest `|sᵢ|` per axis, a distance bound).
                if f.len() == 1 {
                    let k = f[0].clone();
                    let q = [x / k.clone(), y / k.clone(), z / k.clone()];
                    child.eval(theta, &q) * k.abs()
                } else {
                    let mut q = p.clone();
                    let mut m = f[0].clone().abs();
                    for (qi, fi) in q.iter_mut().zip(&f) {
                        *qi = qi.clone() / fi.clone();
                        m = m.min(fi.clone().abs());
                    }
                    child.eval(theta, &q) * m
                }
            }
            Shape::Shear { k, child } => {
                let q = [x - s(k) * y.clone(), y, z];
                child.eval(theta, &q)
            }
            Shape::Bend { k, child } => {
                let a = s(k) * x.clone();
                let (c, sn) = (a.clone().cos(), a.sin());
                let q = [
                    c.clone() * x.clone() - sn.clone() * y.clone(),
                    sn * x + c * y,
                    z,
                ];
                child.eval(theta, &q)
            }
            Shape::Twist { k, child } => {
                let a = s(k) * y.clone();
                let (c, sn) = (a.clone().cos(), a.sin());
                let q = [
                    c.clone() * x.clone() - sn.clone() * z.clone(),
                    y,
                    sn * x + c * z,
                ];
                child.eval(theta, &q)
            }
            Shape::Mirror { axis, child } => {
                let q = match axis {
                    Axis::X => [x.abs(), y, z],
                    Axis::Y => [x, y.abs(), z],
                    Axis::Z => [x, y, z.abs()],
                };
                child.eval(theta, &q)
            }
            Shape::PolarRepeat { count, child } => {
                let sector = std::f64::consts::TAU / (*count).max(1) as f64;
                let r = length(&[x.clone(), z.clone()]);
                let ang = z.atan2(x);
                // Angle folded into (−sector/2, sector/2].
                let t = ang.mul_c(1.0 / sector).add_c(0.5);
                let a = (t.clone() - t.floor()).add_c(-0.5).mul_c(sector);
                let q = [r.clone() * a.clone().cos(), y, r * a.sin()];
                child.eval(theta, &q)
            }
            Shape::Round { radius, child } => child.eval(theta, p) - s(radius),
            Shape::Shell { thickness, child } => child.eval(theta, p).abs() - s(thickness),
            Shape::Lerp { a, b, t } => {
                let t = s(t);
                let one_minus = (-t.clone()).add_c(1.0);
                one_minus * a.eval(theta, p) + t * b.eval(theta, p)
            }
            Shape::Mix { children, weights } => {
                let mut num = x.lit(0.0);
                let mut den = x.lit(1e-12);
                for (c, w) in children.iter().zip(weights) {
                    let w = s(w);
                    num = num + w.clone() * c.eval(theta, p);
                    den = den + w;
                }
                num / den
            }
            Shape::Revolve { offset, profile } => {
                let rho = length(&[x, z.clone()]) - s(offset);
                profile.eval(theta, &[rho, y, z.lit(0.0)])
            }
            Shape::Extrude {
                half_height,
                profile,
            } => {
                let d = profile.eval(theta, &[x, y, z.lit(0.0)]);
                box_from_q(&[d, z.abs() - s(half_height)])
            }
        }
    }

    /// The dimension this node works in (2 or 3), checking its children agree.
    pub fn dim(&self) -> Result<u8, ShapeError> {
        let want = |v: &Vec<Scalar>, n: usize, what: &str| {
            if v.len() == n {
                Ok(())
            } else {
                Err(ShapeError::Invalid(format!(
                    "{what} has {} entries, expected {n}",
                    v.len()
                )))
            }
        };
        let children_dim = |cs: &[&Shape], what: &str| -> Result<u8, ShapeError> {
            let mut d = None;
            for c in cs {
                let e = c.dim()?;
                if d.is_some_and(|d| d != e) {
                    return Err(ShapeError::Invalid(format!(
                        "`{what}` mixes 2D and 3D children"
                    )));
                }
                d = Some(e);
            }
            d.ok_or_else(|| ShapeError::Invalid(format!("`{what}` has no children")))
        };
        let vec_dim = |v: &Vec<Scalar>, what: &str| match v.len() {
            2 => Ok(2),
            3 => Ok(3),
            n => Err(ShapeError::Invalid(format!(
                "{what} has {n} entries, expected 2 or 3"
            ))),
        };
        Ok(match self {
            Shape::Circle { .. } | Shape::RadialProfile { .. } => 2,
            Shape::Rect { half } | Shape::RoundedRect { half, .. } => {
                want(half, 2, "`rect` half")?;
                2
            }
            Shape::Segment { a, b, .. } => {
                want(a, 2, "`segment` a")?;
                want(b, 2, "`segment` b")?;
                2
            }
            Shape::Polygon { points } => {
                idrag_limits::POLYGON_VERTICES
                    .check("`polygon` points", points.len())
                    .map_err(|e| ShapeError::Invalid(e.to_string()))?;
                if points.len() < 3 {
                    return Err(ShapeError::Invalid(format!(
                        "`polygon` has {} points, needs at least 3",
                        points.len()
                    )));
                }
                for q in points {
                    want(q, 2, "`polygon` point")?;
                }
                2
            }
            Shape::Sphere { .. }
            | Shape::Cylinder { .. }
            | Shape::CappedCylinder { .. }
            | Shape::Cone { .. }
            | Shape::Torus { .. } => 3,
            Shape::Box { half } | Shape::RoundedBox { half, .. } => {
                want(half, 3, "`box` half")?;
                3
            }
            Shape::Capsule { a, b, .. } => {
                want(a, 3, "`capsule` a")?;
                want(b, 3, "`capsule` b")?;
                3
            }
            Shape::Plane { normal, .. } => vec_dim(normal, "`plane` normal")?,
            Shape::Union { children } => {
                children_dim(&children.iter().collect::<Vec<_>>(), "union")?
            }
            Shape::Intersection { children } => {
                children_dim(&children.iter().collect::<Vec<_>>(), "intersection")?
            }
            Shape::SmoothUnion { children, .. } => {
                children_dim(&children.iter().collect::<Vec<_>>(), "smooth_union")?
            }
            Shape::SmoothIntersection { children, .. } => {
                children_dim(&children.iter().collect::<Vec<_>>(), "smooth_intersection")?
            }
            Shape::Mix { children, weights } => {
                if children.len() != weights.len() {
                    return Err(ShapeError::Invalid(format!(
                        "`mix` has {} children and {} weights",
                        children.len(),
                        weights.len()
                    )));
                }
                children_dim(&children.iter().collect::<Vec<_>>(), "mix")?
            }
            Shape::Difference { a, b } | Shape::SmoothDifference { a, b, .. } => {
                children_dim(&[a, b], "difference")?
            }
            Shape::Lerp { a, b, .. } => children_dim(&[a, b], "lerp")?,
            Shape::Translate { by, child } => {
                let d = child.dim()?;
                want(by, d as usize, "`translate` by")?;
                d
            }
            Shape::Scale { by, child } => {
                let d = child.dim()?;
                if by.len() != 1 {
                    want(by, d as usize, "`scale` by")?;
                }
                if by
                    .iter()
                    .any(|f| matches!(f, Scalar::Const(v) if *v == 0.0))
                {
                    return Err(ShapeError::Invalid(
                        "a `scale` by 0 collapses the shape (a negative factor mirrors it)".into(),
                    ));
                }
                d
            }
            Shape::Rotate { axis, child, .. } => {
                let d = child.dim()?;
                if d == 2 && *axis != Axis::Z {
                    return Err(ShapeError::Invalid(
                        "a 2D `rotate` turns about the z axis".into(),
                    ));
                }
                d
            }
            Shape::Shear { child, .. }
            | Shape::Bend { child, .. }
            | Shape::Round { child, .. }
            | Shape::Shell { child, .. } => child.dim()?,
            Shape::Mirror { axis, child } => {
                let d = child.dim()?;
                if d == 2 && *axis == Axis::Z {
                    return Err(ShapeError::Invalid("a 2D `mirror` has no z axis".into()));
                }
                d
            }
            Shape::Twist { child, .. } | Shape::PolarRepeat { child, .. } => {
                if child.dim()? != 3 {
                    return Err(ShapeError::Invalid(
                        "`twist` and `polar_repeat` work on 3D shapes".into(),
                    ));
                }
                3
            }
            Shape::Revolve { profile, .. } | Shape::Extrude { profile, .. } => {
                if profile.dim()? != 2 {
                    return Err(ShapeError::Invalid(
                        "`revolve` and `extrude` take a 2D profile".into(),
                    ));
                }
                3
            }
        })
    }

    /// Calls `f` on every scalar of the tree (to resolve or list parameter names).
    pub fn visit_scalars_mut(
        &mut self,
        f: &mut dyn FnMut(&mut Scalar) -> Result<(), ShapeError>,
    ) -> Result<(), ShapeError> {
        let all = |v: &mut [Scalar], f: &mut dyn FnMut(&mut Scalar) -> Result<(), ShapeError>| {
            v.iter_mut().try_for_each(f)
        };
        match self {
            Shape::Circle { radius } | Shape::Sphere { radius } | Shape::Cylinder { radius } => {
                f(radius)
            }
            Shape::Rect { half } | Shape::Box { half } => all(half, f),
            Shape::RoundedRect { half, radius } | Shape::RoundedBox { half, radius } => {
                all(half, f)?;
                f(radius)
            }
            Shape::Segment { a, b, radius } | Shape::Capsule { a, b, radius } => {
                all(a, f)?;
                all(b, f)?;
                f(radius)
            }
            Shape::Polygon { points } => points.iter_mut().try_for_each(|q| all(q, f)),
            Shape::RadialProfile {
                heights,
                radii,
                spread,
            } => {
                all(heights, f)?;
                all(radii, f)?;
                f(spread)
            }
            Shape::CappedCylinder {
                radius,
                half_height,
            } => {
                f(radius)?;
                f(half_height)
            }
            Shape::Cone {
                bottom,
                top,
                half_height,
            } => {
                f(bottom)?;
                f(top)?;
                f(half_height)
            }
            Shape::Torus { major, minor } => {
                f(major)?;
                f(minor)
            }
            Shape::Plane { normal, offset } => {
                all(normal, f)?;
                f(offset)
            }
            Shape::Union { children } | Shape::Intersection { children } => {
                children.iter_mut().try_for_each(|c| c.visit_scalars_mut(f))
            }
            Shape::SmoothUnion { children, k } | Shape::SmoothIntersection { children, k } => {
                f(k)?;
                children.iter_mut().try_for_each(|c| c.visit_scalars_mut(f))
            }
            Shape::Mix { children, weights } => {
                all(weights, f)?;
                children.iter_mut().try_for_each(|c| c.visit_scalars_mut(f))
            }
            Shape::Difference { a, b } => {
                a.visit_scalars_mut(f)?;
                b.visit_scalars_mut(f)
            }
            Shape::SmoothDifference { a, b, k } | Shape::Lerp { a, b, t: k } => {
                f(k)?;
                a.visit_scalars_mut(f)?;
                b.visit_scalars_mut(f)
            }
            Shape::Translate { by, child } | Shape::Scale { by, child } => {
                all(by, f)?;
                child.visit_scalars_mut(f)
            }
            Shape::Rotate {
                angle: k, child, ..
            }
            | Shape::Shear { k, child }
            | Shape::Bend { k, child }
            | Shape::Twist { k, child }
            | Shape::Round { radius: k, child }
            | Shape::Shell {
                thickness: k,
                child,
            }
            | Shape::Revolve {
                offset: k,
                profile: child,
            }
            | Shape::Extrude {
                half_height: k,
                profile: child,
            } => {
                f(k)?;
                child.visit_scalars_mut(f)
            }
            Shape::Mirror { child, .. } | Shape::PolarRepeat { child, .. } => {
                child.visit_scalars_mut(f)
            }
        }
    }
}

fn fold<R: Real>(children: &[Shape], theta: &[R], p: &P3<R>, op: impl Fn(R, R) -> R) -> R {
    let mut it = children.iter();
    let first = it
        .next()
        .map(|c| c.eval(theta, p))
        // An empty boolean is rejected by `Shape::dim`; as a field it is "nowhere".
        .unwrap_or_else(|| p[0].lit(1e9));
    it.fold(first, |acc, c| op(acc, c.eval(theta, p)))
}

/// Distance from `p` to the segment `a`–`b`.
fn segment<R: Real>(p: &[R], a: &[R], b: &[R]) -> R {
    let pa: Vec<R> = p
        .iter()
        .zip(a)
        .map(|(p, a)| p.clone() - a.clone())
        .collect();
    let ba: Vec<R> = b
        .iter()
        .zip(a)
        .map(|(b, a)| b.clone() - a.clone())
        .collect();
    let h = clamp01(dot(&pa, &ba) / dot(&ba, &ba).add_c(1e-12));
    let d: Vec<R> = pa
        .iter()
        .zip(&ba)
        .map(|(pa, ba)| pa.clone() - ba.clone() * h.clone())
        .collect();
    length(&d)
}

/// Capped cone in the (ρ, y) half plane (Quilez's `sdCappedCone`).
fn cone<R: Real>(rho: R, y: R, r1: R, r2: R, h: R) -> R {
    // Radius of the cap nearest to the point: r1 below the middle, r2 above.
    let above = y.clone().step();
    let r_cap = r1.clone() + (r2.clone() - r1.clone()) * above;
    let ca = [
        rho.clone() - rho.clone().min(r_cap),
        y.clone().abs() - h.clone(),
    ];
    let k2 = [r2.clone() - r1, h.clone().mul_c(2.0)];
    let k1q = [r2.clone() - rho.clone(), h.clone() - y.clone()];
    let t = clamp01(dot(&k1q, &k2) / dot(&k2, &k2).add_c(1e-12));
    let cb = [
        rho - r2 + k2[0].clone() * t.clone(),
        y - h + k2[1].clone() * t,
    ];
    // Inside when cb.x < 0 and ca.y < 0.
    let inside = (-cb[0].clone()).step() * (-ca[1].clone()).step();
    let sign = (inside.mul_c(-2.0)).add_c(1.0);
    let d2 = dot(&ca, &ca).min(dot(&cb, &cb));
    sign * d2.add_c(1e-12).sqrt()
}

/// Exact distance to a polygon with the even-odd inside rule (Quilez's `sdPolygon`).
fn polygon<R: Real>(x: &R, y: &R, v: &[Vec<R>]) -> R {
    let n = v.len();
    let mut d2: Option<R> = None;
    let mut inside = x.lit(0.0);
    for i in 0..n {
        let j = (i + n - 1) % n;
        let (a, b) = (&v[i], &v[j]);
        let e = [b[0].clone() - a[0].clone(), b[1].clone() - a[1].clone()];
        let w = [x.clone() - a[0].clone(), y.clone() - a[1].clone()];
        let h = clamp01(dot(&w, &e) / dot(&e, &e).add_c(1e-12));
        let bvec = [
            w[0].clone() - e[0].clone() * h.clone(),
            w[1].clone() - e[1].clone() * h,
        ];
        let dd = dot(&bvec, &bvec);
        d2 = Some(match d2 {
            None => dd,
            Some(m) => m.min(dd),
        });
        // Crossing test of the ray to +x (even-odd rule).
        let c1 = (y.clone() - a[1].clone()).step();
        let c2 = (b[1].clone() - y.clone()).step_strict();
        let c3 = (e[0].clone() * w[1].clone() - e[1].clone() * w[0].clone()).step_strict();
        // Quilez flips the sign when all three conditions hold or none does.
        let one = x.lit(1.0);
        let all = c1.clone() * c2.clone() * c3.clone();
        let none = (one.clone() - c1) * (one.clone() - c2) * (one - c3);
        let flip = all + none;
        inside = inside.clone() + flip.clone() - inside * flip.mul_c(2.0);
    }
    let sign = (inside.mul_c(-2.0)).add_c(1.0);
    // The ε keeps derivatives finite on an edge; as sqrt(ε) it is also the value there,
    // so it is kept far below any tolerance (1e-12) instead of the usual 1e-6.
    sign * d2.expect("polygon has points").add_c(1e-24).sqrt()
}
