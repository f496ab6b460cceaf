//! The device-resident training loop: the training views go up once; each step the host sends
//! only the step's rays (a pixel index and a background colour each, 16 bytes), and the device
//! marches them through its occupancy bitfield, compacts their samples with a prefix sum, runs
//! the network forward and backward over exactly those samples (indirect dispatch), composites,
//! reduces the loss into a history buffer, runs Adam and, when asked, updates the occupancy grid.
//! Every buffer and bind group is made once; nothing is read back inside the step loop: the host
//! reads the history every few steps ([`Resident::finish_steps`]).

use wgpu::util::DeviceExt;

use crate::{GpuError, GpuField};

/// The training views as the device keeps them for a whole run.
pub struct ResidentViews<'a> {
    /// Straight RGBA of every training pixel, view after view.
    pub rgba: &'a [[f32; 4]],
    /// Each pixel's field-space unit ray direction.
    pub dirs: &'a [[f32; 3]],
    /// The view each pixel belongs to.
    pub pixel_view: &'a [u32],
    /// Each view's camera centre in field space.
    pub origins: &'a [[f32; 3]],
}

/// How rays are marched and the occupancy grid kept (the CPU backend's `MarchConfig` and update
/// constants).
#[derive(Debug, Clone, Copy)]
pub struct MarchParams {
    pub near: f32,
    pub far: f32,
    pub step_len: f32,
    pub max_samples: u32,
    pub rays_per_step: u32,
    pub decay: f32,
    pub threshold: f32,
}

/// The occupancy grid a run starts from: per cell (x fastest), the decayed maximum density
/// (`f32::MAX`: not yet measured), whether it is occupied, and whether it lies in the hull the
/// masks left (cells outside never become occupied).
pub struct StartingOccupancy<'a> {
    pub res: u32,
    pub density: &'a [f32],
    pub occupied: &'a [bool],
    pub hull: &'a [bool],
}

/// What the device recorded of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Mean squared error over the step's rays.
    pub loss: f32,
    /// Samples the step's rays marched.
    pub samples: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct MarchUniform {
    near: f32,
    far: f32,
    step_len: f32,
    max_samples: u32,
    occ_res: u32,
    n_rays: u32,
    capacity: u32,
    pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct StateUniform {
    slot: u32,
    n_rays: u32,
    occ_res: u32,
    seed: u32,
    decay: f32,
    threshold: f32,
    step_len: f32,
    pad: u32,
}

/// A training run's device state; borrows the field whose parameters it trains.
pub struct Resident<'f, 'g> {
    field: &'f mut GpuField<'g>,
    params: MarchParams,
    occ_res: u32,
    batch: wgpu::Buffer,
    state: wgpu::Buffer,
    indirect: wgpu::Buffer,
    history: wgpu::Buffer,
    history_staging: wgpu::Buffer,
    cell_density: wgpu::Buffer,
    bits: wgpu::Buffer,
    bits_staging: wgpu::Buffer,
    group0: wgpu::BindGroup,
    group1: wgpu::BindGroup,
    group2: wgpu::BindGroup,
    empty: wgpu::BindGroup,
    /// Steps queued since the last read, at most `slots`.
    queued: u32,
    slots: u32,
}

/// A storage or uniform buffer holding `contents` (16 zero bytes when empty: a binding may not be).
fn init_buffer(d: &wgpu::Device, label: &str, contents: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
    let contents = if contents.is_empty() { &[0u8; 16][..] } else { contents };
    d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
}

/// An uninitialised buffer of at least `bytes` (and at least 16).
fn sized_buffer(d: &wgpu::Device, label: &str, bytes: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    d.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes.max(16), usage, mapped_at_creation: false })
}

