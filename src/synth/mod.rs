//! Synthetic bin scenes seen from above, with truthful labels: the built-in demo data and
//! the training data of the CNN (SPEC §1–§5).
//!
//! # What a scene is
//! A tote (orange/red, like a real one) seen straight down by a pinhole camera (`fx` pixels,
//! principal point at the image centre, SPEC §2): a flat floor 0.68–0.74 m away, walls
//! sloping up to a rim 0.12–0.16 m above the floor near the image border, a flat rim and,
//! where the image reaches past it, the table outside. On the floor lie chain-link-like
//! rectangular frames (the thesis's parts, Fig. 3.2) in its three postures — flat (a
//! rectangular ring), standing on a long side, standing on an end — plus a few plain
//! blocks, piled: each part rests on the highest thing under its footprint, so parts stack
//! and occlude each other. Every part is a set of metric boxes; each pixel's ray is cast
//! against them (so a box top at depth `Z` spans `fx·L/Z` pixels and boxes off-centre show
//! their sides). Frame dimensions: outer length 30–60 mm, width 18–35 mm, bar 5–9 mm,
//! thickness 12–25 mm, skewed toward thin bars and wide holes so that many flat links are
//! graspable across a bar; one or two lots (sizes) per bin, steel or painted.
//!
//! From that one geometry the module renders:
//! - `clean_depth`: the exact depth, quantised to units, with a reading everywhere;
//! - `depth`: a structured-light-like sensor: Gaussian noise growing with depth
//!   (σ ≈ 0.8 mm at the rim to 1.4 mm at the floor), a gentle low-frequency wobble, mixed
//!   ("flying") pixels at discontinuities, projector shadows (no reading) on the left side
//!   of raised edges, sparse dropouts (~0.5 %), dropouts on steep faces and a few blobs;
//! - `ir`: 8-bit intensity lit by an emitter at the camera (albedo × cos / z², dark parts,
//!   brighter bin, specular glints on steel, ambient occlusion, projector shadows,
//!   vignetting, speckle);
//! - `rgb`: the same scene in colour under a ceiling light (tote colour, steel-grey or
//!   painted parts, dirt texture, highlights, noise).
//!
//! # Worlds (domain randomisation)
//! The look above is one family of worlds, [`Family::Classic`] (the demo's, and the default of
//! [`SynthParams`]). The others ([`Family::ALL`]; `world`) are named after the parts in the
//! bin — chain links, open frames of other sizes, rods and bars, lying cylinders and upright
//! discs, washers and rings, standing fins, L-brackets, or all of them mixed — with blocks
//! too large to grasp among them, parts piled and touching, finishes from black rubber to
//! white plastic. Everything else is drawn per scene: the camera 0.4–1.0 m above the floor,
//! fx 380–650 (at 640 px wide), depth units of 1 mm or 0.1 mm, up to 6° of tilt (`camera`);
//! the bin's size, walls 3–15 cm high or none at all (a flat table), their slope, the rim,
//! its place and turn in view, the tote's colour and IR albedo; and an active-stereo sensor
//! (`stereo`, RealSense D400-like): noise σ_z = z²·σ_d/(fx·B), quantisation to the unit,
//! occlusion bands beside raised edges on the side away from the second imager, dropouts on
//! dark surfaces and steep faces, flying pixels at edges, speckle holes, and an IR image with
//! or without the projector's dots. A mix (`family: None`) draws the family from the seed.
//! Two families render only when named, so that the mix's seeds keep their scenes: `clutter`
//! (irregular parts heaped) and `leaning` (blocks, bars, plates and open boxes tilted as a heap
//! leaves them, `lean`: every other family's faces are upright or flat).
//!
//! # Labels (SPEC §4, §5)
//! Positives come from the ground-truth processor (SPEC §3) run on `clean_depth` with the
//! angle sets, at the gripper of [`SynthParams`]. Seeds are graspable pixels with the
//! longest run of positive angles, at least 15 px apart; θ is the circular mean of that run
//! (not of all positive angles: a pixel may be positive in a wide or split cone). From the
//! seed a rectangle grows along the jaw axis `v` (at most 1.2 plate widths) and along the
//! closing axis `u` while every pixel under it (centre within 0.4 px of it) is positive at θ
//! (the processor angles within one step of θ), trying `v`-first, `u`-first and alternating
//! growth and keeping the largest; the `v` edge is kept strictly the longest (≥ 4 px; `u`
//! ≥ 3 px), so the label's ground-truth orientation — perpendicular to its longest edge — is θ.
//! A rectangle is kept only if
//! - its centre is positive by [`ground_truth::pose_positive`] at θ, θ ± π/24 and θ ± π/12;
//! - at least 80 % of the training poses SPEC §5 derives from it (pixel under it × processor
//!   angle within ±π/12 of θ) are really positive. (With the default gripper, 15 mm between
//!   the plates' inner faces, a 5–9 mm bar admits a cone of roughly ±5–20° depending on
//!   where across it the centre lies, so ±π/12 cannot hold everywhere; in practice the kept
//!   labels score 0.8–1.0, about 0.93 on average.)
//!
//! Negatives — empty floor, walls/rim/table, flat part tops, just beside positives, part
//! edges the gripper cannot take — are 15–40 px rectangles at random angles that contain no
//! pixel of the graspable mask dilated by 2 px, so every pose inside them is negative; about
//! as many as positives (at least 8), the challenging kinds drawn twice as often, none
//! overlapping another. Every label is inside the image and passes [`labels::validate`].
//!
//! Everything is a pure function of the seed and the parameters: the generator draws from
//! its own PRNG ([`Xoshiro256`], SplitMix64-seeded xoshiro256**), one forked stream per
//! stage, so a seed renders the same scene in every version that keeps [`GENERATOR`].
//!
//! # Stages (one submodule each)
//! `layout` samples the classic tote and parts, `world` the randomised worlds (`tote`,
//! `parts`: their shapes; `camera`: the pinhole), `raster` casts the rays, `sensor` (classic)
//! and `stereo` (worlds) add the depth camera's noise, `shading` renders IR and RGB, and
//! `positives` and `negatives` draw the labels; `geom` and `noise` are shared helpers.

