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
    #[arg(long)]
    thickness: Option<f64>,
}

pub fn cmd_calibrate(_a: CalibrateArgs) -> CliResult<()> {
    Err(Failure::Input("calibrate is not available in this build".into()))
}
