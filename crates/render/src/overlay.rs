//! Constraint markers (dots and arrows) and side-by-side panels.

use image::{Rgb, RgbImage};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerKind {
    /// A drag: a dot at the source, an arrow to the target.
    Drag,
    Pin,
    Floating,
}

/// A constraint drawn in pixel coordinates.
#[derive(Clone, Debug)]
pub struct Marker {
    pub kind: MarkerKind,
    pub at: [f32; 2],
    /// The target of a drag, or where a floating point ended.
    pub to: Option<[f32; 2]>,
}

fn colour(kind: MarkerKind) -> [u8; 3] {
    match kind {
        MarkerKind::Drag => [220, 40, 40],
        MarkerKind::Pin => [30, 160, 60],
        MarkerKind::Floating => [240, 140, 20],
    }
}

fn disc(img: &mut RgbImage, c: [f32; 2], r: f32, col: [u8; 3]) {
    let (w, h) = (img.width() as i32, img.height() as i32);
    for y in (c[1] - r - 1.0) as i32..=(c[1] + r + 1.0) as i32 {
        for x in (c[0] - r - 1.0) as i32..=(c[0] + r + 1.0) as i32 {
            if x < 0 || y < 0 || x >= w || y >= h {
                continue;
            }
            let d = ((x as f32 + 0.5 - c[0]).powi(2) + (y as f32 + 0.5 - c[1]).powi(2)).sqrt();
            let a = (r + 0.5 - d).clamp(0.0, 1.0);
            if a > 0.0 {
                let p = img.get_pixel_mut(x as u32, y as u32);
                for k in 0..3 {
                    p.0[k] = (p.0[k] as f32 * (1.0 - a) + col[k] as f32 * a) as u8;
                }
            }
        }
    }
}

fn line(img: &mut RgbImage, a: [f32; 2], b: [f32; 2], width: f32, col: [u8; 3]) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let steps = (len * 2.0).ceil().max(1.0) as usize;
    for i in 0..=steps {
        let t = i as f32 / steps as f32;
        disc(
            img,
            [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
            width * 0.5,
            col,
        );
    }
}

/// Draws the markers: drags as a dot and an arrow, pins as a green dot with a ring,
/// floating points as an orange dot (with a thin line to where they ended).
pub fn draw_markers(img: &mut RgbImage, markers: &[Marker]) {
    for m in markers {
        let col = colour(m.kind);
        match (m.kind, m.to) {
            (MarkerKind::Drag, Some(to)) => {
                line(img, m.at, to, 2.5, col);
                let (dx, dy) = (to[0] - m.at[0], to[1] - m.at[1]);
                let l = (dx * dx + dy * dy).sqrt().max(1e-6);
                let (ux, uy) = (dx / l, dy / l);
                for s in [-1.0f32, 1.0] {
                    let wing = [
                        to[0] - 10.0 * ux + s * 6.0 * uy,
                        to[1] - 10.0 * uy - s * 6.0 * ux,
                    ];
                    line(img, to, wing, 2.5, col);
                }
                disc(img, m.at, 5.0, col);
            }
            (MarkerKind::Pin, _) => {
                disc(img, m.at, 7.0, [255, 255, 255]);
                disc(img, m.at, 5.0, col);
            }
            (_, to) => {
                if let Some(to) = to {
                    line(img, m.at, to, 1.0, col);
                    disc(img, to, 3.0, col);
                }
                disc(img, m.at, 5.0, col);
            }
        }
    }
}

/// Panels next to each other, separated by a thin gap.
pub fn side_by_side(panels: &[RgbImage]) -> RgbImage {
    let gap = 6;
    let h = panels.iter().map(|p| p.height()).max().unwrap_or(1);
    let w: u32 =
        panels.iter().map(|p| p.width()).sum::<u32>() + gap * panels.len().saturating_sub(1) as u32;
    let mut out = RgbImage::from_pixel(w.max(1), h, Rgb([255, 255, 255]));
    let mut x0 = 0;
    for p in panels {
        image::imageops::overlay(&mut out, p, x0 as i64, 0);
        x0 += p.width() + gap;
    }
    out
}
