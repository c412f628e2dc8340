//! The paper's procedural models (ImplicitDrag §4–5, Figs. 1–9): `emoji` (2D, 7
//! parameters), `flower` (6), `cup` (11), `snowman` (11) and `house` (20), built
//! with the library's own operators. Edges a user may drag are rounded so that
//! second derivatives exist there (paper §6: "slightly rounded primitives").

use crate::builder::*;
use crate::{Axis, Model, Param, Scalar, Shape, p};
use std::f64::consts::FRAC_PI_2;

fn zero() -> Scalar {
    Scalar::from(0.0)
}

/// The face features of one key expression, as holes in the face disc.
struct Expression {
    name: &'static str,
    meaning: &'static str,
    /// Eyebrow tilts (left, right; radians, positive raises the outer end) and lift.
    brows: (f64, f64, f64),
    eyes: Eyes,
    /// Distance of each eye from the face's vertical axis.
    eye_x: f64,
    mouth: Mouth,
}

enum Eyes {
    /// Open ellipses with this vertical stretch.
    Open(f64),
    /// Squinting arcs `^ ^`: concave below.
    Squint,
}

enum Mouth {
    /// An arc through `(0, y)` with signed curvature `k` (positive smiles).
    Arc { y: f64, k: f64, half_width: f64 },
    /// An open mouth: an ellipse of radii `(rx, ry)` at height `y`.
    Open { y: f64, rx: f64, ry: f64 },
    /// A laughing "D": the lower half of a disc.
    Laugh { y: f64, r: f64 },
}

fn expressions() -> Vec<Expression> {
    vec![
        Expression {
            name: "neutral",
            meaning: "weight of the neutral face (straight mouth)",
            brows: (0.0, 0.0, 0.0),
            eyes: Eyes::Open(1.4),
            eye_x: 0.28,
            mouth: Mouth::Arc {
                y: -0.38,
                k: 0.2,
                half_width: 0.24,
            },
        },
        Expression {
            name: "happy",
            meaning: "weight of the smiling face (squinting, smiling eyes)",
            brows: (0.1, 0.1, 0.02),
            eyes: Eyes::Squint,
            eye_x: 0.28,
            mouth: Mouth::Arc {
                y: -0.42,
                k: 2.6,
                half_width: 0.3,
            },
        },
        Expression {
            name: "sad",
            meaning: "weight of the sad face (mouth curved down, brows up in the middle)",
            brows: (-0.35, -0.35, 0.0),
            eyes: Eyes::Open(1.2),
            eye_x: 0.28,
            mouth: Mouth::Arc {
                y: -0.36,
                k: -2.4,
                half_width: 0.24,
            },
        },
        Expression {
            name: "surprised",
            meaning: "weight of the surprised face (wide open mouth, raised brows)",
            brows: (0.0, 0.0, 0.08),
            eyes: Eyes::Open(1.7),
            eye_x: 0.28,
            mouth: Mouth::Open {
                y: -0.4,
                rx: 0.16,
                ry: 0.25,
            },
        },
        Expression {
            name: "angry",
            meaning: "weight of the angry face (brows down in the middle)",
            brows: (0.45, 0.45, -0.03),
            eyes: Eyes::Open(1.1),
            eye_x: 0.28,
            mouth: Mouth::Arc {
                y: -0.4,
                k: -1.2,
                half_width: 0.22,
            },
        },
        Expression {
            name: "laughing",
            meaning: "weight of the laughing face (the smiling eyes a little apart, open mouth)",
            brows: (0.1, 0.1, 0.02),
            eyes: Eyes::Squint,
            eye_x: 0.3,
            mouth: Mouth::Laugh { y: -0.22, r: 0.33 },
        },
        Expression {
            name: "skeptical",
            meaning: "weight of the skeptical face (one brow raised, flat mouth)",
            brows: (-0.1, 0.3, 0.06),
            eyes: Eyes::Open(1.3),
            eye_x: 0.28,
            mouth: Mouth::Arc {
                y: -0.4,
                k: 0.0,
                half_width: 0.2,
            },
        },
    ]
}

