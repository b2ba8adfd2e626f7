//! grasplab: label grasps on IR-depth images, turn labels into training data,
//! and answer robot cells with grasp scores.
//!
//! The library holds the logic; the `grasplab` binary is a thin CLI over it.
//! Module names follow the thesis ("Robotic Grasp Pose Classification over
//! IR-Depth Images Using CNNs", Bonn 2017) and `SPEC.md`.

pub mod camera;
pub mod classifier;
pub mod dataset;
pub mod evaluate;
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
pub mod rng;
pub mod store;
pub mod synth;
pub mod web;
