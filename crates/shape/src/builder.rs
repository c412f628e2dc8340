//! The builder API: constructors and operators, as the paper's Python trees.
//!
//! ```
//! use idrag_shape::builder::*;
//! use idrag_shape::{Scalar, p};
//! // A capsule-legged stool: a rounded seat smoothly joined to a leg.
//! let zero = || Scalar::from(0.0);
//! let seat = rounded_box([0.5, 0.05, 0.5], 0.02).translate([zero(), p("height"), zero()]);
//! let leg = capped_cylinder(0.05, p("height") * 0.5).translate([zero(), p("height") * 0.5, zero()]);
//! let stool = seat.smooth_union(leg, 0.03);
//! assert_eq!(stool.dim().unwrap(), 3);
//! ```

use crate::expr::Scalar;
use crate::node::{Axis, Shape};

fn v<const N: usize>(a: [impl Into<Scalar>; N]) -> Vec<Scalar> {
    a.into_iter().map(Into::into).collect()
}

pub fn circle(radius: impl Into<Scalar>) -> Shape {
    Shape::Circle {
        radius: radius.into(),
    }
}
pub fn rect(half: [impl Into<Scalar>; 2]) -> Shape {
    Shape::Rect { half: v(half) }
}
pub fn rounded_rect(half: [impl Into<Scalar>; 2], radius: impl Into<Scalar>) -> Shape {
    Shape::RoundedRect {
        half: v(half),
        radius: radius.into(),
    }
}
pub fn segment(
    a: [impl Into<Scalar>; 2],
    b: [impl Into<Scalar>; 2],
    radius: impl Into<Scalar>,
) -> Shape {
    Shape::Segment {
        a: v(a),
        b: v(b),
        radius: radius.into(),
    }
}
pub fn polygon(points: Vec<[Scalar; 2]>) -> Shape {
    Shape::Polygon {
        points: points.into_iter().map(|q| q.to_vec()).collect(),
    }
}
pub fn sphere(radius: impl Into<Scalar>) -> Shape {
    Shape::Sphere {
        radius: radius.into(),
    }
}
pub fn cuboid(half: [impl Into<Scalar>; 3]) -> Shape {
    Shape::Box { half: v(half) }
}
pub fn rounded_box(half: [impl Into<Scalar>; 3], radius: impl Into<Scalar>) -> Shape {
    Shape::RoundedBox {
        half: v(half),
        radius: radius.into(),
    }
}
pub fn capsule(
    a: [impl Into<Scalar>; 3],
    b: [impl Into<Scalar>; 3],
    radius: impl Into<Scalar>,
) -> Shape {
    Shape::Capsule {
        a: v(a),
        b: v(b),
        radius: radius.into(),
    }
}
pub fn cylinder(radius: impl Into<Scalar>) -> Shape {
    Shape::Cylinder {
        radius: radius.into(),
    }
}
pub fn capped_cylinder(radius: impl Into<Scalar>, half_height: impl Into<Scalar>) -> Shape {
    Shape::CappedCylinder {
        radius: radius.into(),
        half_height: half_height.into(),
    }
}
pub fn cone(
    bottom: impl Into<Scalar>,
    top: impl Into<Scalar>,
    half_height: impl Into<Scalar>,
) -> Shape {
    Shape::Cone {
        bottom: bottom.into(),
        top: top.into(),
        half_height: half_height.into(),
    }
}
pub fn torus(major: impl Into<Scalar>, minor: impl Into<Scalar>) -> Shape {
    Shape::Torus {
        major: major.into(),
        minor: minor.into(),
    }
}
pub fn plane(normal: Vec<Scalar>, offset: impl Into<Scalar>) -> Shape {
    Shape::Plane {
        normal,
        offset: offset.into(),
    }
}
pub fn union(children: Vec<Shape>) -> Shape {
    Shape::Union { children }
}
pub fn smooth_union(children: Vec<Shape>, k: impl Into<Scalar>) -> Shape {
    Shape::SmoothUnion {
        children,
        k: k.into(),
    }
}
pub fn mix(children: Vec<Shape>, weights: Vec<Scalar>) -> Shape {
    Shape::Mix { children, weights }
}