/// The face field of one expression: the disc minus eyes, brows and mouth.
fn face(e: &Expression) -> Shape {
    let (tl, tr, lift) = e.brows;
    let brow = |side: f64, tilt: f64| {
        // Outer end raised by `tilt` (mirrored for the right brow).
        let (c, s) = (tilt.cos(), tilt.sin());
        let (hx, cx, cy) = (0.12, 0.28 * side, 0.43 + lift);
        segment(
            [cx - side * hx * c, cy - hx * s],
            [cx + side * hx * c, cy + hx * s],
            0.028,
        )
    };
    let eye = |side: f64| -> Shape {
        match e.eyes {
            Eyes::Open(stretch) => circle(0.07)
                .stretch([1.0, stretch])
                .translate([e.eye_x * side, 0.18]),
            Eyes::Squint => {
                // An arch: the upper half of a ring, its ends rounded.
                let ring = circle(0.09).shell(0.022);
                (ring & rect([0.2, 0.1]).translate([0.0, 0.1]))
                    .round(0.006)
                    .translate([e.eye_x * side, 0.14])
            }
        }
    };
    let mouth = match e.mouth {
        Mouth::Arc { y, k, half_width } => {
            if k.abs() < 0.05 {
                segment([-half_width, y], [half_width, y], 0.03)
            } else {
                // A ring of radius 1/|k| whose lowest (k > 0) or highest point is (0, y).
                let r = 1.0 / k.abs();
                let cy = y + r * k.signum();
                let ring = circle(r).shell(0.03).translate([0.0, cy]);
                let band = rect([half_width, 0.2]).translate([0.0, y]);
                (ring & band).round(0.008)
            }
        }
        Mouth::Open { y, rx, ry } => circle(rx).stretch([1.0, ry / rx]).translate([0.0, y]),
        Mouth::Laugh { y, r } => (circle(r) & rect([r, r * 0.5]).translate([0.0, -r * 0.5]))
            .round(0.02)
            .translate([0.0, y]),
    };
    let features = union(vec![
        brow(-1.0, tl),
        brow(1.0, tr),
        eye(-1.0),
        eye(1.0),
        mouth,
    ]);
    circle(0.8).smooth_difference(features, 0.01)
}

/// `emoji` (2D, Figs. 2–6): a face interpolated between 7 key expressions; each
/// parameter is one expression's weight in `Σ wᵢ fᵢ / Σ wᵢ` (a faint neutral face
/// with weight 0.01 keeps the sum away from zero).
pub(super) fn emoji() -> Model {
    let keys = expressions();
    let params = keys
        .iter()
        .map(|e| {
            Param::new(
                e.name,
                if e.name == "happy" { 1.0 } else { 0.0 },
                0.0,
                1.0,
                e.meaning,
            )
        })
        .collect();
    let mut children: Vec<Shape> = keys.iter().map(face).collect();
    let mut weights: Vec<Scalar> = keys.iter().map(|e| p(e.name)).collect();
    children.push(face(&keys[0]));
    weights.push(0.01.into());
    Model::new(
        "emoji",
        "a face interpolated between 7 key expressions",
        params,
        mix(children, weights),
    )
    .expect("built-in emoji is valid")
}