mod camera;
mod geom;
mod layout;
mod lean;
mod matcher;
mod negatives;
mod noise;
mod parts;
mod positives;
mod raster;
mod sensor;
mod shading;
mod sheet;
mod stereo;
mod tote;
mod world;

use std::path::Path;

use crate::gripper::Gripper;
use crate::ground_truth::{self, DEFAULT_ANGLE_STEP, Params as GtParams};
use crate::imaging::{self, DepthImage, IrImage};
use crate::labels::{self, Label};
use crate::rng::{Xoshiro256, splitmix64};

use camera::Camera;
use layout::{Layout, sample_layout};
pub use matcher::Sensor;
use negatives::negative_labels;
use positives::{AngleSets, POS_RULE, positive_labels};
use raster::{edge_map, raycast, to_units};
use sensor::sensor_depth;
use shading::{ambient_occlusion, reflectance, render_ir, render_rgb};
pub use sheet::contact_sheet;
pub use stereo::{Edges, Holes};
pub use world::Family;
use world::sample_world;

/// The generator's name and version, written into each scene's `.json`.
pub const GENERATOR: &str = "grasplab synth v2";

/// What to render (SPEC §1–§2 defaults: 640×480, `fx` 475, millimetre units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthParams {
    /// Image width in pixels (at least 64).
    pub width: u32,
    /// Image height in pixels (at least 64).
    pub height: u32,
    /// Focal length in pixels (SPEC §2, default 475).
    pub fx: f64,
    /// Metres per depth unit (SPEC §1, default 0.001).
    pub depth_scale: f64,
    /// The gripper the labels are computed for (SPEC §2).
    pub gripper: Gripper,
    /// Inclusive range of the number of parts placed in the bin (default `(8, 24)`).
    pub parts: (usize, usize),
    /// The world family to render; `None` draws one per scene from its seed, uniformly over
    /// [`Family::ALL`] (default [`Family::Classic`], the demo's look). `width`, `height`,
    /// `gripper` and `parts` apply to every family; `fx` and `depth_scale` only to the classic
    /// one — the others draw their camera and depth unit.
    pub family: Option<Family>,
    /// How the randomised worlds' missing readings are laid out (default
    /// [`Holes::Structured`]; the classic family keeps its own sensor model either way).
    pub holes: Holes,
    /// How the randomised worlds' depth edges look (default [`Edges::Window`], a block
    /// matcher's; the classic family keeps its own sensor model either way).
    pub edges: Edges,
    /// Which depth sensor the randomised worlds are seen through (default [`Sensor::Rules`];
    /// with [`Sensor::Matched`], `holes` and `edges` do not apply).
    pub sensor: Sensor,
}

