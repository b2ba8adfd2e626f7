//! `grasplab export-triton`: the served networks as a Triton model repository, so a GPU fleet
//! (Triton, KServe) can serve them and `grasplab serve --backend` call it.

use std::path::PathBuf;

use clap::Args;

use super::args::ModelsArgs;
use super::{CliError, Context, write};

/// Flags of `grasplab export-triton`.
#[derive(Args)]
pub struct ExportTritonArgs {
    /// The model repository to write: OUT/NAME/1/model.onnx and OUT/NAME/config.pbtxt.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    models: ModelsArgs,
}

/// Runs `grasplab export-triton`.
pub fn export_triton(a: ExportTritonArgs) -> Result<(), CliError> {
    let files = grasplab::classifier::onnx_files_of(a.models.models.as_deref()).plain()?;
    for (name, (source, bytes)) in &files {
        let config = grasplab::classifier::triton_config(name, bytes).plain()?;
        let version = a.out.join(name).join("1");
        std::fs::create_dir_all(&version).context(format!("cannot create {}", version.display()))?;
        write(&version.join("model.onnx"), bytes)?;
        write(&a.out.join(name).join("config.pbtxt"), config.as_bytes())?;
        println!("{name}: {} → {}", source.describe(), a.out.join(name).display());
    }
    Ok(())
}
