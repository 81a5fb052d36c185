//! `icetank lindqvist` and `icetank calibrate`.

use crate::{CaseArgs, CliResult, Failure};
use clap::Args;
use icetank_core::analysis::lindqvist::{LindqvistInput, lindqvist};
use icetank_io::case::load_case;
use icetank_io::report::lindqvist_for_case;
use std::path::PathBuf;

#[derive(Args)]
pub struct LindqvistArgs {
    /// A ship case (structure.kind = "wass_bow"); or give every flag below.
    case: Option<PathBuf>,
    #[command(flatten)]
    case_args: CaseArgs,
    /// Ice thickness, m.
    #[arg(long)]
    thickness: Option<f64>,
    /// Flexural strength, Pa.
    #[arg(long)]
    flexural_strength: Option<f64>,
    /// Ice elastic modulus, Pa.
    #[arg(long)]
    modulus: Option<f64>,
    #[arg(long, default_value_t = 0.3)]
    poisson: f64,
    /// Breadth, m.
    #[arg(long)]
    breadth: Option<f64>,
    /// Stem angle, degrees.
    #[arg(long)]
    stem_angle: Option<f64>,
    /// Waterline angle, degrees.
    #[arg(long)]
    waterline_angle: Option<f64>,
    /// Ice–hull friction.
    #[arg(long)]
    friction: Option<f64>,
    /// Speed, m/s.
    #[arg(long)]
    speed: Option<f64>,
    /// Water density, kg/m³.
    #[arg(long, default_value_t = 1035.0)]
    water_density: f64,
    #[arg(long)]
    json: bool,
}

pub fn cmd_lindqvist(a: LindqvistArgs) -> CliResult<()> {
    if a.case_args.backend.is_some() {
        return Err(Failure::Input("--backend: lindqvist evaluates a formula and runs no steps".into()));
    }
    let (inputs, source) = match &a.case {
        Some(path) => {
            let lc = load_case(path, a.case_args.preset.as_deref(), &a.case_args.sets)?;
            let r = lindqvist_for_case(&lc.case).map_err(|m| Failure::Input(format!("{}: {m}", path.display())))?;
            (r.inputs, r.modulus_source)
        }
        None => {
            let need = |v: Option<f64>, flag: &str| {
                v.ok_or_else(|| Failure::Input(format!("give a ship case or --{flag} (and the other flags)")))
            };
            let i = LindqvistInput {
                thickness: need(a.thickness, "thickness")?,
                flexural_strength: need(a.flexural_strength, "flexural-strength")?,
                modulus: need(a.modulus, "modulus")?,
                poisson: a.poisson,
                breadth: need(a.breadth, "breadth")?,
                stem_angle_deg: need(a.stem_angle, "stem-angle")?,
                waterline_angle_deg: need(a.waterline_angle, "waterline-angle")?,
                friction: need(a.friction, "friction")?,
                speed: need(a.speed, "speed")?,
                water_density: a.water_density,
            };
            for (name, v) in [
                ("thickness", i.thickness),
                ("flexural-strength", i.flexural_strength),
                ("modulus", i.modulus),
                ("breadth", i.breadth),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Failure::Input(format!("--{name} {v}: must be a positive number (SI units)")));
                }
            }
            (i, "--modulus".to_string())
        }
    };
    let r = lindqvist(&inputs);
    if a.json {
        let v = serde_json::json!({
            "r_c_n": r.r_c_n, "r_b_n": r.r_b_n, "r_ice_n": r.r_ice_n, "psi_deg": r.psi_deg,
            "inputs": inputs, "modulus_source": source,
        });
        crate::output::json(&v)?;
    } else {
        println!(
            "Lindqvist (1989): h = {} m, σ_f = {} Pa, E = {} Pa ({source}), B = {} m, φ = {}°, α = {}°, μ = {}, v = {} m/s",
            inputs.thickness,
            inputs.flexural_strength,
            inputs.modulus,
            inputs.breadth,
            inputs.stem_angle_deg,
            inputs.waterline_angle_deg,
            inputs.friction,
            inputs.speed
        );
        println!("  ψ      = {:.3}°", r.psi_deg);
        println!("  R_c    = {:.4} N (crushing)", r.r_c_n);
        println!("  R_b    = {:.4} N (bending)", r.r_b_n);
        println!("  R_ice  = {:.4} N", r.r_ice_n);
    }
    Ok(())
}

