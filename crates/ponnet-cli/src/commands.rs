//! The model commands: train, evaluate, predict, visualize.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use burn::tensor::Device;
use ponnet_data::{DepthEncoding, Frame, Intrinsics, Roi, Split, TargetSize, live_input, load_depth, load_rgb};
use ponnet_model::{PonNet, PonNetConfig};
use ponnet_train::{TrainConfig, TrainOptions, open_split, report};

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::FAILURE
}

/// `flex` (default CPU), `ndarray`, or `wgpu`.
pub fn device(name: &str) -> Result<Device, String> {
    match name {
        "flex" | "cpu" => Ok(Device::flex()),
        "ndarray" => Ok(Device::ndarray()),
        "wgpu" | "gpu" => Ok(Device::wgpu(Default::default())),
        other => Err(format!("unknown device '{other}' (flex, ndarray, wgpu)")),
    }
}

fn floats<const N: usize>(s: &str, what: &str) -> Result<[f32; N], String> {
    let v: Vec<f32> = s.split(',').map(|x| x.trim().parse::<f32>()).collect::<Result<_, _>>()
        .map_err(|_| format!("--{what} '{s}': expected {N} comma-separated numbers"))?;
    v.try_into().map_err(|_| format!("--{what} '{s}': expected {N} comma-separated numbers"))
}

#[allow(clippy::too_many_arguments)]
pub fn train(
    data: &Path,
    out: &Path,
    preset: &str,
    epochs: Option<usize>,
    batch: Option<usize>,
    size: Option<usize>,
    lr: Option<f64>,
    device_name: &str,
    seed: u64,
    backbone_weights: Option<PathBuf>,
    resume: bool,
    flip: bool,
) -> ExitCode {
    let Some(mut model) = PonNetConfig::preset(preset) else {
        return fail(format!("unknown preset '{preset}'; one of {}", PonNetConfig::preset_names().join(", ")));
    };
    if let Some(s) = size {
        model.input_size = s;
    }
    let device = match device(device_name) {
        Ok(d) => d,
        Err(e) => return fail(e),
    };
    let mut cfg = TrainConfig::paper(model);
    cfg.seed = seed;
    cfg.flip = flip;
    cfg.epochs = epochs.unwrap_or(cfg.epochs);
    cfg.batch_size = batch.unwrap_or(cfg.batch_size);
    cfg.learning_rate = lr.unwrap_or(cfg.learning_rate);
    let opts = TrainOptions { resume, backbone_weights, progress: true, ..Default::default() };
    let outcome = match ponnet_train::train(data, out, &cfg, &device, &opts) {
        Ok(o) => o,
        Err(e) => return fail(e),
    };
    match report::finish(data, out, &outcome.state, &device) {
        Ok(rep) => println!(
            "test accuracy {:.3} (majority class {:.3}) at best epoch {}; report: {}",
            rep.test.accuracy(), rep.majority_rate, rep.best_epoch, out.join("report.md").display()
        ),
        Err(e) => return fail(e),
    }
    ExitCode::SUCCESS
}

