//! The shape as the page's WebGL view draws it: the adaptive mesh of the field, with
//! normals from the field's gradient at the vertices, in a compact binary.
//!
//! Both frames send integers, each as its difference to the one before it (per
//! axis), in zigzag LEB128 varints (a difference under 64 either way takes a byte).
//! A surface's neighbouring vertices are neighbours in the mesh's order, so the
//! differences are small and repeat: a mesh frame's are raw-deflated too (RFC 1951,
//! what a browser's `DecompressionStream("deflate-raw")` inflates). An offsets
//! frame's are not: a page inflates only asynchronously, and at 30 frames a second
//! that cost Chromium 4–8 ms a frame and a quarter of its rate on two cores, for
//! half the bytes.
//!
//! A **mesh frame** (little-endian): `b"IDRM"`, `u32` vertex count `n`, `u32`
//! triangle count `m`, `3` `f32` `lo` and `3` `f32` `step`, then deflated: `3n`
//! positions (`lo + q · step` per axis: the mesh's bounding box in 65,535 steps,
//! 3·10⁻⁵ on the unit domain), `3n` normals (`q / 4095`: 0.01° at most) and `3m`
//! indices. The tables' 128³ mesh takes 174 kB, 11 bytes a vertex (in `f32`s and
//! `u32`s: 24, and 12 a triangle). [`FrameBase`] holds the decoded vertices and
//! normals, what the page draws. A live drag's frames that keep the topology send
//! one number per vertex: its offset along the normal the last mesh frame gave it
//! ([`encode_offsets`]).

use flate2::write::DeflateEncoder;
use idrag_app::live::field_normals;
use idrag_mesh::Mesh;
use idrag_render::Sdf;
use std::borrow::Cow;
use std::io::Write;

/// The page's mesh resolution (a request may ask for any within
/// [`idrag_limits::STUDIO_MESH_RESOLUTION`]): the live drag's exact surfaces'.
pub const DEFAULT_RESOLUTION: usize = idrag_app::live::EXACT_RESOLUTION;

/// `mesh` in the binary layout above, normals from `sdf`'s gradient, and the mesh
/// the page decodes from it (its vertices and normals as quantised, the faces): a
/// live drag from the page's mesh moves these vertices along these normals.
pub fn encode(sdf: &dyn Sdf, mesh: &Mesh) -> (Vec<u8>, Mesh) {
    let (bytes, base) = encode_with(mesh, &field_normals(sdf, mesh));
    (bytes, base.mesh(mesh.faces.clone()))
}

/// The largest quantised coordinate.
const STEPS: f32 = u16::MAX as f32;
/// A unit normal's component `c` is sent as `round(c · NORMAL)`: 12 bits, a
/// hundredth of a degree, more than shading or a carry's direction needs.
const NORMAL: f32 = 4095.0;
/// An offset's step: the mesh's largest side over this (2·10⁻⁴ on the unit
/// domain's shapes; the quantisation costs a Chamfer distance of about 3·10⁻⁵,
/// tested below, and each halving of the steps 13% of the bytes).
const OFFSET_STEPS: f32 = 8_192.0;

/// The integers of a frame as differences of successive values (per channel of
/// `K`), zigzag LEB128 varints; [`Varints::deflated`] packs a mesh frame's.
#[derive(Default)]
struct Varints(Vec<u8>);

impl Varints {
    fn put_deltas<const K: usize>(&mut self, rows: impl IntoIterator<Item = [i64; K]>) {
        let mut last = [0i64; K];
        for row in rows {
            for (x, l) in row.into_iter().zip(&mut last) {
                let d = x.wrapping_sub(*l);
                *l = x;
                let mut z = ((d << 1) ^ (d >> 63)) as u64;
                while z >= 0x80 {
                    self.0.push(z as u8 | 0x80);
                    z >>= 7;
                }
                self.0.push(z as u8);
            }
        }
    }

