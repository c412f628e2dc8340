//! Where a ray first meets a field's zero set: [`first_entry`] from values sampled
//! in one batch (neural fields are cheap per batch, dear per call), and
//! [`first_sign_change`] on an exact `f64` field, refined by bisection to the
//! precision of `f64` (the benchmarks' ground truth).

use crate::Sdf;

/// The interval of a ray in which the field first goes from outside (`f > 0`) to
/// inside (`f ≤ 0`): parameters `t` and the values there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bracket {
    pub t: [f64; 2],
    pub f: [f32; 2],
}

impl Bracket {
    /// The crossing by linear interpolation of the two values.
    pub fn interpolated(&self) -> f64 {
        let [a, b] = self.f;
        self.t[0] + (a / (a - b)) as f64 * (self.t[1] - self.t[0])
    }
}

/// Samples `origin + t·dir` at `samples + 1` evenly spaced `t` from `t0` to `t1`
/// (2D fields read x and y) and returns the first outside-to-inside interval.
pub fn first_entry(
    sdf: &dyn Sdf,
    origin: [f64; 3],
    dir: [f64; 3],
    t0: f64,
    t1: f64,
    samples: usize,
) -> Option<Bracket> {
    let ts: Vec<f64> = (0..=samples)
        .map(|i| t0 + (t1 - t0) * i as f64 / samples as f64)
        .collect();
    let pts: Vec<[f32; 3]> = ts
        .iter()
        .map(|&t| [0, 1, 2].map(|k| (origin[k] + t * dir[k]) as f32))
        .collect();
    let mut v = vec![0.0; pts.len()];
    sdf.eval_batch(&pts, &mut v);
    let i = (0..samples).find(|&i| v[i] > 0.0 && v[i + 1] <= 0.0)?;
    Some(Bracket {
        t: [ts[i], ts[i + 1]],
        f: [v[i], v[i + 1]],
    })
}

/// The first point where `value` changes sign along `origin + t·dir/|dir|`, `t` from
/// `from` to `to` in steps of `step`, refined by 60 bisections (any dimension).
pub fn first_sign_change(
    value: &dyn Fn(&[f64]) -> f64,
    origin: &[f64],
    dir: &[f64],
    from: f64,
    to: f64,
    step: f64,
) -> Option<Vec<f64>> {
    let len = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
    let at = |t: f64| -> Vec<f64> {
        origin
            .iter()
            .zip(dir)
            .map(|(o, d)| o + d / len * t)
            .collect()
    };
    let sign = |t: f64| value(&at(t)).signum();
    let (mut t, before) = (from, sign(from));
    while t < to {
        if sign(t + step) != before {
            let (mut lo, mut hi) = (t, t + step);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if sign(mid) == before {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            return Some(at(0.5 * (lo + hi)));
        }
        t += step;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FnSdf;

    #[test]
    fn a_ray_through_two_discs_enters_the_nearer_one() {
        // Discs of radius 0.2 at x = -0.5 and x = 0.5; a ray from x = -1 along +x.
        let discs = FnSdf::new(2, |p: [f32; 3]| {
            ((p[0] + 0.5).hypot(p[1]) - 0.2).min((p[0] - 0.5).hypot(p[1]) - 0.2)
        });
        let b = first_entry(&discs, [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.0, 2.0, 200).unwrap();
        assert!(b.t[0] < 0.3 && 0.3 <= b.t[1], "{b:?}");
        assert!((b.interpolated() - 0.3).abs() < 1e-6, "{b:?}");
        let miss = first_entry(&discs, [-1.0, 0.5, 0.0], [1.0, 0.0, 0.0], 0.0, 2.0, 200);
        assert!(miss.is_none());
    }

    #[test]
    fn the_sign_change_of_a_sphere_is_found_to_f64_precision() {
        let sphere = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt() - 0.5;
        let p =
            first_sign_change(&sphere, &[0.0, 0.0, 0.0], &[1.0, 2.0, 2.0], 0.0, 1.0, 0.01).unwrap();
        for (got, want) in p.iter().zip([1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0]) {
            assert!((got - want).abs() < 1e-12, "{p:?}");
        }
        assert!(first_sign_change(&sphere, &[0.0; 3], &[1.0, 0.0, 0.0], 0.0, 0.4, 0.01).is_none());
    }
}
