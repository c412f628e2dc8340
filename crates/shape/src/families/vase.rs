//! `vase`: a hollow solid of revolution with a foot, a lip and two handles.
//!
//! The outer profile radius `r(y)` blends six control radii placed at six
//! heights (bottom, bottom curve, belly, shoulder, neck, mouth) with Gaussian
//! weights, so every parameter moves the surface smoothly (after
//! GeoCode's vase parameters).

use crate::builder::*;
use crate::{Axis, Model, Param, Scalar, Shape, p};

pub(super) fn vase() -> Model {
    let params = vec![
        Param::new("height", 1.2, 0.9, 1.45, "body height"),
        Param::new(
            "body_width",
            0.3,
            0.18,
            0.4,
            "the widest radius the control radii are fractions of",
        ),
        Param::new(
            "r_bottom",
            0.6,
            0.4,
            1.0,
            "radius at the bottom (fraction of body_width)",
        ),
        Param::new(
            "r_bottom_curve",
            0.85,
            0.4,
            1.0,
            "radius at the bottom curve",
        ),
        Param::new("r_belly", 1.0, 0.6, 1.0, "radius at the belly"),
        Param::new("r_shoulder", 0.8, 0.4, 1.0, "radius at the shoulder"),
        Param::new("r_neck", 0.45, 0.25, 0.8, "radius at the neck"),
        Param::new("r_mouth", 0.6, 0.3, 1.0, "radius at the mouth"),
        Param::new(
            "h_bottom_curve",
            0.12,
            0.05,
            0.2,
            "height of the bottom curve (fraction of height)",
        ),
        Param::new("h_belly", 0.35, 0.25, 0.5, "height of the belly"),
        Param::new("h_shoulder", 0.62, 0.55, 0.72, "height of the shoulder"),
        Param::new("h_neck", 0.82, 0.76, 0.9, "height of the neck"),
        Param::new(
            "smoothness",
            0.12,
            0.08,
            0.2,
            "spread of the profile blend (fraction of height)",
        ),
        Param::new("wall", 0.02, 0.008, 0.035, "half thickness of the wall"),
        Param::new(
            "base_thickness",
            0.04,
            0.02,
            0.08,
            "thickness of the solid bottom",
        ),
        Param::new("foot_height", 0.03, 0.01, 0.06, "height of the foot ring"),
        Param::new(
            "foot_radius",
            0.9,
            0.6,
            1.1,
            "foot radius (fraction of the bottom radius)",
        ),
        Param::new(
            "lip",
            0.015,
            0.006,
            0.03,
            "radius of the rolled lip at the mouth",
        ),
        Param::new(
            "handle_size",
            0.08,
            0.04,
            0.12,
            "radius of the handle rings",
        ),
        Param::new(
            "handle_thickness",
            0.015,
            0.008,
            0.025,
            "thickness of the handles",
        ),
        Param::new(
            "handle_height",
            0.6,
            0.4,
            0.75,
            "height of the handles (fraction of height)",
        ),
        Param::new(
            "ovality",
            1.0,
            0.85,
            1.15,
            "stretch of the body along x against z",
        ),
        Param::new(
            "lean",
            0.0,
            -0.12,
            0.12,
            "shear of the body along x with height",
        ),
    ];
    let h = p("height");
    let w = p("body_width");
    let at = |name: &str| -> Scalar { h.clone() * p(name) };
    let heights = vec![
        0.0.into(),
        at("h_bottom_curve"),
        at("h_belly"),
        at("h_shoulder"),
        at("h_neck"),
        h.clone(),
    ];
    let radius = |name: &str| -> Scalar { w.clone() * p(name) };
    let radii: Vec<Scalar> = [
        "r_bottom",
        "r_bottom_curve",
        "r_belly",
        "r_shoulder",
        "r_neck",
        "r_mouth",
    ]
    .iter()
    .map(|n| radius(n))
    .collect();
    let profile = Shape::RadialProfile {
        heights,
        radii,
        spread: h.clone() * p("smoothness"),
    };

    // Outer solid between y = 0 and the mouth; the cavity above the base, open at the top.
    let slab = |lo: Scalar, hi: Scalar| {
        let c = (lo.clone() + hi.clone()) * 0.5;
        rect([Scalar::from(2.0), (hi - lo) * 0.5]).translate([0.0.into(), c])
    };
    let outer = (profile.clone() & slab(0.0.into(), h.clone())).round(p("wall"));
    let cavity = profile & slab(p("base_thickness"), h.clone() + 0.5);
    let body2d = outer.smooth_difference(cavity, 0.004);
    let body = body2d.revolve(0.0);

    // The rolled lip: a torus on the mouth's rim.
    let lip = torus(
        radius("r_mouth") + p("wall") * 0.5,
        p("lip") + p("wall") * 0.5,
    )
    .translate([0.0.into(), h.clone(), 0.0.into()]);
    // The foot: a short rounded disc under the bottom.
    let foot = capped_cylinder(
        radius("r_bottom") * p("foot_radius"),
        p("foot_height") * 0.5,
    )
    .round(0.004)
    .translate([0.0.into(), -(p("foot_height") * 0.5), 0.0.into()]);
    // Handles: rings in the xy plane, sunk into the body at the handle height.
    let attach = w.clone() * (p("r_belly") + p("r_shoulder")) * 0.45;
    let ring = torus(p("handle_size"), p("handle_thickness"))
        .rotate(Axis::X, std::f64::consts::FRAC_PI_2)
        .translate([
            attach + p("handle_size") * 0.6,
            at("handle_height"),
            0.0.into(),
        ])
        .mirror(Axis::X);
    let vase = smooth_union(vec![body, lip, foot], 0.006).smooth_union(ring, 0.01);
    let shape = vase
        .shear(p("lean"))
        .stretch([p("ovality"), 1.0.into(), 1.0 / p("ovality")])
        .translate([0.0.into(), -(h * 0.5), 0.0.into()]);
    Model::new(
        "vase",
        "a vase: a hollow revolved profile with foot, lip and handles",
        params,
        shape,
    )
    .expect("built-in vase is valid")
}
