//! Tests of the library's core (no server): the ground-truth processor against a plain
//! reference, its invariants, the real RealSense image, grasp detection, the dataset export
//! by folder, and the CLI.

mod classifier;
mod cli;
mod crash;
mod dataset;
mod detection;
mod ground_truth;
mod scenes;
