//! A hand-written kernel for the editor's inner loop on SIREN decoders: the
//! forward-mode jets of the fast path (docs/method.md, [`crate::NeuralField::jet`]) on
//! plain `f32`/`f64` buffers, and their reverse pass, which turns the adjoints of
//! `(f, ∇f, ∇²f)` at a few points into `∂E/∂z` and `∂E/∂x`.
//!
//! Why: an edit evaluates the same handful of points thousands of times, and at
//! that size burn's per-operation overhead, not arithmetic, sets the time. Here one
//! step is one matrix product per layer forward and one backward (the weights are
//! frozen, so no weight gradients), with buffers allocated once.
//!
//! Rows: each point carries its value row, `D` first-derivative rows and, where
//! asked, `D(D+1)/2` second-derivative rows (pairs `c ≤ e`), stacked into one
//! `[rows, width]` matrix per layer. Forward, with `s = sin a`, `k = cos a`:
//! `a = u W + b` (bias on value rows), `h = s`, `∂h = k ∂a`,
//! `∂²h = −s ∂a ∂a' + k ∂²a`. Backward, for adjoints `h̄`:
//! `ā = k h̄ − s Σ h̄_c ∂_c a − Σ h̄_ce (k ∂_c a ∂_e a + s ∂²_ce a)`,
//! `∂_c ā = k h̄_c − s Σ_e h̄_ce ∂_e a` (each pair counted once per index it holds),
//! `∂²ā = k h̄_ce`, then `ū = ā Wᵀ`. The first layer's jets in `x` are the constant
//! rows of `W_x`, so only its value rows carry `z̄ = Σ ā W_zᵀ` and `x̄ = ā W_xᵀ`;
//! DeepSDF's re-injected `[z, x]` contributes the same way at its layer.
//!
//! The burn paths (`reference::jet`, `NeuralField::jet`) stay the reference this
//! kernel is tested against.

use idrag_model::dense::{Element, Threads, product};
use idrag_model::{NetLayer, PlainMlp, SineNet};

/// `f32` or `f64`.
pub trait KernelFloat:
    Element
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::AddAssign
{
    fn to_f64(self) -> f64;
    /// `sin` and `cos` of every entry of `a`.
    fn sin_cos_slice(a: &[Self], s: &mut [Self], c: &mut [Self]);
}

impl KernelFloat for f32 {
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn sin_cos_slice(a: &[f32], s: &mut [f32], c: &mut [f32]) {
        // Branch-free and vectorised (libm's `sincosf` was a tenth of an edit step).
        idrag_model::sine::sin_cos_slice(a, s, c)
    }
}

impl KernelFloat for f64 {
    fn to_f64(self) -> f64 {
        self
    }
    fn sin_cos_slice(a: &[f64], s: &mut [f64], c: &mut [f64]) {
        for ((&a, s), c) in a.iter().zip(s).zip(c) {
            (*s, *c) = a.sin_cos();
        }
    }
}

/// How many derivatives in `x` a point needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Order {
    /// `f` only.
    Value,
    /// `f`, `∇f`.
    Gradient,
    /// `f`, `∇f`, `∇²f`.
    Hessian,
}

/// `f`, `∇ₓf` and the second derivatives (pairs `c ≤ e`, zero where not asked) at a
/// point; also used for their adjoints.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointJet {
    pub value: f64,
    pub grad: Vec<f64>,
    pub pairs: Vec<f64>,
}

/// The `(c, e)` pairs with `c ≤ e` in the order second derivatives are stored.
pub fn pairs(dim: usize) -> Vec<(usize, usize)> {
    (0..dim)
        .flat_map(|c| (c..dim).map(move |e| (c, e)))
        .collect()
}

/// Index of the pair `(i, j)` (either order) in [`pairs`]`(dim)`: the rows before
/// `a = min(i, j)` hold `dim + (dim − 1) + … + (dim − a + 1)` pairs.
pub fn pair_index(dim: usize, i: usize, j: usize) -> usize {
    let (a, b) = (i.min(j), i.max(j));
    a * dim - a * a.saturating_sub(1) / 2 + (b - a)
}

/// A SIREN decoder's weights in the kernel's precision ([`SineNet`], shared with the
/// value and gradient path of `idrag_model::ShapeDecoder`).
pub struct SirenKernel<F> {
    net: SineNet<F>,
}

