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
        println!("{}", serde_json::to_string_pretty(&v).map_err(|e| Failure::Run(e.to_string()))?);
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
    /// Layers through the thickness (or --radius).
    #[arg(long)]
    layers: Option<u32>,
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
    /// Target elastic modulus E, Pa (calibrates the element modulus).
    #[arg(long)]
    modulus: Option<f64>,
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
    /// Tool speed of the virtual tests, m/s.
    #[arg(long, default_value_t = 0.005)]
    speed: f64,
    /// Relative tolerance of the calibration.
    #[arg(long, default_value_t = 0.03)]
    tolerance: f64,
    #[arg(long)]
    threads: Option<usize>,
    #[arg(long)]
    json: bool,
}

pub fn cmd_calibrate(a: CalibrateArgs) -> CliResult<()> {
    use icetank_core::bonds::BondParameters;
    use icetank_core::calibration::{Specimen, Targets, calibrate, evaluate};
    use icetank_core::lattice::{layers_for_radius, radius_for_layers};
    crate::set_threads(a.threads);
    let positive = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Failure::Input(format!("--{name} {v}: must be a positive number (SI units)")))
        }
    };
    positive("thickness", a.thickness)?;
    positive("element-modulus", a.element_modulus)?;
    positive("bond-strength", a.bond_strength)?;
    positive("speed", a.speed)?;
    let (radius, layers) = match (a.layers, a.radius) {
        (Some(n), None) if (1..=20).contains(&n) => (radius_for_layers(a.thickness, n), n),
        (None, Some(r)) if r > 0.0 && r <= a.thickness / 2.0 => (r, layers_for_radius(a.thickness, r)),
        _ => {
            return Err(Failure::Input(
                "give --layers (1–20) or --radius (m, at most half the thickness), not both".into(),
            ));
        }
    };
    let specimen = Specimen { speed: a.speed, density: a.density, ..Specimen::new(radius, layers) };
    let start = BondParameters {
        modulus: a.modulus.unwrap_or(a.element_modulus),
        poisson: a.poisson,
        normal_strength: a.bond_strength,
        shear_strength: a.bond_strength,
        friction: a.bond_friction,
        radius_multiplier: 1.0,
        damping_ratio: 0.05,
    };
    let started = std::time::Instant::now();
    let (bonds, bending, compression, iterations, converged) = if a.evaluate {
        let start = BondParameters { modulus: a.element_modulus, ..start };
        let it = evaluate(start, &specimen, true).map_err(|e| Failure::Run(e.to_string()))?;
        (it.bonds, it.bending, it.compression, 1, true)
    } else {
        if a.flexural.is_none() && a.compressive.is_none() {
            return Err(Failure::Input(
                "give --flexural and/or --compressive (Pa) to calibrate, or --evaluate to run the tests once".into(),
            ));
        }
        for (name, v) in [("flexural", a.flexural), ("compressive", a.compressive), ("modulus", a.modulus)] {
            if let Some(v) = v {
                positive(name, v)?;
            }
        }
        let t = Targets { flexural: a.flexural, compressive: a.compressive, modulus: a.modulus };
        let c = calibrate(start, &specimen, &t, a.tolerance, 8).map_err(|e| Failure::Run(e.to_string()))?;
        (c.bonds, c.bending, c.compression, c.iterations.len(), c.converged)
    };
    let wall = started.elapsed().as_secs_f64();
    if a.json {
        let v = serde_json::json!({
            "flexural_pa": bending.strength,
            "compressive_pa": compression.map(|c| c.strength),
            "modulus_pa": bending.modulus,
            "compression_modulus_pa": compression.map(|c| c.modulus),
            "bond_normal_strength_pa": bonds.normal_strength,
            "bond_shear_strength_pa": bonds.shear_strength,
            "element_modulus_pa": bonds.modulus,
            "iterations": iterations,
            "converged": converged,
            "radius_m": radius,
            "layers": layers,
            "elements_bending": bending.elements,
            "wall_s": wall,
        });
        println!("{}", serde_json::to_string_pretty(&v).map_err(|e| Failure::Run(e.to_string()))?);
        return Ok(());
    }
    println!(
        "virtual tests at R = {radius:.4} m, {layers} layers (h = {:.4} m), tool speed {} m/s:",
        specimen.thickness(),
        a.speed
    );
    println!(
        "  three-point bending ({} elements): σ_f = {:.0} Pa, E = {:.3e} Pa",
        bending.elements, bending.strength, bending.modulus
    );
    if let Some(c) = compression {
        println!(
            "  uniaxial compression ({} elements): σ_c = {:.0} Pa, E = {:.3e} Pa",
            c.elements, c.strength, c.modulus
        );
    }
    if !a.evaluate {
        println!(
            "  {} after {iterations} iteration(s) in {}",
            if converged { "converged" } else { "NOT converged" },
            crate::human_duration(wall)
        );
    }
    println!("\n# paste into [ice.material] (calibrated at {layers} layers; strength depends on resolution)");
    println!("elastic_modulus = {:.4e}", bonds.modulus);
    println!("bond_normal_strength = {:.4e}", bonds.normal_strength);
    println!("bond_shear_strength = {:.4e}", bonds.shear_strength);
    println!("bond_friction = {}", bonds.friction);
    if converged { Ok(()) } else { Err(Failure::Run("the calibration did not converge; see the values above".into())) }
}
