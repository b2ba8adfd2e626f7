//! HTTP integration tests: the real router over real SQLite files in temp dirs.

mod access;
mod deploy;
mod fixtures;
mod inference;
mod labels;
mod openapi;
mod scenes;
