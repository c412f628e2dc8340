//! Single primitives with their centre as parameters, for probing and tests.

use super::Family;
use crate::builder::*;
use crate::{Model, Param, Shape, p};

fn centred(name: &str, summary: &str, dim: u8, mut params: Vec<Param>, shape: Shape) -> Model {
    let mut by = vec![p("cx"), p("cy")];
    params.push(Param::new("cx", 0.0, -0.5, 0.5, "centre x"));
    params.push(Param::new("cy", 0.0, -0.5, 0.5, "centre y"));
    if dim == 3 {
        by.push(p("cz"));
        params.push(Param::new("cz", 0.0, -0.5, 0.5, "centre z"));
    }
    let shape = Shape::Translate {
        by,
        child: Box::new(shape),
    };
    Model::new(name, summary, params, shape).expect("built-in primitive is valid")
}

fn circle_model() -> Model {
    centred(
        "circle",
        "a circle (2D)",
        2,
        vec![Param::new("radius", 0.5, 0.05, 0.5, "radius")],
        circle(p("radius")),
    )
}
fn ellipse_model() -> Model {
    centred(
        "ellipse",
        "an ellipse made by stretching a circle (2D); curvature varies along it",
        2,
        vec![
            Param::new("radius", 0.25, 0.05, 0.45, "radius before stretching"),
            Param::new("sx", 1.8, 0.5, 2.0, "stretch along x"),
            Param::new("sy", 1.0, 0.5, 2.0, "stretch along y"),
        ],
        circle(p("radius")).stretch([p("sx"), p("sy")]),
    )
}
fn rounded_rect_model() -> Model {
    centred(
        "rounded-rect",
        "a rectangle with rounded corners (2D)",
        2,
        vec![
            Param::new("hx", 0.4, 0.05, 0.45, "half width"),
            Param::new("hy", 0.3, 0.05, 0.45, "half height"),
            Param::new("radius", 0.1, 0.0, 0.2, "corner radius"),
        ],
        rounded_rect([p("hx"), p("hy")], p("radius")),
    )
}
fn sphere_model() -> Model {
    centred(
        "sphere",
        "a sphere",
        3,
        vec![Param::new("radius", 0.5, 0.05, 0.5, "radius")],
        sphere(p("radius")),
    )
}
fn cylinder_model() -> Model {
    centred(
        "cylinder",
        "an infinite cylinder along the y axis",
        3,
        vec![Param::new("radius", 0.3, 0.05, 0.5, "radius")],
        cylinder(p("radius")),
    )
}
fn torus_model() -> Model {
    centred(
        "torus",
        "a torus about the y axis, its equator in the plane y = 0",
        3,
        vec![
            Param::new("major", 0.5, 0.1, 0.6, "radius of the centre circle"),
            Param::new("minor", 0.2, 0.02, 0.3, "radius of the tube"),
        ],
        torus(p("major"), p("minor")),
    )
}
fn rounded_box_model() -> Model {
    centred(
        "rounded-box",
        "a box with rounded edges",
        3,
        vec![
            Param::new("hx", 0.4, 0.05, 0.45, "half size x"),
            Param::new("hy", 0.3, 0.05, 0.45, "half size y"),
            Param::new("hz", 0.2, 0.05, 0.45, "half size z"),
            Param::new("radius", 0.1, 0.0, 0.2, "edge radius"),
        ],
        rounded_box([p("hx"), p("hy"), p("hz")], p("radius")),
    )
}
fn capsule_model() -> Model {
    centred(
        "capsule",
        "a capsule along the y axis",
        3,
        vec![
            Param::new(
                "half_length",
                0.3,
                0.0,
                0.5,
                "half length of the axis segment",
            ),
            Param::new("radius", 0.2, 0.05, 0.4, "radius"),
        ],
        capsule(
            [0.0.into(), -p("half_length"), 0.0.into()],
            [0.0.into(), p("half_length"), 0.0.into()],
            p("radius"),
        ),
    )
}
fn cone_model() -> Model {
    centred(
        "cone",
        "a truncated cone along the y axis",
        3,
        vec![
            Param::new("bottom", 0.4, 0.0, 0.5, "radius at the bottom"),
            Param::new("top", 0.15, 0.0, 0.5, "radius at the top"),
            Param::new("half_height", 0.35, 0.05, 0.45, "half height"),
        ],
        cone(p("bottom"), p("top"), p("half_height")),
    )
}

pub(super) fn families() -> Vec<Family> {
    vec![
        Family {
            name: "circle",
            summary: "a circle (2D): radius, cx, cy",
            build: circle_model,
        },
        Family {
            name: "ellipse",
            summary: "a stretched circle (2D): radius, sx, sy, cx, cy",
            build: ellipse_model,
        },
        Family {
            name: "rounded-rect",
            summary: "a rounded rectangle (2D)",
            build: rounded_rect_model,
        },
        Family {
            name: "sphere",
            summary: "a sphere: radius, cx, cy, cz",
            build: sphere_model,
        },
        Family {
            name: "cylinder",
            summary: "an infinite cylinder along y: radius, cx, cy, cz",
            build: cylinder_model,
        },
        Family {
            name: "torus",
            summary: "a torus about y: major, minor, cx, cy, cz",
            build: torus_model,
        },
        Family {
            name: "rounded-box",
            summary: "a rounded box: hx, hy, hz, radius, cx, cy, cz",
            build: rounded_box_model,
        },
        Family {
            name: "capsule",
            summary: "a capsule along y",
            build: capsule_model,
        },
        Family {
            name: "cone",
            summary: "a truncated cone along y",
            build: cone_model,
        },
    ]
}
