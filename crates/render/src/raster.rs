//! 3D views by rasterising the field's adaptive mesh and shading each pixel with the
//! field's own gradient.
//!
//! Sphere tracing ([`crate::trace_image`]) evaluates the field ~30-160 times per pixel;
//! here the field is evaluated where the surface is (the adaptive mesher of
//! `idrag-mesh`), the mesh is z-buffered, and each covered pixel's surface point (the
//! perspective-correct interpolation of its triangle, within a mesh cell of the zero
//! set) gets one gradient evaluation for its normal. So the picture has the field's
//! normals, not the facets', at the cost of one mesh and one gradient per pixel.
//! Pixels whose mesh point is off the visible surface (behind or inside a wall
//! thinner than a cell) are retraced along their ray; when many are, the mesh is too
//! coarse for the shape and is made again finer.

use crate::trace::{Camera, shade};
use idrag_mesh::{Mesh, mesh_surface};
use idrag_sdf::Sdf;
use image::{Rgb, RgbImage};

/// How [`surface_image`] meshes the field.
#[derive(Clone, Debug)]
pub struct SurfaceOptions {
    /// Mesh resolution; `None` picks one from the image height (a mesh cell about
    /// four pixels of a field at the default camera), and twice that (up to 256)
    /// where the mesh misses walls thinner than a cell.
    pub resolution: Option<usize>,
    pub colour: [u8; 3],
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        SurfaceOptions {
            resolution: None,
            colour: [200, 170, 120],
        }
    }
}

/// The background of 3D views.
pub const BACKGROUND: [u8; 3] = [250, 250, 250];

/// The mesh resolution [`surface_image`] uses for an image `h` pixels high.
pub fn resolution_for(h: u32) -> usize {
    (h as usize / 4).clamp(64, 256)
}

/// A 3D field seen by `cam`: its adaptive mesh, rasterised, shaded with `∇f`.
/// A field with no zero set in `[-1, 1]³` gives the empty background.
pub fn surface_image(
    sdf: &dyn Sdf,
    cam: &Camera,
    w: u32,
    h: u32,
    opts: &SurfaceOptions,
) -> RgbImage {
    let mut res = opts.resolution.unwrap_or_else(|| resolution_for(h));
    loop {
        let Ok(mesh) = mesh_surface(sdf, res) else {
            return RgbImage::from_pixel(w, h, Rgb(BACKGROUND));
        };
        let shaded = shade_mesh(sdf, &mesh, 2.0 / res as f32, cam, w, h, opts.colour);
        // Walls thinner than a cell leave the mesh off the visible surface in many
        // pixels (streaks, even where each pixel is retraced): mesh finer then, when
        // the caller left the resolution to this function.
        if shaded.off_surface <= FINER_ABOVE || opts.resolution.is_some() || res >= FINEST {
            return shaded.image;
        }
        res = (2 * res).min(FINEST);
    }
}

/// The share of covered pixels whose mesh point lay more than half a cell from the
/// visible surface above which [`surface_image`] meshes again at twice the
/// resolution, up to [`FINEST`]. Measured at 512² with a 128³ mesh: 0.1–2.4 % on the
/// built-in models and shipped decoders, 17 % on a vase whose wall (0.012) is
/// thinner than a cell (0.0156).
const FINER_ABOVE: f64 = 0.05;
const FINEST: usize = 256;

/// A picture [`shade_mesh`] made, and how well its mesh fitted the field.
pub struct Shaded {
    pub image: RgbImage,
    /// The share of covered pixels whose mesh point was more than half a cell from
    /// the visible surface (moved there by retracing).
    pub off_surface: f64,
}

