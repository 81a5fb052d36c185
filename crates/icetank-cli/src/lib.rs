//! `icetank`: the numerical ice tank on the command line. Thin: parsing, progress, exit codes.
//! Exit codes: 0 done, 1 the run failed, 2 bad input.
//!
//! The commands live in this library so that the Python package drives exactly the same code:
//! [`main`] is the command line, [`capture`] runs one command and hands back what it would
//! print as its result (the `--json` object, the run directory).

mod bench;
mod calibrate;
mod families;
pub mod output;
mod validate;

use clap::{Args, Parser, Subcommand};
use icetank_core::stepper::Stepper;
use icetank_io::build::{Built, build};
use icetank_io::case::{LoadedCase, load_case};
use icetank_io::checkpoint::Interval;
use icetank_io::runner::{Progress, RunError, RunOptions, RunOutcome, resume_case, run_case};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(
    name = "icetank",
    version,
    about = "A numerical ice tank: bonded-sphere DEM of model ice against towed structures"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `icetank --version`: the version, the commit, the backends compiled in, and the CPU
/// kernels of the bond pass with the one this processor runs.
pub fn long_version() -> String {
    use icetank_core::kernel::Kernel;
    let names = |ks: &[Kernel]| ks.iter().map(|k| k.as_str()).collect::<Vec<_>>().join(", ");
    format!(
        "{}\ncommit: {}\nbackends: cpu, gpu (wgpu on Vulkan, f64 shaders)\nCPU kernels: {} (f64, rayon threads); \
         this processor runs: {}, and uses {}",
        env!("CARGO_PKG_VERSION"),
        env!("ICETANK_GIT_COMMIT"),
        names(&Kernel::ALL),
        names(&Kernel::available()),
        Kernel::detect()
    )
}

/// The parser, with the version text of this processor.
fn parse<I, T>(args: I) -> Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    use clap::{CommandFactory, FromArgMatches};
    let matches = Cli::command().long_version(long_version()).try_get_matches_from(args)?;
    Cli::from_arg_matches(&matches)
}

#[derive(Subcommand)]
enum Command {
    /// Run a case and write its run directory.
    Run(RunArgs),
    /// Validate a case and print what would run.
    Check(CheckArgs),
    /// Recompute the load statistics of a run directory (or of any loads.csv).
    Stats(StatsArgs),
    /// Lindqvist's ice resistance, from a case or from flags.
    Lindqvist(calibrate::LindqvistArgs),
    /// Run a case with N seeds and compare.
    Repeat(families::RepeatArgs),
    /// Run a case over values of one key and compare.
    Sweep(families::SweepArgs),
    /// Throughput of the standard bonded problem.
    Bench(bench::BenchArgs),
    /// Virtual material tests: from micro parameters to flexural and compressive strength.
    Calibrate(calibrate::CalibrateArgs),
    /// Run a validation suite and compare its loads with measured ones (or Lindqvist).
    Validate(validate::ValidateArgs),
}

#[derive(Args, Clone)]
pub struct CaseArgs {
    /// Preset: smoke, quick or paper (as the case defines them).
    #[arg(long)]
    pub preset: Option<String>,
    /// Override a case key, e.g. --set ice.thickness=0.04 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Let a run.dt above the critical time step through.
    #[arg(long)]
    pub force: bool,
    /// Where the step runs (the case key run.backend; docs/gpu.md).
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
}

/// `--backend`: the values of `run.backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// The CPU's threads (the default).
    Cpu,
    /// A Vulkan GPU with 64-bit float shaders.
    Gpu,
}

impl BackendArg {
    pub fn backend(self) -> icetank_io::case::Backend {
        match self {
            BackendArg::Cpu => icetank_io::case::Backend::Cpu,
            BackendArg::Gpu => icetank_io::case::Backend::Gpu,
        }
    }
}

/// `--profile`: what a profile measures (`--profile` alone: `kernels`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileArg {
    /// The host's wall time by part of its work, which costs nothing measurable.
    Host,
    /// The host's, and on the GPU each kernel's time on the device's clock: each dispatch
    /// then becomes a pass of its own, which costs the GPU a little.
    Kernels,
}

impl ProfileArg {
    pub fn profiling(self) -> icetank_core::stepper::Profiling {
        match self {
            ProfileArg::Host => icetank_core::stepper::Profiling::Host,
            ProfileArg::Kernels => icetank_core::stepper::Profiling::Kernels,
        }
    }
}