    /// Raw deflate (fast: a mesh is packed while the drag waits for it).
    fn deflated(self, out: &mut Vec<u8>) {
        let mut z = DeflateEncoder::new(out, flate2::Compression::fast());
        // Writing to a Vec cannot fail.
        z.write_all(&self.0).and_then(|_| z.try_finish()).ok();
    }
}

/// The layout above, and the vertices and normals it decodes to.
fn encode_with(mesh: &Mesh, normals: &[[f32; 3]]) -> (Vec<u8>, FrameBase) {
    let (n, m) = (mesh.vertices.len(), mesh.faces.len());
    let (lo, hi) = mesh.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
    let step: [f32; 3] = std::array::from_fn(|e| ((hi[e] - lo[e]) / STEPS).max(f32::MIN_POSITIVE));
    let mut out = Vec::with_capacity(36 + 6 * n + 4 * m);
    out.extend_from_slice(b"IDRM");
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&(m as u32).to_le_bytes());
    for x in lo.iter().chain(&step) {
        out.extend_from_slice(&x.to_le_bytes());
    }
    let positions: Vec<[u16; 3]> = mesh
        .vertices
        .iter()
        .map(|p| {
            std::array::from_fn(|e| ((p[e] - lo[e]) / step[e]).round().clamp(0.0, STEPS) as u16)
        })
        .collect();
    let quantised: Vec<[i16; 3]> = (0..n)
        .map(|k| {
            let v = normals.get(k).copied().unwrap_or([0.0, 0.0, 1.0]);
            v.map(|c| (c * NORMAL).round().clamp(-NORMAL, NORMAL) as i16)
        })
        .collect();
    let mut packed = Varints::default();
    packed.put_deltas(positions.iter().map(|q| q.map(i64::from)));
    packed.put_deltas(quantised.iter().map(|q| q.map(i64::from)));
    packed.put_deltas(mesh.faces.iter().flatten().map(|&i| [i64::from(i)]));
    packed.deflated(&mut out);
    let base = FrameBase {
        vertices: positions
            .iter()
            .map(|q| std::array::from_fn(|e| lo[e] + f32::from(q[e]) * step[e]))
            .collect(),
        normals: quantised
            .iter()
            .map(|q| q.map(|c| f32::from(c) / NORMAL))
            .collect(),
    };
    (out, base)
}

/// A frame's packed integers, inflated and read back ([`Varints`]): what the
/// page does, for the tests.
#[cfg(test)]
struct Unpacked {
    bytes: Vec<u8>,
    at: usize,
}

#[cfg(test)]
impl Unpacked {
    fn inflate(packed: &[u8]) -> Result<Unpacked, String> {
        use std::io::Read;
        let mut bytes = Vec::new();
        flate2::read::DeflateDecoder::new(packed)
            .read_to_end(&mut bytes)
            .map_err(|e| format!("the packed numbers do not inflate: {e}"))?;
        Ok(Unpacked { bytes, at: 0 })
    }

    fn deltas<const K: usize>(&mut self, count: usize) -> Result<Vec<[i64; K]>, String> {
        let mut last = [0i64; K];
        (0..count)
            .map(|_| {
                for l in &mut last {
                    let (mut z, mut shift) = (0u64, 0);
                    loop {
                        let b = *self.bytes.get(self.at).ok_or("truncated numbers")?;
                        self.at += 1;
                        z |= u64::from(b & 0x7f) << shift;
                        shift += 7;
                        if b < 0x80 {
                            break;
                        }
                    }
                    let d = (z >> 1) as i64 ^ -((z & 1) as i64);
                    *l = l.wrapping_add(d);
                }
                Ok(last)
            })
            .collect()
    }

    fn end(&self) -> Result<(), String> {
        match self.at == self.bytes.len() {
            true => Ok(()),
            false => Err(format!(
                "{} bytes after the numbers",
                self.bytes.len() - self.at
            )),
        }
    }
}

