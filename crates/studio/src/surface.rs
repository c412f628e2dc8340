//! The shape as the page's WebGL view draws it: the adaptive mesh of the field, with
//! normals from the field's gradient at the vertices, in a compact binary.
//!
//! Layout (little-endian): `b"IDRM"`, `u32` vertex count `n`, `u32` triangle count
//! `m`, then `3n` `f32` positions, `3n` `f32` unit normals and `3m` `u32` indices.
//! A live drag's frames that keep the topology send only positions
//! ([`encode_positions`]).

use idrag_mesh::Mesh;
use idrag_render::Sdf;

/// The page's mesh resolution (a request may ask for any within
/// [`idrag_limits::STUDIO_MESH_RESOLUTION`]).
pub const DEFAULT_RESOLUTION: usize = 128;

/// A picture as PNG bytes (the 2D view and the exported image).
pub(crate) fn png(img: &image::RgbImage) -> idrag_app::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    idrag_app::Context::context(
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        ),
        "encoding the picture as PNG",
    )?;
    Ok(bytes)
}

/// `mesh` in the binary layout above, normals from `sdf`'s gradient.
pub fn encode(sdf: &dyn Sdf, mesh: &Mesh) -> Vec<u8> {
    let n = mesh.vertices.len();
    let (mut v, mut g) = (vec![0.0; n], vec![[0.0f32; 3]; n]);
    sdf.gradient_batch(&mesh.vertices, &mut v, &mut g);
    encode_with(mesh, &unit_normals(&g, mesh.normals.as_deref()))
}

/// Unit normals from gradients; where a gradient vanishes or is not finite, the
/// facets' normal (`fallback`) stands in.
pub fn unit_normals(gradients: &[[f32; 3]], fallback: Option<&[[f32; 3]]>) -> Vec<[f32; 3]> {
    gradients
        .iter()
        .enumerate()
        .map(|(i, grad)| {
            let len = grad.iter().map(|x| x * x).sum::<f32>().sqrt();
            if len.is_finite() && len > 1e-12 {
                grad.map(|x| x / len)
            } else {
                fallback.map_or([0.0, 0.0, 1.0], |ns| ns[i])
            }
        })
        .collect()
}

/// `mesh` in the binary layout above with its own normals (the facets' where it has
/// none).
pub fn encode_mesh(mesh: &Mesh) -> Vec<u8> {
    match &mesh.normals {
        Some(ns) if ns.len() == mesh.vertices.len() => encode_with(mesh, ns),
        _ => {
            let mut m = mesh.clone();
            m.compute_normals();
            encode_with(mesh, m.normals.as_deref().unwrap_or(&[]))
        }
    }
}

fn encode_with(mesh: &Mesh, normals: &[[f32; 3]]) -> Vec<u8> {
    let n = mesh.vertices.len();
    let mut out = Vec::with_capacity(12 + 24 * n + 12 * mesh.faces.len());
    out.extend_from_slice(b"IDRM");
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&(mesh.faces.len() as u32).to_le_bytes());
    for p in mesh.vertices.iter().chain(normals) {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for f in &mesh.faces {
        for i in f {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    out
}

/// New positions for the vertices of the last mesh sent: `b"IDRP"`, `u32` vertex
/// count `n`, then `3n` `f32` positions.
pub fn encode_positions(positions: &[[f32; 3]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + 12 * positions.len());
    out.extend_from_slice(b"IDRP");
    out.extend_from_slice(&(positions.len() as u32).to_le_bytes());
    for p in positions {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out
}