/// The marching pass over `n_rays` rays (count, scan, emit) with `march` as group 1.
fn encode_march(k: &crate::ResidentKernels, enc: &mut wgpu::CommandEncoder, empty: &wgpu::BindGroup, march: &wgpu::BindGroup, n_rays: u32) {
    let (x, y) = split(n_rays.div_ceil(64));
    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("march"), timestamp_writes: None });
    pass.set_bind_group(0, empty, &[]);
    pass.set_bind_group(1, march, &[]);
    pass.set_pipeline(&k.count);
    pass.dispatch_workgroups(x, y, 1);
    pass.set_pipeline(&k.scan);
    pass.dispatch_workgroups(1, 1, 1);
    pass.set_pipeline(&k.emit);
    pass.dispatch_workgroups(x, y, 1);
}

/// A dispatch of `groups` workgroups as rows of at most 65,535 (the kernels fold y into x).
fn split(groups: u32) -> (u32, u32) {
    (groups.clamp(1, 65535), groups.div_ceil(65535).max(1))
}

fn pack_bits(flags: &[bool]) -> Vec<u32> {
    let mut words = vec![0u32; flags.len().div_ceil(32).max(1)];
    for (i, f) in flags.iter().enumerate() {
        if *f {
            words[i / 32] |= 1 << (i % 32);
        }
    }
    words
}

