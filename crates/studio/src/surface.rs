//! The shape as the page's WebGL view draws it: the adaptive mesh of the field, with
//! normals from the field's gradient at the vertices, in a compact binary.
//!
//! Layout (little-endian): `b"IDRC"`, `u32` vertex count `n`, `u32` triangle count
//! `m`, `3` `f32` `lo` and `3` `f32` `step`, then `3n` `u16` positions (`lo + q ·
//! step` per axis: the mesh's bounding box in 65,535 steps, 3·10⁻⁵ on the unit
//! domain), `3n` `i16` normals (`q / 32767`), and `3m` indices, `u16` when `n` ≤
//! 65,536 and `u32` otherwise: 12 bytes a vertex and 6 a triangle (against 24 and
//! 12 in `f32`s). [`FrameBase`] holds the decoded vertices and normals, what the page
//! draws. A live drag's frames that keep the topology send one number per vertex:
//! its offset along the normal the last mesh frame gave it ([`encode_offsets`]).

use idrag_app::live::field_normals;
use idrag_mesh::Mesh;
use idrag_render::Sdf;
use std::borrow::Cow;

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
/// The largest `i16`: a unit normal is sent as `q / I16`, an offset as
/// `q · largest / I16`.
const I16: f32 = i16::MAX as f32;

/// The layout above, and the vertices and normals it decodes to.
fn encode_with(mesh: &Mesh, normals: &[[f32; 3]]) -> (Vec<u8>, FrameBase) {
    let (n, m) = (mesh.vertices.len(), mesh.faces.len());
    let (lo, hi) = mesh.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
    let step: [f32; 3] = std::array::from_fn(|e| ((hi[e] - lo[e]) / STEPS).max(f32::MIN_POSITIVE));
    let mut out = Vec::with_capacity(36 + 12 * n + 12 * m);
    out.extend_from_slice(b"IDRC");
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&(m as u32).to_le_bytes());
    for x in lo.iter().chain(&step) {
        out.extend_from_slice(&x.to_le_bytes());
    }
    let mut base = FrameBase {
        vertices: Vec::with_capacity(n),
        normals: Vec::with_capacity(n),
    };
    for p in &mesh.vertices {
        let q: [u16; 3] =
            std::array::from_fn(|e| ((p[e] - lo[e]) / step[e]).round().clamp(0.0, STEPS) as u16);
        q.iter()
            .for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
        base.vertices
            .push(std::array::from_fn(|e| lo[e] + f32::from(q[e]) * step[e]));
    }
    for k in 0..n {
        let v = normals.get(k).copied().unwrap_or([0.0, 0.0, 1.0]);
        let q: [i16; 3] = std::array::from_fn(|e| (v[e] * I16).round().clamp(-I16, I16) as i16);
        q.iter()
            .for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
        base.normals.push(q.map(|c| f32::from(c) / I16));
    }
    let narrow = n <= 1 << 16;
    for i in mesh.faces.iter().flatten() {
        match narrow {
            true => out.extend_from_slice(&(*i as u16).to_le_bytes()),
            false => out.extend_from_slice(&i.to_le_bytes()),
        }
    }
    (out, base)
}

