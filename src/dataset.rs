//! Export of training data from a store's labelled scenes (SPEC §5).
//!
//! # Format (numpy reads it without custom code)
//! `OUT/index.json` describes the export; `OUT/train/` and `OUT/val/` each hold:
//! - `patches.npy` uint8 `[P, 2, 224, 224]`: channel 0 IR, channel 1 depth, each normalised
//!   per patch to [0, 255] (depth near = bright, no reading = 0; IR all 0 if the scene has none);
//! - `patch_scene.npy` int64 `[P]` (scene id), `patch_class.npy` uint8 `[P]` (1 = positive label),
//!   `patch_label.npy` float32 `[P, 4, 2]` (the label's corners in patch pixels);
//! - `poses.npy` float32 `[M, 3]` (x, y in patch pixels, θ radians), `pose_patch.npy` int64 `[M]`
//!   (row in `patches.npy`), `pose_success.npy` uint8 `[M]` (1 = positive pose);
//! - `pose_kind.npy` uint8 `[M]`: how the pose was drawn ([`PoseKind`]: 0 the label's grid,
//!   1 uniform over the patch, 2 a SPEC §3 positive of the noise-free depth, 3 a hard negative
//!   beside one);
//! - `pose_robustness.npy` float32 `[M]`: under the exact rule, the share of the SPEC §3 poses
//!   within the tolerance of the pose that are positive ([`ExactLabels::robustness`]: 0 for a
//!   negative pose, 1 where every small position and angle error still grasps); under the
//!   label rule the pose's class;
//! - `patches_noise_free.npy` uint8 `[P, 224, 224]`, with `noise_free_pairs` only: each patch's
//!   depth channel cut again, with the same crop and normalisation, from the scene's noise-free
//!   depth (a scene without one repeats its sensor depth channel), for training that compares
//!   what the network makes of the sensor's depth with what it makes of the true surface.
//!
//! **Label rules** ([`LabelRule`]). On a scene with a noise-free depth (synthetic), the default
//! [`LabelRule::Exact`] classes *every* pose by exact geometry (`exact`, SPEC §3): positive iff a
//! SPEC §3 positive pose of the noise-free depth lies within the tolerance (default the
//! evaluation's 2 px / 10°). The ±π/12 label rule of SPEC §5 calls about 8 % of its positives
//! wrongly. Each patch then holds half its poses from where SPEC §5 puts them (the label's grid,
//! or uniform over a background patch), a quarter drawn from the SPEC §3 positives inside the
//! patch, and a quarter of hard negatives beside them (moved up to 6 px, turned up to 30°,
//! negative); a patch without a graspable pixel fills up with uniform poses. Scenes without a
//! noise-free depth (labelled by people) always keep SPEC §5's rule. [`LabelRule::Spec5`] is the
//! export as it was: SPEC §5's rule everywhere, background patches classed as below.
//!
//! **Background patches** (`background > 0`): each scene that has a noise-free depth also gets
//! that many patches (`patch_class` 2, label corners all 0) centred anywhere in the image,
//! sized from the depth there (SPEC §5): SPEC §5 only ever shows the network patches around
//! labels, so it has never seen the floor and the bin walls that multigrasp (SPEC §8) sweeps
//! over. Under [`LabelRule::Exact`] they are classed like every other pose and go to both splits,
//! so that validation measures what training optimises (the thesis's tables come from
//! `grasplab eval`, which cuts its own SPEC §5 patches). Under [`LabelRule::Spec5`] they go to
//! training only, and a pose inside one of the scene's labels keeps the label's class (so the two
//! kinds of patch never disagree); any other pose is positive iff the exact ground truth is
//! positive within 2 px and 10° of it.
//!
//! **Centred patches** (`centred > 0`, [`LabelRule::Exact`] only): `/classify` and the default
//! multigrasp method score a pose on a patch sized and centred on it, so a pose at the patch
//! centre is what the served network is asked about — yet label and background patches hold
//! their poses all over the patch (about 3 % within 20 patch pixels of the centre). Each scene
//! therefore also gets that many patches (`patch_class` 3) cut exactly as `/classify` cuts them
//! around poses drawn as the classifier's balanced accuracy draws them (SPEC §9), with further
//! poses at the centre and near it at uniform angles ([`centred_samples`]). They go to both
//! splits, so validation also measures the served question.
//!
//! **Proposed patches** (`proposed > 0`, [`LabelRule::Exact`] only): the default detection
//! method asks the network about poses the processor finds positive on the *sensor* depth, many
//! of them false through a stereo sensor's errors. These patches (`patch_class` 3 too) are cut
//! around such poses, classed by the noise-free depth, the first pose `pose_kind` 5
//! ([`proposed_samples`]); `train.py --proposed-share` draws a share of each batch from them.
//!
//! **Unlabelled scenes** (`unlabelled`, [`LabelRule::Exact`] only): a scene with a noise-free
//! depth but no labels (another renderer's, imported without them) holds no label patches, but
//! its background, centred and proposed patches are classed by exact geometry as anywhere else.
//! With the option, such scenes join the export and its split; without it (the default) only
//! labelled scenes are exported, so an existing store's split stays as it was.
//!
//! **Selection** ([`Selection`]): the split is drawn over every scene the export draws on first
//! (the labelled ones, with `unlabelled` those with a noise-free depth too), then scenes
//! outside the selected folders are dropped, so a scene is held out or not whatever the
//! selection (a leave-one-family-out model and the full model share their validation scenes).
//!
//! Under SPEC §5's rule each patch keeps at most `max_poses` of its label's grid poses, drawn at
//! random (all of them for small labels; under the exact rule, half of `max_poses`): a patch is seen only a few times in training, and the full grids of large
//! negative labels would otherwise dominate the file.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::json;

use crate::exact::{ExactError, ExactLabels, HARD_WITHIN_PX, Tolerance};
use crate::geometry::GraspPose;
use crate::gripper::Gripper;
use crate::ground_truth::{self, GRASPABLE_WITHIN_DEG, GRASPABLE_WITHIN_PX, graspable_near};
use crate::imaging::{self, DepthImage};
use crate::labels::{Label, LabelClass};
use crate::multigrasp;
use crate::patch::{self, DepthNorm, INPUT_SIZE};
use crate::poses;
use crate::rng::Rng;
use crate::store::{ImageKind, SceneImages, SceneInfo, Store, StoreError};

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
    /// Background patches per scene with a noise-free depth (module docs; 0 = none).
    pub background: usize,
    /// Centred patches per scene with a noise-free depth under [`LabelRule::Exact`] (module
    /// docs; 0 = none).
    pub centred: usize,
    /// Proposed patches per scene with a noise-free depth under [`LabelRule::Exact`]: centred
    /// on poses the processor finds positive on the *sensor* depth, the question the default
    /// detection method asks the network ([`proposed_samples`]; 0 = none).
    pub proposed: usize,
    /// How poses of scenes with a noise-free depth are classed.
    pub rule: LabelRule,
    /// The tolerance of [`LabelRule::Exact`].
    pub tolerance: Tolerance,
    /// Which folders' scenes are exported.
    pub selection: Selection,
    /// How the patches' depth is normalised (default relative, what the shipped models read;
    /// the model card trained on the export records it).
    pub depth_norm: DepthNorm,
    /// Also export scenes without labels that have a noise-free depth (another renderer's
    /// scenes), [`LabelRule::Exact`] only: their background, centred and proposed patches.
    pub unlabelled: bool,
    /// Also write `patches_noise_free.npy` (module docs): every patch's depth channel cut from
    /// the noise-free depth as well.
    pub noise_free_pairs: bool,
}