/// Where each point's rows are.
#[derive(Clone, Debug)]
struct Rows {
    value: usize,
    d1: Option<usize>,
    d2: Option<usize>,
}

/// Buffers for one set of points: allocated once, reused every step.
pub struct Workspace<F> {
    rows: Vec<Rows>,
    total: usize,
    z: Vec<F>,
    x: Vec<Vec<F>>,
    /// Per layer: pre-activation jets `[total, fan_out]`, and `sin`, `cos` of the
    /// value rows `[points, fan_out]`.
    pre: Vec<Vec<F>>,
    sin: Vec<Vec<F>>,
    cos: Vec<Vec<F>>,
    /// Post-activation jets of each hidden layer (the next layer's input).
    post: Vec<Vec<F>>,
    /// Adjoint buffers, ping-ponged through the layers.
    adj_a: Vec<F>,
    adj_b: Vec<F>,
    /// `ā` of the value row and the first-derivative rows of one point.
    scratch: Vec<F>,
}

impl<F: KernelFloat> SirenKernel<F> {
    /// The decoder's layers, converted to `F`.
    pub fn new(mlp: &PlainMlp) -> SirenKernel<F> {
        SirenKernel {
            net: SineNet::from_plain(mlp),
        }
    }

    pub fn dim(&self) -> usize {
        self.net.dim
    }

    pub fn latent(&self) -> usize {
        self.net.latent
    }

    /// Buffers for points that need the given orders.
    pub fn workspace(&self, orders: &[Order]) -> Workspace<F> {
        let d = self.net.dim;
        let p = d * (d + 1) / 2;
        let m = orders.len();
        // Value rows first (points 0..m), then each point's derivative blocks.
        let mut next = m;
        let rows: Vec<Rows> = orders
            .iter()
            .enumerate()
            .map(|(i, &o)| {
                let d1 = (o >= Order::Gradient).then(|| {
                    next += d;
                    next - d
                });
                let d2 = (o >= Order::Hessian).then(|| {
                    next += p;
                    next - p
                });
                Rows { value: i, d1, d2 }
            })
            .collect();
        let total = next;
        let widest = self
            .net
            .layers
            .iter()
            .map(|l| l.fan_in.max(l.fan_out))
            .max()
            .unwrap_or(1);
        Workspace {
            rows,
            total,
            z: vec![F::ZERO; self.net.latent],
            x: vec![vec![F::ZERO; d]; m],
            pre: self
                .net
                .layers
                .iter()
                .map(|l| vec![F::ZERO; total * l.fan_out])
                .collect(),
            sin: self
                .net
                .layers
                .iter()
                .map(|l| vec![F::ZERO; m * l.fan_out])
                .collect(),
            cos: self
                .net
                .layers
                .iter()
                .map(|l| vec![F::ZERO; m * l.fan_out])
                .collect(),
            post: self
                .net
                .layers
                .iter()
                .map(|l| vec![F::ZERO; total * l.fan_out])
                .collect(),
            adj_a: vec![F::ZERO; total * widest],
            adj_b: vec![F::ZERO; total * widest],
            scratch: vec![F::ZERO; (1 + d) * widest],
        }
    }