/// A mesh in the layout above, decoded as the page decodes it: the vertices
/// and normals ([`FrameBase`]) and the faces; an error names what is wrong.
#[cfg(test)]
pub(crate) fn decode_mesh(bytes: &[u8]) -> Result<(FrameBase, Vec<[u32; 3]>), String> {
    if bytes.len() < 36 || &bytes[..4] != b"IDRC" {
        return Err("not a mesh from the studio (IDRC)".into());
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
    let index_bytes = if n <= 1 << 16 { 2 } else { 4 };
    if bytes.len() != 36 + 12 * n + 3 * index_bytes * m {
        return Err(format!(
            "{} bytes for {n} vertices and {m} triangles",
            bytes.len()
        ));
    }
    let half = |at: usize| [bytes[at], bytes[at + 1]];
    let vertices = (0..n)
        .map(|v| {
            std::array::from_fn(|e| {
                lo[e] + f32::from(u16::from_le_bytes(half(36 + 6 * v + 2 * e))) * step[e]
            })
        })
        .collect();
    let normals = (0..n)
        .map(|v| {
            std::array::from_fn(|e| {
                f32::from(i16::from_le_bytes(half(36 + 6 * n + 6 * v + 2 * e))) / I16
            })
        })
        .collect();
    let at = 36 + 12 * n;
    let index = |k: usize| match index_bytes {
        2 => u32::from(u16::from_le_bytes(half(at + 2 * k))),
        _ => u32::from_le_bytes(word(at + 4 * k)),
    };
    let faces = (0..m)
        .map(|f| std::array::from_fn(|c| index(3 * f + c)))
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
/// offset a vertex along its normal: `b"IDRQ"`, `u32` vertex count `n`, `f32`
/// `scale`, then `n` `i16` `q_v`, vertex `v` at `b_v + q_v · scale · n_v` (2 bytes a
/// vertex, a sixth of three `f32`s). `s_v = (p_v − b_v)·n_v / |n_v|²`: a carried
/// vertex moves along its base normal (`idrag_mesh::CarriedMesh`), so nothing but
/// the quantisation is lost; its step is `max |s| / 32767`. `None` when `p`
/// is not one position per vertex of `base`.
pub fn encode_offsets(base: &FrameBase, positions: &[[f32; 3]]) -> Option<Vec<u8>> {
    let n = positions.len();
    if base.vertices.len() != n || base.normals.len() != n {
        return None;
    }
    let offsets: Vec<f32> = (0..n)
        .map(|v| {
            let (b, nv, p) = (base.vertices[v], base.normals[v], positions[v]);
            let nn: f32 = nv.iter().map(|x| x * x).sum();
            let s: f32 = (0..3).map(|e| (p[e] - b[e]) * nv[e]).sum::<f32>() / nn.max(1e-20);
            if s.is_finite() { s } else { 0.0 }
        })
        .collect();
    let largest = offsets.iter().fold(0.0f32, |m, s| m.max(s.abs()));
    let scale = if largest > 0.0 { largest / I16 } else { 1.0 };
    let mut out = Vec::with_capacity(12 + 2 * n);
    out.extend_from_slice(b"IDRQ");
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&scale.to_le_bytes());
    for s in offsets {
        out.extend_from_slice(&((s / scale).round() as i16).to_le_bytes());
    }
    Some(out)
}

/// The positions an offsets frame ([`encode_offsets`]) places `base`'s vertices at,
/// as the page computes them; an error names what is wrong with the bytes.
#[cfg(test)]
pub(crate) fn decode_offsets(base: &FrameBase, bytes: &[u8]) -> Result<Vec<[f32; 3]>, String> {
    if bytes.len() < 12 || &bytes[..4] != b"IDRQ" {
        return Err("not an offsets frame (IDRQ)".into());
    }
    let word = |at: usize| <[u8; 4]>::try_from(&bytes[at..at + 4]).unwrap_or_default();
    let n = u32::from_le_bytes(word(4)) as usize;
    let scale = f32::from_le_bytes(word(8));
    if bytes.len() != 12 + 2 * n {
        return Err(format!("{} bytes for {n} offsets", bytes.len()));
    }
    if n != base.vertices.len() {
        return Err(format!(
            "offsets for {n} vertices, the mesh has {}",
            base.vertices.len()
        ));
    }
    Ok((0..n)
        .map(|v| {
            let q = i16::from_le_bytes([bytes[12 + 2 * v], bytes[13 + 2 * v]]);
            let s = f32::from(q) * scale;
            let (b, nv) = (base.vertices[v], base.normals[v]);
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
    /// offsets: 2 bytes a vertex and a header, and the positions the page draws lie
    /// within Chamfer 0.0002 of the carried ones. On the decoder, whose mesh normals
    /// and carry directions are the same gradient, every vertex lies within half a
    /// quantisation step; on the procedural table the mesh's normals are central
    /// differences, which round its edges, so a vertex there is drawn where the
    /// normal line nearest its carry meets it.
    #[test]
    fn an_offsets_frame_is_two_bytes_a_vertex_and_places_the_carried_vertices() {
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
            // The page's mesh: within a quantisation step of the mesh, 12 bytes a
            // vertex and 6 a triangle; its decoded vertices are the base.
            let (decoded, faces) = decode_mesh(&bytes).unwrap();
            assert_eq!(faces, mesh.faces);
            assert_eq!(bytes.len(), 36 + 12 * n + 6 * mesh.faces.len());
            assert_eq!(decoded.vertices, base.vertices);
            assert_eq!(decoded.normals, base.normals);
            let step = (0..3)
                .map(|e| f32::from_le_bytes(bytes[24 + 4 * e..28 + 4 * e].try_into().unwrap()))
                .fold(0.0f32, f32::max);
            for (a, b) in mesh.vertices.iter().zip(&decoded.vertices) {
                assert!((0..3).all(|e| (a[e] - b[e]).abs() <= 0.51 * step));
            }
            let offsets = encode_offsets(&base, &positions).unwrap();
            assert_eq!(offsets.len(), 12 + 2 * n);
            assert!(offsets.len() as f64 / n as f64 <= 2.5);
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
            let chamfer = idrag_mesh::chamfer(&carried.mesh(drawn), &exact, 20_000, 3).chamfer_l1;
            eprintln!("{model}: moved {moved}, worst {worst}, step {scale}, chamfer {chamfer:e}");
            assert!(
                moved > 0.02,
                "{model}: the carry moved the surface: {moved}"
            );
            assert!(chamfer <= 0.0002, "{model}: Chamfer {chamfer}");
            if shape.is_some() {
                // Half an offset's step, and the base's own quantisation (half a
                // coordinate step per axis; the normal's is 3·10⁻⁵ of the offset).
                let bound = 0.5 * scale + 0.87 * step + 3e-5 * moved + 1e-6;
                assert!(worst <= bound, "{worst} against {bound}");
            }
            // Positions that are not one a vertex of the mesh are not encoded; bytes
            // that are not an offsets frame of this mesh are refused by name.
            assert!(encode_offsets(&base, &positions[1..]).is_none());
            assert!(
                decode_offsets(&base, &offsets[..20])
                    .unwrap_err()
                    .contains("bytes")
            );
            assert!(decode_offsets(&base, &bytes).unwrap_err().contains("IDRQ"));
            assert!(decode_mesh(&offsets).unwrap_err().contains("IDRC"));
        }
    }
}