/// A mesh in the layout above, decoded as the page decodes it: the vertices
/// and normals ([`FrameBase`]) and the faces; an error names what is wrong.
#[cfg(test)]
pub(crate) fn decode_mesh(bytes: &[u8]) -> Result<(FrameBase, Vec<[u32; 3]>), String> {
    if bytes.len() < 36 || &bytes[..4] != b"IDRM" {
        return Err("not a mesh from the studio (IDRM)".into());
    }
    let word = |at: usize| <[u8; 4]>::try_from(&bytes[at..at + 4]).unwrap_or_default();
    let (n, m) = (
        u32::from_le_bytes(word(4)) as usize,
        u32::from_le_bytes(word(8)) as usize,
    );
    let float = |k: usize| f32::from_le_bytes(word(12 + 4 * k));
    let (lo, step): ([f32; 3], [f32; 3]) = (
        std::array::from_fn(float),
        std::array::from_fn(|e| float(3 + e)),
    );
    let mut numbers = Unpacked::inflate(&bytes[36..])?;
    let positions = numbers.deltas::<3>(n)?;
    let normals = numbers.deltas::<3>(n)?;
    let indices = numbers.deltas::<1>(3 * m)?;
    numbers.end()?;
    let vertices = positions
        .iter()
        .map(|q| std::array::from_fn(|e| lo[e] + q[e] as f32 * step[e]))
        .collect();
    let normals = normals
        .iter()
        .map(|q| q.map(|c| c as f32 / NORMAL))
        .collect();
    let corners = indices
        .iter()
        .map(|&[i]| {
            u32::try_from(i)
                .ok()
                .filter(|&i| (i as usize) < n)
                .ok_or_else(|| format!("a face of vertex {i}, beyond the {n} sent"))
        })
        .collect::<Result<Vec<u32>, _>>()?;
    let faces = corners
        .chunks_exact(3)
        .map(|f| [f[0], f[1], f[2]])
        .collect();
    Ok((FrameBase { vertices, normals }, faces))
}

/// A mesh frame's vertices `b` and the normals `n` it sends: the offsets frames
/// after it place vertex `v` at `b_v + s_v n_v`.
#[derive(Clone, Debug)]
pub struct FrameBase {
    pub vertices: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
}

impl FrameBase {
    /// The mesh as the page draws it: these vertices and normals with `faces`.
    pub fn mesh(self, faces: Vec<[u32; 3]>) -> Mesh {
        Mesh {
            vertices: self.vertices,
            faces,
            normals: Some(self.normals),
        }
    }

    /// The mesh frame with the mesh's own normals (the facets' where it has none),
    /// and its base: the vertices and normals the page decodes from it.
    pub fn encode(mesh: &Mesh) -> (Vec<u8>, FrameBase) {
        let normals = match &mesh.normals {
            Some(ns) if ns.len() == mesh.vertices.len() => Cow::Borrowed(ns),
            _ => {
                let mut m = mesh.clone();
                m.compute_normals();
                Cow::Owned(m.normals.unwrap_or_default())
            }
        };
        encode_with(mesh, &normals)
    }
}

