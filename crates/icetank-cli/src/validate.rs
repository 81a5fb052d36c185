//! `icetank validate`: a suite of cases against the basin's measured loads (or Lindqvist), in
//! one command (docs/validation.md).

use crate::families::run_one;
use crate::{CaseArgs, CliResult, Failure, human_duration, load, set_threads, steady_step_time};
use clap::Args;
use icetank_io::case::load_case;
use icetank_io::plots::{ComparedPoint, plot_parity, plot_trends};
use icetank_io::report::lindqvist_for_case;
use icetank_io::runner::{Previous, previous_run};
use icetank_io::validation::{
    Component, MeasuredRow, Reference, Row, Statistic, Suite, compare, load_suite, read_measured, simulated,
    table_number,
};
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct ValidateArgs {
    /// The suite (e.g. cases/cssrc/suite.toml).
    suite: PathBuf,
    /// Preset of every case: smoke, quick or paper.
    #[arg(long)]
    preset: Option<String>,
    /// The measured loads: CSV with the columns test,statistic,value,unit[,source][,component]
    /// (statistic: mean, mean_peak, max or std; of the ice load −F_x unless component names
    /// fx … mz). Replaces the suite's reference.
    #[arg(long)]
    measured: Option<PathBuf>,
    /// Output folder (default runs/<suite>-validation[-<preset>]); each test runs in a
    /// subfolder named by its id, and finished runs there are reused.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Where every test runs (the case key run.backend; docs/gpu.md).
    #[arg(long, value_enum)]
    backend: Option<crate::BackendArg>,
    /// Override a case key in every test, after the suite's own (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// List what would run, what is finished, and the estimated cost; run nothing.
    #[arg(long)]
    dry_run: bool,
    /// With --dry-run: one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

/// One test of the suite, loaded.
struct Planned {
    id: String,
    group: String,
    case_path: PathBuf,
    args: CaseArgs,
    lc: icetank_io::case::LoadedCase,
    dir: PathBuf,
    varied: Option<f64>,
    statistic: Statistic,
    component: Component,
    reference: Option<(f64, String)>,
}

pub fn cmd_validate(a: ValidateArgs) -> CliResult<()> {
    let threads = set_threads(a.threads);
    let suite = load_suite(&a.suite)?;
    let (measured, reference_name) = measured_rows(&suite, a.measured.as_deref())?;
    let out = a.out.clone().unwrap_or_else(|| {
        let preset = a.preset.as_ref().map(|p| format!("-{p}")).unwrap_or_default();
        PathBuf::from("runs").join(format!("{}-validation{preset}", suite.name))
    });
    let mut warnings = Vec::new();
    if let Some(rows) = &measured {
        for r in rows.iter().filter(|r| !suite.tests.iter().any(|t| t.id == r.test)) {
            warnings.push(format!(
                "the measured file's line {} names test `{}`, which the suite does not have",
                r.line, r.test
            ));
        }
    }
    let mut planned = Vec::new();
    for t in &suite.tests {
        let args = CaseArgs {
            preset: a.preset.clone(),
            sets: suite.sets.iter().chain(&t.sets).chain(&a.sets).cloned().collect(),
            force: false,
            backend: a.backend,
        };
        let lc = load_case(&t.case, args.preset.as_deref(), &args.with_backend())?;
        let varied = match &suite.varied {
            None => None,
            Some((key, _)) => Some(table_number(&lc.table, key).ok_or_else(|| {
                Failure::Input(format!(
                    "{}: the suite varies `{key}`, which case {} does not set to a number",
                    suite.path.display(),
                    t.case.display()
                ))
            })?),
        };
        let m = measured.as_ref().and_then(|rows| rows.iter().find(|r| r.test == t.id));
        let (statistic, component, reference) = match (&suite.reference, m) {
            (_, Some(m)) => (m.statistic, m.component, Some((m.value, measured_source(m, &reference_name)))),
            (Reference::Lindqvist, None) if measured.is_none() => {
                let l = lindqvist_for_case(&lc.case)
                    .map_err(|msg| Failure::Input(format!("test {}: {}: {msg}", t.id, t.case.display())))?;
                let source = format!("Lindqvist (1989), E from {}", l.modulus_source);
                (Statistic::Mean, Component::Ice, Some((l.result.r_ice_n, source)))
            }
            _ => {
                if measured.is_some() {
                    warnings.push(format!("test `{}` has no measured value: shown, not compared", t.id));
                }
                (suite.statistic, Component::Ice, None)
            }
        };
        planned.push(Planned {
            id: t.id.clone(),
            group: t.group.clone(),
            case_path: t.case.clone(),
            dir: out.join(&t.id),
            args,
            lc,
            varied,
            statistic,
            component,
            reference,
        });
    }
    if a.dry_run {
        return dry_run(&suite, &planned, &reference_name, a.json);
    }
    std::fs::create_dir_all(&out).map_err(|e| Failure::Run(format!("{}: {e}", out.display())))?;
    let started = std::time::Instant::now();
    let mut rows = Vec::new();
    for (k, p) in planned.iter().enumerate() {
        eprintln!("test {}/{}: {} ({})", k + 1, planned.len(), p.id, p.group);
        let s = run_one(&p.case_path, &p.args, p.dir.clone(), threads, a.quiet)?;
        let (value, ci, not_comparable) = match simulated(&s, p.statistic, p.component) {
            Ok((value, ci)) => (Some(value), ci, None),
            Err(why) => {
                eprintln!("test {}: not comparable: {why}", p.id);
                (None, None, Some(why))
            }
        };
        rows.push(Row {
            test: p.id.clone(),
            group: p.group.clone(),
            varied: p.varied,
            statistic: p.statistic,
            component: p.component,
            unit: p.component.unit(),
            simulated: value,
            simulated_ci95: ci,
            not_comparable,
            reference: p.reference.as_ref().map(|r| r.0),
            reference_source: p.reference.as_ref().map(|r| r.1.clone()),
            relative_error: None,
            run: p.dir.clone(),
        });
    }
    let v = compare(&suite.name, a.preset.clone(), reference_name, rows, warnings);
    write(&out.join("validation.csv"), &v.to_csv())?;
    let json = serde_json::to_string_pretty(&v).map_err(|e| Failure::Run(e.to_string()))? + "\n";
    write(&out.join("validation.json"), &json)?;
    write(&out.join("validation.md"), &v.to_markdown())?;
    let groups: Vec<String> = v.groups.iter().map(|g| g.group.clone()).collect();
    let points: Vec<ComparedPoint> = v
        .rows
        .iter()
        .filter_map(|r| {
            Some(ComparedPoint {
                group: groups.iter().position(|g| *g == r.group).unwrap_or(0),
                x: r.varied.unwrap_or(f64::NAN),
                reference: r.reference,
                simulated: r.simulated?,
                ci95: r.simulated_ci95,
            })
        })
        .collect();
    let axis = axis_label(&v.rows);
    let title = format!("{}{}", suite.name, a.preset.as_ref().map(|p| format!(" ({p})")).unwrap_or_default());
    if points.iter().any(|p| p.reference.is_some()) {
        plot_parity(&out.join("parity.png"), &groups, &points, &axis, &title)?;
    }
    if let Some((_, label)) = suite.varied.as_ref().filter(|_| !points.is_empty()) {
        plot_trends(&out.join("trends.png"), &groups, &points, label, &axis, &title)?;
    }
    print!("{}", table(&v));
    for w in &v.warnings {
        eprintln!("warning: {w}");
    }
    crate::output::run_dir(&out);
    eprintln!("{} tests in {}", v.rows.len(), human_duration(started.elapsed().as_secs_f64()));
    println!("{}", v.summary_line());
    // Every output is written; a test the statistic does not exist for still fails the command.
    let missing: Vec<String> =
        v.rows.iter().filter_map(|r| Some(format!("{}: {}", r.test, r.not_comparable.as_ref()?))).collect();
    if !missing.is_empty() {
        return Err(Failure::Run(format!(
            "{} of {} tests not comparable (listed in {}): {}",
            missing.len(),
            v.rows.len(),
            out.join("validation.md").display(),
            missing.join("; ")
        )));
    }
    Ok(())
}

/// The measured rows (from --measured, else the suite's file) and the reference's name.
fn measured_rows(suite: &Suite, flag: Option<&Path>) -> CliResult<(Option<Vec<MeasuredRow>>, String)> {
    let file = match (flag, &suite.reference) {
        (Some(f), _) => f.to_path_buf(),
        (None, Reference::Measured(Some(f))) => f.clone(),
        (None, Reference::Measured(None)) => {
            return Err(Failure::Input(format!(
                "{} compares with measured loads, which it does not ship: give --measured FILE.csv with the \
                 columns test,statistic,value,unit[,source][,component] (docs/validation.md)",
                suite.path.display()
            )));
        }
        (None, Reference::Lindqvist) => return Ok((None, "lindqvist".into())),
        (None, Reference::None) => return Ok((None, "none".into())),
    };
    let rows = read_measured(&file).map_err(|e| Failure::Input(e.to_string()))?;
    Ok((Some(rows), format!("measured {}", file.display())))
}

fn measured_source(m: &MeasuredRow, reference: &str) -> String {
    let file = reference.strip_prefix("measured ").unwrap_or(reference);
    match &m.source {
        Some(s) => format!("{s} ({file}, line {})", m.line),
        None => format!("{file}, line {}", m.line),
    }
}

/// The axis of the compared statistic: one statistic for all rows, or "statistic" when they mix.
fn axis_label(rows: &[Row]) -> String {
    let first = rows.first().map(|r| (r.statistic, r.component));
    let unit = rows.first().map_or("N", |r| r.unit);
    match first {
        Some((s, c)) if rows.iter().all(|r| (r.statistic, r.component) == (s, c)) => match c {
            Component::Ice => format!("{} ice load −F_x ({unit})", s.describe()),
            c => format!("{} of {} ({unit})", s.describe(), c.as_str()),
        },
        _ => {
            let mut names: Vec<&str> = Vec::new();
            for r in rows {
                if !names.contains(&r.statistic.describe()) {
                    names.push(r.statistic.describe());
                }
            }
            format!("{} ({unit}, as each reference gives it)", names.join(" / "))
        }
    }
}

fn table(v: &icetank_io::validation::Validation) -> String {
    let mut out = format!(
        "{:<10} {:<24} {:>10} {:<10} {:>12} {:>24} {:>12} {:>9}\n",
        "test", "group", "varied", "statistic", "icetank", "95 % interval", "reference", "error"
    );
    for r in &v.rows {
        out += &format!(
            "{:<10} {:<24} {:>10} {:<10} {:>12} {:>24} {:>12} {:>9}\n",
            r.test,
            r.group,
            r.varied.map(|x| format!("{x}")).unwrap_or_default(),
            r.statistic.as_str(),
            r.simulated.map(|x| format!("{x:.3}")).unwrap_or_else(|| "not comparable".into()),
            r.simulated_ci95.map(|c| format!("[{:.3}, {:.3}]", c[0], c[1])).unwrap_or_else(|| "–".into()),
            r.reference.map(|x| format!("{x:.3}")).unwrap_or_else(|| "–".into()),
            r.relative_error.map(|e| format!("{:+.1} %", 100.0 * e)).unwrap_or_else(|| "–".into()),
        );
    }
    out
}

fn dry_run(suite: &Suite, planned: &[Planned], reference: &str, json: bool) -> CliResult<()> {
    let mut entries = Vec::new();
    let mut total = 0.0;
    for p in planned {
        let state = match previous_run(&p.dir, &p.lc) {
            Some(Previous::Finished(_)) => "finished",
            Some(Previous::Resumable) => "stopped, resumes",
            None => "to run",
        };
        let estimate = if state == "finished" {
            0.0
        } else {
            let (lc, built) = load(&p.case_path, &p.args)?;
            let steps = built.info.steps as f64;
            let (mut stepper, _) = crate::open_stepper(lc.case.run.backend, &built.world)?;
            steady_step_time(built.world, stepper.as_mut())? * steps
        };
        total += estimate;
        entries.push((p, state, estimate));
    }
    if json {
        let v = serde_json::json!({
            "suite": suite.name,
            "reference": reference,
            "tests": entries.iter().map(|(p, state, est)| serde_json::json!({
                "test": p.id, "group": p.group, "case": p.case_path, "run": p.dir, "state": state,
                "backend": p.lc.case.run.backend.as_str(),
                "varied": p.varied, "statistic": p.statistic, "component": p.component,
                "reference": p.reference.as_ref().map(|r| r.0),
                "reference_source": p.reference.as_ref().map(|r| r.1.clone()),
                "estimated_s": est,
            })).collect::<Vec<_>>(),
            "estimated_s": total,
        });
        crate::output::json(&v)?;
        return Ok(());
    }
    println!("suite {} ({} tests), reference: {reference}", suite.name, planned.len());
    println!("{:<10} {:<24} {:<18} {:>12} {:>12}  run", "test", "group", "state", "reference", "estimate");
    for (p, state, est) in &entries {
        println!(
            "{:<10} {:<24} {:<18} {:>12} {:>12}  {}",
            p.id,
            p.group,
            state,
            p.reference.as_ref().map(|r| format!("{:.3}", r.0)).unwrap_or_else(|| "–".into()),
            if *est > 0.0 { human_duration(*est) } else { "–".into() },
            p.dir.display()
        );
    }
    println!(
        "estimated {} on this machine for what is not finished (a first estimate: runs with much rubble take longer)",
        human_duration(total)
    );
    Ok(())
}

fn write(path: &Path, text: &str) -> CliResult<()> {
    std::fs::write(path, text).map_err(|e| Failure::Run(format!("{}: {e}", path.display())))
}
