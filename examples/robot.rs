//! The README's robot snippet, compiled by the test command: one RGB-D frame from the
//! robot's camera → p(damaging collision), the decision and the attention maps.
//!
//! ```text
//! cargo run --release --example robot -- CHECKPOINT [RGB.png DEPTH.png]
//! ```
//!
//! Without the two images it makes a synthetic 640×480 frame (a table 1 m away) so the call
//! sequence can be tried with any checkpoint, e.g. `quickstart-out/run/best.safetensors`.

use std::error::Error;
use std::path::PathBuf;

use ponnet::{
    DepthFrame, Device, Frame, Intrinsics, PonNet, RgbFrame, Roi, TargetSize, live_input,
};

/// The camera driver's buffers: interleaved RGB bytes and 16-bit depth in millimetres.
fn head_camera_frame(args: &[PathBuf]) -> Result<(RgbFrame, DepthFrame), Box<dyn Error>> {
    if let [rgb, depth] = args {
        let rgb = ponnet::data::load_rgb(rgb)?;
        let depth = ponnet::data::load_depth(
            depth,
            ponnet::data::DepthEncoding::Png16,
            0.001,
            (rgb.width, rgb.height),
        )?;
        return Ok((rgb, depth));
    }
    let (w, h) = (640u32, 480u32);
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
    let millimetres: Vec<u16> = (0..w * h).map(|i| 1000 + (i / w) as u16).collect();
    // Checked constructors: a wrong length, a NaN or a negative depth is an error here.
    Ok((
        RgbFrame::new(w, h, rgb)?,
        DepthFrame::from_u16(w, h, &millimetres, 0.001)?,
    ))
}

fn main() -> std::process::ExitCode {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let Some((checkpoint, images)) = args.split_first() else {
        eprintln!("usage: robot CHECKPOINT [RGB.png DEPTH.png]");
        return std::process::ExitCode::from(2);
    };
    match run(checkpoint, images) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(checkpoint: &std::path::Path, images: &[PathBuf]) -> Result<(), Box<dyn Error>> {
    let device = Device::flex();
    // The inference model: BatchNorm folded into the convolutions once (same outputs, one
    // fused pass per layer); it has no training or saving API.
    let model = PonNet::from_checkpoint(checkpoint, None, &device)?.into_inference();
    let (rgb, depth) = head_camera_frame(images)?;
    let input = live_input(
        &Frame {
            rgb: &rgb,
            depth: &depth,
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
        },
        model.config().input_size,
        &device,
    )?;
    let prediction = model.predict(input); // p_dc [1], att_r / att_d [1, 1, S, S]
    let p: f32 = prediction.p_dc.clone().into_scalar();
    // Never act on a non-finite probability (a broken checkpoint or input).
    if !p.is_finite() {
        return Err(format!("p(DC) = {p}: no decision").into());
    }
    let dc = p as f64 >= model.config().threshold;
    println!(
        "p(DC) = {p:.4} (temperature {:.3}, threshold {:.3}): {}",
        model.config().temperature,
        model.config().threshold,
        if dc {
            "damaging collision likely, do not place here"
        } else {
            "place"
        }
    );
    Ok(())
}
