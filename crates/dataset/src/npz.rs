//! `.npz` files: zip archives of `.npy` arrays, as `numpy.savez` writes them.
//!
//! Written: little-endian float32 arrays, NPY format 1.0, stored (uncompressed) zip
//! entries, atomically (temp file + rename). Read: float32 and float64, stored or
//! deflated entries (so `numpy.savez_compressed` files load too).

use crate::DatasetError;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

/// A dense float32 array in row-major (C) order.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl Array {
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Array {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        Array { shape, data }
    }
    /// Rows of a 2D array.
    pub fn rows(&self) -> impl Iterator<Item = &[f32]> {
        let w = self.shape.get(1).copied().unwrap_or(1).max(1);
        self.data.chunks_exact(w)
    }
}

fn npy_bytes(a: &Array) -> Vec<u8> {
    let shape = match a.shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", a.shape[0]),
        _ => format!(
            "({})",
            a.shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + 4 * a.data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in &a.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes arrays as `NAME.npy` entries of an `.npz` file, atomically; returns the
/// file's checksum (for the manifest).
pub fn write_npz(path: &Path, arrays: &[(&str, &Array)]) -> Result<u32, DatasetError> {
    let io = |e: std::io::Error| DatasetError::io(path, e);
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut zip = zip::ZipWriter::new(&mut buf);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .large_file(true);
        for (name, a) in arrays {
            zip.start_file(format!("{name}.npy"), opts)
                .map_err(|e| DatasetError::Npz {
                    path: path.into(),
                    message: e.to_string(),
                })?;
            zip.write_all(&npy_bytes(a)).map_err(io)?;
        }
        zip.finish().map_err(|e| DatasetError::Npz {
            path: path.into(),
            message: e.to_string(),
        })?;
    }
    idrag_files::write_atomic(path, buf.get_ref()).map_err(io)?;
    Ok(idrag_files::checksum(buf.get_ref()))
}

fn parse_npy(bytes: &[u8], what: &str) -> Result<Array, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(format!("`{what}` is not an .npy array"));
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(format!("`{what}`: unsupported .npy version {v}")),
    };
    let header = std::str::from_utf8(
        bytes
            .get(start..start + hlen)
            .ok_or(format!("`{what}`: truncated header"))?,
    )
    .map_err(|_| format!("`{what}`: header is not text"))?;
    let field = |key: &str| -> Option<&str> {
        let i = header.find(&format!("'{key}'"))?;
        Some(
            header[i + key.len() + 2..]
                .trim_start()
                .trim_start_matches(':')
                .trim_start(),
        )
    };
    let descr = field("descr").ok_or(format!("`{what}`: no dtype"))?;
    let elem = if descr.starts_with("'<f4'") {
        4
    } else if descr.starts_with("'<f8'") {
        8
    } else {
        return Err(format!(
            "`{what}`: dtype {} is not float32 or float64",
            descr.split(',').next().unwrap_or("?")
        ));
    };
    if field("fortran_order").is_some_and(|f| f.starts_with("True")) {
        return Err(format!(
            "`{what}`: Fortran-ordered arrays are not supported"
        ));
    }
    let shape_txt = field("shape").ok_or(format!("`{what}`: no shape"))?;
    let inner = shape_txt.trim_start_matches('(');
    let inner = &inner[..inner
        .find(')')
        .ok_or(format!("`{what}`: malformed shape"))?];
    let shape: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| format!("`{what}`: malformed shape `{inner}`"))
        })
        .collect::<Result<_, _>>()?;
    let n: usize = shape.iter().product();
    let body = &bytes[start + hlen..];
    if body.len() < n * elem {
        return Err(format!(
            "`{what}`: truncated data ({} of {} bytes)",
            body.len(),
            n * elem
        ));
    }
    let data = if elem == 4 {
        body[..4 * n]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        body[..8 * n]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32)
            .collect()
    };
    Ok(Array { shape, data })
}

/// Reads every float array of an `.npz` file.
pub fn read_npz(path: &Path) -> Result<BTreeMap<String, Array>, DatasetError> {
    idrag_files::regular_file(path).map_err(|e| DatasetError::io(path, e))?;
    let file = std::fs::File::open(path).map_err(|e| DatasetError::io(path, e))?;
    parse_npz(path, file)
}

/// The float arrays of an `.npz` file read already (`path` names it in errors).
pub fn read_npz_bytes(path: &Path, bytes: &[u8]) -> Result<BTreeMap<String, Array>, DatasetError> {
    parse_npz(path, std::io::Cursor::new(bytes))
}

fn parse_npz(
    path: &Path,
    file: impl std::io::Read + std::io::Seek,
) -> Result<BTreeMap<String, Array>, DatasetError> {
    let bad = |message: String| DatasetError::Npz {
        path: path.into(),
        message,
    };
    let mut zip = zip::ZipArchive::new(file).map_err(|e| bad(format!("not a zip archive: {e}")))?;
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| bad(e.to_string()))?;
        let name = entry.name().trim_end_matches(".npy").to_string();
        let mut bytes = Vec::with_capacity(entry.size() as usize);
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| bad(format!("entry `{name}`: {e}")))?;
        out.insert(name.clone(), parse_npy(&bytes, &name).map_err(bad)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_header_alignment() {
        let dir = std::env::temp_dir().join(format!("idrag-npz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.npz");
        let a = Array::new(vec![3, 4], (0..12).map(|i| i as f32 * 0.5).collect());
        let b = Array::new(vec![0, 4], vec![]);
        write_npz(&p, &[("pos", &a), ("neg", &b)]).unwrap();
        let back = read_npz(&p).unwrap();
        assert_eq!(back["pos"], a);
        assert_eq!(back["neg"], b);
        assert_eq!(npy_bytes(&a).len() % 64, 4 * 12);
        // Truncated and foreign files give errors naming the file.
        std::fs::write(dir.join("t.npz"), &std::fs::read(&p).unwrap()[..40]).unwrap();
        let e = read_npz(&dir.join("t.npz")).unwrap_err().to_string();
        assert!(e.contains("t.npz"), "{e}");
    }
}
