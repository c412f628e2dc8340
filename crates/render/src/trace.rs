//! Sphere tracing of a 3D field, batched over all pixels so that neural fields
//! are evaluated in large batches.

use crate::Sdf;
use image::{Rgb, RgbImage};

/// An orbit camera looking at `target`.
#[derive(Clone, Debug)]
pub struct Camera {
    /// Azimuth about the y axis, degrees (0 looks along −z).
    pub orbit_deg: f32,
    /// Elevation above the xz plane, degrees.
    pub elevation_deg: f32,
    pub distance: f32,
    pub target: [f32; 3],
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            orbit_deg: 35.0,
            elevation_deg: 20.0,
            distance: 3.2,
            target: [0.0; 3],
            fov_deg: 40.0,
        }
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f32; 3]) -> [f32; 3] {
    let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt().max(1e-12);
    [a[0] / l, a[1] / l, a[2] / l]
}
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Camera {
    pub fn eye(&self) -> [f32; 3] {
        let (a, e) = (self.orbit_deg.to_radians(), self.elevation_deg.to_radians());
        [
            self.target[0] + self.distance * e.cos() * a.sin(),
            self.target[1] + self.distance * e.sin(),
            self.target[2] + self.distance * e.cos() * a.cos(),
        ]
    }

    /// Orthonormal (right, up, forward) of the view.
    pub fn basis(&self) -> ([f32; 3], [f32; 3], [f32; 3]) {
        let f = norm(sub(self.target, self.eye()));
        let r = norm(cross(f, [0.0, 1.0, 0.0]));
        let u = cross(r, f);
        (r, u, f)
    }

    /// The ray through pixel (px, py) of a w × h image: (origin, direction).
    pub fn ray(&self, px: f32, py: f32, w: u32, h: u32) -> ([f32; 3], [f32; 3]) {
        let (r, u, f) = self.basis();
        let t = (self.fov_deg.to_radians() * 0.5).tan();
        let sx = (2.0 * px / w as f32 - 1.0) * t * w as f32 / h as f32;
        let sy = (1.0 - 2.0 * py / h as f32) * t;
        let d = norm([0, 1, 2].map(|k| f[k] + sx * r[k] + sy * u[k]));
        (self.eye(), d)
    }

    /// Projects a world point to pixel coordinates (None behind the camera).
    pub fn project(&self, p: [f32; 3], w: u32, h: u32) -> Option<[f32; 2]> {
        let (r, u, f) = self.basis();
        let d = sub(p, self.eye());
        let z = dot(d, f);
        if z <= 1e-6 {
            return None;
        }
        let t = (self.fov_deg.to_radians() * 0.5).tan();
        let sx = dot(d, r) / z / (t * w as f32 / h as f32);
        let sy = dot(d, u) / z / t;
        Some([(sx + 1.0) * 0.5 * w as f32, (1.0 - sy) * 0.5 * h as f32])
    }
}

/// Sphere-traces the zero set inside the unit-ball-sized domain and shades it by
/// its normals (central differences). `step_scale` < 1 makes tracing safe for
/// fields that are not exact distances (smooth blends, neural fields).
pub fn trace_image(sdf: &dyn Sdf, cam: &Camera, w: u32, h: u32, colour: [u8; 3]) -> RgbImage {
    let n = (w * h) as usize;
    let mut origin = Vec::with_capacity(n);
    let mut dir = Vec::with_capacity(n);
    for y in 0..h {
        for x in 0..w {
            let (o, d) = cam.ray(x as f32 + 0.5, y as f32 + 0.5, w, h);
            origin.push(o);
            dir.push(d);
        }
    }
    // Start each ray where it enters the ball of radius 1.1 around the target.
    let mut t = vec![f32::INFINITY; n];
    let mut t_far = vec![0.0f32; n];
    for i in 0..n {
        let oc = sub(origin[i], cam.target);
        let b = dot(oc, dir[i]);
        let c = dot(oc, oc) - 1.1 * 1.1;
        let disc = b * b - c;
        if disc > 0.0 {
            t[i] = (-b - disc.sqrt()).max(0.0);
            t_far[i] = -b + disc.sqrt();
        }
    }
    let mut active: Vec<usize> = (0..n).filter(|&i| t[i].is_finite()).collect();
    let mut hit = vec![false; n];
    let mut pts = Vec::new();
    let mut vals = Vec::new();
    for _ in 0..160 {
        if active.is_empty() {
            break;
        }
        pts.clear();
        pts.extend(
            active
                .iter()
                .map(|&i| [0, 1, 2].map(|k| origin[i][k] + t[i] * dir[i][k])),
        );
        vals.resize(pts.len(), 0.0);
        sdf.eval_batch(&pts, &mut vals);
        let mut next = Vec::with_capacity(active.len());
        for (j, &i) in active.iter().enumerate() {
            let v = vals[j];
            if !v.is_finite() {
                continue;
            }
            if v.abs() < 5e-4 * t[i].max(1.0) {
                hit[i] = true;
                continue;
            }
            t[i] += v.max(-0.05) * 0.8;
            if t[i] <= t_far[i] {
                next.push(i);
            }
        }
        active = next;
    }
    let hits: Vec<usize> = (0..n).filter(|&i| hit[i]).collect();
    let e = 1e-3f32;
    let mut probe = Vec::with_capacity(hits.len() * 6);
    for &i in &hits {
        let p = [0, 1, 2].map(|k| origin[i][k] + t[i] * dir[i][k]);
        for k in 0..3 {
            for s in [e, -e] {
                let mut q = p;
                q[k] += s;
                probe.push(q);
            }
        }
    }
    let mut pv = vec![0.0; probe.len()];
    sdf.eval_batch(&probe, &mut pv);
    let mut img = RgbImage::from_pixel(w, h, Rgb(crate::BACKGROUND));
    for (j, &i) in hits.iter().enumerate() {
        let g = [0, 1, 2].map(|k| pv[j * 6 + 2 * k] - pv[j * 6 + 2 * k + 1]);
        img.put_pixel(i as u32 % w, i as u32 / w, Rgb(shade(g, dir[i], colour)));
    }
    img
}

/// The colour of a surface point with gradient `g` seen along `dir`: ambient, diffuse
/// from a fixed light, a rim and a specular highlight.
pub(crate) fn shade(g: [f32; 3], dir: [f32; 3], colour: [u8; 3]) -> [u8; 3] {
    let light = norm([0.4, 0.8, 0.5]);
    let nrm = norm(g);
    let diffuse = dot(nrm, light).max(0.0);
    let rim = (1.0 - dot(nrm, [-dir[0], -dir[1], -dir[2]]).abs()).powi(2) * 0.2;
    let half = norm(sub(light, dir));
    let spec = dot(nrm, half).max(0.0).powi(40) * 0.35;
    let shade = 0.22 + 0.7 * diffuse + rim;
    colour.map(|c| ((c as f32 * shade + 255.0 * spec).min(255.0)) as u8)
}
