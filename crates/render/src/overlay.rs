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

/// A segment of discs every half pixel, clipped first to the image (with a margin of
/// the line's width): a marker that ended a million pixels away (a floating point
/// pushed off the shape) draws its part in the picture, not a million steps.
fn line(img: &mut RgbImage, a: [f32; 2], b: [f32; 2], width: f32, col: [u8; 3]) {
    let margin = width + 2.0;
    let lo = [-margin, -margin];
    let hi = [img.width() as f32 + margin, img.height() as f32 + margin];
    let Some((t0, t1)) = clip(a, b, lo, hi) else {
        return;
    };
    let at = |t: f32| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
    let (a, b) = (at(t0), at(t1));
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

/// The part `t0..=t1` of the segment `a + t (b − a)`, `t` in `0..=1`, inside the box
/// `lo..hi` (Liang–Barsky); `None` when it misses the box or is not finite.
fn clip(a: [f32; 2], b: [f32; 2], lo: [f32; 2], hi: [f32; 2]) -> Option<(f32, f32)> {
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for k in 0..2 {
        let d = b[k] - a[k];
        if !(a[k].is_finite() && d.is_finite()) {
            return None;
        }
        if d == 0.0 {
            if a[k] < lo[k] || a[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo[k] - a[k]) / d, (hi[k] - a[k]) / d);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1).then_some((t0, t1))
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
/// Text height of captions, pixels (the 8 × 8 font at twice its size).
const TEXT_SCALE: u32 = 2;
const LINE: u32 = 8 * TEXT_SCALE + 6;

/// Draws `text` with its top-left corner at (x, y), in the public-domain 8 × 8 bitmap
/// font (font8x8) at [`TEXT_SCALE`]; characters it lacks are drawn as `?`.
pub fn draw_text(img: &mut RgbImage, x: u32, y: u32, text: &str, colour: [u8; 3]) {
    draw_text_at_scale(img, x, y, text, colour, TEXT_SCALE);
}

/// [`draw_text`] with each font pixel drawn `scale × scale` (1: 8 px characters, as
/// plots' tick labels use).
pub fn draw_text_at_scale(
    img: &mut RgbImage,
    x: u32,
    y: u32,
    text: &str,
    colour: [u8; 3],
    scale: u32,
) {
    use font8x8::UnicodeFonts;
    for (i, ch) in text.chars().enumerate() {
        let glyph = font8x8::BASIC_FONTS
            .get(ch)
            .or_else(|| font8x8::GREEK_FONTS.get(ch))
            .or_else(|| font8x8::LATIN_FONTS.get(ch))
            .or_else(|| font8x8::BASIC_FONTS.get('?'))
            .unwrap_or([0; 8]);
        let x0 = x + i as u32 * 8 * scale;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (px, py) = (x0 + col * scale + dx, y + row as u32 * scale + dy);
                        if px < img.width() && py < img.height() {
                            img.put_pixel(px, py, Rgb(colour));
                        }
                    }
                }
            }
        }
    }
}

/// Words of `text` in lines of at most `chars` characters.
fn wrap(text: &str, chars: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= chars => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// Panels side by side, each with its caption above it (wrapped to its width).
pub fn captioned(panels: &[(RgbImage, String)]) -> RgbImage {
    let lines: Vec<Vec<String>> = panels
        .iter()
        .map(|(p, c)| wrap(c, ((p.width() - 8) / (8 * TEXT_SCALE)).max(1) as usize))
        .collect();
    let rows = lines.iter().map(Vec::len).max().unwrap_or(0) as u32;
    let head = rows * LINE + 6;
    let with: Vec<RgbImage> = panels
        .iter()
        .zip(&lines)
        .map(|((p, _), ls)| {
            let mut out = RgbImage::from_pixel(p.width(), p.height() + head, Rgb([255, 255, 255]));
            for (k, l) in ls.iter().enumerate() {
                draw_text(&mut out, 4, 6 + k as u32 * LINE, l, [30, 30, 30]);
            }
            image::imageops::overlay(&mut out, p, 0, head as i64);
            out
        })
        .collect();
    side_by_side(&with)
}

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

#[cfg(test)]
mod caption_tests {
    use super::*;

    #[test]
    fn captions_sit_above_their_panels_and_wrap_to_their_width() {
        let panel = RgbImage::from_pixel(200, 100, Rgb([0, 0, 255]));
        let out = captioned(&[
            (panel.clone(), "before".into()),
            (
                panel,
                "ours: level set + orientation + curvature (α 0.5)".into(),
            ),
        ]);
        // 200 px hold 12 characters of 16 px: the second caption takes 5 lines.
        assert_eq!(
            wrap("ours: level set + orientation + curvature (α 0.5)", 12).len(),
            5
        );
        let head = 5 * LINE + 6;
        assert_eq!(out.height(), 100 + head);
        assert_eq!(out.width(), 200 + 6 + 200);
        let dark = |x0: u32, x1: u32, y0: u32, y1: u32| {
            (x0..x1)
                .flat_map(|x| (y0..y1).map(move |y| (x, y)))
                .filter(|&(x, y)| out.get_pixel(x, y).0 == [30, 30, 30])
                .count()
        };
        assert!(dark(0, 200, 0, LINE) > 50, "the first caption is drawn");
        assert_eq!(dark(0, 200, LINE + 6, head), 0, "one line only");
        assert!(
            dark(206, 406, 4 * LINE, head) > 20,
            "the fifth line is drawn"
        );
        assert_eq!(
            out.get_pixel(10, head + 10).0,
            [0, 0, 255],
            "the panel below"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marker_that_ends_far_outside_draws_only_its_part_in_the_picture() {
        let blank = RgbImage::from_pixel(16, 16, image::Rgb([255, 255, 255]));
        let mut img = blank.clone();
        let far = Marker {
            kind: MarkerKind::Floating,
            at: [8.0, 8.0],
            to: Some([1e9, 8.0]),
        };
        let start = std::time::Instant::now();
        draw_markers(&mut img, &[far]);
        // Unclipped, the line took 2e9 steps (minutes); clipped, a few dozen.
        assert!(start.elapsed().as_secs_f64() < 1.0, "{:?}", start.elapsed());
        // The segment is drawn up to the picture's right edge, and no further
        // up or down.
        let col = colour(MarkerKind::Floating);
        assert_ne!(img.get_pixel(15, 8).0, [255, 255, 255]);
        assert_ne!(img.get_pixel(12, 8).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(15, 2).0, [255, 255, 255]);
        // A segment wholly outside draws nothing.
        let mut img = blank.clone();
        line(&mut img, [-1e9, -50.0], [1e9, -50.0], 2.5, col);
        assert_eq!(img, blank);
        assert_eq!(clip([0.0, 0.0], [f32::NAN, 0.0], [0.0; 2], [1.0; 2]), None);
    }
}
