//! `icetank bench`: throughput of the standard bonded problem (icetank_core::bench).

use crate::{CliResult, Failure, set_threads};
use clap::Args;
use icetank_core::bench::{cells_for, standard_problem};
use icetank_core::stepper::{Profile, ProfileEntry, Profiling};
use std::time::Instant;

#[derive(Args)]
pub struct BenchArgs {
    /// Elements (rounded to whole cells of 10).
    #[arg(long, default_value_t = 50_220)]
    particles: usize,
    /// Timed steps.
    #[arg(long, default_value_t = 2_000)]
    steps: u64,
    /// Warm-up steps before timing (the cylinder starts breaking bonds).
    #[arg(long, default_value_t = 3_000)]
    warmup: u64,
    #[arg(long)]
    threads: Option<usize>,
    /// Where the step runs (docs/gpu.md).
    #[arg(long, value_enum, default_value = "cpu")]
    backend: crate::BackendArg,
    /// CPU kernel of the bond pass (scalar, avx2, avx512; default: the fastest this processor
    /// runs). Every kernel gives the same bits.
    #[arg(long)]
    kernel: Option<icetank_core::kernel::Kernel>,
    /// Where the timed steps' time goes: on the GPU the host's wall time by part of its work,
    /// which `--json` always has, and with `kernels` (the default) each kernel's time on the
    /// device's clock (docs/gpu.md); on the CPU, the phases, which it always prints.
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "kernels", require_equals = true)]
    profile: Option<crate::ProfileArg>,
    #[arg(long)]
    json: bool,
}

/// A memory figure of this process from /proc/self/status (`VmHWM` peak, `VmRSS` now), bytes.
fn status_bytes(field: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with(field)).and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