impl<'f, 'g> Resident<'f, 'g> {
    /// Uploads the views and the starting grid and makes every buffer the loop needs; up to
    /// `slots` steps may be queued between two [`Resident::finish_steps`].
    pub fn new(
        field: &'f mut GpuField<'g>,
        views: &ResidentViews<'_>,
        params: MarchParams,
        occupancy: &StartingOccupancy<'_>,
        slots: u32,
    ) -> Result<Self, GpuError> {
        let gpu = field.gpu;
        let d = &gpu.device;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let init = |label: &str, contents: &[u8], usage| init_buffer(d, label, contents, usage);
        let sized = |label: &str, bytes: u64, usage| sized_buffer(d, label, bytes, usage);
        let n_rays = params.rays_per_step.max(1);
        // Room for every ray's every sample, or as much as the device binds: a step that marches
        // more keeps its first samples in ray order and says so (`finish_steps` warns).
        let max_binding = d.limits().max_storage_buffer_binding_size;
        let capacity = (n_rays as u64 * params.max_samples.max(1) as u64).min(max_binding / 16).min(u32::MAX as u64);
        let dirs: Vec<[f32; 4]> = views.dirs.iter().zip(views.pixel_view).map(|(v, i)| [v[0], v[1], v[2], f32::from_bits(*i)]).collect();
        let origins: Vec<[f32; 4]> = views.origins.iter().map(|o| [o[0], o[1], o[2], 0.0]).collect();
        let pixel_rgba = init("pixel_rgba", bytemuck::cast_slice(views.rgba), storage);
        let pixel_dir = init("pixel_dir", bytemuck::cast_slice(&dirs), storage);
        let view_origin = init("view_origin", bytemuck::cast_slice(&origins), storage);
        let batch = sized("batch", n_rays as u64 * 16, storage);
        let bits = init("occupancy_bits", bytemuck::cast_slice(&pack_bits(occupancy.occupied)), storage);
        let hull = init("hull_bits", bytemuck::cast_slice(&pack_bits(occupancy.hull)), storage);
        let cell_density = init("cell_density", bytemuck::cast_slice(occupancy.density), storage);
        let ray_counts = sized("ray_counts", n_rays as u64 * 4, storage);
        let pos_dt = sized("pos_dt", capacity * 16, storage);
        let sample_dirs = sized("dirs", capacity * 16, storage);
        let out = sized("out", capacity * 16, storage);
        let grad_s = sized("grad_s", capacity * 16, storage);
        let spans = sized("spans", n_rays as u64 * 8, storage);
        let bg = sized("bg", n_rays as u64 * 16, storage);
        let target = sized("target", n_rays as u64 * 16, storage);
        let loss = sized("loss", n_rays as u64 * 4, storage);
        let indirect = sized("indirect", 32, storage | wgpu::BufferUsages::INDIRECT);
        let slots = slots.max(1);
        let history = sized("history", slots as u64 * 16, storage);
        let map = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let history_staging = sized("history_staging", slots as u64 * 16, map);
        let bits_staging = sized("bits_staging", bits.size(), map);
        let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let march = MarchUniform {
            near: params.near,
            far: params.far,
            step_len: params.step_len,
            max_samples: params.max_samples,
            occ_res: occupancy.res,
            n_rays,
            capacity: capacity as u32,
            pad: 0,
        };
        let march = init("march", bytemuck::bytes_of(&march), uniform);
        let state = sized("state", std::mem::size_of::<StateUniform>() as u64, uniform);
        let bind =
            |label: &str, layout, group, named: &[(&str, &wgpu::Buffer)]| crate::contract::bind_named(d, label, layout, group, named);
        let k = &gpu.resident;
        let per_call = [
            ("pos_dt", &pos_dt),
            ("dirs", &sample_dirs),
            ("out_s", &out),
            ("grad_s", &grad_s),
            ("ray_span", &spans),
            ("ray_bg", &bg),
            ("ray_target", &target),
            ("ray_loss", &loss),
        ];
        let group0 = field.bind_group0("resident field", &per_call)?;
        let march_named = [
            ("mc", &march),
            ("pixel_rgba", &pixel_rgba),
            ("pixel_dir", &pixel_dir),
            ("view_origin", &view_origin),
            ("batch", &batch),
            ("occ_bits", &bits),
            ("ray_counts", &ray_counts),
            ("w_pos_dt", &pos_dt),
            ("w_dirs", &sample_dirs),
            ("w_span", &spans),
            ("w_bg", &bg),
            ("w_target", &target),
            ("w_meta", &field.meta),
            ("indirect", &indirect),
        ];
        let group1 = bind("resident march", &k.march_layout, 1, &march_named)?;
        let state_named =
            [("st", &state), ("history", &history), ("cell_density", &cell_density), ("grid_bits", &bits), ("hull_bits", &hull)];
        let group2 = bind("resident state", &k.state_layout, 2, &state_named)?;
        let empty = d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("empty"), layout: &k.empty_layout, entries: &[] });
        Ok(Self {
            field,
            params,
            occ_res: occupancy.res,
            batch,
            state,
            indirect,
            history,
            history_staging,
            cell_density,
            bits,
            bits_staging,
            group0,
            group1,
            group2,
            empty,
            queued: 0,
            slots,
        })
    }

    /// Steps that can be queued before the history must be read.
    pub fn slots(&self) -> u32 {
        self.slots
    }

    /// Queues one training step on `rays` (global pixel index, background colour; exactly
    /// `rays_per_step` of them), and the occupancy update after it when `occupancy_seed` is
    /// given. Writes three small buffers and submits; reads nothing back.
    ///
    /// # Panics
    /// When more than [`Resident::slots`] steps are queued without reading the history, or the
    /// ray count differs from the one the buffers were made for.
    pub fn step(&mut self, rays: &[(u32, [f32; 3])], lr: f32, occupancy_seed: Option<u32>) {
        assert!(self.queued < self.slots, "read the history (finish_steps) before queuing more steps");
        let n = self.params.rays_per_step;
        assert_eq!(rays.len(), n as usize, "a step has rays_per_step rays");
        let g = self.field.gpu;
        self.field.step += 1;
        // The sample count is the device's own (the compaction writes it).
        self.field.write_cfg(0, n, lr, self.field.step as f32);
        let packed: Vec<[u32; 4]> = rays.iter().map(|(px, bg)| [*px, bg[0].to_bits(), bg[1].to_bits(), bg[2].to_bits()]).collect();
        g.queue.write_buffer(&self.batch, 0, bytemuck::cast_slice(&packed));
        let state = StateUniform {
            slot: self.queued,
            n_rays: n,
            occ_res: self.occ_res,
            seed: occupancy_seed.unwrap_or(0),
            decay: self.params.decay,
            threshold: self.params.threshold,
            step_len: self.params.step_len,
            pad: 0,
        };
        g.queue.write_buffer(&self.state, 0, bytemuck::bytes_of(&state));
        let k = &g.resident;
        let mut enc = g.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("resident step") });
        self.encode_march(&mut enc);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("network"), timestamp_writes: None });
            pass.set_bind_group(0, &self.group0, &[]);
            pass.set_pipeline(&g.forward);
            pass.dispatch_workgroups_indirect(&self.indirect, 0);
            pass.set_pipeline(&g.composite);
            let (x, y) = split(n.div_ceil(64));
            pass.dispatch_workgroups(x, y, 1);
            pass.set_pipeline(&g.backward);
            pass.dispatch_workgroups_indirect(&self.indirect, 16);
            pass.set_pipeline(&g.adam);
            let (x, y) = split(self.field.desc.total.div_ceil(256));
            pass.dispatch_workgroups(x, y, 1);
        }
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("state"), timestamp_writes: None });
            pass.set_bind_group(0, &self.group0, &[]);
            pass.set_bind_group(1, &self.empty, &[]);
            pass.set_bind_group(2, &self.group2, &[]);
            pass.set_pipeline(&k.loss);
            pass.dispatch_workgroups(1, 1, 1);
            if occupancy_seed.is_some() {
                let cells = self.occ_res.pow(3);
                let (x, y) = split(cells.div_ceil(32).div_ceil(64));
                pass.set_pipeline(&k.occupancy);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        g.queue.submit([enc.finish()]);
        self.queued += 1;
    }

    fn encode_march(&self, enc: &mut wgpu::CommandEncoder) {
        encode_march(&self.field.gpu.resident, enc, &self.empty, &self.group1, self.params.rays_per_step);
    }

    /// Waits for the queued steps and returns what each recorded, oldest first, with the share
    /// of cells occupied now.
    pub fn finish_steps(&mut self) -> Result<(Vec<StepRecord>, f32), GpuError> {
        let n = self.queued;
        self.queued = 0;
        let history: Vec<f32> = self.field.read_via(&self.history, &self.history_staging, n as u64 * 16)?;
        let bits: Vec<u32> = self.field.read_via(&self.bits, &self.bits_staging, self.bits.size())?;
        let cells = self.occ_res.pow(3) as usize;
        let occupied = bits.iter().map(|w| w.count_ones() as usize).sum::<usize>() as f32 / cells.max(1) as f32;
        let records = history
            .chunks_exact(4)
            .map(|h| {
                let (kept, marched) = (h[1].to_bits(), h[2].to_bits());
                if marched > kept {
                    tracing::warn!("a step marched {marched} samples; the device holds {kept}: the last rays lost their last samples");
                }
                StepRecord { loss: h[0], samples: kept }
            })
            .collect();
        Ok((records, occupied))
    }

    /// The occupancy grid now: per cell, the decayed maximum density and whether it is occupied.
    pub fn occupancy(&self) -> Result<(Vec<f32>, Vec<bool>), GpuError> {
        let cells = self.occ_res.pow(3) as usize;
        let bits: Vec<u32> = self.field.read_via(&self.bits, &self.bits_staging, self.bits.size())?;
        let density: Vec<f32> = self.field.read(&self.cell_density, cells)?;
        let occupied = (0..cells).map(|i| bits[i / 32] & (1 << (i % 32)) != 0).collect();
        Ok((density, occupied))
    }

    /// The current parameters.
    pub fn params(&self) -> Result<Vec<f32>, GpuError> {
        self.field.params()
    }
}