impl Default for SynthParams {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: crate::camera::DEFAULT_FX,
            depth_scale: crate::camera::DEFAULT_DEPTH_SCALE,
            gripper: Gripper::default(),
            parts: (8, 24),
            family: Some(Family::Classic),
            holes: Holes::default(),
            edges: Edges::default(),
            sensor: Sensor::default(),
        }
    }
}

/// One rendered scene: images of one camera shot and its labels (SPEC §1, §4).
#[derive(Debug, Clone, PartialEq)]
pub struct SynthScene {
    /// Sensor-like depth in `depth_scale` units; `0` = no reading.
    pub depth: DepthImage,
    /// The exact depth in the same units, a reading at every pixel (for exact evaluation).
    pub clean_depth: DepthImage,
    /// 8-bit IR intensity (`bits: 8`).
    pub ir: IrImage,
    /// Colour image registered to the depth.
    pub rgb: image::RgbImage,
    /// Positive and negative labels, all inside the image and valid (SPEC §4).
    pub labels: Vec<Label>,
    /// Focal length in pixels used to render.
    pub fx: f64,
    /// Metres per depth unit.
    pub depth_scale: f64,
    /// The seed this scene was rendered from.
    pub seed: u64,
    /// The world family it belongs to.
    pub family: Family,
}

/// Renders the scene of `seed` (a pure function of `seed` and `params`; see the module docs).
///
/// Positive labels are computed from the noise-free depth by the ground-truth processor
/// (SPEC §3) with `params.gripper`, the scene's `fx` and the default angle step; negatives
/// avoid its graspable mask (SPEC §4–§5). Typically 8–20 positives and about as many negatives.
///
/// # Panics
/// If the image is smaller than 64×64, `fx` or `depth_scale` is not positive and finite,
/// or the gripper is invalid ([`Gripper::validate`]).
pub fn render(seed: u64, params: &SynthParams) -> SynthScene {
    assert!(params.width >= 64 && params.height >= 64, "synthetic scenes need at least 64×64 pixels");
    assert!(params.fx.is_finite() && params.fx > 0.0, "fx must be positive");
    assert!(params.depth_scale.is_finite() && params.depth_scale > 0.0, "depth_scale must be positive");
    match params.family.unwrap_or_else(|| drawn_family(seed)) {
        Family::Classic => render_classic(seed, params),
        family => render_world(seed, params, family),
    }
}

/// The family the mix renders for `seed` (its own hash of the seed, so that the classic
/// scenes of a mix are exactly the classic renderer's).
fn drawn_family(seed: u64) -> Family {
    let mut s = seed ^ 0x0066_616D_696C_7921; // "family!"
    Family::MIX[(splitmix64(&mut s) % Family::MIX.len() as u64) as usize]
}

/// The classic look: one tote, chain links, a structured-light sensor (the module docs).
fn render_classic(seed: u64, params: &SynthParams) -> SynthScene {
    let mut root = Xoshiro256::new(seed ^ 0x6772_6173_706C_6162); // "grasplab"
    let mut layout_rng = root.fork();
    let mut depth_rng = root.fork();
    let mut ir_rng = root.fork();
    let mut rgb_rng = root.fork();
    let mut label_rng = root.fork();

    let layout = sample_layout(&mut layout_rng, params);
    let camera = Camera::straight(params);
    let raster = raycast(&layout, &camera);
    let (w, h) = (params.width, params.height);
    let scale = params.depth_scale;
    let clean_depth = DepthImage::new(w, h, raster.z.iter().map(|&z| to_units(z, scale)).collect(), scale);
    let (units, shadow) = sensor_depth(&raster, params, &mut depth_rng);
    let depth = DepthImage::new(w, h, units, scale);
    let ao = ambient_occlusion(&raster);
    let ir = render_ir(&layout, &raster, &shadow, &ao, &mut ir_rng);
    let rgb = render_rgb(&layout, &raster, &ao, &mut rgb_rng);
    let labels = draw_labels(&raster, &clean_depth, params.gripper, params.fx, &mut label_rng);
    SynthScene { depth, clean_depth, ir, rgb, labels, fx: params.fx, depth_scale: scale, seed, family: Family::Classic }
}

