//! The `grasplab` command line: parsed flags, converted once into the library's types, and
//! the wiring of each command. One file per command group; the shared flags are in [`args`].

mod args;
mod deploy;
mod ground_truth;
mod inference;
mod scenes;
mod serve;
mod training;

use std::error::Error;
use std::fmt::Display;
use std::path::Path;

use clap::{Parser, Subcommand};

/// Label grasps on IR-depth images, build training data, and serve grasp scores.
#[derive(Parser)]
#[command(name = "grasplab", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the ground-truth processor (SPEC §3) on one depth image.
    Gt(ground_truth::GtArgs),
    /// Serve the annotator and the API.
    Serve(serve::ServeArgs),
    /// Load a folder of scenes (images + labels) into a store.
    Import(scenes::ImportArgs),
    /// Render synthetic bin scenes with exact labels.
    Synth(scenes::SynthArgs),
    /// Export training and validation patches from a store's labelled scenes (SPEC §5).
    Dataset(training::DatasetArgs),
    /// Evaluate a model through tract on held-out scenes: the thesis's Tables 3.1 and 3.2.
    Eval(training::EvalArgs),
    /// Score grasp poses on an image pair (what `POST /classify` does).
    Classify(inference::ClassifyArgs),
    /// Find grasps all over an image pair (SPEC §8; what `POST /multigrasp` does).
    Multigrasp(inference::MultigraspArgs),
    /// Copy a store with SQLite's online backup (safe while the server runs).
    Backup(serve::BackupArgs),
    /// Run an ONNX model through tract on numpy inputs (patches [P, C, 224, 224], poses [P, N, 3]).
    ScoreNpy(inference::ScoreNpyArgs),
    /// Write the networks as a Triton model repository (NAME/1/model.onnx + NAME/config.pbtxt).
    ExportTriton(deploy::ExportTritonArgs),
}

impl Cli {
    /// The command line of this process; with no arguments, `serve` (so `cargo run --release`
    /// is the two-command start).
    pub fn from_env() -> Self {
        if std::env::args_os().len() <= 1 { Self::parse_from(["grasplab", "serve"]) } else { Self::parse() }
    }

    /// Runs the command.
    pub fn run(self) -> Result<(), CliError> {
        match self.command {
            Command::Gt(a) => ground_truth::run(a),
            Command::Serve(a) => serve::run(a),
            Command::Import(a) => scenes::import(a),
            Command::Synth(a) => scenes::synth(a),
            Command::Dataset(a) => training::dataset(a),
            Command::Eval(a) => training::eval(a),
            Command::Classify(a) => inference::classify(a),
            Command::Multigrasp(a) => inference::multigrasp(a),
            Command::Backup(a) => serve::backup(a),
            Command::ScoreNpy(a) => inference::score_npy(a),
            Command::ExportTriton(a) => deploy::export_triton(a),
        }
    }
}

/// A command's failure: what it was doing, and the library error beneath.
#[derive(Debug, thiserror::Error)]
#[error("{context}")]
pub struct CliError {
    context: String,
    #[source]
    source: Option<Box<dyn Error + Send + Sync>>,
}

impl CliError {
    /// A failure with no error beneath (bad flags, nothing to do).
    pub fn msg(context: impl Display) -> Self {
        Self { context: context.to_string(), source: None }
    }
}

/// Attaches what a command was doing to a library error.
trait Context<T> {
    /// The error, under `context` (often a file name).
    fn context(self, context: impl Display) -> Result<T, CliError>;
    /// The error, as it says itself.
    fn plain(self) -> Result<T, CliError>;
}

impl<T, E: Error + Send + Sync + 'static> Context<T> for Result<T, E> {
    fn context(self, context: impl Display) -> Result<T, CliError> {
        self.map_err(|e| CliError { context: context.to_string(), source: Some(Box::new(e)) })
    }

    fn plain(self) -> Result<T, CliError> {
        // The error's own text is the context; what lies beneath it stays the chain.
        self.map_err(|e| CliError { context: e.to_string(), source: e.source().map(|s| s.to_string().into()) })
    }
}

/// Reads a file, naming it on failure.
fn read(path: &Path) -> Result<Vec<u8>, CliError> {
    std::fs::read(path).context(format!("cannot read {}", path.display()))
}

/// Writes a file, naming it on failure.
fn write(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    std::fs::write(path, bytes).context(format!("cannot write {}", path.display()))
}

/// The error and its causes on one line, each cause once: `a: b: c`. Library errors often
/// already quote their cause in their own text, which is then not repeated.
pub fn chain(e: &(dyn Error + 'static)) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = c.source();
    }
    line
}
