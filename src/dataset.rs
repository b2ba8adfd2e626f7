//! Export of training data from a store's labelled scenes (SPEC §5; ARCHITECTURE: `dataset`).
//!
//! # Format (numpy reads it without custom code)
//! `OUT/index.json` describes the export; `OUT/train/` and `OUT/val/` each hold:
//! - `patches.npy` uint8 `[P, 2, 224, 224]`: channel 0 IR, channel 1 depth, each normalised
//!   per patch to [0, 255] (depth near = bright, no reading = 0; IR all 0 if the scene has none);
//! - `patch_scene.npy` int64 `[P]` (scene id), `patch_class.npy` uint8 `[P]` (1 = positive label),
//!   `patch_label.npy` float32 `[P, 4, 2]` (the label's corners in patch pixels);
//! - `poses.npy` float32 `[M, 3]` (x, y in patch pixels, θ radians), `pose_patch.npy` int64 `[M]`
//!   (row in `patches.npy`), `pose_success.npy` uint8 `[M]` (1 = positive pose).
//!
//! Each patch keeps at most `max_poses` of its label's grid poses, drawn at random (all of them
//! for small labels): a patch is seen only a few times in training, and the full grids of large
//! negative labels would otherwise dominate the file.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::json;

use crate::gripper::Gripper;
use crate::imaging::{self, DepthImage, IrImage, Limits};
use crate::labels::{Label, LabelClass};
use crate::patch::{self, INPUT_SIZE};
use crate::poses;
use crate::rng::Rng;
use crate::store::{SceneInfo, Store, StoreError};

/// Export settings.
#[derive(Debug, Clone)]
pub struct Options {
    /// Fraction of scenes for validation (default 0.15).
    pub val_fraction: f64,
    /// Seed of the split and the random patches.
    pub seed: u64,
    /// Random patches per positive label (SPEC §5: 10).
    pub per_positive: usize,
    /// Random patches per negative label (SPEC §5: 1).
    pub per_negative: usize,
    /// Poses kept per patch.
    pub max_poses: usize,
    /// The gripper whose stroke sizes the patches.
    pub gripper: Gripper,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            val_fraction: 0.15,
            seed: 1,
            per_positive: 10,
            per_negative: 1,
            max_poses: 128,
            gripper: Gripper::default(),
        }
    }
}

/// Errors of the export.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// Reading the store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Writing the output failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A stored image could not be decoded.
    #[error("scene {scene}: {detail}")]
    Scene {
        /// The scene.
        scene: i64,
        /// What failed.
        detail: String,
    },
    /// Nothing to export.
    #[error("the store has no labelled scene")]
    Empty,
}

/// Splits scene ids into (train, validation) by a seeded shuffle: by scene, never by patch
/// (SPEC §5). At least one validation scene when there are two or more scenes.
pub fn split_scenes(ids: &[i64], val_fraction: f64, seed: u64) -> (Vec<i64>, Vec<i64>) {
    let mut ids = ids.to_vec();
    ids.sort_unstable();
    let mut rng = Rng::new(seed ^ 0x5EED_5711);
    for i in (1..ids.len()).rev() {
        ids.swap(i, rng.below(i + 1));
    }
    let mut n_val = (ids.len() as f64 * val_fraction).round() as usize;
    if ids.len() >= 2 {
        n_val = n_val.clamp(1, ids.len() - 1);
    }
    let val = ids.split_off(ids.len() - n_val);
    let (mut train, mut val) = (ids, val);
    train.sort_unstable();
    val.sort_unstable();
    (train, val)
}

/// One training patch with its poses.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Scene id.
    pub scene: i64,
    /// Whether the label is positive.
    pub positive: bool,
    /// The label in patch coordinates.
    pub label: crate::geometry::RotatedRect,
    /// IR then depth, `INPUT_SIZE`² each, in [0, 255].
    pub pixels: Vec<u8>,
    /// `(x, y, θ, success)`.
    pub poses: Vec<(f32, f32, f32, u8)>,
}

/// The images of a scene the export needs.
pub struct SceneImages {
    /// Depth.
    pub depth: DepthImage,
    /// IR, if the scene has it.
    pub ir: Option<IrImage>,
}

/// Loads a scene's depth and IR from the store.
pub fn load_images(store: &Store, scene: &SceneInfo) -> Result<SceneImages, DatasetError> {
    let bad = |detail: String| DatasetError::Scene { scene: scene.id, detail };
    let limits = Limits { max_width: scene.width, max_height: scene.height };
    let raw = store.image(scene.id, "depth_raw")?.ok_or_else(|| bad("no depth".into()))?;
    let depth = imaging::decode_depth(&raw, scene.depth_scale, limits).map_err(|e| bad(e.to_string()))?;
    let ir = match store.image(scene.id, "ir_raw")? {
        Some(b) => Some(imaging::decode_ir(&b, limits).map_err(|e| bad(e.to_string()))?),
        None => None,
    };
    Ok(SceneImages { depth, ir })
}

