//! How close the broken-ice field generator comes to its target concentration, over seeds.
//!
//! `cargo run --release -p icetank-core --example field_reach -- C0 C1 STEPS SEEDS [FIRST]`
//! packs 0.2–0.5 m floes into a 2.0 m × 1.2 m region at STEPS targets from C0 to C1, SEEDS
//! seeds each from FIRST (default 0), and prints the worst miss and how many fields missed by
//! more than 1 %.

use icetank_core::lattice::floes::{FieldRequest, generate_field};

fn main() {
    let args: Vec<f64> =
        std::env::args().skip(1).map(|a| a.parse().expect("numbers: C0 C1 STEPS SEEDS [FIRST]")).collect();
    let (c0, c1, steps, seeds, first) = match args[..] {
        [c0, c1, steps, seeds] => (c0, c1, steps, seeds, 0.0),
        [c0, c1, steps, seeds, first] => (c0, c1, steps, seeds, first),
        _ => {
            eprintln!("usage: field_reach C0 C1 STEPS SEEDS [FIRST]");
            std::process::exit(2);
        }
    };
    let steps = steps as usize;
    for k in 0..steps {
        let c = c0 + (c1 - c0) * k as f64 / (steps.max(2) - 1) as f64;
        let started = std::time::Instant::now();
        let (mut worst, mut misses) = (0.0f64, 0);
        for seed in first as u64..(first + seeds) as u64 {
            let region = [0.0, 2.0, -0.6, 0.6];
            let f = generate_field(&FieldRequest {
                region,
                side_min: 0.2,
                side_max: 0.5,
                concentration: c,
                gap: 0.002,
                seed,
            });
            let miss = (f.concentration - c).abs();
            worst = worst.max(miss);
            misses += usize::from(miss > 0.01);
        }
        let per_field = started.elapsed().as_secs_f64() / seeds;
        println!("target {c:.4}: worst miss {worst:.4}, {misses} of {seeds} beyond ±0.01, {per_field:.2} s per field");
    }
}
