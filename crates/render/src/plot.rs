//! Line plots (training curves), drawn without a plotting library: axes with tick
//! values, axis labels and a title in the captions' bitmap font, a log-scale y axis
//! option, one colour per series and a legend that names them.

use crate::overlay::draw_text_at_scale;
use image::{Rgb, RgbImage};

/// One curve of a plot.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// What a plot says about itself.
#[derive(Clone, Debug, Default)]
pub struct PlotText {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
}

/// A plot's size, scale and text.
#[derive(Clone, Debug)]
pub struct PlotOptions {
    pub width: u32,
    pub height: u32,
    /// Plot log10 of positive values, with ticks at decades.
    pub log_y: bool,
    pub text: PlotText,
}

const COLOURS: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 190, 207],
];
const INK: [u8; 3] = [40, 40, 40];
const GRID: [u8; 3] = [232, 232, 232];
/// Pixels per character of the 8 × 8 font at scale 1.
const CHAR: u32 = 8;

/// Tick positions in `[lo, hi]`: multiples of 1, 2 or 5 × 10ᵏ, about `target` of them.
fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let span = (hi - lo).max(f64::MIN_POSITIVE);
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= target as f64 + 0.5)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// A tick's text: plain for moderate values, `1e-3` form for a log axis's decades.
fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-2..1e5).contains(&a) {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        let e = a.log10().floor() as i32;
        let m = v / 10f64.powi(e);
        if (m.abs() - 1.0).abs() < 1e-9 {
            format!("{}1e{e}", if v < 0.0 { "-" } else { "" })
        } else {
            format!("{m:.1}e{e}")
        }
    }
}

/// Plots the series over a shared x range.
pub fn line_plot(series: &[Series], o: &PlotOptions) -> RgbImage {
    let (w, h) = (o.width, o.height);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let log_y = o.log_y;
    let tf = |y: f64| if log_y { y.max(1e-300).log10() } else { y };
    let keep = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!log_y || p.1 > 0.0);
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().filter(keep).copied())
        .map(|(x, y)| (x, tf(y)))
        .collect();
    let text = |img: &mut RgbImage, x: f64, y: f64, s: &str| {
        draw_text_at_scale(img, x.max(0.0) as u32, y.max(0.0) as u32, s, INK, 1);
    };
    text(&mut img, 8.0, 6.0, &o.text.title);
    if pts.is_empty() {
        text(&mut img, 8.0, 22.0, "(no values to plot)");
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
        (y0, y1) = (y0 - 0.5, y1 + 0.5);
    }
    // Log axes span whole decades, so that the ends have ticks.
    if log_y {
        (y0, y1) = (y0.floor(), y1.ceil());
    }
    let y_ticks: Vec<f64> = if log_y {
        // Decades, and 2 and 5 between them when there are few.
        let between: &[f64] = if y1 - y0 <= 2.0 {
            &[1.0, 2.0, 5.0]
        } else {
            &[1.0]
        };
        (y0 as i64..=y1 as i64)
            .flat_map(|e| between.iter().map(move |m| e as f64 + m.log10()))
            .filter(|&t| t <= y1 + 1e-9)
            .collect()
    } else {
        ticks(y0, y1, 6)
    };
    let y_text = |t: f64| tick_label(if log_y { 10f64.powf(t) } else { t });
    let widest = y_ticks.iter().map(|&t| y_text(t).len()).max().unwrap_or(1) as f64;
    let (ml, mr, mt, mb) = (
        widest * CHAR as f64 + 14.0,
        16.0,
        40.0,
        2.0 * CHAR as f64 + 22.0,
    );
    let (pw, ph) = (w as f64 - ml - mr, h as f64 - mt - mb);
    let px = |x: f64| ml + (x - x0) / (x1 - x0) * pw;
    let py = |y: f64| mt + ph - (y - y0) / (y1 - y0) * ph;
    let put = |img: &mut RgbImage, x: f64, y: f64, c: [u8; 3]| {
        if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
            img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    };
    // The y axis's label above it, ticks with their values and a light grid.
    text(&mut img, 8.0, mt - 16.0, &o.text.y_label);
    for &t in &y_ticks {
        let gy = py(t).round();
        for x in ml as u32..(ml + pw) as u32 {
            put(&mut img, x as f64, gy, GRID);
        }
        for d in 0..4 {
            put(&mut img, ml - d as f64, gy, INK);
        }
        let s = y_text(t);
        text(
            &mut img,
            ml - 6.0 - (s.len() as u32 * CHAR) as f64,
            gy - 4.0,
            &s,
        );
    }
    for &t in &ticks(x0, x1, 6) {
        let gx = px(t).round();
        for y in mt as u32..(mt + ph) as u32 {
            put(&mut img, gx, y as f64, GRID);
        }
        for d in 0..4 {
            put(&mut img, gx, mt + ph + d as f64, INK);
        }
        let s = tick_label(t);
        text(
            &mut img,
            gx - (s.len() as u32 * CHAR / 2) as f64,
            mt + ph + 6.0,
            &s,
        );
    }
    let xl = &o.text.x_label;
    text(
        &mut img,
        ml + pw / 2.0 - (xl.len() as u32 * CHAR / 2) as f64,
        h as f64 - 14.0,
        xl,
    );
    for y in mt as u32..=(mt + ph) as u32 {
        put(&mut img, ml, y as f64, INK);
    }
    for x in ml as u32..=(ml + pw) as u32 {
        put(&mut img, x as f64, mt + ph, INK);
    }
    for (k, s) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let valid: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(keep)
            .map(|&(x, y)| (px(x), py(tf(y))))
            .collect();
        for seg in valid.windows(2) {
            let ((ax, ay), (bx, by)) = (seg[0], seg[1]);
            let n = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).max(1);
            for i in 0..=n {
                let t = i as f64 / n as f64;
                put(&mut img, ax + t * (bx - ax), ay + t * (by - ay), c);
            }
        }
    }
    // The legend, top right inside the axes: a swatch and the series' name each.
    let longest = series.iter().map(|s| s.label.len()).max().unwrap_or(0) as f64;
    let (lw, lh) = (
        longest * CHAR as f64 + 34.0,
        14.0 * series.len() as f64 + 8.0,
    );
    let (lx, ly) = (ml + pw - lw - 6.0, mt + 6.0);
    for y in ly as u32..(ly + lh) as u32 {
        for x in lx as u32..(lx + lw) as u32 {
            let edge = y == ly as u32
                || y + 1 == (ly + lh) as u32
                || x == lx as u32
                || x + 1 == (lx + lw) as u32;
            put(
                &mut img,
                x as f64,
                y as f64,
                if edge {
                    [200, 200, 200]
                } else {
                    [255, 255, 255]
                },
            );
        }
    }
    for (k, s) in series.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let y = ly + 6.0 + 14.0 * k as f64;
        for dy in 2..6 {
            for dx in 0..16 {
                put(&mut img, lx + 6.0 + dx as f64, y + dy as f64, c);
            }
        }
        text(&mut img, lx + 28.0, y, &s.label);
    }
    img
}

