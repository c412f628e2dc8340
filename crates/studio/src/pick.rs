//! Picking: a click becomes a point on the surface `f(θ, x) = 0`.
//!
//! 2D: Newton steps from the click, `x ← x − f ∇f / |∇f|²` (∇f from
//! [`Sdf::gradient_batch`]), accepted if the surface point is within the snap radius
//! of the click. 3D: where the page's ray met its mesh (within a mesh cell of the
//! surface), the same Newton steps ([`snap_3d`]); without a mesh, the camera ray
//! through the pixel, sampled in one batch for its first outside-to-inside crossing,
//! refined by bisection, then Newton ([`pick_3d`]).

use idrag_render::{Camera, Sdf, first_entry};

/// A picked surface point and its unit normal `∇f / |∇f|`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Picked {
    pub point: Vec<f64>,
    pub normal: Vec<f64>,
    /// `|f|` at the point (≈ 0).
    pub value: f64,
}

/// Value and gradient at `x` (the field's own gradient: analytic for decoders, central
/// differences for fields without one).
fn value_gradient(sdf: &dyn Sdf, x: [f32; 3]) -> (f32, [f32; 3]) {
    let (mut v, mut g) = ([0.0], [[0.0; 3]]);
    sdf.gradient_batch(&[x], &mut v, &mut g);
    (v[0], g[0])
}

/// Newton steps onto the zero set from `x` ([`idrag_sdf::newton`], on the field's
/// own gradient); `None` if the gradient vanishes or the steps do not settle.
fn newton(sdf: &dyn Sdf, x: [f32; 3], dim: usize) -> Option<([f32; 3], f32, [f32; 3])> {
    let point = |p: &[f64]| {
        let mut q = [0.0f32; 3];
        for k in 0..dim {
            q[k] = p[k] as f32;
        }
        q
    };
    let mut at = |p: &[f64]| {
        let (v, g) = value_gradient(sdf, point(p));
        (v as f64, g[..dim].iter().map(|&c| c as f64).collect())
    };
    let start: Vec<f64> = x[..dim].iter().map(|&v| v as f64).collect();
    let p = idrag_sdf::newton(&mut at, &start, &idrag_sdf::Newton::default());
    // The field is f32: its last steps may stall a little short of the tolerance.
    let settled =
        p.arrived() || (p.end == idrag_sdf::NewtonEnd::Steps && p.value.abs() < 1e-4 * p.slope());
    settled.then(|| {
        let x = point(&p.x);
        let (f, g) = value_gradient(sdf, x);
        (x, f, g)
    })
}

fn picked(x: [f32; 3], f: f32, g: [f32; 3], dim: usize) -> Picked {
    let n = g[..dim].iter().map(|v| v * v).sum::<f32>().sqrt();
    Picked {
        point: x[..dim].iter().map(|&v| v as f64).collect(),
        normal: g[..dim].iter().map(|&v| (v / n) as f64).collect(),
        value: f.abs() as f64,
    }
}

/// The surface point of a 2D field nearest to `click`, if within `radius` of it.
pub fn snap_2d(sdf: &dyn Sdf, click: [f64; 2], radius: f64) -> Option<Picked> {
    let start = [click[0] as f32, click[1] as f32, 0.0];
    let (x, f, g) = newton(sdf, start, 2)?;
    let moved = ((x[0] - start[0]).powi(2) + (x[1] - start[1]).powi(2)).sqrt() as f64;
    (moved <= radius).then(|| picked(x, f, g, 2))
}

/// How far a 3D hit on the page's mesh may be from the surface: a few mesh cells.
pub const SNAP_3D: f32 = 0.05;

/// The surface point Newton reaches from `hit` (a point on the page's mesh), if it
/// is within [`SNAP_3D`] of it.
pub fn snap_3d(sdf: &dyn Sdf, hit: [f32; 3]) -> Option<Picked> {
    let (x, f, g) = newton(sdf, hit, 3)?;
    let moved = (0..3).map(|k| (x[k] - hit[k]).powi(2)).sum::<f32>().sqrt();
    (moved <= SNAP_3D).then(|| picked(x, f, g, 3))
}

