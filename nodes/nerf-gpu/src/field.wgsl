// The radiance field's kernels: the same network as the CPU backend (nodes/nerf/src/net.rs),
// one thread per sample or ray. Gradients accumulate with a compare-exchange loop on the f32 bit
// pattern, which every adapter supports (float atomics are an optional feature): the dense
// layers' once per workgroup of 32 samples (summed in shared memory first), the tables' per sample.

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
    res: array<vec4<u32>, 4>,
}

@group(0) @binding(0) var<uniform> cfg: Cfg;
@group(0) @binding(1) var<storage, read_write> params: array<f32>;
@group(0) @binding(2) var<storage, read_write> grads: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> adam_m: array<f32>;
@group(0) @binding(4) var<storage, read_write> adam_v: array<f32>;
// Per sample: position in [0,1]^3 (xyz) and step length (w); direction (xyz).
@group(0) @binding(5) var<storage, read> pos_dt: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> dirs: array<vec4<f32>>;
// Per sample outputs: sigma (x) and rgb (yzw); and gradients dL/dsigma (x), dL/drgb (yzw).
@group(0) @binding(7) var<storage, read_write> out_s: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> grad_s: array<vec4<f32>>;
// Per ray: first sample (x), sample count (y); background (xyz); target (xyz); loss.
@group(0) @binding(9) var<storage, read> ray_span: array<vec2<u32>>;
@group(0) @binding(10) var<storage, read> ray_bg: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read> ray_target: array<vec4<f32>>;
@group(0) @binding(12) var<storage, read_write> ray_loss: array<f32>;
// [0]: how many samples the sample kernels cover (written by the host, or on the device by the
// resident loop's compaction, so the step needs no readback).
@group(0) @binding(13) var<storage, read_write> sample_meta: array<u32>;

const P1: u32 = 2654435761u;
const P2: u32 = 805459861u;

fn level_res(l: u32) -> u32 {
    return cfg.res[l / 4u][l % 4u];
}

fn corner_index(l: u32, g: vec3<u32>) -> u32 {
    let res = level_res(l);
    let r = res + 1u;
    var cell: u32;
    if (r * r * r <= cfg.table) {
        let c = min(g, vec3<u32>(r - 1u));
        cell = c.x + r * (c.y + r * c.z);
    } else {
        cell = (g.x ^ (g.y * P1) ^ (g.z * P2)) % cfg.table;
    }
    return l * cfg.table * cfg.features + cell * cfg.features;
}

fn corner_weight(c: u32, f: vec3<f32>) -> f32 {
    var w = 1.0;
    if ((c & 1u) != 0u) { w *= f.x; } else { w *= 1.0 - f.x; }
    if ((c & 2u) != 0u) { w *= f.y; } else { w *= 1.0 - f.y; }
    if ((c & 4u) != 0u) { w *= f.z; } else { w *= 1.0 - f.z; }
    return w;
}

fn corner_offset(c: u32) -> vec3<u32> {
    return vec3<u32>(c & 1u, (c >> 1u) & 1u, (c >> 2u) & 1u);
}

fn sh4(d: vec3<f32>) -> array<f32, 16> {
    let x = d.x; let y = d.y; let z = d.z;
    let xx = x * x; let yy = y * y; let zz = z * z;
    var o: array<f32, 16>;
    o[0] = 0.2820948;
    o[1] = -0.4886025 * y;
    o[2] = 0.4886025 * z;
    o[3] = -0.4886025 * x;
    o[4] = 1.0925484 * x * y;
    o[5] = -1.0925484 * y * z;
    o[6] = 0.31539157 * (3.0 * zz - 1.0);
    o[7] = -1.0925484 * x * z;
    o[8] = 0.5462742 * (xx - yy);
    o[9] = -0.5900436 * y * (3.0 * xx - yy);
    o[10] = 2.8906114 * x * y * z;
    o[11] = -0.4570458 * y * (5.0 * zz - 1.0);
    o[12] = 0.37317633 * z * (5.0 * zz - 3.0);
    o[13] = -0.4570458 * x * (5.0 * zz - 1.0);
    o[14] = 1.4453057 * z * (xx - yy);
    o[15] = -0.5900436 * x * (xx - 3.0 * yy);
    return o;
}

fn sigmoid(x: f32) -> f32 {
    return 1.0 / (1.0 + exp(-x));
}

