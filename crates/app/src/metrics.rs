//! `idrag metrics`: two 3D meshes compared (Chamfer, Hausdorff of the samples,
//! normal consistency, volumetric IoU) or two 2D contours (Chamfer and the IoU of
//! their inside regions), as `idrag mesh` writes them.

use crate::{Result, invalid, refuse};
use idrag_mesh::{
    Mesh, MeshDistance, chamfer, iou_from_inside, normal_consistency, uniform_points,
};
use std::path::{Path, PathBuf};

/// What to sample.
#[derive(Clone, Debug)]
pub struct MetricsOptions {
    pub a: PathBuf,
    pub b: PathBuf,
    /// Surface samples per mesh.
    pub samples: usize,
    /// Random points for the IoU.
    pub iou_points: usize,
    pub seed: u64,
}

/// Whether an OBJ file is a 2D contour (`l` elements and no faces).
fn is_contour(p: &Path) -> bool {
    std::fs::read_to_string(p).is_ok_and(|t| {
        let has = |k: &str| t.lines().any(|l| l.split_whitespace().next() == Some(k));
        has("l") && !has("f")
    })
}

/// Compares the two files; `warn` is told of skipped faces. The JSON has `dim` 2
/// for contours.
pub fn compare_files(
    o: &MetricsOptions,
    warn: &mut dyn FnMut(String),
) -> Result<serde_json::Value> {
    if o.samples == 0 {
        return refuse!("samples", "must be at least 1");
    }
    match (is_contour(&o.a), is_contour(&o.b)) {
        (true, true) => {
            let (ca, cb) = (
                idrag_mesh::Contours::load_obj(&o.a)?,
                idrag_mesh::Contours::load_obj(&o.b)?,
            );
            let grid = (o.iou_points as f64).sqrt().max(16.0) as usize;
            let (c, iou) = idrag_mesh::contour_metrics(&ca, &cb, o.samples, grid);
            return Ok(serde_json::json!({
                "a": o.a, "b": o.b, "dim": 2, "chamfer_l2": c.chamfer_l2, "chamfer_l1": c.chamfer_l1,
                "hausdorff": c.hausdorff, "iou": iou, "samples": o.samples, "iou_points": grid * grid,
            }));
        }
        (false, false) => {}
        _ => {
            return invalid!(
                "`{}` and `{}`: one is a 2D contour, the other a 3D mesh",
                o.a.display(),
                o.b.display()
            );
        }
    }
    let mut load = |p: &Path| -> Result<Mesh> {
        let (m, r) = Mesh::load_obj(p)?;
        if r.degenerate_faces + r.duplicate_faces > 0 {
            warn(format!(
                "`{}`: skipped {} degenerate and {} duplicate faces",
                p.display(),
                r.degenerate_faces,
                r.duplicate_faces
            ));
        }
        Ok(m)
    };
    let (ma, mb) = (load(&o.a)?, load(&o.b)?);
    let sampling = idrag_mesh::Sampling {
        samples: o.samples,
        seed: o.seed,
    };
    let c = chamfer(&ma, &mb, sampling);
    let nc = normal_consistency(&ma, &mb, sampling);
    // Volumetric IoU over random points in the union of both bounding boxes.
    let (Some((la, ha)), Some((lb, hb))) = (ma.bounds(), mb.bounds()) else {
        return invalid!("`{}` or `{}` has no vertices", o.a.display(), o.b.display());
    };
    let lo = [0, 1, 2].map(|k| la[k].min(lb[k]));
    let hi = [0, 1, 2].map(|k| ha[k].max(hb[k]));
    let unit = uniform_points(o.iou_points, 1.0, o.seed);
    let pts: Vec<[f32; 3]> = unit
        .iter()
        .map(|u| [0, 1, 2].map(|k| lo[k] + (u[k] + 1.0) * 0.5 * (hi[k] - lo[k])))
        .collect();
    let (da, db) = (MeshDistance::new(&ma), MeshDistance::new(&mb));
    let ia: Vec<bool> = da.signed_distances(&pts).iter().map(|d| *d < 0.0).collect();
    let ib: Vec<bool> = db.signed_distances(&pts).iter().map(|d| *d < 0.0).collect();
    Ok(serde_json::json!({
        "a": o.a, "b": o.b, "chamfer_l2": c.chamfer_l2, "chamfer_l1": c.chamfer_l1,
        "hausdorff": c.hausdorff, "normal_consistency": nc, "iou": iou_from_inside(&ia, &ib),
        "samples": o.samples, "iou_points": o.iou_points,
    }))
}

/// The median of the finite values among `values` (the upper one of an even
/// count), `None` when there are none: the one rule of the benchmarks' figures and
/// the live frames' measured error.
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

#[cfg(test)]
mod tests {
    /// The median skips what is not finite and takes the upper of an even count.
    #[test]
    fn the_median_of_finite_values() {
        assert_eq!(super::median([3.0, f64::NAN, 1.0, 2.0]), Some(2.0));
        assert_eq!(
            super::median([4.0, 1.0, 3.0, 2.0, f64::INFINITY]),
            Some(3.0)
        );
        assert_eq!(super::median([f64::NAN]), None);
    }
}
