// RayCaster::ray in f64, the CPU's operations in the CPU's order, rounded to f32 at the end (the same bits):
// camera = [cx, fx, cy, fy, side, rᵀ row-major (9 values)]
@group(0) @binding(7) var<storage, read> camera: array<f64>;

fn ray_dir(x: u32, y: u32) -> vec3<f32> {
    let u = f64(P.crop_x + x);
    let v = f64(P.crop_y + y);
    let dc0 = (u - camera[0]) / camera[1];
    let dc1 = (v - camera[2]) / camera[3];
    let dc2 = f64(1);
    var d = vec3<f32>(0.0);
    for (var i = 0u; i < 3u; i++) {
        let r = 5u + 3u * i;
        d[i] = f32((camera[r] * dc0 + camera[r + 1u] * dc1 + camera[r + 2u] * dc2) / camera[4]);
    }
    return d;
}