/// Rasterises `mesh` and shades each covered pixel with `sdf`'s gradient there.
pub fn shade_mesh(
    sdf: &dyn Sdf,
    mesh: &Mesh,
    cell: f32,
    cam: &Camera,
    w: u32,
    h: u32,
    colour: [u8; 3],
) -> Shaded {
    let mut hits = rasterise(mesh, cam, w, h);
    fill_holes(sdf, cell, cam, w, h, &mut hits);
    let pixels: Vec<usize> = (0..hits.len()).filter(|&i| hits[i].is_some()).collect();
    let dirs: Vec<[f32; 3]> = pixels
        .iter()
        .map(|&i| {
            cam.ray(
                (i as u32 % w) as f32 + 0.5,
                (i as u32 / w) as f32 + 0.5,
                w,
                h,
            )
            .1
        })
        .collect();
    let evaluate = |hits: &[Option<[f32; 3]>], which: &[usize]| {
        let points: Vec<[f32; 3]> = which.iter().map(|&i| hits[i].expect("hit")).collect();
        let (mut v, mut g) = (vec![0.0; points.len()], vec![[0.0; 3]; points.len()]);
        sdf.gradient_batch(&points, &mut v, &mut g);
        (v, g)
    };
    let (v, mut g) = evaluate(&hits, &pixels);
    // A mesh point off a wall thinner than a cell can lie behind the wall's far side,
    // where ∇f faces away from the eye; and where the decoder's zero set has a pit
    // finer than a cell, the mesh can show a bubble inside the wall, where f < 0 and
    // ∇f is nearly 0 (the dark specks of thin vase walls). Either way, find the first
    // crossing on the ray and shade it there.
    let eye = cam.eye();
    let inside = -INSIDE * cell;
    let back: Vec<usize> = (0..pixels.len())
        .filter(|&j| {
            let flat = g[j].iter().map(|c| c * c).sum::<f32>() < FLAT * FLAT;
            g[j].iter().zip(&dirs[j]).map(|(a, b)| a * b).sum::<f32>() > 0.0
                || v[j] < inside
                || (v[j] < 0.0 && flat)
        })
        .collect();
    let spans: Vec<(usize, f32, f32)> = back
        .iter()
        .map(|&j| {
            let p = hits[pixels[j]].expect("hit");
            let t = (0..3).map(|k| (p[k] - eye[k]).powi(2)).sum::<f32>().sqrt();
            (pixels[j], t - 2.0 * cell, t + 2.0 * cell)
        })
        .collect();
    let old: Vec<[f32; 3]> = back
        .iter()
        .map(|&j| hits[pixels[j]].expect("hit"))
        .collect();
    retrace(sdf, cam, w, h, &mut hits, &spans);
    let moved = back
        .iter()
        .zip(&old)
        .filter(|&(&j, o)| {
            let p = hits[pixels[j]].expect("hit");
            (0..3).map(|k| (p[k] - o[k]).powi(2)).sum::<f32>().sqrt() > 0.5 * cell
        })
        .count();
    let which: Vec<usize> = back.iter().map(|&j| pixels[j]).collect();
    for (&j, gj) in back.iter().zip(evaluate(&hits, &which).1) {
        g[j] = gj;
    }
    let mut img = RgbImage::from_pixel(w, h, Rgb(BACKGROUND));
    for ((&i, g), dir) in pixels.iter().zip(&g).zip(&dirs) {
        img.put_pixel(i as u32 % w, i as u32 / w, Rgb(shade(*g, *dir, colour)));
    }
    Shaded {
        image: img,
        off_surface: moved as f64 / pixels.len().max(1) as f64,
    }
}

/// A mesh point deeper inside than this many cells is not on the visible surface
/// (linear interpolation in a cell errs by far less).
const INSIDE: f32 = 0.1;
/// Below this |∇f| a point inside is taken for such a bubble too (a distance field's
/// gradient has length 1 on its surface).
const FLAT: f32 = 0.5;

/// How far (pixels) on both sides of an uncovered pixel [`fill_holes`] looks for
/// covered ones, and how many samples it takes along each such pixel's ray.
const HOLE_REACH: u32 = 4;
const HOLE_SAMPLES: usize = 32;

/// A wall thinner than a mesh cell can fall between the mesh's lattice points and
/// leave a hole in the mesh. A pixel with covered pixels on both sides (in a row or a
/// column, within [`HOLE_REACH`]) that is uncovered, or covered more than two cells
/// behind both, looks through such a hole: its ray is sampled between its neighbours'
/// depths (± two cells) for the first outside-to-inside crossing of the field itself.
fn fill_holes(
    sdf: &dyn Sdf,
    cell: f32,
    cam: &Camera,
    w: u32,
    h: u32,
    hits: &mut [Option<[f32; 3]>],
) {
    let eye = cam.eye();
    let depth = |p: [f32; 3]| {
        ((p[0] - eye[0]).powi(2) + (p[1] - eye[1]).powi(2) + (p[2] - eye[2]).powi(2)).sqrt()
    };
    let at = |x: i64, y: i64| -> Option<f32> {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            return None;
        }
        hits[(y * w as i64 + x) as usize].map(depth)
    };
    let mut holes: Vec<(usize, f32, f32)> = Vec::new();
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            // A covered pixel far behind both neighbours sees through a hole too (the
            // wall behind it).
            let own = at(x, y);
            let side = |dx: i64, dy: i64| {
                (1..=HOLE_REACH as i64).find_map(|k| {
                    at(x + k * dx, y + k * dy).filter(|d| own.is_none_or(|o| *d + 2.0 * cell < o))
                })
            };
            let pairs = [(side(-1, 0), side(1, 0)), (side(0, -1), side(0, 1))];
            if let Some((a, b)) = pairs.iter().find_map(|&(a, b)| a.zip(b)) {
                holes.push((
                    (y * w as i64 + x) as usize,
                    a.min(b) - 2.0 * cell,
                    a.max(b) + 2.0 * cell,
                ));
            }
        }
    }
    retrace(sdf, cam, w, h, hits, &holes);
}