impl CaseArgs {
    /// The overrides, with `--backend` as the last of them (`run.backend`).
    pub fn with_backend(&self) -> Vec<String> {
        let mut sets = self.sets.clone();
        if let Some(b) = self.backend {
            sets.push(format!("run.backend=\"{}\"", b.backend().as_str()));
        }
        sets
    }
}

#[derive(Args)]
struct RunArgs {
    /// The case file (not needed with --resume).
    case: Option<PathBuf>,
    #[command(flatten)]
    case_args: CaseArgs,
    /// Run directory (default runs/<case name>[-<preset>]).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Continue a stopped run from its latest checkpoint.
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// Checkpoint interval: simulated seconds (0.5) or wall clock (30s, 10min).
    #[arg(long)]
    checkpoint_every: Option<String>,
    /// Stop after this many steps, as if interrupted (for testing resume).
    #[arg(long, hide = true)]
    stop_after_steps: Option<u64>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Measure where the wall time goes: profile.json in the run directory, and a table at
    /// the end (on the GPU, `kernels` times each kernel on the device's clock; docs/gpu.md).
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "kernels", require_equals = true)]
    profile: Option<ProfileArg>,
}

#[derive(Args)]
struct CheckArgs {
    case: PathBuf,
    #[command(flatten)]
    case_args: CaseArgs,
    /// One JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct StatsArgs {
    /// Run directory, or a directory holding only a loads.csv.
    dir: PathBuf,
    /// Window T0:T1 in s of tow time (default: the run's window; for a bare loads.csv, from
    /// the first contact, or the first nonzero load, to the end).
    #[arg(long)]
    window: Option<String>,
    /// How peaks are found: drop (failure events: the load falls to half a peak within
    /// 0.1 s; the default) or prominence (the former rule).
    #[arg(long)]
    peaks: Option<String>,
    /// Also draw the load history with the window, the mean and the peaks found into this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// The message of the [`Failure::Run`] a run stopped by [`interrupt`] ends in.
pub const INTERRUPTED: &str = "interrupted";

/// A failure with its exit code.
#[derive(Debug)]
pub enum Failure {
    Input(String),
    Run(String),
}

impl From<icetank_io::IoError> for Failure {
    fn from(e: icetank_io::IoError) -> Self {
        if e.is_input() { Failure::Input(e.to_string()) } else { Failure::Run(e.to_string()) }
    }
}

impl From<icetank_io::CaseError> for Failure {
    fn from(e: icetank_io::CaseError) -> Self {
        Failure::Input(e.to_string())
    }
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        match e {
            RunError::Io(e) => e.into(),
            // No GPU that qualifies, or a case the backend does not simulate: the input's to fix.
            RunError::Backend(e) => Failure::Input(e),
            e => Failure::Run(e.to_string()),
        }
    }
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Run(format!("{e:#}"))
    }
}

pub type CliResult<T> = std::result::Result<T, Failure>;

/// The command line: parses `args` (the program name first), runs the command, and gives the
/// exit code: 0 done, 1 the run failed, 2 bad input. Ctrl-C writes a checkpoint and stops
/// (see [`interrupt`]).
pub fn main<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    INSTALL_SIGNAL_HANDLER.store(true, Ordering::SeqCst);
    let cli = parse(args).unwrap_or_else(|e| e.exit());
    match dispatch(cli) {
        Ok(()) => 0,
        Err(Failure::Input(m)) => {
            eprintln!("error: {m}");
            2
        }
        Err(Failure::Run(m)) => {
            eprintln!("error: {m}");
            1
        }
    }
}

/// Runs one command given as its words (without the program name), and returns what it gives
/// as its result instead of printing it: the `--json` object of `check`, `stats`, `lindqvist`,
/// `calibrate` and `bench`, and the directory of `run`, `repeat`, `sweep` and `validate`. Bad
/// words are a [`Failure::Input`] with clap's message. No signal handler is installed: the
/// caller stops a run by setting [`interrupt`].
pub fn capture<I, T>(args: I) -> CliResult<output::Captured>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let words = std::iter::once(std::ffi::OsString::from("icetank")).chain(args.into_iter().map(Into::into));
    let cli = parse(words).map_err(|e| {
        // clap's first paragraph (what is wrong, and the valid values where it knows them).
        let text = e.render().to_string();
        let first = text.split("\n\n").next().unwrap_or("").trim();
        Failure::Input(first.strip_prefix("error: ").unwrap_or(first).to_string())
    })?;
    output::capturing(|| dispatch(cli))
}