/// How [`GpuField::render`] marches: the CPU backend's `MarchConfig` and the grid's resolution.
#[derive(Debug, Clone, Copy)]
pub struct RenderMarch {
    pub near: f32,
    pub far: f32,
    pub step_len: f32,
    pub max_samples: u32,
    pub occ_res: u32,
}

/// One rendered ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderedRay {
    pub color: [f32; 3],
    pub opacity: f32,
    /// Where the cumulative weight reached one half, in field units along the ray.
    pub median: Option<f32>,
    pub samples: usize,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct RenderUniform {
    n_rays: u32,
    pad: [u32; 3],
    bg: [f32; 4],
}

impl GpuField<'_> {
    /// Renders rays (field-space origin and unit direction each) through an occupancy grid
    /// (`bits`: one per cell of `march.occ_res`^3, x fastest, 32 to a word) over a background:
    /// the training loop's marching and compaction, the per-sample forward pass, then one
    /// invocation per ray composites. Colour, opacity, median depth (field units), samples used.
    pub fn render(
        &self,
        rays: &[([f32; 3], [f32; 3])],
        bits: &[u32],
        march: &RenderMarch,
        bg: [f32; 3],
    ) -> Result<Vec<RenderedRay>, GpuError> {
        let g = self.gpu;
        let d = &g.device;
        let max_samples = march.max_samples.max(1) as u64;
        let per_chunk = ((d.limits().max_storage_buffer_binding_size / 16 / max_samples) as usize).clamp(1, 1 << 16);
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let init = |label: &str, contents: &[u8], usage| init_buffer(d, label, contents, usage);
        let sized = |label: &str, bytes: u64| sized_buffer(d, label, bytes, storage);
        let bits = init("render bits", bytemuck::cast_slice(bits), storage);
        let k = &g.resident;
        let empty = d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("empty"), layout: &k.empty_layout, entries: &[] });
        let bind =
            |label: &str, layout, group, named: &[(&str, &wgpu::Buffer)]| crate::contract::bind_named(d, label, layout, group, named);
        self.write_cfg(0, 0, 0.0, 0.0);
        let mut out = Vec::with_capacity(rays.len());
        for chunk in rays.chunks(per_chunk) {
            let n = chunk.len() as u32;
            let capacity = n as u64 * max_samples;
            // Each ray is its own "view" of one pixel: the training loop's marching kernels as they are.
            let dirs: Vec<[f32; 4]> = chunk.iter().enumerate().map(|(i, (_, d))| [d[0], d[1], d[2], f32::from_bits(i as u32)]).collect();
            let origins: Vec<[f32; 4]> = chunk.iter().map(|(o, _)| [o[0], o[1], o[2], 0.0]).collect();
            let batch: Vec<[u32; 4]> = (0..n).map(|i| [i, bg[0].to_bits(), bg[1].to_bits(), bg[2].to_bits()]).collect();
            let march_u = MarchUniform {
                near: march.near,
                far: march.far,
                step_len: march.step_len,
                max_samples: march.max_samples,
                occ_res: march.occ_res,
                n_rays: n,
                capacity: capacity as u32,
                pad: 0,
            };
            let march_buf = init("render march", bytemuck::bytes_of(&march_u), wgpu::BufferUsages::UNIFORM);
            let rgba = sized("render pixels", n as u64 * 16);
            let pixel_dir = init("render dirs", bytemuck::cast_slice(&dirs), storage);
            let view_origin = init("render origins", bytemuck::cast_slice(&origins), storage);
            let batch = init("render batch", bytemuck::cast_slice(&batch), storage);
            let counts = sized("render counts", n as u64 * 4);
            let pos_dt = sized("render pos_dt", capacity * 16);
            let sample_dirs = sized("render sample dirs", capacity * 16);
            let spans = sized("render spans", n as u64 * 8);
            let ray_bg = sized("render bg", n as u64 * 16);
            let target = sized("render target", n as u64 * 16);
            let indirect = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render indirect"),
                size: 32,
                usage: storage | wgpu::BufferUsages::INDIRECT,
                mapped_at_creation: false,
            });
            let sample_out = sized("render sample out", capacity * 16);
            let (grad_s, loss) = (sized("unused grad_s", 16), sized("unused loss", 16));
            let results = sized("render out", n as u64 * 32);
            let params = RenderUniform { n_rays: n, pad: [0; 3], bg: [bg[0], bg[1], bg[2], 0.0] };
            let render_u = init("render params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
            let march_named = [
                ("mc", &march_buf),
                ("pixel_rgba", &rgba),
                ("pixel_dir", &pixel_dir),
                ("view_origin", &view_origin),
                ("batch", &batch),
                ("occ_bits", &bits),
                ("ray_counts", &counts),
                ("w_pos_dt", &pos_dt),
                ("w_dirs", &sample_dirs),
                ("w_span", &spans),
                ("w_bg", &ray_bg),
                ("w_target", &target),
                ("w_meta", &self.meta),
                ("indirect", &indirect),
            ];
            let group1 = bind("render march", &k.march_layout, 1, &march_named)?;
            let per_call = [
                ("pos_dt", &pos_dt),
                ("dirs", &sample_dirs),
                ("out_s", &sample_out),
                ("grad_s", &grad_s),
                ("ray_span", &spans),
                ("ray_bg", &ray_bg),
                ("ray_target", &target),
                ("ray_loss", &loss),
            ];
            let group0 = self.bind_group0("render field", &per_call)?;
            let group3 = bind("render", &k.render_layout, 3, &[("rp", &render_u), ("render_out", &results)])?;
            let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("render") });
            let (x, y) = split(n.div_ceil(64));
            encode_march(k, &mut enc, &empty, &group1, n);
            {
                let mut pass =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("render network"), timestamp_writes: None });
                pass.set_bind_group(0, &group0, &[]);
                pass.set_bind_group(1, &empty, &[]);
                pass.set_bind_group(2, &empty, &[]);
                pass.set_bind_group(3, &group3, &[]);
                pass.set_pipeline(&g.forward);
                pass.dispatch_workgroups_indirect(&indirect, 0);
                pass.set_pipeline(&k.render);
                pass.dispatch_workgroups(x, y, 1);
            }
            g.queue.submit([enc.finish()]);
            let raw: Vec<[f32; 4]> = self.read(&results, 2 * chunk.len())?;
            out.extend(raw.chunks_exact(2).map(|p| RenderedRay {
                color: [p[0][0], p[0][1], p[0][2]],
                opacity: p[0][3],
                median: (p[1][0] >= 0.0).then_some(p[1][0]),
                samples: p[1][1] as usize,
            }));
        }
        Ok(out)
    }
}

