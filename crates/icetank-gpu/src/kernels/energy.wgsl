// The energy budget (icetank_core::energy::EnergyLedger, SPEC §4 energy.csv): each workgroup
// of the gather and the structures' pass has summed its elements' bookings of the step in a
// fixed tree (common.wgsl `book`); here one workgroup sums those partials, each invocation a
// contiguous run of them, pairs the results in a fixed tree, and adds the step's sum to the
// run's, as World::step adds its step's ledger. Every invocation reaches the barriers, halted
// or not.

const REDUCE: u32 = 256u;
var<workgroup> partial: array<array<Real, 7>, REDUCE>;

@compute @workgroup_size(256)
fn ledger_total(@builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let stop = halted();
    var sum = array<Real, 7>(0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf);
    if !stop {
        let n = booking_groups();
        let per = (n + REDUCE - 1u) / REDUCE;
        let end = min(n, (lane + 1u) * per);
        for (var g = lane * per; g < end; g++) {
            for (var c = 0u; c < BOOKED; c++) {
                sum[c] = sum[c] + ledger[BOOKED * (1u + g) + c];
            }
        }
    }
    partial[lane] = sum;
    workgroupBarrier();
    for (var width = REDUCE / 2u; width > 0u; width = width / 2u) {
        if lane < width {
            for (var c = 0u; c < BOOKED; c++) {
                partial[lane][c] = partial[lane][c] + partial[lane + width][c];
            }
        }
        workgroupBarrier();
    }
    if lane == 0u && !stop {
        for (var c = 0u; c < BOOKED; c++) {
            ledger[c] = ledger[c] + partial[0][c];
        }
    }
}
