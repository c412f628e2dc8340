//! `idrag render`: a picture of an opened model — a 2D field with its contour, or a
//! 3D surface from a camera, rasterised from the adaptive mesh with normals from
//! ∇f, or sphere-traced (the slow reference).

use crate::Opened;
use idrag_render::{Camera, FieldStyle, field_image};

/// How a 3D model is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Renderer {
    /// Rasterise the adaptive mesh, shade with the field's gradient.
    #[default]
    Mesh,
    /// Sphere-trace the field.
    Trace,
}

/// The picture's size and, in 3D, camera and renderer.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
    pub renderer: Renderer,
    /// [`Renderer::Mesh`]: the mesh's resolution (default: a cell is about four pixels).
    pub resolution: Option<usize>,
}

/// Renders the model at the parameters it was opened with.
pub fn render(opened: &Opened, o: &RenderOptions) -> image::RgbImage {
    let sdf = opened.sdf();
    let (w, h) = (o.width, o.height);
    if opened.dim() == 2 {
        return field_image(sdf.as_ref(), w, h, &FieldStyle::default());
    }
    match o.renderer {
        Renderer::Mesh => {
            let opts = idrag_render::SurfaceOptions {
                resolution: o.resolution,
                ..Default::default()
            };
            idrag_render::surface_image(sdf.as_ref(), &o.camera, w, h, &opts)
        }
        Renderer::Trace => {
            idrag_render::trace_image(sdf.as_ref(), &o.camera, w, h, [200, 170, 120])
        }
    }
}
