//! Grasp detection: grasps all over an image, ranked best first, non-overlapping, each with
//! what the network and the exact geometry say of it (SPEC §8–§9).
//!
//! Two methods:
//! - [`Method::Exact`] (the default, [`exact`]): candidates from the exact ground-truth
//!   processor run on the sensor depth (SPEC §3, with an explicit policy for missing readings),
//!   the most robust pose of each neighbourhood kept, each scored by the network on a patch
//!   sized and centred on it — the very score `/classify` gives — and ranked.
//! - [`Method::Thesis`] ([`thesis`]): SPEC §8 exactly — a grid of patches, the positive grid
//!   poses of each averaged and re-evaluated; its score is that of the grid patch.
//!
//! Whatever the method, every returned grasp is explained the same way ([`Grasp`]).

mod exact;
mod thesis;

use serde::{Deserialize, Serialize};

pub use exact::Ranking;
pub use thesis::{ANGLES, GRID_POSITIONS, MAX_STEP_PX, ParamError, Params, crops, grid_poses, patches, roi_centres};

use crate::classifier::{Model, TURN_COUNTS};
use crate::geometry::{GraspPose, angle_diff};
use crate::ground_truth::{self, GroundTruthError, Holes, PlateCheck};

/// What detection does with plate pixels that have no depth reading (SPEC §9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HolePolicy {
    /// Free space, as SPEC §3 has it for labels.
    Free,
    /// Blocking: a plate pixel without a reading blocks the plate.
    Unknown,
    /// Free, but a pose whose plates have more than this share (0 to 1) of their pixels without
    /// a reading is not proposed and not clear.
    Share(f64),
}

impl HolePolicy {
    /// The policy of a request's `holes` value: `free`, `unknown`, or a share from 0 to 1.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "free" => Some(Self::Free),
            "unknown" => Some(Self::Unknown),
            share => share.parse::<f64>().ok().filter(|v| (0.0..=1.0).contains(v)).map(Self::Share),
        }
    }

    /// What the exact processor counts a missing reading as under this policy.
    fn processor(self) -> Holes {
        match self {
            Self::Unknown => Holes::Unknown,
            Self::Free | Self::Share(_) => Holes::Free,
        }
    }

    /// Whether a pose with this share of plate pixels without a reading may be proposed.
    pub fn allows(self, holes: Option<f64>) -> bool {
        match self {
            Self::Share(max) => holes.is_some_and(|h| h <= max),
            Self::Free | Self::Unknown => true,
        }
    }
}
use crate::imaging::{DrawnGrasp, draw_grasps};
use crate::patch::{Shot, center_depth};
use crate::scoring::ScoringError;

/// How grasps are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Exact-geometry candidates on the sensor depth, ranked by the network ([`exact`]).
    #[default]
    Exact,
    /// SPEC §8 as the thesis does it.
    Thesis,
}

impl Method {
    /// The method of a request's `method` value.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "exact" => Some(Self::Exact),
            "thesis" => Some(Self::Thesis),
            _ => None,
        }
    }
}

/// The most grasps one request may ask for.
pub const MAX_TOP_K: usize = 1000;
/// Grasps answered unless told otherwise (the exact method; the thesis method answers all of
/// its grasps unless `top_k` is given).
pub const DEFAULT_TOP_K: usize = 20;
/// Two grasps closer than the NMS radius are kept both only if their angles differ by more
/// than this, in degrees.
pub const DEFAULT_NMS_DEG: f64 = 30.0;

/// The hole policy of detection unless told otherwise: at most 30 % of a plate's pixels without a
/// reading. Chosen by measurement (README, "Grasp detection"): on the real frame `input-0`
/// counting holes as free space put 7 of the 10 best grasps off the objects, onto plates over
/// dropouts, and counting them as blocking cost a quarter of the parts covered on synthetic
/// scenes; a bounded share keeps both (9 of 10 on objects, coverage 0.60).
pub const DEFAULT_HOLES: HolePolicy = HolePolicy::Share(DEFAULT_HOLE_SHARE);
/// The share of [`DEFAULT_HOLES`]: at most this much of a plate's pixels without a reading.
pub const DEFAULT_HOLE_SHARE: f64 = 0.3;

/// The exact method's edge margin unless told otherwise, in pixels: poses that stay positive
/// with their centre's depth taken as the farthest reading within this distance
/// (`ground_truth::pose_positive_within`) are taken before the rest. A stereo sensor spreads a
/// raised surface beyond its edge; a centre on the spread is on nothing. Chosen on synth's
/// matching sensor (its 54 evaluation worlds, Depth-IR): P@1 0.78 → 0.83 and P@10 0.55 → 0.58
/// at 2 px, 0.78 / 0.59 at 3 (docs/history.md, "An edge margin").
pub const DEFAULT_EDGE_MARGIN_PX: u32 = 2;
/// The widest edge margin a request may ask for, in pixels.
pub const MAX_EDGE_MARGIN_PX: u32 = 8;