/// The first surface point along the camera ray through pixel (px, py) of a
/// w × h view, inside the ball of radius 1.1 around the camera's target.
pub fn pick_3d(sdf: &dyn Sdf, cam: &Camera, px: f32, py: f32, w: u32, h: u32) -> Option<Picked> {
    let (o, d) = cam.ray(px, py, w, h);
    let oc = [0, 1, 2].map(|k| o[k] - cam.target[k]);
    let b: f32 = (0..3).map(|k| oc[k] * d[k]).sum();
    let c: f32 = (0..3).map(|k| oc[k] * oc[k]).sum::<f32>() - 1.1 * 1.1;
    let disc = b * b - c;
    if disc <= 0.0 {
        return None;
    }
    let (t0, t1) = ((-b - disc.sqrt()).max(0.0), -b + disc.sqrt());
    let (o64, d64) = (o.map(f64::from), d.map(f64::from));
    // Sample densely enough (≈ 0.004 apart) not to step over a thin part, then
    // narrow the interval twice by 16.
    let mut bracket = first_entry(sdf, o64, d64, t0 as f64, t1 as f64, 640)?;
    for _ in 0..2 {
        let [lo, hi] = bracket.t;
        bracket = first_entry(sdf, o64, d64, lo, hi, 16).unwrap_or(bracket);
    }
    let t = 0.5 * (bracket.t[0] + bracket.t[1]);
    let start = [0, 1, 2].map(|k| (o64[k] + t * d64[k]) as f32);
    let (x, f, g) = newton(sdf, start, 3)?;
    let moved = (0..3)
        .map(|k| (x[k] - start[k]).powi(2))
        .sum::<f32>()
        .sqrt();
    (moved < 0.02).then(|| picked(x, f, g, 3))
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_render::FnSdf;

    fn sphere(r: f32) -> FnSdf<impl Fn([f32; 3]) -> f32 + Sync> {
        FnSdf::new(3, move |p: [f32; 3]| {
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r
        })
    }

    #[test]
    fn a_click_near_a_circle_snaps_to_its_nearest_point() {
        // Not an exact distance (|∇f| = 2r on the circle), so Newton needs several steps.
        let circle = FnSdf::new(2, |p: [f32; 3]| p[0] * p[0] + p[1] * p[1] - 0.25);
        let p = snap_2d(&circle, [0.3, 0.4], 0.1).expect("within 0.1");
        let r = (p.point[0].hypot(p.point[1]) - 0.5).abs();
        assert!(r < 1e-5, "off the circle by {r}");
        assert!(
            (p.point[0] / p.point[1] - 0.75).abs() < 1e-4,
            "{:?}",
            p.point
        );
        assert!((p.normal[0] - 0.6).abs() < 1e-3 && (p.normal[1] - 0.8).abs() < 1e-3);
        assert!(
            snap_2d(&circle, [0.0, 0.0], 0.1).is_none(),
            "the centre is 0.5 away"
        );
    }

    #[test]
    fn the_ray_through_the_centre_pixel_hits_the_sphere_facing_the_camera() {
        let cam = Camera::default();
        let p = pick_3d(&sphere(0.5), &cam, 64.0, 64.0, 128, 128).expect("a hit");
        let eye = cam.eye();
        let e = eye.iter().map(|v| v * v).sum::<f32>().sqrt();
        for k in 0..3 {
            // The nearest point of the sphere to the eye is 0.5 · eye / |eye|.
            assert!(
                (p.point[k] - (0.5 * eye[k] / e) as f64).abs() < 1e-4,
                "{:?}",
                p.point
            );
            assert!((p.normal[k] - (eye[k] / e) as f64).abs() < 1e-3);
        }
        assert!(
            pick_3d(&sphere(0.5), &cam, 2.0, 2.0, 128, 128).is_none(),
            "a corner misses"
        );
    }

    #[test]
    fn a_hit_near_the_sphere_snaps_onto_it_along_its_normal() {
        let p = snap_3d(&sphere(0.5), [0.3, 0.4 * 1.02, 0.0]).expect("a snap");
        let r = p.point.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((r - 0.5).abs() < 1e-5, "{:?}", p.point);
        assert!(
            (p.normal[0] - p.point[0] / r).abs() < 1e-3,
            "{:?}",
            p.normal
        );
        assert!(
            snap_3d(&sphere(0.5), [0.0, 0.0, 0.2]).is_none(),
            "0.3 inside"
        );
    }
}
