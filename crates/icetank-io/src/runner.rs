//! Running a case: the time loop with its recorders, progress, checkpoints, interrupts and
//! the final summary. The CLI supplies the progress display and the interrupt flag.

use crate::build::{Built, RunPlan};
use crate::case::Backend;
use crate::case::LoadedCase;
use crate::checkpoint::{Checkpoint, Interval, RecorderState, read_checkpoint, write_checkpoint};
use crate::error::IoError;
use crate::recorders::{BreakRecorder, EnergyRecorder, Extremes, FrameRecorder, LoadRecorder};
use crate::report::{lindqvist_for_case, read_loads, stats_report};
use icetank_core::World;
use icetank_core::analysis::stats::PeakRule;
use icetank_core::stepper::{CpuStepper, LoadSums, Profile, ProfileEntry, Profiling, Stepper, StepperError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What the progress display is told, a few times a second.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Tow time (negative while settling), s.
    pub tow_time: f64,
    pub duration: f64,
    pub steps: u64,
    pub total_steps: u64,
    pub steps_per_s: f64,
    pub broken: usize,
}

pub struct RunOptions {
    pub out: PathBuf,
    pub threads: usize,
    pub checkpoint: Option<Interval>,
    /// Set from a signal handler: checkpoint, flush and stop.
    pub interrupt: Arc<AtomicBool>,
    /// Stop (as if interrupted) after this many steps: tests of resume.
    pub stop_after_steps: Option<u64>,
    /// The stepper of the case's run.backend.
    pub stepper: StepperFactory,
    /// What to measure of where the wall time goes ([`Profiling::Off`]: nothing); the rest
    /// writes profile.json ([`RunProfile`]).
    pub profile: Profiling,
}

/// Where a run's wall time went, in this process's part of it (`icetank run --profile`):
/// `profile.json` in the run directory, written when the run stops or finishes.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunProfile {
    /// "cpu" or "gpu".
    pub backend: String,
    /// Steps this process ran.
    pub steps: u64,
    /// Wall time of the time loop in this process, s.
    pub wall_s: f64,
    /// The stepper's own profile (the GPU's: each kernel on the device's clock, the host's
    /// work by part); null for the CPU's, whose phases follow.
    pub stepper: Option<Profile>,
    /// The CPU engine's phases ([`World::timings`]), s; zero on the GPU backend.
    pub phases: Vec<ProfileEntry>,
    /// Wall time outside the stepper's calls (the recorders, frames, snapshots, checkpoints),
    /// s; null where the stepper does not profile.
    pub outside_stepper_s: Option<f64>,
}

impl RunProfile {
    fn measure(stepper: &dyn Stepper, world: &World, steps: u64, wall_s: f64) -> Self {
        let stepper_profile = stepper.profile();
        let phases = world
            .timings
            .named()
            .into_iter()
            .map(|(name, d)| ProfileEntry { name: name.into(), seconds: d.as_secs_f64(), count: 0 })
            .collect();
        let outside =
            stepper_profile.as_ref().map(|p| (wall_s - p.host.iter().fold(0.0, |sum, h| sum + h.seconds)).max(0.0));
        RunProfile {
            backend: stepper.backend().into(),
            steps,
            wall_s,
            stepper: stepper_profile,
            phases,
            outside_stepper_s: outside,
        }
    }

    fn write(&self, dir: &Path) -> Result<(), IoError> {
        let p = dir.join("profile.json");
        let json = serde_json::to_string_pretty(self).map_err(|e| IoError::Other(e.to_string()))?;
        std::fs::write(&p, json + "\n").map_err(|e| IoError::file(&p, e))
    }
}

#[derive(Debug)]
pub enum RunOutcome {
    Finished(Box<Summary>),
    Interrupted { steps: u64 },
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("the run stopped: {0}")]
    Engine(#[from] icetank_core::EngineError),
    /// The backend cannot run the case (no qualifying GPU, or something it does not simulate).
    #[error("{0}")]
    Backend(String),
}