/// A randomised world of `family` (module `world`): its own camera, bin, materials and an
/// active-stereo sensor.
fn render_world(seed: u64, params: &SynthParams, family: Family) -> SynthScene {
    let mut root = Xoshiro256::new(seed ^ 0x776F_726C_6473_2121 ^ family as u64); // "worlds!!"
    let mut layout_rng = root.fork();
    let mut depth_rng = root.fork();
    let mut ir_rng = root.fork();
    let mut rgb_rng = root.fork();
    let mut label_rng = root.fork();
    // Forked last, so that the streams above (and what they render) stay those of `Holes::Speckle`.
    let mut holes_rng = root.fork();
    // And this after it, so that `Edges::Sharp` renders those scenes unchanged.
    let mut edges_rng = root.fork();
    // And the matching sensor's after that, so that `Sensor::Rules` renders them unchanged too.
    let mut match_rng = root.fork();
    // And `Sensor::Both`'s coin its own, so that its matched scenes are `Sensor::Matched`'s.
    let mut coin_rng = root.fork();

    let world = sample_world(&mut layout_rng, params, family);
    let raster = raycast(&world.layout, &world.camera);
    let (w, h) = (params.width, params.height);
    let scale = world.depth_scale;
    let clean_depth = DepthImage::new(w, h, raster.z.iter().map(|&z| to_units(z, scale)).collect(), scale);
    let albedo = albedo(&world.layout, &raster);
    let ao = ambient_occlusion(&raster);
    let matched = match params.sensor {
        Sensor::Rules => false,
        Sensor::Matched => true,
        Sensor::Both => coin_rng.chance(0.5),
    };
    let (units, ir) = if matched {
        let m = matcher::Matcher::sample(&mut match_rng);
        let grey = reflectance(&world.layout, &raster, &ao);
        let s = &world.sensor;
        let (units, ir) = m.depth(&raster, &grey, world.camera.fx, s.baseline, s.side, scale, &mut match_rng);
        // The IR image is the one the depth was matched from, as a stereo camera's IR stream is.
        (units, IrImage { width: w, height: h, data: ir, bits: 8 })
    } else {
        let (mut units, shadow) = world.sensor.depth(&raster, &world.camera, &albedo, scale, &mut depth_rng);
        if params.edges == Edges::Window {
            stereo::WindowEdges::sample(&mut edges_rng).apply(&raster, &albedo, scale, &mut units);
        }
        if params.holes == Holes::Structured {
            stereo::StructuredHoles::sample(&mut holes_rng, raster.w, raster.h).apply(&raster, &albedo, &mut units);
        }
        let mut ir = render_ir(&world.layout, &raster, &shadow, &ao, &mut ir_rng);
        world.sensor.add_dots(&mut ir, &raster, &albedo, &mut ir_rng);
        (units, ir)
    };
    let depth = DepthImage::new(w, h, units, scale);
    let rgb = render_rgb(&world.layout, &raster, &ao, &mut rgb_rng);
    let fx = world.camera.fx;
    let labels = draw_labels(&raster, &clean_depth, params.gripper, fx, &mut label_rng);
    SynthScene { depth, clean_depth, ir, rgb, labels, fx, depth_scale: scale, seed, family }
}

/// Each pixel's IR albedo (what the sensor's dropouts and the dots depend on).
fn albedo(layout: &Layout, r: &raster::Raster) -> Vec<f64> {
    r.surf.iter().map(|&s| layout.material(s).ir).collect()
}