/// `flower` (3D, Figs. 1, 9a): five petals around a heart, turned, opened, bent
/// and thickened by the parameters.
pub(super) fn flower() -> Model {
    let params = vec![
        Param::new(
            "rotation",
            0.0,
            -0.8,
            0.8,
            "turn of the petals about the vertical axis (radians)",
        ),
        Param::new(
            "opening",
            0.45,
            0.0,
            1.3,
            "angle of the petals above the horizontal (radians; larger closes the flower)",
        ),
        Param::new(
            "bend",
            0.0,
            -2.5,
            2.5,
            "curl of the petals (1/length; positive curls them upward)",
        ),
        Param::new("thickness", 0.035, 0.015, 0.08, "half thickness of a petal"),
        Param::new("length", 0.5, 0.3, 0.6, "petal length"),
        Param::new("width", 0.15, 0.08, 0.22, "half width of a petal"),
    ];
    let petal = sphere(1.0)
        .stretch([p("length") * 0.5, p("thickness"), p("width")])
        .translate([p("length") * 0.5 + 0.06, zero(), zero()])
        .bend(p("bend"))
        .rotate(Axis::Z, p("opening"));
    let petals = petal.polar_repeat(5).rotate(Axis::Y, p("rotation"));
    let heart = sphere(0.13);
    let stem = capsule([0.0, -0.7, 0.0], [0.0, 0.0, 0.0], 0.03);
    let shape = smooth_union(vec![heart, petals, stem], 0.03).translate([0.0, 0.1, 0.0]);
    Model::new(
        "flower",
        "a flower: five petals around a heart",
        params,
        shape,
    )
    .expect("built-in flower is valid")
}

/// `cup` (3D, Fig. 9b): a tapered, rounded-rim cup with a handle.
pub(super) fn cup() -> Model {
    let params = vec![
        Param::new(
            "radius",
            0.38,
            0.25,
            0.5,
            "radius of the wall's middle at the rim",
        ),
        Param::new(
            "wall",
            0.035,
            0.015,
            0.07,
            "thickness of the wall (the rim's diameter)",
        ),
        Param::new("height", 0.75, 0.5, 0.95, "height"),
        Param::new(
            "rim",
            0.015,
            0.006,
            0.03,
            "rounding radius of the edges (added to the rim's half-round)",
        ),
        Param::new("base", 0.06, 0.03, 0.12, "thickness of the bottom"),
        Param::new(
            "taper",
            0.8,
            0.6,
            1.0,
            "bottom radius as a fraction of the rim radius",
        ),
        Param::new(
            "handle_radius",
            0.16,
            0.1,
            0.22,
            "radius of the handle ring",
        ),
        Param::new(
            "handle_thickness",
            0.03,
            0.018,
            0.05,
            "thickness of the handle",
        ),
        Param::new(
            "handle_height",
            0.5,
            0.3,
            0.7,
            "height of the handle's centre (fraction of the height)",
        ),
        Param::new(
            "handle_offset",
            0.0,
            -0.06,
            0.08,
            "how far the handle stands off the wall",
        ),
        Param::new(
            "handle_squash",
            1.25,
            1.0,
            1.6,
            "vertical stretch of the handle ring",
        ),
    ];
    // The wall is centred on the cone of radius `radius` (rim) … `taper · radius`
    // (bottom): its outer surface moves with both the width and the thickness, and
    // its top is a half-round of diameter `wall` (a torus), whose curvature 2/wall
    // is what a floating constraint on the rim keeps (Fig. 9b).
    let (r, h) = (p("radius"), p("height"));
    let half = p("wall") * 0.5;
    let rb = r.clone() * p("taper");
    let outer = cone(
        rb.clone() + half.clone(),
        r.clone() + half.clone(),
        h.clone() * 0.5,
    );
    let inner = cone(
        rb.clone() - half.clone(),
        r.clone() - half.clone(),
        h.clone() * 0.5,
    )
    .translate([zero(), p("base"), zero()]);
    let lip = torus(r.clone(), half.clone()).translate([zero(), h.clone() * 0.5, zero()]);
    let y = h.clone() * (p("handle_height") - 0.5);
    // The wall's radius at the handle's height.
    let at = rb.clone() + (r.clone() - rb) * p("handle_height") + half;
    let handle = torus(p("handle_radius"), p("handle_thickness"))
        .rotate(Axis::X, FRAC_PI_2)
        .stretch([1.0.into(), p("handle_squash"), 1.0.into()])
        .translate([
            at + p("handle_radius") * 0.75 + p("handle_offset"),
            y,
            zero(),
        ]);
    let shape = union(vec![outer - inner, lip])
        .smooth_union(handle, 0.02)
        .round(p("rim"));
    Model::new(
        "cup",
        "a cup: tapered wall, rounded rim, handle",
        params,
        shape,
    )
    .expect("built-in cup is valid")
}