/// The exact method's least part area unless told otherwise, in mm²: the graspable centres
/// of a part (a connected region of the processor's mask on the sensor depth) must cover this
/// much of the scene, measured at their depths, for its poses to be taken before those of
/// smaller parts. 25 mm² is a 5 × 5 mm square of centres, the position error a cell makes. A
/// region that small is most often sensor noise that happens to clear the plates
/// (docs/history.md, "Small parts last"): through pybullet's matcher and rules and synth's
/// matcher, the 10 best grasps of each scene were right 23–56 % of the time on regions under
/// 50 px, 62–94 % on regions of 50–200 px.
pub const DEFAULT_MIN_PART_AREA_MM2: f64 = 25.0;
/// The largest least part area a request may ask for, in mm².
pub const MAX_MIN_PART_AREA_MM2: f64 = 10_000.0;

/// What a detection request asks for. `None` takes the method's default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The method.
    pub method: Method,
    /// The thesis method's grid and threshold.
    pub params: Params,
    /// The least score a returned grasp has (default none). A request's `threshold` sets both
    /// this and the thesis method's, whose grasps reach it anyway.
    pub min_score: Option<f32>,
    /// At most this many grasps.
    pub top_k: Option<usize>,
    /// Non-maximum suppression radius in pixels; default the plate distance in pixels at the
    /// better grasp's depth.
    pub nms_px: Option<f64>,
    /// Angles further apart than this (degrees) are not suppressed.
    pub nms_deg: Option<f64>,
    /// What a missing depth reading under a plate counts as on the sensor depth
    /// ([`DEFAULT_HOLES`]).
    pub holes: HolePolicy,
    /// The principal point's x in pixels; default the image centre's.
    pub cx: Option<f64>,
    /// The principal point's y in pixels; default the image centre's.
    pub cy: Option<f64>,
    /// How the exact method ranks its candidates.
    pub ranking: Ranking,
    /// Test-time turns of the network's scores (`scoring::classify_turned`; default the
    /// model's). The thesis method scores its grid as SPEC §8 does, unturned.
    pub turns: Option<usize>,
    /// The exact method's edge margin in pixels ([`DEFAULT_EDGE_MARGIN_PX`]; 0 takes poses by
    /// robustness alone).
    pub edge_margin: u32,
    /// The exact method's least part area in mm² ([`DEFAULT_MIN_PART_AREA_MM2`]; 0 takes
    /// every part in the same rounds).
    pub min_part_area_mm2: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            method: Method::default(),
            params: Params::default(),
            min_score: None,
            top_k: None,
            nms_px: None,
            nms_deg: None,
            holes: DEFAULT_HOLES,
            cx: None,
            cy: None,
            ranking: Ranking::default(),
            turns: None,
            edge_margin: DEFAULT_EDGE_MARGIN_PX,
            min_part_area_mm2: DEFAULT_MIN_PART_AREA_MM2,
        }
    }
}

/// A detection option out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{detail}")]
pub struct OptionError {
    /// The request field at fault.
    pub field: &'static str,
    /// What is wrong with it.
    pub detail: String,
}

impl Options {
    /// Checks every option against an image of `width`×`height` pixels.
    pub fn validate(self, width: u32, height: u32) -> Result<Self, OptionError> {
        let bad = |field: &'static str, detail: String| Err(OptionError { field, detail });
        if let Some(k) = self.top_k
            && !(1..=MAX_TOP_K).contains(&k)
        {
            return bad("top_k", format!("top_k must be from 1 to {MAX_TOP_K}, got {k}"));
        }
        for (field, v) in [("nms_px", self.nms_px), ("nms_deg", self.nms_deg)] {
            if let Some(v) = v
                && (!v.is_finite() || v < 0.0)
            {
                return bad(field, format!("{field} must be a finite number ≥ 0, got {v}"));
            }
        }
        if let Some(s) = self.min_score
            && !(0.0..=1.0).contains(&s)
        {
            return bad("threshold", format!("threshold must be in [0, 1], got {s}"));
        }
        if self.edge_margin > MAX_EDGE_MARGIN_PX {
            return bad(
                "edge_margin",
                format!("edge_margin must be from 0 to {MAX_EDGE_MARGIN_PX} pixels, got {}", self.edge_margin),
            );
        }
        if !(self.min_part_area_mm2.is_finite() && (0.0..=MAX_MIN_PART_AREA_MM2).contains(&self.min_part_area_mm2)) {
            return bad(
                "min_part_area_mm2",
                format!(
                    "min_part_area_mm2 must be from 0 to {MAX_MIN_PART_AREA_MM2} mm², got {}",
                    self.min_part_area_mm2
                ),
            );
        }
        if let Some(t) = self.turns {
            if crate::classifier::turn_count(t as f64).is_none() {
                return bad("turns", format!("turns must be one of {TURN_COUNTS:?}, got {t}"));
            }
            if t > 1 && self.method == Method::Thesis {
                return bad(
                    "turns",
                    "the thesis method scores its grid unturned (SPEC §8); turns needs method exact".into(),
                );
            }
        }
        for (field, v, extent) in [("cx", self.cx, width), ("cy", self.cy, height)] {
            if let Some(v) = v
                && (!v.is_finite() || !(0.0..extent as f64).contains(&v))
            {
                return bad(field, format!("{field} must lie in the image, [0, {extent}), got {v}"));
            }
        }
        Ok(self)
    }
}

