// The directions of the crop's rays computed on the host (RayCaster::ray), 3 per pixel, row-major: for adapters
// without 64-bit floats
@group(0) @binding(7) var<storage, read> dirs: array<f32>;

fn ray_dir(x: u32, y: u32) -> vec3<f32> {
    let i = 3u * (y * P.width + x);
    return vec3<f32>(dirs[i], dirs[i + 1u], dirs[i + 2u]);
}
