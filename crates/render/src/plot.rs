//! Line plots (training curves), drawn without a plotting library: a few axes,
//! a log-scale y axis option, one colour per series.

use image::{Rgb, RgbImage};

/// One curve of a plot.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

const COLOURS: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
];

/// Plots the series over a shared x range; `log_y` plots log10 of positive values.
/// The legend is a coloured swatch per series in the top-right corner (no text rendering).
pub fn line_plot(series: &[Series], w: u32, h: u32, log_y: bool) -> RgbImage {
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let tf = |y: f64| if log_y { y.max(1e-12).log10() } else { y };
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|p| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0))
        .map(|(x, y)| (x, tf(y)))
        .collect();
    if pts.is_empty() {
        return img;
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in &pts {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let (ml, mr, mt, mb) = (40.0, 20.0, 20.0, 30.0);
    let px = |x: f64| ml + (x - x0) / (x1 - x0) * (w as f64 - ml - mr);
    let py = |y: f64| h as f64 - mb - (y - y0) / (y1 - y0) * (h as f64 - mt - mb);
    let mut put = |x: f64, y: f64, c: [u8; 3]| {
        if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
            img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    };
    // Axes and a light grid at decades (log) or tenths.
    for i in 0..=10 {
        let gy = py(y0 + (y1 - y0) * i as f64 / 10.0);
        for x in (ml as u32)..(w - mr as u32) {
            put(x as f64, gy, [235, 235, 235]);
        }
    }
    for y in (mt as u32)..(h - mb as u32) {
        put(ml, y as f64, [0, 0, 0]);
    }
    for x in (ml as u32)..(w - mr as u32) {
        put(x as f64, h as f64 - mb, [0, 0, 0]);
    }
    for (k, s) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let valid: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0))
            .map(|&(x, y)| (px(x), py(tf(y))))
            .collect();
        for seg in valid.windows(2) {
            let ((ax, ay), (bx, by)) = (seg[0], seg[1]);
            let n = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).max(1);
            for i in 0..=n {
                let t = i as f64 / n as f64;
                put(ax + t * (bx - ax), ay + t * (by - ay), c);
            }
        }
        // Legend swatch.
        for dy in 0..6 {
            for dx in 0..14 {
                put(
                    w as f64 - mr - 16.0 + dx as f64,
                    mt + 4.0 + 10.0 * k as f64 + dy as f64,
                    c,
                );
            }
        }
    }
    img
}