#[derive(Args)]
pub struct CalibrateArgs {
    /// Ice thickness, m.
    #[arg(long)]
    thickness: f64,
    /// Layers through the thickness (or --radius); a list (3,4,5) or range (3-8) runs a
    /// resolution study.
    #[arg(long)]
    layers: Option<String>,
    /// Element radius, m (or --layers).
    #[arg(long)]
    radius: Option<f64>,
    /// Target flexural strength σ_f, Pa.
    #[arg(long)]
    flexural: Option<f64>,
    /// Target compressive strength σ_c, Pa (with --flexural: calibrates the bond shear strength;
    /// alone: both bond strengths together).
    #[arg(long)]
    compressive: Option<f64>,
    /// Target elastic modulus E, Pa (calibrates the element modulus: from the plate-deflection
    /// test with --method cantilever, from the bending slope with three-point; Δt ∝ 1/√E_p).
    #[arg(long)]
    modulus: Option<f64>,
    /// How σ_f (and E) are measured: `cantilever` (in-situ cantilever and plate deflection on
    /// the floating sheet, as a basin does) or `three-point` (three-point bending in air).
    #[arg(long, default_value = "cantilever", value_parser = ["cantilever", "three-point"])]
    method: String,
    /// In-situ tests: the time in which the cantilever should break, s.
    #[arg(long, default_value_t = 1.0)]
    loading_time: f64,
    /// Water density of the in-situ tests, kg/m³.
    #[arg(long, default_value_t = 1035.0)]
    water_density: f64,
    /// Write each test's curve (PNG, and its samples as CSV in SI units) and numbers (JSON) of the
    /// final material into this folder (runs the tests once more).
    #[arg(long)]
    curves: Option<PathBuf>,
    /// With --curves: only these tests (three-point, compression, cantilever-down,
    /// cantilever-up, plate; default all); with --evaluate as well, only these tests run, once.
    /// The plate test is most of the cost: its sheet is 6 l_c square.
    #[arg(long, value_delimiter = ',', value_parser = ["three-point", "compression", "cantilever-down", "cantilever-up", "plate"])]
    tests: Vec<String>,
    /// Run the tests once with the given micro parameters instead of iterating.
    #[arg(long)]
    evaluate: bool,
    /// Element modulus E_p, Pa (start value, or the value to evaluate).
    #[arg(long, default_value_t = 7.5e6)]
    element_modulus: f64,
    /// Bond strength σ_b^n = σ_b^s, Pa (start value, or the value to evaluate).
    #[arg(long, default_value_t = 62e3)]
    bond_strength: f64,
    /// Bond friction μ_b.
    #[arg(long, default_value_t = 0.2)]
    bond_friction: f64,
    #[arg(long, default_value_t = 0.3)]
    poisson: f64,
    /// Ice density, kg/m³.
    #[arg(long, default_value_t = 900.0)]
    density: f64,
    /// Tool speed of the tests in air (three-point bending, compression), m/s.
    #[arg(long, default_value_t = 0.005)]
    speed: f64,
    /// Relative tolerance of the calibration.
    #[arg(long, default_value_t = 0.03)]
    tolerance: f64,
    /// Resolution study: write the strengths and moduli against the layers to this PNG (the
    /// targets, if given, drawn as the measured values).
    #[arg(long)]
    plot: Option<PathBuf>,
    #[arg(long)]
    threads: Option<usize>,
    /// Where the virtual tests' steps run (docs/gpu.md); the two backends differ at the
    /// rounding level.
    #[arg(long, value_enum, default_value = "cpu")]
    backend: crate::BackendArg,
    #[arg(long)]
    json: bool,
}

