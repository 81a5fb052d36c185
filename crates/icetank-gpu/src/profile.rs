//! Where a GPU run's time goes (`icetank bench --backend gpu --profile`): each kernel's time
//! on the device's own clock, from timestamps written at the start and the end of its pass,
//! and the host's wall time by the part of the stepper's work it was in.
//!
//! While it profiles, a batch records each dispatch in a compute pass of its own, so that
//! the device can time it; the kernels and their order are the batch's, so the results are
//! the same bits. Beginning and ending a pass costs the device a little, which the profile
//! shows as the time between the kernels.

use crate::device::Gpu;
use icetank_core::stepper::{Profile, ProfileEntry};
use std::time::Instant;

/// Timestamps a batch may write: wgpu's most queries in one set. A batch of more passes times
/// its first 2,048.
const QUERIES: u32 = wgpu::QUERY_SET_MAX_QUERIES;

/// The parts of the host's work, which do not overlap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Part {
    /// The whole state going up (the first advance, after a host-side change).
    Upload,
    /// Recording and submitting batches of steps (the structures' motion sent with them).
    Recording,
    /// Waiting for a batch to end, and reading its control block and loads.
    Waiting,
    /// Reading the kernels' timestamps.
    Profiling,
    /// A structure's new candidates after it moved half the skin.
    Searches,
    /// The contact list built on the device, with the candidate searches that follow it.
    Rebuilds,
    /// The locality reorders of the rebuilds that have one.
    Reorders,
    /// Rebuilds the host makes, with the whole state both ways.
    RebuildsOnHost,
    /// Failed bonds logged and joined to the contact list.
    Failures,
    /// Elements crushed away.
    Crushing,
    /// The guards' summary at every guard step.
    Guards,
    /// The energy the elements hold, summed at the recorders' samples.
    Energy,
    /// State brought down for the recorders (frames, snapshots, checkpoints, extremes).
    Downloads,
}

const HOST: [(Part, &str); 13] = [
    (Part::Upload, "whole uploads"),
    (Part::Recording, "recording batches"),
    (Part::Waiting, "waiting for batches"),
    (Part::Profiling, "reading the timestamps"),
    (Part::Searches, "candidate searches"),
    (Part::Rebuilds, "list rebuilds"),
    (Part::Reorders, "locality reorders"),
    (Part::RebuildsOnHost, "rebuilds on the host"),
    (Part::Failures, "bond failures"),
    (Part::Crushing, "crushing"),
    (Part::Guards, "guards"),
    (Part::Energy, "energy sums"),
    (Part::Downloads, "downloads"),
];

/// The device's clock: a set of timestamp queries and the buffers their values come back
/// through.
struct Clock {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    read: wgpu::Buffer,
    /// Nanoseconds a tick.
    period: f64,
}

/// What a profile has measured so far.
pub(crate) struct Profiler {
    clock: Option<Clock>,
    /// Per kernel (by pass index): seconds, dispatches.
    kernels: Vec<(f64, u64)>,
    /// Device time of the batches' timed spans that no kernel took, s.
    gaps: f64,
    /// Per part of the host's work (by `Part as usize`): seconds, calls.
    host: [(f64, u64); HOST.len()],
    /// Wall time inside `advance` that none of its parts took, s: the host's own work (the
    /// structures' motion, planning the batches).
    own: f64,
    advances: u64,
}

