//! wgpu compute kernels for the radiance field (`field.wgsl`): sample forward and backward
//! passes of the network, ray compositing with its backward pass, and Adam, with parameters and
//! optimiser state kept on the device. The CPU backend in `n2p-nerf` (`net`,
//! `render`) is the reference these kernels are tested against.

use std::borrow::Cow;

use wgpu::util::DeviceExt;

mod contract;
mod resident;
pub use resident::{MarchParams, RenderMarch, RenderedRay, Resident, ResidentViews, StartingOccupancy, StepRecord};

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no wgpu adapter: {0} (install a Vulkan driver; Debian's mesa-vulkan-drivers gives a software one)")]
    NoAdapter(String),
    #[error("every adapter is hidden by {HIDE_ADAPTERS}={0} (unset it to use the GPU)")]
    Hidden(String),
    #[error("the only adapter is `{0}`, a CPU software renderer; the CPU backend is faster there")]
    SoftwareOnly(String),
    #[error("requesting a device from `{adapter}`: {message}")]
    Device { adapter: String, message: String },
    #[error(
        "the GPU backend supports up to 16 levels of at most 2 features and MLPs up to 64 wide with up to 15 geometry features; got {0}"
    )]
    Unsupported(String),
    #[error("{0} is not implemented on the GPU backend (the CPU backend has it)")]
    NotOnGpu(&'static str),
    #[error("reading back from the GPU: {0}")]
    Readback(String),
    #[error("the kernels' binding contract: {0} (a bug in n2p-nerf-gpu; its tests check the contract)")]
    Contract(String),
}

/// Setting this variable (to anything but empty or `0`) hides every adapter from n2p, so the CPU
/// paths and their messages can be exercised on machines with a GPU.
pub const HIDE_ADAPTERS: &str = "N2P_NO_GPU";

/// Whether this process has a usable hardware adapter: its name, or why not (the same errors as
/// [`Gpu::new`] without software adapters). Probed once per process and remembered, so the
/// scheduler can ask it of every node that may run on a GPU at no further cost.
pub fn hardware_adapter() -> &'static Result<String, GpuError> {
    static PROBED: std::sync::OnceLock<Result<String, GpuError>> = std::sync::OnceLock::new();
    PROBED.get_or_init(|| Gpu::new(false).map(|g| g.info.name))
}

/// The network's shape and where each block sits in the flat parameter vector (the same layout
/// as the CPU backend's `Layout`).
#[derive(Debug, Clone, PartialEq)]
pub struct NetDesc {
    pub levels: u32,
    pub features: u32,
    pub table: u32,
    pub level_res: Vec<u32>,
    pub hidden: u32,
    pub geo: u32,
    pub enc_dim: u32,
    pub d1: u32,
    pub d2: u32,
    pub c1: u32,
    pub c2: u32,
    pub c3: u32,
    pub total: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Cfg {
    levels: u32,
    features: u32,
    table: u32,
    hidden: u32,
    geo: u32,
    enc_dim: u32,
    count: u32,
    n_rays: u32,
    d1: u32,
    d2: u32,
    c1: u32,
    c2: u32,
    c3: u32,
    total: u32,
    lr: f32,
    step: f32,
    res: [u32; 16],
}

/// An adapter, its device, and the compiled kernels.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    layout: wgpu::BindGroupLayout,
    forward: wgpu::ComputePipeline,
    density: wgpu::ComputePipeline,
    backward: wgpu::ComputePipeline,
    composite: wgpu::ComputePipeline,
    adam: wgpu::ComputePipeline,
    resident: ResidentKernels,
}

/// The resident loop's and the renderer's kernels and bind-group layouts (group 1: marching,
/// group 2: statistics and occupancy, group 3: rendering).
struct ResidentKernels {
    count: wgpu::ComputePipeline,
    scan: wgpu::ComputePipeline,
    emit: wgpu::ComputePipeline,
    loss: wgpu::ComputePipeline,
    occupancy: wgpu::ComputePipeline,
    render: wgpu::ComputePipeline,
    march_layout: wgpu::BindGroupLayout,
    state_layout: wgpu::BindGroupLayout,
    render_layout: wgpu::BindGroupLayout,
    empty_layout: wgpu::BindGroupLayout,
}