/// `4`, `3,4,6` or `3-8`.
fn parse_layers(s: &str) -> Result<Vec<u32>, Failure> {
    let bad = || Failure::Input(format!("--layers {s}: give a number of layers (1–20), a list 3,4,5 or a range 3-8"));
    let mut out = Vec::new();
    for part in s.split(',') {
        let part = part.trim();
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a.trim().parse::<u32>().map_err(|_| bad())?, b.trim().parse::<u32>().map_err(|_| bad())?),
            None => {
                let n = part.parse::<u32>().map_err(|_| bad())?;
                (n, n)
            }
        };
        if a > b || a < 1 || b > 20 {
            return Err(bad());
        }
        out.extend(a..=b);
    }
    out.dedup();
    if out.is_empty() { Err(bad()) } else { Ok(out) }
}

pub fn cmd_calibrate(a: CalibrateArgs) -> CliResult<()> {
    use icetank_core::lattice::layers_for_radius;
    crate::set_threads(a.threads);
    positive("thickness", a.thickness)?;
    positive("element-modulus", a.element_modulus)?;
    positive("bond-strength", a.bond_strength)?;
    positive("speed", a.speed)?;
    positive("loading-time", a.loading_time)?;
    positive("water-density", a.water_density)?;
    if a.water_density <= a.density {
        return Err(Failure::Input(format!(
            "--water-density {} is not above the ice density {}: the sheet of the in-situ tests would not float",
            a.water_density, a.density
        )));
    }
    for (name, v) in [("flexural", a.flexural), ("compressive", a.compressive), ("modulus", a.modulus)] {
        if let Some(v) = v {
            positive(name, v)?;
        }
    }
    if !a.tests.is_empty() && a.curves.is_none() {
        return Err(Failure::Input("--tests chooses the curves to write: give --curves DIR with it".into()));
    }
    if !a.evaluate && a.flexural.is_none() && a.compressive.is_none() {
        return Err(Failure::Input(
            "give --flexural and/or --compressive (Pa) to calibrate, or --evaluate to run the tests once".into(),
        ));
    }
    let layers = match (&a.layers, a.radius) {
        (Some(l), None) => parse_layers(l)?,
        (None, Some(r)) if r > 0.0 && r <= a.thickness / 2.0 => vec![layers_for_radius(a.thickness, r)],
        _ => {
            return Err(Failure::Input(
                "give --layers (1–20, a list or a range) or --radius (m, at most half the thickness), not both".into(),
            ));
        }
    };
    // One stepper for every test (a GPU that cannot be opened is refused before any runs).
    let mut stepper = crate::make_stepper(a.backend.backend()).map_err(|e| Failure::Input(e.to_string()))?;
    let stepper = stepper.as_mut();
    if layers.len() == 1 {
        let radius = a.radius.unwrap_or_else(|| icetank_core::lattice::radius_for_layers(a.thickness, layers[0]));
        if let (true, Some(dir), false) = (a.evaluate, &a.curves, a.tests.is_empty()) {
            // Only the chosen tests, once (the plate alone can take an hour): their numbers are
            // in DIR/<test>.json.
            let specimen = specimen_of(&a, radius, layers[0]);
            let bonds = bonds_of(&a, a.element_modulus);
            let started = std::time::Instant::now();
            let written = write_curves(dir, bonds, &specimen, &a.tests, stepper)?;
            if a.json {
                crate::output::json(&serde_json::json!({
                    "layers": layers[0], "radius_m": radius, "element_modulus_pa": a.element_modulus,
                    "bond_normal_strength_pa": a.bond_strength, "bond_shear_strength_pa": a.bond_strength,
                    "tests": written, "wall_s": started.elapsed().as_secs_f64(), "backend": a.backend.backend().as_str(),
                    "units": "SI: Pa, N, m, s",
                }))?;
            } else {
                println!("wrote the curves and numbers of {} into {}", a.tests.join(", "), dir.display());
            }
            return Ok(());
        }
        let r = run_tests(&a, radius, layers[0], stepper)?;
        if a.json {
            crate::output::json(&r.json())?;
        } else {
            r.print(&a);
        }
        return if r.converged {
            Ok(())
        } else {
            Err(Failure::Run("the calibration did not converge; see the values above".into()))
        };
    }
    study(&a, &layers, stepper)
}

