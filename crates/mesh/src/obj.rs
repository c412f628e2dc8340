//! OBJ in (tobj: triangulated, all objects merged) and out (with vertex normals),
//! and DeepSDF's normalisation into the unit ball.

use crate::{Mesh, MeshError, len, sub};
use idrag_files::write_atomic;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::Path;

/// What loading had to repair, for warnings.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LoadReport {
    /// Faces with (numerically) zero area, skipped.
    pub degenerate_faces: usize,
    /// Faces listed twice (same vertices), skipped.
    pub duplicate_faces: usize,
}

/// The map from the file's coordinates to the unit ball: `x' = (x − centre) · scale`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    pub centre: [f32; 3],
    pub scale: f32,
}

impl Normalisation {
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        [0, 1, 2].map(|k| (p[k] - self.centre[k]) * self.scale)
    }
    /// Back to the file's coordinates.
    pub fn invert(&self, p: [f32; 3]) -> [f32; 3] {
        [0, 1, 2].map(|k| p[k] / self.scale + self.centre[k])
    }
}

impl Mesh {
    /// Loads an OBJ file; degenerate and duplicate faces are dropped and counted.
    pub fn load_obj(path: &Path) -> Result<(Mesh, LoadReport), MeshError> {
        let bytes = idrag_files::read_file(path).map_err(|source| MeshError::Io {
            path: path.into(),
            source,
        })?;
        if bytes.contains(&0) {
            return Err(MeshError::Parse {
                path: path.into(),
                message: "the file is binary, not OBJ text".into(),
            });
        }
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: false,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj_buf(&mut std::io::Cursor::new(&bytes), &opts, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| MeshError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        let mut vertices = Vec::new();
        let mut faces = Vec::new();
        for m in &models {
            let base = vertices.len() as u32;
            let pos = &m.mesh.positions;
            for v in pos.chunks_exact(3) {
                vertices.push([v[0], v[1], v[2]]);
            }
            for f in m.mesh.indices.chunks_exact(3) {
                faces.push([f[0] + base, f[1] + base, f[2] + base]);
            }
        }
        if vertices.is_empty() && faces.is_empty() {
            // tobj drops a group without faces, vertices and all: count them ourselves.
            let listed = bytes
                .split(|b| *b == b'\n')
                .filter(|l| l.trim_ascii_start().starts_with(b"v "))
                .count();
            return Err(MeshError::Invalid {
                path: path.into(),
                message: if listed > 0 {
                    format!("{listed} vertices but no faces: a mesh needs triangles (`f` lines)")
                } else {
                    "no vertices and no faces (is it an OBJ file?)".into()
                },
            });
        }
        if faces.is_empty() {
            return Err(MeshError::Invalid {
                path: path.into(),
                message: "no faces: a mesh needs triangles".into(),
            });
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| v.iter().any(|c| !c.is_finite()))
        {
            return Err(MeshError::Invalid {
                path: path.into(),
                message: format!("vertex {} has a NaN or infinite coordinate", i + 1),
            });
        }
        // Squared lengths of such coordinates overflow f32 (normalising, distances).
        const HUGE: f32 = 1e18;
        if let Some(i) = vertices
            .iter()
            .position(|v| v.iter().any(|c| c.abs() > HUGE))
        {
            return Err(MeshError::Invalid {
                path: path.into(),
                message: format!(
                    "vertex {} is at {:?}; coordinates beyond ±{HUGE:e} are not supported (scale the mesh down)",
                    i + 1,
                    vertices[i]
                ),
            });
        }
        if faces.is_empty() {
            return Err(MeshError::Invalid {
                path: path.into(),
                message: "no faces: a mesh needs triangles".into(),
            });
        }
        let mesh = Mesh::new(vertices, faces).map_err(|e| MeshError::Invalid {
            path: path.into(),
            message: e.to_string(),
        })?;
        let (mesh, report) = mesh.cleaned();
        if mesh.faces.is_empty() {
            return Err(MeshError::Invalid {
                path: path.into(),
                message: format!(
                    "all {} faces are degenerate (zero area)",
                    report.degenerate_faces
                ),
            });
        }
        Ok((mesh, report))
    }

    /// Drops zero-area and duplicate faces.
    pub fn cleaned(mut self) -> (Mesh, LoadReport) {
        let mut report = LoadReport::default();
        let (lo, hi) = self.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
        // In f64: a mesh with coordinates near 1e30 has areas beyond f32's range.
        let wide = |v: [f32; 3]| v.map(f64::from);
        let sub64 = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let diag2 = sub64(wide(hi), wide(lo))
            .iter()
            .map(|d| d * d)
            .sum::<f64>()
            .max(1e-60);
        let mut seen = HashSet::new();
        let verts = &self.vertices;
        self.faces.retain(|f| {
            let [a, b, c] = f.map(|i| wide(verts[i as usize]));
            let (u, v) = (sub64(b, a), sub64(c, a));
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let area2 = n.iter().map(|x| x * x).sum::<f64>().sqrt();
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] || area2 <= 1e-12 * diag2 {
                report.degenerate_faces += 1;
                return false;
            }
            let mut key = *f;
            key.sort_unstable();
            if !seen.insert(key) {
                report.duplicate_faces += 1;
                return false;
            }
            true
        });
        (self, report)
    }

