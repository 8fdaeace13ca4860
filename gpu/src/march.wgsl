// The baked grid's ray march, one invocation per crop pixel (`ray_dir`, the direction of a pixel's ray, comes from
// march_dir_f64.wgsl or march_dir_host.wgsl, appended to this file): the same lattice, skipping, sub-block test,
// trilinear lookup, opacity table and compositing as tracker::nerf::baked_march (read that module's contract;
// every step below names the function it mirrors there).

struct Params {
    // ray origin, unit coordinates (the CPU's f32 bits)
    o: vec4<f32>,
    // bounding box of the occupied bricks
    lo: vec4<f32>,
    hi: vec4<f32>,
    // march step, transmittance stop, depth scale, whether no brick is occupied
    step: f32,
    t_stop: f32,
    scale: f32,
    empty: u32,
    res: u32,
    brick: u32,
    brick_shift: u32,
    sub_shift: u32,
    side_shift: u32,
    max_samples: u32,
    width: u32,
    height: u32,
    crop_x: u32,
    crop_y: u32,
    // 1/255 rounded once to f32, as the CPU's constant (a WGSL literal would round it twice)
    inv255: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> index: array<i32>;
@group(0) @binding(2) var<storage, read> skip: array<u32>;
@group(0) @binding(3) var<storage, read> bits: array<u32>;
@group(0) @binding(4) var<storage, read> vertices: array<u32>;
@group(0) @binding(5) var<storage, read> alpha_table: array<f32>;
// per pixel: r, g, b, opacity, depth
@group(0) @binding(6) var<storage, read_write> out: array<f32>;

const JITTER: f32 = 0.5;
const BIG: f32 = 1e30;
const TABLE_PER_CODE: f32 = 16.0;

struct Range {
    ok: bool,
    t0: f32,
    t1: f32,
}

// Ray::box_range
fn box_range(o: vec3<f32>, d: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>, z_min: f32) -> Range {
    var t0 = z_min;
    var t1 = BIG;
    for (var a = 0u; a < 3u; a++) {
        if abs(d[a]) < 1e-12 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return Range(false, 0.0, 0.0);
            }
            continue;
        }
        let inv = 1.0 / d[a];
        var ta = (lo[a] - o[a]) * inv;
        var tb = (hi[a] - o[a]) * inv;
        if ta > tb {
            let s = ta;
            ta = tb;
            tb = s;
        }
        t0 = max(t0, ta);
        t1 = min(t1, tb);
    }
    return Range(t1 > t0, t0, t1);
}

// Cursor (its fields) and Sample
struct Cursor {
    o: vec3<f32>,
    d: vec3<f32>,
    z0: f32,
    dz: f32,
    inv_dz: f32,
    z_end: f32,
    k: u32,
    inv_d: vec3<f32>,
    cell_z: f32,
}

struct Sample {
    found: bool,
    z: f32,
    v0: u32,
    fr: vec3<f32>,
}

// Cursor::next_lookup
fn next_lookup(cur: ptr<function, Cursor>) -> Sample {
    let res = P.res;
    let inv_r = 1.0 / f32(res);
    let fine = f32(res << P.brick_shift);
    let fine_max = i32((res << P.brick_shift) - 1u);
    let s1 = P.brick + 1u;
    let local_mask = P.brick - 1u;
    loop {
        let z = (*cur).z0 + (f32((*cur).k) + JITTER) * (*cur).dz;
        if z >= (*cur).z_end {
            return Sample(false, 0.0, 0u, vec3<f32>(0.0));
        }
        let x = vec3<f32>((*cur).o.x + z * (*cur).d.x, (*cur).o.y + z * (*cur).d.y, (*cur).o.z + z * (*cur).d.z);
        var fi = vec3<u32>(0u);
        var fr = vec3<f32>(0.0);
        var cell = vec3<u32>(0u);
        for (var a = 0u; a < 3u; a++) {
            let f = clamp(x[a], 0.0, 1.0) * fine;
            let i = min(i32(f), fine_max);
            fi[a] = u32(i);
            fr[a] = clamp(f - f32(i), 0.0, 1.0);
            cell[a] = u32(i) >> P.brick_shift;
        }
        let ci = cell.x + res * (cell.y + res * cell.z);
        let radius = skip[ci];
        if radius > 0u {
            var z_exit = BIG;
            for (var a = 0u; a < 3u; a++) {
                if (*cur).inv_d[a] == 0.0 {
                    continue;
                }
                var up = 0u;
                if (*cur).d[a] > 0.0 {
                    up = 1u;
                }
                let bound = f32(cell[a] + up) * inv_r;
                z_exit = min(z_exit, (bound - (*cur).o[a]) * (*cur).inv_d[a]);
            }
            if radius > 1u {
                z_exit = max(z_exit, z + f32(radius - 1u) * (*cur).cell_z);
            }
            let k_next = ceil(max((z_exit - (*cur).z0) * (*cur).inv_dz - JITTER, 0.0));
            if k_next >= 4.0e9 {
                return Sample(false, 0.0, 0u, vec3<f32>(0.0));
            }
            if k_next > f32((*cur).k) {
                (*cur).k = u32(k_next);
            } else {
                (*cur).k = (*cur).k + 1u;
            }
            continue;
        }
        (*cur).k = (*cur).k + 1u;
        let id = u32(index[ci]);
        let local = fi & vec3<u32>(local_mask);
        let sb = local >> vec3<u32>(P.sub_shift);
        let bit = sb.x + ((sb.y + (sb.z << P.side_shift)) << P.side_shift);
        let word = bits[2u * id + (bit >> 5u)];
        if ((word >> (bit & 31u)) & 1u) == 0u {
            continue;
        }
        let v0 = id * s1 * s1 * s1 + local.x + s1 * (local.y + s1 * local.z);
        return Sample(true, z, v0, fr);
    }
    // not reached (every way out of the loop returns); the validator wants a return here
    return Sample(false, 0.0, 0u, vec3<f32>(0.0));
}