impl Profiler {
    /// A profiler for `passes` kernels; with `kernels` it times them, where the device has
    /// timestamps.
    pub(crate) fn new(gpu: &Gpu, passes: usize, kernels: bool) -> Self {
        let clock = (kernels && gpu.timestamps).then(|| {
            let device = &gpu.device;
            let buffer = |label, usage| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: 8 * QUERIES as u64,
                    usage,
                    mapped_at_creation: false,
                })
            };
            Clock {
                queries: device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("profile"),
                    ty: wgpu::QueryType::Timestamp,
                    count: QUERIES,
                }),
                resolved: buffer("profile resolved", wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC),
                read: buffer("profile read", wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
                period: gpu.queue.get_timestamp_period() as f64,
            }
        });
        Profiler {
            clock,
            kernels: vec![(0.0, 0); passes],
            gaps: 0.0,
            host: [(0.0, 0); HOST.len()],
            own: 0.0,
            advances: 0,
        }
    }

    /// Whether the kernels are timed.
    pub(crate) fn times_kernels(&self) -> bool {
        self.clock.is_some()
    }

    /// The timestamps of a batch's `k`-th pass, while the query set has room.
    pub(crate) fn writes(&self, k: usize) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        let clock = self.clock.as_ref()?;
        let at = 2 * k as u32;
        (at + 1 < QUERIES).then_some(wgpu::ComputePassTimestampWrites {
            query_set: &clock.queries,
            beginning_of_pass_write_index: Some(at),
            end_of_pass_write_index: Some(at + 1),
        })
    }

    /// Records, at the end of a batch whose first `timed` passes wrote timestamps, their
    /// copy into the buffer they are read from.
    pub(crate) fn record_copy(&self, encoder: &mut wgpu::CommandEncoder, timed: usize) {
        let Some(clock) = &self.clock else { return };
        if timed == 0 {
            return;
        }
        let queries = 2 * timed as u32;
        encoder.resolve_query_set(&clock.queries, 0..queries, &clock.resolved, 0);
        encoder.copy_buffer_to_buffer(&clock.resolved, 0, &clock.read, 0, 8 * queries as u64);
    }

    /// Reads the timestamps of a batch that has ended, whose timed passes ran the kernels
    /// `order` (pass indices), and adds each kernel's time.
    pub(crate) fn read(&mut self, device: &wgpu::Device, order: &[usize]) -> Result<(), String> {
        let Some(clock) = &self.clock else { return Ok(()) };
        if order.is_empty() {
            return Ok(());
        }
        let bytes = 16 * order.len() as u64;
        let slice = clock.read.slice(..bytes);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| e.to_string())?;
        let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&slice.get_mapped_range().map_err(|e| e.to_string())?);
        clock.read.unmap();
        let seconds = |t: u64| t as f64 * clock.period * 1e-9;
        let mut kernels = 0.0;
        for (&k, t) in order.iter().zip(ticks.chunks_exact(2)) {
            let s = seconds(t[1].saturating_sub(t[0]));
            self.kernels[k].0 += s;
            self.kernels[k].1 += 1;
            kernels += s;
        }
        let span = seconds(ticks[ticks.len() - 1].saturating_sub(ticks[0]));
        self.gaps += (span - kernels).max(0.0);
        Ok(())
    }

    /// Adds the wall time since `since` to a part of the host's work.
    pub(crate) fn book(&mut self, part: Part, since: Instant) {
        self.add(part, since.elapsed().as_secs_f64());
    }

    /// Adds `seconds` to a part of the host's work.
    pub(crate) fn add(&mut self, part: Part, seconds: f64) {
        let h = &mut self.host[part as usize];
        h.0 += seconds;
        h.1 += 1;
    }

    /// Seconds booked so far to a part of the host's work.
    pub(crate) fn seconds(&self, part: Part) -> f64 {
        self.host[part as usize].0
    }

    /// Seconds booked so far to all parts of the host's work.
    pub(crate) fn parts(&self) -> f64 {
        self.host.iter().map(|h| h.0).sum()
    }

    /// Adds the wall time of one `advance` since `since` that none of its parts took (they
    /// had taken `parts` seconds when it began).
    pub(crate) fn book_advance(&mut self, since: Instant, parts: f64) {
        self.own += (since.elapsed().as_secs_f64() - (self.parts() - parts)).max(0.0);
        self.advances += 1;
    }

    /// The profile, with the kernels named by `names` (pass order).
    pub(crate) fn report(&self, names: &[&str]) -> Profile {
        let entry = |name: &str, seconds: f64, count: u64| ProfileEntry { name: name.into(), seconds, count };
        let mut kernels: Vec<ProfileEntry> = names
            .iter()
            .zip(&self.kernels)
            .filter(|(_, k)| k.1 > 0)
            .map(|(name, &(s, count))| entry(name, s, count))
            .collect();
        if !kernels.is_empty() {
            kernels.push(entry("between the kernels", self.gaps, 0));
        }
        let mut host: Vec<ProfileEntry> = HOST
            .iter()
            .map(|&(part, name)| entry(name, self.host[part as usize].0, self.host[part as usize].1))
            .filter(|e| e.count > 0)
            .collect();
        if self.advances > 0 {
            host.push(entry("the host's own work in advance", self.own, self.advances));
        }
        Profile { kernels, host }
    }
}