pub fn cmd_bench(a: BenchArgs) -> CliResult<()> {
    let threads = set_threads(a.threads);
    // The process before the problem exists (binary, thread pool): what the elements add is
    // the peak above it.
    let baseline = status_bytes("VmRSS:");
    let backend = a.backend.backend();
    let (nx, ny) = cells_for(a.particles);
    let mut w = standard_problem(nx, ny);
    if let Some(k) = a.kernel {
        w.set_kernel(k).map_err(|e| Failure::Input(format!("--kernel: {e}")))?;
    }
    let kernel = (backend == icetank_io::case::Backend::Cpu).then(|| w.kernel().as_str());
    let n = w.particles.len();
    let (mut stepper, gpu) = crate::open_stepper(backend, &w)?;
    let mut loads = [icetank_core::stepper::LoadSums::default()];
    let fail = |e: icetank_core::stepper::StepperError| Failure::Run(e.to_string());
    // In chunks of the guards' interval, as the run loop drives the stepper: a GPU figure then
    // includes what each chunk reads back (the motion, for the guards).
    let chunk = w.params.guard_every.max(1);
    stepper.set_lazy(true);
    let mut advance =
        |stepper: &mut dyn icetank_core::stepper::Stepper, w: &mut icetank_core::World, steps: u64| -> CliResult<()> {
            let mut done = 0;
            while done < steps {
                let n = chunk.min(steps - done);
                stepper.advance(w, n, &mut loads).map_err(fail)?;
                done += n;
            }
            Ok(())
        };
    advance(stepper.as_mut(), &mut w, a.warmup)?;
    let broken_warm = w.broken;
    w.timings = Default::default();
    let (moved_before, builds_before) = (stepper.transferred(), w.neighbours.builds);
    // The host's parts cost nothing measurable; timing each kernel costs the device a little.
    stepper.set_profiling(a.profile.map_or(Profiling::Host, crate::ProfileArg::profiling));
    let t = Instant::now();
    advance(stepper.as_mut(), &mut w, a.steps)?;
    let wall = t.elapsed().as_secs_f64();
    let profile = stepper.profile();
    stepper.set_profiling(Profiling::Off);
    // What crossed between host and device per timed step, (up, down), bytes.
    let per_step = stepper.transferred().zip(moved_before).map(|(after, before)| {
        let steps = a.steps.max(1) as f64;
        ((after.0 - before.0) as f64 / steps, (after.1 - before.1) as f64 / steps)
    });
    let list_builds = w.neighbours.builds - builds_before;
    stepper.sync(&mut w).map_err(fail)?;
    // What the device's allocator holds at the end: the lists have grown to what the run
    // needed (a GPU figure measured, beside the plan made before the first step).
    let held = stepper.device_memory();
    let rate = n as f64 * a.steps as f64 / wall;
    let rss = status_bytes("VmHWM:");
    let per_element = rss.saturating_sub(baseline) as f64 / n as f64;
    let tm = w.timings;
    let phases = tm.named();
    let total: f64 = phases.iter().map(|p| p.1.as_secs_f64()).sum();
    if a.json {
        let mut ph = serde_json::Map::new();
        for (name, d) in phases {
            ph.insert(format!("{name}_s"), serde_json::json!(d.as_secs_f64()));
        }
        let v = serde_json::json!({
            "particle_steps_per_s": rate,
            "backend": stepper.backend(),
            "device": stepper.device(),
            "kernel": kernel,
            "device_memory_bytes": held.map(|h| h.0),
            "device_memory_reserved_bytes": held.map(|h| h.1),
            "device_memory_planned_bytes": gpu.as_ref().map(|g| g.plan.total()),
            "device_bytes_per_element": held.map(|h| h.0 as f64 / n as f64),
            "largest_buffer": gpu.as_ref().map(|g| g.plan.largest().0),
            "largest_buffer_bytes": gpu.as_ref().map(|g| g.plan.largest().1),
            "binding_limit_bytes": gpu.as_ref().map(|g| g.binding_limit),
            "threads": threads,
            "n_particles": n,
            "n_bonds": w.bonds.len(),
            "steps": a.steps,
            "warmup_steps": a.warmup,
            "chunk_steps": chunk,
            "wall_s": wall,
            "peak_rss_bytes": rss,
            "baseline_rss_bytes": baseline,
            "bytes_per_element": per_element,
            "peak_rss_per_element": rss as f64 / n as f64,
            "broken_bonds_after_warmup": broken_warm,
            "broken_bonds": w.broken,
            "list_builds": list_builds,
            "uploaded_bytes_per_step": per_step.map(|p| p.0),
            "downloaded_bytes_per_step": per_step.map(|p| p.1),
            "ns_per_bond_step": tm.bonds.as_secs_f64() * 1e9 / (a.steps as f64 * w.bonds.len() as f64),
            "phases": ph,
            "profile": profile.as_ref().map(|p| profile_json(p, wall)),
        });
        crate::output::json(&v)?;
        return Ok(());
    }
    println!(
        "standard problem: {n} elements ({nx} × {ny} cells × 10), {} bonds, on {}",
        w.bonds.len(),
        match &gpu {
            None => format!("{threads} thread(s), the {} kernel", w.kernel()),
            Some(g) => format!("the GPU {}", g.adapter),
        }
    );
    if let Some(g) = &gpu {
        let (allocated, reserved) = held.unwrap_or_default();
        println!(
            "device memory: {:.1} MB allocated at the end ({:.0} bytes an element; {:.1} MB reserved), {:.1} MB \
             planned; the largest buffer, {}, {:.1} MB of the {:.0} MB one buffer may bind",
            allocated as f64 / 1e6,
            allocated as f64 / n as f64,
            reserved as f64 / 1e6,
            g.plan.total() as f64 / 1e6,
            g.plan.largest().0,
            g.plan.largest().1 as f64 / 1e6,
            g.binding_limit as f64 / 1e6
        );
    }
    println!("{} steps after {} warm-up steps in {wall:.2} s: {rate:.4e} particle-steps/s", a.steps, a.warmup);
    println!("broken bonds: {broken_warm} after warm-up, {} at the end; {list_builds} list builds", w.broken);
    if let Some((up, down)) = per_step {
        println!("host ↔ device per step: {up:.0} bytes up, {down:.0} bytes down");
    }
    println!(
        "peak memory {:.1} MB: {:.0} bytes per element above the {:.1} MB of the bare process ({:.0} B/element in all)",
        rss as f64 / 1e6,
        per_element,
        baseline as f64 / 1e6,
        rss as f64 / n as f64
    );
    if let Some(p) = profile.as_ref().filter(|_| a.profile.is_some()) {
        crate::output::print_profile(p, a.steps, wall);
    }
    if gpu.is_some() {
        // The phases are the CPU engine's clocks.
        return Ok(());
    }
    println!("{:<12} {:>9} {:>7}", "phase", "s", "share");
    for (name, d) in phases {
        println!("{name:<12} {:>9.3} {:>6.1}%", d.as_secs_f64(), 100.0 * d.as_secs_f64() / total.max(1e-12));
    }
    Ok(())
}

/// A profile as JSON: each kernel's and each host part's seconds, count and share (of the
/// kernels' sum, and of the timed wall time).
fn profile_json(p: &Profile, wall: f64) -> serde_json::Value {
    let device = p.kernels.iter().fold(0.0, |sum, k| sum + k.seconds);
    let rows = |entries: &[ProfileEntry], of: f64| {
        entries
            .iter()
            .map(|e| serde_json::json!({"name": e.name, "seconds": e.seconds, "count": e.count, "share": e.seconds / of.max(1e-300)}))
            .collect::<Vec<_>>()
    };
    serde_json::json!({
        "kernels": rows(&p.kernels, device),
        "device_seconds": device,
        "host": rows(&p.host, wall),
    })
}