fn dispatch(cli: Cli) -> CliResult<()> {
    match cli.command {
        Command::Run(a) => cmd_run(a),
        Command::Check(a) => cmd_check(a),
        Command::Stats(a) => cmd_stats(a),
        Command::Lindqvist(a) => calibrate::cmd_lindqvist(a),
        Command::Repeat(a) => families::cmd_repeat(a),
        Command::Sweep(a) => families::cmd_sweep(a),
        Command::Bench(a) => bench::cmd_bench(a),
        Command::Calibrate(a) => calibrate::cmd_calibrate(a),
        Command::Validate(a) => validate::cmd_validate(a),
    }
}

pub fn set_threads(threads: Option<usize>) -> usize {
    let n = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
    n
}

pub fn load(path: &Path, a: &CaseArgs) -> CliResult<(LoadedCase, Built)> {
    let lc = load_case(path, a.preset.as_deref(), &a.with_backend())?;
    let (radius, layers) = icetank_io::build::resolution(&lc.case);
    let pending = icetank_io::material::pending_calibration(&lc.case, radius, layers);
    // The calibration runs here, with its progress, and fills the cache the build then reads.
    if let Some(cache) = &pending {
        let tests = match lc.case.ice.material.calibrate.and_then(|t| t.elastic_modulus) {
            None => "virtual bending and compression tests, a few minutes",
            Some(_) => {
                "virtual bending, compression and plate-deflection tests (the plate fits E_p), up to an hour \
                 and more"
            }
        };
        eprintln!(
            "calibrating the ice material at {layers} layers (R = {radius:.4} m) on the {} backend: {tests}; the \
             result is cached in {}",
            lc.case.run.backend.as_str(),
            cache.display()
        );
        // On the case's own backend: a GPU that cannot be opened is refused here, as the run's.
        let mut stepper = make_stepper(lc.case.run.backend).map_err(|e| Failure::Input(e.to_string()))?;
        let mut report = calibrate::progress(std::time::Instant::now());
        icetank_io::material::resolve_bonds_reporting(&lc.case, radius, layers, stepper.as_mut(), &mut report)?;
    }
    let mut built = build(&lc, a.force)?;
    if let Some(c) = built.info.calibration.as_mut() {
        c.from_cache = pending.is_none();
    }
    Ok((lc, built))
}

fn default_out(lc: &LoadedCase) -> PathBuf {
    let name = match &lc.preset {
        Some(p) => format!("{}-{p}", lc.case.name),
        None => lc.case.name.clone(),
    };
    PathBuf::from("runs").join(name)
}

pub fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(1000);
    pb.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {wide_bar} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

pub fn show(pb: &ProgressBar, p: &Progress) {
    let frac = p.steps as f64 / p.total_steps.max(1) as f64;
    pb.set_position((frac * 1000.0) as u64);
    let eta = if p.steps_per_s > 0.0 { (p.total_steps - p.steps) as f64 / p.steps_per_s } else { 0.0 };
    pb.set_message(format!(
        "t = {:.2}/{:.2} s | {:.0} steps/s | ETA {} | broken bonds {}",
        p.tow_time,
        p.duration,
        p.steps_per_s,
        human_duration(eta),
        p.broken
    ));
}

pub fn human_duration(s: f64) -> String {
    if s < 60.0 {
        format!("{s:.0} s")
    } else if s < 3600.0 {
        format!("{:.0} min {:.0} s", (s / 60.0).floor(), s % 60.0)
    } else {
        format!("{:.0} h {:.0} min", (s / 3600.0).floor(), (s % 3600.0) / 60.0)
    }
}

/// Whether [`main`] runs: only the command line takes over SIGINT; a host process (Python)
/// keeps its own handler and sets [`interrupt`] itself.
static INSTALL_SIGNAL_HANDLER: AtomicBool = AtomicBool::new(false);

/// The process's one stop request: a run that sees it set writes a checkpoint and its outputs
/// and stops ([`RunOutcome::Interrupted`]); a family of runs stops after that run.
pub fn interrupt() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicBool::new(false))).clone()
}

fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = interrupt();
    if !INSTALL_SIGNAL_HANDLER.load(Ordering::SeqCst) {
        return flag;
    }
    let f = flag.clone();
    let _ = ctrlc::set_handler(move || {
        if f.swap(true, Ordering::SeqCst) {
            eprintln!("\nsecond interrupt: stopping without a checkpoint");
            std::process::exit(130);
        }
        eprintln!("\ninterrupt: writing a checkpoint and the outputs so far (press Ctrl-C again to quit at once)");
    });
    flag
}

