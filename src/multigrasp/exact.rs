//! The exact method: the ground-truth processor on the sensor depth proposes, the network ranks.
//!
//! 1. The processor (SPEC §3, with the request's hole policy) marks every positive pose of
//!    every pixel on the sensor depth: a grasp that cannot collide with what the camera sees.
//!    Under a bounded hole share, poses whose plates lack more readings than that are skipped
//!    where they would be taken (step 3).
//! 2. Each positive pose gets a robustness: how many of the pixels within
//!    [`ROBUST_RADIUS_PX`] are positive at an angle within [`ROBUST_DEG`] (the position and
//!    angle errors a robot and the sensor make), then how many of its own angles nearby are.
//!    Each pixel keeps its most robust angle.
//! 3. Poses are taken in rounds over the graspable parts (connected regions of the mask): each
//!    round the most robust pose left of every part, with non-maximum suppression, until a few
//!    times `top_k` are taken. First only poses that stay positive with the centre's depth
//!    taken as the farthest within the edge margin (`Options::edge_margin`), then the rest.
//!    Parts whose graspable centres cover less than `Options::min_part_area_mm2` come after all
//!    of those of larger parts, in the same two tiers: such specks are mostly sensor noise.
//!    The network scores each on a patch sized and centred on it — the score `/classify`
//!    gives (SPEC §9).
//! 4. They are ranked round by round ([`Ranking`] within a round), so the best grasps come from
//!    different parts; `mod.rs` suppresses, truncates and explains.

use serde::Serialize;

use super::{DEFAULT_NMS_DEG, DetectError, Found, HolePolicy, Options, Suppressor, plate_px};
use crate::classifier::Model;
use crate::geometry::GraspPose;
use crate::ground_truth::{self, GroundTruth};
use crate::patch::Shot;
use crate::scoring;

/// Pixels within this distance count towards a pose's robustness.
pub const ROBUST_RADIUS_PX: i64 = 2;
/// Angles within this many degrees count towards a pose's robustness.
pub const ROBUST_DEG: f64 = 10.0;
/// Candidates scored by the network per grasp asked for.
const CANDIDATES_PER_GRASP: usize = 3;

/// How the exact method orders its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Ranking {
    /// The network's score times the geometric robustness (0 to 1).
    #[default]
    Product,
    /// The network's score alone.
    Network,
    /// The geometric robustness alone (the network only reports its score).
    Geometry,
}

/// What the exact method found, unsorted.
pub(super) struct Exact {
    /// Candidates with their scores and ranks.
    pub found: Vec<Found>,
    /// Patches the network evaluated (one per candidate).
    pub patches: usize,
}

/// One candidate pose, its robustness in [0, 1], and the round it was taken in.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    pose: GraspPose,
    robustness: f64,
    round: usize,
}

/// Runs the method (module docs).
pub(super) fn run(
    model: &Model,
    shot: &Shot,
    gt: &ground_truth::Params,
    opts: &Options,
    top_k: usize,
) -> Result<Exact, DetectError> {
    let truth = ground_truth::compute(shot.depth, gt, true)?;
    let limit = top_k.saturating_mul(CANDIDATES_PER_GRASP);
    let candidates = candidates(&truth, shot, gt, opts, limit);
    let poses: Vec<GraspPose> = candidates.iter().map(|c| c.pose).collect();
    let scores = scoring::classify_turned(model, shot, &poses, opts.turns.unwrap_or(model.turns))?;
    let found = candidates
        .iter()
        .zip(&scores)
        .map(|(c, &score)| {
            let within = match opts.ranking {
                Ranking::Product => score as f64 * c.robustness,
                Ranking::Network => score as f64,
                Ranking::Geometry => c.robustness,
            };
            // Within a round by the ranking (in [0, 1]), rounds in order.
            let rank = within - c.round as f64;
            Found { pose: c.pose, score, rank }
        })
        .collect();
    Ok(Exact { found, patches: poses.len() })
}

/// The angle bits of every pixel as one `u128` (at most 128 angles; more are ignored, which
/// only makes a pose look less robust).
fn pixel_bits(truth: &GroundTruth) -> Vec<u128> {
    let Some(bits) = &truth.angle_bits else { return vec![0; truth.mask.len()] };
    let words = truth.words_per_pixel;
    bits.chunks(words)
        .map(|w| w.first().copied().unwrap_or(0) as u128 | (w.get(1).copied().unwrap_or(0) as u128) << 64)
        .collect()
}

/// `b` rotated by `d` steps on a circle of `n` angles (θ and θ + π are one grasp).
fn rotate(b: u128, d: i64, n: u32) -> u128 {
    let mask = if n >= 128 { u128::MAX } else { (1u128 << n) - 1 };
    let d = d.rem_euclid(n as i64) as u32;
    if d == 0 { b } else { ((b << d) | (b >> (n - d))) & mask }
}

/// Every angle within `k` steps of a set bit.
fn dilate(b: u128, k: i64, n: u32) -> u128 {
    (-k..=k).fold(0, |acc, d| acc | rotate(b, d, n))
}

