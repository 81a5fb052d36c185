//! The structures' prescribed motion on the device: a ring in mesh_motion that holds each
//! structure's position and velocity for the last [`MOTION_RING`] steps the host planned, step
//! n at slot n % [`MOTION_RING`], and the host's record of what it holds.
//!
//! A batch records up to `BATCH` steps and sends the motion of each ([`Motion::advanced`] on
//! the host, from the structure's pose, as the CPU engine moves it). A batch that halts early
//! (a bond failure, a rebuild, a candidate search) leaves the steps it did not reach in the
//! ring; the next batch plans them again from the same pose by the same law, finds them there
//! bit for bit, and sends only the steps that are new.
//!
//! [`Motion::advanced`]: icetank_core::structures::Motion::advanced

use crate::stepper::BATCH;

/// Steps the ring holds: as many as a batch records, one more for its open end.
pub const MOTION_RING: usize = BATCH as usize + 1;

/// The ring slot that holds step `step`'s motion.
pub fn ring_slot(step: u64) -> usize {
    (step % MOTION_RING as u64) as usize
}

/// Whether two runs of floats are the same bit for bit (a −0 is not a +0).
pub(crate) fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// What the device's ring holds, as the host wrote it: for each slot the step whose motion it
/// holds, with every structure's position and velocity (x, y, z, then v_x, v_y, v_z; m, m/s)
/// at that step.
#[derive(Clone, Debug)]
pub struct MotionRing {
    steps: Vec<Option<u64>>,
    /// By structure, then by slot.
    poses: Vec<Vec<[f64; 6]>>,
}

impl MotionRing {
    /// A ring for `structures` structures that holds nothing yet.
    pub fn new(structures: usize) -> MotionRing {
        MotionRing { steps: vec![None; MOTION_RING], poses: vec![vec![[0.0; 6]; MOTION_RING]; structures] }
    }

    /// Whether the ring holds step `step` with these poses (one per structure), bit for bit.
    fn holds(&self, step: u64, poses: impl Iterator<Item = [f64; 6]>) -> bool {
        let slot = ring_slot(step);
        self.steps.get(slot) == Some(&Some(step)) && self.poses.iter().zip(poses).all(|(p, q)| same_bits(&p[slot], &q))
    }

    /// The runs `(start, end)` of a batch's steps (indices into each structure's `motion`,
    /// which starts at step `first`) that the ring does not hold, each within one pass around
    /// the ring, so that each run is one write per structure.
    pub fn missing(&self, first: u64, motion: &[Vec<[f64; 6]>]) -> Vec<(usize, usize)> {
        let steps = motion.first().map_or(0, Vec::len);
        assert!(steps <= MOTION_RING, "a batch of {steps} steps is more than the ring holds");
        let held = |k: usize| self.holds(first + k as u64, motion.iter().map(|m| m[k]));
        let mut runs = Vec::new();
        let mut k = 0;
        while k < steps {
            if held(k) {
                k += 1;
                continue;
            }
            let start = k;
            k += 1;
            while k < steps && ring_slot(first + k as u64) != 0 && !held(k) {
                k += 1;
            }
            runs.push((start, k));
        }
        runs
    }

    /// Notes that the steps `run` of a batch from step `first` (one of [`MotionRing::missing`]'s
    /// runs) have been written.
    pub fn record(&mut self, first: u64, motion: &[Vec<[f64; 6]>], run: std::ops::Range<usize>) {
        let slot = ring_slot(first + run.start as u64);
        let slots = slot..slot + run.len();
        for (p, m) in self.poses.iter_mut().zip(motion) {
            p[slots.clone()].copy_from_slice(&m[run.clone()]);
        }
        for (tag, k) in self.steps[slots].iter_mut().zip(run) {
            *tag = Some(first + k as u64);
        }
    }
}