fn cmd_run(a: RunArgs) -> CliResult<()> {
    let threads = set_threads(a.threads);
    let checkpoint = match &a.checkpoint_every {
        Some(s) => Some(Interval::parse_str(s).map_err(|m| Failure::Input(format!("--checkpoint-every: {m}")))?),
        None => None,
    };
    let interrupt = interrupt_flag();
    let pb = progress_bar(a.quiet);
    let outcome;
    let out;
    // The warnings said on the terminal before the run; the summary's others come after it.
    let mut said: Vec<String> = Vec::new();
    if let Some(dir) = &a.resume {
        let case_path = dir.join("case.toml");
        if !case_path.exists() {
            return Err(Failure::Input(format!("{}: no case.toml: is this a run directory?", dir.display())));
        }
        if a.case.is_some() || a.case_args.preset.is_some() || !a.case_args.sets.is_empty() {
            return Err(Failure::Input(format!(
                "--resume continues the case as {} holds it: give no case file, --preset or --set with it \
                 (--backend, --threads and --checkpoint-every apply)",
                case_path.display()
            )));
        }
        let as_run = load_case(&case_path, None, &[])?;
        let ran_on = as_run.case.run.backend;
        let (lc, switched) = match a.case_args.backend.map(BackendArg::backend) {
            Some(b) if b != ran_on => (load_case(&case_path, None, &a.case_args.with_backend())?, Some(b)),
            _ => (as_run, None),
        };
        let mut built = build(&lc, true)?;
        if let Some(b) = switched {
            let w = format!(
                "resumed on the {} backend a run that ran on the {} one: the two differ at the rounding level, so \
                 from the checkpoint on this run is not bit-identical to one that never stopped",
                b.as_str(),
                ran_on.as_str()
            );
            eprintln!("warning: {w}");
            said.push(w.clone());
            built.info.warnings.push(w);
        }
        let checkpoint =
            checkpoint.or_else(|| lc.case.run.checkpoint_every.as_ref().and_then(|v| Interval::parse(v).ok()));
        let opts = RunOptions {
            out: dir.clone(),
            threads,
            checkpoint,
            interrupt,
            stop_after_steps: a.stop_after_steps,
            stepper: make_stepper,
            profile: a.profile.map_or(icetank_core::stepper::Profiling::Off, ProfileArg::profiling),
        };
        outcome = resume_case(&lc, &built.plan, built.info.warnings.clone(), &opts, &mut |p| show(&pb, p))?;
        out = dir.clone();
    } else {
        let Some(case) = &a.case else {
            return Err(Failure::Input("give a case file (icetank run CASE.toml) or --resume DIR".into()));
        };
        let (lc, built) = load(case, &a.case_args)?;
        for w in &built.info.warnings {
            eprintln!("warning: {w}");
        }
        said.clone_from(&built.info.warnings);
        out = a.out.clone().unwrap_or_else(|| default_out(&lc));
        let checkpoint =
            checkpoint.or_else(|| lc.case.run.checkpoint_every.as_ref().and_then(|v| Interval::parse(v).ok()));
        let opts = RunOptions {
            out: out.clone(),
            threads,
            checkpoint,
            interrupt,
            stop_after_steps: a.stop_after_steps,
            stepper: make_stepper,
            profile: a.profile.map_or(icetank_core::stepper::Profiling::Off, ProfileArg::profiling),
        };
        eprintln!(
            "{}: {} elements, {} bonds, dt = {:.3e} s, {} steps, {} thread(s)",
            lc.case.name, built.info.n_particles, built.info.n_bonds, built.info.dt_s, built.info.steps, threads
        );
        outcome = run_case(&lc, built, &opts, &mut |p| show(&pb, p))?;
    }
    pb.finish_and_clear();
    if a.profile.is_some() {
        output::print_run_profile(&out);
    }
    match outcome {
        RunOutcome::Finished(s) => {
            eprintln!(
                "finished: {:.1} s simulated in {} ({:.3e} particle-steps/s); ice load mean {:.3} N, max {:.3} N; {} of {} bonds broken",
                s.simulated_s,
                human_duration(s.wall_s),
                s.particle_steps_per_s,
                s.ice_load_n.mean,
                s.ice_load_n.max,
                s.bonds.broken,
                s.bonds.initial
            );
            for w in s.warnings.iter().filter(|w| !said.contains(w)) {
                eprintln!("warning: {w}");
            }
            output::run_dir(&out);
            Ok(())
        }
        RunOutcome::Interrupted { steps } => {
            eprintln!(
                "stopped at step {steps}; checkpoint written. Resume with: icetank run --resume {}",
                out.display()
            );
            output::run_dir(&out);
            Err(Failure::Run(INTERRUPTED.into()))
        }
    }
}