/// Background patches per scene with a noise-free depth unless told otherwise.
pub const DEFAULT_BACKGROUND: usize = 40;

/// Centred patches per scene with a noise-free depth unless told otherwise.
pub const DEFAULT_CENTRED: usize = 120;

/// A centred patch's further poses at its centre (uniform angles)...
const CENTRED_AT_CENTRE: usize = 23;
/// ...and within [`HARD_WITHIN_PX`] of it.
const CENTRED_NEAR: usize = 8;

/// How the poses of a scene with a noise-free depth are classed (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LabelRule {
    /// Every pose by exact geometry on the noise-free depth, within the tolerance.
    #[default]
    Exact,
    /// SPEC §5's ±π/12 label rule (background patches by exact geometry outside labels).
    Spec5,
}

impl LabelRule {
    /// The rule of a name (`exact`, `spec5`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "exact" => Some(Self::Exact),
            "spec5" => Some(Self::Spec5),
            _ => None,
        }
    }
}

/// Which scenes take part, by their folder in the scene tree. A name selects a folder `f` when
/// `f` is the name, lies under it (`f` starts with `name/`), or ends in it (`…/name`, so a
/// family's name alone selects it however it was imported).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Selection {
    /// Only these folders (empty: every folder).
    pub folders: Vec<String>,
    /// Never these folders (wins over `folders`).
    pub exclude: Vec<String>,
}

impl Selection {
    /// Whether `name` selects `folder` (see the type's docs).
    pub fn names(name: &str, folder: &str) -> bool {
        let name = name.trim_matches('/');
        folder == name
            || folder.strip_prefix(name).is_some_and(|rest| rest.starts_with('/'))
            || folder.strip_suffix(name).is_some_and(|rest| rest.ends_with('/'))
    }

    /// Whether a scene in `folder` takes part.
    pub fn admits(&self, folder: &str) -> bool {
        (self.folders.is_empty() || self.folders.iter().any(|n| Self::names(n, folder)))
            && !self.exclude.iter().any(|n| Self::names(n, folder))
    }
}

/// How a pose of the export was drawn (`pose_kind.npy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum PoseKind {
    /// The label's grid (SPEC §5).
    Grid = 0,
    /// Uniform over the patch.
    Uniform = 1,
    /// A SPEC §3 positive of the noise-free depth inside the patch.
    Positive = 2,
    /// A hard negative beside such a positive.
    Hard = 3,
    /// A centred patch's further pose: at its centre, or within [`HARD_WITHIN_PX`] of it, at a
    /// uniform angle.
    Centre = 4,
    /// A proposed patch's pose: positive under SPEC §3 on the sensor depth.
    Proposed = 5,
}

/// The label corners of a patch without a label (all 0 in `patch_label.npy`).
const NO_LABEL: crate::geometry::RotatedRect = crate::geometry::RotatedRect { points: [[0.0; 2]; 4] };

/// Where a patch of the export comes from (`patch_class.npy`: a label patch is 0 or 1 by the
/// label's class, the others 2 and 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Around a label (SPEC §5).
    Label,
    /// Centred anywhere in the image (`patch_class` 2).
    Background,
    /// Sized and centred on one pose as `/classify` cuts it (`patch_class` 3).
    Centred,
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
            background: DEFAULT_BACKGROUND,
            centred: DEFAULT_CENTRED,
            proposed: 0,
            rule: LabelRule::default(),
            tolerance: Tolerance::default(),
            selection: Selection::default(),
            depth_norm: DepthNorm::Relative,
            unlabelled: false,
            noise_free_pairs: false,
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
    /// Exact labels could not be computed on a scene.
    #[error("scene {scene}: {source}")]
    Exact {
        /// The scene.
        scene: i64,
        /// The cause.
        source: ExactError,
    },
    /// Nothing to export.
    #[error("the store has no labelled scene")]
    Empty,
    /// Nothing to export, unlabelled scenes included.
    #[error("the store has no labelled scene and no scene with a noise-free depth")]
    EmptyUnlabelled,
    /// The selection left nothing to export.
    #[error("no scene to export lies in the selected folders")]
    NothingSelected,
    /// Unlabelled scenes are classed by exact geometry only.
    #[error("unlabelled scenes can only be exported under the exact label rule")]
    UnlabelledNeedsExact,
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
    /// Where the patch comes from (a label's patch, or no label and poses classed by exact
    /// ground truth).
    pub origin: Origin,
    /// The label in patch coordinates.
    pub label: crate::geometry::RotatedRect,
    /// Where the patch was cut from the image.
    pub crop: patch::Crop,
    /// IR then depth, `INPUT_SIZE`² each, in [0, 255].
    pub pixels: Vec<u8>,
    /// `(x, y, θ, success)`.
    pub poses: Vec<(f32, f32, f32, u8)>,
    /// How each pose was drawn ([`PoseKind`] as u8), one per pose.
    pub kinds: Vec<u8>,
    /// Each pose's exact robustness ([`ExactLabels::robustness`]) once the export has classed
    /// it by exact geometry; empty until then (a label-rule pose's is its class).
    pub robustness: Vec<f32>,
    /// The depth channel cut from the noise-free depth with the same crop (`INPUT_SIZE`²), with
    /// [`Options::noise_free_pairs`] only; empty otherwise.
    pub noise_free: Vec<u8>,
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
            let pixels = patch_pixels(images, &crop, opts.depth_norm);
            let rect = crop.rect_to_patch(&label.rect);
            let mut all = poses::label_poses(&rect, positive);
            // A partial Fisher–Yates draws max_poses of them without bias.
            let keep = all.len().min(opts.max_poses);
            for i in 0..keep {
                let j = i + rng.below(all.len() - i);
                all.swap(i, j);
            }
            all.truncate(keep);
            let poses: Vec<_> =
                all.iter().map(|(p, c)| (p.x as f32, p.y as f32, p.theta as f32, u8::from(*c))).collect();
            let kinds = vec![PoseKind::Grid as u8; poses.len()];
            Sample {
                scene,
                positive,
                origin: Origin::Label,
                label: rect,
                crop,
                pixels,
                poses,
                kinds,
                robustness: Vec::new(),
                noise_free: Vec::new(),
            }
        })
        .collect()
}