impl RunError {
    /// A physics error stays one; a backend's own failure is [`RunError::Backend`].
    pub fn from_stepper(e: StepperError) -> Self {
        match e {
            StepperError::Engine(e) => RunError::Engine(e),
            other => RunError::Backend(other.to_string()),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Format of the run directory ([`RUN_FORMAT`]).
    pub format_version: u32,
    pub case: String,
    pub preset: Option<String>,
    pub seed: u64,
    pub code_version: String,
    pub overrides: Vec<(String, String)>,
    pub n_particles: usize,
    pub n_bonds: usize,
    pub radius_m: f64,
    pub layers: u32,
    pub thickness_m: f64,
    pub dt_s: f64,
    pub dt_critical_s: f64,
    pub steps: u64,
    /// Simulated time including settling, s.
    pub simulated_s: f64,
    pub settle_s: f64,
    pub wall_s: f64,
    pub threads: usize,
    /// Where the step ran: "cpu" or "gpu" (run.backend), and on which device.
    #[serde(default = "cpu")]
    pub backend: String,
    #[serde(default)]
    pub device: String,
    /// Bytes that crossed between host and device, [up, down], in this process's part of the
    /// run (a resumed run counts from its resume); null on the CPU backend.
    #[serde(default)]
    pub transferred_bytes: Option<[u64; 2]>,
    /// Device memory the stepper's buffers held at the end, bytes (as its allocator reports
    /// it); null on the CPU backend.
    #[serde(default)]
    pub device_memory_bytes: Option<u64>,
    /// The CPU kernel of the bond pass ("scalar", "avx2", "avx512"; icetank_core::kernel),
    /// on the CPU backend.
    #[serde(default)]
    pub kernel: Option<String>,
    pub particle_steps_per_s: f64,
    pub window_s: [f64; 2],
    /// How the window was chosen.
    pub window_rule: String,
    /// First contact seen in loads.csv, s of tow time.
    pub first_contact_s: Option<f64>,
    /// First contact estimated from the geometry and the speed ramp, s.
    pub first_contact_geometric_s: Option<f64>,
    /// How the peaks (and so `mean_peak`) were found.
    pub peak_rule: PeakRule,
    pub load: std::collections::BTreeMap<String, crate::report::ComponentStats>,
    pub ice_load_n: crate::report::IceLoad,
    pub bonds: BondCounts,
    pub n_floes: usize,
    pub ice_concentration: Option<f64>,
    pub lindqvist: Option<crate::report::LindqvistReport>,
    pub full_scale: Option<FullScale>,
    /// The energy budget of the ice from the start of the tow to the end, J.
    pub energy: Option<EnergySummary>,
    pub elements: ElementExtremes,
    pub units: String,
    pub warnings: Vec<String>,
}

/// The energy budget at the end of a run (SPEC §4), J: work of the structures, what was
/// dissipated (in all and by mechanism), kinetic and elastic energy held at the start of the
/// tow and at the end, the change of potential energy, and the residual
/// work − (dissipated + Δkinetic + Δelastic + Δpotential).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EnergySummary {
    pub work_j: f64,
    pub dissipated_j: f64,
    pub bond_damping_j: f64,
    pub contact_damping_j: f64,
    pub friction_j: f64,
    pub drag_j: f64,
    pub fracture_j: f64,
    /// Taken out by crushing (contacts beyond the crushing force, elements crushed away).
    pub crushing_j: f64,
    pub kinetic_j: f64,
    pub kinetic_start_j: f64,
    pub elastic_j: f64,
    pub elastic_start_j: f64,
    pub potential_j: f64,
    pub residual_j: f64,
    /// residual_j / work_j.
    pub residual_fraction: f64,
}

impl From<icetank_core::energy::EnergyBalance> for EnergySummary {
    fn from(b: icetank_core::energy::EnergyBalance) -> Self {
        let l = &b.ledger;
        EnergySummary {
            work_j: l.work,
            dissipated_j: l.dissipated(),
            bond_damping_j: l.bond_damping,
            contact_damping_j: l.contact_damping,
            friction_j: l.friction,
            drag_j: l.drag,
            fracture_j: l.fracture,
            crushing_j: l.crushing,
            kinetic_j: b.end.kinetic,
            kinetic_start_j: b.start.kinetic,
            elastic_j: b.end.elastic,
            elastic_start_j: b.start.elastic,
            potential_j: b.end.potential - b.start.potential,
            residual_j: b.residual(),
            residual_fraction: if l.work != 0.0 { b.residual() / l.work } else { 0.0 },
        }
    }
}

/// The fastest free element and the highest above the water over the whole run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ElementExtremes {
    pub max_speed_m_s: f64,
    pub max_speed_time_s: f64,
    pub max_speed_element: u32,
    pub max_height_m: f64,
    pub max_height_time_s: f64,
    pub max_height_element: u32,
    /// Elements crushed away (physics.md "Crushing") and their mass, kg.
    pub crushed_away: u64,
    pub crushed_mass_kg: f64,
    /// Crushing strength σ_cr the elements crushed at, Pa (null: they do not crush).
    pub crushing_strength_pa: Option<f64>,
    pub note: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BondCounts {
    pub initial: usize,
    pub broken: usize,
}

/// The ice loads at full scale (Froude–Cauchy, forces × λ³).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FullScale {
    pub scale: f64,
    pub ice_load_mean_n: f64,
    pub ice_load_max_n: f64,
    pub speed_m_s: f64,
    pub thickness_m: f64,
}

