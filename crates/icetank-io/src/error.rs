//! Errors of case files, meshes and outputs: each says where and how to fix it.

use std::path::PathBuf;

/// Bad input: the file, the key path, what is wrong and what would be valid. Exit code 2.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {key}: {message}", file.display())]
pub struct CaseError {
    pub file: PathBuf,
    /// Dotted key path (`ice.thickness`), or `-` for the whole file.
    pub key: String,
    pub message: String,
}

impl CaseError {
    pub fn new(file: impl Into<PathBuf>, key: impl Into<String>, message: impl Into<String>) -> Self {
        CaseError { file: file.into(), key: key.into(), message: message.into() }
    }
}

/// Any failure of the I/O layer.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error(transparent)]
    Case(#[from] CaseError),
    #[error("{}: {source}", path.display())]
    File { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Other(String),
}

impl IoError {
    pub fn file(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        IoError::File { path: path.into(), source }
    }

    /// True for errors of the user's input (exit code 2).
    pub fn is_input(&self) -> bool {
        matches!(self, IoError::Case(_))
    }
}
