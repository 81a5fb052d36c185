//! The structures' motion ring: a batch sends only the steps the device does not hold
//! (host-side bookkeeping; no device needed).

use icetank_gpu::motion::{MOTION_RING, MotionRing};

/// Two structures' motion over `len` steps from step `first`: a pose per step, distinct for
/// every step and structure.
fn motion(first: u64, len: usize) -> Vec<Vec<[f64; 6]>> {
    (0..2)
        .map(|s| (0..len as u64).map(|k| [(first + k) as f64 * 1e-3, s as f64, 0.0, 0.1, 0.0, 0.0]).collect())
        .collect()
}

#[test]
fn a_batch_sends_only_the_motion_the_ring_lacks() {
    let len = MOTION_RING;
    let mut ring = MotionRing::new(2);
    // Nothing held: every step, in two runs split where the ring wraps (step 257 at slot 0).
    let first = motion(100, len);
    let wrap = MOTION_RING - 100;
    let runs = ring.missing(100, &first);
    assert_eq!(runs, vec![(0, wrap), (wrap, len)]);
    for (a, b) in runs {
        ring.record(100, &first, a..b);
    }
    assert!(ring.missing(100, &first).is_empty(), "everything is held now");
    // The batch halted after 40 steps: the next one plans the other steps again, and 40 new.
    let next = motion(140, len);
    assert_eq!(ring.missing(140, &next), vec![(len - 40, len)]);
    // A pose that differs in its last bit, or in its sign only, is sent again, and only it.
    let mut changed = next.clone();
    changed[1][5][0] = f64::from_bits(changed[1][5][0].to_bits() + 1);
    changed[0][9][2] = -0.0;
    assert_eq!(ring.missing(140, &changed), vec![(5, 6), (9, 10), (len - 40, len)]);
    // The same poses one ring later are other steps: all of them go.
    let later = 140 + MOTION_RING as u64;
    assert_eq!(ring.missing(later, &next), vec![(0, wrap - 40), (wrap - 40, len)]);
}
