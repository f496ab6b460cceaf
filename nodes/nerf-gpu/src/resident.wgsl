// The device-resident training loop's own kernels (compiled after field.wgsl, in one module):
// marching the step's rays through the occupancy bitfield and compacting their samples with a
// prefix sum, the loss reduction, and the occupancy update. The same marching arithmetic as the
// CPU backend (nodes/nerf/src/render.rs: `ray_box`, `march`).

struct March {
    near: f32,
    far: f32,
    step_len: f32,
    max_samples: u32,
    occ_res: u32,
    n_rays: u32,
    capacity: u32,
    _pad: u32,
}

// Group 1: marching and compaction (these kernels use no group-0 binding).
@group(1) @binding(0) var<uniform> mc: March;
// Every training pixel: straight RGBA, and its ray's field-space unit direction (xyz) with the
// view index in w (as bits).
@group(1) @binding(1) var<storage, read> pixel_rgba: array<vec4<f32>>;
@group(1) @binding(2) var<storage, read> pixel_dir: array<vec4<f32>>;
@group(1) @binding(3) var<storage, read> view_origin: array<vec4<f32>>;
// The step's rays: global pixel index (x) and background colour bits (yzw).
@group(1) @binding(4) var<storage, read> batch: array<vec4<u32>>;
@group(1) @binding(5) var<storage, read> occ_bits: array<u32>;
@group(1) @binding(6) var<storage, read_write> ray_counts: array<u32>;
@group(1) @binding(7) var<storage, read_write> w_pos_dt: array<vec4<f32>>;
@group(1) @binding(8) var<storage, read_write> w_dirs: array<vec4<f32>>;
@group(1) @binding(9) var<storage, read_write> w_span: array<vec2<u32>>;
@group(1) @binding(10) var<storage, read_write> w_bg: array<vec4<f32>>;
@group(1) @binding(11) var<storage, read_write> w_target: array<vec4<f32>>;
// [0]: the step's sample count, read by the sample kernels (group 0, binding 13); [1]: how many
// the rays marched before the capacity clamp.
@group(1) @binding(12) var<storage, read_write> w_meta: array<u32>;
// Indirect dispatch arguments of the sample passes, rows of 65,535: [0..3] 64-wide workgroups,
// [4..7] the backward pass's 32-wide ones.
@group(1) @binding(13) var<storage, read_write> indirect: array<u32>;

fn ray_box(o: vec3<f32>, d: vec3<f32>) -> vec3<f32> {
    var t0 = -3.4e38;
    var t1 = 3.4e38;
    for (var a = 0u; a < 3u; a++) {
        if (abs(d[a]) < 1e-12) {
            if (abs(o[a]) > 1.0) { return vec3<f32>(0.0, 0.0, 0.0); }
            continue;
        }
        var ta = (-1.0 - o[a]) / d[a];
        var tb = (1.0 - o[a]) / d[a];
        if (ta > tb) { let s = ta; ta = tb; tb = s; }
        t0 = max(t0, ta);
        t1 = min(t1, tb);
    }
    return vec3<f32>(t0, t1, select(0.0, 1.0, t0 <= t1));
}

fn occupied(u: vec3<f32>) -> bool {
    let r = f32(mc.occ_res);
    let c = u * r;
    if (any(c < vec3<f32>(0.0)) || any(c >= vec3<f32>(r))) { return false; }
    let ci = vec3<u32>(c);
    let cell = ci.x + mc.occ_res * (ci.y + mc.occ_res * ci.z);
    return (occ_bits[cell / 32u] & (1u << (cell % 32u))) != 0u;
}

