//! The robot's path at 640×480 on the default CPU device (Flex): PNG decode of the RGB and
//! 16-bit depth files → preprocessing (normals, ROI crop, resize to 224²) → forward of the
//! paper's PonNet with BatchNorm folded → p(DC) and both attention maps back on the host.
//! Also ranking 16 candidate areas of the frame in one batched forward.
//!
//! `cargo bench --bench robot`

use criterion::{Criterion, criterion_group, criterion_main};
use ponnet::data::{
    DepthEncoding, DepthFrame, Frame, Intrinsics, RgbFrame, Roi, TargetSize, grid_rois, live_input,
    load_depth, load_rgb, rank_rois,
};
use ponnet::{Device, PonNetConfig};

const W: u32 = 640;
const H: u32 = 480;

/// A synthetic head-camera frame (a tilted table about 1 m away) written as the camera
/// driver's files: RGB PNG and 16-bit depth PNG in millimetres.
fn frame_files(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let rgb: Vec<u8> = (0..W * H * 3).map(|i| (i % 251) as u8).collect();
    let mm: Vec<u16> = (0..W * H).map(|i| 900 + (i / W) as u16).collect();
    let (rgb_path, depth_path) = (dir.join("rgb.png"), dir.join("depth.png"));
    image::RgbImage::from_raw(W, H, rgb)
        .unwrap()
        .save(&rgb_path)
        .unwrap();
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(W, H, mm)
        .unwrap()
        .save(&depth_path)
        .unwrap();
    (rgb_path, depth_path)
}

fn frame<'a>(rgb: &'a RgbFrame, depth: &'a DepthFrame) -> Frame<'a> {
    Frame {
        rgb,
        depth,
        intrinsics: Intrinsics {
            fx: 577.0,
            fy: 577.0,
            cx: 320.0,
            cy: 240.0,
        },
        roi: Roi {
            x: 240,
            y: 200,
            w: 160,
            h: 160,
        },
        target: TargetSize {
            w: 0.07,
            h: 0.12,
            l: 0.07,
        },
        camera_height: 1.1,
    }
}

fn robot(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let (rgb_path, depth_path) = frame_files(dir.path());
    let device = Device::flex();
    let model = PonNetConfig::new().init(&device).into_inference();
    let size = model.config().input_size;
    let mut group = c.benchmark_group("robot_640x480");
    group.sample_size(10);
    group.bench_function("decode_preprocess_forward_224", |b| {
        b.iter(|| {
            let rgb = load_rgb(&rgb_path).unwrap();
            let depth = load_depth(&depth_path, DepthEncoding::Png16, 0.001, (W, H)).unwrap();
            let input = live_input(&frame(&rgb, &depth), size, &device).unwrap();
            let out = model.predict(input);
            let p: f32 = out.p_dc.into_scalar();
            let maps = [out.att_r, out.att_d].map(|m| m.map(|t| t.into_data()));
            (p, maps)
        })
    });
    let rgb = load_rgb(&rgb_path).unwrap();
    let depth = load_depth(&depth_path, DepthEncoding::Png16, 0.001, (W, H)).unwrap();
    let rois: Vec<Roi> = grid_rois(W, H, 160, 80).into_iter().take(16).collect();
    group.bench_function("rank_16_candidates_224", |b| {
        b.iter(|| rank_rois(&model, &frame(&rgb, &depth), &rois, &device).unwrap())
    });
    group.finish();
}

criterion_group!(benches, robot);
criterion_main!(benches);
