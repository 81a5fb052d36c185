//! The exclusive prefix sum of `kernels/scan.wgsl`, in place over a buffer of u32 counts: the
//! list builder's (cells, pairs, incidence) and the candidate search's (triangles, elements).

use crate::device::{groups, storage_group, storage_layout};
use crate::lists::pipelines;

/// Counts each workgroup of the scan takes (SCAN_BLOCK in scan.wgsl).
const SCAN_BLOCK: u64 = 1024;

pub(crate) struct Scan {
    layout: wgpu::BindGroupLayout,
    /// scan_local, scan_blocks, scan_add.
    passes: Vec<wgpu::ComputePipeline>,
}

impl Scan {
    /// Builds the kernels (inside the caller's validation scope).
    pub fn new(device: &wgpu::Device, scalar: &str) -> Self {
        let layout = storage_layout(device, 2, "scan");
        let source = format!("{scalar}\n{}", include_str!("kernels/scan.wgsl"));
        let passes = pipelines(device, &layout, source, "scan", &["scan_local", "scan_blocks", "scan_add"]);
        Scan { layout, passes }
    }

    /// Words of the block sums a scan of `words` counts needs.
    pub fn block_words(words: u64) -> u64 {
        let (x, y) = groups(words, SCAN_BLOCK);
        (x * y) as u64
    }

    /// The bind group of a scan of `data`, with `block_sums` of at least
    /// [`Scan::block_words`] of it.
    pub fn group(&self, device: &wgpu::Device, data: &wgpu::Buffer, block_sums: &wgpu::Buffer) -> wgpu::BindGroup {
        storage_group(device, &self.layout, &[data, block_sums], "scan")
    }

    /// Records the scan of the whole of `data` (the buffer of `group`): the counts past the
    /// live ones are zero, so every start past the last is the total.
    pub fn record(&self, pass: &mut wgpu::ComputePass, group: &wgpu::BindGroup, data: &wgpu::Buffer) {
        let (x, y) = groups(data.size() / 4, SCAN_BLOCK);
        pass.set_bind_group(0, Some(group), &[]);
        pass.set_pipeline(&self.passes[0]);
        pass.dispatch_workgroups(x, y, 1);
        pass.set_pipeline(&self.passes[1]);
        pass.dispatch_workgroups(1, 1, 1);
        pass.set_pipeline(&self.passes[2]);
        pass.dispatch_workgroups(x, y, 1);
    }
}