/// For each `(pixel, t0, t1)`, the first outside-to-inside crossing of the field on
/// the pixel's ray between `t0` and `t1` ([`HOLE_SAMPLES`] samples, all in one batch),
/// written into `hits` where there is one.
fn retrace(
    sdf: &dyn Sdf,
    cam: &Camera,
    w: u32,
    h: u32,
    hits: &mut [Option<[f32; 3]>],
    spans: &[(usize, f32, f32)],
) {
    if spans.is_empty() {
        return;
    }
    let rays: Vec<([f32; 3], [f32; 3])> = spans
        .iter()
        .map(|&(i, _, _)| {
            cam.ray(
                (i as u32 % w) as f32 + 0.5,
                (i as u32 / w) as f32 + 0.5,
                w,
                h,
            )
        })
        .collect();
    let mut pts = Vec::with_capacity(spans.len() * HOLE_SAMPLES);
    for (&(_, t0, t1), (o, d)) in spans.iter().zip(&rays) {
        for s in 0..HOLE_SAMPLES {
            let t = t0 + (t1 - t0) * s as f32 / (HOLE_SAMPLES - 1) as f32;
            pts.push([0, 1, 2].map(|k| o[k] + t * d[k]));
        }
    }
    let mut v = vec![0.0; pts.len()];
    sdf.eval_batch(&pts, &mut v);
    for (j, &(i, t0, t1)) in spans.iter().enumerate() {
        let v = &v[j * HOLE_SAMPLES..(j + 1) * HOLE_SAMPLES];
        if let Some(s) = (0..HOLE_SAMPLES - 1).find(|&s| v[s] > 0.0 && v[s + 1] <= 0.0) {
            let dt = (t1 - t0) / (HOLE_SAMPLES - 1) as f32;
            let t = t0 + dt * (s as f32 + v[s] / (v[s] - v[s + 1]));
            let (o, d) = rays[j];
            hits[i] = Some([0, 1, 2].map(|k| o[k] + t * d[k]));
        }
    }
}

/// The nearest surface point under each pixel centre (row-major), by z-buffering the
/// triangles with perspective-correct interpolation.
pub fn rasterise(mesh: &Mesh, cam: &Camera, w: u32, h: u32) -> Vec<Option<[f32; 3]>> {
    let (r, u, f) = cam.basis();
    let eye = cam.eye();
    let t = (cam.fov_deg.to_radians() * 0.5).tan();
    let aspect = w as f32 / h as f32;
    // Screen position (pixels) and view depth of every vertex.
    let proj: Vec<Option<([f32; 2], f32)>> = mesh
        .vertices
        .iter()
        .map(|p| {
            let d = [p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]];
            let z = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
            if z <= 1e-4 {
                return None;
            }
            let sx = (d[0] * r[0] + d[1] * r[1] + d[2] * r[2]) / z / (t * aspect);
            let sy = (d[0] * u[0] + d[1] * u[1] + d[2] * u[2]) / z / t;
            Some((
                [(sx + 1.0) * 0.5 * w as f32, (1.0 - sy) * 0.5 * h as f32],
                z,
            ))
        })
        .collect();
    let n = (w * h) as usize;
    let mut depth = vec![f32::INFINITY; n];
    let mut hit: Vec<Option<[f32; 3]>> = vec![None; n];
    for face in &mesh.faces {
        let Some(pv) = face
            .iter()
            .map(|&i| proj[i as usize])
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let [a, b, c] = [pv[0].0, pv[1].0, pv[2].0];
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let x0 = a[0].min(b[0]).min(c[0]).floor().max(0.0) as u32;
        let x1 = (a[0].max(b[0]).max(c[0]).ceil() as i64).clamp(0, w as i64) as u32;
        let y0 = a[1].min(b[1]).min(c[1]).floor().max(0.0) as u32;
        let y1 = (a[1].max(b[1]).max(c[1]).ceil() as i64).clamp(0, h as i64) as u32;
        let inv_z = [1.0 / pv[0].1, 1.0 / pv[1].1, 1.0 / pv[2].1];
        let verts = face.map(|i| mesh.vertices[i as usize]);
        for y in y0..y1 {
            for x in x0..x1 {
                let p = [x as f32 + 0.5, y as f32 + 0.5];
                let edge = |a: [f32; 2], b: [f32; 2]| {
                    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
                };
                // Barycentric weights in screen space (either winding).
                let l0 = edge(b, c) / area;
                let l1 = edge(c, a) / area;
                let l2 = edge(a, b) / area;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                // Perspective-correct: interpolate 1/z, and attributes over z.
                let iz = l0 * inv_z[0] + l1 * inv_z[1] + l2 * inv_z[2];
                let z = 1.0 / iz;
                let i = (y * w + x) as usize;
                if z >= depth[i] {
                    continue;
                }
                depth[i] = z;
                let wgt = [l0 * inv_z[0] * z, l1 * inv_z[1] * z, l2 * inv_z[2] * z];
                hit[i] =
                    Some([0, 1, 2].map(|k| {
                        wgt[0] * verts[0][k] + wgt[1] * verts[1][k] + wgt[2] * verts[2][k]
                    }));
            }
        }
    }
    hit
}