/// `snowman` (3D, Figs. 9c–d): body, head, hat, nose and eyes. The body's and the
/// head's heights are separate parameters on purpose (the paper's "poor
/// parameterisation"): dragging the body does not carry the head along.
pub(super) fn snowman() -> Model {
    let params = vec![
        Param::new("body_radius", 0.34, 0.25, 0.42, "radius of the body"),
        Param::new("body_y", -0.42, -0.55, -0.3, "height of the body's centre"),
        Param::new("head_radius", 0.21, 0.15, 0.27, "radius of the head"),
        Param::new("head_y", 0.06, -0.08, 0.2, "height of the head's centre"),
        Param::new(
            "neck",
            0.05,
            0.02,
            0.14,
            "blend radius of the neck (smooth union)",
        ),
        Param::new("hat_radius", 0.14, 0.09, 0.2, "radius of the hat's crown"),
        Param::new("hat_height", 0.2, 0.12, 0.28, "height of the crown"),
        Param::new(
            "hat_tilt",
            0.0,
            -0.5,
            0.5,
            "tilt of the hat about the z axis (radians)",
        ),
        Param::new(
            "brim",
            0.06,
            0.03,
            0.1,
            "how far the brim reaches past the crown",
        ),
        Param::new("nose", 0.12, 0.05, 0.2, "length of the carrot nose"),
        Param::new("eyes", 0.028, 0.015, 0.04, "radius of the eyes"),
    ];
    let (hy, hr) = (p("head_y"), p("head_radius"));
    let body = sphere(p("body_radius")).translate([zero(), p("body_y"), zero()]);
    let head = sphere(hr.clone()).translate([zero(), hy.clone(), zero()]);
    let crown = capped_cylinder(p("hat_radius"), p("hat_height") * 0.5)
        .round(0.012)
        .translate([zero(), p("hat_height") * 0.5, zero()]);
    let brim = capped_cylinder(p("hat_radius") + p("brim"), 0.012).round(0.008);
    // The hat sits on the head and tilts about the head's centre (it slides over
    // the head), crown and brim blended so that curvature is continuous across them.
    let hat = crown
        .smooth_union(brim, 0.01)
        .translate([zero(), hr.clone() * 0.85, zero()])
        .rotate(Axis::Z, p("hat_tilt"))
        .translate([zero(), hy.clone(), zero()]);
    let nose = cone(0.035, 0.004, p("nose") * 0.5)
        .rotate(Axis::X, FRAC_PI_2)
        .translate([zero(), hy.clone(), hr.clone() + p("nose") * 0.4]);
    let eye = sphere(p("eyes"))
        .translate([0.075.into(), hy.clone() + 0.07, hr.clone() * 0.9])
        .mirror(Axis::X);
    let snowman = body.smooth_union(head, p("neck"));
    let shape = smooth_union(vec![snowman, hat, nose, eye], 0.01);
    Model::new(
        "snowman",
        "a snowman: body, head, hat, nose, eyes",
        params,
        shape,
    )
    .expect("built-in snowman is valid")
}