/// What the exact check says of a grasp on the sensor depth (SPEC §9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// `clear` if the pose is positive under SPEC §3 with the request's hole policy, else
    /// `blocked`.
    pub status: GeometryStatus,
    /// Share of the plate pixels without a reading (0 to 1); `null` where the centre has none.
    pub holes: Option<f64>,
}

/// See [`Geometry::status`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GeometryStatus {
    /// Both plates land on free space.
    Clear,
    /// A plate pixel is too high, outside the image, or (policy `unknown`) without a reading.
    Blocked,
}

impl From<PlateCheck> for Geometry {
    fn from(c: PlateCheck) -> Self {
        Self { status: if c.clear { GeometryStatus::Clear } else { GeometryStatus::Blocked }, holes: c.holes }
    }
}

/// One grasp, in image coordinates, with what explains it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Grasp {
    /// Centre x in pixels.
    pub x: f64,
    /// Centre y in pixels.
    pub y: f64,
    /// Closing-axis angle in radians, in [0, π).
    pub theta: f64,
    /// The network's success probability (exact method: what `/classify` answers for this pose;
    /// thesis method: the grid patch's).
    pub score: f32,
    /// Depth at the grasp centre in metres (what a robot descends to).
    pub depth_m: f64,
    /// Plate centre distance in pixels at that depth.
    pub width_px: f64,
    /// Plate centre distance in metres.
    pub width_m: f64,
    /// The exact check on the sensor depth.
    pub geometry: Geometry,
    /// The centre in the camera frame, metres: `X = (x − cx)·z/fx`, `Y = (y − cy)·z/fx`, `Z = z`.
    pub position_m: [f64; 3],
    /// The closing axis as a unit vector in the camera frame (the camera looks along +Z).
    pub closing_axis: [f64; 3],
}

/// What detection found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// The method that found them.
    pub method: Method,
    /// Grasps, best first.
    pub grasps: Vec<Grasp>,
    /// Patches evaluated by the network.
    pub patches: usize,
    /// Poses scored by the network, re-evaluations included.
    pub poses_evaluated: usize,
}

/// Why detection failed.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    /// Patches or the network failed.
    #[error(transparent)]
    Scoring(#[from] ScoringError),
    /// The exact check's parameters are invalid.
    #[error(transparent)]
    GroundTruth(#[from] GroundTruthError),
}

/// A pose found by a method, before it is explained.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Found {
    pose: GraspPose,
    score: f32,
    /// What the ranking orders by (higher is better).
    rank: f64,
}

/// Finds grasps on a shot.
pub fn run(model: &Model, shot: &Shot, opts: &Options) -> Result<Outcome, DetectError> {
    let gt = ground_truth::Params {
        gripper: shot.gripper,
        fx: shot.fx,
        holes: opts.holes.processor(),
        ..ground_truth::Params::default()
    };
    let (found, patches, poses_evaluated, top_k, nms) = match opts.method {
        Method::Thesis => {
            let t = thesis::run(model, shot, &opts.params)?;
            let found = t.poses.into_iter().map(|(pose, score)| Found { pose, score, rank: score as f64 }).collect();
            // SPEC §8 answers every grasp, unsuppressed, unless the request asks otherwise.
            let nms = (opts.nms_px.is_some() || opts.nms_deg.is_some()).then_some(());
            (found, t.patches, t.poses_evaluated, opts.top_k, nms)
        }
        Method::Exact => {
            let top_k = opts.top_k.unwrap_or(DEFAULT_TOP_K);
            let e = exact::run(model, shot, &gt, opts, top_k)?;
            (e.found, e.patches, e.patches, Some(top_k), Some(()))
        }
    };
    let mut found: Vec<Found> = found;
    found.sort_by(|a, b| b.rank.total_cmp(&a.rank));
    if nms.is_some() {
        found = suppress(found, shot, opts.nms_px, opts.nms_deg.unwrap_or(DEFAULT_NMS_DEG));
    }
    // After suppression, so that a bound only ever removes grasps from the unbounded answer.
    if let Some(min) = opts.min_score {
        found.retain(|f| f.score >= min);
    }
    if let Some(k) = top_k {
        found.truncate(k);
    }
    let grasps = found.iter().map(|f| explain(shot, &gt, opts, f.pose, f.score)).collect();
    Ok(Outcome { method: opts.method, grasps, patches, poses_evaluated })
}