/// The standard picture of a field: 2D, the field image ([`crate::field_image`] with
/// the default style); 3D, [`surface_image`] from `cam`.
pub fn picture(sdf: &dyn Sdf, cam: &Camera, w: u32, h: u32) -> RgbImage {
    if sdf.dim() == 2 {
        crate::field_image(sdf, w, h, &crate::FieldStyle::default())
    } else {
        surface_image(sdf, cam, w, h, &SurfaceOptions::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace_image;
    use idrag_sdf::FnSdf;

    /// A torus with a ball on it: curved everywhere, with a crease where they meet.
    fn shape(p: [f32; 3]) -> f32 {
        let q = [(p[0] * p[0] + p[2] * p[2]).sqrt() - 0.55, p[1]];
        let torus = q[0].hypot(q[1]) - 0.18;
        let ball = ((p[0] - 0.2).powi(2) + (p[1] - 0.3).powi(2) + p[2] * p[2]).sqrt() - 0.3;
        torus.min(ball)
    }

    #[test]
    fn the_rasterised_picture_is_the_traced_picture() {
        let sdf = FnSdf::new(3, shape).with_lipschitz(1.0);
        let cam = Camera::default();
        let (w, h) = (256, 256);
        let traced = trace_image(&sdf, &cam, w, h, [200, 170, 120]);
        let raster = surface_image(&sdf, &cam, w, h, &SurfaceOptions::default());
        if let Ok(dir) = std::env::var("IDRAG_SAVE_RENDERS") {
            traced.save(format!("{dir}/traced.png")).unwrap();
            raster.save(format!("{dir}/raster.png")).unwrap();
        }
        let fg = |p: &Rgb<u8>| p.0 != BACKGROUND;
        let (mut both, mut either, mut diff, mut n) = (0, 0, 0.0f64, 0);
        for (a, b) in traced.pixels().zip(raster.pixels()) {
            if fg(a) || fg(b) {
                either += 1;
            }
            if fg(a) && fg(b) {
                both += 1;
                diff += (0..3)
                    .map(|k| (a.0[k] as f64 - b.0[k] as f64).abs())
                    .sum::<f64>()
                    / 3.0;
                n += 1;
            }
        }
        let iou = both as f64 / either as f64;
        let mean = diff / n as f64;
        assert!(iou > 0.99, "silhouette IoU {iou}");
        assert!(mean < 2.0, "mean colour difference {mean} of 255");
    }

    #[test]
    fn holes_of_a_wall_thinner_than_a_mesh_cell_are_traced() {
        // A spherical shell 0.022 thick, meshed with cells of 0.031: the mesh has holes.
        let shell = FnSdf::new(3, |p: [f32; 3]| {
            ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.5).abs() - 0.011
        })
        .with_lipschitz(1.0);
        let cam = Camera::default();
        let (w, h) = (200, 200);
        let traced = trace_image(&shell, &cam, w, h, [200, 170, 120]);
        let opts = SurfaceOptions {
            resolution: Some(64),
            ..Default::default()
        };
        let raster = surface_image(&shell, &cam, w, h, &opts);
        let mesh = mesh_surface(&shell, 64).unwrap();
        let bare = rasterise(&mesh, &cam, w, h);
        let fg = |p: &Rgb<u8>| p.0 != BACKGROUND;
        let want = traced.pixels().filter(|p| fg(p)).count();
        let filled = raster.pixels().filter(|p| fg(p)).count();
        let holes = want - bare.iter().filter(|h| h.is_some()).count();
        assert!(holes > 300, "the mesh alone misses {holes} pixels");
        // Holes wider than twice the reach, and those at the silhouette (background on
        // one side), stay.
        assert!(
            filled as f64 >= 0.98 * want as f64 && want - filled < holes / 5,
            "{filled} pixels of {want} after filling ({holes} holes before)"
        );
    }

    #[test]
    fn a_field_without_a_surface_gives_the_background() {
        let empty = FnSdf::new(3, |_| 1.0).with_lipschitz(1.0);
        let img = surface_image(
            &empty,
            &Camera::default(),
            32,
            32,
            &SurfaceOptions::default(),
        );
        assert!(img.pixels().all(|p| p.0 == BACKGROUND));
    }
}