/// The most robust positive pose of each graspable pixel, then the best of them with
/// non-maximum suppression, at most `limit`.
fn candidates(
    truth: &GroundTruth,
    shot: &Shot,
    gt: &ground_truth::Params,
    opts: &Options,
    limit: usize,
) -> Vec<Candidate> {
    let (w, h) = (truth.width as i64, truth.height as i64);
    let n = truth.angles.len().min(128) as u32;
    if n == 0 || limit == 0 {
        return Vec::new();
    }
    let step = truth.angles.get(1).copied().unwrap_or(std::f64::consts::PI);
    let k = (ROBUST_DEG.to_radians() / step).round() as i64;
    let bits = pixel_bits(truth);
    let near: Vec<u128> = bits.iter().map(|&b| if b == 0 { 0 } else { dilate(b, k, n) }).collect();
    let disc: Vec<(i64, i64)> = (-ROBUST_RADIUS_PX..=ROBUST_RADIUS_PX)
        .flat_map(|dy| (-ROBUST_RADIUS_PX..=ROBUST_RADIUS_PX).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| dx * dx + dy * dy <= ROBUST_RADIUS_PX * ROBUST_RADIUS_PX)
        .collect();
    let (disc_n, window_n) = (disc.len() as f64, (2 * k + 1).min(n as i64) as f64);
    let mut best: Vec<(f64, u16, usize, u32)> = Vec::new();
    for (i, &b) in bits.iter().enumerate() {
        if b == 0 {
            continue;
        }
        let (x, y) = (i as i64 % w, i as i64 / w);
        let mut top: Option<(f64, u32)> = None;
        for j in (0..n).filter(|&j| b >> j & 1 == 1) {
            let spatial = disc
                .iter()
                .filter(|&&(dx, dy)| {
                    let (qx, qy) = (x + dx, y + dy);
                    qx >= 0 && qy >= 0 && qx < w && qy < h && near[(qy * w + qx) as usize] >> j & 1 == 1
                })
                .count() as f64;
            let angular = (b & dilate(1u128 << j, k, n)).count_ones() as f64;
            let r = 0.5 * (spatial / disc_n + angular / window_n);
            if top.is_none_or(|(t, _)| r > t) {
                top = Some((r, j));
            }
        }
        if let Some((r, j)) = top {
            best.push((r, shot.depth.units[i], i, j));
        }
    }
    // Most robust first; ties to the nearer surface (the top of a pile), then raster order.
    best.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    // Each part's poses, best first; parts in the order of their best pose.
    let (label, parts) = ground_truth::regions(&truth.mask, w as usize);
    let mut by_part: Vec<Vec<(f64, usize, u32)>> = vec![Vec::new(); parts];
    let mut order: Vec<usize> = Vec::new();
    for (r, _, i, j) in best {
        let part = label[i] as usize;
        if by_part[part].is_empty() {
            order.push(part);
        }
        by_part[part].push((r, i, j));
    }
    // Each part's area: its graspable centres, each the scene area its pixel sees at its depth.
    let mut area = vec![0.0f64; parts];
    for (i, &l) in label.iter().enumerate() {
        if l != u32::MAX {
            let z = shot.depth.units[i] as f64 * shot.depth.scale;
            area[l as usize] += (z / shot.fx).powi(2) * 1e6;
        }
    }
    let small: Vec<bool> = area.iter().map(|&a| a < opts.min_part_area_mm2).collect();
    let mut nms = Suppressor::new(opts.nms_deg.unwrap_or(DEFAULT_NMS_DEG));
    let mut kept: Vec<Candidate> = Vec::new();
    let mut round = 0;
    // Two tiers: first the poses that stay positive with the centre's depth taken as the
    // farthest within the edge margin (off a stereo sensor's spread edges), then the rest, so
    // thin parts keep their grasps after the sure ones.
    let margin = opts.edge_margin;
    // The poses the first tier left for the margin alone. The second tier runs only once the
    // first has walked every pose, and reconsiders just these: the others were taken, fail the
    // hole share, or are suppressed by poses kept since (suppression only grows).
    let mut deferred: Vec<Vec<bool>> = by_part.iter().map(|p| vec![false; p.len()]).collect();
    // The larger parts' two tiers, then the small parts' (their sets of parts are disjoint).
    let tiers = (0..2).flat_map(|size| (0..1 + usize::from(margin > 0)).map(move |tier| (size == 1, tier)));
    for (smaller, tier) in tiers {
        let mut next = vec![0usize; parts];
        while kept.len() < limit {
            let mut took = false;
            for &part in order.iter().filter(|&&p| small[p] == smaller) {
                // The part's most robust pose that no kept pose suppresses.
                while let Some(&(r, i, j)) = by_part[part].get(next[part]) {
                    let at = next[part];
                    next[part] += 1;
                    if tier == 1 && !deferred[part][at] {
                        continue;
                    }
                    let pose = GraspPose::new((i as i64 % w) as f64, (i as i64 / w) as f64, truth.angles[j as usize]);
                    // The hole share and the margin are checked on the poses about to be taken
                    // only, in the first tier; the second's passed the share there.
                    if tier == 0 {
                        if let HolePolicy::Share(_) = opts.holes {
                            let holes = ground_truth::check_pose(shot.depth, gt, pose.x, pose.y, pose.theta).holes;
                            if !opts.holes.allows(holes) {
                                continue;
                            }
                        }
                        let (px, py) = (pose.x as u32, pose.y as u32);
                        if margin > 0 && !ground_truth::pose_positive_within(shot.depth, gt, px, py, pose.theta, margin)
                        {
                            deferred[part][at] = true;
                            continue;
                        }
                    }
                    if nms.admit(pose, opts.nms_px.unwrap_or_else(|| plate_px(shot, pose.x, pose.y))) {
                        kept.push(Candidate { pose, robustness: r, round });
                        took = true;
                        break;
                    }
                }
                if kept.len() >= limit {
                    break;
                }
            }
            if !took {
                break;
            }
            round += 1;
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_wraps_on_the_circle_of_angles() {
        assert_eq!(rotate(1, 1, 99), 2);
        assert_eq!(rotate(1, -1, 99), 1 << 98);
        assert_eq!(rotate(1 << 98, 1, 99), 1);
        assert_eq!(dilate(1, 2, 99), 0b111 | 1 << 98 | 1 << 97);
        assert_eq!(dilate(1 << 50, 0, 99), 1 << 50);
    }
}
