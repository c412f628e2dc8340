//! `glyph`: a procedural double-storey letter "a" (2D).
//!
//! Strokes are elliptical rings (outer ellipse minus inner ellipse, whose
//! horizontal and vertical offsets differ by the contrast), capsules and
//! discs, smoothly unioned, then slanted and scaled. Random parameters give a
//! family of plausible "a"s for training the 2D auto-decoder.

use crate::builder::*;
use crate::{Model, Param, Scalar, Shape, p};

/// A ring around the ellipse of radii `(rx, ry)`, stroke half widths `tx` (vertical parts)
/// and `ty` (horizontal parts).
fn ring(cx: Scalar, cy: Scalar, rx: Scalar, ry: Scalar, tx: Scalar, ty: Scalar) -> Shape {
    let ellipse = |ax: Scalar, ay: Scalar| circle(1.0).stretch([ax, ay]);
    let outer = ellipse(rx.clone() + tx.clone(), ry.clone() + ty.clone());
    let inner = ellipse(rx - tx, ry - ty);
    (outer - inner).translate([cx, cy])
}

pub(super) fn glyph() -> Model {
    let params = vec![
        Param::new("weight", 0.075, 0.045, 0.11, "stroke half width"),
        Param::new(
            "contrast",
            0.3,
            0.0,
            0.6,
            "how much thinner horizontal strokes are",
        ),
        Param::new("slant", 0.0, -0.05, 0.3, "italic shear"),
        Param::new("width", 1.0, 0.8, 1.15, "horizontal scale"),
        Param::new("x_height", 1.0, 0.8, 1.1, "vertical scale"),
        Param::new(
            "bowl",
            0.45,
            0.36,
            0.52,
            "height of the bowl, as a fraction of the letter",
        ),
        Param::new(
            "aperture",
            0.5,
            0.0,
            1.0,
            "how far down the shoulder's arch reaches on the left (0: high, 1: low)",
        ),
        Param::new(
            "serif",
            0.02,
            0.0,
            0.07,
            "size of the foot serif at the stem",
        ),
        Param::new(
            "terminal",
            0.03,
            0.0,
            0.06,
            "radius of the terminal at the arch's end",
        ),
    ];
    let t = p("weight");
    let ty = p("weight") * (1.0 - p("contrast"));
    // Layout in a box of half height 0.5: stem on the right, bowl below, arch above.
    let sx: Scalar = 0.24.into();
    let bottom: Scalar = (-0.5).into();
    let bowl_h = p("bowl");
    let bowl_ry = bowl_h.clone() * 0.5 - ty.clone();
    let bowl_cy = bottom.clone() + bowl_h.clone() * 0.5;
    let arch_ry = (1.0 - bowl_h.clone()) * 0.5;
    let arch_cy = Scalar::from(0.5) - arch_ry.clone() - ty.clone();
    let stem = segment(
        [sx.clone(), bottom.clone() + t.clone()],
        [sx.clone(), arch_cy.clone() + 0.12],
        t.clone(),
    );
    let bowl = ring(
        (-0.02).into(),
        bowl_cy,
        sx.clone() - 0.02 - t.clone() * 0.2,
        bowl_ry,
        t.clone(),
        ty.clone(),
    );
    // The arch: the upper part of a ring, cut by a line through its centre whose tilt
    // (the aperture) decides how far down the left end reaches.
    let phi = (p("aperture") - 0.5) * 0.8;
    let cut = plane(vec![phi.clone().sin(), -phi.clone().cos()], 0.0)
        .translate([0.0.into(), arch_cy.clone()]);
    let arch = ring(
        0.0.into(),
        arch_cy.clone(),
        sx.clone(),
        arch_ry.clone(),
        t.clone(),
        ty.clone(),
    ) & cut;
    // Terminal: a disc at the arch's left end, on the cut line.
    let ex = -(phi.clone().cos()) * sx.clone();
    let ey = arch_cy.clone() - phi.sin() * arch_ry;
    let terminal = circle(t.clone() + p("terminal")).translate([ex, ey]);
    let serif = rounded_rect([t.clone() * 0.5 + p("serif"), ty.clone() * 0.6], 0.01)
        .translate([sx + p("serif") * 0.8, bottom + ty * 0.6]);
    let letter = smooth_union(vec![stem, bowl, arch, terminal, serif], 0.015);
    let shape = letter
        .shear(p("slant"))
        .stretch([p("width") * 1.45, p("x_height") * 1.45]);
    Model::new(
        "glyph",
        "a procedural double-storey letter \"a\"",
        params,
        shape,
    )
    .expect("built-in glyph is valid")
}