/// The training samples of one label (SPEC §5): random patches sized from the depth at the
/// label's centre, placed within the smart margins, slid inside by the cropper.
pub fn label_samples(
    images: &SceneImages,
    fx: f64,
    scene: i64,
    label: &Label,
    opts: &Options,
    rng: &mut Rng,
) -> Vec<Sample> {
    let positive = label.class == LabelClass::Positive;
    let [cx, cy] = label.rect.center();
    let Some(z) = patch::center_depth(&images.depth, cx, cy) else { return Vec::new() };
    let side = patch::patch_side(fx, opts.gripper.stroke, z);
    let count = if positive { opts.per_positive } else { opts.per_negative };
    let (w, h) = (images.depth.width, images.depth.height);
    (0..count)
        .map(|_| {
            let crop = patch::random_crop(&label.rect, side, positive, w, h, rng);
            let channels = patch::extract(&images.depth, images.ir.as_ref(), &crop);
            let mut pixels = Vec::with_capacity(2 * INPUT_SIZE * INPUT_SIZE);
            if images.ir.is_none() {
                pixels.resize(INPUT_SIZE * INPUT_SIZE, 0);
            }
            for c in &channels {
                pixels.extend(c.iter().map(|v| v.round().clamp(0.0, 255.0) as u8));
            }
            let rect = crop.rect_to_patch(&label.rect);
            let mut all = poses::label_poses(&rect, positive);
            // A partial Fisher–Yates draws max_poses of them without bias.
            let keep = all.len().min(opts.max_poses);
            for i in 0..keep {
                let j = i + rng.below(all.len() - i);
                all.swap(i, j);
            }
            all.truncate(keep);
            let poses = all.iter().map(|(p, c)| (p.x as f32, p.y as f32, p.theta as f32, u8::from(*c))).collect();
            Sample { scene, positive, label: rect, pixels, poses }
        })
        .collect()
}

/// Streams samples into the `.npy` files of one split.
struct SplitWriter {
    dir: PathBuf,
    patches: BufWriter<File>,
    patch_count: usize,
    scene: Vec<i64>,
    class: Vec<u8>,
    label: Vec<f32>,
    poses: Vec<f32>,
    pose_patch: Vec<i64>,
    pose_success: Vec<u8>,
}

/// Bytes reserved for the header of `patches.npy`, rewritten once the count is known.
const HEADER_LEN: usize = 128;

fn io(path: &Path) -> impl Fn(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.to_path_buf(), source }
}

fn npy_header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let mut h = imaging::npy_bytes(descr, shape, &[]);
    // npy_bytes pads to 64; pad to the fixed length so the rewrite fits exactly.
    let body = h.split_off(10);
    let mut text = String::from_utf8(body).unwrap_or_default().trim_end().to_string();
    text.push_str(&" ".repeat(HEADER_LEN - 10 - text.len() - 1));
    text.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(text.len() as u16).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    out
}

impl SplitWriter {
    fn create(dir: PathBuf) -> Result<Self, DatasetError> {
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let path = dir.join("patches.npy");
        let mut patches = BufWriter::new(File::create(&path).map_err(io(&path))?);
        patches.write_all(&npy_header("|u1", &[0, 2, INPUT_SIZE, INPUT_SIZE])).map_err(io(&path))?;
        Ok(Self {
            dir,
            patches,
            patch_count: 0,
            scene: Vec::new(),
            class: Vec::new(),
            label: Vec::new(),
            poses: Vec::new(),
            pose_patch: Vec::new(),
            pose_success: Vec::new(),
        })
    }

    fn push(&mut self, s: &Sample) -> Result<(), DatasetError> {
        let path = self.dir.join("patches.npy");
        self.patches.write_all(&s.pixels).map_err(io(&path))?;
        let row = self.patch_count as i64;
        self.patch_count += 1;
        self.scene.push(s.scene);
        self.class.push(u8::from(s.positive));
        self.label.extend(s.label.points.iter().flat_map(|p| [p[0] as f32, p[1] as f32]));
        for &(x, y, t, c) in &s.poses {
            self.poses.extend([x, y, t]);
            self.pose_patch.push(row);
            self.pose_success.push(c);
        }
        Ok(())
    }

