//! The plane list built on the device: the passes of `kernels/plane_list.wgsl`, which the
//! stepper records at each rebuild beside the contact list. Only the elements within their
//! radius and the skin of a tank plane hold a block of tangential springs, so the springs take
//! 8 bytes an element and a block for the few near a wall, instead of a block for every element
//! (120 bytes an element in a tank of five planes). The builder owns its scratch (the block
//! starts, the scan's block sums and the new blocks); the springs live in the step's buffer,
//! which it binds beside them.

use crate::device::{Gpu, WORKGROUP, groups, scratch_buffer, storage_group, storage_layout};
use crate::lists::pipelines;
use crate::scan::Scan;
use icetank_core::World;

/// Floats of the builder's parameters before the planes (P_FIRST in plane_list.wgsl).
const HEAD: usize = 4;
/// Floats per plane: point, normal, friction.
const PLANE: usize = 7;

/// Which elements hold a block of springs, as [`PlaneList`] finds them on the device: those
/// whose position lies within their radius and `skin` of a plane, and any whose springs are not
/// all zero. For each element, the block it holds (`None` for none), and the number of blocks.
pub(crate) fn blocks_of(world: &World, positions: &[icetank_core::Vec3], skin: f64) -> (Vec<Option<u32>>, u32) {
    let np = world.planes.len();
    let mut blocks = 0;
    let slots = (0..world.particles.len())
        .map(|i| {
            let reach = world.particles.radii[i] + skin;
            let near = world.planes.iter().any(|pl| (positions[i] - pl.point).dot(pl.normal) < reach);
            let held = world.plane_springs[i * np..(i + 1) * np].iter().any(|s| *s != icetank_core::Vec3::ZERO);
            (near || held).then(|| {
                blocks += 1;
                blocks - 1
            })
        })
        .collect();
    (slots, blocks)
}

/// The floats of the tank's planes as the kernels read them (Params.planes in common.wgsl, and
/// this list's parameters): point (3), normal (3) and friction (1) of each.
pub(crate) fn plane_floats(world: &World) -> impl Iterator<Item = f64> + '_ {
    world
        .planes
        .iter()
        .flat_map(|pl| [pl.point.x, pl.point.y, pl.point.z, pl.normal.x, pl.normal.y, pl.normal.z, pl.friction])
}

/// Room for `blocks` blocks and a quarter more, so that a list that grows a little at each
/// rebuild does not take a new buffer every time: the scratch's and the step's springs'.
pub(crate) fn with_room(blocks: u64) -> u64 {
    blocks + blocks / 4
}

struct Scratch {
    elements: usize,
    planes: usize,
    params: wgpu::Buffer,
    block_start: wgpu::Buffer,
    block_sums: wgpu::Buffer,
    new_blocks: wgpu::Buffer,
}

pub(crate) struct PlaneList {
    layout: wgpu::BindGroupLayout,
    /// count_blocks, fill_blocks.
    passes: Vec<wgpu::ComputePipeline>,
    scan: Scan,
    scratch: Option<Scratch>,
    group: Option<wgpu::BindGroup>,
    scan_group: Option<wgpu::BindGroup>,
}

impl PlaneList {
    /// Builds the kernels (inside the caller's validation scope).
    pub fn new(device: &wgpu::Device, scalar: &str) -> Self {
        let layout = storage_layout(device, 6, "plane list");
        let source = format!("{scalar}\n{}", include_str!("kernels/plane_list.wgsl"));
        let passes = pipelines(device, &layout, source, "plane list", &["count_blocks", "fill_blocks"]);
        PlaneList { layout, passes, scan: Scan::new(device, scalar), scratch: None, group: None, scan_group: None }
    }

    /// Device memory of the scratch for `n` elements, `planes` planes and `blocks` blocks
    /// (with the room [`PlaneList::reserve`] gives them), bytes.
    pub fn scratch_bytes(n: usize, planes: usize, blocks: usize) -> u64 {
        let starts = n as u64 + 1;
        let room = with_room(blocks as u64);
        (8 * (HEAD + PLANE * planes)) as u64 + 24 * planes as u64 * room + 4 * (starts + Scan::block_words(starts))
    }