/// Wall time of one steady-state step, s: after the first build of lists and 30 warm-up
/// steps, the median of five batches of at least 0.2 s each (the first steps cost several
/// times a steady one; the median keeps one batch slowed by another process from setting the
/// figure).
/// The steppers of this program: the CPU's, and the GPU's (a GPU that cannot be opened is an
/// input error naming every adapter found and what it lacks).
pub fn make_stepper(backend: icetank_io::case::Backend) -> Result<Box<dyn Stepper>, RunError> {
    match backend {
        icetank_io::case::Backend::Cpu => icetank_io::runner::cpu_stepper(backend),
        icetank_io::case::Backend::Gpu => Ok(Box::new(gpu_stepper()?)),
    }
}

fn gpu_stepper() -> Result<icetank_gpu::GpuStepper, RunError> {
    let gpu = icetank_gpu::Gpu::open().map_err(|e| RunError::Backend(e.to_string()))?;
    icetank_gpu::GpuStepper::new(gpu).map_err(RunError::from_stepper)
}

/// The GPU a stepper runs on, and the device memory a run of the world takes there.
pub(crate) struct GpuInfo {
    pub adapter: icetank_gpu::AdapterReport,
    pub plan: icetank_gpu::MemoryPlan,
    /// The largest buffer the device binds, bytes.
    pub binding_limit: u64,
}

/// The stepper of `backend` for `world`, with the GPU's adapter and the device memory a run
/// of the world takes on it. A GPU that does not qualify, or a world whose largest buffer the
/// GPU cannot bind, is an input error that says which and why.
pub(crate) fn open_stepper(
    backend: icetank_io::case::Backend,
    world: &icetank_core::World,
) -> CliResult<(Box<dyn Stepper>, Option<GpuInfo>)> {
    let input = |e: RunError| Failure::Input(e.to_string());
    match backend {
        icetank_io::case::Backend::Cpu => Ok((make_stepper(backend).map_err(input)?, None)),
        icetank_io::case::Backend::Gpu => {
            let stepper = gpu_stepper().map_err(input)?;
            let info = GpuInfo {
                adapter: stepper.adapter().clone(),
                plan: icetank_gpu::GpuStepper::memory_plan(world),
                binding_limit: stepper.binding_limit(),
            };
            if let Some(why) = too_large(&info, world.particles.len()) {
                return Err(Failure::Input(why));
            }
            Ok((Box::new(stepper), Some(info)))
        }
    }
}

/// Why a world of `elements` cannot run on the GPU of `info`, where its largest buffer is more
/// than one buffer may bind there.
fn too_large(info: &GpuInfo, elements: usize) -> Option<String> {
    let (name, bytes) = info.plan.largest();
    (bytes > info.binding_limit)
        .then(|| icetank_gpu::stepper::too_large(&info.adapter.name, name, bytes, info.binding_limit, elements))
}

/// Seconds per step of `w` on `stepper`, the median of five timed batches after a warm-up.
/// At least 90 steps run, minutes at paper scale on a software GPU: a spinner on the terminal
/// says so meanwhile (nothing when stderr is not a terminal).
pub(crate) fn steady_step_time(mut w: icetank_core::World, stepper: &mut dyn Stepper) -> CliResult<f64> {
    let fail = |e: icetank_core::stepper::StepperError| Failure::Run(format!("the first steps already fail: {e}"));
    let spinner = ProgressBar::new_spinner().with_message(format!(
        "timing the step of {} elements on {} for the run-time estimate",
        w.particles.len(),
        stepper.device()
    ));
    spinner.enable_steady_tick(std::time::Duration::from_millis(200));
    let per_step = median_step_time(&mut w, stepper).map_err(fail);
    spinner.finish_and_clear();
    per_step
}

fn median_step_time(
    w: &mut icetank_core::World,
    stepper: &mut dyn Stepper,
) -> Result<f64, icetank_core::stepper::StepperError> {
    w.prepare();
    let mut loads = vec![icetank_core::stepper::LoadSums::default(); w.structures.len()];
    stepper.advance(w, 30, &mut loads)?;
    let t = std::time::Instant::now();
    stepper.advance(w, 10, &mut loads)?;
    let first = t.elapsed().as_secs_f64() / 10.0;
    let batch = ((0.2 / first.max(1e-9)).ceil() as u64).clamp(10, 100_000);
    let mut times = Vec::new();
    for _ in 0..5 {
        let t = std::time::Instant::now();
        stepper.advance(w, batch, &mut loads)?;
        times.push(t.elapsed().as_secs_f64() / batch as f64);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[2])
}

