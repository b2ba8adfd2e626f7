//! `grasplab gt`: the ground-truth processor (SPEC §3) on one depth image.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use grasplab::ground_truth::{self, DEFAULT_ANGLE_STEP};
use grasplab::imaging::{self, DEFAULT_MAX_SIZE, Limits};

use super::args::{CameraArgs, GripperArgs};
use super::{CliError, Context, read, write};

/// Flags of `grasplab gt`.
#[derive(Args)]
pub struct GtArgs {
    /// Depth image: 16-bit PNG of units, or .npy (float metres or uint16 units).
    #[arg(long)]
    depth: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Angle step in radians (default 1/(10π): 99 angles).
    #[arg(long, default_value_t = DEFAULT_ANGLE_STEP)]
    angle_step: f64,
    #[command(flatten)]
    gripper: GripperArgs,
    /// Write the mask (8-bit PNG, 255 = graspable).
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Write the overlay (depth as grey, graspable pixels green).
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Write the positive angles as a uint8 .npy `[H, W, ceil(n/8)]` of packed bits
    /// (`numpy.unpackbits(a, axis=2, bitorder="little")[..., :n]`).
    #[arg(long)]
    angles: Option<PathBuf>,
    /// Largest accepted width or height.
    #[arg(long, default_value_t = DEFAULT_MAX_SIZE)]
    max_size: u32,
}

/// Runs `grasplab gt`.
pub fn run(a: GtArgs) -> Result<(), CliError> {
    let bytes = read(&a.depth)?;
    let depth =
        imaging::decode_depth(&bytes, a.camera.depth_scale, Limits::square(a.max_size)).context(a.depth.display())?;
    let params = ground_truth::Params {
        gripper: (&a.gripper).into(),
        fx: a.camera.fx,
        angle_step: a.angle_step,
        ..Default::default()
    };
    let start = Instant::now();
    let gt = ground_truth::compute(&depth, &params, a.angles.is_some()).plain()?;
    let elapsed = start.elapsed();
    if let Some(p) = &a.mask {
        write(p, &imaging::png_gray8(gt.width, gt.height, gt.mask_u8()).plain()?)?;
    }
    if let Some(p) = &a.overlay {
        write(p, &imaging::png_rgb8(imaging::overlay(&depth, &gt.mask)).plain()?)?;
    }
    if let Some(p) = &a.angles {
        let data = gt.packed_angle_bytes().unwrap_or_default();
        let shape = [gt.height as usize, gt.width as usize, gt.angles.len().div_ceil(8)];
        write(p, &imaging::npy_bytes("|u1", &shape, &data))?;
    }
    let total = gt.mask.len();
    println!(
        "{}×{}: {} of {} pixels graspable ({:.2} %) over {} angles in {:.1} ms",
        gt.width,
        gt.height,
        gt.count(),
        total,
        100.0 * gt.count() as f64 / total as f64,
        gt.angles.len(),
        elapsed.as_secs_f64() * 1e3
    );
    Ok(())
}