pub fn evaluate(data: &Path, checkpoint: &Path, split: &str, device_name: &str, json: bool) -> ExitCode {
    let run = || -> Result<(), String> {
        let split: Split = split.parse()?;
        let device = device(device_name)?;
        let model = PonNet::from_checkpoint(checkpoint, None, &device).map_err(|e| e.to_string())?;
        let size = model.config().input_size;
        let ds = open_split(data, split, size, None, false).map_err(|e| e.to_string())?;
        let bar = ponnet_train::bar(!json, burn::data::dataset::Dataset::len(&ds) as u64, "evaluate");
        let (m, _) = ponnet_train::evaluate(&model, &ds, 32, &device, |n| bar.inc(n as u64)).map_err(|e| e.to_string())?;
        bar.finish_and_clear();
        let value = serde_json::json!({
            "split": split.to_string(),
            "samples": m.samples,
            "accuracy": m.accuracy(),
            "majority_rate": m.majority_rate(),
            "loss": m.loss,
            "confusion": m.perception.m,
            "rgb_branch": m.rgb.map(|c| serde_json::json!({"accuracy": c.accuracy(), "confusion": c.m})),
            "depth_branch": m.depth.map(|c| serde_json::json!({"accuracy": c.accuracy(), "confusion": c.m})),
            "per_type": m.types.iter().map(|(k, c)| (k.clone(), serde_json::json!({"accuracy": c.accuracy(), "confusion": c.m}))).collect::<serde_json::Map<_, _>>(),
        });
        if json {
            println!("{value}");
        } else {
            println!("{split}: {} samples, accuracy {:.4} (majority class {:.4}), loss {:.4}", m.samples, m.accuracy(), m.majority_rate(), m.loss);
            print!("{}", m.perception.markdown("perception"));
            if let Some(r) = m.rgb {
                print!("{}", r.markdown("RGB branch"));
            }
            if let Some(d) = m.depth {
                print!("{}", d.markdown("depth branch"));
            }
            for (k, c) in &m.types {
                println!("{k}: accuracy {:.4}", c.accuracy());
            }
        }
        Ok(())
    };
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

#[allow(clippy::too_many_arguments)]
pub fn predict(
    checkpoint: &Path,
    rgb: &Path,
    depth: &Path,
    intrinsics: &str,
    roi: &str,
    target: &str,
    camera_height: f32,
    out: Option<&Path>,
) -> ExitCode {
    let run = || -> Result<serde_json::Value, String> {
        let [fx, fy, cx, cy] = floats::<4>(intrinsics, "intrinsics")?;
        let [x, y, w, h] = floats::<4>(roi, "roi")?;
        let [tw, th, tl] = floats::<3>(target, "target")?;
        let device = Device::flex();
        let model = PonNet::from_checkpoint(checkpoint, None, &device).map_err(|e| e.to_string())?;
        let rgb = load_rgb(rgb).map_err(|e| e.to_string())?;
        let depth = load_depth(depth, DepthEncoding::Png16, 0.001, (rgb.width, rgb.height)).map_err(|e| e.to_string())?;
        let frame = Frame {
            rgb: &rgb,
            depth: &depth,
            intrinsics: Intrinsics { fx, fy, cx, cy },
            roi: Roi { x: x as u32, y: y as u32, w: w as u32, h: h as u32 },
            target: TargetSize { w: tw, h: th, l: tl },
            camera_height,
        };
        let size = model.config().input_size;
        let prepared = ponnet_data::prepare_frame(&frame, size).map_err(|e| e.to_string())?;
        let input = live_input(&frame, size, &device).map_err(|e| e.to_string())?;
        let pred = model.predict(input);
        let p: f32 = pred.p_dc.clone().into_scalar();
        let mut files = vec![];
        if let Some(dir) = out {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            let map = |t: Option<burn::tensor::Tensor<4>>| t.map(|t| t.into_data().convert::<f32>().to_vec::<f32>().expect("f32"));
            for (name, img, m) in [("rgb-attention", &prepared.rgb, map(pred.att_r)), ("depth-attention", &prepared.normals, map(pred.att_d))] {
                let path = dir.join(format!("{name}.png"));
                ponnet_train::plots::overlay(img, m.as_deref(), size).save(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                files.push(path.display().to_string());
            }
        }
        let threshold = model.config().threshold;
        Ok(serde_json::json!({"p_dc": p, "threshold": threshold, "decision": if p as f64 >= threshold { "DC" } else { "NDC" }, "overlays": files}))
    };
    match run() {
        Ok(v) => {
            println!("{v}");
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}

pub fn visualize(data: &Path, checkpoint: &Path, out: &Path, per_case: usize) -> ExitCode {
    let run = || -> Result<usize, String> {
        let device = Device::flex();
        let model = PonNet::from_checkpoint(checkpoint, None, &device).map_err(|e| e.to_string())?;
        let ds = open_split(data, Split::Test, model.config().input_size, None, false).map_err(|e| e.to_string())?;
        let (_, preds) = ponnet_train::evaluate(&model, &ds, 32, &device, |_| {}).map_err(|e| e.to_string())?;
        let written = report::write_overlays(&model, &ds, &preds, model.config().threshold as f32, per_case, out, &device).map_err(|e| e.to_string())?;
        for (case, id, files) in &written {
            println!("{case} {id}: {}", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" "));
        }
        Ok(written.len())
    };
    match run() {
        Ok(n) => {
            println!("{n} examples written to {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}
