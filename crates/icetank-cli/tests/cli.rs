//! The icetank command end to end: every shipped case, bad input, the run directory, resume,
//! determinism across threads, guards, repeat and sweep.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

/// Runs the binary with calibrations cached in a per-process directory (never the user's cache).
/// The command, run from the repository. On Mesa's lavapipe a GPU run's shaders run on the
/// command's own thread (LP_NUM_THREADS=0, which other drivers ignore): the tests run two at a
/// time on two cores, where lavapipe's worker threads would only contend with the other test.
fn binary() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_icetank"));
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        c.env("LP_NUM_THREADS", "0");
    }
    c.current_dir(root());
    c
}

fn icetank(args: &[&str]) -> Output {
    let cache = std::env::temp_dir().join(format!("icetank-cli-{}-cache", std::process::id()));
    binary().args(args).env("ICETANK_CACHE_DIR", cache).output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("icetank-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Copies the run directory `from` (its files and folders) into the empty `to`.
fn copy_dir(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_dir(&p, &target);
        } else {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

fn case_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in ["cases/cssrc", "cases/wass", "cases/examples"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            let suite = p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("suite"));
            if p.extension().is_some_and(|x| x == "toml") && !suite {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// A tiny variant of test #202 that reaches and breaks the ice within a fraction of a second.
const TINY: &[&str] = &[
    "--preset",
    "smoke",
    "--set",
    "ice.length=0.4",
    "--set",
    "ice.width=0.4",
    "--set",
    "structure.start_x=0.91",
    "--set",
    "structure.ramp=0.02",
    "--set",
    "run.duration=0.35",
    "--set",
    "run.settle=0.05",
    "--set",
    "run.frame_interval=0.1",
    "--set",
    "run.snapshots=1",
    "--set",
    "run.window=[0.1,0.35]",
];

/// The tiny run at half its width (394 elements), for the GPU tests: CI's software Vulkan driver
/// runs the f64 shaders at about 2e5 particle-steps/s, so the GPU runs' time goes with their
/// elements. It still breaks ice (22 bonds).
const NARROW: &[&str] = &["--set", "ice.width=0.2"];

fn run_tiny(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["run", "cases/cssrc/202.toml", "--quiet", "--out", out.to_str().unwrap()];
    args.extend_from_slice(TINY);
    args.extend_from_slice(extra);
    icetank(&args)
}

/// The tiny run on two threads, made once per test process: the tests that open a finished run
/// or compare another run with it read this one (and never write into it).
fn reference_tiny() -> &'static (PathBuf, String) {
    static RUN: std::sync::OnceLock<(PathBuf, String)> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let d = tmp("reference");
        let out = run_tiny(&d, &["--threads", "2"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (d, String::from_utf8_lossy(&out.stdout).into_owned())
    })
}

#[test]
fn every_case_parses_checks_and_steps() {
    let cases = case_files();
    assert!(cases.len() >= 19, "the paper's twelve tests, four thicknesses, the broken field and examples");
    for case in &cases {
        let name = case.file_name().unwrap().to_string_lossy().to_string();
        // As written (paper resolution): parsed and validated only (building is for big machines).
        let lc = icetank_io::case::load_case(case, None, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!lc.case.name.is_empty());
        // The smoke preset: built, checked and stepped.
        let lc = icetank_io::case::load_case(case, Some("smoke"), &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut built = icetank_io::build::build(&lc, false).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(built.info.n_particles > 100 && built.info.n_bonds > built.info.n_particles);
        assert!(built.info.dt_s <= built.info.dt_critical_s);
        // A shipped case starts clear of the ice, and its window does not start before the
        // structure meets it.
        for w in &built.info.warnings {
            assert!(!w.contains("inside the ice") && !w.contains("before the structure meets"), "{name}: {w}");
        }
        built.world.run_steps(5).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    // The shipped validation suites name cases that load at every preset they are meant for.
    for suite in ["cases/cssrc/suite.toml", "cases/wass/suite-level.toml", "cases/wass/suite-broken.toml"] {
        let s = icetank_io::validation::load_suite(&root().join(suite)).unwrap_or_else(|e| panic!("{suite}: {e}"));
        for t in &s.tests {
            icetank_io::case::load_case(&t.case, Some("smoke"), &t.sets).unwrap_or_else(|e| panic!("{suite}: {e}"));
        }
    }
    let out = icetank(&["check", "cases/cssrc/202.toml", "--preset", "smoke", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["n_particles", "n_bonds", "dt_s", "dt_critical_s", "steps", "radius_m", "layers", "thickness_m"] {
        assert!(v.get(key).is_some(), "check --json lacks {key}");
    }
    assert_eq!(v["layers"], 2);
    let out = icetank(&["check", "cases/wass/broken-c70.toml", "--preset", "smoke", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let c = v["ice_concentration"].as_f64().unwrap();
    assert!((c - 0.7).abs() <= 0.01, "concentration {c}");
    assert!(v["n_floes"].as_u64().unwrap() >= 3);
}

fn expect_input_error(args: &[&str], needles: &[&str]) {
    let out = icetank(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "exit code 2 for {args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "the error for {args:?} names `{n}`: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_gives_a_clear_error_and_exit_code_2() {
    let d = tmp("bad");
    let base = root().join("cases/cssrc/base-cylinder.toml");
    let write = |name: &str, body: &str| -> String {
        let p = d.join(name);
        std::fs::write(&p, format!("extends = \"{}\"\nname = \"bad\"\n{body}", base.display())).unwrap();
        p.to_string_lossy().to_string()
    };
    let unknown = write("unknown.toml", "[ice]\nthikness = 0.03\n");
    expect_input_error(&["check", &unknown], &["unknown.toml", "ice", "thikness"]);
    let negative = write("negative.toml", "[ice]\nthickness = -0.03\n");
    expect_input_error(&["check", &negative], &["negative.toml", "ice.thickness", "-0.03", "[0.001, 5]"]);
    let crush = write("crush.toml", "[ice.material]\ncrushing = false\ncrushing_strength = 5e4\n");
    expect_input_error(&["check", &crush], &["crush.toml", "ice.material.crushing_strength", "crushing = false"]);
    let string = write("string.toml", "[structure]\nspeed = \"fast\"\n");
    expect_input_error(&["check", &string], &["string.toml", "structure.speed"]);
    let missing = write("missing.toml", "[structure]\nkind = \"mesh\"\n[structure.mesh]\nfile = \"nowhere.stl\"\n");
    expect_input_error(&["check", &missing], &["nowhere.stl", "structure.mesh.file"]);
    let stl = std::fs::read(root().join("cases/examples/cylinder-d150.stl")).unwrap();
    std::fs::write(d.join("half.stl"), &stl[..stl.len() / 2]).unwrap();
    let truncated = write("truncated.toml", "[structure]\nkind = \"mesh\"\n[structure.mesh]\nfile = \"half.stl\"\n");
    expect_input_error(&["check", &truncated, "--preset", "smoke"], &["half.stl", "STL"]);
    expect_input_error(
        &["check", "cases/cssrc/202.toml", "--preset", "smoke", "--set", "run.dt=1e-3"],
        &["run.dt", "critical", "--force"],
    );
    expect_input_error(
        &["check", "cases/examples/plate-calibrated.toml", "--set", "ice.material.calibrate.elastic_modulus=-6e7"],
        &["ice.material.calibrate.elastic_modulus", "a measured modulus (Pa)"],
    );
    let stopped = tmp("resume-with-preset");
    std::fs::create_dir_all(&stopped).unwrap();
    std::fs::write(stopped.join("case.toml"), "").unwrap();
    expect_input_error(
        &["run", "--resume", stopped.to_str().unwrap(), "--preset", "quick"],
        &["--resume continues the case", "--preset", "--backend"],
    );
    let _ = std::fs::remove_dir_all(stopped);
    let late = write("late.toml", "[run]\nduration = 2.0\nwindow = [1.0, 3.0]\n");
    expect_input_error(&["check", &late], &["run.window", "ends after the tow", "run.duration = 2"]);
    expect_input_error(&["check", "cases/cssrc/202.toml", "--preset", "nonesuch"], &["nonesuch", "smoke"]);
    expect_input_error(&["check", "cases/cssrc/nonesuch.toml"], &["nonesuch.toml"]);
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn a_run_writes_a_directory_a_user_can_open() {
    let (d, stdout) = reference_tiny();
    assert_eq!(stdout.trim(), d.to_string_lossy());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    for key in [
        "format_version",
        "case",
        "preset",
        "seed",
        "n_particles",
        "n_bonds",
        "dt_s",
        "steps",
        "simulated_s",
        "wall_s",
        "threads",
        "particle_steps_per_s",
        "window_s",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    let kernel = summary["kernel"].as_str().unwrap_or_default();
    assert!(["scalar", "avx2", "avx512"].contains(&kernel), "summary.json names the CPU kernel: {kernel:?}");
    for c in ["fx", "fy", "fz", "mx", "my", "mz"] {
        for s in ["mean", "std", "max", "min"] {
            assert!(summary["load"][c][s].is_number(), "load.{c}.{s}");
        }
        // The mean of the peaks found, and null (no number standing in) when none is.
        let s = &summary["load"][c];
        assert_eq!(s["mean_peak"].is_number(), s["n_peaks"].as_u64().unwrap() > 0, "load.{c}: {s}");
    }
    for s in ["mean", "max", "mean_peak"] {
        assert!(summary["ice_load_n"][s].is_number(), "ice_load_n.{s}");
    }
    assert!(summary["ice_load_n"]["mean"].as_f64().unwrap() > 0.0, "the ice resists the tow");
    let broken = summary["bonds"]["broken"].as_u64().unwrap();
    assert!(broken > 0 && summary["bonds"]["initial"].as_u64().unwrap() > broken);
    let n = summary["n_particles"].as_u64().unwrap() as usize;
    let loads = std::fs::read_to_string(d.join("loads.csv")).unwrap();
    // Every mean carries its 95 % interval, and the interval holds the mean.
    let ci = summary["ice_load_n"]["mean_ci95"].as_array().expect("ice_load_n.mean_ci95");
    let mean = summary["ice_load_n"]["mean"].as_f64().unwrap();
    assert!(ci[0].as_f64().unwrap() < mean && mean < ci[1].as_f64().unwrap(), "{ci:?} around {mean}");
    for c in ["fx", "fy", "fz", "mx", "my", "mz"] {
        assert!(summary["load"][c]["mean_ci95"].is_array(), "load.{c}.mean_ci95");
    }
    // The energy budget closes: the structure's work is what the ice dissipated, holds and
    // gained in potential energy, within 2 %.
    let e = &summary["energy"];
    let work = e["work_j"].as_f64().unwrap();
    assert!(work > 0.0, "the structure works on the ice");
    let parts = e["dissipated_j"].as_f64().unwrap() + e["kinetic_j"].as_f64().unwrap()
        - e["kinetic_start_j"].as_f64().unwrap()
        + e["elastic_j"].as_f64().unwrap()
        - e["elastic_start_j"].as_f64().unwrap()
        + e["potential_j"].as_f64().unwrap();
    assert!((work - parts).abs() <= 0.02 * work, "work {work} J against {parts} J: {e}");
    assert!((e["residual_j"].as_f64().unwrap() - (work - parts)).abs() <= 1e-9 * work);
    for k in ["bond_damping_j", "contact_damping_j", "friction_j", "drag_j", "fracture_j", "crushing_j"] {
        assert!(e[k].as_f64().unwrap() >= 0.0, "{k} is a loss");
    }
    let energy = std::fs::read_to_string(d.join("energy.csv")).unwrap();
    assert!(energy.starts_with("time_s,work_j,dissipated_j,"));
    assert_eq!(energy.lines().count(), loads.lines().count(), "one budget row per load sample");
    let el = &summary["elements"];
    assert!(el["max_speed_m_s"].as_f64().unwrap() > 0.0 && el["max_height_m"].is_number());
    // #202 crushes at its measured compressive strength: nothing is thrown out of the crushing
    // zone (bond failure alone gives an element about σ_b/(ρ c) ≈ 0.8 m/s).
    assert_eq!(el["crushing_strength_pa"].as_f64(), Some(55.3e3));
    assert!(el["max_speed_m_s"].as_f64().unwrap() < 2.0, "{el}");
    let crushed = el["crushed_away"].as_u64().unwrap() as usize;
    // loads.csv header and rows.
    assert!(loads.starts_with("time_s,fx_n,fy_n,fz_n,mx_nm,my_nm,mz_nm,"));
    assert!(loads.lines().count() > 300);
    let breaks = std::fs::read_to_string(d.join("bond_breaks.csv")).unwrap();
    assert_eq!(breaks.lines().count() as u64, broken + 1);
    // Frames through a VTK reader.
    let pvd = std::fs::read_to_string(d.join("frames.pvd")).unwrap();
    assert_eq!(pvd.matches("part=\"0\"").count(), 4, "{pvd}");
    let vtk = vtkio::Vtk::import(d.join("frames/particles_0003.vtu")).unwrap();
    match vtk.data {
        vtkio::model::DataSet::UnstructuredGrid { pieces, .. } => {
            let piece = pieces[0].load_piece_data(None).unwrap();
            // Elements crushed away are not in the frames.
            assert!(piece.num_points() <= n && piece.num_points() >= n - crushed, "{} of {n}", piece.num_points());
            let names: Vec<String> = piece
                .data
                .point
                .iter()
                .map(|a| match a {
                    vtkio::model::Attribute::DataArray(d) => d.name.clone(),
                    vtkio::model::Attribute::Field { name, .. } => name.clone(),
                })
                .collect();
            for want in ["radius", "velocity", "intact_bonds", "floe"] {
                assert!(names.iter().any(|x| x == want), "{names:?}");
            }
        }
        other => panic!("not an unstructured grid: {other:?}"),
    }
    let mesh = vtkio::Vtk::import(d.join("frames/structure_0000.vtu")).unwrap();
    assert!(matches!(mesh.data, vtkio::model::DataSet::UnstructuredGrid { .. }));
    // Pictures decode.
    let img = image::open(d.join("loads.png")).unwrap();
    assert!(img.width() >= 800);
    assert!(image::open(d.join("energy.png")).unwrap().width() >= 800);
    let snaps: Vec<_> = std::fs::read_dir(d.join("snapshots")).unwrap().collect();
    assert_eq!(snaps.len(), 1);
    image::open(snaps[0].as_ref().unwrap().path()).unwrap();
    // The case as run can be run again.
    let again = icetank(&["check", d.join("case.toml").to_str().unwrap()]);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert_eq!(std::fs::read_to_string(d.join("status")).unwrap().trim(), "finished");
    // stats recomputes the same figures, and works on a bare loads.csv.
    let st = icetank(&["stats", d.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["ice_load_n"]["mean"], summary["ice_load_n"]["mean"]);
    let bare = tmp("bare");
    std::fs::copy(d.join("loads.csv"), bare.join("loads.csv")).unwrap();
    let st = icetank(&["stats", bare.to_str().unwrap(), "--window", "0.1:0.35", "--json"]);
    assert!(st.status.success());
    let v2: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v2["ice_load_n"]["mean"], summary["ice_load_n"]["mean"]);
    let _ = std::fs::remove_dir_all(bare);
}

#[test]
fn loads_are_bit_identical_for_one_and_two_threads() {
    // Profiled, which changes no bit: the CPU's profile is its phases.
    let (a, b) = (tmp("t1"), &reference_tiny().0);
    assert!(run_tiny(&a, &["--threads", "1", "--profile"]).status.success());
    for f in ["loads.csv", "bond_breaks.csv"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f}");
    }
    let profile: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("profile.json")).unwrap()).unwrap();
    assert_eq!(profile["backend"], "cpu");
    assert!(profile["stepper"].is_null(), "{profile}");
    let phases: f64 = profile["phases"].as_array().unwrap().iter().map(|p| p["seconds"].as_f64().unwrap()).sum();
    let wall = profile["wall_s"].as_f64().unwrap();
    assert!(phases > 0.0 && phases <= wall, "the phases take {phases} s of {wall} s");
    let _ = std::fs::remove_dir_all(a);
}

#[test]
fn a_stopped_run_resumes_bit_identically() {
    let straight = &reference_tiny().0;
    let split = tmp("split");
    let first = run_tiny(&split, &["--stop-after-steps", "5000"]);
    assert_eq!(first.status.code(), Some(1), "interrupted runs exit 1");
    assert!(String::from_utf8_lossy(&first.stderr).contains("--resume"));
    assert!(!split.join("summary.json").exists(), "an interrupted run does not look finished");
    let second = icetank(&["run", "--resume", split.to_str().unwrap(), "--quiet"]);
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    for f in ["loads.csv", "bond_breaks.csv"] {
        assert_eq!(std::fs::read(straight.join(f)).unwrap(), std::fs::read(split.join(f)).unwrap(), "{f}");
    }
    let _ = std::fs::remove_dir_all(split);
}

#[test]
fn a_killed_run_resumes_bit_identically() {
    let straight = &reference_tiny().0;
    let killed = tmp("killed");
    let mut args =
        vec!["run", "cases/cssrc/202.toml", "--quiet", "--out", killed.to_str().unwrap(), "--checkpoint-every", "0.05"];
    args.extend_from_slice(TINY);
    let mut child = binary().args(&args).spawn().unwrap();
    // Wait for a checkpoint beyond the first, then SIGKILL.
    let t0 = std::time::Instant::now();
    while !killed.join("checkpoint.prev.bin").exists() {
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(t0.elapsed().as_secs() < 120, "no checkpoint appeared");
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    if killed.join("summary.json").exists() {
        eprintln!("the run finished before it could be killed; nothing to test on this machine");
        return;
    }
    let resumed = icetank(&["run", "--resume", killed.to_str().unwrap(), "--quiet"]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    for f in ["loads.csv", "bond_breaks.csv", "energy.csv"] {
        assert_eq!(std::fs::read(straight.join(f)).unwrap(), std::fs::read(killed.join(f)).unwrap(), "{f}");
    }
    let _ = std::fs::remove_dir_all(killed);
}

#[test]
fn a_blow_up_stops_the_run_with_a_clear_message_and_keeps_the_outputs() {
    let d = tmp("blowup");
    let out = run_tiny(&d, &["--set", "run.dt=6e-4", "--force"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("critical") && err.contains("step"), "{err}");
    assert!(!d.join("summary.json").exists());
    assert!(std::fs::read_to_string(d.join("status")).unwrap().starts_with("failed"));
    let loads = std::fs::read_to_string(d.join("loads.csv")).unwrap();
    assert!(
        loads.lines().skip(1).all(|l| l.split(',').all(|v| v.parse::<f64>().is_ok_and(f64::is_finite))),
        "no NaN rows"
    );
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn repeat_and_sweep_compare_runs() {
    let d = tmp("families");
    let mut args = vec![
        "repeat",
        "cases/cssrc/202.toml",
        "--seeds",
        "2",
        "--quiet",
        "--out",
        d.join("rep").to_str().unwrap().to_string().leak(),
    ];
    args.extend_from_slice(TINY);
    let out = icetank(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("rep/repeat.json")).unwrap()).unwrap();
    assert_eq!(rep["runs"].as_array().unwrap().len(), 2);
    // Each run's window is its own summary's (broken-ice fields meet the structure at their
    // own times), in the JSON and the CSV.
    let csv = std::fs::read_to_string(d.join("rep/repeat.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",window_start_s,window_end_s"), "{csv}");
    for (r, line) in rep["runs"].as_array().unwrap().iter().zip(csv.lines().skip(1)) {
        let dir = d.join(format!("rep/seed-{}", r["seed"]));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(r["window_s"], s["window_s"]);
        let start: f64 = line.split(',').nth(9).unwrap().parse().unwrap();
        assert!((start - s["window_s"][0].as_f64().unwrap()).abs() < 1e-6, "{line}");
    }
    let ci = rep["across_runs"]["ci95_n"].as_array().unwrap();
    assert!(ci[0].as_f64().unwrap() <= ci[1].as_f64().unwrap());
    image::open(d.join("rep/repeat.png")).unwrap();
    let mut args =
        vec!["sweep", "cases/cssrc/202.toml", "--quiet", "--out", d.join("sw").to_str().unwrap().to_string().leak()];
    args.extend_from_slice(TINY);
    args.extend_from_slice(&["--set", "structure.speed=0.05,0.1"]);
    let out = icetank(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = std::fs::read_to_string(d.join("sw/sweep.csv")).unwrap();
    assert_eq!(table.lines().count(), 3);
    image::open(d.join("sw/sweep.png")).unwrap();
    // The same sweep again reuses its finished runs and reports the same table.
    let out = icetank(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert_eq!(err.matches("finished earlier, reused").count(), 2, "{err}");
    assert_eq!(std::fs::read_to_string(d.join("sw/sweep.csv")).unwrap(), table);
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn lindqvist_from_flags_matches_the_worked_example() {
    let out = icetank(&[
        "lindqvist",
        "--thickness",
        "0.03",
        "--flexural-strength",
        "20e3",
        "--modulus",
        "4.5e6",
        "--poisson",
        "0.3",
        "--breadth",
        "0.40",
        "--stem-angle",
        "24",
        "--waterline-angle",
        "84",
        "--friction",
        "0.1",
        "--speed",
        "0.188",
        "--json",
    ]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["r_ice_n"].as_f64().unwrap() - 12.72).abs() < 0.005);
    assert!((v["psi_deg"].as_f64().unwrap() - 24.117).abs() < 0.0005);
    let out = icetank(&["lindqvist", "cases/wass/level-h030.toml", "--json"]);
    let w: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(w["r_ice_n"], v["r_ice_n"]);
    // The case's inputs at full scale (λ = 30): 0.9 m ice, σ_f 600 kPa, 2 knots.
    let out = icetank(&["check", "cases/wass/level-h030.toml", "--preset", "smoke", "--json"]);
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let full = |name: &str| {
        c["full_scale"].as_array().unwrap().iter().find(|r| r["name"] == name).unwrap()["full"].as_f64().unwrap()
    };
    assert!((full("ice thickness") - 0.9).abs() < 1e-12);
    assert!((full("flexural strength") - 600e3).abs() < 1e-6);
    assert!((full("tow speed") / 0.514_444 - 2.0).abs() < 0.002, "2 knots");
}

#[test]
fn an_unwritable_output_directory_is_a_clear_error() {
    let out = run_tiny(Path::new("/dev/null/run"), &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("/dev/null/run"), "{err}");
    assert!(!err.contains("panicked"));
}

/// A full disk (loads.csv and then the checkpoint's temp file routed to /dev/full, which fails
/// every write with ENOSPC): a clear error naming the file, exit 1, and the checkpoint from
/// before the disk filled stays readable, so the run resumes once there is room.
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_is_a_clear_error_and_keeps_the_last_checkpoint() {
    let d = tmp("disk-full");
    std::os::unix::fs::symlink("/dev/full", d.join("loads.csv")).unwrap();
    let out = run_tiny(&d, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("loads.csv") && err.contains("No space left"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!d.join("summary.json").exists());

    // A run with a checkpoint, then a full disk at its next checkpoint.
    let d = tmp("disk-full-checkpoint");
    let out = run_tiny(&d, &["--checkpoint-every", "0.1", "--stop-after-steps", "4000"]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let good = std::fs::read(d.join("checkpoint.bin")).unwrap();
    std::os::unix::fs::symlink("/dev/full", d.join("checkpoint.tmp")).unwrap();
    let out = icetank(&["run", "--resume", d.to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("checkpoint.tmp") && err.contains("No space left"), "{err}");
    assert_eq!(std::fs::read(d.join("checkpoint.bin")).unwrap(), good, "the last checkpoint is untouched");
    assert!(!d.join("checkpoint.tmp").exists(), "no partial checkpoint left behind");
    let out = icetank(&["run", "--resume", d.to_str().unwrap(), "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(d);
}

/// A case that states the measured flexural strength instead of bond strengths: the first
/// build calibrates at the case's resolution (virtual σ_f within 3 % of the target), later
/// builds take it from the cache, and a run records the strengths it used.
#[test]
fn a_case_with_measured_strengths_is_calibrated_once_and_cached() {
    let case = "cases/examples/plate-calibrated.toml";
    // One layer, not the smoke preset's two: the same calibration loop and cache (the first
    // check calibrates in 13 s; the test took 88 s at two layers).
    let smoke = ["--preset", "smoke", "--set", "ice.layers=1"];
    let cache = std::env::temp_dir().join(format!("icetank-cli-{}-cache", std::process::id()));
    let first = icetank(&[&["check", case, "--json"][..], &smoke].concat());
    let err = String::from_utf8_lossy(&first.stderr);
    assert!(first.status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&first.stdout).unwrap();
    let c = &v["calibration"];
    assert_eq!(c["from_cache"], false, "this check ran the calibration");
    assert!(err.contains("in-situ cantilever: σ =") && err.contains("iteration 1 done"), "progress: {err}");
    let cache_file = PathBuf::from(c["cache_file"].as_str().unwrap());
    assert!(cache_file.starts_with(&cache) && cache_file.exists(), "{cache_file:?}");
    let sigma_f = c["flexural_pa"].as_f64().unwrap();
    assert!((sigma_f / 33.4e3 - 1.0).abs() <= 0.03, "virtual σ_f {sigma_f}");
    let strength = v["bond_normal_strength_pa"].as_f64().unwrap();
    assert_eq!(strength, c["bond_normal_strength_pa"].as_f64().unwrap());
    assert_eq!(strength, v["bond_shear_strength_pa"].as_f64().unwrap(), "one target: σ_b^n = σ_b^s");
    assert_ne!(strength, 62e3, "not the paper's value the case extends");

    let again = icetank(&[&["check", case, "--json"][..], &smoke].concat());
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(w["calibration"]["from_cache"], true);
    assert!(!String::from_utf8_lossy(&again.stderr).contains("calibrating"));
    assert_eq!(w["bond_normal_strength_pa"], v["bond_normal_strength_pa"]);

    // The case as run carries the calibrated strengths and the calibration record.
    let d = tmp("calibrated");
    let out = icetank(
        &[&["run", case, "--quiet", "--out", d.to_str().unwrap(), "--stop-after-steps", "10"][..], &smoke].concat(),
    );
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let as_run: toml::Table = toml::from_str(&std::fs::read_to_string(d.join("case.toml")).unwrap()).unwrap();
    let m = &as_run["ice"]["material"];
    assert_eq!(m["bond_normal_strength"].as_float(), Some(strength));
    assert!(m.get("calibrate").is_none());
    assert_eq!(as_run["derived"]["calibration"]["flexural_pa"].as_float(), Some(sigma_f));
    let _ = std::fs::remove_dir_all(d);
}

/// A broken-ice run reports the field it ran in: floe count and the concentration reached,
/// within the issue's ±1 % of the 70 % asked for, in check and in the summary alike.
#[test]
fn a_broken_ice_run_reports_its_field() {
    let d = tmp("broken");
    let args = [
        "--preset",
        "smoke",
        "--set",
        "run.duration=0.05",
        "--set",
        "run.settle=0.01",
        "--set",
        "run.window=[0.0,0.05]",
    ];
    let mut check = vec!["check", "cases/wass/broken-c70.toml", "--json"];
    check.extend_from_slice(&args);
    let c: serde_json::Value = serde_json::from_slice(&icetank(&check).stdout).unwrap();
    let mut run = vec!["run", "cases/wass/broken-c70.toml", "--quiet", "--out", d.to_str().unwrap()];
    run.extend_from_slice(&args);
    let out = icetank(&run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    let reached = s["ice_concentration"].as_f64().unwrap();
    assert!((reached - 0.7).abs() <= 0.01, "{reached}");
    assert_eq!(s["ice_concentration"], c["ice_concentration"]);
    assert!(s["n_floes"].as_u64().unwrap() > 0);
    assert_eq!(s["n_floes"], c["n_floes"]);
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn the_first_contact_from_the_geometry_matches_the_run() {
    // Cylinder, inclined plate (its lowest edge passes under the ice) and the Wass bow. The
    // plate starts 7 cm from its first contact: it is towed at 0.3 m/s, not 0.1, to get there.
    for (case, speed) in
        [("cases/cssrc/202.toml", 0.1), ("cases/cssrc/402.toml", 0.3), ("cases/wass/level-h030.toml", 0.188)]
    {
        let sets = [
            "ice.length=0.3".to_string(),
            "ice.width=1.0".to_string(),
            "structure.ramp=0.02".to_string(),
            format!("structure.speed={speed}"),
            "run.settle=0.05".to_string(),
            "run.frame_interval=0".to_string(),
            "run.snapshots=0".to_string(),
        ];
        let mut small = vec!["--preset", "smoke"];
        for set in &sets {
            small.extend_from_slice(&["--set", set]);
        }
        let mut args = vec!["check", case, "--json"];
        args.extend_from_slice(&small);
        let check = icetank(&args);
        assert!(check.status.success(), "{case}: {}", String::from_utf8_lossy(&check.stderr));
        let v: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
        let geometric = v["first_contact_s"].as_f64().expect("a first contact");
        assert_eq!(v["window_given"], false, "{case}: the smoke window follows the first contact");
        let radius = v["radius_m"].as_f64().unwrap();
        let d = tmp(&format!("contact-{}", case.replace(['/', '.'], "-")));
        let one_radius = radius / speed;
        let end = geometric + 1.5 * one_radius;
        let duration = format!("run.duration={end}");
        // The Wass bow's run is given a window from the start of the tow, which takes in the
        // samples before its first contact: the summary says so.
        let window = format!("run.window=[0.0,{end}]");
        let given = case.contains("wass");
        let mut args = vec!["run", case, "--quiet", "--out", d.to_str().unwrap(), "--set", &duration];
        if given {
            args.extend_from_slice(&["--set", &window]);
        }
        args.extend_from_slice(&small);
        let out = icetank(&args);
        assert!(out.status.success(), "{case}: {}", String::from_utf8_lossy(&out.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
        let seen = s["first_contact_s"].as_f64().expect("the run touched the ice");
        assert_eq!(s["first_contact_geometric_s"].as_f64(), Some(geometric));
        assert!(
            (seen - geometric).abs() <= one_radius + 2e-3,
            "{case}: first contact at {seen:.4} s in the run, {geometric:.4} s from the geometry (one radius: {one_radius:.4} s)"
        );
        let warned = |text: &str| text.contains("before the first contact");
        let said = s["warnings"].as_array().unwrap().iter().any(|w| warned(w.as_str().unwrap()));
        assert_eq!(said, given, "{case}: {}", s["warnings"]);
        assert_eq!(warned(&String::from_utf8_lossy(&out.stderr)), given, "the run says it on the terminal too");
        if !given {
            assert!(s["window_rule"].as_str().unwrap().contains("first contact"), "{}", s["window_rule"]);
            assert!(s["window_s"][0].as_f64().unwrap() >= seen, "the window never starts before the first contact");
            // `stats` over a window from the start says so as well.
            let stats = icetank(&["stats", d.to_str().unwrap(), "--window", &format!("0:{end}"), "--json"]);
            assert!(stats.status.success() && warned(&String::from_utf8_lossy(&stats.stderr)), "{case}: stats");
            let v: serde_json::Value = serde_json::from_slice(&stats.stdout).unwrap();
            assert!(warned(&v["warnings"].to_string()), "{case}: stats --json carries it: {}", v["warnings"]);
        }
        assert!(!v["warnings"].to_string().contains("inside the ice"), "{case}: {}", v["warnings"]);
        let _ = std::fs::remove_dir_all(d);
    }
    // The quick preset of the Wass bow fixes its window.
    let quick = icetank(&["check", "cases/wass/level-h030.toml", "--preset", "quick", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&quick.stdout).unwrap();
    assert_eq!((v["window_given"].clone(), v["window_s"].clone()), (true.into(), serde_json::json!([2.0, 5.0])));
    // A cylinder left standing never meets the ice: the second half of the tow, said so.
    let parked = icetank(&["check", "cases/cssrc/202.toml", "--preset", "smoke", "--set", "structure.speed=0"]);
    let text = String::from_utf8_lossy(&parked.stdout);
    assert!(
        text.contains("1.00–2.00 s of tow time (the structure never reaches the ice") && !text.contains("inf"),
        "{text}"
    );
    // The cylinder of #202 (D = 150 mm) moved from 2 cm before the ice edge to 2.5 cm into it.
    let inside = icetank(&["check", "cases/cssrc/202.toml", "--preset", "smoke", "--set", "structure.start_x=0.95"]);
    let text = String::from_utf8_lossy(&inside.stdout);
    assert!(text.contains("starts inside the ice") && text.contains("25.0 mm beyond"), "{text}");
}

#[test]
fn files_of_another_format_are_refused_with_who_wrote_them() {
    // A checkpoint of the first format (no header) and one of a future format.
    let d = tmp("old-checkpoint");
    let first = run_tiny(&d, &["--stop-after-steps", "2000"]);
    assert_eq!(first.status.code(), Some(1));
    let current = std::fs::read(d.join("checkpoint.bin")).unwrap();
    assert!(current.starts_with(b"ICETANKC"), "checkpoints carry their format");
    let _ = std::fs::remove_file(d.join("checkpoint.prev.bin"));
    let header = 14 + u16::from_le_bytes([current[12], current[13]]) as usize;
    std::fs::write(d.join("checkpoint.bin"), &current[header..]).unwrap();
    let out = icetank(&["run", "--resume", d.to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stderr);
    let reads = format!("checkpoint format {}", icetank_io::checkpoint::CHECKPOINT_FORMAT);
    assert!(text.contains("older than 0.2.0") && text.contains(&reads), "{text}");
    let mut future = current.clone();
    future[8..12].copy_from_slice(&9u32.to_le_bytes());
    std::fs::write(d.join("checkpoint.bin"), &future).unwrap();
    let out = icetank(&["run", "--resume", d.to_str().unwrap(), "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("checkpoint format 9") && text.contains(env!("CARGO_PKG_VERSION")), "{text}");
    let _ = std::fs::remove_dir_all(&d);
    // A case file of a future version.
    let case = tmp("future-case").join("future.toml");
    let text = std::fs::read_to_string(root().join("cases/cssrc/202.toml")).unwrap();
    let base = root().join("cases/cssrc/base-cylinder.toml");
    let text = text.replace(
        "extends = \"base-cylinder.toml\"",
        &format!("extends = {:?}\nversion = 2", base.display().to_string()),
    );
    std::fs::write(&case, text).unwrap();
    expect_input_error(&["check", case.to_str().unwrap()], &["version", "newer icetank", "reads case-file version 1"]);
}

/// `bench` names its kernel; the scalar kernel and the fastest give the same bits (the same
/// failures), and an unknown or unavailable kernel is an input error.
#[test]
fn bench_runs_each_kernel_and_names_it() {
    let bench = |kernel: Option<&str>| -> serde_json::Value {
        let mut args = vec!["bench", "--particles", "600", "--steps", "150", "--warmup", "3000", "--json"];
        if let Some(k) = kernel {
            args.extend(["--kernel", k]);
        }
        let out = icetank(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let scalar = bench(Some("scalar"));
    let fastest = bench(None);
    assert_eq!(scalar["kernel"], "scalar");
    assert!(["scalar", "avx2", "avx512"].contains(&fastest["kernel"].as_str().unwrap()), "{fastest}");
    assert!(scalar["broken_bonds"].as_u64().unwrap() > 0, "the cylinder breaks bonds: {scalar}");
    assert_eq!(scalar["broken_bonds"], fastest["broken_bonds"]);
    expect_input_error(&["bench", "--kernel", "sse9"], &["sse9", "expected scalar, avx2 or avx512"]);
}

#[test]
fn the_version_names_the_commit_the_backends_and_the_kernel() {
    let out = icetank(&["--version"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for want in [
        env!("CARGO_PKG_VERSION"),
        "commit: ",
        "backends: cpu",
        "CPU kernels: scalar, avx2, avx512",
        "this processor runs: scalar",
    ] {
        assert!(text.contains(want), "{text}");
    }
}

/// `calibrate --curves` writes every virtual test of the material as a curve (PNG, CSV) and its numbers:
/// the basin's in-situ cantilever (both ways) and plate test, and the tests in air.
#[test]
fn calibrate_writes_the_curve_and_numbers_of_every_virtual_test() {
    // One-layer virtual tests on one thread, writing their curves into `dir`: of a soft sheet
    // (a plate 6 l_c wide of 670 elements, not 1,900) broken in a quarter second, since what is
    // tested here is what the command writes; the tests' physics is checked in the engine.
    let curves = |dir: &Path, extra: &[&str]| {
        let mut args = vec!["calibrate", "--thickness", "0.03", "--layers", "1", "--evaluate", "--threads", "1"];
        args.extend_from_slice(&["--element-modulus", "1e6", "--loading-time", "0.25", "--curves"]);
        args.push(dir.to_str().unwrap());
        args.extend_from_slice(extra);
        icetank(&args)
    };
    let d = tmp("curves");
    let out = curves(&d, &["--density", "924"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("in-situ cantilever") && text.contains("plate deflection"), "{text}");
    for test in ["three_point", "compression", "cantilever_down", "cantilever_up", "plate"] {
        image::open(d.join(format!("{test}.png"))).unwrap_or_else(|e| panic!("{test}.png: {e}"));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join(format!("{test}.json"))).unwrap()).unwrap();
        let key = if test == "plate" { "modulus" } else { "strength" };
        assert!(v["result"][key].as_f64().unwrap() > 0.0, "{test}: {v}");
        // The curve's samples, in SI: the peak force is the largest of them.
        let csv = std::fs::read_to_string(d.join(format!("{test}.csv"))).unwrap();
        let mut lines = csv.lines();
        let header = if test == "plate" { "time_s,deflection_m" } else { "travel_m,force_n" };
        assert_eq!(lines.next(), Some(header), "{test}.csv");
        let ys: Vec<f64> = lines.map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
        assert!(ys.len() > 10, "{test}.csv: {} samples", ys.len());
        if test != "plate" {
            assert_eq!(ys.iter().copied().fold(f64::MIN, f64::max), v["result"]["peak_force"].as_f64().unwrap());
        }
    }
    // --tests picks the tests that run (once) and whose curves are written.
    let some = tmp("curves-some");
    let out = curves(&some, &["--method", "three-point", "--tests", "compression,cantilever-up", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for (test, written) in [("compression", true), ("cantilever_up", true), ("plate", false), ("three_point", false)] {
        assert_eq!(some.join(format!("{test}.json")).exists(), written, "{test}");
        assert_eq!(v["tests"].get(test).is_some(), written, "{test}: {v}");
    }
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(some.join("compression.json")).unwrap()).unwrap();
    assert_eq!(file["result"], v["tests"]["compression"]);
    let no_dir = icetank(&["calibrate", "--thickness", "0.03", "--layers", "1", "--evaluate", "--tests", "plate"]);
    assert_eq!(no_dir.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&no_dir.stderr).contains("give --curves DIR"));
    let _ = std::fs::remove_dir_all(some);
    // A sheet that would not float is refused before any test runs.
    let sink = icetank(&["calibrate", "--thickness", "0.03", "--layers", "1", "--evaluate", "--water-density", "900"]);
    assert_eq!(sink.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&sink.stderr).contains("would not float"));
    let _ = std::fs::remove_dir_all(d);
}

/// `validate` end to end on a suite of two tiny tests and an invented measured file: the
/// errors are those of the runs' statistics, finished runs are reused, a bad row is refused
/// with its line.
#[test]
fn validate_compares_a_suite_with_a_measured_file_and_reuses_its_runs() {
    let d = tmp("validate");
    let case = root().join("cases/cssrc/202.toml");
    let sets: Vec<String> = TINY[2..].chunks(2).map(|p| format!("{:?}", p[1])).collect();
    let mut suite = format!(
        "name = \"tiny\"\nreference = \"measured\"\nvaried = \"structure.speed\"\nset = [{}]\n",
        sets.join(", ")
    );
    for (id, speed) in [("slow", 0.05), ("fast", 0.1)] {
        suite += &format!(
            "[[test]]\nid = \"{id}\"\ncase = {:?}\ngroup = \"cylinder\"\nset = [\"structure.speed={speed}\"]\n",
            case.to_str().unwrap()
        );
    }
    std::fs::write(d.join("suite.toml"), suite).unwrap();
    // Invented values, not a basin's.
    std::fs::write(
        d.join("measured.csv"),
        "# invented\ntest,statistic,value,unit,source\nslow,mean,20,N,made up\nfast,max,0.05,kN,made up\n",
    )
    .unwrap();
    let args = [
        "validate",
        d.join("suite.toml").to_str().unwrap().to_string().leak(),
        "--preset",
        "smoke",
        "--quiet",
        "--measured",
        d.join("measured.csv").to_str().unwrap().to_string().leak(),
        "--out",
        d.join("out").to_str().unwrap().to_string().leak(),
    ];
    let out = icetank(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/validation.json")).unwrap()).unwrap();
    let summary = |id: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join(format!("out/{id}/summary.json"))).unwrap()).unwrap()
    };
    let rows = v["rows"].as_array().unwrap();
    let slow = summary("slow")["ice_load_n"]["mean"].as_f64().unwrap();
    let fast = summary("fast")["ice_load_n"]["max"].as_f64().unwrap();
    assert_eq!(rows[0]["relative_error"].as_f64().unwrap(), (slow - 20.0) / 20.0);
    assert_eq!(rows[1]["relative_error"].as_f64().unwrap(), (fast - 50.0) / 50.0);
    assert_eq!((rows[0]["varied"].as_f64(), rows[1]["statistic"].as_str()), (Some(0.05), Some("max")));
    let mean_abs = ((slow - 20.0).abs() / 20.0 + (fast - 50.0).abs() / 50.0) / 2.0;
    assert!((v["mean_abs_error"].as_f64().unwrap() - mean_abs).abs() < 1e-15);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap();
    assert_eq!(last, format!("2 tests: mean |error| {:.1} % (cylinder {:.1} %)", 100.0 * mean_abs, 100.0 * mean_abs));
    for f in ["validation.csv", "validation.md"] {
        assert!(std::fs::read_to_string(d.join("out").join(f)).unwrap().contains("slow"));
    }
    image::open(d.join("out/parity.png")).unwrap();
    image::open(d.join("out/trends.png")).unwrap();
    // Again: the runs are reused and the table is the same.
    let csv = std::fs::read_to_string(d.join("out/validation.csv")).unwrap();
    let again = icetank(&args);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert_eq!(err.matches("finished earlier, reused").count(), 2, "{err}");
    assert_eq!(std::fs::read_to_string(d.join("out/validation.csv")).unwrap(), csv);
    // The dry run says so.
    let mut dry = args.to_vec();
    dry.extend(["--dry-run", "--json"]);
    let plan: serde_json::Value = serde_json::from_slice(&icetank(&dry).stdout).unwrap();
    assert!(plan["tests"].as_array().unwrap().iter().all(|t| t["state"] == "finished"), "{plan}");
    // A mean peak the peak rule found none of is listed as not comparable, saying why, and
    // never stood in for by another number; the other tests are still reported, and the
    // command fails. The signed F_x of a towed structure has no failure peaks (its ice load,
    // with them, is −F_x).
    let mut slow = summary("slow");
    let fx = &slow["load"]["fx"];
    assert!(fx["n_peaks"] == 0 && fx["mean_peak"].is_null(), "{fx}");
    // A run of format 2, which wrote the maximum there, is reused and read the same way.
    slow["format_version"] = 2.into();
    slow["load"]["fx"]["mean_peak"] = slow["load"]["fx"]["max"].clone();
    std::fs::write(d.join("out/slow/summary.json"), serde_json::to_string_pretty(&slow).unwrap()).unwrap();
    std::fs::write(d.join("measured.csv"), "test,statistic,value,unit,source,component\nslow,mean_peak,-20,N,,fx\n")
        .unwrap();
    let none = icetank(&args);
    let err = String::from_utf8_lossy(&none.stderr);
    assert_eq!(none.status.code(), Some(1), "{err}");
    assert!(err.contains("1 of 2 tests not comparable"), "{err}");
    assert!(err.contains("no failure peak of fx") && err.contains("compare `mean` or `max`"), "{err}");
    assert_eq!(err.matches("finished earlier, reused").count(), 2, "the format-2 run is reused: {err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/validation.json")).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert!(rows[0]["simulated"].is_null() && rows[0]["relative_error"].is_null(), "{v}");
    assert!(rows[0]["not_comparable"].as_str().unwrap().contains("no failure peak of fx"), "{v}");
    assert_eq!(rows[1]["simulated"].as_f64(), summary("fast")["ice_load_n"]["mean"].as_f64(), "{v}");
    let md = std::fs::read_to_string(d.join("out/validation.md")).unwrap();
    assert!(md.contains("Not comparable: slow: the peak rule"), "{md}");
    assert!(String::from_utf8_lossy(&none.stdout).lines().last().unwrap().ends_with("1 not comparable (slow)"));
    // A bad row is refused with its line, before anything runs.
    std::fs::write(d.join("measured.csv"), "test,statistic,value,unit\nslow,mean,20,N\nfast,median,3,N\n").unwrap();
    let bad = icetank(&args);
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("line 3") && err.contains("median"), "{err}");
    let _ = std::fs::remove_dir_all(d);
}

/// The Lindqvist reference of a suite is `icetank lindqvist` of the same case.
#[test]
fn validate_against_lindqvist_uses_the_lindqvist_of_each_case() {
    let out = icetank(&["validate", "cases/wass/suite-level.toml", "--preset", "smoke", "--dry-run", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tests = plan["tests"].as_array().unwrap();
    assert_eq!(tests.len(), 4);
    for t in tests {
        let case = t["case"].as_str().unwrap();
        let l = icetank(&["lindqvist", case, "--preset", "smoke", "--json"]);
        let l: serde_json::Value = serde_json::from_slice(&l.stdout).unwrap();
        assert_eq!(t["reference"].as_f64(), l["r_ice_n"].as_f64(), "{case}");
        assert_eq!(t["varied"].as_f64(), l["inputs"]["thickness"].as_f64(), "{case}");
        assert!(t["estimated_s"].as_f64().unwrap() > 0.0);
    }
}

/// The output of `check --backend gpu --json` of the tiny case when a GPU adapter with 64-bit
/// floats is here; without one the GPU tests are skipped with a notice, unless
/// ICETANK_REQUIRE_GPU=1 (CI sets it after installing Mesa's lavapipe).
fn gpu_present() -> Option<Output> {
    let out = gpu_check(&[]);
    if out.status.success() {
        return Some(out);
    }
    let why = String::from_utf8_lossy(&out.stderr);
    if std::env::var("ICETANK_REQUIRE_GPU").is_ok_and(|v| v == "1") {
        panic!("ICETANK_REQUIRE_GPU=1 but: {why}");
    }
    eprintln!("GPU test skipped: {why}");
    None
}

/// `check --backend gpu --json` of the tiny case with `extra` words.
fn gpu_check(extra: &[&str]) -> Output {
    let mut args = vec!["check", "cases/cssrc/202.toml", "--backend", "gpu", "--json"];
    args.extend_from_slice(TINY);
    args.extend_from_slice(extra);
    icetank(&args)
}

#[test]
fn without_a_qualifying_gpu_the_gpu_backend_is_refused_naming_what_was_found() {
    let out = binary()
        .args(["check", "cases/cssrc/202.toml", "--preset", "smoke", "--backend", "gpu"])
        .env("VK_ICD_FILENAMES", "/nonexistent.json")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("64-bit float shaders") && err.contains("mesa-vulkan-drivers") && err.contains("--backend cpu"),
        "{err}"
    );
    // calibrate opens the GPU before its first test.
    let out = binary()
        .args(["calibrate", "--thickness", "0.03", "--layers", "1", "--evaluate", "--backend", "gpu"])
        .env("VK_ICD_FILENAMES", "/nonexistent.json")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("64-bit float shaders"));
    let out = icetank(&["check", "cases/cssrc/202.toml", "--preset", "smoke", "--backend", "tpu"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("possible values: cpu, gpu"));
    let out = icetank(&["check", "cases/cssrc/202.toml", "--preset", "smoke", "--set", "run.backend=\"tpu\""]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected `cpu` or `gpu`"));
}

/// `calibrate --backend gpu` runs its virtual tests on the GPU, and measures what the CPU does:
/// the one-layer in-situ cantilever, its speed found so that it breaks in a quarter second.
#[test]
fn calibrate_on_the_gpu_measures_the_material_the_cpu_does() {
    if gpu_present().is_none() {
        return;
    }
    let cantilever = |backend: &str| {
        let d = tmp(&format!("calibrate-{backend}"));
        let out = icetank(&[
            "calibrate",
            "--thickness",
            "0.03",
            "--layers",
            "1",
            "--evaluate",
            "--threads",
            "1",
            "--density",
            "924",
            "--element-modulus",
            "1e6",
            "--loading-time",
            "0.25",
            "--tests",
            "cantilever-down",
            "--json",
            "--backend",
            backend,
            "--curves",
            d.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{backend}: {}", String::from_utf8_lossy(&out.stderr));
        let _ = std::fs::remove_dir_all(d);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["backend"], backend);
        v["tests"]["cantilever_down"].clone()
    };
    let (cpu, gpu) = (cantilever("cpu"), cantilever("gpu"));
    assert_eq!(gpu["steps"], cpu["steps"], "the cantilever broke at another step: {gpu} against {cpu}");
    for key in ["tool_speed", "failure_travel", "strength", "peak_force"] {
        let (g, c) = (gpu[key].as_f64().unwrap(), cpu[key].as_f64().unwrap());
        assert!(c > 0.0 && (g / c - 1.0).abs() <= 1e-9, "{key}: {g} on the GPU against {c} on the CPU");
    }
}

#[test]
fn a_gpu_run_writes_every_output_and_a_killed_one_resumes_bit_identically() {
    let Some(out) = gpu_present() else { return };
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["backend"], "gpu");
    assert!(v["gpu"]["adapter"].as_str().is_some_and(|a| !a.is_empty()));
    let bytes = |key: &str| v["gpu"][key].as_u64().unwrap_or_else(|| panic!("gpu.{key} in {v}"));
    assert!(bytes("device_memory_bytes") >= bytes("largest_buffer_bytes"));
    assert!(bytes("largest_buffer_bytes") > 0 && bytes("largest_buffer_bytes") <= bytes("binding_limit_bytes"));
    let largest = v["gpu"]["largest_buffer"].as_str().unwrap_or_default();
    // Three floats a bond (five bonds an element): the largest buffers are the bonds', four of
    // one size (the planes' springs take a block only for the elements near the tank's walls).
    assert!(
        ["BondShear", "BondBend", "BondForce", "BondTorque"].contains(&largest),
        "the bonds' buffers are the largest, not {largest}"
    );
    // Every buffer by name: they add up to the total, and the largest is the one named.
    let buffers = v["gpu"]["buffers"].as_array().expect("gpu.buffers");
    let each: Vec<(&str, u64)> =
        buffers.iter().map(|b| (b["name"].as_str().unwrap(), b["bytes"].as_u64().unwrap())).collect();
    assert_eq!(each.iter().map(|b| b.1).sum::<u64>(), bytes("device_memory_bytes"), "{each:?}");
    assert_eq!(each.iter().map(|b| b.1).max(), Some(bytes("largest_buffer_bytes")), "{each:?}");
    assert!(each.iter().any(|&(name, b)| name == largest && b == bytes("largest_buffer_bytes")), "{each:?}");

    // Profiled, which changes no bit: the killed run below is not, and gives the same bytes.
    let straight = tmp("gpu-straight");
    let out = run_tiny(&straight, &[NARROW, &["--backend", "gpu", "--profile"]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let profile: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(straight.join("profile.json")).unwrap()).unwrap();
    let (steps, wall) = (profile["steps"].as_u64().unwrap(), profile["wall_s"].as_f64().unwrap());
    let host = profile["stepper"]["host"].as_array().unwrap();
    let waited = host.iter().find(|h| h["name"] == "waiting for batches").expect("the batches waited for");
    assert!(waited["count"].as_u64().unwrap() > 0 && waited["seconds"].as_f64().unwrap() > 0.0, "{waited}");
    let host_s: f64 = host.iter().map(|h| h["seconds"].as_f64().unwrap()).sum();
    assert!(host_s <= wall, "the host's parts take {host_s} s of {wall} s");
    let kernels = profile["stepper"]["kernels"].as_array().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("waiting for batches") && stdout.contains("outside the stepper"), "{stdout}");
    if !kernels.is_empty() {
        let bonds = kernels.iter().find(|k| k["name"] == "bonds").expect("the bond pass timed");
        assert!(bonds["count"].as_u64().unwrap() >= steps, "{bonds} in {steps} steps");
        let device_s: f64 = kernels.iter().map(|k| k["seconds"].as_f64().unwrap()).sum();
        assert!(device_s > 0.0 && device_s <= wall, "the kernels take {device_s} s of {wall} s");
        assert!(stdout.contains("kernels on the device's clock"), "{stdout}");
    }
    for f in ["loads.csv", "bond_breaks.csv", "energy.csv", "summary.json", "loads.png", "frames.pvd", "case.toml"] {
        assert!(straight.join(f).exists(), "a GPU run writes {f}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(straight.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["backend"], "gpu");
    assert!(summary["bonds"]["broken"].as_u64().unwrap() > 0, "the tiny run breaks ice");
    // What the device held at the end: at least the plan check made of the same case before its
    // first step (buffers grow, and wgpu's own come on top), and not far over it.
    let held = summary["device_memory_bytes"].as_u64().expect("a GPU run records its device memory");
    let out = gpu_check(NARROW);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let narrow: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let planned = narrow["gpu"]["device_memory_bytes"].as_u64().unwrap();
    assert!(held as f64 >= 0.9 * planned as f64 && held <= 2 * planned + (1 << 20), "{held} held, {planned} planned");

    // The same run on the CPU: the same physics, to the rounding of the loads' last digit.
    let cpu = &tmp("gpu-on-cpu");
    let out = run_tiny(cpu, NARROW);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let on_cpu: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cpu.join("summary.json")).unwrap()).unwrap();
    let (a, b) = (on_cpu["ice_load_n"]["mean"].as_f64().unwrap(), summary["ice_load_n"]["mean"].as_f64().unwrap());
    assert!((a - b).abs() <= 0.02 * a.abs(), "mean ice load {b} N on the GPU, {a} N on the CPU");
    // The GPU books the same energy budget: the structure's work, what the ice dissipated, and
    // a residual as small as the CPU's.
    for key in ["work_j", "dissipated_j", "crushing_j"] {
        let (c, g) = (on_cpu["energy"][key].as_f64().unwrap(), summary["energy"][key].as_f64().unwrap());
        assert!(c > 0.0 && (c - g).abs() <= 0.02 * c, "{key}: {g} J on the GPU, {c} J on the CPU");
    }
    let residual = |s: &serde_json::Value| s["energy"]["residual_fraction"].as_f64().unwrap().abs();
    assert!(residual(&summary) <= 0.01 + 2.0 * residual(&on_cpu), "GPU residual {}", summary["energy"]);

    // Killed after a checkpoint, then resumed: the same bytes as the run never stopped.
    let killed = tmp("gpu-killed");
    let mut args =
        vec!["run", "cases/cssrc/202.toml", "--quiet", "--out", killed.to_str().unwrap(), "--checkpoint-every", "0.05"];
    args.extend_from_slice(TINY);
    args.extend_from_slice(NARROW);
    args.extend_from_slice(&["--backend", "gpu"]);
    let mut child = binary().args(&args).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while !killed.join("checkpoint.prev.bin").exists() {
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(t0.elapsed().as_secs() < 300, "no checkpoint appeared");
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    let switched = tmp("gpu-then-cpu");
    if killed.join("summary.json").exists() {
        // A GPU fast enough to finish within the 20 ms the loop above takes to see the checkpoint.
        eprintln!("the GPU run finished before it could be killed; a run stopped after 1500 steps stands in");
        let out = run_tiny(
            &switched,
            &[NARROW, &["--backend", "gpu", "--checkpoint-every", "0.05", "--stop-after-steps", "1500"]].concat(),
        );
        assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    } else {
        // A copy of the killed run, for the CPU to resume below.
        copy_dir(&killed, &switched);
        let again = icetank(&["run", "--resume", killed.to_str().unwrap(), "--quiet"]);
        assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
        for f in ["loads.csv", "bond_breaks.csv", "energy.csv"] {
            assert_eq!(std::fs::read(straight.join(f)).unwrap(), std::fs::read(killed.join(f)).unwrap(), "{f}");
        }
    }

    // A GPU checkpoint resumed on the CPU: allowed, with a warning that the backends differ at
    // the rounding level; the run finishes with every row and the same physics.
    let again = icetank(&["run", "--resume", switched.to_str().unwrap(), "--quiet", "--backend", "cpu"]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert!(err.contains("resumed on the cpu backend a run that ran on the gpu one"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(switched.join("summary.json")).unwrap()).unwrap();
    assert!(s["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("rounding level")), "{s}");
    let rows = |d: &Path| std::fs::read_to_string(d.join("loads.csv")).unwrap().lines().count();
    assert_eq!(rows(&switched), rows(&straight));
    let m = s["ice_load_n"]["mean"].as_f64().unwrap();
    assert!((m - b).abs() <= 0.02 * b.abs(), "mean ice load {m} N resumed on the CPU, {b} N on the GPU");

    // A validation suite on the GPU: every test is planned (and its cost estimated) there.
    let suite = switched.join("suite.toml");
    let case = root().join("cases/cssrc/202.toml");
    let test = format!("[[test]]\nid = \"202\"\ncase = {:?}\ngroup = \"cylinder\"\n", case.to_str().unwrap());
    std::fs::write(&suite, format!("name = \"one\"\nreference = \"measured\"\n{test}")).unwrap();
    let measured = switched.join("measured.csv");
    std::fs::write(&measured, "# invented\ntest,statistic,value,unit\n202,mean,20,N\n").unwrap();
    let (suite, measured) = (suite.to_str().unwrap(), measured.to_str().unwrap());
    let mut args = vec!["validate", suite, "--measured", measured, "--dry-run", "--json", "--backend", "gpu"];
    args.extend_from_slice(TINY);
    let out = icetank(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tests = v["tests"].as_array().unwrap();
    assert!(
        !tests.is_empty() && tests.iter().all(|t| t["backend"] == "gpu" && t["estimated_s"].as_f64().unwrap() > 0.0)
    );
    for d in [straight, killed, switched, cpu.clone()] {
        let _ = std::fs::remove_dir_all(d);
    }
}
