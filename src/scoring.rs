//! Scores of grasp poses given in image pixels (SPEC §5–§6; what `POST /classify` answers).
//!
//! Each pose gets the patch sized by the depth at its centre and slid inside the image
//! (`patch`), is mapped into patch coordinates, and poses that share a patch share one trunk
//! run (`classifier`). Patches run in parallel on rayon's pool.

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::classifier::{ClassifierError, Model, PatchPose};
use crate::geometry::GraspPose;
use crate::patch::{Crop, PatchError, Shot};

/// Why poses could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum ScoringError {
    /// A patch could not be cut from the shot.
    #[error(transparent)]
    Patch(#[from] PatchError),
    /// The network failed.
    #[error(transparent)]
    Classifier(#[from] ClassifierError),
}

/// Poses on one patch from which [`classify`] runs their encoding and the joint part as two
/// halves side by side (`/classify` of 900 poses: the joint part 1.1 → 0.6 ms on two cores).
pub const SPLIT_POSES: usize = 256;

/// Image poses in the patch coordinates of `crop`, as the network takes them.
pub fn patch_poses<'a>(crop: &Crop, poses: impl IntoIterator<Item = &'a GraspPose>) -> Vec<PatchPose> {
    poses
        .into_iter()
        .map(|p| {
            let (u, v) = crop.to_patch(p.x, p.y);
            (u as f32, v as f32, p.theta as f32)
        })
        .collect()
}

/// The network input of `crop` for `model`.
pub fn patch_for(model: &Model, shot: &Shot, crop: &Crop) -> Result<Vec<f32>, PatchError> {
    shot.patch_as(crop, &model.channels, model.depth_norm)
}

/// Success probabilities of `poses` on `shot`, in the poses' order.
pub fn classify(model: &Model, shot: &Shot, poses: &[GraspPose]) -> Result<Vec<f32>, ScoringError> {
    // Group poses by their exact crop: the same centre (at any angles) gives the same patch.
    let mut groups: BTreeMap<[u64; 3], (Crop, Vec<usize>)> = BTreeMap::new();
    for (i, p) in poses.iter().enumerate() {
        let crop = shot.crop_at(p.x, p.y)?;
        let key = [crop.cx.to_bits(), crop.cy.to_bits(), crop.side.to_bits()];
        groups.entry(key).or_insert_with(|| (crop, Vec::new())).1.push(i);
    }
    let groups: Vec<(Crop, Vec<usize>)> = groups.into_values().collect();
    let results: Vec<Result<Vec<f32>, ScoringError>> = groups
        .par_iter()
        .map(|(crop, members)| {
            let local = patch_poses(crop, members.iter().map(|&i| &poses[i]));
            // Cutting the patch and running the trunk is independent of encoding the poses
            // (SPEC §6): on an idle second core they overlap, most of one patch's latency. Many
            // poses are encoded and scored in two halves, so the joint part, which needs the
            // trunk, also runs on both cores.
            let halves: Vec<&[PatchPose]> = if local.len() >= SPLIT_POSES && model.is_local() {
                let (a, b) = local.split_at(local.len() / 2);
                vec![a, b]
            } else {
                vec![&local[..]]
            };
            let (features, encoded) = rayon::join(
                || -> Result<_, ScoringError> { Ok(model.features(&patch_for(model, shot, crop)?)?) },
                || halves.par_iter().map(|h| model.encode(h)).collect::<Result<Vec<_>, _>>(),
            );
            let features = features?;
            let scores: Vec<Vec<f32>> =
                encoded?.par_iter().map(|e| model.score_encoded(&features, e)).collect::<Result<_, _>>()?;
            Ok(scores.concat())
        })
        .collect();
    let mut scores = vec![0.0f32; poses.len()];
    for ((_, members), result) in groups.iter().zip(results) {
        for (&i, s) in members.iter().zip(result?) {
            scores[i] = s;
        }
    }
    Ok(scores)
}