impl Shape {
    pub fn translate<const N: usize>(self, by: [impl Into<Scalar>; N]) -> Shape {
        Shape::Translate {
            by: v(by),
            child: Box::new(self),
        }
    }
    pub fn rotate(self, axis: Axis, angle: impl Into<Scalar>) -> Shape {
        Shape::Rotate {
            axis,
            angle: angle.into(),
            child: Box::new(self),
        }
    }
    pub fn scale(self, by: impl Into<Scalar>) -> Shape {
        Shape::Scale {
            by: vec![by.into()],
            child: Box::new(self),
        }
    }
    pub fn stretch<const N: usize>(self, by: [impl Into<Scalar>; N]) -> Shape {
        Shape::Scale {
            by: v(by),
            child: Box::new(self),
        }
    }
    pub fn shear(self, k: impl Into<Scalar>) -> Shape {
        Shape::Shear {
            k: k.into(),
            child: Box::new(self),
        }
    }
    pub fn bend(self, k: impl Into<Scalar>) -> Shape {
        Shape::Bend {
            k: k.into(),
            child: Box::new(self),
        }
    }
    pub fn twist(self, k: impl Into<Scalar>) -> Shape {
        Shape::Twist {
            k: k.into(),
            child: Box::new(self),
        }
    }
    pub fn mirror(self, axis: Axis) -> Shape {
        Shape::Mirror {
            axis,
            child: Box::new(self),
        }
    }
    pub fn polar_repeat(self, count: u32) -> Shape {
        Shape::PolarRepeat {
            count,
            child: Box::new(self),
        }
    }
    pub fn round(self, radius: impl Into<Scalar>) -> Shape {
        Shape::Round {
            radius: radius.into(),
            child: Box::new(self),
        }
    }
    pub fn shell(self, thickness: impl Into<Scalar>) -> Shape {
        Shape::Shell {
            thickness: thickness.into(),
            child: Box::new(self),
        }
    }
    pub fn smooth_union(self, other: Shape, k: impl Into<Scalar>) -> Shape {
        Shape::SmoothUnion {
            children: vec![self, other],
            k: k.into(),
        }
    }
    pub fn smooth_intersection(self, other: Shape, k: impl Into<Scalar>) -> Shape {
        Shape::SmoothIntersection {
            children: vec![self, other],
            k: k.into(),
        }
    }
    pub fn smooth_difference(self, other: Shape, k: impl Into<Scalar>) -> Shape {
        Shape::SmoothDifference {
            a: Box::new(self),
            b: Box::new(other),
            k: k.into(),
        }
    }
    pub fn lerp(self, other: Shape, t: impl Into<Scalar>) -> Shape {
        Shape::Lerp {
            a: Box::new(self),
            b: Box::new(other),
            t: t.into(),
        }
    }
    pub fn revolve(self, offset: impl Into<Scalar>) -> Shape {
        Shape::Revolve {
            offset: offset.into(),
            profile: Box::new(self),
        }
    }
    pub fn extrude(self, half_height: impl Into<Scalar>) -> Shape {
        Shape::Extrude {
            half_height: half_height.into(),
            profile: Box::new(self),
        }
    }
}

/// `a | b`: union.
impl std::ops::BitOr for Shape {
    type Output = Shape;
    fn bitor(self, o: Shape) -> Shape {
        match self {
            Shape::Union { mut children } => {
                children.push(o);
                Shape::Union { children }
            }
            s => Shape::Union {
                children: vec![s, o],
            },
        }
    }
}
/// `a & b`: intersection.
impl std::ops::BitAnd for Shape {
    type Output = Shape;
    fn bitand(self, o: Shape) -> Shape {
        match self {
            Shape::Intersection { mut children } => {
                children.push(o);
                Shape::Intersection { children }
            }
            s => Shape::Intersection {
                children: vec![s, o],
            },
        }
    }
}
/// `a - b`: difference.
impl std::ops::Sub for Shape {
    type Output = Shape;
    fn sub(self, o: Shape) -> Shape {
        Shape::Difference {
            a: Box::new(self),
            b: Box::new(o),
        }
    }
}