// Marches ray `r`; writes its samples from `first` when `emit`, returns how many it has.
fn march_ray(r: u32, first: u32, emit: bool) -> u32 {
    let px = batch[r].x;
    let dv = pixel_dir[px];
    let d = dv.xyz;
    let o = view_origin[bitcast<u32>(dv.w)].xyz;
    let b = ray_box(o, d);
    if (b.z == 0.0) { return 0u; }
    let t_end = min(b.y, mc.far);
    var t = max(b.x, mc.near) + 0.5 * mc.step_len;
    var n = 0u;
    loop {
        if (!(t < t_end && n < mc.max_samples)) { break; }
        let p = o + d * t;
        let u = (p + vec3<f32>(1.0)) * 0.5;
        if (occupied(u)) {
            if (emit) {
                w_pos_dt[first + n] = vec4<f32>(u, mc.step_len);
                // w: the distance along the ray, for the renderer's median depth.
                w_dirs[first + n] = vec4<f32>(d, t);
            }
            n += 1u;
        }
        t += mc.step_len;
    }
    return n;
}

@compute @workgroup_size(64)
fn rays_count(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = id.x + id.y * groups.x * 64u;
    if (r >= mc.n_rays) { return; }
    ray_counts[r] = march_ray(r, 0u, false);
}

var<workgroup> partial: array<u32, 256>;

// One workgroup: each invocation sums a run of rays, the runs are scanned in shared memory,
// then each writes its rays' (first sample, count) and the sample passes' dispatch size.
@compute @workgroup_size(256)
fn rays_scan(@builtin(local_invocation_index) lid: u32) {
    let per = (mc.n_rays + 255u) / 256u;
    let a = min(lid * per, mc.n_rays);
    let b = min(a + per, mc.n_rays);
    var sum = 0u;
    for (var r = a; r < b; r++) { sum += ray_counts[r]; }
    partial[lid] = sum;
    workgroupBarrier();
    // Hillis-Steele inclusive scan.
    for (var off = 1u; off < 256u; off *= 2u) {
        var v = 0u;
        if (lid >= off) { v = partial[lid - off]; }
        workgroupBarrier();
        partial[lid] += v;
        workgroupBarrier();
    }
    var first = partial[lid] - sum;
    for (var r = a; r < b; r++) {
        let n = min(ray_counts[r], mc.capacity - min(first, mc.capacity));
        w_span[r] = vec2<u32>(first, n);
        first += n;
    }
    if (lid == 255u) {
        let total = min(partial[255], mc.capacity);
        w_meta[0] = total;
        w_meta[1] = partial[255];
        let groups = (total + 63u) / 64u;
        indirect[0] = min(groups, 65535u);
        indirect[1] = (groups + 65534u) / 65535u;
        indirect[2] = 1u;
        // The backward pass's workgroups are 32 wide.
        let back = (total + 31u) / 32u;
        indirect[4] = min(back, 65535u);
        indirect[5] = (back + 65534u) / 65535u;
        indirect[6] = 1u;
    }
}

@compute @workgroup_size(64)
fn rays_emit(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = id.x + id.y * groups.x * 64u;
    if (r >= mc.n_rays) { return; }
    let span = w_span[r];
    if (span.y > 0u) { march_ray(r, span.x, true); }
    let ray = batch[r];
    let bg = vec3<f32>(bitcast<f32>(ray.y), bitcast<f32>(ray.z), bitcast<f32>(ray.w));
    let px = pixel_rgba[ray.x];
    w_bg[r] = vec4<f32>(bg, 0.0);
    w_target[r] = vec4<f32>(px.xyz * px.w + bg * (1.0 - px.w), 0.0);
}

struct State {
    // Where this step's loss and sample count go in `history`.
    slot: u32,
    n_rays: u32,
    occ_res: u32,
    seed: u32,
    decay: f32,
    threshold: f32,
    step_len: f32,
    _pad: u32,
}

// Group 2: per-step statistics and the occupancy grid's state (with group 0 for the network).
@group(2) @binding(0) var<uniform> st: State;
@group(2) @binding(1) var<storage, read_write> history: array<f32>;
// Per cell: decayed maximum density (3.4e38: not yet measured).
@group(2) @binding(2) var<storage, read_write> cell_density: array<f32>;
@group(2) @binding(3) var<storage, read_write> grid_bits: array<u32>;
// Cells the masks left (the carved starting grid): nothing outside becomes occupied.
@group(2) @binding(4) var<storage, read> hull_bits: array<u32>;

var<workgroup> loss_part: array<f32, 256>;