    /// `f`, `∇ₓf`, `∇ₓ²f` at the workspace's points `xs` for the code `z`.
    pub fn forward(&self, ws: &mut Workspace<F>, z: &[f64], xs: &[Vec<f64>]) -> Vec<PointJet> {
        let (d, lat) = (self.net.dim, self.net.latent);
        assert_eq!(z.len(), lat, "latent length");
        assert_eq!(xs.len(), ws.rows.len(), "points vs workspace");
        for (t, &v) in ws.z.iter_mut().zip(z) {
            *t = F::of(v);
        }
        for (t, x) in ws.x.iter_mut().zip(xs) {
            for (a, &b) in t.iter_mut().zip(x) {
                *a = F::of(b);
            }
        }
        let total = ws.total;
        for (i, l) in self.net.layers.iter().enumerate() {
            let n = l.fan_out;
            let mut pre = std::mem::take(&mut ws.pre[i]);
            if i == 0 {
                pre.iter_mut().for_each(|v| *v = F::ZERO);
                self.add_input(l, 0, ws, &mut pre);
            } else {
                let wa = self.net.hidden_rows(i);
                // a = h W_h (the previous layer's jets through the weights).
                product(
                    (total, n, wa),
                    &mut pre,
                    false,
                    (&ws.post[i - 1], wa, 1),
                    (&l.w, n, 1),
                    Threads::BySize,
                );
                if self.net.input_offset(i).is_some() {
                    self.add_input(l, wa, ws, &mut pre);
                } else {
                    for r in &ws.rows {
                        let row = &mut pre[r.value * n..(r.value + 1) * n];
                        for (a, &b) in row.iter_mut().zip(&l.b) {
                            *a += b;
                        }
                    }
                }
            }
            if l.sine {
                let mut post = std::mem::take(&mut ws.post[i]);
                sine_forward(
                    &pre,
                    &mut post,
                    &mut ws.sin[i],
                    &mut ws.cos[i],
                    &ws.rows,
                    n,
                    d,
                );
                ws.post[i] = post;
            }
            ws.pre[i] = pre;
        }
        let out = &ws.pre[self.net.layers.len() - 1];
        let np = d * (d + 1) / 2;
        ws.rows
            .iter()
            .map(|r| PointJet {
                value: out[r.value].to_f64(),
                grad: (0..d)
                    .map(|c| r.d1.map_or(0.0, |k| out[k + c].to_f64()))
                    .collect(),
                pairs: (0..np)
                    .map(|c| r.d2.map_or(0.0, |k| out[k + c].to_f64()))
                    .collect(),
            })
            .collect()
    }

    /// Makes `dst` hold the forward pass last run on `src` with point `p` of `src`
    /// repeated `copies[p]` times (`dst` made by [`workspace`](Self::workspace) with
    /// each order repeated so), without running it again: the backward pass on `dst`
    /// then takes one adjoint per copy (a residual's Jacobian row each).
    pub fn replicate(&self, dst: &mut Workspace<F>, src: &Workspace<F>, copies: &[usize]) {
        assert_eq!(copies.len(), src.rows.len(), "copies per point");
        let d = self.net.dim;
        let np = d * (d + 1) / 2;
        let mut q = 0;
        for (p, &n) in copies.iter().enumerate() {
            let from = &src.rows[p];
            for _ in 0..n {
                let to = dst.rows[q].clone();
                for (i, l) in self.net.layers.iter().enumerate() {
                    let w = l.fan_out;
                    let mut block = |a: usize, b: usize, len: usize| {
                        dst.pre[i][b * w..(b + len) * w]
                            .copy_from_slice(&src.pre[i][a * w..(a + len) * w]);
                        if l.sine {
                            dst.post[i][b * w..(b + len) * w]
                                .copy_from_slice(&src.post[i][a * w..(a + len) * w]);
                        }
                    };
                    block(from.value, to.value, 1);
                    if let (Some(a), Some(b)) = (from.d1, to.d1) {
                        block(a, b, d);
                    }
                    if let (Some(a), Some(b)) = (from.d2, to.d2) {
                        block(a, b, np);
                    }
                    if l.sine {
                        dst.sin[i][q * w..(q + 1) * w]
                            .copy_from_slice(&src.sin[i][p * w..(p + 1) * w]);
                        dst.cos[i][q * w..(q + 1) * w]
                            .copy_from_slice(&src.cos[i][p * w..(p + 1) * w]);
                    }
                }
                q += 1;
            }
        }
        assert_eq!(q, dst.rows.len(), "copies vs the replicated workspace");
    }

    /// Adds the `[z, x]` input's part of layer `l` (its weight rows from `offset`)
    /// and the bias: `z W_z + x W_x + b` on value rows, `W_x[c]` on `∂_c` rows.
    fn add_input(&self, l: &NetLayer<F>, offset: usize, ws: &Workspace<F>, pre: &mut [F]) {
        let (d, lat, n) = (self.net.dim, self.net.latent, l.fan_out);
        let w = |k: usize| &l.w[(offset + k) * n..(offset + k + 1) * n];
        let mut zw = l.b.clone();
        for k in 0..lat {
            let zk = ws.z[k];
            for (a, &b) in zw.iter_mut().zip(w(k)) {
                *a += zk * b;
            }
        }
        for (p, r) in ws.rows.iter().enumerate() {
            let row = &mut pre[r.value * n..(r.value + 1) * n];
            for (a, &b) in row.iter_mut().zip(&zw) {
                *a += b;
            }
            for c in 0..d {
                let xc = ws.x[p][c];
                for (a, &b) in row.iter_mut().zip(w(lat + c)) {
                    *a += xc * b;
                }
            }
            if let Some(k) = r.d1 {
                for c in 0..d {
                    let row = &mut pre[(k + c) * n..(k + c + 1) * n];
                    for (a, &b) in row.iter_mut().zip(w(lat + c)) {
                        *a += b;
                    }
                }
            }
        }
    }

