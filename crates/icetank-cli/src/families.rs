//! `icetank repeat` and `icetank sweep`: families of runs and one comparison.

use crate::{CaseArgs, CliResult, Failure, human_duration, load, progress_bar, set_threads, show};
use clap::Args;
use icetank_core::analysis::stats::student_t_975;
use icetank_io::case::load_case;
use icetank_io::report::{lindqvist_for_case, read_loads};
use icetank_io::runner::{Previous, RunOptions, RunOutcome, Summary, previous_run, resume_case, run_case};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct RepeatArgs {
    case: PathBuf,
    #[command(flatten)]
    case_args: CaseArgs,
    /// Number of runs (seeds first-seed, first-seed + 1, …).
    #[arg(long)]
    seeds: usize,
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    threads: Option<usize>,
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
pub struct SweepArgs {
    case: PathBuf,
    /// --set key=v1,v2,… sweeps that key (exactly one list); other --set are fixed overrides.
    #[command(flatten)]
    case_args: CaseArgs,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    threads: Option<usize>,
    #[arg(long)]
    quiet: bool,
}

pub(crate) fn run_one(path: &Path, args: &CaseArgs, out: PathBuf, threads: usize, quiet: bool) -> CliResult<Summary> {
    let (lc, built) = load(path, args)?;
    let pb = progress_bar(quiet);
    let opts = RunOptions {
        out: out.clone(),
        threads,
        checkpoint: None,
        interrupt: crate::interrupt_flag(),
        stop_after_steps: None,
        stepper: crate::make_stepper,
        profile: icetank_core::stepper::Profiling::Off,
    };
    // A family that was stopped goes on: finished members are reused, stopped ones resumed.
    let outcome = match previous_run(&out, &lc) {
        Some(Previous::Finished(s)) => {
            eprintln!("run {} → {}: finished earlier, reused (delete it to rerun)", lc.case.name, out.display());
            return Ok(*s);
        }
        Some(Previous::Resumable) => {
            eprintln!("run {} → {}: resumed from its checkpoint", lc.case.name, out.display());
            resume_case(&lc, &built.plan, built.info.warnings.clone(), &opts, &mut |p| show(&pb, p))?
        }
        None => {
            eprintln!("run {} → {}", lc.case.name, out.display());
            run_case(&lc, built, &opts, &mut |p| show(&pb, p))?
        }
    };
    pb.finish_and_clear();
    match outcome {
        RunOutcome::Finished(s) => Ok(*s),
        RunOutcome::Interrupted { .. } => Err(Failure::Run(crate::INTERRUPTED.into())),
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, s)
}

fn write_file(path: &Path, text: &str) -> CliResult<()> {
    let mut f = std::fs::File::create(path).map_err(|e| Failure::Run(format!("{}: {e}", path.display())))?;
    f.write_all(text.as_bytes()).map_err(|e| Failure::Run(format!("{}: {e}", path.display())))
}

pub fn cmd_repeat(a: RepeatArgs) -> CliResult<()> {
    if a.seeds == 0 {
        return Err(Failure::Input("--seeds must be at least 1".into()));
    }
    let threads = set_threads(a.threads);
    let lc = load_case(&a.case, a.case_args.preset.as_deref(), &a.case_args.with_backend())?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-repeat", lc.case.name)));
    std::fs::create_dir_all(&out).map_err(|e| Failure::Run(format!("{}: {e}", out.display())))?;
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for k in 0..a.seeds {
        let seed = a.first_seed + k as u64;
        let mut args = a.case_args.clone();
        args.sets.push(format!("seed={seed}"));
        let dir = out.join(format!("seed-{seed}"));
        let s = run_one(&a.case, &args, dir.clone(), threads, a.quiet)?;
        let h = read_loads(&dir.join("loads.csv"))?;
        series.push((
            format!("seed {seed}"),
            h.times.clone(),
            h.components[0].iter().map(|f| -f).collect::<Vec<f64>>(),
        ));
        rows.push((seed, s));
    }
    let means: Vec<f64> = rows.iter().map(|r| r.1.ice_load_n.mean).collect();
    let (m, sd) = mean_std(&means);
    let half =
        if rows.len() > 1 { student_t_975(rows.len() - 1) * sd / (rows.len() as f64).sqrt() } else { f64::INFINITY };
    // Each run has its own window where the case lets the first contact start it (a broken-ice
    // field meets the structure when its floes do): the table gives each; the plot shades them
    // all, from the earliest start to the latest end.
    let starts = rows.iter().map(|r| r.1.window_s[0]);
    let ends = rows.iter().map(|r| r.1.window_s[1]);
    let window = [starts.clone().fold(f64::INFINITY, f64::min), ends.clone().fold(f64::NEG_INFINITY, f64::max)];
    let latest_start = starts.fold(f64::NEG_INFINITY, f64::max);
    let earliest_end = ends.fold(f64::INFINITY, f64::min);
    let mut csv = String::from(
        "seed,mean_n,mean_ci95_lo_n,mean_ci95_hi_n,std_n,max_n,mean_peak_n,broken_bonds,wall_s,window_start_s,window_end_s\n",
    );
    for (seed, s) in &rows {
        let il = &s.ice_load_n;
        let [lo, hi] = ci_or_nan(il.mean_ci95);
        csv += &format!(
            "{seed},{:.6},{lo:.6},{hi:.6},{:.6},{:.6},{},{},{:.1},{:.6},{:.6}\n",
            il.mean,
            il.std,
            il.max,
            optional(il.mean_peak),
            s.bonds.broken,
            s.wall_s,
            s.window_s[0],
            s.window_s[1]
        );
    }
    write_file(&out.join("repeat.csv"), &csv)?;
    let json = serde_json::json!({
        "case": lc.case.name, "preset": a.case_args.preset, "window_s": window,
        "runs": rows.iter().map(|(seed, s)| serde_json::json!({"seed": seed, "mean_n": s.ice_load_n.mean, "mean_ci95_n": s.ice_load_n.mean_ci95, "std_n": s.ice_load_n.std, "max_n": s.ice_load_n.max, "window_s": s.window_s, "window_rule": s.window_rule})).collect::<Vec<_>>(),
        "across_runs": {"mean_n": m, "std_n": sd, "ci95_n": [m - half, m + half], "t_quantile": student_t_975(rows.len().saturating_sub(1))},
        "note": "ice load = the positive resistance -F_x (N) over each run's window (window_s at the top: from the earliest start to the latest end); CI from Student t with n-1 degrees of freedom",
        "wall_s": started.elapsed().as_secs_f64(),
    });
    write_file(&out.join("repeat.json"), &(serde_json::to_string_pretty(&json).unwrap_or_default() + "\n"))?;
    icetank_io::plots::plot_overlay(
        &out.join("repeat.png"),
        &series,
        window,
        &format!("{}: {} seeds", lc.case.name, rows.len()),
        "ice resistance −F_x (N)",
    )?;
    println!("{:>6} {:>12} {:>22} {:>12} {:>12}", "seed", "mean (N)", "95 % of the mean (N)", "std (N)", "max (N)");
    for (seed, s) in &rows {
        let [lo, hi] = ci_or_nan(s.ice_load_n.mean_ci95);
        println!(
            "{seed:>6} {:>12.4} {:>22} {:>12.4} {:>12.4}",
            s.ice_load_n.mean,
            format!("[{lo:.4}, {hi:.4}]"),
            s.ice_load_n.std,
            s.ice_load_n.max
        );
    }
    let span = |lo: f64, hi: f64| if lo == hi { format!("{lo:.3} s") } else { format!("{lo:.3}–{hi:.3} s") };
    let windows = if latest_start == window[0] && earliest_end == window[1] {
        format!("window {:.3}–{:.3} s", window[0], window[1])
    } else {
        format!("each run's window: from {} to {}", span(window[0], latest_start), span(earliest_end, window[1]))
    };
    println!(
        "across {} runs: mean {m:.4} N, std {sd:.4} N, 95% CI [{:.4}, {:.4}] N ({windows}, {} in all)",
        rows.len(),
        m - half,
        m + half,
        human_duration(started.elapsed().as_secs_f64())
    );
    crate::output::run_dir(&out);
    Ok(())
}

pub fn cmd_sweep(a: SweepArgs) -> CliResult<()> {
    let threads = set_threads(a.threads);
    // key=v1,v2 sweeps; key=[a, b] is one TOML array value.
    let is_list =
        |s: &String| s.split_once('=').is_some_and(|(_, v)| v.contains(',') && !v.trim_start().starts_with('['));
    let lists: Vec<&String> = a.case_args.sets.iter().filter(|s| is_list(s)).collect();
    if lists.len() != 1 {
        return Err(Failure::Input("give exactly one --set key=v1,v2,… to sweep".into()));
    }
    let (key, values) =
        lists[0].split_once('=').ok_or_else(|| Failure::Input(format!("--set {}: write key=v1,v2", lists[0])))?;
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).filter(|v| !v.is_empty()).collect();
    let fixed: Vec<String> = a.case_args.with_backend().into_iter().filter(|s| !is_list(s)).collect();
    let lc = load_case(&a.case, a.case_args.preset.as_deref(), &fixed)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sweep-{}", lc.case.name, key.replace('.', "_"))));
    std::fs::create_dir_all(&out).map_err(|e| Failure::Run(format!("{}: {e}", out.display())))?;
    let started = std::time::Instant::now();
    let mut csv =
        String::from("value,mean_n,mean_ci95_lo_n,mean_ci95_hi_n,std_n,max_n,mean_peak_n,lindqvist_n,wall_s\n");
    let mut points = Vec::new();
    let mut reference = Vec::new();
    for v in &values {
        let mut args = a.case_args.clone();
        args.sets = fixed.clone();
        args.sets.push(format!("{key}={v}"));
        let dir = out.join(format!("{}-{v}", key.replace('.', "_")));
        let s = run_one(&a.case, &args, dir, threads, a.quiet)?;
        let x: f64 = v.parse().unwrap_or(f64::NAN);
        let lq = s.lindqvist.as_ref().map(|l| l.result.r_ice_n);
        if let Some(l) = lq {
            reference.push((x, l));
        }
        let il = &s.ice_load_n;
        let [lo, hi] = ci_or_nan(il.mean_ci95);
        csv += &format!(
            "{v},{:.6},{lo:.6},{hi:.6},{:.6},{:.6},{},{},{:.1}\n",
            il.mean,
            il.std,
            il.max,
            optional(il.mean_peak),
            optional(lq),
            s.wall_s
        );
        points.push((x, il.mean, lo, hi));
        println!(
            "{key} = {v}: mean {:.4} N (95 % [{lo:.4}, {hi:.4}]), std {:.4} N{}",
            il.mean,
            il.std,
            lq.map(|l| format!(", Lindqvist {l:.4} N")).unwrap_or_default()
        );
    }
    write_file(&out.join("sweep.csv"), &csv)?;
    let _ = lindqvist_for_case;
    let numeric = points.iter().all(|p| p.0.is_finite());
    if numeric {
        let refr = (!reference.is_empty()).then(|| ("Lindqvist (1989)", reference.clone()));
        icetank_io::plots::plot_sweep(
            &out.join("sweep.png"),
            &points,
            refr,
            &format!("{}: sweep of {key}", lc.case.name),
            key,
        )?;
    }
    println!("{} runs in {}", values.len(), human_duration(started.elapsed().as_secs_f64()));
    crate::output::run_dir(&out);
    Ok(())
}

/// A value that may be missing (no failure peak in the window, no Lindqvist for a cylinder):
/// an empty field when it is.
fn optional(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.6}")).unwrap_or_default()
}

/// A 95 % interval, NaN where the window was too short for one.
fn ci_or_nan(ci: Option<[f64; 2]>) -> [f64; 2] {
    ci.unwrap_or([f64::NAN; 2])
}