@compute @workgroup_size(256)
fn loss_reduce(@builtin(local_invocation_index) lid: u32) {
    var s = 0.0;
    for (var r = lid; r < st.n_rays; r += 256u) { s += ray_loss[r]; }
    loss_part[lid] = s;
    workgroupBarrier();
    for (var off = 128u; off > 0u; off /= 2u) {
        if (lid < off) { loss_part[lid] += loss_part[lid + off]; }
        workgroupBarrier();
    }
    if (lid == 0u) {
        history[4u * st.slot] = loss_part[0] / f32(max(st.n_rays, 1u));
        history[4u * st.slot + 1u] = bitcast<f32>(sample_meta[0]);
        history[4u * st.slot + 2u] = bitcast<f32>(sample_meta[1]);
    }
}

fn hash(x: u32) -> u32 {
    // PCG output permutation.
    var v = x * 747796405u + 2891336453u;
    v = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    return (v >> 22u) ^ v;
}

fn unit(x: u32) -> f32 {
    return f32(hash(x) >> 8u) / 16777216.0;
}

// One invocation per 32 cells (one word of the bitfield): the density at a random point in each
// cell, folded into its decayed maximum (as Instant-NGP), thresholded, and kept within the hull.
@compute @workgroup_size(64)
fn occupancy_update(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let w = id.x + id.y * groups.x * 64u;
    let res = st.occ_res;
    let cells = res * res * res;
    if (w * 32u >= cells) { return; }
    var bits = 0u;
    for (var k = 0u; k < 32u; k++) {
        let i = w * 32u + k;
        if (i >= cells) { break; }
        let c = vec3<f32>(f32(i % res), f32((i / res) % res), f32(i / (res * res)));
        let h = st.seed ^ (i * 3u);
        let u = (c + vec3<f32>(unit(h), unit(h + 1u), unit(h + 2u))) / f32(res);
        let fresh = forward(u, vec3<f32>(0.0, 0.0, 1.0), false).sigma;
        var old = 0.0;
        if (cell_density[i] < 3.0e38) { old = cell_density[i] * st.decay; }
        let dens = max(old, fresh);
        cell_density[i] = dens;
        let inside = (hull_bits[w] & (1u << k)) != 0u;
        if (inside && 1.0 - exp(-dens * st.step_len) > st.threshold) { bits |= 1u << k; }
    }
    grid_bits[w] = bits;
}

// Rendering (inference), after the same marching and compaction and the per-sample forward
// pass: one invocation per ray composites its samples front to back, stopping once the
// transmittance falls below 1e-4 (the CPU backend's `Field::render_ray`), and finds where the
// cumulative weight reaches one half. (One invocation evaluating a ray's whole network loop
// runs into per-invocation limits on some drivers; every invocation here stays short.)
struct RenderParams {
    n_rays: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    bg: vec4<f32>,
}

@group(3) @binding(0) var<uniform> rp: RenderParams;
// Per ray: colour (xyz) and opacity (w); median depth (x, -1 where none) and samples used (y).
@group(3) @binding(1) var<storage, read_write> render_out: array<vec4<f32>>;

@compute @workgroup_size(64)
fn render_composite(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = id.x + id.y * groups.x * 64u;
    if (r >= rp.n_rays) { return; }
    let span = ray_span[r];
    var color = vec3<f32>(0.0);
    var trans = 1.0;
    var acc = 0.0;
    var median = -1.0;
    var n = 0u;
    for (var k = 0u; k < span.y; k++) {
        let i = span.x + k;
        let o = out_s[i];
        let alpha = 1.0 - exp(-o.x * pos_dt[i].w);
        let w = trans * alpha;
        color += w * o.yzw;
        acc += w;
        if (median < 0.0 && acc >= 0.5) { median = dirs[i].w; }
        trans *= 1.0 - alpha;
        n += 1u;
        if (trans < 1e-4) { break; }
    }
    color += trans * rp.bg.xyz;
    render_out[2u * r] = vec4<f32>(color, 1.0 - trans);
    render_out[2u * r + 1u] = vec4<f32>(median, f32(n), 0.0, 0.0);
}
