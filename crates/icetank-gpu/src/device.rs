//! Choosing the GPU: a wgpu adapter that offers 64-bit float shaders.

use std::fmt;

/// What the stepper needs of an adapter.
const REQUIRED: wgpu::Features = wgpu::Features::SHADER_F64;

/// One adapter wgpu found, and what it lacks for the stepper (nothing: it qualifies).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdapterReport {
    pub name: String,
    /// Vulkan, Metal, DX12, GL.
    pub backend: String,
    /// Discrete, integrated, virtual, CPU (a software driver such as Mesa's lavapipe).
    pub device_type: String,
    pub driver: String,
    pub lacks: Vec<&'static str>,
}

impl fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}, {}, driver {})", self.name, self.backend, self.device_type, self.driver)?;
        if !self.lacks.is_empty() {
            write!(f, ": lacks {}", self.lacks.join(", "))?;
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("{}", no_adapter_message(found))]
    NoAdapter { found: Vec<AdapterReport> },
    #[error("the GPU {adapter} would not open a device: {what}")]
    Device { adapter: String, what: String },
}

fn no_adapter_message(found: &[AdapterReport]) -> String {
    let mut m =
        String::from("no GPU adapter offers 64-bit float shaders (wgpu SHADER_F64), which the gpu backend needs");
    if found.is_empty() {
        m.push_str(": no Vulkan adapter was found at all");
    } else {
        m.push_str(". Found:");
        for a in found {
            m.push_str(&format!("\n  - {a}"));
        }
    }
    m.push_str(
        "\nA GPU needs its Vulkan driver (NVIDIA's, or Mesa's radv for AMD); without a GPU, Mesa's software \
         driver lavapipe qualifies (Debian/Ubuntu: apt-get install mesa-vulkan-drivers). Or run with --backend cpu",
    );
    m
}

/// An open device and its queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterReport,
    /// The largest storage buffer the device binds, bytes.
    pub max_buffer: u64,
    /// Whether the device writes timestamps at the start and end of a pass (wgpu
    /// `TIMESTAMP_QUERY`), which a profile of the kernels needs.
    pub timestamps: bool,
}

impl fmt::Debug for Gpu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Gpu({})", self.adapter)
    }
}

fn report(adapter: &wgpu::Adapter) -> AdapterReport {
    let info = adapter.get_info();
    let features = adapter.features();
    let mut lacks = Vec::new();
    if !features.contains(wgpu::Features::SHADER_F64) {
        lacks.push("64-bit float shaders (SHADER_F64)");
    }
    let device_type = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => "discrete GPU",
        wgpu::DeviceType::IntegratedGpu => "integrated GPU",
        wgpu::DeviceType::VirtualGpu => "virtual GPU",
        wgpu::DeviceType::Cpu => "CPU (software)",
        wgpu::DeviceType::Other => "other",
    };
    let driver = if info.driver_info.is_empty() { info.driver.clone() } else { info.driver_info.clone() };
    AdapterReport {
        name: info.name,
        backend: format!("{:?}", info.backend),
        device_type: device_type.into(),
        driver,
        lacks,
    }
}

/// Every adapter wgpu finds, each with what it lacks.
pub fn adapters() -> Vec<AdapterReport> {
    let instance = instance();
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN)).iter().map(report).collect()
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = wgpu::Backends::VULKAN;
    wgpu::Instance::new(desc)
}

impl Gpu {
    /// Opens the best adapter that qualifies: a discrete GPU before an integrated one, before
    /// a software driver.
    pub fn open() -> Result<Gpu, GpuError> {
        let instance = instance();
        let all = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let rank = |a: &wgpu::Adapter| match a.get_info().device_type {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Other => 3,
            wgpu::DeviceType::Cpu => 4,
        };
        let Some(adapter) = all.iter().filter(|a| a.features().contains(REQUIRED)).min_by_key(|a| rank(a)) else {
            return Err(GpuError::NoAdapter { found: all.iter().map(report).collect() });
        };
        let limits = adapter.limits();
        // Timestamps only time a profile (GpuStepper::set_profiling); a device without them
        // runs the same.
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let optional = if timestamps { wgpu::Features::TIMESTAMP_QUERY } else { wgpu::Features::empty() };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("icetank"),
            required_features: REQUIRED | optional,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device { adapter: report(adapter).name, what: e.to_string() })?;
        let max_buffer = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        Ok(Gpu { device, queue, adapter: report(adapter), max_buffer, timestamps })
    }
}

/// Workgroup size of every per-item kernel (WORKGROUP in scalar.wgsl).
pub(crate) const WORKGROUP: u32 = 64;
/// Largest workgroup count per dimension the WebGPU limits guarantee.
const MAX_GROUPS: u32 = 65_535;

/// The workgroups of a dispatch over `items`, `per_group` to a workgroup, laid out in two
/// dimensions past the per-dimension limit (`item` in scalar.wgsl undoes it).
pub(crate) fn groups(items: u64, per_group: u64) -> (u32, u32) {
    let g = items.div_ceil(per_group).max(1) as u32;
    let x = g.min(MAX_GROUPS);
    (x, g.div_ceil(x))
}

/// A bind group layout of `bindings` read–write storage buffers, numbered from 0.
/// A buffer the kernels read and write and the host copies to and from, of at least `bytes`
/// (a multiple of 16 bytes, never empty).
pub(crate) fn scratch_buffer(device: &wgpu::Device, label: &str, bytes: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(4).div_ceil(16) * 16,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

pub(crate) fn storage_layout(device: &wgpu::Device, bindings: u32, label: &str) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..bindings)
        .map(|binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: false },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries })
}

/// A bind group of `buffers` over a [`storage_layout`], each bound whole at its index.
pub(crate) fn storage_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    buffers: &[&wgpu::Buffer],
    label: &str,
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(k, b)| wgpu::BindGroupEntry { binding: k as u32, resource: b.as_entire_binding() })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
}