fn positive(name: &str, v: f64) -> CliResult<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Failure::Input(format!("--{name} {v}: must be a positive number (SI units)")))
    }
}

/// The virtual tests at one resolution: evaluated once or calibrated.
struct Outcome {
    radius: f64,
    layers: u32,
    thickness: f64,
    bonds: icetank_core::bonds::BondParameters,
    bending: icetank_core::calibration::TestResult,
    compression: Option<icetank_core::calibration::TestResult>,
    plate: Option<icetank_core::calibration::PlateResult>,
    method: icetank_core::calibration::Method,
    iterations: usize,
    converged: bool,
    wall_s: f64,
    /// The backend the tests ran on: "cpu" or "gpu".
    backend: &'static str,
}

fn method_of(a: &CalibrateArgs) -> icetank_core::calibration::Method {
    use icetank_core::calibration::Method;
    if a.method == "three-point" { Method::ThreePoint } else { Method::Cantilever }
}

fn specimen_of(a: &CalibrateArgs, radius: f64, layers: u32) -> icetank_core::calibration::Specimen {
    icetank_core::calibration::Specimen {
        speed: a.speed,
        density: a.density,
        loading_time: a.loading_time,
        water_density: a.water_density,
        method: method_of(a),
        ..icetank_core::calibration::Specimen::new(radius, layers)
    }
}

/// The micro parameters the arguments give, with element modulus `modulus` (Pa).
fn bonds_of(a: &CalibrateArgs, modulus: f64) -> icetank_core::bonds::BondParameters {
    icetank_core::bonds::BondParameters {
        modulus,
        poisson: a.poisson,
        normal_strength: a.bond_strength,
        shear_strength: a.bond_strength,
        friction: a.bond_friction,
        radius_multiplier: 1.0,
        damping_ratio: 0.05,
    }
}

/// Prints each report of a calibration as one line on stderr, with the seconds since `started`.
pub(crate) fn progress(started: std::time::Instant) -> impl FnMut(icetank_core::calibration::Report) {
    move |r| eprintln!("  [{:>6.0} s] {}", started.elapsed().as_secs_f64(), describe(&r))
}

/// One line of a calibration's progress (stderr), in Pa shown as kPa and MPa.
fn describe(r: &icetank_core::calibration::Report) -> String {
    use icetank_core::calibration::Report;
    match r {
        Report::Starting { name } => format!("{name} test running (the longest of the tests)"),
        Report::Test { name, strength: Some(s), modulus } => {
            format!("{name}: σ = {:.1} kPa, E = {:.2} MPa", s / 1e3, modulus / 1e6)
        }
        Report::Test { name, strength: None, modulus } => format!("{name}: E = {:.2} MPa", modulus / 1e6),
        Report::Iteration { number, iteration: it } => format!(
            "iteration {number} done with σ_b^n = {:.2} kPa, σ_b^s = {:.2} kPa, E_p = {:.2} MPa",
            it.bonds.normal_strength / 1e3,
            it.bonds.shear_strength / 1e3,
            it.bonds.modulus / 1e6
        ),
    }
}

fn run_tests(
    a: &CalibrateArgs,
    radius: f64,
    layers: u32,
    stepper: &mut dyn icetank_core::stepper::Stepper,
) -> CliResult<Outcome> {
    use icetank_core::calibration::{Targets, calibrate_reporting, evaluate};
    let specimen = specimen_of(a, radius, layers);
    // E_p starts from --element-modulus with a modulus target too: the plate test costs about
    // ∝ E_p (its sheet is 6 l_c wide, l_c ∝ E_p^¼, and Δt ∝ 1/√E_p), so a first plate at a
    // soft E_p is cheap, and the ratio E/E_p it measures changes little with E_p (the bonds'
    // stiffness is ∝ E_p), so the second plate lands near the target.
    let start = bonds_of(a, a.element_modulus);
    let started = std::time::Instant::now();
    let (bonds, bending, compression, plate, iterations, converged) = if a.evaluate {
        let plate = specimen.method == icetank_core::calibration::Method::Cantilever;
        let it = evaluate(start, &specimen, true, plate, stepper).map_err(|e| Failure::Run(e.to_string()))?;
        (it.bonds, it.bending, it.compression, it.plate, 1, true)
    } else {
        let t = Targets { flexural: a.flexural, compressive: a.compressive, modulus: a.modulus };
        let mut report = progress(started);
        let c = calibrate_reporting(start, &specimen, &t, a.tolerance, 8, stepper, &mut report)
            .map_err(|e| Failure::Run(e.to_string()))?;
        (c.bonds, c.bending, c.compression, c.plate, c.iterations.len(), c.converged)
    };
    if let Some(dir) = &a.curves {
        write_curves(dir, bonds, &specimen, &a.tests, stepper)?;
    }
    Ok(Outcome {
        radius,
        layers,
        thickness: specimen.thickness(),
        bonds,
        bending,
        compression,
        plate,
        method: specimen.method,
        iterations,
        converged,
        wall_s: started.elapsed().as_secs_f64(),
        backend: a.backend.backend().as_str(),
    })
}

