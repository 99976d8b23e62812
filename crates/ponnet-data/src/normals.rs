//! Depth colourisation by surface normals (docs/model.md "Depth as surface normals", after Aakerberg et
//! al. 2017): on the full-resolution frame, with the focal lengths.

/// Surface-normal colour image `[3, H, W]` (channel order x, y, z) in [0, 1] from a depth map
/// `[H, W]` in metres (`z ≤ 0` or non-finite = no depth).
///
/// `dz/du`, `dz/dv` are central differences where both neighbours are valid, one-sided
/// where one is, 0 where neither is; `n = normalize(−dz/du·fx/z, −dz/dv·fy/z, 1)` and the
/// colour is `(n + 1) / 2`. Pixels without depth get `n = (0, 0, 1)`.
pub fn surface_normals(depth: &[f32], width: usize, height: usize, fx: f32, fy: f32) -> Vec<f32> {
    assert_eq!(
        depth.len(),
        width * height,
        "depth buffer has width × height values"
    );
    let plane = width * height;
    let mut out = vec![0f32; 3 * plane];
    let valid = |z: f32| z.is_finite() && z > 0.0;
    let at = |u: usize, v: usize| depth[v * width + u];
    // One derivative along an axis, from the two neighbours (if inside and valid).
    let derivative = |z: f32, prev: Option<f32>, next: Option<f32>| -> f32 {
        match (prev.filter(|p| valid(*p)), next.filter(|n| valid(*n))) {
            (Some(p), Some(n)) => (n - p) / 2.0,
            (None, Some(n)) => n - z,
            (Some(p), None) => z - p,
            (None, None) => 0.0,
        }
    };
    for v in 0..height {
        for u in 0..width {
            let i = v * width + u;
            let z = depth[i];
            let (nx, ny, nz) = if valid(z) {
                let dzdu = derivative(
                    z,
                    (u > 0).then(|| at(u - 1, v)),
                    (u + 1 < width).then(|| at(u + 1, v)),
                );
                let dzdv = derivative(
                    z,
                    (v > 0).then(|| at(u, v - 1)),
                    (v + 1 < height).then(|| at(u, v + 1)),
                );
                let (x, y) = (-dzdu * fx / z, -dzdv * fy / z);
                let norm = (x * x + y * y + 1.0).sqrt();
                (x / norm, y / norm, 1.0 / norm)
            } else {
                (0.0, 0.0, 1.0)
            };
            out[i] = (nx + 1.0) / 2.0;
            out[plane + i] = (ny + 1.0) / 2.0;
            out[2 * plane + i] = (nz + 1.0) / 2.0;
        }
    }
    out
}