/// A uniform as the contract test compares it with the WGSL: the uniform variable, the Rust
/// struct's size, and each named value's offset.
#[cfg(test)]
pub(crate) type UniformLayout = (&'static str, usize, Vec<(&'static str, usize)>);

/// The resident loop's uniform structs, as [`UniformLayout`]s.
#[cfg(test)]
pub(crate) fn uniform_layouts() -> Vec<UniformLayout> {
    use std::mem::{offset_of, size_of};
    vec![
        (
            "mc",
            size_of::<MarchUniform>(),
            vec![
                ("near", offset_of!(MarchUniform, near)),
                ("far", offset_of!(MarchUniform, far)),
                ("step_len", offset_of!(MarchUniform, step_len)),
                ("max_samples", offset_of!(MarchUniform, max_samples)),
                ("occ_res", offset_of!(MarchUniform, occ_res)),
                ("n_rays", offset_of!(MarchUniform, n_rays)),
                ("capacity", offset_of!(MarchUniform, capacity)),
            ],
        ),
        (
            "st",
            size_of::<StateUniform>(),
            vec![
                ("slot", offset_of!(StateUniform, slot)),
                ("n_rays", offset_of!(StateUniform, n_rays)),
                ("occ_res", offset_of!(StateUniform, occ_res)),
                ("seed", offset_of!(StateUniform, seed)),
                ("decay", offset_of!(StateUniform, decay)),
                ("threshold", offset_of!(StateUniform, threshold)),
                ("step_len", offset_of!(StateUniform, step_len)),
            ],
        ),
        ("rp", size_of::<RenderUniform>(), vec![("n_rays", offset_of!(RenderUniform, n_rays)), ("bg", offset_of!(RenderUniform, bg))]),
    ]
}
