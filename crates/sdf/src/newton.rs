//! Newton steps onto a zero set, the one projection that edits (a constraint's point
//! moved onto the surface), picking (a click snapped to the outline) and sampling (a
//! mesh vertex moved onto the exact surface) share.
//!
//! Each step moves along `u` (the unit gradient, or a given direction) by
//! `t = (f − s·aim) / (∇f · u)`, where `s` is the sign of `f` at the start: with
//! `aim = 0` and `u = ∇f/|∇f|` that is the classic `x ← x − f ∇f / |∇f|²`. With
//! [`keep_side`](Newton::keep_side) a step that would cross the zero set is halved
//! until it does not, so the point arrives from its own side.

/// How the steps go and when they stop.
#[derive(Clone, Copy, Debug)]
pub struct Newton<'a> {
    /// The most steps.
    pub steps: usize,
    /// Arrived when `|f| / |∇f|` (the distance to the zero set, to first order) is
    /// at most this.
    pub arrived: f64,
    /// Below this `|∇f|` there is no direction to the zero set (a centre, a crease).
    pub flat: f64,
    /// Step along this direction instead of the gradient.
    pub along: Option<&'a [f64]>,
    /// Aim each step at `f = ±aim` on the start's side.
    pub aim: f64,
    /// Halve a step (up to 40 times) while it would cross the zero set.
    pub keep_side: bool,
    /// Stop when the point is farther than this from the start.
    pub within: f64,
}

impl Default for Newton<'_> {
    fn default() -> Self {
        Newton {
            steps: 40,
            arrived: 1e-6,
            flat: 1e-6,
            along: None,
            aim: 0.0,
            keep_side: false,
            within: f64::INFINITY,
        }
    }
}

/// Why the steps stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NewtonEnd {
    Arrived,
    /// `|∇f|` fell below [`Newton::flat`].
    Flat,
    /// The direction is tangent to the level set: no step reaches it.
    Tangent,
    /// The value or gradient is NaN or infinite.
    NotFinite,
    /// The point went farther than [`Newton::within`] from the start.
    Left,
    /// [`Newton::steps`] steps did not arrive.
    Steps,
}

/// Where the steps stopped, with the field there.
#[derive(Clone, Debug, PartialEq)]
pub struct NewtonPoint {
    pub x: Vec<f64>,
    pub value: f64,
    pub gradient: Vec<f64>,
    pub end: NewtonEnd,
}

impl NewtonPoint {
    pub fn arrived(&self) -> bool {
        self.end == NewtonEnd::Arrived
    }
    /// `|∇f|` at the point.
    pub fn slope(&self) -> f64 {
        norm(&self.gradient)
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A field as Newton reads it: the value and the gradient at a point.
pub type ValueGradient<'a> = dyn FnMut(&[f64]) -> (f64, Vec<f64>) + 'a;

/// Newton steps from `start` on the field `eval`.
pub fn newton(eval: &mut ValueGradient<'_>, start: &[f64], o: &Newton<'_>) -> NewtonPoint {
    let mut x = start.to_vec();
    let (mut value, mut gradient) = eval(&x);
    let side = value.signum();
    let mut end = NewtonEnd::Steps;
    for _ in 0..o.steps {
        let g = norm(&gradient);
        if !(value.is_finite() && g.is_finite()) {
            end = NewtonEnd::NotFinite;
            break;
        }
        if value.abs() / g.max(1e-300) <= o.arrived {
            end = NewtonEnd::Arrived;
            break;
        }
        if g < o.flat {
            end = NewtonEnd::Flat;
            break;
        }
        let (u, slope): (Vec<f64>, f64) = match o.along {
            Some(u) => (u.to_vec(), gradient.iter().zip(u).map(|(a, b)| a * b).sum()),
            None => (gradient.iter().map(|v| v / g).collect(), g),
        };
        if slope.abs() < 1e-12 {
            end = NewtonEnd::Tangent;
            break;
        }
        let mut t = (value - side * o.aim) / slope;
        for halvings in 0..40 {
            let next: Vec<f64> = x.iter().zip(&u).map(|(xi, ui)| xi - t * ui).collect();
            let (v, grad) = eval(&next);
            if !o.keep_side || v * side >= 0.0 || halvings == 39 {
                (x, value, gradient) = (next, v, grad);
                break;
            }
            t *= 0.5;
        }
        let moved: Vec<f64> = x.iter().zip(start).map(|(a, b)| a - b).collect();
        if norm(&moved) > o.within {
            end = NewtonEnd::Left;
            break;
        }
    }
    NewtonPoint {
        x,
        value,
        gradient,
        end,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `f = |x|² − r²`: not a distance, so Newton takes several steps.
    fn circle(x: &[f64]) -> (f64, Vec<f64>) {
        (
            x[0] * x[0] + x[1] * x[1] - 0.25,
            vec![2.0 * x[0], 2.0 * x[1]],
        )
    }

    #[test]
    fn steps_reach_the_circle_along_the_gradient_or_a_direction() {
        let p = newton(&mut circle, &[0.9, 0.3], &Newton::default());
        assert!(p.arrived(), "{p:?}");
        assert!((p.x[0].hypot(p.x[1]) - 0.5).abs() < 1e-6);
        // Along the gradient the point keeps its angle.
        assert!((p.x[1] / p.x[0] - 1.0 / 3.0).abs() < 1e-9);
        let up = [0.0, 1.0];
        let along = Newton {
            along: Some(&up),
            ..Newton::default()
        };
        let q = newton(&mut circle, &[0.3, 0.9], &along);
        assert!(q.arrived() && (q.x[0] - 0.3).abs() < 1e-12);
        assert!((q.x[1] - 0.4).abs() < 1e-6, "{q:?}");
    }

    #[test]
    fn a_kept_side_arrives_from_outside_and_a_centre_is_flat() {
        let outside = Newton {
            aim: 1e-4,
            keep_side: true,
            arrived: 1e-3,
            ..Newton::default()
        };
        let p = newton(&mut circle, &[2.0, 0.0], &outside);
        assert!(p.arrived() && p.value > 0.0, "{p:?}");
        let centre = newton(&mut circle, &[0.0, 0.0], &Newton::default());
        assert_eq!(centre.end, NewtonEnd::Flat);
        let near = Newton {
            within: 0.1,
            ..Newton::default()
        };
        assert_eq!(newton(&mut circle, &[2.0, 0.0], &near).end, NewtonEnd::Left);
        let mut nan = |_: &[f64]| (f64::NAN, vec![1.0, 0.0]);
        assert_eq!(
            newton(&mut nan, &[0.0, 0.0], &Newton::default()).end,
            NewtonEnd::NotFinite
        );
    }
}
