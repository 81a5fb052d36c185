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

/// A profile as two tables: the kernels on the device's clock, the host's wall time by part.
pub(crate) fn print_profile(p: &icetank_core::stepper::Profile, steps: u64, wall: f64) {
    let device = p.kernels.iter().fold(0.0, |sum, k| sum + k.seconds);
    if p.kernels.is_empty() {
        println!("kernels not timed (--profile=host, or a device without timestamps: wgpu TIMESTAMP_QUERY)");
    } else {
        println!(
            "kernels on the device's clock, {device:.3} s in all ({:.1} µs a step; each dispatch a pass of its own \
             while profiling):",
            device * 1e6 / steps.max(1) as f64
        );
        println!("{:<22} {:>10} {:>10} {:>11} {:>7}", "kernel", "dispatches", "s", "µs each", "share");
        for k in &p.kernels {
            let each = if k.count > 0 { format!("{:.2}", k.seconds * 1e6 / k.count as f64) } else { String::new() };
            println!(
                "{:<22} {:>10} {:>10.4} {:>11} {:>6.1}%",
                k.name,
                k.count,
                k.seconds,
                each,
                100.0 * k.seconds / device.max(1e-300)
            );
        }
    }
    println!("host wall time ({wall:.2} s in all):");
    println!("{:<32} {:>8} {:>10} {:>7}", "part", "calls", "s", "share");
    for h in &p.host {
        println!("{:<32} {:>8} {:>10.4} {:>6.1}%", h.name, h.count, h.seconds, 100.0 * h.seconds / wall.max(1e-300));
    }
}

/// The profile a run wrote (profile.json), as tables: the stepper's, or the CPU's phases. A
/// host that captures the command reads the file itself.
pub(crate) fn print_run_profile(dir: &Path) {
    if catch(|_| ()) {
        return;
    }
    let p = dir.join("profile.json");
    let profile: icetank_io::runner::RunProfile = match std::fs::read_to_string(&p)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(profile) => profile,
        Err(e) => {
            eprintln!("warning: no profile to show ({}: {e})", p.display());
            return;
        }
    };
    println!(
        "profile of {} steps on the {} backend, {:.2} s of wall time in the time loop:",
        profile.steps, profile.backend, profile.wall_s
    );
    match &profile.stepper {
        Some(stepper) => {
            print_profile(stepper, profile.steps, profile.wall_s);
            if let Some(outside) = profile.outside_stepper_s {
                println!(
                    "{:<32} {:>8} {:>10.4} {:>6.1}%",
                    "outside the stepper (recorders)",
                    "",
                    outside,
                    100.0 * outside / profile.wall_s.max(1e-300)
                );
            }
        }
        None => {
            println!("{:<32} {:>10} {:>7}", "phase", "s", "share");
            for ph in &profile.phases {
                println!(
                    "{:<32} {:>10.4} {:>6.1}%",
                    ph.name,
                    ph.seconds,
                    100.0 * ph.seconds / profile.wall_s.max(1e-300)
                );
            }
        }
    }
}