/// A normalised channel as the export stores it: rounded to whole levels in 0..=255, so that the
/// server shows the network exactly what training showed it (SPEC §1).
fn stored(channel: &[f32]) -> impl Iterator<Item = u8> + '_ {
    channel.iter().map(|v| v.round().clamp(0.0, 255.0) as u8)
}

/// The patch's pixels as the export stores them: IR (all 0 without IR) then depth, rounded.
fn patch_pixels(images: &SceneImages, crop: &patch::Crop, norm: DepthNorm) -> Vec<u8> {
    let channels = patch::extract_as(&images.depth, images.ir.as_ref(), crop, norm);
    let mut pixels = Vec::with_capacity(2 * INPUT_SIZE * INPUT_SIZE);
    if images.ir.is_none() {
        pixels.resize(INPUT_SIZE * INPUT_SIZE, 0);
    }
    for c in &channels {
        pixels.extend(stored(c));
    }
    pixels
}

/// The depth channel of a patch cut at `crop` from `depth` as [`patch_pixels`] cuts it.
fn depth_pixels(depth: &DepthImage, crop: &patch::Crop, norm: DepthNorm) -> Vec<u8> {
    let channels = patch::extract_as(depth, None, crop, norm);
    channels.last().map(|c| stored(c).collect()).unwrap_or_default()
}

/// The class of a background pose in image coordinates (module docs): a label's class
/// where it lies inside labels, else exact ground truth within 2 px and 10°.
pub fn background_class(
    clean: &DepthImage,
    gt: &ground_truth::Params,
    labels: &[Label],
    x: f64,
    y: f64,
    theta: f64,
) -> bool {
    let mut inside = labels.iter().filter(|l| l.rect.contains(x, y)).peekable();
    if inside.peek().is_some() {
        return inside.any(|l| poses::pose_class(l.class == LabelClass::Positive, l.rect.grasp_orientation(), theta));
    }
    graspable_near(clean, gt, x, y, theta, GRASPABLE_WITHIN_PX, GRASPABLE_WITHIN_DEG)
}

/// `opts.background` patches of one scene (module docs): centres uniform over the image, each
/// patch sized from the (noisy, as served) depth at its centre and slid inside by the cropper;
/// `max_poses` poses uniform over the patch at angles `k·π/36` (multigrasp's angles), classed
/// by [`background_class`] (SPEC §5's rule inside labels).
pub fn background_samples(
    images: &SceneImages,
    clean: &DepthImage,
    labels: &[Label],
    fx: f64,
    scene: i64,
    opts: &Options,
    rng: &mut Rng,
) -> Vec<Sample> {
    let gt = ground_truth::Params { gripper: opts.gripper, fx, ..Default::default() };
    background_patches(images, fx, scene, opts, rng, |crop, rng| {
        (0..opts.max_poses)
            .map(|_| {
                let (u, v) = (rng.range(0.0, INPUT_SIZE as f64 - 1.0), rng.range(0.0, INPUT_SIZE as f64 - 1.0));
                let theta = rng.below(36) as f64 * std::f64::consts::PI / 36.0;
                let (x, y) = crop.to_image(u, v);
                let ok = background_class(clean, &gt, labels, x, y, theta);
                (u as f32, v as f32, theta as f32, u8::from(ok))
            })
            .collect()
    })
}

/// `opts.background` patches of one scene under [`LabelRule::Exact`]: placed as by
/// [`background_samples`], poses drawn and classed by [`exact_poses`] (half uniform).
pub fn exact_background_samples(
    images: &SceneImages,
    exact: &ExactLabels,
    fx: f64,
    scene: i64,
    opts: &Options,
    rng: &mut Rng,
) -> Vec<Sample> {
    let mut out = background_patches(images, fx, scene, opts, rng, |_, _| Vec::new());
    for s in &mut out {
        exact_poses(s, exact, opts.max_poses, rng);
    }
    out
}

/// `opts.centred` patches of one scene under [`LabelRule::Exact`] (module docs), each sized and
/// centred on one pose as `/classify` cuts it (SPEC §9): the poses are those of the classifier's
/// balanced accuracy (`ExactLabels::balanced_poses`: half SPEC §3 positives, half negatives, half
/// of those within 6 px of a graspable pixel), drawn on this scene. Each patch holds its pose,
/// [`CENTRED_AT_CENTRE`] more at its centre and [`CENTRED_NEAR`] within 6 px of it, at uniform
/// angles, all classed by exact geometry. A pose on a hole of the depth gets no patch.
pub fn centred_samples(
    images: &SceneImages,
    exact: &ExactLabels,
    fx: f64,
    scene: i64,
    opts: &Options,
    rng: &mut Rng,
) -> Vec<Sample> {
    // The crop `/classify` cuts, by the same code.
    let shot = patch::Shot { depth: &images.depth, ir: images.ir.as_ref(), fx, gripper: opts.gripper };
    let half = opts.centred / 2;
    let drawn = exact.balanced_poses(half, opts.centred - half, rng);
    let mut out = Vec::with_capacity(drawn.len());
    for d in drawn {
        let Ok(crop) = shot.crop_at(d.pose.x, d.pose.y) else { continue };
        let first = if d.positive {
            PoseKind::Positive
        } else if d.hard {
            PoseKind::Hard
        } else {
            PoseKind::Uniform
        };
        out.push(centred_patch(images, exact, scene, crop, (d.pose, first), opts, rng));
    }
    out
}

/// A patch cut at `crop` around the pose `first` (with its kind): that pose, then
/// [`CENTRED_AT_CENTRE`] more at its centre and [`CENTRED_NEAR`] within [`HARD_WITHIN_PX`], at
/// uniform angles, all classed by exact geometry.
fn centred_patch(
    images: &SceneImages,
    exact: &ExactLabels,
    scene: i64,
    crop: patch::Crop,
    first: (GraspPose, PoseKind),
    opts: &Options,
    rng: &mut Rng,
) -> Sample {
    let last = (INPUT_SIZE - 1) as f64;
    let mut s = Sample {
        scene,
        positive: false,
        origin: Origin::Centred,
        label: NO_LABEL,
        crop,
        pixels: patch_pixels(images, &crop, opts.depth_norm),
        poses: Vec::with_capacity(1 + CENTRED_AT_CENTRE + CENTRED_NEAR),
        kinds: Vec::with_capacity(1 + CENTRED_AT_CENTRE + CENTRED_NEAR),
        robustness: Vec::new(),
        noise_free: Vec::new(),
    };
    let mut push = |q: GraspPose, kind: PoseKind| {
        let (u, v) = crop.to_patch(q.x, q.y);
        if (0.0..=last).contains(&u) && (0.0..=last).contains(&v) {
            s.poses.push((u as f32, v as f32, q.theta as f32, u8::from(exact.positive(q.x, q.y, q.theta))));
            s.kinds.push(kind as u8);
        }
    };
    let (p, kind) = first;
    push(p, kind);
    for _ in 0..CENTRED_AT_CENTRE {
        push(GraspPose::new(p.x, p.y, rng.range(0.0, std::f64::consts::PI)), PoseKind::Centre);
    }
    for _ in 0..CENTRED_NEAR {
        let (r, a) = (HARD_WITHIN_PX * rng.unit().sqrt(), rng.range(0.0, 2.0 * std::f64::consts::PI));
        let theta = rng.range(0.0, std::f64::consts::PI);
        push(GraspPose::new(p.x + r * a.cos(), p.y + r * a.sin(), theta), PoseKind::Centre);
    }
    s
}