    fn finish(mut self) -> Result<(usize, usize), DatasetError> {
        let path = self.dir.join("patches.npy");
        self.patches.flush().map_err(io(&path))?;
        let mut f = self.patches.into_inner().map_err(|e| io(&path)(e.into_error()))?;
        f.seek(SeekFrom::Start(0)).map_err(io(&path))?;
        f.write_all(&npy_header("|u1", &[self.patch_count, 2, INPUT_SIZE, INPUT_SIZE])).map_err(io(&path))?;
        let write = |name: &str, descr: &str, shape: &[usize], data: Vec<u8>| {
            let p = self.dir.join(name);
            std::fs::write(&p, imaging::npy_bytes(descr, shape, &data)).map_err(io(&p))
        };
        let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let le64 = |v: &[i64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let (p, m) = (self.patch_count, self.pose_patch.len());
        write("patch_scene.npy", "<i8", &[p], le64(&self.scene))?;
        write("patch_class.npy", "|u1", &[p], self.class.clone())?;
        write("patch_label.npy", "<f4", &[p, 4, 2], le(&self.label))?;
        write("poses.npy", "<f4", &[m, 3], le(&self.poses))?;
        write("pose_patch.npy", "<i8", &[m], le64(&self.pose_patch))?;
        write("pose_success.npy", "|u1", &[m], self.pose_success.clone())?;
        Ok((p, m))
    }
}

/// What an export wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// Training scene ids.
    pub train_scenes: Vec<i64>,
    /// Validation scene ids.
    pub val_scenes: Vec<i64>,
    /// Patches and poses in `train/`.
    pub train: (usize, usize),
    /// Patches and poses in `val/`.
    pub val: (usize, usize),
}

/// Exports every labelled scene of the store into `out` (see the module docs), calling
/// `progress(done, total)` after each scene.
pub fn export(
    store: &Store,
    out: &Path,
    opts: &Options,
    mut progress: impl FnMut(usize, usize),
) -> Result<Summary, DatasetError> {
    let scenes: Vec<SceneInfo> = store.scenes()?.into_iter().filter(|s| s.label_count > 0).collect();
    if scenes.is_empty() {
        return Err(DatasetError::Empty);
    }
    let ids: Vec<i64> = scenes.iter().map(|s| s.id).collect();
    let (train_ids, val_ids) = split_scenes(&ids, opts.val_fraction, opts.seed);
    let mut train = SplitWriter::create(out.join("train"))?;
    let mut val = SplitWriter::create(out.join("val"))?;
    let total = scenes.len();
    // A few scenes at a time in parallel, written in scene order so the output is deterministic.
    for (done, chunk) in scenes.chunks(4).enumerate() {
        let results: Vec<Result<Vec<Sample>, DatasetError>> = chunk
            .par_iter()
            .map(|scene| {
                let images = load_images(store, scene)?;
                let (_, labels) = store.labels(scene.id)?;
                let mut rng = Rng::new(opts.seed ^ (scene.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
                Ok(labels
                    .iter()
                    .flat_map(|(_, l)| label_samples(&images, scene.fx, scene.id, l, opts, &mut rng))
                    .collect())
            })
            .collect();
        for (scene, samples) in chunk.iter().zip(results) {
            let w = if val_ids.contains(&scene.id) { &mut val } else { &mut train };
            for s in samples? {
                w.push(&s)?;
            }
        }
        progress((done * 4 + chunk.len()).min(total), total);
    }
    let summary = Summary { train: train.finish()?, val: val.finish()?, train_scenes: train_ids, val_scenes: val_ids };
    let index = json!({
        "format": "grasplab dataset v1",
        "input_size": INPUT_SIZE,
        "channels": ["ir", "depth"],
        "normalisation": "per patch min-max to [0, 255]; depth near = bright, no reading = 0; IR 0 where absent",
        "pose_encoding": "x, y in patch pixels (0..223, pixel centres), theta in radians [0, pi)",
        "pose_rule": "3 px grid inside the label x pi/18 angles; positive iff the label is positive and |theta - orientation| <= pi/12 (mod pi)",
        "max_poses_per_patch": opts.max_poses,
        "patches_per_label": {"positive": opts.per_positive, "negative": opts.per_negative},
        "gripper": opts.gripper,
        "seed": opts.seed,
        "val_fraction": opts.val_fraction,
        "train": {"scenes": summary.train_scenes, "patches": summary.train.0, "poses": summary.train.1},
        "val": {"scenes": summary.val_scenes, "patches": summary.val.0, "poses": summary.val.1},
    });
    let p = out.join("index.json");
    std::fs::write(&p, serde_json::to_string_pretty(&index).unwrap_or_default()).map_err(io(&p))?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_by_scene_and_deterministic() {
        let ids: Vec<i64> = (1..=100).collect();
        let (t, v) = split_scenes(&ids, 0.15, 9);
        assert_eq!((t.len(), v.len()), (85, 15));
        assert!(t.iter().all(|i| !v.contains(i)));
        assert_eq!(split_scenes(&ids, 0.15, 9), (t.clone(), v.clone()));
        assert_ne!(split_scenes(&ids, 0.15, 10).1, v);
        assert_eq!(split_scenes(&[1, 2], 0.15, 1).1.len(), 1);
    }
}