impl Gpu {
    /// The first adapter wgpu finds (`WGPU_ADAPTER_NAME`, `WGPU_BACKEND` select one). With
    /// `allow_software` false, a CPU software adapter (lavapipe) is refused.
    pub fn new(allow_software: bool) -> Result<Self, GpuError> {
        if let Some(v) = std::env::var_os(HIDE_ADAPTERS).map(|v| v.to_string_lossy().into_owned()).filter(|v| !v.is_empty() && v != "0") {
            return Err(GpuError::Hidden(v));
        }
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(&instance, None))
            .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        if info.device_type == wgpu::DeviceType::Cpu && !allow_software {
            return Err(GpuError::SoftwareOnly(info.name));
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("n2p"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| GpuError::Device { adapter: info.name.clone(), message: e.to_string() })?;
        // A kernel the driver refuses is an error of this call, not a panic in wgpu's handler.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        // One module: the network's kernels and the resident loop's, which share its functions.
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("field.wgsl + resident.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(contract::SOURCE)),
        });
        // Layouts from the WGSL's own declarations (contract.rs): binding numbers and access
        // are written once, in the shader.
        let contract = contract::Contract::shipped().map_err(GpuError::Contract)?;
        let group = |label: &str, group: u32| {
            device
                .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &contract.layout_entries(group) })
        };
        let layout = group("field", 0);
        let march_layout = group("march", 1);
        let state_layout = group("state", 2);
        let render_layout = group("render", 3);
        let empty_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("empty"), entries: &[] });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("field"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pl),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let (forward, density, backward, composite, adam) = (
            pipeline("sample_forward"),
            pipeline("density_only"),
            pipeline("sample_backward"),
            pipeline("ray_composite"),
            pipeline("adam"),
        );
        let with_layout = |entry: &str, groups: &[&wgpu::BindGroupLayout]| {
            let groups: Vec<Option<&wgpu::BindGroupLayout>> = groups.iter().map(|g| Some(*g)).collect();
            let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(entry),
                bind_group_layouts: &groups,
                immediate_size: 0,
            });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pl),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let resident = ResidentKernels {
            count: with_layout("rays_count", &[&empty_layout, &march_layout]),
            scan: with_layout("rays_scan", &[&empty_layout, &march_layout]),
            emit: with_layout("rays_emit", &[&empty_layout, &march_layout]),
            loss: with_layout("loss_reduce", &[&layout, &empty_layout, &state_layout]),
            occupancy: with_layout("occupancy_update", &[&layout, &empty_layout, &state_layout]),
            render: with_layout("render_composite", &[&layout, &empty_layout, &empty_layout, &render_layout]),
            march_layout,
            state_layout,
            render_layout,
            empty_layout,
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device { adapter: info.name.clone(), message: format!("compiling the kernels: {e}") });
        }
        Ok(Self { device, queue, info, layout, forward, density, backward, composite, adam, resident })
    }

    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
}

/// A field's parameters and Adam state on the device.
pub struct GpuField<'g> {
    gpu: &'g Gpu,
    desc: NetDesc,
    params: wgpu::Buffer,
    grads: wgpu::Buffer,
    m: wgpu::Buffer,
    v: wgpu::Buffer,
    cfg: wgpu::Buffer,
    /// [0]: the sample count the sample kernels cover.
    meta: wgpu::Buffer,
    step: u32,
}

/// One training batch, flattened: samples ray-major.
pub struct Batch<'a> {
    /// Position in [0,1]^3 and step length per sample.
    pub pos_dt: &'a [[f32; 4]],
    pub dirs: &'a [[f32; 4]],
    /// (first sample, count) per ray.
    pub spans: &'a [[u32; 2]],
    pub backgrounds: &'a [[f32; 4]],
    pub targets: &'a [[f32; 4]],
}