/// The labels of a rendered scene: positives from the ground truth of the noise-free depth,
/// then negatives clear of its graspable mask (the module docs).
fn draw_labels(
    raster: &raster::Raster,
    clean_depth: &DepthImage,
    gripper: Gripper,
    fx: f64,
    rng: &mut Xoshiro256,
) -> Vec<Label> {
    let (w, h) = (clean_depth.width, clean_depth.height);
    let gtp = GtParams { gripper, fx, angle_step: DEFAULT_ANGLE_STEP, ..Default::default() };
    let gt = ground_truth::compute(clean_depth, &gtp, true).expect("valid ground-truth parameters");
    let sets =
        AngleSets { gt: &gt, bits: gt.angle_bits.as_deref().expect("computed with angles"), w: w as i64, h: h as i64 };
    let target = rng.int(8, 20);
    let mut labels = positive_labels(&sets, clean_depth, &gtp, rng, target, POS_RULE);
    let edges = edge_map(raster);
    let n_neg = (labels.len() + rng.int(0, 2)).clamp(8, 22);
    let negatives = negative_labels(raster, &gt, &edges, &labels, rng, n_neg);
    labels.extend(negatives);
    labels
}

/// The seed of scene `index` (0-based) of a [`generate`] run with `seed`.
pub fn scene_seed(seed: u64, index: usize) -> u64 {
    let mut s = seed ^ (index as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
    splitmix64(&mut s)
}

fn io_err(e: imaging::ImagingError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Writes a scene into `dir` as `{name}.depth.png` (16-bit units), `{name}.depth-clean.png`,
/// `{name}.ir.png` (8-bit grey), `{name}.rgb.png`, `{name}.labels.json` (the thesis's JSON,
/// SPEC §4) and `{name}.json` (`depth_scale`, `fx`, `seed`, `generator`).
pub fn write_scene(dir: &Path, name: &str, scene: &SynthScene) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join(format!("{name}.depth.png")), scene.depth.to_png16().map_err(io_err)?)?;
    std::fs::write(dir.join(format!("{name}.depth-clean.png")), scene.clean_depth.to_png16().map_err(io_err)?)?;
    let ir = imaging::png_gray8(scene.ir.width, scene.ir.height, scene.ir.to_gray8()).map_err(io_err)?;
    std::fs::write(dir.join(format!("{name}.ir.png")), ir)?;
    std::fs::write(dir.join(format!("{name}.rgb.png")), imaging::png_rgb8(scene.rgb.clone()).map_err(io_err)?)?;
    std::fs::write(dir.join(format!("{name}.labels.json")), labels::to_thesis_json(&scene.labels))?;
    let meta = serde_json::json!({
        "depth_scale": scene.depth_scale,
        "fx": scene.fx,
        "seed": scene.seed,
        "generator": GENERATOR,
        "family": scene.family.name(),
    });
    std::fs::write(dir.join(format!("{name}.json")), serde_json::to_string_pretty(&meta)?)?;
    Ok(())
}

