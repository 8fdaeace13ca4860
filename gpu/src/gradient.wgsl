// The gradient descriptor of one pyramid level (tracker::features::gradient, ops): block averaging into colour
// planes, separable Gaussian blurs with replicated borders, the local contrast normalisation, central differences
// and the per-pixel L2 normalisation. Each entry point is one stage; planes are stored one after the other
// (plane p, row y, column x at p·w·h + y·w + x); sums run in the CPU's order.

struct Params {
    // level size and number of planes
    w: u32,
    h: u32,
    np: u32,
    // blur radius (taps = 2·radius + 1)
    radius: u32,
    // source image (3 interleaved channels): its width, the region's top-left pixel, the stride
    src_w: u32,
    x0: u32,
    y0: u32,
    stride: u32,
    // planes: 0 colour, 2 grey; blur: 1 = blur the squares of the source
    mode: u32,
    square: u32,
    // 1/stride² (the CPU's f32 value); contrast floor ε² (intensity units)
    norm: f32,
    eps2: f32,
}

@group(0) @binding(0) var<uniform> P: Params;

@group(0) @binding(1) var<storage, read> src_rgb: array<f32>;
@group(0) @binding(2) var<storage, read_write> planes_out: array<f32>;

@group(0) @binding(3) var<storage, read> blur_src: array<f32>;
@group(0) @binding(4) var<storage, read_write> blur_dst: array<f32>;
@group(0) @binding(5) var<storage, read> weights: array<f32>;

@group(0) @binding(6) var<storage, read> n_i1: array<f32>;
@group(0) @binding(7) var<storage, read> n_mu: array<f32>;
@group(0) @binding(8) var<storage, read> n_mu2: array<f32>;
@group(0) @binding(9) var<storage, read_write> n_out: array<f32>;

@group(0) @binding(10) var<storage, read> f_n: array<f32>;
@group(0) @binding(11) var<storage, read_write> f_out: array<f32>;

// ops::downsample (stride > 1: per block, its rows top to bottom, each left to right, from 0, then times 1/s²;
// stride 1: the pixel itself), then the planes of GradientExtractor::level.
@compute @workgroup_size(256, 1, 1)
fn planes(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = P.w * P.h;
    let i = gid.x;
    if i >= n {
        return;
    }
    let x = i % P.w;
    let y = i / P.w;
    let s = P.stride;
    var px = vec3<f32>(0.0);
    if s <= 1u {
        let at = 3u * ((P.y0 + y) * P.src_w + P.x0 + x);
        px = vec3<f32>(src_rgb[at], src_rgb[at + 1u], src_rgb[at + 2u]);
    } else {
        for (var dy = 0u; dy < s; dy++) {
            let row = (P.y0 + y * s + dy) * P.src_w + P.x0 + x * s;
            for (var dx = 0u; dx < s; dx++) {
                let at = 3u * (row + dx);
                px = px + vec3<f32>(src_rgb[at], src_rgb[at + 1u], src_rgb[at + 2u]);
            }
        }
        px = px * P.norm;
    }
    if P.mode == 0u {
        planes_out[i] = px.x;
        planes_out[n + i] = px.y;
        planes_out[2u * n + i] = px.z;
    } else {
        planes_out[i] = (px.x + px.y + px.z) / 3.0;
    }
}

// ops::blur, horizontal pass: Σ_i k_i · src[y, clamp(x + i − r)], the taps in kernel order
@compute @workgroup_size(256, 1, 1)
fn blur_h(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = P.w * P.h;
    let i = gid.x;
    if i >= n {
        return;
    }
    let base = gid.y * n;
    let x = i32(i % P.w);
    let row = base + (i / P.w) * P.w;
    let r = i32(P.radius);
    let last = i32(P.w) - 1;
    var a = 0.0;
    for (var t = 0; t <= 2 * r; t++) {
        var v = blur_src[row + u32(clamp(x + t - r, 0, last))];
        if P.square == 1u {
            v = v * v;
        }
        a = a + weights[t] * v;
    }
    blur_dst[base + i] = a;
}

// ops::blur, vertical pass: rows clamped at the borders
@compute @workgroup_size(256, 1, 1)
fn blur_v(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = P.w * P.h;
    let i = gid.x;
    if i >= n {
        return;
    }
    let base = gid.y * n;
    let x = i % P.w;
    let y = i32(i / P.w);
    let r = i32(P.radius);
    let last = i32(P.h) - 1;
    var a = 0.0;
    for (var t = 0; t <= 2 * r; t++) {
        let yy = u32(clamp(y + t - r, 0, last));
        a = a + weights[t] * blur_src[base + yy * P.w + x];
    }
    blur_dst[base + i] = a;
}

// GradientExtractor::normalised, its last step: n = (I₁ − μ) / sqrt(max(μ₂ − μ², 0) + ε²)
@compute @workgroup_size(256, 1, 1)
fn normalise(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = P.w * P.h;
    if gid.x >= n {
        return;
    }
    let i = gid.y * n + gid.x;
    let m = n_mu[i];
    let v = max(n_mu2[i] - m * m, 0.0);
    n_out[i] = (n_i1[i] - m) / sqrt(v + P.eps2);
}

// GradientExtractor::level's per-pixel features: the planes' values, their central differences (one-sided at the
// borders), then f / sqrt(‖f‖² + eps²), eps² in P.eps2
@compute @workgroup_size(256, 1, 1)
fn features(@builtin(global_invocation_id) gid: vec3<u32>) {
    let n = P.w * P.h;
    let i = gid.x;
    if i >= n {
        return;
    }
    let w = P.w;
    let h = P.h;
    let x = i % w;
    let y = i / w;
    let xm = select(x - 1u, 0u, x == 0u);
    let xp = min(x + 1u, w - 1u);
    let ym = select(y - 1u, 0u, y == 0u);
    let yp = min(y + 1u, h - 1u);
    let dx = f32(max(xp - xm, 1u));
    let dy = f32(max(yp - ym, 1u));
    let np = P.np;
    let nc = 3u * np;
    var f = array<f32, 9>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (var p = 0u; p < np; p++) {
        let b = p * n;
        f[p] = f_n[b + y * w + x];
        f[np + 2u * p] = (f_n[b + y * w + xp] - f_n[b + y * w + xm]) / dx;
        f[np + 2u * p + 1u] = (f_n[b + yp * w + x] - f_n[b + ym * w + x]) / dy;
    }
    var n2 = 0.0;
    for (var c = 0u; c < nc; c++) {
        n2 = n2 + f[c] * f[c];
    }
    let inv = 1.0 / sqrt(n2 + P.eps2);
    for (var c = 0u; c < nc; c++) {
        f_out[i * nc + c] = f[c] * inv;
    }
}