impl<'g> GpuField<'g> {
    pub fn new(gpu: &'g Gpu, desc: NetDesc, params: &[f32]) -> Result<Self, GpuError> {
        if desc.levels > 16 || desc.features > 2 || desc.hidden > 64 || desc.geo > 15 || desc.enc_dim > 32 {
            return Err(GpuError::Unsupported(format!("{desc:?}")));
        }
        let d = &gpu.device;
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let params = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::cast_slice(params),
            usage,
        });
        let zeros = |label| {
            d.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: desc.total as u64 * 4, usage, mapped_at_creation: false })
        };
        let (grads, m, v) = (zeros("grads"), zeros("adam_m"), zeros("adam_v"));
        let cfg = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cfg"),
            size: std::mem::size_of::<Cfg>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let meta = d.create_buffer(&wgpu::BufferDescriptor { label: Some("meta"), size: 16, usage, mapped_at_creation: false });
        Ok(Self { gpu, desc, params, grads, m, v, cfg, meta, step: 0 })
    }

    fn write_cfg(&self, count: u32, n_rays: u32, lr: f32, step: f32) {
        let d = &self.desc;
        let mut res = [0u32; 16];
        for (r, l) in res.iter_mut().zip(&d.level_res) {
            *r = *l;
        }
        let c = Cfg {
            levels: d.levels,
            features: d.features,
            table: d.table,
            hidden: d.hidden,
            geo: d.geo,
            enc_dim: d.enc_dim,
            count,
            n_rays,
            d1: d.d1,
            d2: d.d2,
            c1: d.c1,
            c2: d.c2,
            c3: d.c3,
            total: d.total,
            lr,
            step,
            res,
        };
        self.gpu.queue.write_buffer(&self.cfg, 0, bytemuck::bytes_of(&c));
    }

    /// The uniform and the sample count, for calls whose samples the host provides.
    fn write_cfg_and_count(&self, count: u32, n_rays: u32, lr: f32, step: f32) {
        self.write_cfg(count, n_rays, lr, step);
        self.gpu.queue.write_buffer(&self.meta, 0, bytemuck::bytes_of(&[count, n_rays, 0, 0]));
    }

    fn buffer<T: bytemuck::Pod>(&self, label: &str, data: &[T], min_elems: usize, elem: usize) -> wgpu::Buffer {
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        if data.is_empty() {
            return self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (min_elems.max(1) * elem) as u64,
                usage,
                mapped_at_creation: false,
            });
        }
        self.gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(data),
            usage,
        })
    }

    /// Group 0: the field's own buffers and `per_call`'s, each named by the WGSL variable it
    /// fills (`pos_dt`, `dirs`, `out_s`, `grad_s`, `ray_span`, `ray_bg`, `ray_target`,
    /// `ray_loss`). Variables a call leaves out get their own small buffer (one buffer cannot be
    /// bound both read-only and read-write in a dispatch).
    fn bind_group0(&self, label: &str, per_call: &[(&str, &wgpu::Buffer)]) -> Result<wgpu::BindGroup, GpuError> {
        const PER_CALL: [&str; 8] = ["pos_dt", "dirs", "out_s", "grad_s", "ray_span", "ray_bg", "ray_target", "ray_loss"];
        let missing: Vec<&str> = PER_CALL.iter().copied().filter(|v| !per_call.iter().any(|(n, _)| n == v)).collect();
        let dummies: Vec<wgpu::Buffer> = missing.iter().map(|_| self.buffer::<[f32; 4]>("unused", &[], 1, 16)).collect();
        let mut named: Vec<(&str, &wgpu::Buffer)> = vec![
            ("cfg", &self.cfg),
            ("params", &self.params),
            ("grads", &self.grads),
            ("adam_m", &self.m),
            ("adam_v", &self.v),
            ("sample_meta", &self.meta),
        ];
        named.extend_from_slice(per_call);
        named.extend(missing.iter().copied().zip(&dummies));
        contract::bind_named(&self.gpu.device, label, &self.gpu.layout, 0, &named)
    }

    /// Runs `passes` (pipeline, items, workgroup size) with group 0 bound (see [`GpuField::bind_group0`]).
    fn run(&self, passes: &[(&wgpu::ComputePipeline, u32, u32)], per_call: &[(&str, &wgpu::Buffer)]) -> Result<(), GpuError> {
        let g = self.gpu;
        let bind = self.bind_group0("field", per_call)?;
        let mut enc = g.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("field") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("field"), timestamp_writes: None });
            pass.set_bind_group(0, &bind, &[]);
            for (pipeline, items, group) in passes {
                pass.set_pipeline(pipeline);
                let groups = items.div_ceil(*group).max(1);
                pass.dispatch_workgroups(groups.min(65535), groups.div_ceil(65535), 1);
            }
        }
        g.queue.submit([enc.finish()]);
        Ok(())
    }

    fn read<T: bytemuck::Pod>(&self, src: &wgpu::Buffer, elems: usize) -> Result<Vec<T>, GpuError> {
        let size = (elems * std::mem::size_of::<T>()) as u64;
        let staging = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.read_via(src, &staging, size)
    }

    /// Copies the first `bytes` of `src` into `staging` (MAP_READ, reused by the resident loop)
    /// and reads them.
    fn read_via<T: bytemuck::Pod>(&self, src: &wgpu::Buffer, staging: &wgpu::Buffer, bytes: u64) -> Result<Vec<T>, GpuError> {
        let g = self.gpu;
        if bytes == 0 {
            return Ok(Vec::new());
        }
        let mut enc = g.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(src, 0, staging, 0, bytes);
        g.queue.submit([enc.finish()]);
        let slice = staging.slice(..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        g.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv().map_err(|e| GpuError::Readback(e.to_string()))?.map_err(|e| GpuError::Readback(e.to_string()))?;
        let data = {
            let view = slice.get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        staging.unmap();
        Ok(data)
    }

    /// Density and colour of samples: `(sigma, r, g, b)` each.
    pub fn forward(&self, pos: &[[f32; 4]], dirs: &[[f32; 4]]) -> Result<Vec<[f32; 4]>, GpuError> {
        let n = pos.len();
        self.write_cfg_and_count(n as u32, 0, 0.0, 0.0);
        let (p, d) = (self.buffer("pos", pos, 1, 16), self.buffer("dirs", dirs, 1, 16));
        let out = self.buffer::<[f32; 4]>("out", &[], n, 16);
        self.run(&[(&self.gpu.forward, n as u32, 64)], &[("pos_dt", &p), ("dirs", &d), ("out_s", &out)])?;
        self.read(&out, n)
    }

    /// Densities only (occupancy updates).
    pub fn density(&self, pos: &[[f32; 4]]) -> Result<Vec<f32>, GpuError> {
        let n = pos.len();
        self.write_cfg_and_count(n as u32, 0, 0.0, 0.0);
        let p = self.buffer("pos", pos, 1, 16);
        let out = self.buffer::<[f32; 4]>("out", &[], n, 16);
        self.run(&[(&self.gpu.density, n as u32, 64)], &[("pos_dt", &p), ("out_s", &out)])?;
        Ok(self.read::<[f32; 4]>(&out, n)?.into_iter().map(|o| o[0]).collect())
    }

    /// Parameter gradients of `sum_i dot(d_out_i, (sigma_i, rgb_i))`; leaves the device's
    /// gradient buffer zeroed.
    pub fn gradients(&self, pos: &[[f32; 4]], dirs: &[[f32; 4]], d_out: &[[f32; 4]]) -> Result<Vec<f32>, GpuError> {
        let n = pos.len();
        self.write_cfg_and_count(n as u32, 0, 0.0, 0.0);
        let (p, d, gs) = (self.buffer("pos", pos, 1, 16), self.buffer("dirs", dirs, 1, 16), self.buffer("grad_s", d_out, 1, 16));
        self.run(&[(&self.gpu.backward, n as u32, 32)], &[("pos_dt", &p), ("dirs", &d), ("grad_s", &gs)])?;
        let bits: Vec<u32> = self.read(&self.grads, self.desc.total as usize)?;
        self.clear_gradients();
        Ok(bits.into_iter().map(f32::from_bits).collect())
    }

    /// One training step on the device: forward, composite with loss, backward, Adam. Returns
    /// the mean loss over the batch's rays.
    /// Uploads a batch and runs forward, composite and backward (and Adam when `lr` is given);
    /// returns the mean loss over the batch's rays.
    fn batch_passes(&self, batch: &Batch<'_>, lr: Option<f32>) -> Result<f32, GpuError> {
        let (n, r) = (batch.pos_dt.len(), batch.spans.len());
        self.write_cfg_and_count(n as u32, r as u32, lr.unwrap_or(0.0), self.step.max(1) as f32);
        let p = self.buffer("pos", batch.pos_dt, 1, 16);
        let d = self.buffer("dirs", batch.dirs, 1, 16);
        let out = self.buffer::<[f32; 4]>("out", &[], n, 16);
        let gs = self.buffer::<[f32; 4]>("grad_s", &[], n, 16);
        let spans = self.buffer("spans", batch.spans, 1, 8);
        let bg = self.buffer("bg", batch.backgrounds, 1, 16);
        let target = self.buffer("target", batch.targets, 1, 16);
        let loss = self.buffer::<f32>("loss", &[], r, 4);
        let gpu = self.gpu;
        let mut passes = vec![(&gpu.forward, n as u32, 64), (&gpu.composite, r as u32, 64), (&gpu.backward, n as u32, 32)];
        if lr.is_some() {
            passes.push((&gpu.adam, self.desc.total, 256));
        }
        let per_call = [
            ("pos_dt", &p),
            ("dirs", &d),
            ("out_s", &out),
            ("grad_s", &gs),
            ("ray_span", &spans),
            ("ray_bg", &bg),
            ("ray_target", &target),
            ("ray_loss", &loss),
        ];
        self.run(&passes, &per_call)?;
        let losses: Vec<f32> = self.read(&loss, r)?;
        Ok(losses.iter().sum::<f32>() / r.max(1) as f32)
    }

    /// One training step on the device: forward, composite with loss, backward, Adam. Returns
    /// the mean loss over the batch's rays.
    pub fn train_step(&mut self, batch: &Batch<'_>, lr: f32) -> Result<f32, GpuError> {
        self.step += 1;
        self.batch_passes(batch, Some(lr))
    }

    /// The batch's mean loss and its parameter gradients (forward, composite, backward; no
    /// update). Leaves the device's gradient buffer zeroed.
    pub fn loss_and_gradients(&self, batch: &Batch<'_>) -> Result<(f32, Vec<f32>), GpuError> {
        let loss = self.batch_passes(batch, None)?;
        let bits: Vec<u32> = self.read(&self.grads, self.desc.total as usize)?;
        self.clear_gradients();
        Ok((loss, bits.into_iter().map(f32::from_bits).collect()))
    }

    fn clear_gradients(&self) {
        let g = self.gpu;
        let mut enc = g.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("clear") });
        enc.clear_buffer(&self.grads, 0, None);
        g.queue.submit([enc.finish()]);
    }

    pub fn params(&self) -> Result<Vec<f32>, GpuError> {
        self.read(&self.params, self.desc.total as usize)
    }

    /// Replaces the parameters (keeping Adam's state), e.g. to evaluate perturbed weights.
    pub fn set_params(&self, params: &[f32]) {
        self.gpu.queue.write_buffer(&self.params, 0, bytemuck::cast_slice(params));
    }
}
