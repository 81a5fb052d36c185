//! `icetank._native`: the few entry points the Python package (python/icetank) is built on.
//! Every command goes through the same library as the `icetank` command line
//! ([`icetank::capture`]); this module only adds what a Python host needs: the GIL released
//! while the engine works, Ctrl-C turned into a checkpoint and `KeyboardInterrupt`, errors as
//! Python exceptions, and CSV outputs as columns.

use icetank::Failure;
use icetank_io::report::{Column, read_table};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::Duration;

create_exception!(
    icetank,
    CaseError,
    PyValueError,
    "Bad input: a case key, a value out of its range, a missing file or a bad argument. The message names \
     the key path (or argument) and what would be valid."
);
create_exception!(
    icetank,
    RunError,
    PyRuntimeError,
    "A run or test that could not finish: the engine's guards stopped it, or a file could not be written."
);

fn to_py(f: Failure) -> PyErr {
    match f {
        Failure::Input(m) => CaseError::new_err(m),
        Failure::Run(m) => RunError::new_err(m),
    }
}

/// Runs `work` on its own thread with the GIL released, and looks for Ctrl-C (Python's pending
/// signals) every 100 ms. On an interrupt it asks the run to stop ([`icetank::interrupt`]: a
/// checkpoint and the outputs so far are written), waits for it, and raises what the signal
/// handler raised (`KeyboardInterrupt`). A panic in the engine becomes a `RunError`, never a
/// crash of the interpreter.
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    work: impl FnOnce() -> Result<T, Failure> + Send + 'static,
) -> PyResult<T> {
    let flag = icetank::interrupt();
    flag.store(false, Ordering::SeqCst);
    let (tx, mut rx) = mpsc::channel();
    let worker = std::thread::Builder::new()
        .name("icetank".into())
        .spawn(move || {
            let _ = tx.send(work());
        })
        .map_err(|e| RunError::new_err(format!("cannot start the worker thread: {e}")))?;
    let finish = |r: Result<Result<T, Failure>, mpsc::RecvError>| -> PyResult<T> {
        match r {
            Ok(r) => r.map_err(to_py),
            Err(_) => {
                Err(RunError::new_err("internal error: the engine stopped unexpectedly (a panic); please report it"))
            }
        }
    };
    loop {
        // The receiver travels into the GIL-free closure and back (it is Send, not Sync).
        let (got, back) = py.detach(move || (rx.recv_timeout(Duration::from_millis(100)), rx));
        rx = back;
        match got {
            Ok(r) => {
                let _ = worker.join();
                return finish(Ok(r));
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let _ = worker.join();
                return finish(Err(mpsc::RecvError));
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if let Err(raised) = py.check_signals() {
                    flag.store(true, Ordering::SeqCst);
                    let stopped = py.detach(move || rx.recv());
                    let _ = worker.join();
                    flag.store(false, Ordering::SeqCst);
                    // A run that saw the request ends in Failure::Run(INTERRUPTED): that is
                    // the KeyboardInterrupt itself. Another failure on the way is reported.
                    return match stopped {
                        Ok(Err(Failure::Run(m))) if m != icetank::INTERRUPTED => Err(RunError::new_err(m)),
                        _ => Err(raised),
                    };
                }
            }
        }
    }
}

/// Runs `f` on a pool of `threads` workers (all cores when None). Results do not depend on it.
fn on_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, Failure> {
    match threads {
        None => Ok(f()),
        Some(0) => Err(Failure::Input("threads: give at least 1".into())),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(f))
            .map_err(|e| Failure::Run(format!("cannot start {n} threads: {e}"))),
    }
}

/// Runs one `icetank` command (its words, without the program name) in this process and
/// returns `(json, directory)`: the command's `--json` object as text and the directory it
/// wrote, each None if the command gives none.
#[pyfunction]
#[pyo3(signature = (args, threads=None))]
fn command(py: Python<'_>, args: Vec<String>, threads: Option<usize>) -> PyResult<(Option<String>, Option<String>)> {
    let captured = interruptible(py, move || on_threads(threads, || icetank::capture(args))?)?;
    let json = captured.json.map(|v| v.to_string());
    Ok((json, captured.dir.map(|d| d.display().to_string())))
}

/// The `icetank` command line itself (`python -m icetank …`): its words with the program
/// name first; returns the exit code (0 done, 1 the run failed, 2 bad input).
#[pyfunction]
fn cli(py: Python<'_>, args: Vec<String>) -> u8 {
    py.detach(move || icetank::main(args))
}

/// Reads a case file with its preset and `key=value` overrides and checks every value:
/// returns `(name, the merged case as TOML)`, or raises `CaseError` naming the key.
#[pyfunction]
#[pyo3(signature = (path, preset=None, sets=Vec::new()))]
fn load_case(path: PathBuf, preset: Option<String>, sets: Vec<String>) -> PyResult<(String, String)> {
    let lc = icetank_io::case::load_case(&path, preset.as_deref(), &sets)
        .map_err(|e| CaseError::new_err(e.to_string().trim().to_string()))?;
    let mut table = lc.table.clone();
    table.remove("presets");
    let text = toml_text(&table).map_err(CaseError::new_err)?;
    Ok((lc.case.name, text))
}

fn toml_text(t: &toml::Table) -> Result<String, String> {
    toml::to_string_pretty(t).map_err(|e| format!("cannot write the case as TOML: {e}"))
}

/// A CSV output of a run (loads.csv, energy.csv, bond_breaks.csv, sweep.csv, …) as a dict of
/// columns in header order: lists of int, float (NaN where a field is empty) or str.
#[pyfunction]
fn read_csv<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let table = py.detach(|| read_table(&path)).map_err(|e| CaseError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    for (name, column) in table.names.iter().zip(table.columns) {
        let list = match column {
            Column::Integers(v) => PyList::new(py, v)?,
            Column::Numbers(v) => PyList::new(py, v)?,
            Column::Text(v) => PyList::new(py, v)?,
        };
        d.set_item(name, list)?;
    }
    Ok(d)
}

/// The version, the commit and the backends of this build (as `icetank --version`).
#[pyfunction]
fn version() -> String {
    icetank::long_version()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CaseError", m.py().get_type::<CaseError>())?;
    m.add("RunError", m.py().get_type::<RunError>())?;
    m.add_function(wrap_pyfunction!(command, m)?)?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    m.add_function(wrap_pyfunction!(load_case, m)?)?;
    m.add_function(wrap_pyfunction!(read_csv, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
