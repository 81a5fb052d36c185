//! Kernel benchmarks on the standard bonded problem (icetank_core::bench) at 10k and 100k
//! elements: bond pass and full step with each kernel this processor runs, contact pass,
//! per-element gather, neighbour rebuild.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use icetank_core::Phase;
use icetank_core::bench::{cells_for, standard_problem};
use icetank_core::kernel::Kernel;

fn kernels(c: &mut Criterion) {
    for n in [10_000usize, 100_000] {
        let (nx, ny) = cells_for(n);
        let mut world = standard_problem(nx, ny);
        // Warm up until the cylinder is in the ice.
        world.run_steps(2_000).expect("stable");
        let elements = world.particles.len() as u64;
        let mut group = c.benchmark_group(format!("standard_{n}"));
        group.sample_size(20);
        group.throughput(Throughput::Elements(elements));
        for kernel in Kernel::available() {
            let mut w = world.clone();
            w.set_kernel(kernel).expect("available");
            group.bench_function(BenchmarkId::new(format!("bonds_{kernel}"), elements), |b| {
                b.iter(|| w.run_phase(Phase::Bonds))
            });
        }
        for (name, phase) in
            [("contacts", Phase::Contacts), ("gather", Phase::Gather), ("neighbours", Phase::Neighbours)]
        {
            let mut w = world.clone();
            group.bench_function(BenchmarkId::new(name, elements), |b| b.iter(|| w.run_phase(phase)));
        }
        for kernel in Kernel::available() {
            let mut w = world.clone();
            w.set_kernel(kernel).expect("available");
            group.bench_function(BenchmarkId::new(format!("step_{kernel}"), elements), |b| {
                b.iter(|| w.step().expect("stable"))
            });
        }
        group.finish();
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