/// `house` (3D, Fig. 7): walls, a pitched roof with overhang, door, windows and a
/// chimney, then bent and twisted as a whole.
pub(super) fn house() -> Model {
    let params = vec![
        Param::new("width", 0.42, 0.25, 0.55, "half width of the walls (x)"),
        Param::new("depth", 0.3, 0.18, 0.45, "half depth of the walls (z)"),
        Param::new("wall_height", 0.45, 0.3, 0.6, "height of the walls"),
        Param::new(
            "roof_height",
            0.28,
            0.12,
            0.4,
            "height of the roof's ridge above the walls",
        ),
        Param::new(
            "overhang",
            0.05,
            0.0,
            0.12,
            "how far the roof reaches past the walls",
        ),
        Param::new("door_width", 0.08, 0.05, 0.14, "half width of the door"),
        Param::new("door_height", 0.24, 0.14, 0.34, "height of the door"),
        Param::new(
            "door_x",
            0.0,
            -0.25,
            0.25,
            "position of the door along the facade",
        ),
        Param::new("window_size", 0.065, 0.035, 0.1, "half size of the windows"),
        Param::new(
            "window_x",
            0.26,
            0.14,
            0.36,
            "distance of the windows from the middle",
        ),
        Param::new(
            "window_y",
            0.28,
            0.18,
            0.42,
            "height of the windows' centres",
        ),
        Param::new(
            "recess",
            0.03,
            0.01,
            0.05,
            "depth of the door and windows into the facade",
        ),
        Param::new(
            "chimney_x",
            0.2,
            -0.3,
            0.3,
            "position of the chimney along the ridge",
        ),
        Param::new(
            "chimney_height",
            0.18,
            0.05,
            0.28,
            "height of the chimney above the roof",
        ),
        Param::new(
            "chimney_width",
            0.05,
            0.03,
            0.08,
            "half width of the chimney",
        ),
        Param::new(
            "rounding",
            0.012,
            0.005,
            0.03,
            "rounding radius of the edges",
        ),
        Param::new(
            "bend",
            0.0,
            -1.0,
            1.0,
            "bend of the whole house in the xy plane (curvature)",
        ),
        Param::new(
            "twist",
            0.0,
            -1.2,
            1.2,
            "twist about the vertical axis (radians per unit height)",
        ),
        Param::new("base_y", -0.4, -0.55, -0.25, "height of the ground floor"),
        Param::new(
            "lean",
            0.0,
            -0.3,
            0.3,
            "shear of the house along x with height",
        ),
    ];
    let (w, d, hw) = (p("width"), p("depth"), p("wall_height"));
    let rr = p("rounding");
    let walls = rounded_box([w.clone(), hw.clone() * 0.5, d.clone()], rr.clone()).translate([
        zero(),
        hw.clone() * 0.5,
        zero(),
    ]);
    let o = p("overhang");
    let roof = polygon(vec![
        [-(w.clone() + o.clone()), hw.clone()],
        [w.clone() + o.clone(), hw.clone()],
        [zero(), hw.clone() + p("roof_height")],
    ])
    .extrude(d.clone() + o.clone())
    .round(rr.clone());
    let chimney = rounded_box(
        [
            p("chimney_width"),
            (p("roof_height") + p("chimney_height")) * 0.5,
            p("chimney_width"),
        ],
        rr.clone(),
    )
    .translate([
        p("chimney_x"),
        hw.clone() + (p("roof_height") + p("chimney_height")) * 0.5,
        zero(),
    ]);
    let hole = |hx: Scalar, hy: Scalar, x: Scalar, y: Scalar| {
        cuboid([hx, hy, p("recess") + 0.05]).translate([x, y, d.clone() + 0.05])
    };
    let door = hole(
        p("door_width"),
        p("door_height") * 0.5,
        p("door_x"),
        p("door_height") * 0.5,
    );
    let window = hole(
        p("window_size"),
        p("window_size"),
        p("window_x"),
        p("window_y"),
    )
    .mirror(Axis::X);
    let house = smooth_union(vec![walls, roof, chimney], 0.01)
        .smooth_difference(door | window, 0.008)
        .shear(p("lean"))
        .twist(p("twist"))
        .bend(p("bend"))
        .translate([zero(), p("base_y"), zero()]);
    Model::new(
        "house",
        "a house: walls, roof, door, windows, chimney, bend and twist",
        params,
        house,
    )
    .expect("built-in house is valid")
}