// interpolate: coded density and colour, code units
fn interpolate(s: Sample) -> vec4<f32> {
    let s1 = P.brick + 1u;
    let fx = s.fr.x;
    let fy = s.fr.y;
    let fz = s.fr.z;
    var offs = array<u32, 8>(0u, 1u, s1, s1 + 1u, s1 * s1, s1 * s1 + 1u, s1 * s1 + s1, s1 * s1 + s1 + 1u);
    var w = array<f32, 8>(
        (1.0 - fx) * (1.0 - fy) * (1.0 - fz),
        fx * (1.0 - fy) * (1.0 - fz),
        (1.0 - fx) * fy * (1.0 - fz),
        fx * fy * (1.0 - fz),
        (1.0 - fx) * (1.0 - fy) * fz,
        fx * (1.0 - fy) * fz,
        (1.0 - fx) * fy * fz,
        fx * fy * fz,
    );
    var acc = vec4<f32>(0.0);
    for (var c = 0u; c < 8u; c++) {
        let v = vertices[s.v0 + offs[c]];
        let q = vec4<f32>(f32(v & 255u), f32((v >> 8u) & 255u), f32((v >> 16u) & 255u), f32(v >> 24u));
        acc = acc + w[c] * q;
    }
    return acc;
}

// alpha_of_code
fn alpha_of_code(q: f32) -> f32 {
    let f = clamp(q, 0.0, 255.0) * TABLE_PER_CODE;
    let i = u32(f);
    let t = f - f32(i);
    let a = alpha_table[i];
    return a + t * (alpha_table[i + 1u] - a);
}

@compute @workgroup_size(8, 8, 1)
fn march(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= P.width || gid.y >= P.height {
        return;
    }
    let px = gid.y * P.width + gid.x;
    var rgb = vec3<f32>(0.0);
    var t = 1.0;
    var wz = 0.0;
    let o = P.o.xyz;
    let d = ray_dir(gid.x, gid.y);
    // Cursor::new
    var live = P.empty == 0u;
    var cur: Cursor;
    if live {
        let cube = box_range(o, d, vec3<f32>(0.0), vec3<f32>(1.0), 1e-4);
        let bx = box_range(o, d, P.lo.xyz, P.hi.xyz, 1e-4);
        live = cube.ok && bx.ok;
        if live {
            let speed = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
            let dz = P.step / speed;
            let d_inf = max(max(max(0.0, abs(d.x)), abs(d.y)), max(abs(d.z), 1e-12));
            var inv_d = vec3<f32>(0.0);
            for (var a = 0u; a < 3u; a++) {
                if abs(d[a]) >= 1e-12 {
                    inv_d[a] = 1.0 / d[a];
                }
            }
            cur = Cursor(
                o,
                d,
                cube.t0,
                dz,
                1.0 / dz,
                min(cube.t1, bx.t1),
                u32(ceil(max((bx.t0 - cube.t0) / dz - JITTER, 0.0))),
                inv_d,
                1.0 / (f32(P.res) * d_inf),
            );
        }
    }
    if live {
        // composite_from
        var s = next_lookup(&cur);
        var n = 0u;
        while s.found {
            if n >= P.max_samples {
                break;
            }
            n = n + 1u;
            let acc = interpolate(s);
            let alpha = alpha_of_code(acc.x);
            if alpha > 0.0 {
                let wt = t * alpha;
                rgb = rgb + wt * acc.yzw * P.inv255;
                wz = wz + wt * s.z;
                t = t * (1.0 - alpha);
                if t < P.t_stop {
                    break;
                }
            }
            s = next_lookup(&cur);
        }
    }
    let a = 1.0 - t;
    var depth = 0.0;
    if a >= 1e-4 {
        depth = (wz / a) * P.scale;
    }
    out[5u * px] = rgb.x;
    out[5u * px + 1u] = rgb.y;
    out[5u * px + 2u] = rgb.z;
    out[5u * px + 3u] = a;
    out[5u * px + 4u] = depth;
}