    /// `(∂E/∂z, ∂E/∂x per point)` from the adjoints `∂E/∂(f, ∇f, pairs)` of the
    /// jets the last [`forward`](Self::forward) returned.
    pub fn backward(
        &self,
        ws: &mut Workspace<F>,
        adjoint: &[PointJet],
    ) -> (Vec<f64>, Vec<Vec<f64>>) {
        let (gz, gx) = self.backward_points(ws, adjoint);
        let mut sum = vec![0.0f64; self.net.latent];
        for g in gz {
            for (s, v) in sum.iter_mut().zip(g) {
                *s += v;
            }
        }
        (sum, gx)
    }

    /// As [`backward`](Self::backward), with `∂/∂z` kept apart for each point: with
    /// one point per residual (a workspace whose points repeat), one pass gives every
    /// row of the residuals' Jacobian `∂r/∂z` (Levenberg–Marquardt).
    pub fn backward_points(
        &self,
        ws: &mut Workspace<F>,
        adjoint: &[PointJet],
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let (d, lat) = (self.net.dim, self.net.latent);
        let total = ws.total;
        let mut gz = vec![vec![0.0f64; lat]; ws.rows.len()];
        let mut gx = vec![vec![0.0f64; d]; ws.rows.len()];
        let last = self.net.layers.len() - 1;
        // Adjoint of the output layer's pre-activation rows (its width is 1).
        let mut abar = std::mem::take(&mut ws.adj_a);
        let mut ubar = std::mem::take(&mut ws.adj_b);
        abar[..total].iter_mut().for_each(|v| *v = F::ZERO);
        for (r, a) in ws.rows.iter().zip(adjoint) {
            abar[r.value] = F::of(a.value);
            if let Some(k) = r.d1 {
                for c in 0..d {
                    abar[k + c] = F::of(a.grad[c]);
                }
            }
            if let Some(k) = r.d2 {
                for (c, &v) in a.pairs.iter().enumerate() {
                    abar[k + c] = F::of(v);
                }
            }
        }
        for i in (0..=last).rev() {
            let l = &self.net.layers[i];
            let n = l.fan_out;
            if l.sine {
                // abar holds h̄ of this layer; turn it into ā.
                sine_backward(
                    &ws.pre[i],
                    &ws.sin[i],
                    &ws.cos[i],
                    &mut abar[..total * n],
                    &mut ws.scratch,
                    &ws.rows,
                    n,
                    d,
                    i == 0,
                );
            }
            let offset = self.net.hidden_rows(i);
            if self.net.input_offset(i).is_some() {
                // z̄ += Σ ā W_zᵀ, x̄ += ā W_xᵀ over value rows.
                for (p, r) in ws.rows.iter().enumerate() {
                    let a = &abar[r.value * n..(r.value + 1) * n];
                    for k in 0..lat + d {
                        let w = &l.w[(offset + k) * n..(offset + k + 1) * n];
                        let mut s = F::ZERO;
                        for (x, y) in a.iter().zip(w) {
                            s += *x * *y;
                        }
                        if k < lat {
                            gz[p][k] += s.to_f64();
                        } else {
                            gx[p][k - lat] += s.to_f64();
                        }
                    }
                }
            }
            if i == 0 {
                break;
            }
            // ū = ā W_hᵀ (the first `wa` columns of Wᵀ).
            let wa = offset;
            product(
                (total, wa, n),
                &mut ubar,
                false,
                (&abar, n, 1),
                (&l.wt, l.fan_in, 1),
                Threads::BySize,
            );
            std::mem::swap(&mut abar, &mut ubar);
        }
        ws.adj_a = abar;
        ws.adj_b = ubar;
        (gz, gx)
    }
}

/// Row `r` of a `[_, n]` row-major buffer.
fn row<F>(b: &[F], r: usize, n: usize) -> &[F] {
    &b[r * n..(r + 1) * n]
}