    /// DeepSDF's normalisation (docs/training.md, "Datasets"): centre on the bounding-box centre, scale so
    /// the farthest vertex lies at `1/1.03`. Returns the transform applied.
    pub fn normalise_unit_ball(&mut self) -> Result<Normalisation, MeshError> {
        let (lo, hi) = self
            .bounds()
            .ok_or_else(|| MeshError::Geometry("the mesh has no vertices".into()))?;
        let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        let far = self
            .vertices
            .iter()
            .map(|v| len(sub(*v, centre)))
            .fold(0.0f32, f32::max);
        if far <= 0.0 || !far.is_finite() {
            return Err(MeshError::Geometry(
                "all vertices coincide: the mesh is a single point".into(),
            ));
        }
        let t = Normalisation {
            centre,
            scale: 1.0 / (1.03 * far),
        };
        for v in &mut self.vertices {
            *v = t.apply(*v);
        }
        Ok(t)
    }

    /// OBJ text, with `vn` lines when normals are known.
    pub fn to_obj(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::with_capacity(self.vertices.len() * 40 + self.faces.len() * 30);
        // Writing to a String cannot fail.
        let _ = writeln!(
            s,
            "# written by implicit-drag: {} vertices, {} faces",
            self.vertices.len(),
            self.faces.len()
        );
        for v in &self.vertices {
            let _ = writeln!(s, "v {} {} {}", v[0], v[1], v[2]);
        }
        if let Some(n) = &self.normals {
            for v in n {
                let _ = writeln!(s, "vn {} {} {}", v[0], v[1], v[2]);
            }
            for f in &self.faces {
                let _ = writeln!(
                    s,
                    "f {0}//{0} {1}//{1} {2}//{2}",
                    f[0] + 1,
                    f[1] + 1,
                    f[2] + 1
                );
            }
        } else {
            for f in &self.faces {
                let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
            }
        }
        s
    }

    /// Writes [`to_obj`](Mesh::to_obj)'s text atomically.
    pub fn save_obj(&self, path: &Path) -> Result<(), MeshError> {
        write_atomic(path, self.to_obj().as_bytes()).map_err(|source| MeshError::Write {
            path: path.into(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("idrag-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn bad_files_give_errors_that_name_them() {
        let missing = Mesh::load_obj(Path::new("/nonexistent/x.obj"))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("/nonexistent/x.obj"), "{missing}");
        let p = write("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
        assert!(
            Mesh::load_obj(&p)
                .unwrap_err()
                .to_string()
                .contains("no faces")
        );
        let p = write("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
        let e = Mesh::load_obj(&p).unwrap_err().to_string();
        assert!(e.contains("NaN") || e.contains("not a readable"), "{e}");
        let p = write("point.obj", "v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n");
        assert!(
            Mesh::load_obj(&p)
                .unwrap_err()
                .to_string()
                .contains("degenerate")
        );
        let p = write("garbage.obj", "\u{0}\u{1}binary");
        assert!(Mesh::load_obj(&p).is_err());
        let p = write("text.obj", "hello world\n");
        assert!(Mesh::load_obj(&p).is_err());
    }

    #[test]
    fn degenerate_and_duplicate_faces_are_skipped_and_counted() {
        let p = write(
            "dup.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 2 3 1\nf 1 2 4\n",
        );
        let (m, r) = Mesh::load_obj(&p).unwrap();
        assert_eq!(m.faces.len(), 1);
        assert_eq!(
            r,
            LoadReport {
                degenerate_faces: 1,
                duplicate_faces: 1
            }
        );
    }

    #[test]
    fn normalisation_puts_the_farthest_vertex_at_1_over_1_03() {
        let mut m = Mesh::new(
            vec![[1.0, 2.0, 3.0], [5.0, 2.0, 3.0], [1.0, 4.0, 3.0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let t = m.normalise_unit_ball().unwrap();
        let far = m.vertices.iter().map(|v| len(*v)).fold(0.0, f32::max);
        assert!((far - 1.0 / 1.03).abs() < 1e-6);
        let back = t.invert(m.vertices[1]);
        assert!((back[0] - 5.0).abs() < 1e-5);
    }
}