fn cmd_check(a: CheckArgs) -> CliResult<()> {
    let (lc, built) = load(&a.case, &a.case_args)?;
    let backend = lc.case.run.backend;
    let (mut stepper, gpu) = open_stepper(backend, &built.world)?;
    let per_step = steady_step_time(built.world.clone(), stepper.as_mut())?;
    let estimate = per_step * built.info.steps as f64;
    let i = &built.info;
    if a.json {
        let mut v = serde_json::to_value(i).map_err(|e| Failure::Run(e.to_string()))?;
        v["backend"] = serde_json::json!(backend.as_str());
        if let Some(g) = &gpu {
            let a = &g.adapter;
            v["gpu"] = serde_json::json!({"adapter": a.name, "backend": a.backend, "device_type": a.device_type,
                "driver": a.driver, "device_memory_bytes": g.plan.total(), "largest_buffer": g.plan.largest().0,
                "largest_buffer_bytes": g.plan.largest().1, "binding_limit_bytes": g.binding_limit,
                "buffers": g.plan.buffers.iter().map(|(name, bytes)| serde_json::json!({"name": name, "bytes": bytes}))
                    .collect::<Vec<_>>()});
        }
        v["case"] = serde_json::json!(lc.case.name);
        v["preset"] = serde_json::json!(lc.preset);
        v["estimated_run_s"] = serde_json::json!(estimate);
        v["window_given"] = serde_json::json!(built.plan.window_given);
        v["threads"] = serde_json::json!(rayon::current_num_threads());
        v["full_scale"] = serde_json::json!(icetank_io::report::full_scale_inputs(&lc.case));
        return output::json(&v);
    }
    println!("case {} ({}): valid", lc.case.name, lc.preset.as_deref().unwrap_or("as written"));
    println!(
        "  elements      {} (radius {:.4} m, {} layers, lattice thickness {:.4} m)",
        i.n_particles, i.radius_m, i.layers, i.thickness_m
    );
    if i.n_floes > 0 {
        println!("  floes         {} at concentration {:.3}", i.n_floes, i.ice_concentration.unwrap_or(0.0));
    }
    println!("  bonds         {}", i.n_bonds);
    println!("  time step     {:.3e} s (critical estimate {:.3e} s)", i.dt_s, i.dt_critical_s);
    println!("  steps         {} ({} s settle + {} s tow)", i.steps, built.plan.settle, built.plan.duration);
    let how = match (i.first_contact_s, built.plan.window_given) {
        (Some(t), true) => format!(
            "given by run.window; first contact at {t:.2} s, fully engaged at {:.2} s: geometric estimate",
            i.fully_in_ice_s
        ),
        (None, true) => "given by run.window; the structure never reaches the ice".into(),
        (Some(t), false) => format!(
            "first contact at {t:.2} s, fully engaged at {:.2} s: geometric estimate; the run starts the window at \
             the first contact it sees plus {:.2} s, or at that contact where the tow ends before then",
            i.fully_in_ice_s, i.engage_s
        ),
        (None, false) => "the structure never reaches the ice: the second half of the tow".into(),
    };
    println!("  window        {:.2}–{:.2} s of tow time ({how})", i.window_s[0], i.window_s[1]);
    println!("  l_c           {:.3} m (E = {:e} Pa)", i.characteristic_length_m, i.characteristic_modulus_pa);
    for (name, d) in &i.clamp_distances_m {
        println!("  clamp         {name}: {d:.3} m from the path ({:.1} l_c)", d / i.characteristic_length_m);
    }
    match &i.calibration {
        None => println!(
            "  bond strength σ_b^n = {:.4e} Pa, σ_b^s = {:.4e} Pa (as given)",
            i.bond_normal_strength_pa, i.bond_shear_strength_pa
        ),
        Some(c) => {
            let r = &c.record;
            let method = match lc.case.ice.material.calibrate.map(|t| t.method).unwrap_or_default() {
                icetank_io::case::CalibrationMethod::Cantilever => "the in-situ cantilever",
                icetank_io::case::CalibrationMethod::ThreePoint => "three-point bending in air",
            };
            println!(
                "  bond strength σ_b^n = {:.4e} Pa, σ_b^s = {:.4e} Pa, calibrated by {method} at {} layers in {} \
                 iteration(s) ({}: {})",
                r.bond_normal_strength_pa,
                r.bond_shear_strength_pa,
                r.layers,
                r.iterations,
                if c.from_cache { "cached" } else { "ran now, cached" },
                c.cache_file.display()
            );
            let target = |v: Option<f64>| v.map_or("no target".to_string(), |t| format!("target {t:.4e} Pa"));
            println!("    virtual σ_f   {:.4e} Pa ({})", r.flexural_pa, target(r.target_flexural_pa));
            if let Some(sc) = r.compressive_pa {
                println!("    virtual σ_c   {:.4e} Pa ({})", sc, target(r.target_compressive_pa));
            }
            if let Some(e) = r.target_modulus_pa {
                println!(
                    "    virtual E     {:.4e} Pa (target {e:.4e} Pa), with the element modulus E_p fitted to {:.4e} Pa",
                    r.modulus_pa, r.element_modulus_pa
                );
            }
        }
    }
    let m = &lc.case.ice.material;
    match lc.case.ice.crushing_strength_from() {
        Some((s, key)) => println!(
            "  crushing      σ_cr = {s:.4e} Pa ({key}): contacts carry at most σ_cr π R² = {:.3} N, elements \
             crushed to R/2 leave the ice",
            s * std::f64::consts::PI * i.radius_m * i.radius_m
        ),
        None if !m.crushing => println!("  crushing      off (ice.material.crushing = false): elastic elements"),
        None => println!(
            "  crushing      none: no compressive strength given (ice.measured.compressive_strength, \
             ice.material.calibrate.compressive_strength or ice.material.crushing_strength), the elements are elastic"
        ),
    }
    println!("  memory        about {:.0} MB", i.memory_bytes as f64 / 1e6);
    match &gpu {
        None => {
            println!("  run time      about {} on {} thread(s)", human_duration(estimate), rayon::current_num_threads())
        }
        Some(g) => {
            println!("  backend       gpu: {}", g.adapter);
            println!(
                "  GPU memory    about {:.0} MB ({:.0} bytes an element); the largest buffer, {}, takes {:.0} MB of \
                 the {:.0} MB one buffer may bind",
                g.plan.total() as f64 / 1e6,
                g.plan.total() as f64 / i.n_particles.max(1) as f64,
                g.plan.largest().0,
                g.plan.largest().1 as f64 / 1e6,
                g.binding_limit as f64 / 1e6
            );
            println!("  run time      about {} on the GPU", human_duration(estimate));
        }
    }
    if let Some(rows) = icetank_io::report::full_scale_inputs(&lc.case) {
        println!(
            "  full scale    λ = {} (Froude–Cauchy: lengths and stresses × λ, speeds and times × √λ)",
            lc.case.scale.unwrap_or(1.0)
        );
        for r in rows {
            println!(
                "    {:<32} {:>10} {:<3} model → {:>10} {} full",
                r.name,
                sig(r.model),
                r.unit,
                sig(r.full),
                r.unit
            );
        }
    }
    for w in &i.warnings {
        println!("  warning: {w}");
    }
    Ok(())
}