/// New positions `p` for the vertices of the mesh frame `base` as one quantised
/// offset a vertex along its normal: `b"IDRO"`, `u32` vertex count `n`, `f32`
/// `scale`, then the `n` integers `q_v` as varints of differences (about a byte a
/// vertex on the tables' drag), vertex `v` at `b_v + q_v · scale · n_v`. `s_v = (p_v −
/// b_v)·n_v / |n_v|²`: a carried vertex moves along its base normal
/// (`idrag_mesh::CarriedMesh`), so nothing but the quantisation is lost; its step
/// is the base's largest side over [`OFFSET_STEPS`]. `None` when `p` is not one
/// position per vertex of `base`.
pub fn encode_offsets(base: &FrameBase, positions: &[[f32; 3]]) -> Option<Vec<u8>> {
    let n = positions.len();
    if base.vertices.len() != n || base.normals.len() != n {
        return None;
    }
    let (lo, hi) = base.vertices.iter().fold(
        ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
        |(lo, hi), p| {
            (
                std::array::from_fn(|e| lo[e].min(p[e])),
                std::array::from_fn(|e| hi[e].max(p[e])),
            )
        },
    );
    let side = (0..3).map(|e| hi[e] - lo[e]).fold(0.0f32, f32::max);
    let scale = (side / OFFSET_STEPS).max(1e-6);
    let q = (0..n).map(|v| {
        let (b, nv, p) = (base.vertices[v], base.normals[v], positions[v]);
        let nn: f32 = nv.iter().map(|x| x * x).sum();
        let s: f32 = (0..3).map(|e| (p[e] - b[e]) * nv[e]).sum::<f32>() / nn.max(1e-20);
        // (A float-to-int cast saturates; a NaN offset stays put.)
        [if s.is_finite() {
            (s / scale).round() as i64
        } else {
            0
        }]
    });
    let mut out = Varints(Vec::with_capacity(12 + 2 * n));
    out.0.extend_from_slice(b"IDRO");
    out.0.extend_from_slice(&(n as u32).to_le_bytes());
    out.0.extend_from_slice(&scale.to_le_bytes());
    out.put_deltas(q);
    Some(out.0)
}

