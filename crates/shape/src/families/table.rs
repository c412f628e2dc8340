//! `table`: a rounded top on four tapered, splayed legs, with an apron and stretchers.
//!
//! Coordinates: y up, the table centred at the origin, floor at `-height/2`.
//! Discrete choices (four legs, rectangular top) are fixed, as in the paper's
//! GeoCode tables; the 12 continuous parameters vary.

use crate::builder::*;
use crate::{Axis, Model, Param, Scalar, p};

pub(super) fn table() -> Model {
    let params = vec![
        Param::new("top_width", 0.5, 0.35, 0.6, "half width of the top along x"),
        Param::new(
            "top_depth",
            0.35,
            0.25,
            0.5,
            "half depth of the top along z",
        ),
        Param::new("top_thickness", 0.05, 0.025, 0.08, "thickness of the top"),
        Param::new(
            "corner_radius",
            0.08,
            0.01,
            0.2,
            "rounding of the top's corners seen from above",
        ),
        Param::new(
            "edge_radius",
            0.01,
            0.006,
            0.02,
            "rounding of the top's edge profile",
        ),
        Param::new("height", 0.75, 0.5, 0.85, "total height, floor to top"),
        Param::new("leg_radius", 0.035, 0.025, 0.06, "leg radius under the top"),
        Param::new(
            "leg_taper",
            0.8,
            0.5,
            1.0,
            "leg radius at the floor, as a fraction of the top radius",
        ),
        Param::new(
            "leg_inset",
            0.08,
            0.04,
            0.15,
            "distance of the legs from the top's corners",
        ),
        Param::new(
            "leg_splay",
            0.05,
            0.0,
            0.2,
            "outward lean of the legs (radians)",
        ),
        Param::new(
            "apron_height",
            0.06,
            0.02,
            0.12,
            "height of the apron boards under the top",
        ),
        Param::new(
            "stretcher_height",
            0.25,
            0.1,
            0.5,
            "height of the stretchers between legs, as a fraction of leg length",
        ),
    ];
    let half_h = p("height") * 0.5;
    let under_top = half_h.clone() - p("top_thickness");
    let leg_len = p("height") - p("top_thickness");
    let lx = p("top_width") - p("leg_inset");
    let lz = p("top_depth") - p("leg_inset");

    // The top: a rounded rectangle in plan (x, z), extruded to the thickness, then rounded.
    let e = p("edge_radius");
    let plan = rounded_rect(
        [p("top_width") - e.clone(), p("top_depth") - e.clone()],
        (p("corner_radius") - e.clone()).max(0.0),
    );
    let top = plan
        .extrude(p("top_thickness") * 0.5 - e.clone())
        .round(e)
        // Extrusion runs along z; turn it so the thickness runs along y.
        .rotate(Axis::X, std::f64::consts::FRAC_PI_2)
        .translate([
            0.0.into(),
            half_h.clone() - p("top_thickness") * 0.5,
            0.0.into(),
        ]);

    // One leg in the +x, +z quadrant, hanging from (lx, under_top, lz), leaning outward.
    let leg = cone(
        p("leg_radius") * p("leg_taper"),
        p("leg_radius"),
        leg_len.clone() * 0.5,
    )
    .translate([0.0.into(), -(leg_len.clone() * 0.5), 0.0.into()])
    .rotate(Axis::Z, p("leg_splay"))
    .rotate(Axis::X, -p("leg_splay"))
    .translate([lx.clone(), under_top.clone(), lz.clone()]);

    // Apron boards along both edges of the quadrant, just under the top.
    let board = p("leg_radius") * 0.6;
    let ay = under_top.clone() - p("apron_height") * 0.5;
    let apron_x = rounded_box([lx.clone(), p("apron_height") * 0.5, board.clone()], 0.004)
        .translate([0.0.into(), ay.clone(), lz.clone()]);
    let apron_z = rounded_box([board.clone(), p("apron_height") * 0.5, lz.clone()], 0.004)
        .translate([lx.clone(), ay, 0.0.into()]);

    // Stretchers between the legs, at a fraction of the leg length above the floor.
    let sy: Scalar = -half_h + leg_len * p("stretcher_height");
    let sr = p("leg_radius") * 0.6;
    let str_x = capsule(
        [-lx.clone(), sy.clone(), lz.clone()],
        [lx.clone(), sy.clone(), lz.clone()],
        sr.clone(),
    );
    let str_z = capsule([lx.clone(), sy.clone(), -lz.clone()], [lx, sy, lz], sr);

    let quadrant = smooth_union(vec![leg, apron_x, apron_z, str_x, str_z], 0.01)
        .mirror(Axis::X)
        .mirror(Axis::Z);
    let shape = top.smooth_union(quadrant, 0.01);
    Model::new(
        "table",
        "a table: top, four tapered legs, apron and stretchers",
        params,
        shape,
    )
    .expect("built-in table is valid")
}
