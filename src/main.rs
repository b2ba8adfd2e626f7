//! The `grasplab` binary: parses the command line and runs it (`cli`); failures print as one
//! line, the error and its causes, and exit non-zero.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::Cli::from_env().run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", cli::chain(&e));
            ExitCode::FAILURE
        }
    }
}