fn row_mut<F>(b: &mut [F], r: usize, n: usize) -> &mut [F] {
    &mut b[r * n..(r + 1) * n]
}

/// `h = sin a` on the jets, keeping `sin`, `cos` of the value rows. Loops run
/// along rows so that they vectorise.
fn sine_forward<F: KernelFloat>(
    pre: &[F],
    post: &mut [F],
    sin: &mut [F],
    cos: &mut [F],
    rows: &[Rows],
    n: usize,
    d: usize,
) {
    let pr = pairs(d);
    for (p, r) in rows.iter().enumerate() {
        let (s, k) = (row_mut(sin, p, n), row_mut(cos, p, n));
        F::sin_cos_slice(row(pre, r.value, n), s, k);
        row_mut(post, r.value, n).copy_from_slice(s);
        let (s, k) = (row(sin, p, n), row(cos, p, n));
        let Some(b1) = r.d1 else { continue };
        for c in 0..d {
            let a = row(pre, b1 + c, n);
            for ((h, &a), &k) in row_mut(post, b1 + c, n).iter_mut().zip(a).zip(k) {
                *h = k * a;
            }
        }
        let Some(b2) = r.d2 else { continue };
        for (q, &(c, e)) in pr.iter().enumerate() {
            let (ac, ae, a2) = (
                row(pre, b1 + c, n),
                row(pre, b1 + e, n),
                row(pre, b2 + q, n),
            );
            let h = row_mut(post, b2 + q, n);
            for j in 0..n {
                h[j] = k[j] * a2[j] - s[j] * ac[j] * ae[j];
            }
        }
    }
}

