//! # icetank-io
//!
//! Everything between the engine and the user: case files ([`case`]), the world builder
//! ([`build`]), structure meshes from files ([`mesh_files`]), what a run writes ([`recorders`],
//! [`checkpoint`]), statistics and reports ([`report`]), pictures ([`plots`]) and the run loop
//! ([`runner`]).

pub mod build;
pub mod case;
pub mod checkpoint;
pub mod error;
pub mod material;
pub mod mesh_files;
pub mod plots;
pub mod recorders;
pub mod report;
pub mod runner;
pub mod validation;

pub use error::{CaseError, IoError};
