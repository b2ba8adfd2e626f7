//! grasplab: label grasps on IR-depth images, turn labels into training data, and answer robot
//! cells with grasp scores, after "Robotic Grasp Pose Classification over IR-Depth Images Using
//! CNNs" (Bonn 2017). "SPEC §N" in the code cites section N of `docs/spec.md`, the contract the
//! code implements; `docs/architecture.md` draws the same layout at more length.
//!
//! # Layout
//!
//! Lower modules never import higher ones; no two modules import each other.
//!
//! - [`geometry`]: grasp poses, rotated rectangles, angles mod π, the circular mean.
//! - [`camera`], [`gripper`]: focal length, depth units, projection; the plate sizes (SPEC §2).
//! - [`rng`]: the seeded random generators everything reproducible draws from.
//! - [`imaging`]: decoding and encoding PNG/NPY, depth and IR images, overlays, drawn grasps.
//! - [`labels`]: labelled rectangles and their file formats (SPEC §4).
//! - [`ground_truth`]: the exact ground-truth processor and "graspable near" (SPEC §3).
//! - [`exact`]: exact-geometry pose classes on a noise-free depth: training labels, evaluation poses.
//! - [`patch`], [`poses`]: patch size, margins, cropper, the one crop-and-resize; pose grids (SPEC §5).
//! - [`synth`]: synthetic bin scenes of many world families (cameras, bins, parts, sensors), with
//!   their noise-free depth and exact labels.
//! - [`store`]: SQLite: migrations, scenes, images (decoded here, once), versioned labels.
//! - [`ingest`], [`import`]: turning uploads and folders into stored scenes; their ground truth.
//! - [`demo`]: the synthetic scenes a new server is seeded with.
//! - [`classifier`]: ONNX models through tract — tensors in, scores out (SPEC §6).
//! - [`scoring`]: scores of poses given in image pixels: patches cut, then the classifier.
//! - [`multigrasp`]: grasps all over an image (SPEC §8).
//! - [`dataset`]: the training-data export (SPEC §5).
//! - [`evaluate`]: the thesis's tables and multigrasp's quality (SPEC §7, §9).
//! - [`progress`]: the progress bar long commands draw on stderr.
//! - [`web`]: router, state, auth, metrics, problem+json, the annotator page, the Open Inference
//!   Protocol v2 (`web::oip`) and the remote network backend (`web::backend`).
//! - `cli` (in the binary's crate root, `src/cli/`): argument parsing and wiring, one file per
//!   command group.
//!
//! # Data flow
//!
//! ```text
//! upload ─► imaging ─► ingest ─► store ─► ground_truth (bounded queue) ─► store
//! annotator ◄─► web ◄─► store (labels, versioned)
//! store ─► patch + poses ─► dataset ─► training/ (PyTorch) ─► models/*.onnx + card
//! robot POST ─► web ─► imaging ─► scoring / multigrasp ─► patch ─► classifier ─► JSON / PNG
//! ```

pub mod camera;
pub mod classifier;
pub mod dataset;
pub mod demo;
pub mod evaluate;
pub mod exact;
pub mod geometry;
pub mod gripper;
pub mod ground_truth;
pub mod imaging;
pub mod import;
pub mod ingest;
pub mod labels;
pub mod multigrasp;
pub mod patch;
pub mod poses;
pub mod progress;
pub mod rng;
pub mod scoring;
pub mod store;
pub mod synth;
pub mod web;