/// Four significant digits, without exponent for everyday magnitudes.
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor() as i32;
    if (-3..7).contains(&mag) { format!("{:.*}", (3 - mag).max(0) as usize, v) } else { format!("{v:.3e}") }
}

fn parse_window(s: &str) -> CliResult<[f64; 2]> {
    let bad = || Failure::Input(format!("--window {s}: give T0:T1 in seconds, e.g. 5:35"));
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let (a, b): (f64, f64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    if a < b { Ok([a, b]) } else { Err(bad()) }
}

fn cmd_stats(a: StatsArgs) -> CliResult<()> {
    let loads = a.dir.join("loads.csv");
    if !loads.exists() {
        return Err(Failure::Input(format!("{}: no loads.csv here", a.dir.display())));
    }
    let h = icetank_io::report::read_loads(&loads).map_err(|e| Failure::Input(e.to_string()))?;
    let summary = std::fs::read_to_string(a.dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let window = match &a.window {
        Some(w) => parse_window(w)?,
        None => match summary.as_ref().and_then(|v| Some([v["window_s"][0].as_f64()?, v["window_s"][1].as_f64()?])) {
            Some(w) => w,
            None => icetank_io::report::choose_window(&h, 0.0, None).window_s,
        },
    };
    let rule = match &a.peaks {
        Some(name) => icetank_core::analysis::stats::PeakRule::by_name(name)
            .ok_or_else(|| Failure::Input(format!("--peaks {name}: give drop or prominence")))?,
        None => summary.as_ref().and_then(|v| serde_json::from_value(v["peak_rule"].clone()).ok()).unwrap_or_default(),
    };
    let r = icetank_io::report::stats_report(&h, window, &rule).map_err(|e| Failure::Input(e.to_string()))?;
    let warnings: Vec<String> = icetank_io::report::window_before_contact(&h, window).into_iter().collect();
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    if let Some(png) = &a.plot {
        let name = summary
            .as_ref()
            .and_then(|v| Some(format!("{} ({})", v["case"].as_str()?, v["preset"].as_str().unwrap_or("as written"))));
        let title = format!(
            "{}: ice load, peaks by the {} rule",
            name.unwrap_or_else(|| a.dir.display().to_string()),
            rule.name()
        );
        icetank_io::plots::plot_loads_with_peaks(png, &h, window, &rule, &title)
            .map_err(|e| Failure::Run(e.to_string()))?;
    }
    if a.json {
        let mut v = serde_json::to_value(&r).map_err(|e| Failure::Run(e.to_string()))?;
        v["warnings"] = serde_json::json!(warnings);
        return output::json(&v);
    }
    println!(
        "window {:.3}–{:.3} s, {} samples; peaks: {}",
        r.window_s[0],
        r.window_s[1],
        r.samples,
        r.peak_rule.name()
    );
    let ci = |c: Option<[f64; 2]>| c.map(|[lo, hi]| format!("[{lo:.4}, {hi:.4}]")).unwrap_or_else(|| "-".into());
    println!(
        "{:<4} {:>12} {:>24} {:>12} {:>12} {:>12} {:>12} {:>8} {:>10}",
        "", "mean", "95 % of the mean", "std", "max", "min", "mean peak", "peaks", "f_dom (Hz)"
    );
    for (name, s) in &r.load {
        let unit = if name.starts_with('f') { "N" } else { "N·m" };
        println!(
            "{:<4} {:>12.4} {:>24} {:>12.4} {:>12.4} {:>12.4} {:>12} {:>8} {:>10.3}  {unit}",
            name,
            s.mean,
            ci(s.mean_ci95),
            s.std,
            s.max,
            s.min,
            s.mean_peak.map_or_else(|| "-".into(), |p| format!("{p:.4}")),
            s.n_peaks,
            s.dominant_frequency_hz
        );
    }
    let il = &r.ice_load_n;
    println!(
        "ice load (−F_x): mean {:.4} N (95 % interval of the mean {} N), max {:.4} N, mean peak {}, std {:.4} N",
        il.mean,
        ci(il.mean_ci95),
        il.max,
        il.mean_peak.map_or_else(|| "none (no failure peak in the window)".into(), |p| format!("{p:.4} N")),
        il.std
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_captured_command_hands_back_its_json_and_bad_words_are_input_errors() {
        let words = [
            "lindqvist",
            "--thickness=0.03",
            "--flexural-strength=5e5",
            "--modulus=2e9",
            "--breadth=1",
            "--stem-angle=30",
            "--waterline-angle=20",
            "--friction=0.1",
            "--speed=1",
            "--json",
        ];
        let c = capture(words).unwrap_or_else(|_| panic!("lindqvist runs"));
        let v = c.json.expect("lindqvist --json gives an object");
        let (rc, rb, total) =
            (v["r_c_n"].as_f64().unwrap(), v["r_b_n"].as_f64().unwrap(), v["r_ice_n"].as_f64().unwrap());
        assert!(rc > 0.0 && rb > 0.0 && total > rc + rb, "{v}");
        assert!(c.dir.is_none());
        match capture(["bench", "--particles=-5"]) {
            Err(Failure::Input(m)) => {
                assert!(m.starts_with("invalid value '-5' for '--particles"), "{m}");
                assert!(!m.contains("For more information"), "{m}");
            }
            _ => panic!("a negative element count is bad input"),
        }
    }

    #[test]
    fn a_case_whose_largest_buffer_does_not_bind_is_refused_with_the_elements_that_fit() {
        let adapter = icetank_gpu::AdapterReport {
            name: "a small GPU".into(),
            backend: "Vulkan".into(),
            device_type: "discrete GPU".into(),
            driver: "test".into(),
            lacks: Vec::new(),
        };
        let plan = icetank_gpu::MemoryPlan {
            buffers: vec![("BondBend".into(), 300_000_000), ("Bonds' state".into(), 200_000_000)],
        };
        let info = GpuInfo { adapter, plan, binding_limit: 134_217_728 };
        let why = too_large(&info, 1_000_000).expect("a 300 MB buffer does not bind in 134 MB");
        assert!(why.contains("BondBend buffer takes 300 MB") && why.contains("at most 134 MB"), "{why}");
        assert!(why.contains("about 447392 elements fit, the case has 1000000"), "{why}");
        assert!(
            too_large(&GpuInfo { binding_limit: 300_000_000, ..info }, 1_000_000).is_none(),
            "a buffer at the limit binds"
        );
    }
}