    /// Sizes the scratch for `world` (keeping the new blocks' room), writes the parameters
    /// and binds the step's buffers of the positions, the properties and the springs.
    pub fn bind(&mut self, gpu: &Gpu, world: &World, step: [&wgpu::Buffer; 3]) {
        let device = &gpu.device;
        let (n, np) = (world.particles.len(), world.planes.len());
        if self.scratch.as_ref().is_none_or(|s| s.elements != n || s.planes != np) {
            let starts = n as u64 + 1;
            self.scratch = Some(Scratch {
                elements: n,
                planes: np,
                params: scratch_buffer(device, "plane list parameters", 8 * (HEAD + PLANE * np) as u64),
                block_start: scratch_buffer(device, "block starts", 4 * starts),
                block_sums: scratch_buffer(device, "block sums", 4 * Scan::block_words(starts)),
                new_blocks: scratch_buffer(device, "new blocks", 0),
            });
        }
        let s = self.scratch.as_ref().expect("sized above");
        let mut p = vec![n as f64, np as f64, world.neighbours.skin, 0.0];
        p.extend(plane_floats(world));
        gpu.queue.write_buffer(&s.params, 0, bytemuck::cast_slice(&p));
        self.scan_group = Some(self.scan.group(device, &s.block_start, &s.block_sums));
        self.regroup(device, step);
    }

    /// Makes the new blocks' scratch hold `blocks` blocks, with room to grow ([`with_room`]).
    pub fn reserve(&mut self, gpu: &Gpu, blocks: usize, step: [&wgpu::Buffer; 3]) {
        let s = self.scratch.as_mut().expect("the plane list is bound before it is filled");
        let width = 24 * s.planes as u64;
        if s.new_blocks.size() < width * blocks as u64 {
            s.new_blocks = scratch_buffer(&gpu.device, "new blocks", width * with_room(blocks as u64));
            self.regroup(&gpu.device, step);
        }
    }

    fn regroup(&mut self, device: &wgpu::Device, step: [&wgpu::Buffer; 3]) {
        let s = self.scratch.as_ref().expect("sized before it is bound");
        let all = [&s.params, step[0], step[1], step[2], &s.block_start, &s.new_blocks];
        self.group = Some(storage_group(device, &self.layout, &all, "plane list"));
    }

    fn scratch(&self) -> &Scratch {
        self.scratch.as_ref().expect("the plane list is bound before it records")
    }

    fn dispatch(&self, pass: &mut wgpu::ComputePass, which: usize) {
        let n = self.scratch().elements as u64;
        if n == 0 {
            return;
        }
        pass.set_pipeline(&self.passes[which]);
        pass.set_bind_group(0, self.group.as_ref(), &[]);
        let (x, y) = groups(n, WORKGROUP as u64);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records which elements hold a block and where: afterwards the block starts hold the
    /// number of blocks at [n] ([`PlaneList::total`]).
    pub fn record_counts(&self, encoder: &mut wgpu::CommandEncoder) {
        let s = self.scratch();
        encoder.clear_buffer(&s.block_start, 0, None);
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, 0);
        self.scan.record(&mut pass, self.scan_group.as_ref().expect("bound with the scratch"), &s.block_start);
    }

    /// Where the number of blocks lies: the block starts' buffer, at this byte offset.
    pub fn total(&self) -> (&wgpu::Buffer, u64) {
        let s = self.scratch();
        (&s.block_start, 4 * s.elements as u64)
    }

    /// Records the new column into the step's springs and the new blocks into the scratch,
    /// carried over from the old blocks; the caller copies [`PlaneList::new_blocks`] in behind
    /// the column.
    pub fn record_fill(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        self.dispatch(&mut pass, 1);
    }

    /// The scratch the new blocks are filled into.
    pub fn new_blocks(&self) -> &wgpu::Buffer {
        &self.scratch().new_blocks
    }
}
