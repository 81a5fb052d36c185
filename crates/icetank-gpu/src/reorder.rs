//! The locality reorder on the device: the passes of `kernels/reorder.wgsl`, which make the
//! step's buffers follow the order the host sorted the elements into
//! ([`icetank_core::Reordering`]). A buffer of rows takes its new order a column at a time
//! through a scratch column the caller lends (a buffer that is free until the next rebuild), so
//! the reorder needs no device memory of its own beyond the orders.

use crate::device::{Gpu, WORKGROUP, groups, storage_group, storage_layout};
use crate::lists::pipelines;
use wgpu::util::DeviceExt;

pub(crate) struct Renumbering {
    column_layout: wgpu::BindGroupLayout,
    pair_layout: wgpu::BindGroupLayout,
    column: wgpu::ComputePipeline,
    remap: wgpu::ComputePipeline,
}

/// One buffer of rows to reorder: `rows` rows of `width` 32-bit words.
pub(crate) struct Rows<'a> {
    pub data: &'a wgpu::Buffer,
    pub rows: u64,
    pub width: u32,
}

impl Renumbering {
    /// Builds the kernels (inside the caller's validation scope).
    pub fn new(device: &wgpu::Device, scalar: &str) -> Self {
        let (column_layout, pair_layout) = (storage_layout(device, 4, "reorder"), storage_layout(device, 3, "remap"));
        let source = || format!("{scalar}\n{}", include_str!("kernels/reorder.wgsl"));
        let [column] =
            pipelines(device, &column_layout, source(), "reorder", &["move_column"]).try_into().expect("one");
        let [remap] = pipelines(device, &pair_layout, source(), "remap", &["remap_pairs"]).try_into().expect("one");
        Renumbering { column_layout, pair_layout, column, remap }
    }

    /// A buffer of 32-bit words the device reads: an order, or the parameters of a pass.
    pub fn words(gpu: &Gpu, label: &str, words: &[u32]) -> wgpu::Buffer {
        // An empty order still binds.
        let padded: Vec<u32> = if words.is_empty() { vec![0; 4] } else { words.to_vec() };
        gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&padded),
            usage: wgpu::BufferUsages::STORAGE,
        })
    }

    /// Records the rows of `rows` taking their new order (`order[k]`, the old row of new row
    /// k), a column at a time through `scratch`, whose first `scratch_words` words are free.
    pub fn record_rows(
        &self,
        gpu: &Gpu,
        pass: &mut wgpu::ComputePass,
        order: &wgpu::Buffer,
        rows: Rows,
        scratch: &wgpu::Buffer,
        scratch_words: u64,
    ) {
        if rows.rows == 0 || rows.width == 0 {
            return;
        }
        let most = (scratch_words / rows.rows).min(rows.width as u64) as u32;
        assert!(most > 0, "the scratch holds a column of {} rows", rows.rows);
        let (x, y) = groups(rows.rows, WORKGROUP as u64);
        let mut first = 0;
        while first < rows.width {
            let words = most.min(rows.width - first);
            pass.set_pipeline(&self.column);
            for direction in [0, 1] {
                let params = [rows.rows as u32, rows.width, first, words, direction];
                let params = Self::words(gpu, "reorder parameters", &params);
                let group =
                    storage_group(&gpu.device, &self.column_layout, &[&params, order, rows.data, scratch], "reorder");
                pass.set_bind_group(0, Some(&group), &[]);
                pass.dispatch_workgroups(x, y, 1);
            }
            first += words;
        }
    }

    /// Records the `count` pairs in `pairs` taking their elements' new slots (`new_slot[old]`),
    /// each with the smaller slot first when `ordered`.
    pub fn record_pairs(
        &self,
        gpu: &Gpu,
        pass: &mut wgpu::ComputePass,
        new_slot: &wgpu::Buffer,
        pairs: &wgpu::Buffer,
        count: u64,
        ordered: bool,
    ) {
        if count == 0 {
            return;
        }
        let params = Self::words(gpu, "remap parameters", &[count as u32, ordered as u32, 0, 0]);
        let group = storage_group(&gpu.device, &self.pair_layout, &[&params, new_slot, pairs], "remap");
        pass.set_bind_group(0, Some(&group), &[]);
        pass.set_pipeline(&self.remap);
        let (x, y) = groups(count, WORKGROUP as u64);
        pass.dispatch_workgroups(x, y, 1);
    }
}
