//! The demo data a new server is seeded with: synthetic bin scenes (`synth`) with their exact
//! labels, handed to storage as ordinary scene inputs (`ingest::SceneSource`).

use crate::imaging;
use crate::ingest::{IngestError, SceneInput, SceneSource};
use crate::synth::{self, SynthParams, SynthScene};

/// The seed of the built-in demo scenes.
pub const DEMO_SEED: u64 = 2017;
/// How many demo scenes a new data folder gets.
pub const DEMO_SCENES: usize = 12;
/// The folder of the scene tree they appear in.
pub const DEMO_FOLDER: &str = "demo";

/// The upload of a rendered synthetic scene (images encoded, labels included).
pub fn synth_input(scene: &SynthScene, name: &str, folder: &str) -> Result<SceneInput, IngestError> {
    Ok(SceneInput {
        name: Some(name.into()),
        folder: Some(folder.into()),
        depth: scene.depth.to_png16()?,
        ir: Some(imaging::png_gray8(scene.ir.width, scene.ir.height, scene.ir.to_gray8())?),
        rgb: Some(imaging::png_rgb8(scene.rgb.clone())?),
        depth_scale: Some(scene.depth_scale),
        fx: Some(scene.fx),
        labels: scene.labels.clone(),
        clean_depth: Some(scene.clean_depth.to_png16()?),
    })
}

/// The demo scenes `bin-01` … `bin-12` in the folder `demo`, rendered on demand.
#[derive(Debug, Clone, Copy, Default)]
pub struct Demo;

impl SceneSource for Demo {
    fn count(&self) -> usize {
        DEMO_SCENES
    }

    fn scene(&self, index: usize) -> Result<SceneInput, IngestError> {
        let scene = synth::render(synth::scene_seed(DEMO_SEED, index), &SynthParams::default());
        synth_input(&scene, &format!("bin-{:02}", index + 1), DEMO_FOLDER)
    }
}
