//! Sine and cosine of `f32` entries for SIREN layers, fast and branch-free.
//!
//! Every training step and every edit step takes `sin` and `cos` of each hidden
//! pre-activation; libm's scalar `sinf`/`cosf` were a tenth of an edit step and a
//! fifth of burn's training step. Here the argument is reduced in `f64`,
//! `a = k π/2 + r` with `|r| ≤ π/4`, Taylor polynomials to `r⁹` and `r¹⁰` (truncation
//! below 2e-9) give `sin r`, `cos r`, and the quadrant `k mod 4` picks and signs them.
//! Valid for `|a| < 2²⁰`; accurate to f32 rounding (tested to 2e-7 over ±146).
//!
//! [`sin_cos_slice`] runs the same arithmetic compiled for AVX-512 or AVX2 when the CPU
//! has them (chosen at run time); Rust does not contract `a · b + c` into FMAs, so every
//! version gives the same bits.

/// `sin a`, `cos a` of one value.
#[inline(always)]
pub fn sin_cos_f32(a: f32) -> (f32, f32) {
    use std::f64::consts::FRAC_2_PI;
    let x = a as f64;
    // Round to nearest by the 1.5·2⁵² trick: `shifted`'s low mantissa bits are k
    // (two's complement), so the quadrant is a bit mask, and no libm call stops the
    // loop from vectorising.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let shifted = x * FRAC_2_PI + SHIFT;
    let k = shifted - SHIFT;
    // π/2 split so that k · PIO2_HI is exact for |k| < 2²¹.
    const PIO2_HI: f64 = 1.570_796_326_734_125_6;
    const PIO2_LO: f64 = 6.077_100_506_506_192e-11;
    let r = (x - k * PIO2_HI) - k * PIO2_LO;
    let r2 = r * r;
    let sin = r
        * (1.0
            + r2 * (-1.0 / 6.0
                + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 * (1.0 / 362_880.0)))));
    let cos = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40_320.0 + r2 * (-1.0 / 3_628_800.0)))));
    let q = shifted.to_bits() & 3;
    let (s, c) = if q & 1 == 0 { (sin, cos) } else { (cos, sin) };
    let s = if q & 2 == 0 { s } else { -s };
    let c = if (q + 1) & 2 == 0 { c } else { -c };
    (s as f32, c as f32)
}

#[inline(always)]
fn sin_cos_loop(a: &[f32], s: &mut [f32], c: &mut [f32]) {
    for ((&a, s), c) in a.iter().zip(s).zip(c) {
        (*s, *c) = sin_cos_f32(a);
    }
}

/// `$vis fn $name(args)` running `$body(args)` compiled for AVX-512 or AVX2 + FMA when
/// this CPU has them (std caches the detection), else as compiled: the one dispatch
/// of the vectorised loops.
macro_rules! vectorised {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),*) = $body:ident) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512dq,avx512vl")]
                fn avx512($($arg: $ty),*) {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) {
                    $body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                {
                    // SAFETY: the CPU has the features the function is compiled for.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

vectorised! {
    /// `s[i] = sin a[i]`, `c[i] = cos a[i]` over the common length.
    pub fn sin_cos_slice(a: &[f32], s: &mut [f32], c: &mut [f32]) = sin_cos_loop
}

/// `sin a` of one value for value-only passes, all in `f32` (16 lanes with AVX-512):
/// `a = k π + r` with `|r| ≤ π/2` by Cody and Waite's three-part π (Cephes' split,
/// exact products for `|k| < 2¹²`), the odd Taylor polynomial to `r¹³` (truncation below
/// 7e-10 at π/2) and the sign of `k`'s parity. Valid for `|a| <` [`SIN_F32_RANGE`]
/// ([`sin_slice`] takes the `f64` reduction beyond); accurate to 3e-7 (tested over ±146).
#[inline(always)]
pub fn sin_f32(a: f32) -> f32 {
    const SHIFT: f32 = 12_582_912.0; // 1.5 · 2²³: adds round to an integer.
    let shifted = a * std::f32::consts::FRAC_1_PI + SHIFT;
    let k = shifted - SHIFT;
    const P1: f32 = 3.140_625;
    const P2: f32 = 9.675_026e-4;
    const P3: f32 = 1.509_958e-7;
    let r = ((a - k * P1) - k * P2) - k * P3;
    let r2 = r * r;
    let p = r
        * (1.0
            + r2 * (-1.0 / 6.0
                + r2 * (1.0 / 120.0
                    + r2 * (-1.0 / 5040.0
                        + r2 * (1.0 / 362_880.0
                            + r2 * (-1.0 / 39_916_800.0 + r2 * (1.0 / 6_227_020_800.0)))))));
    if shifted.to_bits() & 1 == 0 { p } else { -p }
}

/// Where [`sin_f32`]'s reduction is exact enough.
pub const SIN_F32_RANGE: f32 = 8192.0;

#[inline(always)]
fn sin_loop(a: &[f32], s: &mut [f32]) {
    for (&a, s) in a.iter().zip(s) {
        *s = sin_f32(a);
    }
}

vectorised! {
    fn sin_vectorised(a: &[f32], s: &mut [f32]) = sin_loop
}

/// `s[i] = sin a[i]` over the common length ([`sin_f32`], vectorised as
/// [`sin_cos_slice`] is; a slice with an entry beyond [`SIN_F32_RANGE`] takes
/// [`sin_cos_slice`]'s `f64` reduction).
pub fn sin_slice(a: &[f32], s: &mut [f32]) {
    if !a.iter().fold(true, |ok, v| ok & (v.abs() < SIN_F32_RANGE)) {
        let mut c = vec![0.0; a.len()];
        return sin_cos_slice(a, s, &mut c);
    }
    sin_vectorised(a, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_f64_sin_cos_to_f32_rounding() {
        let a: Vec<f32> = (0..200_001)
            .map(|i| (i as f32 - 100_000.0) * 0.00146)
            .collect();
        let (mut s, mut c) = (vec![0.0; a.len()], vec![0.0; a.len()]);
        sin_cos_slice(&a, &mut s, &mut c);
        let mut worst = 0.0f64;
        for i in 0..a.len() {
            let (es, ec) = (a[i] as f64).sin_cos();
            worst = worst
                .max((s[i] as f64 - es).abs())
                .max((c[i] as f64 - ec).abs());
            // The dispatched loop and the scalar function agree bit for bit.
            let (s1, c1) = sin_cos_f32(a[i]);
            assert_eq!(
                (s1.to_bits(), c1.to_bits()),
                (s[i].to_bits(), c[i].to_bits())
            );
        }
        assert!(worst < 2e-7, "{worst}");
    }

    #[test]
    fn the_value_only_sine_matches_f64_sin() {
        let a: Vec<f32> = (0..200_001)
            .map(|i| (i as f32 - 100_000.0) * 0.00146)
            .collect();
        let mut s = vec![0.0; a.len()];
        sin_slice(&a, &mut s);
        let mut worst = 0.0f64;
        for i in 0..a.len() {
            worst = worst.max((s[i] as f64 - (a[i] as f64).sin()).abs());
            assert_eq!(sin_f32(a[i]).to_bits(), s[i].to_bits());
        }
        assert!(worst < 3e-7, "{worst}");
        // Beyond the f32 reduction's range, the f64 one.
        let far = [1e5f32, -3.3e6];
        let mut sf = [0.0; 2];
        sin_slice(&far, &mut sf);
        for (x, v) in far.iter().zip(sf) {
            assert!((v as f64 - (*x as f64).sin()).abs() < 2e-7);
        }
    }
}