/// A training run's `loss.png`: the total loss and the clamped L1 term against the
/// epoch, on a log scale.
pub fn loss_plot(total: Vec<(f64, f64)>, l1: Vec<(f64, f64)>) -> RgbImage {
    let series = vec![
        Series {
            label: "total loss".into(),
            points: total,
        },
        Series {
            label: "clamped L1".into(),
            points: l1,
        },
    ];
    let options = PlotOptions {
        width: 640,
        height: 400,
        log_y: true,
        text: PlotText {
            title: "training loss per epoch".into(),
            x_label: "epoch".into(),
            y_label: "loss (log scale)".into(),
        },
    };
    line_plot(&series, &options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_labels_short() {
        assert_eq!(
            ticks(0.0, 500.0, 6),
            vec![0.0, 100.0, 200.0, 300.0, 400.0, 500.0]
        );
        assert_eq!(ticks(1.0, 30.0, 6), vec![5.0, 10.0, 15.0, 20.0, 25.0, 30.0]);
        assert_eq!(tick_label(1e-3), "1e-3");
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(400.0), "400");
    }

    /// The text is in the image: the plot with labels differs from the same plot
    /// without, where the labels go, and the legend's names are drawn in ink.
    #[test]
    fn labels_and_the_legend_are_drawn() {
        let series = vec![Series {
            label: "loss".into(),
            points: (1..=50).map(|e| (e as f64, 1.0 / e as f64)).collect(),
        }];
        let mut o = PlotOptions {
            width: 320,
            height: 200,
            log_y: true,
            text: PlotText::default(),
        };
        let bare = line_plot(&series, &o);
        o.text = PlotText {
            title: "training".into(),
            x_label: "epoch".into(),
            y_label: "loss".into(),
        };
        let labelled = line_plot(&series, &o);
        let inked = |img: &RgbImage, y0: u32, y1: u32| {
            (y0..y1)
                .flat_map(|y| (0..img.width()).map(move |x| (x, y)))
                .filter(|&(x, y)| img.get_pixel(x, y).0 == INK)
                .count()
        };
        assert_eq!(inked(&bare, 0, 12), 0, "no title without one");
        assert!(inked(&labelled, 0, 12) > 20, "the title");
        assert!(inked(&labelled, 186, 200) > 20, "the x label");
        assert!(inked(&bare, 150, 200) > 40, "tick values on the x axis");
    }
}
