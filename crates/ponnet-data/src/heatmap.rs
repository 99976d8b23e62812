//! The attention colour map and the overlay blend, shared by the run reports and the
//! ROS 2 node.

/// The values of an attention map `[B, 1, S, S]` (batch of one) as a flat `S × S` buffer.
pub fn map_values(map: Option<burn::tensor::Tensor<4>>) -> Option<Vec<f32>> {
    map.map(|t| {
        t.into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .expect("a float map converts to f32")
    })
}

/// A value in [0, 1] as a byte (clamped, 1 → 255, rounded): how maps and images are stored.
pub fn unit_byte(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Jet-like colour map of `v` in [0, 1].
pub fn heat(v: f32) -> [f32; 3] {
    let v = v.clamp(0.0, 1.0);
    [
        (1.5 - (4.0 * v - 3.0).abs()).clamp(0.0, 1.0),
        (1.5 - (4.0 * v - 2.0).abs()).clamp(0.0, 1.0),
        (1.5 - (4.0 * v - 1.0).abs()).clamp(0.0, 1.0),
    ]
}

/// An image `[3, S, S]` in [0, 1] as interleaved RGB bytes, optionally blended 50 % with
/// the heat colour of `map` `[S, S]` in [0, 1] (the paper's attention overlays).
pub fn blend_heat(image: &[f32], map: Option<&[f32]>, size: usize) -> Vec<u8> {
    let plane = size * size;
    let mut out = Vec::with_capacity(3 * plane);
    for i in 0..plane {
        let mut c = [image[i], image[plane + i], image[2 * plane + i]];
        if let Some(m) = map {
            let hot = heat(m[i]);
            for k in 0..3 {
                c[k] = 0.5 * c[k] + 0.5 * hot[k];
            }
        }
        out.extend(c.map(unit_byte));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blend_is_half_image_half_heat() {
        // One pixel, grey 0.5, map 0 → heat [0, 0, 0.5].
        let out = blend_heat(&[0.5, 0.5, 0.5], Some(&[0.0]), 1);
        assert_eq!(out, vec![64, 64, 128]);
        assert_eq!(blend_heat(&[1.0, 0.0, 0.5], None, 1), vec![255, 0, 128]);
        assert_eq!(heat(1.0), [0.5, 0.0, 0.0]);
    }
}
