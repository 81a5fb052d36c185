// The energy budget (icetank_core::energy::EnergyLedger, SPEC §4 energy.csv): each workgroup
// of the gather and the structures' pass has summed its elements' bookings of the step
// (common.wgsl `book`); here one workgroup sums those partials, each invocation a contiguous
// run of them, then its first invocation sums the runs in order and adds the step's sum to the
// run's, as World::step adds its step's ledger. Every invocation reaches the barrier, halted
// or not.

var<workgroup> runs: array<Booking, WORKGROUP>;

@compute @workgroup_size(64)
fn ledger_total(@builtin(local_invocation_id) lid: vec3<u32>) {
    let lane = lid.x;
    let stop = halted();
    var sum = NO_BOOKING;
    if !stop {
        let n = booking_groups();
        let per = (n + WORKGROUP - 1u) / WORKGROUP;
        let end = min(n, (lane + 1u) * per);
        for (var g = lane * per; g < end; g++) {
            sum = add_booking(sum, load_booking(BOOKED * (1u + g)));
        }
    }
    runs[lane] = sum;
    workgroupBarrier();
    if lane == 0u && !stop {
        var s = runs[0];
        for (var m = 1u; m < WORKGROUP; m++) {
            s = add_booking(s, runs[m]);
        }
        store_booking(0u, add_booking(load_booking(0u), s));
    }
}
