//! Scores of grasp poses given in image pixels (SPEC §5–§6; what `POST /classify` answers).
//!
//! Each pose gets the patch sized by the depth at its centre and slid inside the image
//! (`patch`), is mapped into patch coordinates, and poses that share a patch share one trunk
//! run (`classifier`). Patches run in parallel on rayon's pool.

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::classifier::{ClassifierError, Model, PatchPose};
use crate::geometry::GraspPose;
use crate::patch::{Crop, INPUT_SIZE, PatchError, Shot};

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

/// `patch` (flat `[C, 224, 224]`) and its `poses` turned by `k` quarter turns, as training
/// turns them (`training/grasplab_train/model.py`, `rotate`: torch.rot90 on H, W): one turn
/// takes pixel `(x, y)` to `(y, 223 − x)` and a direction θ to θ − π/2 (mod π).
pub fn quarter_turn(patch: &[f32], poses: &[PatchPose], k: usize) -> (Vec<f32>, Vec<PatchPose>) {
    let n = INPUT_SIZE;
    let last = (n - 1) as f32;
    let k = k % 4;
    let mut out = vec![0.0f32; patch.len()];
    for (src, dst) in patch.chunks_exact(n * n).zip(out.chunks_exact_mut(n * n)) {
        for i in 0..n {
            let row = &mut dst[i * n..(i + 1) * n];
            for (j, o) in row.iter_mut().enumerate() {
                *o = match k {
                    0 => src[i * n + j],
                    1 => src[j * n + (n - 1 - i)],
                    2 => src[(n - 1 - i) * n + (n - 1 - j)],
                    _ => src[(n - 1 - j) * n + i],
                };
            }
        }
    }
    let turned = poses
        .iter()
        .map(|&(x, y, t)| {
            let (mut x, mut y, mut t) = (x, y, t);
            for _ in 0..k {
                (x, y) = (y, last - x);
                t -= std::f32::consts::FRAC_PI_2;
            }
            (x, y, t.rem_euclid(std::f32::consts::PI))
        })
        .collect();
    (out, turned)
}

/// The quarter turns a model with `turns` test-time turns scores each patch at: the patch
/// alone, it and its half turn, or all four.
fn turns_of(turns: usize) -> &'static [usize] {
    match turns {
        0 | 1 => &[0],
        2 | 3 => &[0, 2],
        _ => &[0, 1, 2, 3],
    }
}

/// Success probabilities of `poses` on `shot`, in the poses' order; with the model's test-time
/// turns ([`Model::turns`]) the mean over the patch's turns.
pub fn classify(model: &Model, shot: &Shot, poses: &[GraspPose]) -> Result<Vec<f32>, ScoringError> {
    classify_turned(model, shot, poses, model.turns)
}

/// [`classify`] at `turns` test-time turns (1, 2 or 4) instead of the model's.
pub fn classify_turned(
    model: &Model,
    shot: &Shot,
    poses: &[GraspPose],
    turns: usize,
) -> Result<Vec<f32>, ScoringError> {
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
            let turns = turns_of(turns);
            if turns.len() == 1 {
                return score_patch(model, || patch_for(model, shot, crop), &local);
            }
            let patch = patch_for(model, shot, crop)?;
            let each: Vec<Vec<f32>> = turns
                .par_iter()
                .map(|&k| {
                    let (p, q) = quarter_turn(&patch, &local, k);
                    score_patch(model, || Ok(p), &q)
                })
                .collect::<Result<_, _>>()?;
            let n = each.len() as f32;
            Ok((0..local.len()).map(|i| each.iter().map(|s| s[i]).sum::<f32>() / n).collect())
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

/// Scores of `local` (patch coordinates) on the patch `cut` gives. Cutting the patch and
/// running the trunk is independent of encoding the poses (SPEC §6): on an idle second core they
/// overlap, most of one patch's latency. Many poses are encoded and scored in two halves, so the
/// joint part, which needs the trunk, also runs on both cores.
fn score_patch(
    model: &Model,
    cut: impl FnOnce() -> Result<Vec<f32>, PatchError> + Send,
    local: &[PatchPose],
) -> Result<Vec<f32>, ScoringError> {
    let halves: Vec<&[PatchPose]> = if local.len() >= SPLIT_POSES && model.is_local() {
        let (a, b) = local.split_at(local.len() / 2);
        vec![a, b]
    } else {
        vec![local]
    };
    let (features, encoded) = rayon::join(
        || -> Result<_, ScoringError> { Ok(model.features(&cut()?)?) },
        || halves.par_iter().map(|h| model.encode(h)).collect::<Result<Vec<_>, _>>(),
    );
    let features = features?;
    let scores: Vec<Vec<f32>> =
        encoded?.par_iter().map(|e| model.score_encoded(&features, e)).collect::<Result<_, _>>()?;
    Ok(scores.concat())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_turn_moves_each_pixel_and_pose_together_and_four_are_none() {
        let n = INPUT_SIZE;
        // Two channels, each pixel its own value.
        let patch: Vec<f32> = (0..2 * n * n).map(|i| i as f32).collect();
        let poses = [(30.0, 50.0, 0.3), (200.0, 7.0, 3.0)];
        for k in 1..4 {
            let (p, q) = quarter_turn(&patch, &poses, k);
            for (&(x, y, t), &(x2, y2, t2)) in poses.iter().zip(&q) {
                for c in 0..2 {
                    // The pixel under the pose before the turn is the one under it after.
                    let before = patch[c * n * n + y as usize * n + x as usize];
                    let after = p[c * n * n + y2 as usize * n + x2 as usize];
                    assert_eq!(before, after, "turn {k}, pose ({x}, {y}), channel {c}");
                }
                let want = (t - k as f32 * std::f32::consts::FRAC_PI_2).rem_euclid(std::f32::consts::PI);
                assert!((t2 - want).abs() < 1e-5 && (0.0..std::f32::consts::PI).contains(&t2), "turn {k}: θ {t2}");
            }
            assert_ne!(p, patch, "turn {k} changed nothing");
        }
        // One turn: (x, y) → (y, 223 − x), as training's rotate.
        let (_, q) = quarter_turn(&patch, &poses, 1);
        assert_eq!((q[0].0, q[0].1), (50.0, 193.0));
        // Four single turns are the patch again.
        let (mut p, mut q) = (patch.clone(), poses.to_vec());
        for _ in 0..4 {
            (p, q) = quarter_turn(&p, &q, 1);
        }
        assert_eq!(p, patch);
        for (a, b) in q.iter().zip(&poses) {
            assert!((a.0 - b.0).abs() < 1e-4 && (a.1 - b.1).abs() < 1e-4 && (a.2 - b.2).abs() < 1e-4);
        }
        assert_eq!(turns_of(1), &[0]);
        assert_eq!(turns_of(2), &[0, 2]);
        assert_eq!(turns_of(4), &[0, 1, 2, 3]);
    }
}
