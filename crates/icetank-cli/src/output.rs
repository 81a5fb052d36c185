//! What a command gives as its result: printed on stdout by the command line, handed back by
//! [`crate::capture`] to a host (the Python package) without going through text.

use crate::{CliResult, Failure};
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// The result of one captured command.
#[derive(Clone, Debug, Default)]
pub struct Captured {
    /// The `--json` object, if the command printed one.
    pub json: Option<serde_json::Value>,
    /// The directory the command wrote (its last stdout line on the command line).
    pub dir: Option<PathBuf>,
}

thread_local! {
    // One command runs per thread; the commands print from the thread that called them.
    static CAPTURE: RefCell<Option<Captured>> = const { RefCell::new(None) };
}

/// Runs `f` with the results of [`json`] and [`run_dir`] caught instead of printed.
pub(crate) fn capturing(f: impl FnOnce() -> CliResult<()>) -> CliResult<Captured> {
    CAPTURE.with(|c| *c.borrow_mut() = Some(Captured::default()));
    let result = f();
    let captured = CAPTURE.with(|c| c.borrow_mut().take()).unwrap_or_default();
    result.map(|()| captured)
}

/// Hands a result to the capture, if one is running; false when the caller should print it.
fn catch(put: impl FnOnce(&mut Captured)) -> bool {
    CAPTURE.with(|c| c.borrow_mut().as_mut().map(put).is_some())
}

/// A command's JSON result: pretty-printed on stdout, or caught.
pub(crate) fn json<T: serde::Serialize + ?Sized>(v: &T) -> CliResult<()> {
    let value = serde_json::to_value(v).map_err(|e| Failure::Run(e.to_string()))?;
    let text = serde_json::to_string_pretty(&value).map_err(|e| Failure::Run(e.to_string()))?;
    if !catch(|cap| cap.json = Some(value)) {
        println!("{text}");
    }
    Ok(())
}

/// The directory a command wrote: its last line on stdout, or caught.
pub(crate) fn run_dir(dir: &Path) {
    if !catch(|cap| cap.dir = Some(dir.to_path_buf())) {
        println!("{}", dir.display());
    }
}