const STATUS: &str = "status";

/// Format of a run directory (summary.json and the files beside it). A directory of another
/// format is never reused by `repeat` or `sweep`: it is run again, except one of format 2,
/// which [`Summary::upgraded`] brings to this one.
/// 3: `mean_peak` is null where the peak rule finds no peak (2 wrote `max` there).
pub const RUN_FORMAT: u32 = 3;

fn set_status(dir: &Path, s: &str) -> Result<(), IoError> {
    let p = dir.join(STATUS);
    std::fs::write(&p, format!("{s}\n")).map_err(|e| IoError::file(&p, e))
}

/// Starts a fresh run of a built case into `opts.out`.
pub fn run_case(
    lc: &LoadedCase,
    built: Built,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunOutcome, RunError> {
    let dir = &opts.out;
    std::fs::create_dir_all(dir).map_err(|e| IoError::file(dir, e))?;
    // A directory that holds a summary is a finished run; a rerun replaces its outputs.
    for f in [
        "summary.json",
        "checkpoint.bin",
        "checkpoint.prev.bin",
        "loads.png",
        "energy.png",
        "frames.pvd",
        "profile.json",
    ] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let _ = std::fs::remove_dir_all(dir.join("frames"));
    let _ = std::fs::remove_dir_all(dir.join("snapshots"));
    set_status(dir, "running")?;
    write_case_as_run(lc, &built, opts.checkpoint, dir)?;
    let Built { mut world, info, plan } = built;
    world.prepare();
    let state = RecorderState::default();
    drive(lc, &mut world, &plan, info.warnings.clone(), state, opts, progress)
}

/// A stable digest of a loaded case (after `extends`, preset and overrides): two runs with the
/// same fingerprint are the same run.
pub fn fingerprint(lc: &LoadedCase) -> String {
    let mut table = lc.table.clone();
    table.remove("presets");
    let text = toml::to_string(&table).unwrap_or_default();
    format!("{:016x}", crate::material::fnv1a(&format!("{}|{:?}|{text}", env!("CARGO_PKG_VERSION"), lc.preset)))
}

/// What a run directory already holds of this very case.
pub enum Previous {
    /// Finished, with its summary.
    Finished(Box<Summary>),
    /// Stopped with a readable checkpoint: resume it.
    Resumable,
}

impl Summary {
    /// This summary in the current [`RUN_FORMAT`], where it can be brought there without
    /// running again: format 2 differs only in the mean peak of a signal without peaks, which
    /// held `max`.
    pub fn upgraded(mut self) -> Option<Summary> {
        match self.format_version {
            RUN_FORMAT => Some(self),
            2 => {
                for s in self.load.values_mut() {
                    if s.n_peaks == 0 {
                        s.mean_peak = None;
                    }
                }
                if self.ice_load_n.n_peaks == 0 {
                    self.ice_load_n.mean_peak = None;
                }
                self.format_version = RUN_FORMAT;
                Some(self)
            }
            _ => None,
        }
    }
}

/// Looks at `dir` for an earlier run of the same case (same fingerprint in its case.toml):
/// lets a sweep or repeat that was stopped go on from where it stood.
pub fn previous_run(dir: &Path, lc: &LoadedCase) -> Option<Previous> {
    let text = std::fs::read_to_string(dir.join("case.toml")).ok()?;
    let table: toml::Table = toml::from_str(&text).ok()?;
    let fp = table.get("derived")?.get("fingerprint")?.as_str()?;
    if fp != fingerprint(lc) {
        return None;
    }
    let status = std::fs::read_to_string(dir.join(STATUS)).unwrap_or_default();
    if status.starts_with("finished")
        && let Ok(s) = std::fs::read_to_string(dir.join("summary.json"))
        && let Ok(summary) = serde_json::from_str::<Summary>(&s)
        && let Some(summary) = summary.upgraded()
    {
        return Some(Previous::Finished(Box::new(summary)));
    }
    read_checkpoint(dir).ok().map(|_| Previous::Resumable)
}

/// Continues a stopped run from its latest checkpoint; outputs are cut back to the checkpoint
/// and appended from there.
pub fn resume_case(
    lc: &LoadedCase,
    plan: &RunPlan,
    warnings: Vec<String>,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunOutcome, RunError> {
    let cp = read_checkpoint(&opts.out)?;
    let _ = std::fs::remove_file(opts.out.join("summary.json"));
    set_status(&opts.out, "running")?;
    let mut world = cp.world;
    drive(lc, &mut world, plan, warnings, cp.recorders, opts, progress)
}

fn write_case_as_run(lc: &LoadedCase, built: &Built, checkpoint: Option<Interval>, dir: &Path) -> Result<(), IoError> {
    let mut table = lc.table.clone();
    table.remove("presets");
    let info = &built.info;
    let mut derived = toml::Table::new();
    derived.insert("preset".into(), toml::Value::String(lc.preset.clone().unwrap_or_else(|| "none".into())));
    derived.insert("radius_m".into(), toml::Value::Float(info.radius_m));
    derived.insert("layers".into(), toml::Value::Integer(info.layers as i64));
    derived.insert("thickness_m".into(), toml::Value::Float(info.thickness_m));
    derived.insert("n_particles".into(), toml::Value::Integer(info.n_particles as i64));
    derived.insert("n_bonds".into(), toml::Value::Integer(info.n_bonds as i64));
    derived.insert("dt_s".into(), toml::Value::Float(info.dt_s));
    derived.insert("dt_critical_s".into(), toml::Value::Float(info.dt_critical_s));
    derived
        .insert("window_s".into(), toml::Value::Array(info.window_s.iter().map(|v| toml::Value::Float(*v)).collect()));
    let sets: Vec<toml::Value> = lc.overrides.iter().map(|(k, v)| toml::Value::String(format!("{k}={v}"))).collect();
    derived.insert("overrides".into(), toml::Value::Array(sets));
    derived.insert("fingerprint".into(), toml::Value::String(fingerprint(lc)));
    table.insert("derived".into(), toml::Value::Table(derived));
    // The dt actually used, so a rerun of this file is the same run; the checkpoint interval
    // asked for on the command line, so a resume keeps it.
    if let Some(run) = table.get_mut("run").and_then(|r| r.as_table_mut()) {
        run.insert("dt".into(), toml::Value::Float(info.dt_s));
        if let Some(c) = checkpoint {
            run.insert("checkpoint_every".into(), c.to_toml());
        }
    }
    // The element modulus and bond strengths actually used: a calibrated case runs again
    // without calibrating.
    if let Some(m) = table.get_mut("ice").and_then(|i| i.get_mut("material")).and_then(|m| m.as_table_mut()) {
        m.insert("elastic_modulus".into(), toml::Value::Float(info.element_modulus_pa));
        m.insert("bond_normal_strength".into(), toml::Value::Float(info.bond_normal_strength_pa));
        m.insert("bond_shear_strength".into(), toml::Value::Float(info.bond_shear_strength_pa));
        if let Some(toml::Value::Table(targets)) = m.remove("calibrate") {
            keep_as_measured(&mut table, &targets);
        }
    }
    if let Some(c) = &info.calibration
        && let Ok(toml::Value::Table(record)) = toml::Value::try_from(&c.record)
        && let Some(toml::Value::Table(derived)) = table.get_mut("derived")
    {
        derived.insert("calibration".into(), toml::Value::Table(record));
    }
    if let Some(mesh) = table.get_mut("structure").and_then(|s| s.get_mut("mesh")).and_then(|m| m.as_table_mut())
        && let Some(toml::Value::String(f)) = mesh.get("file").cloned()
    {
        let abs = lc.base_dir().join(&f);
        let abs = abs.canonicalize().unwrap_or(abs);
        mesh.insert("file".into(), toml::Value::String(abs.display().to_string()));
    }
    let text = format!(
        "# The case as run by icetank {} (extends, preset and --set applied; [derived] is ignored on input).\n{}",
        env!("CARGO_PKG_VERSION"),
        toml::to_string_pretty(&table).map_err(|e| IoError::Other(format!("cannot write the case as run: {e}")))?
    );
    let p = dir.join("case.toml");
    std::fs::write(&p, text).map_err(|e| IoError::file(&p, e))
}

/// The strengths and modulus a calibration was given are what the basin measured: they stay
/// with the run as `[ice.measured]` (where that does not state them already), so a report, a
/// Lindqvist estimate or the full-scale table read from the run directory keep them.
fn keep_as_measured(table: &mut toml::Table, targets: &toml::Table) {
    let Some(ice) = table.get_mut("ice").and_then(|i| i.as_table_mut()) else { return };
    let measured = ice.entry("measured").or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let Some(measured) = measured.as_table_mut() else { return };
    for (target, key) in [
        ("flexural_strength", "flexural_strength"),
        ("compressive_strength", "compressive_strength"),
        ("elastic_modulus", "modulus"),
    ] {
        if let Some(v) = targets.get(target) {
            measured.entry(key).or_insert_with(|| v.clone());
        }
    }
}

fn drive(
    lc: &LoadedCase,
    world: &mut World,
    plan: &RunPlan,
    warnings: Vec<String>,
    state: RecorderState,
    opts: &RunOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunOutcome, RunError> {
    let dir = &opts.out;
    let dt = world.params.dt;
    let total = ((plan.settle + plan.duration) / dt).ceil() as u64;
    let mut loads = LoadRecorder::open(
        &dir.join("loads.csv"),
        plan.sample_interval,
        state.load_rows,
        state.load_accumulator.clone(),
    )?;
    let mut breaks = BreakRecorder::open(&dir.join("bond_breaks.csv"), state.break_rows)?;
    let mut energy = EnergyRecorder::open(&dir.join("energy.csv"), state.energy_rows, state.energy_reference)?;
    let mut extremes = state.extremes;
    let frame_times_done: Vec<f64> = (0..state.frames_written).map(|k| k as f64 * plan.frame_interval).collect();
    let mut frames = FrameRecorder::open(dir, frame_times_done)?;
    let snap_dir = dir.join("snapshots");
    std::fs::create_dir_all(&snap_dir).map_err(|e| IoError::file(&snap_dir, e))?;
    let mut snapshots_written = state.snapshots_written;
    let title = format!("{} ({})", lc.case.name, lc.preset.as_deref().unwrap_or("as written"));

    let started = Instant::now();
    let wall_before = state.wall_s;
    let steps_at_start = world.steps;
    let mut last_report = Instant::now();
    let mut last_checkpoint_wall = Instant::now();
    let mut last_checkpoint_sim = world.time;
    let interval = opts.checkpoint.unwrap_or(Interval::WallClock(300.0));
    let checkpoint = |world: &World,
                      loads: &mut LoadRecorder,
                      breaks: &mut BreakRecorder,
                      energy: &mut EnergyRecorder,
                      extremes: Extremes,
                      frames: &FrameRecorder,
                      snaps: u64,
                      wall: f64|
     -> Result<(), IoError> {
        loads.flush()?;
        breaks.flush()?;
        energy.flush()?;
        let cp = Checkpoint {
            world: world.clone(),
            recorders: RecorderState {
                load_rows: loads.rows,
                load_accumulator: loads.acc.clone(),
                break_rows: breaks.rows,
                frames_written: frames.times.len() as u64,
                snapshots_written: snaps,
                wall_s: wall,
                energy_rows: energy.rows,
                energy_reference: energy.reference,
                extremes,
            },
        };
        write_checkpoint(dir, &cp)
    };

    let mut stepper = (opts.stepper)(lc.case.run.backend)?;
    // The run reads the bonds, contacts and forces only at samples, frames, snapshots and
    // checkpoints: it syncs the world there.
    stepper.set_lazy(true);
    if opts.profile != Profiling::Off {
        stepper.set_profiling(opts.profile);
        world.timings = Default::default();
    }
    let result: Result<(), RunError> = (|| {
        while world.steps < total {
            let events = Events {
                total,
                stop_after: opts.stop_after_steps,
                guard_every: world.params.guard_every.max(1),
                settle: plan.settle,
                sample: &loads,
                frame: (plan.frame_interval > 0.0)
                    .then_some(frames.times.len() as f64 * plan.frame_interval)
                    .filter(|&next| next <= plan.duration + 0.5 * dt),
                snapshot: plan.snapshot_times.get(snapshots_written as usize).copied(),
                checkpoint: match interval {
                    Interval::Simulated(s) => Some((last_checkpoint_sim, s)),
                    Interval::WallClock(_) => None,
                },
            };
            let (steps, towing) = events.next_chunk(world);
            // Loads accumulate over the tow only: a chunk lies wholly in the settling or in the tow.
            let mut sums = [loads.sums()];
            let into: &mut [LoadSums] = if towing { &mut sums } else { &mut [] };
            stepper.advance(world, steps, into).map_err(RunError::from_stepper)?;
            if towing {
                loads.add_steps(sums[0], steps);
            }
            let t = world.time - plan.settle;
            let new_breaks = world.take_breaks();
            if !new_breaks.is_empty() {
                breaks.record(plan.settle, &new_breaks)?;
            }
            if world.steps.is_multiple_of(world.params.guard_every.max(1)) {
                let seen = stepper.motion_extremes(world).map_err(RunError::from_stepper)?;
                extremes.observe(world, seen, t);
            }
            let in_tow = t > -0.5 * dt;
            let next_frame = frames.times.len() as f64 * plan.frame_interval;
            let frame_due = in_tow
                && plan.frame_interval > 0.0
                && t >= next_frame - 0.5 * dt
                && next_frame <= plan.duration + 0.5 * dt;
            let snapshot_due =
                in_tow && plan.snapshot_times.get(snapshots_written as usize).is_some_and(|&ts| t >= ts - 0.5 * dt);
            if frame_due || snapshot_due {
                stepper.sync(world).map_err(RunError::from_stepper)?;
            }
            if in_tow {
                if energy.reference.is_none() {
                    let held = stepper.energy_state(world).map_err(RunError::from_stepper)?;
                    energy.start(world, held);
                }
                let s = loads.sums();
                if !(s.force.is_finite() && s.moment.is_finite()) {
                    stepper.sync(world).map_err(RunError::from_stepper)?;
                    world.check()?;
                    return Err(IoError::Other(format!(
                        "step {}: the structure load is not finite; the state is unstable (lower run.dt)",
                        world.steps
                    ))
                    .into());
                }
                if loads.close_sample(t, world)? {
                    // The energy balance at the sample: the stepper sums the energy held.
                    let held = stepper.energy_state(world).map_err(RunError::from_stepper)?;
                    energy.record(t, world, held)?;
                }
                if frame_due {
                    world.check()?;
                    frames.write(dir, next_frame, world)?;
                }
                if snapshot_due {
                    let ts = plan.snapshot_times[snapshots_written as usize];
                    world.check()?;
                    let p = snap_dir.join(format!("snapshot_{:02}_t{:06.2}s.png", snapshots_written, ts));
                    crate::plots::plot_snapshot(&p, world, ts, &title)?;
                    snapshots_written += 1;
                }
            }
            let stop_now =
                opts.interrupt.load(Ordering::Relaxed) || opts.stop_after_steps.is_some_and(|s| world.steps >= s);
            let due = match interval {
                Interval::Simulated(s) => world.time - last_checkpoint_sim >= s - 0.5 * dt,
                Interval::WallClock(s) => last_checkpoint_wall.elapsed().as_secs_f64() >= s,
            };
            if due || stop_now {
                stepper.sync(world).map_err(RunError::from_stepper)?;
                checkpoint(
                    world,
                    &mut loads,
                    &mut breaks,
                    &mut energy,
                    extremes,
                    &frames,
                    snapshots_written,
                    wall_before + started.elapsed().as_secs_f64(),
                )?;
                last_checkpoint_wall = Instant::now();
                last_checkpoint_sim = world.time;
            }
            if stop_now {
                return Ok(());
            }
            if last_report.elapsed().as_secs_f64() > 0.2 || world.steps == total {
                let el = started.elapsed().as_secs_f64().max(1e-9);
                progress(&Progress {
                    tow_time: t,
                    duration: plan.duration,
                    steps: world.steps,
                    total_steps: total,
                    steps_per_s: (world.steps - steps_at_start) as f64 / el,
                    broken: world.broken,
                });
                last_report = Instant::now();
            }
        }
        stepper.sync(world).map_err(RunError::from_stepper)?;
        world.check()?;
        Ok(())
    })();
    loads.flush()?;
    breaks.flush()?;
    energy.flush()?;
    if opts.profile != Profiling::Off {
        RunProfile::measure(stepper.as_ref(), world, world.steps - steps_at_start, started.elapsed().as_secs_f64())
            .write(dir)?;
    }
    if let Err(e) = result {
        set_status(dir, &format!("failed: {e}"))?;
        return Err(e);
    }
    if world.steps < total {
        set_status(
            dir,
            &format!(
                "interrupted at step {} of {total}: resume with `icetank run --resume {}`",
                world.steps,
                dir.display()
            ),
        )?;
        return Ok(RunOutcome::Interrupted { steps: world.steps });
    }
    let wall = wall_before + started.elapsed().as_secs_f64();
    let seen = stepper.motion_extremes(world).map_err(RunError::from_stepper)?;
    extremes.observe(world, seen, world.time - plan.settle);
    let held = stepper.energy_state(world).map_err(RunError::from_stepper)?;
    let budget = energy.balance(world, held).map(EnergySummary::from);
    let device = (stepper.backend(), stepper.device());
    let mut summary = summarise(lc, dir, world, plan, warnings, wall, opts.threads, device, budget, extremes)?;
    summary.transferred_bytes = stepper.transferred().map(|(up, down)| [up, down]);
    summary.device_memory_bytes = stepper.device_memory().map(|(allocated, _)| allocated);
    let p = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| IoError::Other(e.to_string()))?;
    std::fs::write(&p, json + "\n").map_err(|e| IoError::file(&p, e))?;
    set_status(dir, "finished")?;
    Ok(RunOutcome::Finished(Box::new(summary)))
}

fn cpu() -> String {
    "cpu".into()
}

/// Makes the stepper of a backend: the program that runs cases chooses which backends it has
/// (the command line has both; a GPU that cannot be opened is its input error).
pub type StepperFactory = fn(Backend) -> Result<Box<dyn Stepper>, RunError>;

/// The factory of a program with the CPU backend only.
pub fn cpu_stepper(backend: Backend) -> Result<Box<dyn Stepper>, RunError> {
    match backend {
        Backend::Cpu => Ok(Box::new(CpuStepper)),
        Backend::Gpu => Err(RunError::Backend("this program was built without the gpu backend".into())),
    }
}

/// What the recorders act on next, to cut the run into chunks that a stepper advances at
/// once: every chunk ends on a step where the step-by-step loop would have acted, found by
/// replaying the clock as the step advances it (time += Δt), so that a chunked run writes the
/// same rows at the same steps.
struct Events<'a> {
    total: u64,
    stop_after: Option<u64>,
    guard_every: u64,
    settle: f64,
    sample: &'a LoadRecorder,
    /// Tow time of the next frame and snapshot, s.
    frame: Option<f64>,
    snapshot: Option<f64>,
    /// Simulated time of the last checkpoint and the interval, s.
    checkpoint: Option<(f64, f64)>,
}

/// Most steps in one chunk: bounds how late an interrupt or a wall-clock checkpoint is seen.
const MAX_CHUNK: u64 = 1000;

impl Events<'_> {
    /// Steps to the next event (at least 1), and whether they are tow steps (the load
    /// recorder adds them) rather than settling ones.
    fn next_chunk(&self, world: &World) -> (u64, bool) {
        let dt = world.params.dt;
        let towing_at = |time: f64| time - self.settle > -0.5 * dt;
        let mut time = world.time;
        let towing = towing_at(time + dt);
        for k in 1..=MAX_CHUNK {
            time += dt;
            let steps = world.steps + k;
            let t = time - self.settle;
            let mut due = steps >= self.total
                || self.stop_after.is_some_and(|s| steps >= s)
                || steps.is_multiple_of(self.guard_every)
                || towing_at(time + dt) != towing
                || self.checkpoint.is_some_and(|(last, every)| time - last >= every - 0.5 * dt);
            if towing {
                // The first tow step ends a chunk: the energy budget starts there.
                due = due
                    || !towing_at(time - dt)
                    || self.sample.sample_ends(t)
                    || self.frame.is_some_and(|next| t >= next - 0.5 * dt)
                    || self.snapshot.is_some_and(|ts| t >= ts - 0.5 * dt);
            }
            if due {
                return (k, towing);
            }
        }
        (MAX_CHUNK, towing)
    }
}