/// The plate distance in pixels at the depth under `(x, y)`: the default NMS radius.
pub fn plate_px(shot: &Shot, x: f64, y: f64) -> f64 {
    center_depth(shot.depth, x, y).map_or(0.0, |z| shot.fx * shot.gripper.plate_distance / z)
}

/// Greedy non-maximum suppression: poses offered best first are kept unless a kept one lies
/// within its radius and their angles differ by at most `nms_deg`.
#[derive(Debug, Clone, Default)]
pub struct Suppressor {
    kept: Vec<(GraspPose, f64)>,
    nms_deg: f64,
}

impl Suppressor {
    /// Keeps poses unless within a kept one's radius and `nms_deg` degrees of it.
    pub fn new(nms_deg: f64) -> Self {
        Self { kept: Vec::new(), nms_deg }
    }

    /// Keeps `pose` with suppression radius `radius` (pixels) unless a kept pose suppresses it;
    /// says whether it was kept.
    pub fn admit(&mut self, pose: GraspPose, radius: f64) -> bool {
        let close = self.kept.iter().any(|(k, r)| {
            (k.x - pose.x).hypot(k.y - pose.y) < *r && angle_diff(k.theta, pose.theta).to_degrees() <= self.nms_deg
        });
        if !close {
            self.kept.push((pose, radius));
        }
        !close
    }
}

/// [`Suppressor`] over poses sorted best first, each radius `nms_px` or the plate distance in
/// pixels at the pose's depth.
fn suppress(sorted: Vec<Found>, shot: &Shot, nms_px: Option<f64>, nms_deg: f64) -> Vec<Found> {
    let mut nms = Suppressor::new(nms_deg);
    sorted
        .into_iter()
        .filter(|f| nms.admit(f.pose, nms_px.unwrap_or_else(|| plate_px(shot, f.pose.x, f.pose.y))))
        .collect()
}

/// A pose with everything a robot needs to trust and execute it.
fn explain(shot: &Shot, gt: &ground_truth::Params, opts: &Options, pose: GraspPose, score: f32) -> Grasp {
    let depth_m = center_depth(shot.depth, pose.x, pose.y).unwrap_or(0.0);
    let width_m = shot.gripper.plate_distance;
    let width_px = if depth_m > 0.0 { shot.fx * width_m / depth_m } else { 0.0 };
    let centre = image_centre(shot);
    let (cx, cy) = (opts.cx.unwrap_or(centre.0), opts.cy.unwrap_or(centre.1));
    let position_m = [(pose.x - cx) * depth_m / shot.fx, (pose.y - cy) * depth_m / shot.fx, depth_m];
    let mut check = ground_truth::check_pose(shot.depth, gt, pose.x, pose.y, pose.theta);
    check.clear &= opts.holes.allows(check.holes);
    let geometry = check.into();
    Grasp {
        x: pose.x,
        y: pose.y,
        theta: pose.theta,
        score,
        depth_m,
        width_px,
        width_m,
        geometry,
        position_m,
        closing_axis: [pose.theta.cos(), pose.theta.sin(), 0.0],
    }
}

/// The default principal point: the image centre, pixel centres at integers.
pub fn image_centre(shot: &Shot) -> (f64, f64) {
    ((shot.depth.width as f64 - 1.0) / 2.0, (shot.depth.height as f64 - 1.0) / 2.0)
}

/// The shot's IR (or, without IR, its depth) with the grasps drawn (thesis Fig. 3.19–3.21): each
/// a closing line as long as the stroke at its depth, with the plates as red bars.
pub fn draw(shot: &Shot, grasps: &[Grasp]) -> image::RgbImage {
    let depth = shot.depth;
    let gray = shot.ir.map(crate::imaging::IrImage::to_gray8).unwrap_or_else(|| depth.to_gray8());
    let drawn: Vec<DrawnGrasp> = grasps
        .iter()
        .map(|g| DrawnGrasp {
            x: g.x,
            y: g.y,
            theta: g.theta,
            length: shot.fx * shot.gripper.stroke / g.depth_m.max(1e-3),
            score: g.score,
        })
        .collect();
    draw_grasps(depth.width, depth.height, &gray, &drawn)
}