/// `opts.proposed` patches of one scene under [`LabelRule::Exact`], each sized and centred as
/// `/classify` cuts it on a pose that the processor finds positive on the **sensor** depth
/// (holes free, as few plate pixels without a reading as [`multigrasp::DEFAULT_HOLES`] allows), a
/// part (connected region of its mask) drawn first: what the default detection method proposes
/// and asks the network to rank. A sensor's errors make many of them
/// false; each is classed by exact geometry on the noise-free depth, as detection is measured.
/// Each patch holds its pose ([`PoseKind::Proposed`]) and the centred patches' further poses.
pub fn proposed_samples(
    images: &SceneImages,
    exact: &ExactLabels,
    fx: f64,
    scene: i64,
    opts: &Options,
    rng: &mut Rng,
) -> Result<Vec<Sample>, ground_truth::GroundTruthError> {
    let gt = ground_truth::Params { gripper: opts.gripper, fx, ..Default::default() };
    let truth = ground_truth::compute(&images.depth, &gt, true)?;
    // By part, as detection takes its candidates in rounds over the parts: a part (connected
    // region of the mask) first, then a pixel of it, then one of its positive angles.
    let (label, parts) = ground_truth::regions(&truth.mask, truth.width as usize);
    let mut by_part: Vec<Vec<usize>> = vec![Vec::new(); parts];
    for (i, &l) in label.iter().enumerate() {
        if l != u32::MAX {
            by_part[l as usize].push(i);
        }
    }
    let shot = patch::Shot { depth: &images.depth, ir: images.ir.as_ref(), fx, gripper: opts.gripper };
    let mut out = Vec::with_capacity(opts.proposed);
    let w = truth.width as usize;
    for _ in 0..opts.proposed * 4 {
        if out.len() == opts.proposed || by_part.is_empty() {
            break;
        }
        let part = &by_part[rng.below(by_part.len())];
        let i = part[rng.below(part.len())];
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        let angles = truth.positive_angles(x, y);
        let Some(&theta) = angles.get(rng.below(angles.len().max(1))) else { continue };
        let p = GraspPose::new(x as f64, y as f64, theta);
        let holes = ground_truth::check_pose(&images.depth, &gt, p.x, p.y, p.theta).holes;
        if !multigrasp::DEFAULT_HOLES.allows(holes) {
            continue;
        }
        let Ok(crop) = shot.crop_at(p.x, p.y) else { continue };
        out.push(centred_patch(images, exact, scene, crop, (p, PoseKind::Proposed), opts, rng));
    }
    Ok(out)
}

/// Background patches with the poses `poses` draws for each crop (all [`PoseKind::Uniform`]).
fn background_patches(
    images: &SceneImages,
    fx: f64,
    scene: i64,
    opts: &Options,
    rng: &mut Rng,
    mut poses: impl FnMut(&patch::Crop, &mut Rng) -> Vec<(f32, f32, f32, u8)>,
) -> Vec<Sample> {
    let (w, h) = (images.depth.width, images.depth.height);
    let mut out = Vec::with_capacity(opts.background.min(1024));
    // Centres on holes in the depth are skipped; a bounded number of tries keeps a scene
    // with little depth from looping.
    for _ in 0..opts.background * 4 {
        if out.len() == opts.background {
            break;
        }
        let (cx, cy) = (rng.range(0.0, w as f64 - 1.0), rng.range(0.0, h as f64 - 1.0));
        let Some(z) = patch::center_depth(&images.depth, cx, cy) else { continue };
        let crop = patch::Crop::inside(cx, cy, patch::patch_side(fx, opts.gripper.stroke, z), w, h);
        let pixels = patch_pixels(images, &crop, opts.depth_norm);
        let poses = poses(&crop, rng);
        let kinds = vec![PoseKind::Uniform as u8; poses.len()];
        out.push(Sample {
            scene,
            positive: false,
            origin: Origin::Background,
            label: NO_LABEL,
            crop,
            pixels,
            poses,
            kinds,
            robustness: Vec::new(),
            noise_free: Vec::new(),
        });
    }
    out
}

/// Classes a sample's poses by exact geometry and tops them up (module docs): the first half
/// of `max_poses` of its own poses are kept (a label's grid draw is already in random order)
/// and re-classed; the rest alternate between SPEC §3 positives inside the patch, jittered by
/// under half a pixel and half an angle step, and hard negatives beside them. Where the patch
/// has no graspable pixel, or a draw fails, a uniform pose takes the place.
pub fn exact_poses(s: &mut Sample, exact: &ExactLabels, max_poses: usize, rng: &mut Rng) {
    let crop = s.crop;
    let last = (INPUT_SIZE - 1) as f64;
    let keep = s.poses.len().min(max_poses / 2);
    s.poses.truncate(keep);
    s.kinds.truncate(keep);
    for p in &mut s.poses {
        let (x, y) = crop.to_image(p.0 as f64, p.1 as f64);
        p.3 = u8::from(exact.positive(x, y, p.2 as f64));
    }
    let inside = |x: f64, y: f64| {
        let (u, v) = crop.to_patch(x, y);
        (0.0..=last).contains(&u) && (0.0..=last).contains(&v)
    };
    let (x0, y0) = crop.to_image(0.0, 0.0);
    let (x1, y1) = crop.to_image(last, last);
    let pixels = exact.graspable_in(x0, y0, x1, y1);
    let step = exact.angles().get(1).copied().unwrap_or(0.0);
    for k in 0..max_poses - keep {
        let drawn = exact.draw_positive(&pixels, rng).and_then(|p| {
            if k % 2 == 0 {
                let q = GraspPose::new(
                    p.x + rng.range(-0.5, 0.5),
                    p.y + rng.range(-0.5, 0.5),
                    p.theta + rng.range(-0.5, 0.5) * step,
                );
                inside(q.x, q.y).then_some((q, PoseKind::Positive))
            } else {
                exact.hard_negative_beside(p, rng, inside).map(|q| (q, PoseKind::Hard))
            }
        });
        let (q, kind) = drawn.unwrap_or_else(|| {
            let (u, v) = (rng.range(0.0, last), rng.range(0.0, last));
            let (x, y) = crop.to_image(u, v);
            (GraspPose::new(x, y, rng.range(0.0, std::f64::consts::PI)), PoseKind::Uniform)
        });
        let (u, v) = crop.to_patch(q.x, q.y);
        let ok = exact.positive(q.x, q.y, q.theta);
        s.poses.push((u as f32, v as f32, q.theta as f32, u8::from(ok)));
        s.kinds.push(kind as u8);
    }
}