/// Renders and writes `scenes` scenes named `scene-0001`, `scene-0002`, …; scene `i`
/// (0-based) uses [`scene_seed`]`(seed, i)`. Returns the names in order.
/// `on_scene` sees each scene once it is written (e.g. to report progress).
pub fn generate(
    dir: &Path,
    scenes: usize,
    seed: u64,
    params: &SynthParams,
    mut on_scene: impl FnMut(&str, &SynthScene),
) -> std::io::Result<Vec<String>> {
    let mut names = Vec::with_capacity(scenes);
    for i in 0..scenes {
        let name = format!("scene-{:04}", i + 1);
        let scene = render(scene_seed(seed, i), params);
        write_scene(dir, &name, &scene)?;
        on_scene(&name, &scene);
        names.push(name);
    }
    Ok(names)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::geom::rect_pixels;
    use super::positives::label_truth;
    use super::*;
    use crate::geometry::angle_diff;
    use crate::labels::LabelClass;

    fn small() -> SynthParams {
        SynthParams { width: 320, height: 240, parts: (6, 12), ..SynthParams::default() }
    }

    #[test]
    fn scenes_are_deterministic_and_labels_truthful() {
        let p = small();
        let s = render(42, &p);
        assert_eq!(s, render(42, &p), "same seed, same scene");
        assert_ne!(s.depth, render(43, &p).depth);
        check_scene(&s, &p, true);
    }

    fn check_scene(s: &SynthScene, p: &SynthParams, need_positives: bool) {
        let (w, h) = (p.width, p.height);
        for (name, (iw, ih)) in [
            ("depth", (s.depth.width, s.depth.height)),
            ("clean", (s.clean_depth.width, s.clean_depth.height)),
            ("ir", (s.ir.width, s.ir.height)),
            ("rgb", s.rgb.dimensions()),
        ] {
            assert_eq!((iw, ih), (w, h), "{name} size");
        }
        assert_eq!(s.ir.bits, 8);
        let missing = s.depth.units.iter().filter(|&&u| u == 0).count();
        // The worlds' sensor may lose much of a black tote; the classic one loses little.
        let most = if s.family == Family::Classic { w * h / 8 } else { w * h / 2 };
        assert!(missing > 0 && missing < most as usize, "{}: missing readings {missing}", s.family);
        assert!(s.clean_depth.units.iter().all(|&u| u != 0));

        let gtp = GtParams { gripper: p.gripper, fx: s.fx, angle_step: DEFAULT_ANGLE_STEP, ..Default::default() };
        let gt = ground_truth::compute(&s.clean_depth, &gtp, true).unwrap();
        let pos: Vec<&Label> = s.labels.iter().filter(|l| l.class == LabelClass::Positive).collect();
        let neg: Vec<&Label> = s.labels.iter().filter(|l| l.class == LabelClass::Negative).collect();
        assert!(
            !neg.is_empty() && (!need_positives || !pos.is_empty()),
            "{} positives, {} negatives",
            pos.len(),
            neg.len()
        );
        for l in &s.labels {
            labels::validate(l.class, l.rect.points, w, h).unwrap();
        }
        for l in &pos {
            let c = l.rect.center();
            let (x, y) = (c[0].round() as u32, c[1].round() as u32);
            let o = l.rect.grasp_orientation();
            for k in -2..=2 {
                let t = o + k as f64 * PI / 24.0;
                assert!(ground_truth::pose_positive(&s.clean_depth, &gtp, x, y, t), "label {l:?} at {t}");
            }
            let sets = AngleSets { gt: &gt, bits: gt.angle_bits.as_deref().unwrap(), w: w as i64, h: h as i64 };
            assert!(label_truth(&sets, &l.rect, o) >= POS_RULE.min_truth, "{l:?}");
            // The grasp direction is perpendicular to the strictly longest edge.
            assert!((l.rect.width() - l.rect.height()).abs() >= 0.99);
            // Every pixel inside is positive at the label's orientation.
            for (px, py) in rect_pixels(&l.rect, 0.0, w, h) {
                let angles = gt.positive_angles(px, py);
                assert!(angles.iter().any(|&a| angle_diff(a, o) <= PI / 12.0), "({px},{py}) in {l:?}");
            }
        }
        for l in &neg {
            for (px, py) in rect_pixels(&l.rect, 0.5, w, h) {
                assert!(!gt.mask[(py * w + px) as usize], "graspable ({px},{py}) in negative {l:?}");
            }
        }
    }

    #[test]
    fn full_size_scene_and_files() {
        let p = SynthParams::default();
        let s = render(7, &p);
        check_scene(&s, &p, true);
        let dir = tempfile::tempdir().unwrap();
        let names = generate(dir.path(), 2, 5, &small(), |_, _| {}).unwrap();
        assert_eq!(names, vec!["scene-0001", "scene-0002"]);
        for suffix in ["depth.png", "depth-clean.png", "ir.png", "rgb.png", "labels.json", "json"] {
            assert!(dir.path().join(format!("scene-0001.{suffix}")).is_file(), "{suffix}");
        }
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("scene-0002.json")).unwrap()).unwrap();
        assert_eq!(meta["seed"], scene_seed(5, 1));
        assert_eq!(meta["generator"], GENERATOR);
        let bytes = std::fs::read(dir.path().join("scene-0001.depth.png")).unwrap();
        let d = imaging::decode_depth(&bytes, 0.001, imaging::Limits::default()).unwrap();
        assert_eq!(d, render(scene_seed(5, 0), &small()).depth);
        let text = std::fs::read_to_string(dir.path().join("scene-0001.labels.json")).unwrap();
        assert!(!labels::from_thesis_json(&text).unwrap().is_empty());
    }

    #[test]
    fn odd_parameters_do_not_panic() {
        let tiny = SynthParams { width: 64, height: 64, ..SynthParams::default() };
        let s = render(1, &tiny);
        assert_eq!(s.depth.units.len(), 64 * 64);
        let empty = SynthParams { parts: (0, 0), depth_scale: 0.0001, ..small() };
        let s = render(2, &empty);
        assert!(s.labels.iter().all(|l| l.class == LabelClass::Negative) && !s.labels.is_empty());
        assert!(s.clean_depth.units.iter().all(|&u| u > 5000), "0.1 mm units");
    }

    #[test]
    fn every_family_renders_deterministically_with_truthful_labels() {
        for family in Family::ALL {
            let p = SynthParams { family: Some(family), ..small() };
            let s = render(11, &p);
            assert_eq!(s.family, family);
            assert_eq!(s, render(11, &p), "{family}: same seed, same scene");
            assert_ne!(s.depth, render(12, &p).depth, "{family}");
            check_scene(&s, &p, false);
        }
        // The worlds draw their own camera and depth unit.
        let cams: std::collections::BTreeSet<_> = (0..12)
            .map(|seed| render(seed, &SynthParams { family: Some(Family::Rods), ..small() }))
            .map(|s| (s.fx.round() as i64, (s.depth_scale * 1e4).round() as i64))
            .collect();
        assert!(cams.len() >= 6 && cams.iter().any(|c| c.1 == 1) && cams.iter().any(|c| c.1 == 10), "{cams:?}");
    }

    #[test]
    fn structured_holes_only_take_readings_away_from_the_speckle_scene() {
        let mut more = 0;
        for (seed, family) in [(3, Family::Links), (4, Family::Cylinders), (5, Family::Mixed)] {
            let speckle = render(seed, &SynthParams { family: Some(family), holes: Holes::Speckle, ..small() });
            let structured = render(seed, &SynthParams { family: Some(family), holes: Holes::Structured, ..small() });
            // The same world, labels and noise; only readings lost.
            assert_eq!(speckle.clean_depth, structured.clean_depth);
            assert_eq!((&speckle.ir, &speckle.labels), (&structured.ir, &structured.labels));
            for (a, b) in speckle.depth.units.iter().zip(&structured.depth.units) {
                assert!(*b == *a || *b == 0, "{family}: {a} became {b}");
            }
            let missing = |s: &SynthScene| s.depth.units.iter().filter(|&&u| u == 0).count();
            more += missing(&structured) - missing(&speckle);
        }
        assert!(more > 0);
        // The classic family keeps its own sensor model.
        let classic = |holes| render(6, &SynthParams { holes, ..small() });
        assert_eq!(classic(Holes::Speckle), classic(Holes::Structured));
    }

    #[test]
    fn window_edges_move_readings_only_beside_depth_steps() {
        let mut moved = 0;
        for (seed, family) in [(3, Family::Links), (4, Family::Fins), (5, Family::Mixed)] {
            let p = |edges| SynthParams { family: Some(family), edges, ..small() };
            let (sharp, window) = (render(seed, &p(Edges::Sharp)), render(seed, &p(Edges::Window)));
            assert_eq!(
                (&sharp.clean_depth, &sharp.ir, &sharp.labels),
                (&window.clean_depth, &window.ir, &window.labels)
            );
            let (w, h) = (sharp.depth.width as usize, sharp.depth.height as usize);
            let clean = &sharp.clean_depth.units;
            let step_within = |i: usize, r: usize| {
                let (x, y) = (i % w, i / w);
                let z = clean[i] as f64 * sharp.depth_scale;
                (y.saturating_sub(r)..(y + r + 1).min(h)).any(|yo| {
                    (x.saturating_sub(r)..(x + r + 1).min(w))
                        .any(|xo| (clean[yo * w + xo] as f64 * sharp.depth_scale - z).abs() > 0.006)
                })
            };
            for (i, (a, b)) in sharp.depth.units.iter().zip(&window.depth.units).enumerate() {
                if a != b {
                    assert!(*a != 0 && *b != 0, "{family}: holes stay holes");
                    assert!(step_within(i, 4), "{family}: pixel {i} moved far from any depth step");
                    moved += 1;
                }
            }
        }
        assert!(moved > 100, "{moved}");
    }

    #[test]
    fn the_matching_sensor_changes_only_depth_and_ir_and_reads_most_of_a_scene() {
        for (seed, family) in [(6, Family::Rods), (7, Family::Brackets)] {
            let p = |sensor| SynthParams { family: Some(family), sensor, ..small() };
            let (rules, matched) = (render(seed, &p(Sensor::Rules)), render(seed, &p(Sensor::Matched)));
            assert_eq!(matched, render(seed, &p(Sensor::Matched)), "{family}: deterministic");
            assert_eq!((&rules.clean_depth, &rules.labels), (&matched.clean_depth, &matched.labels));
            assert_ne!((&rules.depth, &rules.ir), (&matched.depth, &matched.ir));
            // It reads most pixels, most of them within 3 % of the truth (at 320 px wide, fx·B
            // is 7–30 px), and loses some.
            let (units, clean) = (&matched.depth.units, &matched.clean_depth.units);
            let read = units.iter().filter(|&&u| u != 0).count() as f64 / units.len() as f64;
            let close = units.iter().zip(clean).filter(|&(&u, &c)| u != 0 && u.abs_diff(c) as f64 <= 0.03 * c as f64);
            let close = close.count() as f64 / units.len() as f64;
            assert!(read > 0.6 && read < 0.999, "{family}: read {read}");
            assert!(close > 0.9 * read, "{family}: close {close} of read {read}");
        }
        // `Both` is one or the other per scene.
        let both = SynthParams { family: Some(Family::Rods), sensor: Sensor::Both, ..small() };
        let kinds: std::collections::BTreeSet<bool> = (0..8)
            .map(|s| {
                let d = render(s, &both).depth;
                assert!(
                    [Sensor::Rules, Sensor::Matched]
                        .iter()
                        .any(|&sensor| render(s, &SynthParams { sensor, ..both }).depth == d)
                );
                d == render(s, &SynthParams { sensor: Sensor::Matched, ..both }).depth
            })
            .collect();
        assert_eq!(kinds.len(), 2, "8 scenes of `both` draw both sensors");
    }

    #[test]
    fn the_mix_draws_every_family_and_its_classic_scenes_are_the_classic_renderer() {
        let p = SynthParams { family: None, ..small() };
        let drawn: std::collections::BTreeSet<_> = (0..200).map(drawn_family).collect();
        assert_eq!(drawn.len(), Family::MIX.len());
        assert!(!drawn.contains(&Family::Clutter), "clutter only when named");
        assert!(!drawn.contains(&Family::Leaning), "leaning only when named");
        let seed = (0..).find(|&s| drawn_family(s) == Family::Classic).unwrap();
        assert_eq!(render(seed, &p), render(seed, &SynthParams { family: Some(Family::Classic), ..p }));
        for f in Family::ALL {
            assert_eq!(Family::from_name(f.name()), Some(f));
        }
    }

    /// The label invariants over many seeds (slow: run with `--ignored`).
    #[test]
    #[ignore]
    fn many_seeds_hold_the_invariants() {
        let mut counts = Vec::new();
        let worlds = SynthParams { family: None, ..SynthParams::default() };
        for (p, seeds) in [(small(), 100..130u64), (SynthParams::default(), 200..210), (worlds, 300..340)] {
            for seed in seeds {
                let s = render(seed, &p);
                check_scene(&s, &p, false);
                let pos = s.labels.iter().filter(|l| l.class == LabelClass::Positive).count();
                counts.push((p.width, pos, s.labels.len() - pos));
            }
        }
        eprintln!("(width, positives, negatives): {counts:?}");
    }
}