/// Every virtual test of the final material, each as `<test>.png` (its curve), `<test>.csv`
/// (the curve's samples, SI) and `<test>.json` (its numbers).
fn write_curves(
    dir: &std::path::Path,
    bonds: icetank_core::bonds::BondParameters,
    s: &icetank_core::calibration::Specimen,
    only: &[String],
    stepper: &mut dyn icetank_core::stepper::Stepper,
) -> CliResult<serde_json::Map<String, serde_json::Value>> {
    use icetank_core::calibration::*;
    let wanted = |name: &str| only.is_empty() || only.iter().any(|t| t == name);
    std::fs::create_dir_all(dir).map_err(|e| Failure::Run(format!("{}: {e}", dir.display())))?;
    let run = |e: icetank_core::stepper::StepperError| Failure::Run(e.to_string());
    // (file stem, numbers, curve (SI), x label, y label, the curve's CSV header)
    type Test<'a> = (&'a str, serde_json::Value, Vec<(f64, f64)>, &'a str, &'a str, [&'a str; 2]);
    const FORCE: [&str; 2] = ["travel_m", "force_n"];
    let mut tests: Vec<Test> = Vec::new();
    if wanted("three-point") {
        let (r, h) = three_point_bending_curve(bonds, s, stepper).map_err(run)?;
        tests.push((
            "three_point",
            serde_json::to_value(r).unwrap_or_default(),
            h,
            "tool travel (mm)",
            "force (N)",
            FORCE,
        ));
    }
    if wanted("compression") {
        let (r, h) = uniaxial_compression_curve(bonds, s, stepper).map_err(run)?;
        tests.push((
            "compression",
            serde_json::to_value(r).unwrap_or_default(),
            h,
            "platen travel (mm)",
            "force (N)",
            FORCE,
        ));
    }
    for (name, loading) in [("cantilever_down", Loading::Down), ("cantilever_up", Loading::Up)] {
        if wanted(&name.replace('_', "-")) {
            let (r, h) = in_situ_cantilever(bonds, s, loading, true, stepper).map_err(run)?;
            tests.push((name, serde_json::to_value(r).unwrap_or_default(), h, "tip travel (mm)", "force (N)", FORCE));
        }
    }
    if wanted("plate") {
        let (r, h) = plate_deflection(bonds, s, stepper).map_err(run)?;
        let numbers = serde_json::to_value(r).unwrap_or_default();
        tests.push(("plate", numbers, h, "time (s)", "deflection under the load (m)", ["time_s", "deflection_m"]));
    }
    let mut written = serde_json::Map::new();
    for (name, numbers, curve, x, y, header) in tests {
        let png = dir.join(format!("{name}.png"));
        // Travel is drawn in mm, the plate's time in s.
        let x_scale = if name == "plate" { 1.0 } else { 1e3 };
        let mm: Vec<(f64, f64)> = curve.iter().map(|p| (p.0 * x_scale, p.1)).collect();
        let get = |k: &str| numbers.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
        let title = if name == "plate" {
            format!(
                "plate deflection: E = {:.2} MPa, l_c = {:.3} m",
                get("modulus") / 1e6,
                get("characteristic_length")
            )
        } else {
            format!("{name}: strength {:.1} kPa, apparent E {:.2} MPa", get("strength") / 1e3, get("modulus") / 1e6)
        };
        icetank_io::plots::plot_curve(&png, &mm, x, y, &title)?;
        let json = dir.join(format!("{name}.json"));
        let text = serde_json::to_string_pretty(
            &serde_json::json!({"test": name, "result": numbers, "units": "SI: Pa, N, m, s"}),
        )
        .map_err(|e| Failure::Run(e.to_string()))?;
        std::fs::write(&json, text).map_err(|e| Failure::Run(format!("{}: {e}", json.display())))?;
        write_curve_csv(&dir.join(format!("{name}.csv")), header, &curve)?;
        written.insert(name.to_string(), numbers);
    }
    Ok(written)
}

/// A test's curve as CSV: the header, then one (x, y) sample a row, as the test recorded it.
fn write_curve_csv(path: &std::path::Path, header: [&str; 2], curve: &[(f64, f64)]) -> CliResult<()> {
    let fail = |e: csv::Error| Failure::Run(format!("{}: {e}", path.display()));
    let mut out = csv::Writer::from_path(path).map_err(fail)?;
    out.write_record(header).map_err(fail)?;
    for &(x, y) in curve {
        out.write_record([x.to_string(), y.to_string()]).map_err(fail)?;
    }
    out.flush().map_err(|e| Failure::Run(format!("{}: {e}", path.display())))
}

impl Outcome {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "flexural_pa": self.bending.strength,
            "compressive_pa": self.compression.map(|c| c.strength),
            "method": self.method.as_str(),
            "modulus_pa": self.plate.map_or(self.bending.modulus, |p| p.modulus),
            "bending_modulus_pa": self.bending.modulus,
            "plate": self.plate,
            "compression_modulus_pa": self.compression.map(|c| c.modulus),
            "bond_normal_strength_pa": self.bonds.normal_strength,
            "bond_shear_strength_pa": self.bonds.shear_strength,
            "element_modulus_pa": self.bonds.modulus,
            "iterations": self.iterations,
            "converged": self.converged,
            "radius_m": self.radius,
            "layers": self.layers,
            "elements_bending": self.bending.elements,
            "elements_compression": self.compression.map(|c| c.elements),
            "wall_s": self.wall_s,
            "backend": self.backend,
        })
    }

    fn print(&self, a: &CalibrateArgs) {
        println!(
            "virtual tests at R = {:.4} m, {} layers (h = {:.4} m), tool speed {} m/s, on the {} backend:",
            self.radius, self.layers, self.thickness, a.speed, self.backend
        );
        let flexural = match self.method {
            icetank_core::calibration::Method::Cantilever => "in-situ cantilever, loaded down",
            icetank_core::calibration::Method::ThreePoint => "three-point bending",
        };
        println!(
            "  {flexural} ({} elements, width {:.1} mm): σ_f = {:.0} Pa, apparent E = {:.3e} Pa",
            self.bending.elements,
            self.bending.width * 1e3,
            self.bending.strength,
            self.bending.modulus
        );
        if let Some(p) = self.plate {
            println!(
                "  plate deflection ({} elements): P = {:.3} N, w = {:.3e} m, E = {:.3e} Pa, l_c = {:.3} m",
                p.elements, p.load, p.deflection, p.modulus, p.characteristic_length
            );
        }
        if let Some(c) = self.compression {
            println!(
                "  uniaxial compression ({} elements, width {:.1} mm): σ_c = {:.0} Pa, E = {:.3e} Pa",
                c.elements,
                c.width * 1e3,
                c.strength,
                c.modulus
            );
        }
        if !a.evaluate {
            println!(
                "  {} after {} iteration(s) in {}",
                if self.converged { "converged" } else { "NOT converged" },
                self.iterations,
                crate::human_duration(self.wall_s)
            );
        }
        println!(
            "\n# paste into [ice.material] (calibrated at {} layers; strength depends on resolution)",
            self.layers
        );
        println!("elastic_modulus = {:.4e}", self.bonds.modulus);
        println!("bond_normal_strength = {:.4e}", self.bonds.normal_strength);
        println!("bond_shear_strength = {:.4e}", self.bonds.shear_strength);
        println!("bond_friction = {}", self.bonds.friction);
    }
}

