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
            let local: Vec<PatchPose> = members
                .iter()
                .map(|&i| {
                    let (u, v) = crop.to_patch(poses[i].x, poses[i].y);
                    (u as f32, v as f32, poses[i].theta as f32)
                })
                .collect();
            // Cutting the patch and running the trunk is independent of encoding the poses
            // (SPEC §6): on an idle second core they overlap, most of one patch's latency.
            let (features, encoded) = rayon::join(
                || -> Result<_, ScoringError> { Ok(model.features(&patch_for(model, shot, crop)?)?) },
                || model.encode(&local),
            );
            Ok(model.score_encoded(&features?, &encoded?)?)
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