/// Sets `s.robustness` from exact geometry, one per pose (the poses must be classed by it).
pub fn set_robustness(s: &mut Sample, exact: &ExactLabels) {
    s.robustness = s
        .poses
        .iter()
        .map(|&(u, v, t, _)| {
            let (x, y) = s.crop.to_image(u as f64, v as f64);
            exact.robustness(x, y, t as f64) as f32
        })
        .collect();
}

/// Streams samples into the `.npy` files of one split.
struct SplitWriter {
    dir: PathBuf,
    patches: BufWriter<File>,
    /// `patches_noise_free.npy`, when the export pairs its patches.
    noise_free: Option<BufWriter<File>>,
    patch_count: usize,
    scene: Vec<i64>,
    class: Vec<u8>,
    label: Vec<f32>,
    poses: Vec<f32>,
    pose_patch: Vec<i64>,
    pose_success: Vec<u8>,
    pose_kind: Vec<u8>,
    pose_robustness: Vec<f32>,
}

/// The paired noise-free depth channels' file (module docs).
pub const NOISE_FREE_FILE: &str = "patches_noise_free.npy";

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
    fn create(dir: PathBuf, noise_free_pairs: bool) -> Result<Self, DatasetError> {
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let path = dir.join("patches.npy");
        let mut patches = BufWriter::new(File::create(&path).map_err(io(&path))?);
        patches.write_all(&npy_header("|u1", &[0, 2, INPUT_SIZE, INPUT_SIZE])).map_err(io(&path))?;
        let noise_free = if noise_free_pairs {
            let path = dir.join(NOISE_FREE_FILE);
            let mut f = BufWriter::new(File::create(&path).map_err(io(&path))?);
            f.write_all(&npy_header("|u1", &[0, INPUT_SIZE, INPUT_SIZE])).map_err(io(&path))?;
            Some(f)
        } else {
            None
        };
        Ok(Self {
            dir,
            patches,
            noise_free,
            patch_count: 0,
            scene: Vec::new(),
            class: Vec::new(),
            label: Vec::new(),
            poses: Vec::new(),
            pose_patch: Vec::new(),
            pose_success: Vec::new(),
            pose_kind: Vec::new(),
            pose_robustness: Vec::new(),
        })
    }

    fn push(&mut self, s: &Sample) -> Result<(), DatasetError> {
        let path = self.dir.join("patches.npy");
        self.patches.write_all(&s.pixels).map_err(io(&path))?;
        if let Some(f) = &mut self.noise_free {
            let path = self.dir.join(NOISE_FREE_FILE);
            if s.noise_free.len() != INPUT_SIZE * INPUT_SIZE {
                return Err(DatasetError::Io {
                    path,
                    source: std::io::Error::other("a patch without its noise-free depth channel"),
                });
            }
            f.write_all(&s.noise_free).map_err(io(&path))?;
        }
        let row = self.patch_count as i64;
        self.patch_count += 1;
        self.scene.push(s.scene);
        self.class.push(match s.origin {
            Origin::Label => u8::from(s.positive),
            Origin::Background => 2,
            Origin::Centred => 3,
        });
        self.label.extend(s.label.points.iter().flat_map(|p| [p[0] as f32, p[1] as f32]));
        for (i, &(x, y, t, c)) in s.poses.iter().enumerate() {
            self.poses.extend([x, y, t]);
            self.pose_patch.push(row);
            self.pose_success.push(c);
            self.pose_robustness.push(s.robustness.get(i).copied().unwrap_or(f32::from(c)));
        }
        self.pose_kind.extend_from_slice(&s.kinds);
        Ok(())
    }

    fn finish(mut self) -> Result<(usize, usize), DatasetError> {
        let path = self.dir.join("patches.npy");
        self.patches.flush().map_err(io(&path))?;
        let mut f = self.patches.into_inner().map_err(|e| io(&path)(e.into_error()))?;
        f.seek(SeekFrom::Start(0)).map_err(io(&path))?;
        f.write_all(&npy_header("|u1", &[self.patch_count, 2, INPUT_SIZE, INPUT_SIZE])).map_err(io(&path))?;
        if let Some(nf) = self.noise_free.take() {
            let path = self.dir.join(NOISE_FREE_FILE);
            let mut f = nf.into_inner().map_err(|e| io(&path)(e.into_error()))?;
            f.seek(SeekFrom::Start(0)).map_err(io(&path))?;
            f.write_all(&npy_header("|u1", &[self.patch_count, INPUT_SIZE, INPUT_SIZE])).map_err(io(&path))?;
        }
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
        write("pose_kind.npy", "|u1", &[m], self.pose_kind.clone())?;
        write("pose_robustness.npy", "<f4", &[m], le(&self.pose_robustness))?;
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

/// The labelled scenes a selection admits, split by scene.
#[derive(Debug, Clone)]
pub struct SelectedSplit {
    /// The admitted labelled scenes, in the store's order.
    pub scenes: Vec<SceneInfo>,
    /// Their training scene ids.
    pub train: Vec<i64>,
    /// Their validation scene ids.
    pub val: Vec<i64>,
}

/// The labelled scenes of `store` split into training and validation (see [`split_scenes`]),
/// then narrowed to `selection` (module docs): the split is drawn over every labelled scene so
/// that a scene's side never depends on the selection.
pub fn selected_split(
    store: &Store,
    val_fraction: f64,
    seed: u64,
    selection: &Selection,
) -> Result<SelectedSplit, StoreError> {
    let labelled: Vec<SceneInfo> = store.scenes()?.into_iter().filter(|s| s.label_count > 0).collect();
    Ok(split_selected(labelled, val_fraction, seed, selection))
}

/// `eligible` split into training and validation, then narrowed to `selection`.
fn split_selected(eligible: Vec<SceneInfo>, val_fraction: f64, seed: u64, selection: &Selection) -> SelectedSplit {
    let ids: Vec<i64> = eligible.iter().map(|s| s.id).collect();
    let (train, val) = split_scenes(&ids, val_fraction, seed);
    let chosen: Vec<SceneInfo> = eligible.into_iter().filter(|s| selection.admits(&s.folder)).collect();
    let keep = |ids: Vec<i64>| ids.into_iter().filter(|i| chosen.iter().any(|s| s.id == *i)).collect::<Vec<_>>();
    let (train, val) = (keep(train), keep(val));
    SelectedSplit { scenes: chosen, train, val }
}

/// The scenes an export draws on, split (module docs, "Unlabelled scenes"): the labelled ones, and
/// with `opts.unlabelled` every scene with a noise-free depth besides. An error when none is
/// eligible, or none of them lies in the selected folders.
fn export_split(store: &Store, opts: &Options) -> Result<SelectedSplit, DatasetError> {
    if opts.unlabelled && opts.rule != LabelRule::Exact {
        return Err(DatasetError::UnlabelledNeedsExact);
    }
    let mut eligible = Vec::new();
    for s in store.scenes()? {
        if s.label_count > 0 || (opts.unlabelled && store.has_image(s.id, ImageKind::DepthClean)?) {
            eligible.push(s);
        }
    }
    if eligible.is_empty() {
        return Err(if opts.unlabelled { DatasetError::EmptyUnlabelled } else { DatasetError::Empty });
    }
    let split = split_selected(eligible, opts.val_fraction, opts.seed, &opts.selection);
    if split.scenes.is_empty() {
        return Err(DatasetError::NothingSelected);
    }
    Ok(split)
}

/// The samples of one scene (module docs).
fn scene_samples(
    store: &Store,
    scene: &SceneInfo,
    validation: bool,
    opts: &Options,
) -> Result<Vec<Sample>, DatasetError> {
    let images = store.scene_images(scene)?;
    let (_, labels) = store.labels(scene.id)?;
    let mut rng = Rng::new(opts.seed ^ (scene.id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut samples: Vec<Sample> =
        labels.iter().flat_map(|(_, l)| label_samples(&images, scene.fx, scene.id, l, opts, &mut rng)).collect();
    let labels: Vec<Label> = labels.into_iter().map(|(_, l)| l).collect();
    let Some(clean) = store.clean_depth(scene)? else {
        // No true surface to pair with: the sensor's depth channel stands in for it.
        if opts.noise_free_pairs {
            for s in &mut samples {
                s.noise_free = s.pixels[INPUT_SIZE * INPUT_SIZE..].to_vec();
            }
        }
        return Ok(samples);
    };
    // Their own streams, so the label patches stay those of an export without them.
    let mut bg_rng = Rng::new(rng.next_u64() ^ 0xB4C6_0000);
    let mut exact_rng = Rng::new(opts.seed ^ (scene.id as u64).wrapping_mul(0xD1B5_4A32_D192_ED03) ^ 0xE8AC);
    match opts.rule {
        LabelRule::Spec5 => {
            if opts.background > 0 && !validation {
                samples.extend(background_samples(&images, &clean, &labels, scene.fx, scene.id, opts, &mut bg_rng));
            }
        }
        LabelRule::Exact => {
            let gt = ground_truth::Params { gripper: opts.gripper, fx: scene.fx, ..Default::default() };
            let exact = ExactLabels::new(&clean, &gt, opts.tolerance)
                .map_err(|source| DatasetError::Exact { scene: scene.id, source })?;
            for s in &mut samples {
                exact_poses(s, &exact, opts.max_poses, &mut exact_rng);
            }
            if opts.background > 0 {
                samples.extend(exact_background_samples(&images, &exact, scene.fx, scene.id, opts, &mut bg_rng));
            }
            // Its own stream too, so the other patches stay those of an export without them.
            if opts.centred > 0 {
                let mut centred_rng =
                    Rng::new(opts.seed ^ (scene.id as u64).wrapping_mul(0xA24B_AED4_963E_E407) ^ 0xCE47);
                samples.extend(centred_samples(&images, &exact, scene.fx, scene.id, opts, &mut centred_rng));
            }
            if opts.proposed > 0 {
                let mut proposed_rng =
                    Rng::new(opts.seed ^ (scene.id as u64).wrapping_mul(0x9FB2_1C65_1E98_DF25) ^ 0x960F);
                samples.extend(
                    proposed_samples(&images, &exact, scene.fx, scene.id, opts, &mut proposed_rng).map_err(|e| {
                        DatasetError::Exact { scene: scene.id, source: crate::exact::ExactError::GroundTruth(e) }
                    })?,
                );
            }
            for s in &mut samples {
                set_robustness(s, &exact);
            }
        }
    }
    if opts.noise_free_pairs {
        for s in &mut samples {
            s.noise_free = depth_pixels(&clean, &s.crop, opts.depth_norm);
        }
    }
    Ok(samples)
}

/// Exports every labelled scene of the store that `opts.selection` admits into `out` (see the
/// module docs), calling `progress(done, total)` after each scene.
pub fn export(
    store: &Store,
    out: &Path,
    opts: &Options,
    mut progress: impl FnMut(usize, usize),
) -> Result<Summary, DatasetError> {
    let SelectedSplit { scenes, train: train_ids, val: val_ids } = export_split(store, opts)?;
    let mut train = SplitWriter::create(out.join("train"), opts.noise_free_pairs)?;
    let mut val = SplitWriter::create(out.join("val"), opts.noise_free_pairs)?;
    let total = scenes.len();
    // A few scenes at a time in parallel, written in scene order so the output is deterministic.
    for (done, chunk) in scenes.chunks(4).enumerate() {
        let results: Vec<Result<Vec<Sample>, DatasetError>> =
            chunk.par_iter().map(|scene| scene_samples(store, scene, val_ids.contains(&scene.id), opts)).collect();
        for (scene, samples) in chunk.iter().zip(results) {
            let w = if val_ids.contains(&scene.id) { &mut val } else { &mut train };
            for s in samples? {
                w.push(&s)?;
            }
        }
        progress((done * 4 + chunk.len()).min(total), total);
    }
    let summary = Summary { train: train.finish()?, val: val.finish()?, train_scenes: train_ids, val_scenes: val_ids };
    let pose_rule = match opts.rule {
        LabelRule::Exact => format!(
            "scenes with a noise-free depth: every pose positive iff a SPEC §3 positive pose of the noise-free depth lies within {} px and {} degrees (the angle grid of SPEC §3); other scenes: 3 px grid inside the label x pi/18 angles, positive iff the label is positive and |theta - orientation| <= pi/12 (mod pi)",
            opts.tolerance.px, opts.tolerance.deg
        ),
        LabelRule::Spec5 => "3 px grid inside the label x pi/18 angles; positive iff the label is positive and |theta - orientation| <= pi/12 (mod pi)".to_string(),
    };
    let background_rule = match opts.rule {
        LabelRule::Exact => {
            "patch_class 2 (both splits): centre uniform over the image; poses as every exact-rule patch"
        }
        LabelRule::Spec5 => {
            "patch_class 2 (training split only): centre uniform over the image, poses uniform over the patch at k*pi/36; a pose inside labels takes their pose_rule class, any other is positive iff SPEC §3 ground truth on the noise-free depth is positive within 2 px and 10 degrees"
        }
    };
    let index = json!({
        "format": "grasplab dataset v2",
        "input_size": INPUT_SIZE,
        "channels": ["ir", "depth"],
        "normalisation": match opts.depth_norm {
            DepthNorm::MinMax => "per patch min-max to [0, 255]; depth near = bright, no reading = 0; IR 0 where absent",
            DepthNorm::Relative => "IR per patch min-max to [0, 255] (0 where absent); depth 128 + 127 (z_ref - z) / 40 mm clipped to 1..255, z_ref the median reading within 2 px of the crop centre, no reading = 0",
        },
        "depth_normalisation": opts.depth_norm.name(),
        "pose_encoding": "x, y in patch pixels (0..223, pixel centres), theta in radians [0, pi)",
        "label_rule": opts.rule,
        "tolerance": opts.tolerance,
        "pose_rule": pose_rule,
        "pose_robustness": "exact rule: share of the SPEC §3 poses within the tolerance of the pose (integer pixels within the px tolerance x grid angles within the degree tolerance) that are positive; > 0 exactly where pose_success is 1. Label rule: pose_success",
        "pose_kinds": {"0": "label grid", "1": "uniform over the patch", "2": "SPEC §3 positive inside the patch", "3": "hard negative beside a positive (within 6 px, 30 degrees)", "4": "centred patch: at or within 6 px of its centre, uniform angle", "5": "proposed patch: positive under SPEC §3 on the sensor depth"},
        "patch_classes": {"0": "negative label", "1": "positive label", "2": "background", "3": "centred on one pose as /classify cuts it"},
        "exact_pose_mix": "exact rule: half the patch's own poses (label grid or uniform), then SPEC §3 positives and hard negatives in turn",
        "max_poses_per_patch": opts.max_poses,
        "background_per_scene": opts.background,
        "centred_per_scene": if opts.rule == LabelRule::Exact { opts.centred } else { 0 },
        "proposed_per_scene": if opts.rule == LabelRule::Exact { opts.proposed } else { 0 },
        "proposed_rule": format!("patch_class 3 (both splits, exact rule only): sized and centred on a pose positive under SPEC §3 on the sensor depth (holes free, at most {:.0} % of the plates without a reading; a part of the mask drawn uniformly, then a pixel of it, then one of its positive angles), classed by exact geometry on the noise-free depth; its first pose is that pose (pose_kind 5), then the centred patches' further poses (pose_kind 4)", multigrasp::DEFAULT_HOLE_SHARE * 100.0),
        "centred_rule": "patch_class 3 (both splits, exact rule only): sized and centred on a pose drawn as the classifier's balanced accuracy draws them (half SPEC §3 positives, half negatives, half of those within 6 px of a graspable pixel); the first pose of the patch is that pose (pose_kind 2, 3 or 1), then 23 more at its centre and 8 within 6 px at uniform angles (pose_kind 4)",
        "background_rule": background_rule,
        "selection": opts.selection,
        "unlabelled_scenes": opts.unlabelled,
        "noise_free_pairs": if opts.noise_free_pairs { json!("patches_noise_free.npy [P, 224, 224]: each patch's depth channel cut with the same crop and normalisation from the noise-free depth (the sensor's depth channel where a scene has none)") } else { json!(null) },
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
    fn background_patches_follow_labels_inside_them_and_exact_ground_truth_elsewhere() {
        let params = crate::synth::SynthParams { width: 320, height: 240, ..Default::default() };
        let scene = crate::synth::render(4, &params);
        let gt = crate::ground_truth::Params { fx: scene.fx, ..Default::default() };
        let positive = scene.labels.iter().find(|l| l.class == LabelClass::Positive).expect("a positive label");
        let [cx, cy] = positive.rect.center();
        let o = positive.rect.grasp_orientation();
        let class = |x, y, t| background_class(&scene.clean_depth, &gt, &scene.labels, x, y, t);
        assert!(class(cx, cy, o), "inside a positive label, at its orientation");
        assert!(!class(cx, cy, o + std::f64::consts::FRAC_PI_2), "inside it, across");
        // Outside every label: exactly the ground truth within 2 px and 10°.
        let outside = |x: f64, y: f64| !scene.labels.iter().any(|l| l.rect.contains(x, y));
        let mut rng = Rng::new(5);
        let (mut seen_pos, mut seen_neg) = (0, 0);
        for _ in 0..3000 {
            let (x, y, t) = (rng.range(0.0, 319.0), rng.range(0.0, 239.0), rng.range(0.0, std::f64::consts::PI));
            if !outside(x, y) {
                continue;
            }
            let truth = graspable_near(&scene.clean_depth, &gt, x, y, t, 2.0, 10.0);
            assert_eq!(class(x, y, t), truth);
            if truth { seen_pos += 1 } else { seen_neg += 1 }
        }
        assert!(seen_neg > 0, "{seen_pos} positive, {seen_neg} negative");

        let images = SceneImages { depth: scene.depth.clone(), ir: Some(scene.ir.clone()) };
        let opts = Options { background: 5, max_poses: 40, rule: LabelRule::Spec5, ..Default::default() };
        let samples =
            background_samples(&images, &scene.clean_depth, &scene.labels, scene.fx, 1, &opts, &mut Rng::new(1));
        assert_eq!(samples.len(), 5);
        for s in &samples {
            assert!(s.origin == Origin::Background && !s.positive);
            assert_eq!(s.pixels.len(), 2 * INPUT_SIZE * INPUT_SIZE);
            assert_eq!(s.poses.len(), 40);
            let last = (INPUT_SIZE - 1) as f32;
            assert!(s.poses.iter().all(|&(u, v, t, _)| (0.0..=last).contains(&u)
                && (0.0..=last).contains(&v)
                && (0.0..std::f32::consts::PI).contains(&t)));
        }
        let again =
            background_samples(&images, &scene.clean_depth, &scene.labels, scene.fx, 1, &opts, &mut Rng::new(1));
        assert_eq!(again[0].poses, samples[0].poses, "seeded");
    }

    /// A small synthetic scene with its exact labels and its images as the store gives them.
    fn exact_scene() -> (crate::synth::SynthScene, ExactLabels, SceneImages) {
        let params = crate::synth::SynthParams { width: 320, height: 240, ..Default::default() };
        let scene = crate::synth::render(4, &params);
        let gt = crate::ground_truth::Params { fx: scene.fx, ..Default::default() };
        let exact = ExactLabels::new(&scene.clean_depth, &gt, Tolerance::default()).unwrap();
        let images = SceneImages { depth: scene.depth.clone(), ir: Some(scene.ir.clone()) };
        (scene, exact, images)
    }

    #[test]
    fn exact_rule_classes_every_pose_by_exact_geometry_with_hard_negatives() {
        let (scene, exact, images) = exact_scene();
        let opts = Options { max_poses: 40, background: 4, ..Default::default() };
        assert_eq!(opts.rule, LabelRule::Exact, "the default");
        let mut rng = Rng::new(2);
        let mut samples: Vec<Sample> =
            scene.labels.iter().flat_map(|l| label_samples(&images, scene.fx, 1, l, &opts, &mut rng)).collect();
        for s in &mut samples {
            exact_poses(s, &exact, opts.max_poses, &mut rng);
        }
        samples.extend(exact_background_samples(&images, &exact, scene.fx, 1, &opts, &mut rng));
        let mut seen = [0usize; 4];
        let (mut pos, mut neg) = (0, 0);
        for s in &samples {
            assert_eq!(s.poses.len(), opts.max_poses);
            assert_eq!(s.kinds.len(), s.poses.len());
            for (&(u, v, t, c), &kind) in s.poses.iter().zip(&s.kinds) {
                let (x, y) = s.crop.to_image(u as f64, v as f64);
                // The stored class is exact geometry's for the stored pose.
                assert_eq!(c == 1, exact.positive(x, y, t as f64), "kind {kind} at ({x}, {y}, {t})");
                seen[kind as usize] += 1;
                if c == 1 {
                    pos += 1
                } else {
                    neg += 1
                }
                if kind == PoseKind::Hard as u8 {
                    assert_eq!(c, 0);
                    assert!(exact.near_graspable(x, y, crate::exact::HARD_WITHIN_PX + 1.0), "({x}, {y})");
                }
            }
        }
        assert!(seen.iter().all(|&n| n > 0), "every kind drawn: {seen:?}");
        assert!(pos * 5 > pos + neg && neg * 5 > pos + neg, "{pos} positive, {neg} negative poses");
    }

    #[test]
    fn proposed_patches_centre_on_sensor_positives_classed_by_exact_geometry() {
        let (scene, exact, images) = exact_scene();
        let opts = Options { proposed: 30, ..Default::default() };
        let samples = proposed_samples(&images, &exact, scene.fx, 1, &opts, &mut Rng::new(5)).unwrap();
        assert_eq!(samples.len(), 30);
        let gt = crate::ground_truth::Params { fx: scene.fx, ..Default::default() };
        let mut classes = [0usize; 2];
        for s in &samples {
            assert_eq!(s.origin, Origin::Centred);
            let (u, v, t, c) = s.poses[0];
            assert_eq!(s.kinds[0], PoseKind::Proposed as u8);
            assert!(s.kinds[1..].iter().all(|&k| k == PoseKind::Centre as u8));
            let (x, y) = s.crop.to_image(u as f64, v as f64);
            let (px, py) = (x.round() as u32, y.round() as u32);
            // Positive on the sensor depth (the crop's centre is the pose's pixel) ...
            assert!(crate::ground_truth::pose_positive(&images.depth, &gt, px, py, t as f64), "({x}, {y}, {t})");
            // ... and classed by the noise-free depth.
            assert_eq!(c == 1, exact.positive(x, y, t as f64));
            classes[usize::from(c)] += 1;
        }
        // The sensor's errors make some of them false on this scene; most are right.
        assert!(classes[0] > 0 && classes[1] > classes[0], "{classes:?}");
        let again = proposed_samples(&images, &exact, scene.fx, 1, &opts, &mut Rng::new(5)).unwrap();
        assert!(again.iter().zip(&samples).all(|(a, b)| a.poses == b.poses), "seeded");
    }

    #[test]
    fn centred_patches_are_cut_as_classify_cuts_them_around_balanced_poses() {
        use patch::Channel;
        let (scene, exact, images) = exact_scene();
        let opts = Options { centred: 20, ..Default::default() };
        let samples = centred_samples(&images, &exact, scene.fx, 1, &opts, &mut Rng::new(3));
        assert!(samples.len() >= 16, "{} of 20 poses got a patch", samples.len());
        let shot = patch::Shot { depth: &images.depth, ir: images.ir.as_ref(), fx: scene.fx, gripper: opts.gripper };
        let (mut first_positive, mut at_centre) = (0, [0usize; 2]);
        for s in &samples {
            assert_eq!(s.origin, Origin::Centred);
            assert_eq!(s.kinds.len(), s.poses.len());
            let (u, v, _, c) = s.poses[0];
            let (x, y) = s.crop.to_image(u as f64, v as f64);
            // The crop and the pixels are those `/classify` gives the patch's first pose.
            let crop = shot.crop_at(x, y).unwrap();
            assert!((crop.cx - s.crop.cx).abs() < 1e-6 && (crop.cy - s.crop.cy).abs() < 1e-6);
            assert!((crop.side - s.crop.side).abs() < 1e-6);
            let served = shot.patch_as(&crop, &[Channel::Ir, Channel::Depth], opts.depth_norm).unwrap();
            assert!(served.iter().zip(&s.pixels).all(|(a, &b)| (a.round().clamp(0.0, 255.0) as u8) == b));
            first_positive += usize::from(c);
            for (i, (&(u, v, t, c), &kind)) in s.poses.iter().zip(&s.kinds).enumerate() {
                let (px, py) = s.crop.to_image(u as f64, v as f64);
                assert_eq!(c == 1, exact.positive(px, py, t as f64), "pose {i} at ({px}, {py}, {t})");
                assert!((px - x).hypot(py - y) <= crate::exact::HARD_WITHIN_PX + 1e-6);
                assert_eq!(kind == PoseKind::Centre as u8, i > 0);
                if i > 0 && (px - x).hypot(py - y) < 1e-6 {
                    at_centre[usize::from(c)] += 1;
                }
            }
        }
        // Half the patches are cut for a positive (a few may fall on a hole of the sensor depth).
        assert!((8..=10).contains(&first_positive), "{first_positive} positive first poses");
        // The further poses at the centre try other angles: both classes occur.
        assert!(at_centre[0] > 0 && at_centre[1] > 0, "{at_centre:?}");
    }

    #[test]
    fn a_selection_names_folders_their_subtrees_and_their_last_part() {
        assert!(Selection::names("links", "synth/links"));
        assert!(Selection::names("synth", "synth/links"));
        assert!(Selection::names("synth/links", "synth/links"));
        assert!(!Selection::names("link", "synth/links"));
        assert!(!Selection::names("links", "synth/linkset"));
        let lofo = Selection { folders: vec![], exclude: vec!["links".into()] };
        assert!(lofo.admits("synth/rings") && !lofo.admits("synth/links"));
        let only = Selection { folders: vec!["rings".into(), "fins".into()], exclude: vec![] };
        assert!(only.admits("synth/fins") && !only.admits("synth/links") && !only.admits("people"));
    }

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
