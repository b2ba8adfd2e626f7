//! Turning uploaded or imported files into a stored scene, and computing its ground truth.
//!
//! Shared by the HTTP upload, `grasplab import` and the demo seeding, so every path
//! validates the same way. It knows nothing of where scenes come from (synthetic scenes reach
//! it as a [`SceneInput`] like any upload, see `demo`).

use crate::camera::{DEFAULT_DEPTH_SCALE, DEFAULT_FX};
use crate::ground_truth::{self, Params};
use crate::imaging::{self, ImagingError, Limits};
use crate::labels::Label;
use crate::store::{ImageKind, NewScene, Store, StoreError};

/// The raw files and metadata of one scene.
#[derive(Debug, Clone, Default)]
pub struct SceneInput {
    /// Display name (default: `scene`).
    pub name: Option<String>,
    /// Folder in the tree (default: `uploads`).
    pub folder: Option<String>,
    /// Depth file bytes (16-bit PNG or .npy).
    pub depth: Vec<u8>,
    /// IR PNG bytes.
    pub ir: Option<Vec<u8>>,
    /// RGB PNG/JPEG bytes.
    pub rgb: Option<Vec<u8>>,
    /// Metres per depth unit (default 0.001).
    pub depth_scale: Option<f64>,
    /// Focal length in pixels (default 475).
    pub fx: Option<f64>,
    /// Labels to store with the scene (already validated against its size).
    pub labels: Vec<Label>,
    /// The exact, noise-free depth of a synthetic scene (16-bit PNG), kept for evaluation.
    pub clean_depth: Option<Vec<u8>>,
}

/// Why a scene could not be ingested.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// An image is bad.
    #[error(transparent)]
    Image(#[from] ImagingError),
    /// A metadata field is bad.
    #[error("{field}: {detail}")]
    Field {
        /// The field's name.
        field: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// `v` (or `default` when absent) if it is a finite positive number; else an error naming `field`.
pub fn positive(field: &'static str, v: Option<f64>, default: f64) -> Result<f64, IngestError> {
    let v = v.unwrap_or(default);
    if !v.is_finite() || v <= 0.0 {
        return Err(IngestError::Field { field, detail: format!("must be a positive number, got {v}") });
    }
    Ok(v)
}

/// Decodes and validates every file (formats, equal sizes) and encodes the images to store:
/// `depth_raw` (16-bit units), `depth` (8-bit display), `ir_raw` + `ir`, `rgb`.
pub fn prepare(input: SceneInput, limits: Limits) -> Result<NewScene, IngestError> {
    let depth_scale = positive("depth_scale", input.depth_scale, DEFAULT_DEPTH_SCALE)?;
    let fx = positive("fx", input.fx, DEFAULT_FX)?;
    let name = input.name.unwrap_or_else(|| "scene".into());
    let folder = input.folder.unwrap_or_else(|| "uploads".into());
    for (field, v) in [("name", &name), ("folder", &folder)] {
        if v.trim().is_empty() || v.len() > 200 || v.chars().any(char::is_control) {
            return Err(IngestError::Field { field, detail: "must be 1–200 printable characters".into() });
        }
    }
    let (depth, ir) = imaging::decode_depth_ir(&input.depth, input.ir.as_deref(), depth_scale, limits)?;
    let mut images = vec![
        (ImageKind::DepthRaw, depth.to_png16()?),
        (ImageKind::Depth, imaging::png_gray8(depth.width, depth.height, depth.to_gray8())?),
    ];
    if let (Some(ir), Some(bytes)) = (ir, input.ir) {
        images.push((ImageKind::Ir, imaging::png_gray8(ir.width, ir.height, ir.to_gray8())?));
        images.push((ImageKind::IrRaw, bytes));
    }
    if let Some(bytes) = input.clean_depth {
        let clean = imaging::decode_depth(&bytes, depth_scale, limits)?;
        imaging::check_same_size("depth_clean", clean.width, clean.height, &depth)?;
        images.push((ImageKind::DepthClean, clean.to_png16()?));
    }
    if let Some(bytes) = input.rgb {
        let rgb = imaging::decode_rgb(&bytes, limits)?;
        imaging::check_same_size("rgb", rgb.width(), rgb.height(), &depth)?;
        images.push((ImageKind::Rgb, imaging::png_rgb8(rgb)?));
    }
    Ok(NewScene {
        name,
        folder,
        width: depth.width,
        height: depth.height,
        depth_scale,
        fx,
        images,
        labels: input.labels,
    })
}

/// Computes and stores a scene's ground truth (SPEC §3) with the default gripper and the
/// scene's fx; a failure is recorded on the scene, not lost.
pub fn run_ground_truth(store: &Store, id: i64) -> Result<(), StoreError> {
    let scene = store.scene(id)?;
    let depth = store.depth(&scene);
    let outcome = (|| -> Result<_, String> {
        let depth = depth.map_err(|e| e.to_string())?;
        let params = Params { fx: scene.fx, ..Params::default() };
        let gt = ground_truth::compute(&depth, &params, false).map_err(|e| e.to_string())?;
        let mask = imaging::png_gray8(gt.width, gt.height, gt.mask_u8()).map_err(|e| e.to_string())?;
        let overlay = imaging::png_rgb8(imaging::overlay(&depth, &gt.mask)).map_err(|e| e.to_string())?;
        Ok((vec![(ImageKind::Mask, mask), (ImageKind::Gt, overlay)], gt.count() as i64))
    })();
    store.set_ground_truth(id, outcome)
}

/// Scenes a new, empty store is seeded with, produced one at a time (the server's demo,
/// see `demo`): storage takes them like any upload and knows nothing of how they are made.
pub trait SceneSource: Send + Sync {
    /// How many scenes there are.
    fn count(&self) -> usize;
    /// Scene `index` (below [`SceneSource::count`]), ready for [`prepare`].
    fn scene(&self, index: usize) -> Result<SceneInput, IngestError>;
}
