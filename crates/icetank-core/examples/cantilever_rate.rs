//! How the in-situ cantilever's measured strength scatters with the tool's speed, at fixed bonds.
//!
//! `cargo run --release -p icetank-core --example cantilever_rate -- LAYERS H SIGMA_B E_P V0 V1 STEPS [up|down]`
//! cuts the beam of the calibration (docs/calibration.md) in a floating sheet of LAYERS layers
//! and thickness H, m (ρ = 924 kg/m³, loading time 0.5 s), with bonds of strength SIGMA_B and
//! modulus E_P, Pa, and breaks it at STEPS tool speeds from V0 to V1, m/s. Per speed it prints
//! the time to the peak load, the peak, the strength σ_f = 6 F L / (b h²), the apparent modulus
//! and the steps: the scatter of the virtual test that goes into a calibrated strength. With
//! `CURVE=PREFIX` set, each test's (travel, force) history is written to PREFIX-K.csv.

use icetank_core::bonds::BondParameters;
use icetank_core::calibration::{Loading, Specimen, cantilever_at};
use icetank_core::lattice::radius_for_layers;
use icetank_core::stepper::CpuStepper;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 7 {
        eprintln!("usage: cantilever_rate LAYERS H SIGMA_B E_P V0 V1 STEPS [up|down]");
        std::process::exit(2);
    }
    let n = |k: usize| -> f64 { args[k].parse().unwrap_or_else(|_| panic!("argument {}: a number", k + 1)) };
    let (layers, h, strength, modulus, v0, v1, steps) = (n(0) as u32, n(1), n(2), n(3), n(4), n(5), n(6) as usize);
    let loading = match args.get(7).map(String::as_str) {
        Some("up") => Loading::Up,
        _ => Loading::Down,
    };
    let bonds = BondParameters {
        modulus,
        poisson: 0.3,
        normal_strength: strength,
        shear_strength: strength,
        friction: 0.2,
        radius_multiplier: 1.0,
        damping_ratio: 0.05,
    };
    let s = Specimen { density: 924.0, loading_time: 0.5, ..Specimen::new(radius_for_layers(h, layers), layers) };
    println!("speed m/s,time to peak s,peak N,strength Pa,modulus Pa,steps");
    for k in 0..steps {
        let v = v0 + (v1 - v0) * k as f64 / (steps.max(2) - 1) as f64;
        let (r, hist) = cantilever_at(bonds, &s, loading, true, v, &mut CpuStepper).expect("the test runs");
        let at = hist.iter().fold((0.0, 0.0), |b: (f64, f64), p| if p.1 > b.1 { *p } else { b }).0;
        if let Ok(f) = std::env::var("CURVE") {
            let text: String = hist.iter().map(|p| format!("{},{}\n", p.0, p.1)).collect();
            std::fs::write(format!("{f}-{k}.csv"), text).unwrap();
        }
        println!("{v:.5e},{:.4},{:.5},{:.5e},{:.5e},{}", at / v, r.peak_force, r.strength, r.modulus, r.steps);
    }
}