#[allow(clippy::too_many_arguments)]
fn summarise(
    lc: &LoadedCase,
    dir: &Path,
    world: &World,
    plan: &RunPlan,
    mut warnings: Vec<String>,
    wall: f64,
    threads: usize,
    (backend, device): (&str, String),
    energy: Option<EnergySummary>,
    extremes: Extremes,
) -> Result<Summary, IoError> {
    let h = read_loads(&dir.join("loads.csv"))?;
    let choice = crate::report::choose_window(&h, plan.engage, plan.window_given.then_some(plan.window));
    warnings.extend(crate::report::window_before_contact(&h, choice.window_s));
    let rule = peak_rule(&lc.case);
    let report = stats_report(&h, choice.window_s, &rule)?;
    crate::plots::plot_loads_with_peaks(
        &dir.join("loads.png"),
        &h,
        choice.window_s,
        &rule,
        &format!("{} ({}): ice load on the structure", lc.case.name, lc.preset.as_deref().unwrap_or("as written")),
    )?;
    crate::plots::plot_energy(
        &dir.join("energy.png"),
        &crate::report::read_energy(&dir.join("energy.csv"))?,
        &format!("{} ({}): energy budget of the ice", lc.case.name, lc.preset.as_deref().unwrap_or("as written")),
    )?;
    let c = &lc.case;
    let lindqvist = match lindqvist_for_case(c) {
        Ok(l) => Some(l),
        Err(why) => {
            if c.structure.kind == crate::case::StructureKind::WassBow {
                warnings.push(format!("no Lindqvist value: {why}"));
            }
            None
        }
    };
    let full_scale = c.scale.map(|l| FullScale {
        scale: l,
        ice_load_mean_n: report.ice_load_n.mean * l.powi(3),
        ice_load_max_n: report.ice_load_n.max * l.powi(3),
        speed_m_s: c.structure.speed * l.sqrt(),
        thickness_m: c.ice.thickness * l,
    });
    let n = world.particles.len();
    let radius = world.particles.radii.first().copied().unwrap_or(0.0);
    let layers = match (c.ice.layers, c.ice.radius) {
        (Some(k), _) => k,
        (None, Some(r)) => icetank_core::lattice::layers_for_radius(c.ice.thickness, r),
        _ => 0,
    };
    Ok(Summary {
        format_version: RUN_FORMAT,
        case: c.name.clone(),
        preset: lc.preset.clone(),
        seed: c.seed,
        code_version: env!("CARGO_PKG_VERSION").to_string(),
        overrides: lc.overrides.clone(),
        n_particles: n,
        n_bonds: world.bonds.len(),
        radius_m: radius,
        layers,
        thickness_m: icetank_core::lattice::thickness_of(radius, layers),
        dt_s: world.params.dt,
        dt_critical_s: world.critical_time_step(),
        steps: world.steps,
        simulated_s: world.time,
        settle_s: plan.settle,
        wall_s: wall,
        threads,
        backend: backend.to_string(),
        device,
        transferred_bytes: None,
        device_memory_bytes: None,
        kernel: (backend == Backend::Cpu.as_str()).then(|| world.kernel().to_string()),
        particle_steps_per_s: n as f64 * world.steps as f64 / wall.max(1e-9),
        window_s: report.window_s,
        window_rule: choice.rule,
        first_contact_s: choice.first_contact_s,
        first_contact_geometric_s: plan.first_contact,
        peak_rule: rule,
        load: report.load,
        ice_load_n: report.ice_load_n,
        bonds: BondCounts { initial: world.bonds.len(), broken: world.broken },
        n_floes: world.particles.floes.iter().copied().max().unwrap_or(0) as usize,
        ice_concentration: plan.ice_concentration,
        lindqvist,
        full_scale,
        energy,
        elements: ElementExtremes {
            max_speed_m_s: extremes.max_speed.value,
            max_speed_time_s: extremes.max_speed.time_s,
            max_speed_element: extremes.max_speed.element,
            max_height_m: extremes.max_height.value,
            max_height_time_s: extremes.max_height.time_s,
            max_height_element: extremes.max_height.element,
            crushed_away: world.crushed_away().0,
            crushed_mass_kg: world.crushed_away().1,
            crushing_strength_pa: world.material.crushing_strength,
            note: "over the free (unclamped) elements, sampled every 100 steps from the start of the run; \
                   height of the element's centre above the still-water level (negative: every centre stayed below \
                   it); times are tow time"
                .into(),
        },
        units: "SI: m, kg, s, N, N·m, Pa; loads are the force and moment the ice exerts on the structure, moments about its reference point; times are tow time (0 at the start of the tow)".into(),
        warnings,
    })
}

/// The peak rule of a case (`run.peaks`, default: failure events).
pub fn peak_rule(c: &crate::case::Case) -> PeakRule {
    c.run.peaks.as_deref().and_then(PeakRule::by_name).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_calibration_targets_stay_with_the_run_as_what_was_measured() {
        let mut table: toml::Table = toml::from_str("[ice.measured]\nflexural_strength = 33.4e3\n").unwrap();
        let targets: toml::Table =
            toml::from_str("flexural_strength = 30e3\nelastic_modulus = 60e6\nmethod = \"cantilever\"\n").unwrap();
        keep_as_measured(&mut table, &targets);
        let m = table["ice"]["measured"].as_table().unwrap();
        assert_eq!(m["flexural_strength"].as_float(), Some(33.4e3), "a stated measurement is kept");
        assert_eq!(m["modulus"].as_float(), Some(60e6), "the modulus target under its measured name");
        assert!(m.get("compressive_strength").is_none() && m.get("method").is_none());

        let mut bare: toml::Table = toml::from_str("[ice]\nthickness = 0.037\n").unwrap();
        keep_as_measured(&mut bare, &targets);
        assert_eq!(bare["ice"]["measured"]["flexural_strength"].as_float(), Some(30e3));
    }
}
