//! A decoder's values on the regular grid, through the fast value path
//! ([`idrag_model::ShapeDecoder`]).

use idrag_model::ShapeDecoder;

/// `f(z, ·)` on the regular grid of `res + 1` points per axis over `[-1, 1]^dim`,
/// x fastest (the layout of `idrag_mesh::Grid` and of marching squares).
pub fn decode_grid(field: &ShapeDecoder, res: usize) -> Vec<f32> {
    let n = res + 1;
    let h = 2.0 / res as f32;
    let c = |i: usize| -1.0 + h * i as f32;
    let count = if field.net().dim == 2 {
        n * n
    } else {
        n * n * n
    };
    let points: Vec<[f32; 3]> = (0..count)
        .map(|i| [c(i % n), c((i / n) % n), c(i / (n * n))])
        .collect();
    let mut out = vec![0.0; count];
    field.values(&points, &mut out);
    out
}
