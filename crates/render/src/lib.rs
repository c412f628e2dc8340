//! Images of implicit fields: 2D field plots, 3D views, overlays, plots.
//!
//! The renderer asks a field only for values and gradients, in batches ([`Sdf`]),
//! which keeps it independent of how a field is computed (procedural tree, mesh,
//! neural decoder). A 3D view ([`picture`]) is the field's surface mesh rasterised
//! with a depth buffer and shaded by the field's gradient at each pixel's surface
//! point; [`trace_image`] sphere-traces the field instead (normals from central
//! differences), the reference the rasterised view is tested against.
//!
//! ```
//! use idrag_render::{field_image, FieldStyle, FnSdf};
//! let disc = FnSdf::new(2, |p: [f32; 3]| (p[0] * p[0] + p[1] * p[1]).sqrt() - 0.5);
//! let img = field_image(&disc, 64, 64, &FieldStyle::default());
//! assert_eq!(img.width(), 64);
//! ```

mod overlay;
mod plot;
mod raster;
mod trace;

pub use idrag_sdf::{Bracket, FnSdf, Lipschitz, Sdf, first_entry};
pub use overlay::{Marker, MarkerKind, captioned, draw_markers, draw_text, side_by_side};
pub use plot::{PlotOptions, PlotText, Series, line_plot, loss_plot};
pub use raster::{
    BACKGROUND, Shaded, SurfaceOptions, picture, rasterise, resolution_for, shade_mesh,
    surface_image,
};
pub use trace::{Camera, trace_image};

use image::{Rgb, RgbImage};

/// How a 2D field is drawn.
#[derive(Clone, Debug)]
pub struct FieldStyle {
    /// The square `[-extent, extent]²` is shown.
    pub extent: f32,
    /// Spacing of the iso-lines (0: none).
    pub iso_spacing: f32,
    pub inside: [u8; 3],
    pub outside: [u8; 3],
    pub contour: [u8; 3],
}

impl Default for FieldStyle {
    fn default() -> Self {
        FieldStyle {
            extent: 1.0,
            iso_spacing: 0.1,
            inside: [70, 110, 190],
            outside: [245, 242, 235],
            contour: [20, 20, 20],
        }
    }
}

/// Pixel centre → field coordinates (y up).
pub fn pixel_to_world(px: f32, py: f32, w: u32, h: u32, extent: f32) -> [f32; 2] {
    let s = 2.0 * extent / w.min(h) as f32;
    [(px - w as f32 / 2.0) * s, (h as f32 / 2.0 - py) * s]
}

/// Field coordinates → pixel position.
pub fn world_to_pixel(p: [f32; 2], w: u32, h: u32, extent: f32) -> [f32; 2] {
    let s = w.min(h) as f32 / (2.0 * extent);
    [p[0] * s + w as f32 / 2.0, h as f32 / 2.0 - p[1] * s]
}

/// The 2D field: the inside filled, faint iso-lines, the zero contour in black.
pub fn field_image(sdf: &dyn Sdf, w: u32, h: u32, style: &FieldStyle) -> RgbImage {
    let pts: Vec<[f32; 3]> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let q = pixel_to_world(x as f32 + 0.5, y as f32 + 0.5, w, h, style.extent);
            [q[0], q[1], 0.0]
        })
        .collect();
    let mut v = vec![0.0f32; pts.len()];
    sdf.eval_batch(&pts, &mut v);
    let px = 2.0 * style.extent / w.min(h) as f32;
    let mut img = RgbImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let f = v[i];
            // Screen-space gradient for anti-aliased lines of constant pixel width.
            let fx = if x + 1 < w {
                v[i + 1] - f
            } else {
                f - v[i - 1]
            };
            let fy = if y + 1 < h {
                v[i + w as usize] - f
            } else {
                f - v[i - w as usize]
            };
            let g = (fx * fx + fy * fy).sqrt().max(1e-6 * px);
            let mut c = if f < 0.0 { style.inside } else { style.outside };
            if !f.is_finite() {
                c = [255, 0, 255];
            }
            let mix = |c: [u8; 3], d: [u8; 3], a: f32| -> [u8; 3] {
                let a = a.clamp(0.0, 1.0);
                [0, 1, 2].map(|k| (c[k] as f32 * (1.0 - a) + d[k] as f32 * a) as u8)
            };
            if style.iso_spacing > 0.0 && f.is_finite() {
                let r = (f / style.iso_spacing).rem_euclid(1.0);
                let dist = r.min(1.0 - r) * style.iso_spacing / g; // in pixels
                let faint = if f < 0.0 {
                    [40, 70, 140]
                } else {
                    [200, 195, 185]
                };
                c = mix(c, faint, 1.0 - dist);
            }
            c = mix(c, style.contour, 1.5 - (f / g).abs());
            img.put_pixel(x, y, Rgb(c));
        }
    }
    img
}