/// `h̄ → ā` through `h = sin a`, in place (formulas in the module doc). With
/// `values_only`, only the value rows' `ā` is computed (the first layer, whose
/// derivative rows are constants).
#[allow(clippy::too_many_arguments)]
fn sine_backward<F: KernelFloat>(
    pre: &[F],
    sin: &[F],
    cos: &[F],
    adj: &mut [F],
    scratch: &mut [F],
    rows: &[Rows],
    n: usize,
    d: usize,
    values_only: bool,
) {
    let pr = pairs(d);
    let (av, a1) = scratch.split_at_mut(n);
    for (p, r) in rows.iter().enumerate() {
        let (s, k) = (row(sin, p, n), row(cos, p, n));
        for ((a, &h), &k) in av.iter_mut().zip(row(adj, r.value, n)).zip(k) {
            *a = k * h;
        }
        if let Some(b1) = r.d1 {
            for c in 0..d {
                let (h1, d1) = (row(adj, b1 + c, n), row(pre, b1 + c, n));
                let a1c = row_mut(a1, c, n);
                for j in 0..n {
                    av[j] = av[j] - s[j] * h1[j] * d1[j];
                    a1c[j] = k[j] * h1[j];
                }
            }
            if let Some(b2) = r.d2 {
                for (q, &(c, e)) in pr.iter().enumerate() {
                    let (dc, de, a2) = (
                        row(pre, b1 + c, n),
                        row(pre, b1 + e, n),
                        row(pre, b2 + q, n),
                    );
                    let h2 = row_mut(adj, b2 + q, n);
                    for j in 0..n {
                        av[j] = av[j] - h2[j] * (k[j] * dc[j] * de[j] + s[j] * a2[j]);
                    }
                    if values_only {
                        continue;
                    }
                    // ∂²a/∂c∂e feeds ∂_c ā (times ∂_e a) and ∂_e ā (times ∂_c a).
                    let (lo, hi) = a1.split_at_mut(e * n);
                    let ae = &mut hi[..n];
                    if c == e {
                        for j in 0..n {
                            let sh = s[j] * h2[j];
                            ae[j] = ae[j] - (sh * dc[j] + sh * dc[j]);
                            h2[j] = k[j] * h2[j];
                        }
                    } else {
                        let ac = &mut lo[c * n..(c + 1) * n];
                        for j in 0..n {
                            let sh = s[j] * h2[j];
                            ac[j] = ac[j] - sh * de[j];
                            ae[j] = ae[j] - sh * dc[j];
                            h2[j] = k[j] * h2[j];
                        }
                    }
                }
            }
            if !values_only {
                for c in 0..d {
                    row_mut(adj, b1 + c, n).copy_from_slice(row(a1, c, n));
                }
            }
        }
        row_mut(adj, r.value, n).copy_from_slice(av);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_model::{DecoderConfig, PlainMlp};

    fn mlp(dim: usize, latent_in: Option<usize>, layers: usize, hidden: usize) -> PlainMlp {
        let mut cfg = DecoderConfig::new(dim);
        cfg.hidden = hidden;
        cfg.layers = layers;
        cfg.latent_in = latent_in;
        cfg.init(&burn::tensor::Device::flex(), 7).to_plain()
    }

    /// `Σ_p w·jet_p` with fixed random weights, for the backward check.
    fn weighted(j: &[PointJet], w: &[PointJet]) -> f64 {
        j.iter()
            .zip(w)
            .map(|(a, b)| {
                a.value * b.value
                    + a.grad.iter().zip(&b.grad).map(|(x, y)| x * y).sum::<f64>()
                    + a.pairs
                        .iter()
                        .zip(&b.pairs)
                        .map(|(x, y)| x * y)
                        .sum::<f64>()
            })
            .sum()
    }

    fn check(dim: usize, latent_in: Option<usize>, layers: usize, hidden: usize) {
        let m = mlp(dim, latent_in, layers, hidden);
        let z: Vec<f64> = (0..m.latent)
            .map(|i| 0.01 * ((i as f64) * 0.7).sin())
            .collect();
        let xs: Vec<Vec<f64>> = (0..3)
            .map(|p| {
                (0..dim)
                    .map(|c| 0.1 * p as f64 - 0.2 * c as f64 + 0.05)
                    .collect()
            })
            .collect();
        let kernel = SirenKernel::<f64>::new(&m);
        let orders = [Order::Hessian, Order::Gradient, Order::Hessian];
        let mut ws = kernel.workspace(&orders);
        kernel.forward(&mut ws, &z, &xs);
        // The gradient of a weighted sum of the jets (every adjoint: values, gradients,
        // pairs), against central differences of the kernel's own forward in z and x;
        // the forward itself is the SIREN conformance suite's (`siren_suite`).
        let np = dim * (dim + 1) / 2;
        let adj: Vec<PointJet> = (0..3)
            .map(|p| PointJet {
                value: 0.3 + p as f64,
                grad: (0..dim).map(|c| 0.2 - 0.1 * c as f64).collect(),
                pairs: match orders[p] {
                    Order::Hessian => (0..np).map(|c| 0.05 * (c as f64 + 1.0)).collect(),
                    _ => vec![0.0; np],
                },
            })
            .collect();
        let (gz, gx) = kernel.backward(&mut ws, &adj);
        let mut at = |z: &[f64], xs: &[Vec<f64>]| weighted(&kernel.forward(&mut ws, z, xs), &adj);
        let h = 1e-6;
        let base = at(&z, &xs).abs().max(1.0);
        for k in [0, m.latent / 2, m.latent - 1] {
            let (mut a, mut b) = (z.clone(), z.clone());
            a[k] += h;
            b[k] -= h;
            let fd = (at(&a, &xs) - at(&b, &xs)) / (2.0 * h);
            assert!((gz[k] - fd).abs() < 1e-5 * base, "z{k}: {} vs {fd}", gz[k]);
        }
        for p in 0..3 {
            for c in 0..dim {
                let (mut a, mut b) = (xs.clone(), xs.clone());
                a[p][c] += h;
                b[p][c] -= h;
                let fd = (at(&z, &a) - at(&z, &b)) / (2.0 * h);
                assert!(
                    (gx[p][c] - fd).abs() < 1e-5 * base,
                    "x{p}{c}: {} vs {fd}",
                    gx[p][c]
                );
            }
        }
    }

    #[test]
    fn the_reverse_pass_matches_finite_differences_2d() {
        check(2, None, 4, 32);
    }

    #[test]
    fn the_reverse_pass_matches_finite_differences_3d() {
        check(3, None, 4, 48);
    }

    #[test]
    fn the_reverse_pass_handles_deepsdf_reinjection() {
        check(3, Some(2), 4, 40);
    }

    #[test]
    fn pair_index_finds_every_pair() {
        for dim in 1..=4 {
            for (k, &(i, j)) in pairs(dim).iter().enumerate() {
                assert_eq!((pair_index(dim, i, j), pair_index(dim, j, i)), (k, k));
            }
        }
    }
}