/// The positions an offsets frame ([`encode_offsets`]) places `base`'s vertices at,
/// as the page computes them; an error names what is wrong with the bytes.
#[cfg(test)]
pub(crate) fn decode_offsets(base: &FrameBase, bytes: &[u8]) -> Result<Vec<[f32; 3]>, String> {
    if bytes.len() < 12 || &bytes[..4] != b"IDRO" {
        return Err("not an offsets frame (IDRO)".into());
    }
    let word = |at: usize| <[u8; 4]>::try_from(&bytes[at..at + 4]).unwrap_or_default();
    let n = u32::from_le_bytes(word(4)) as usize;
    let scale = f32::from_le_bytes(word(8));
    if n != base.vertices.len() {
        return Err(format!(
            "offsets for {n} vertices, the mesh has {}",
            base.vertices.len()
        ));
    }
    let mut numbers = Unpacked {
        bytes: bytes[12..].to_vec(),
        at: 0,
    };
    let q = numbers.deltas::<1>(n)?;
    numbers.end()?;
    Ok(q.iter()
        .zip(base.vertices.iter().zip(&base.normals))
        .map(|([q], (b, nv))| {
            let s = *q as f32 * scale;
            [b[0] + s * nv[0], b[1] + s * nv[1], b[2] + s * nv[2]]
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A carried frame of a table (the procedural one, its top raised by 0.06, and
    /// the shipped decoder's shape 0 moved along a training code's direction),
    /// every vertex carried along its normal as the live drag carries it, sent as
    /// offsets: about a byte a vertex (a mesh frame about 14), and the positions the
    /// page draws lie within Chamfer 0.0002 of the carried ones. On the decoder, whose mesh normals
    /// and carry directions are the same gradient, every vertex lies within half a
    /// quantisation step; on the procedural table the mesh's normals are central
    /// differences, which round its edges, so a vertex there is drawn where the
    /// normal line nearest its carry meets it.
    #[test]
    fn an_offsets_frame_packs_about_a_byte_a_vertex_and_places_the_carried_vertices() {
        for (model, shape) in [("table", None), ("checkpoints/tables", Some(0))] {
            let table = idrag_app::open_editable(&idrag_app::ModelSource {
                model: model.into(),
                shape,
                ..Default::default()
            })
            .unwrap();
            let theta = table.theta();
            let sdf = table.sdf_at(&theta);
            let mut mesh = idrag_app::bundle::surface(sdf.as_ref(), 96).unwrap();
            let n = mesh.vertices.len();
            mesh.normals = Some(field_normals(sdf.as_ref(), &mesh));
            let s = table.sensitivities(&theta, &mesh.vertices);
            let carried = idrag_mesh::CarriedMesh::new(&mesh, &theta, &s, 0.1).unwrap();
            let names = idrag_app::with_field!(&table, f => idrag_field::Field::theta_names(f));
            let mut moved_to = theta.clone();
            match names.iter().position(|n| n == "height") {
                Some(k) => moved_to[k] += 0.06,
                None => moved_to.iter_mut().for_each(|t| *t *= 1.15),
            }
            let positions = carried.positions(&moved_to);
            let (bytes, base) = FrameBase::encode(&mesh);
            // The page's mesh: within a quantisation step of the mesh, packed to
            // under 16 bytes a vertex (24 in floats, and 24 the two faces a
            // vertex has in u32s); its decoded vertices are the base.
            let (decoded, faces) = decode_mesh(&bytes).unwrap();
            assert_eq!(faces, mesh.faces);
            eprintln!("{model}: {n} vertices, mesh {} bytes", bytes.len());
            assert!(
                bytes.len() < 16 * n,
                "{} bytes for {n} vertices",
                bytes.len()
            );
            assert_eq!(decoded.vertices, base.vertices);
            assert_eq!(decoded.normals, base.normals);
            let step = (0..3)
                .map(|e| f32::from_le_bytes(bytes[24 + 4 * e..28 + 4 * e].try_into().unwrap()))
                .fold(0.0f32, f32::max);
            for (a, b) in mesh.vertices.iter().zip(&decoded.vertices) {
                assert!((0..3).all(|e| (a[e] - b[e]).abs() <= 0.51 * step));
            }
            let offsets = encode_offsets(&base, &positions).unwrap();
            eprintln!("{model}: offsets {} bytes", offsets.len());
            assert!(
                offsets.len() as f64 / n as f64 <= 1.25,
                "{} bytes",
                offsets.len()
            );
            let drawn = decode_offsets(&base, &offsets).unwrap();
            let scale = f32::from_le_bytes(offsets[8..12].try_into().unwrap());
            let far = |a: &[[f32; 3]], b: &[[f32; 3]]| {
                a.iter()
                    .zip(b)
                    .map(|(a, b)| (0..3).map(|e| (a[e] - b[e]).powi(2)).sum::<f32>().sqrt())
                    .fold(0.0f32, f32::max)
            };
            let (worst, moved) = (far(&positions, &drawn), far(&positions, &mesh.vertices));
            let exact = carried.mesh(positions.clone());
            let chamfer = idrag_mesh::chamfer(
                &carried.mesh(drawn),
                &exact,
                idrag_mesh::Sampling {
                    samples: 20_000,
                    seed: 3,
                },
            )
            .chamfer_l1;
            eprintln!("{model}: moved {moved}, worst {worst}, step {scale}, chamfer {chamfer:e}");
            assert!(
                moved > 0.02,
                "{model}: the carry moved the surface: {moved}"
            );
            assert!(chamfer <= 0.0002, "{model}: Chamfer {chamfer}");
            if shape.is_some() {
                // Half an offset's step, and the base's own quantisation (half a
                // coordinate step per axis; the normal's, 0.5·√3/4095 of the offset).
                let bound = 0.5 * scale + 0.87 * step + 2.2e-4 * moved + 1e-6;
                assert!(worst <= bound, "{worst} against {bound}");
            }
            // Positions that are not one a vertex of the mesh are not encoded; bytes
            // that are not an offsets frame of this mesh are refused by name.
            assert!(encode_offsets(&base, &positions[1..]).is_none());
            for cut in [&offsets[..20], &offsets[..offsets.len() - 1]] {
                let e = decode_offsets(&base, cut).unwrap_err();
                assert!(e.contains("truncated"), "{e}");
            }
            assert!(decode_mesh(&bytes[..bytes.len() / 2]).is_err());
            assert!(decode_offsets(&base, &bytes).unwrap_err().contains("IDRO"));
            assert!(decode_mesh(&offsets).unwrap_err().contains("IDRM"));
        }
    }
}