fn atomic_add_grad(i: u32, v: f32) {
    var old = atomicLoad(&grads[i]);
    loop {
        let r = atomicCompareExchangeWeak(&grads[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if (r.exchanged) { break; }
        old = r.old_value;
    }
}

// The forward state of one sample.
struct Fwd {
    enc: array<f32, 32>,
    h1: array<f32, 64>,
    dens: array<f32, 16>,
    cin: array<f32, 31>,
    a1: array<f32, 64>,
    a2: array<f32, 64>,
    rgb: vec3<f32>,
    sigma: f32,
}

fn forward(x: vec3<f32>, dir: vec3<f32>, with_color: bool) -> Fwd {
    var s: Fwd;
    let nf = cfg.features;
    for (var l = 0u; l < cfg.levels; l++) {
        let p = x * f32(level_res(l));
        let b = floor(p);
        let f = p - b;
        let bi = vec3<u32>(b);
        for (var k = 0u; k < nf; k++) { s.enc[l * nf + k] = 0.0; }
        for (var c = 0u; c < 8u; c++) {
            let at = corner_index(l, bi + corner_offset(c));
            let w = corner_weight(c, f);
            for (var k = 0u; k < nf; k++) { s.enc[l * nf + k] += w * params[at + k]; }
        }
    }
    let h = cfg.hidden;
    let nd = 1u + cfg.geo;
    for (var o = 0u; o < h; o++) {
        var acc = params[cfg.d1 + cfg.enc_dim * h + o];
        for (var i = 0u; i < cfg.enc_dim; i++) { acc += params[cfg.d1 + o * cfg.enc_dim + i] * s.enc[i]; }
        s.h1[o] = max(acc, 0.0);
    }
    for (var o = 0u; o < nd; o++) {
        var acc = params[cfg.d2 + h * nd + o];
        for (var i = 0u; i < h; i++) { acc += params[cfg.d2 + o * h + i] * s.h1[i]; }
        s.dens[o] = acc;
    }
    s.sigma = exp(clamp(s.dens[0], -15.0, 15.0));
    if (!with_color) { return s; }
    let sh = sh4(dir);
    let nin = 16u + cfg.geo;
    for (var i = 0u; i < 16u; i++) { s.cin[i] = sh[i]; }
    for (var i = 0u; i < cfg.geo; i++) { s.cin[16u + i] = s.dens[1u + i]; }
    for (var o = 0u; o < h; o++) {
        var acc = params[cfg.c1 + nin * h + o];
        for (var i = 0u; i < nin; i++) { acc += params[cfg.c1 + o * nin + i] * s.cin[i]; }
        s.a1[o] = max(acc, 0.0);
    }
    for (var o = 0u; o < h; o++) {
        var acc = params[cfg.c2 + h * h + o];
        for (var i = 0u; i < h; i++) { acc += params[cfg.c2 + o * h + i] * s.a1[i]; }
        s.a2[o] = max(acc, 0.0);
    }
    var rgb: vec3<f32>;
    for (var o = 0u; o < 3u; o++) {
        var acc = params[cfg.c3 + h * 3u + o];
        for (var i = 0u; i < h; i++) { acc += params[cfg.c3 + o * h + i] * s.a2[i]; }
        rgb[o] = sigmoid(acc);
    }
    s.rgb = rgb;
    return s;
}

// The item an invocation handles. Dispatches of more than 65,535 workgroups continue in y
// (`Field::run`), so the index runs over rows of `groups.x` workgroups of `size` invocations.
fn linear(id: vec3<u32>, groups: vec3<u32>, size: u32) -> u32 {
    return id.x + id.y * groups.x * size;
}

@compute @workgroup_size(64)
fn sample_forward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear(id, groups, 64u);
    if (i >= sample_meta[0]) { return; }
    let s = forward(pos_dt[i].xyz, dirs[i].xyz, true);
    out_s[i] = vec4<f32>(s.sigma, s.rgb);
}

@compute @workgroup_size(64)
fn density_only(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear(id, groups, 64u);
    if (i >= sample_meta[0]) { return; }
    let s = forward(pos_dt[i].xyz, vec3<f32>(0.0, 0.0, 1.0), false);
    out_s[i] = vec4<f32>(s.sigma, 0.0, 0.0, 0.0);
}

// Shared by a backward workgroup: every sample's output gradient and input of one layer.
const BACK_WG: u32 = 32u;
var<workgroup> red_d: array<f32, 2048>;
var<workgroup> red_x: array<f32, 2048>;

// Adds the workgroup's sum over its samples of d[o] * x[k] to weight (o, k) of the layer whose
// weights start at `w0` (rows of `nx`) and of d[o] to its biases at `b0`: one atomic per weight
// per workgroup, not per sample. Every invocation calls it (it holds barriers); those without a
// sample pass zeros.
fn reduce_layer(lid: u32, d: ptr<function, array<f32, 64>>, nd_: u32, x: ptr<function, array<f32, 64>>, nx: u32, w0: u32, b0: u32) {
    for (var o = 0u; o < nd_; o++) { red_d[lid * 64u + o] = (*d)[o]; }
    for (var k = 0u; k < nx; k++) { red_x[lid * 64u + k] = (*x)[k]; }
    workgroupBarrier();
    let pairs = nd_ * nx;
    for (var p = lid; p < pairs; p += BACK_WG) {
        let o = p / nx;
        let k = p % nx;
        var acc = 0.0;
        for (var s = 0u; s < BACK_WG; s++) { acc += red_d[s * 64u + o] * red_x[s * 64u + k]; }
        if (acc != 0.0) { atomic_add_grad(w0 + o * nx + k, acc); }
    }
    for (var o = lid; o < nd_; o += BACK_WG) {
        var acc = 0.0;
        for (var s = 0u; s < BACK_WG; s++) { acc += red_d[s * 64u + o]; }
        if (acc != 0.0) { atomic_add_grad(b0 + o, acc); }
    }
    workgroupBarrier();
}

// dL/dx of a layer: dx[k] = sum_o d[o] W[o][k].
fn layer_dx(d: ptr<function, array<f32, 64>>, nd_: u32, nx: u32, w0: u32) -> array<f32, 64> {
    var dx: array<f32, 64>;
    for (var k = 0u; k < 64u; k++) { dx[k] = 0.0; }
    for (var o = 0u; o < nd_; o++) {
        let dv = (*d)[o];
        if (dv == 0.0) { continue; }
        for (var k = 0u; k < nx; k++) { dx[k] += dv * params[w0 + o * nx + k]; }
    }
    return dx;
}

// Recomputes the forward pass, then back-propagates dL/dsigma and dL/drgb: the dense layers'
// gradients summed over the workgroup first (`reduce_layer`), the hash tables' per sample.
@compute @workgroup_size(32)
fn sample_backward(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear(id, groups, BACK_WG);
    let valid = i < sample_meta[0];
    var s: Fwd;
    var g = vec4<f32>(0.0);
    var x = vec3<f32>(0.0);
    if (valid) {
        x = pos_dt[i].xyz;
        s = forward(x, dirs[i].xyz, true);
        g = grad_s[i];
    }
    let h = cfg.hidden;
    let nd = 1u + cfg.geo;
    let nin = 16u + cfg.geo;
    // Every input and output gradient in 64-wide arrays, zeros past their sizes.
    var d_o: array<f32, 64>;
    var a2: array<f32, 64>;
    var a1: array<f32, 64>;
    var cin: array<f32, 64>;
    var h1: array<f32, 64>;
    var enc: array<f32, 64>;
    for (var k = 0u; k < 64u; k++) { d_o[k] = 0.0; cin[k] = 0.0; enc[k] = 0.0; a2[k] = 0.0; a1[k] = 0.0; h1[k] = 0.0; }
    if (valid) {
        for (var o = 0u; o < 3u; o++) { d_o[o] = g[o + 1u] * s.rgb[o] * (1.0 - s.rgb[o]); }
        for (var k = 0u; k < h; k++) { a2[k] = s.a2[k]; a1[k] = s.a1[k]; h1[k] = s.h1[k]; }
        for (var k = 0u; k < nin; k++) { cin[k] = s.cin[k]; }
        for (var k = 0u; k < cfg.enc_dim; k++) { enc[k] = s.enc[k]; }
    }
    reduce_layer(lid, &d_o, 3u, &a2, h, cfg.c3, cfg.c3 + h * 3u);
    var d_a2 = layer_dx(&d_o, 3u, h, cfg.c3);
    for (var k = 0u; k < h; k++) { if (a2[k] <= 0.0) { d_a2[k] = 0.0; } }
    reduce_layer(lid, &d_a2, h, &a1, h, cfg.c2, cfg.c2 + h * h);
    var d_a1 = layer_dx(&d_a2, h, h, cfg.c2);
    for (var k = 0u; k < h; k++) { if (a1[k] <= 0.0) { d_a1[k] = 0.0; } }
    reduce_layer(lid, &d_a1, h, &cin, nin, cfg.c1, cfg.c1 + nin * h);
    let d_cin = layer_dx(&d_a1, h, nin, cfg.c1);
    var d_dens: array<f32, 64>;
    for (var k = 0u; k < 64u; k++) { d_dens[k] = 0.0; }
    if (valid) {
        let x0 = s.dens[0];
        if (x0 >= -15.0 && x0 <= 15.0) { d_dens[0] = g.x * s.sigma; }
        for (var k = 0u; k < cfg.geo; k++) { d_dens[1u + k] = d_cin[16u + k]; }
    }
    reduce_layer(lid, &d_dens, nd, &h1, h, cfg.d2, cfg.d2 + h * nd);
    var d_h1 = layer_dx(&d_dens, nd, h, cfg.d2);
    for (var k = 0u; k < h; k++) { if (h1[k] <= 0.0) { d_h1[k] = 0.0; } }
    reduce_layer(lid, &d_h1, h, &enc, cfg.enc_dim, cfg.d1, cfg.d1 + cfg.enc_dim * h);
    if (!valid) { return; }
    let d_enc = layer_dx(&d_h1, h, cfg.enc_dim, cfg.d1);
    let nf = cfg.features;
    for (var l = 0u; l < cfg.levels; l++) {
        let p = x * f32(level_res(l));
        let b = floor(p);
        let f = p - b;
        let bi = vec3<u32>(b);
        for (var c = 0u; c < 8u; c++) {
            let at = corner_index(l, bi + corner_offset(c));
            let w = corner_weight(c, f);
            for (var k = 0u; k < nf; k++) { atomic_add_grad(at + k, w * d_enc[l * nf + k]); }
        }
    }
}

// Front-to-back compositing of one ray over its background, the MSE against its target, and the
// gradients of that loss with respect to each sample's density and colour.
@compute @workgroup_size(64)
fn ray_composite(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let r = linear(id, groups, 64u);
    if (r >= cfg.n_rays) { return; }
    let span = ray_span[r];
    let bg = ray_bg[r].xyz;
    var t = 1.0;
    var color = vec3<f32>(0.0);
    for (var k = 0u; k < span.y; k++) {
        let i = span.x + k;
        let o = out_s[i];
        let alpha = 1.0 - exp(-o.x * pos_dt[i].w);
        let w = t * alpha;
        color += w * o.yzw;
        t *= 1.0 - alpha;
    }
    color += t * bg;
    let e = color - ray_target[r].xyz;
    ray_loss[r] = dot(e, e) / 3.0;
    let d_color = e * (2.0 / (3.0 * f32(cfg.n_rays)));
    // Second pass: dC/dsigma_i = dt_i (T_{i+1} c_i - (C - sum_{k<=i} w_k c_k)), dC/dc_i = w_i.
    var tt = 1.0;
    var prefix = vec3<f32>(0.0);
    for (var k = 0u; k < span.y; k++) {
        let i = span.x + k;
        let o = out_s[i];
        let dt = pos_dt[i].w;
        let alpha = 1.0 - exp(-o.x * dt);
        let w = tt * alpha;
        tt *= 1.0 - alpha;
        prefix += w * o.yzw;
        let remaining = color - prefix;
        let ds = dot(d_color, dt * (tt * o.yzw - remaining));
        grad_s[i] = vec4<f32>(ds, d_color * w);
    }
}

// Adam with bias correction; zeroes each gradient after use.
@compute @workgroup_size(256)
fn adam(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = linear(id, groups, 256u);
    if (i >= cfg.total) { return; }
    let g = bitcast<f32>(atomicLoad(&grads[i]));
    atomicStore(&grads[i], 0u);
    // The hash tables update sparsely (cells without a gradient keep value and moments, as the
    // CPU backend and Instant-NGP); the dense layers fully.
    if (g == 0.0 && (i < cfg.levels * cfg.table * cfg.features || adam_m[i] == 0.0)) { return; }
    let b1 = 0.9;
    let b2 = 0.99;
    let m = b1 * adam_m[i] + (1.0 - b1) * g;
    let v = b2 * adam_v[i] + (1.0 - b2) * g * g;
    adam_m[i] = m;
    adam_v[i] = v;
    let c1 = 1.0 - pow(b1, cfg.step);
    let c2 = 1.0 - pow(b2, cfg.step);
    params[i] -= cfg.lr * (m / c1) / (sqrt(v / c2) + 1e-15);
}