/// The same material at several resolutions: a table (Markdown, or JSON) and optionally a plot.
fn study(a: &CalibrateArgs, layers: &[u32], stepper: &mut dyn icetank_core::stepper::Stepper) -> CliResult<()> {
    let mut rows = Vec::new();
    for &n in layers {
        let radius = icetank_core::lattice::radius_for_layers(a.thickness, n);
        if !a.json {
            eprintln!("{n} layers (R = {radius:.4} m) …");
        }
        let r = run_tests(a, radius, n, stepper)?;
        if !a.json {
            eprintln!(
                "  σ_f = {:.1} kPa, σ_c = {} kPa, E = {:.2} MPa (bending) in {}",
                r.bending.strength / 1e3,
                r.compression.map_or("–".to_string(), |c| format!("{:.1}", c.strength / 1e3)),
                r.bending.modulus / 1e6,
                crate::human_duration(r.wall_s)
            );
        }
        rows.push(r);
    }
    if let Some(path) = &a.plot {
        let points: Vec<_> = rows
            .iter()
            .map(|r| icetank_io::plots::ResolutionPoint {
                layers: r.layers,
                flexural_pa: r.bending.strength,
                compressive_pa: r.compression.map(|c| c.strength),
                bending_modulus_pa: r.bending.modulus,
                compression_modulus_pa: r.compression.map(|c| c.modulus),
            })
            .collect();
        let mut measured = Vec::new();
        if let Some(f) = a.flexural {
            measured.push(("σ_f measured", f));
        }
        if let Some(c) = a.compressive {
            measured.push(("σ_c measured", c));
        }
        let what = if a.evaluate {
            format!("E_p = {} MPa, σ_b = {} kPa", a.element_modulus / 1e6, a.bond_strength / 1e3)
        } else {
            "calibrated at each resolution".to_string()
        };
        let title = format!("Virtual tests, h = {} m: {what}", a.thickness);
        icetank_io::plots::plot_resolution(path, &points, &measured, &title)?;
    }
    if a.json {
        let v: Vec<serde_json::Value> = rows.iter().map(Outcome::json).collect();
        crate::output::json(&v)?;
    } else {
        println!(
            "| layers | R (mm) | elements (bending) | σ_b^n (kPa) | σ_b^s (kPa) | σ_f (kPa) | σ_c (kPa) | E bending (MPa) | E compression (MPa) | wall |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|");
        for r in &rows {
            let opt = |v: Option<f64>, k: f64| v.map_or("–".to_string(), |v| format!("{:.1}", v / k));
            println!(
                "| {} | {:.2} | {} | {:.1} | {:.1} | {:.1} | {} | {:.2} | {} | {} |",
                r.layers,
                r.radius * 1e3,
                r.bending.elements,
                r.bonds.normal_strength / 1e3,
                r.bonds.shear_strength / 1e3,
                r.bending.strength / 1e3,
                opt(r.compression.map(|c| c.strength), 1e3),
                r.bending.modulus / 1e6,
                r.compression.map_or("–".to_string(), |c| format!("{:.2}", c.modulus / 1e6)),
                crate::human_duration(r.wall_s)
            );
        }
    }
    if rows.iter().all(|r| r.converged) {
        Ok(())
    } else {
        Err(Failure::Run("a calibration did not converge; see the table".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::parse_layers;

    #[test]
    fn layers_are_a_number_a_list_or_a_range() {
        assert_eq!(parse_layers("4").ok(), Some(vec![4]));
        assert_eq!(parse_layers("3-8").ok(), Some(vec![3, 4, 5, 6, 7, 8]));
        assert_eq!(parse_layers("3, 5-6").ok(), Some(vec![3, 5, 6]));
        for bad in ["0", "5-3", "x", "", "3-21", "4,"] {
            assert!(parse_layers(bad).is_err(), "{bad}");
        }
    }
}
