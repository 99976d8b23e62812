//! The model commands: train, evaluate, calibrate, predict, rank, visualize, baseline,
//! ablate, curve, attention-eval. Each returns a [`CliError`]; `main` maps it to the exit
//! code ([`crate::error::exit`]).

use burn::tensor::Device;
use ponnet_data::{
    DepthEncoding, DepthFrame, Frame, RgbFrame, Roi, Split, Splits, load_depth, load_rgb,
};
use ponnet_device::DeviceChoice;
use ponnet_model::{InferencePonNet, PonNet};
use ponnet_train::ablation::{Ablation, AblationEvent};
use ponnet_train::calibration::{self, CalibrationReport};
use ponnet_train::plots::save_image;
use ponnet_train::{ConsoleProgress, TrainConfig, TrainOptions, open_split, report};

use crate::args::{
    AblateArgs, AttentionEvalArgs, BaselineArgs, CalibrateArgs, CompareArgs, CurveArgs,
    EvaluateArgs, LiveFrame, ModelOnData, PredictArgs, RankArgs, TrainArgs, VisualizeArgs,
};
use crate::error::CliError;

/// Opens `choice` and says on stderr what it runs on (the wgpu adapter's name, API and
/// kind), with a warning for a software rasterizer.
pub fn device(choice: &DeviceChoice) -> Result<Device, CliError> {
    let open = ponnet_device::open(choice)?;
    eprintln!("device: {}", open.describe());
    if let Some(warning) = open.warning() {
        eprintln!("warning: {warning}");
    }
    Ok(open.device)
}

/// `ponnet devices`: every wgpu adapter with the index `--device wgpu:N` takes.
pub fn devices() -> Result<(), CliError> {
    let adapters = ponnet_device::list_adapters();
    println!("flex      CPU (pure Rust), the default");
    println!("ndarray   CPU (NdArray)");
    println!(
        "wgpu      Burn's pick among the adapters below (CUBECL_WGPU_DEFAULT_DEVICE overrides)"
    );
    if adapters.is_empty() {
        println!("(no wgpu adapter on this machine)");
    }
    for (i, adapter) in adapters.iter().enumerate() {
        println!("{:<9} {adapter}", format!("wgpu:{i}"));
    }
    Ok(())
}

pub fn train(a: &TrainArgs) -> Result<(), CliError> {
    let &TrainArgs {
        ref data,
        ref out,
        preset,
        epochs,
        batch,
        size,
        lr,
        device: ref device_arg,
        seed,
        ref backbone_weights,
        resume,
        force,
        flip,
        train_samples,
        ref schedule,
    } = a;
    let device_choice = &device_arg.choice;
    let mut model = preset.config();
    if let Some(s) = size {
        model.input_size = s;
    }
    let device = device(device_choice)?;
    let mut cfg = TrainConfig::paper(model);
    cfg.seed = seed;
    cfg.flip = flip;
    cfg.epochs = epochs.unwrap_or(cfg.epochs);
    cfg.batch_size = batch.unwrap_or(cfg.batch_size);
    cfg.learning_rate = lr.unwrap_or(cfg.learning_rate);
    cfg.train_samples = train_samples;
    cfg.warmup_steps = schedule.warmup_steps;
    cfg.lr_schedule = schedule.lr_schedule;
    let opts = TrainOptions {
        resume,
        force,
        backbone_weights: backbone_weights.clone(),
        ..Default::default()
    };
    let mut console = ConsoleProgress::new();
    let outcome = ponnet_train::train(data, out, &cfg, &device, &opts, &mut |e| console.show(e));
    console.finish();
    let rep = report::finish(data, out, &outcome?.state, &device)?;
    println!(
        "test accuracy {:.3} (majority class {:.3}) at best epoch {}; report: {}",
        rep.test.accuracy(),
        rep.majority_rate,
        rep.best_epoch,
        out.join("report.md").display()
    );
    Ok(())
}

pub fn evaluate(a: &EvaluateArgs) -> Result<(), CliError> {
    let &EvaluateArgs {
        model: ModelOnData {
            ref data,
            ref checkpoint,
        },
        split,
        device: ref device_arg,
        json,
        ref plots,
    } = a;
    let device_choice = &device_arg.choice;
    let plots = plots.as_deref();
    let device = device(device_choice)?;
    let model = PonNet::from_checkpoint(checkpoint, None, &device)?.into_inference();
    let size = model.config().input_size;
    let ds = open_split(data, split, size, None)?;
    let bar = ponnet_train::bar(
        !json,
        burn::data::dataset::Dataset::len(&ds) as u64,
        "evaluate",
    );
    let (m, preds) = ponnet_train::evaluate(&model, &ds, 32, &device, |n| bar.inc(n as u64))?;
    bar.finish_and_clear();
    let config = model.config();
    let calibration = CalibrationReport::of(&preds, config.temperature, config.threshold);
    if let Some(dir) = plots {
        calibration::write_plots(dir, &preds, &[("model", config.temperature)])?;
    }
    let value = serde_json::json!({
        "split": split.to_string(),
        "samples": m.samples,
        "accuracy": m.accuracy(),
        "majority_rate": m.majority_rate(),
        "loss": m.loss,
        "confusion": m.perception.m,
        "rgb_branch": m.rgb.map(|c| serde_json::json!({"accuracy": c.accuracy(), "confusion": c.m})),
        "depth_branch": m.depth.map(|c| serde_json::json!({"accuracy": c.accuracy(), "confusion": c.m})),
        "per_type": m.types.iter().map(|(k, c)| (k.to_string(), serde_json::json!({"accuracy": c.accuracy(), "confusion": c.m}))).collect::<serde_json::Map<_, _>>(),
        "calibration": calibration,
    });
    if json {
        println!("{value}");
    } else {
        println!(
            "{split}: {} samples, accuracy {:.4} (majority class {:.4}), loss {:.4}",
            m.samples,
            m.accuracy(),
            m.majority_rate(),
            m.loss
        );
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
        let c = &calibration;
        println!(
            "p(DC) at temperature {:.3}: NLL {:.4}, ECE {:.4}, ROC AUC {:.4}, PR AUC {:.4}; at threshold {:.4}: FNR {:.4}, FPR {:.4}",
            c.temperature, c.nll, c.ece, c.roc_auc, c.pr_auc, c.threshold, c.fnr, c.fpr
        );
    }
    Ok(())
}

pub fn predict(a: &PredictArgs) -> Result<(), CliError> {
    let PredictArgs {
        frame: live,
        roi,
        out,
    } = a;
    let out = out.as_deref();
    let (device, model, rgb, depth) = open_live(live)?;
    let rgb_path = &live.rgb;
    let frame = live.frame(&rgb, &depth, *roi);
    let size = model.config().input_size;
    let prepared = ponnet_data::prepare_frame(&frame, size).map_err(|e| CliError::Frame {
        path: rgb_path.clone(),
        source: e.into(),
    })?;
    let input = prepared.to_input(&device);
    let pred = model.predict(input);
    let p: f32 = pred.p_dc.clone().into_scalar();
    if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
        return Err(CliError::NoDecision(p));
    }
    let mut files = vec![];
    if let Some(dir) = out {
        ponnet_fs::create_dir_all(dir)?;
        for (name, img, m) in [
            (
                "rgb-attention",
                &prepared.rgb,
                ponnet_train::plots::map_values(pred.att_r),
            ),
            (
                "depth-attention",
                &prepared.normals,
                ponnet_train::plots::map_values(pred.att_d),
            ),
        ] {
            let path = dir.join(format!("{name}.png"));
            save_image(
                &ponnet_train::plots::overlay(img, m.as_deref(), size),
                &path,
            )?;
            files.push(path.display().to_string());
        }
    }
    let threshold = model.config().threshold;
    let decision = if p as f64 >= threshold { "DC" } else { "NDC" };
    let value = serde_json::json!({"p_dc": p, "threshold": threshold, "decision": decision, "overlays": files});
    println!("{value}");
    Ok(())
}

pub fn visualize(a: &VisualizeArgs) -> Result<(), CliError> {
    let &VisualizeArgs {
        model: ModelOnData {
            ref data,
            ref checkpoint,
        },
        ref out,
        per_case,
        device: ref device_arg,
    } = a;
    let device_choice = &device_arg.choice;
    let device = device(device_choice)?;
    let model = PonNet::from_checkpoint(checkpoint, None, &device)?.into_inference();
    let size = model.config().input_size;
    let ds = ponnet_data::PonNetDataset::open(data, Split::Test, size, ponnet_train::SPLIT_SEED)?;
    let (_, preds) = ponnet_train::evaluate(&model, &ds, 32, &device, |_| {})?;
    let written = report::write_overlays(
        &model,
        &ds,
        &preds,
        model.config().threshold as f32,
        per_case,
        out,
        &device,
    )?;
    for (case, id, files) in &written {
        println!(
            "{case} {id}: {}",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    println!("{} examples written to {}", written.len(), out.display());
    Ok(())
}

pub fn baseline(a: &BaselineArgs) -> Result<(), CliError> {
    let &BaselineArgs {
        ref data,
        split,
        json,
        ref debug,
    } = a;
    let debug = debug.as_deref();
    let splits = Splits::open(data, ponnet_train::SPLIT_SEED)?;
    let rep = ponnet_baseline::run_baseline(&splits, split, |_| {})?;
    if let Some(dir) = debug {
        ponnet_fs::create_dir_all(dir)?;
        for (_, r) in splits.records(split).iter().take(8) {
            let (_, seg, _) = ponnet_baseline::frame_scores(data, r)?;
            let place = ponnet_baseline::Placement {
                roi: r.roi,
                intrinsics: r.intrinsics,
                footprint: (r.target.w, r.target.l),
            };
            let path = dir.join(format!("{}-baseline.png", r.id));
            save_image(
                &ponnet_baseline::debug_image(&seg, &place, rep.rule.margin),
                &path,
            )?;
        }
    }
    if json {
        println!("{}", serde_json::to_string(&rep).expect("serialises"));
    } else {
        println!(
            "plane-detection baseline on {}: {} samples, accuracy {:.4} (majority class {:.4}); rule {:?}; {:.1} ms per frame",
            rep.split, rep.samples, rep.accuracy, rep.majority_rate, rep.rule, rep.ms_per_frame
        );
        let confusion = ponnet_data::Confusion { m: rep.confusion };
        print!("{}", confusion.markdown("baseline"));
    }
    Ok(())
}

pub fn ablate(a: &AblateArgs) -> Result<(), CliError> {
    let device = device(&a.device.choice)?;
    let time_limit = match a.time_limit_min {
        Some(m) if !(m.is_finite() && m > 0.0) => {
            return Err(CliError::Flag {
                flag: "--time-limit-min",
                value: m.to_string(),
                rule: "must be a positive number of minutes",
            });
        }
        m => m.map(|m| std::time::Duration::from_secs_f64(m * 60.0)),
    };
    let plan = Ablation {
        epochs: a.epochs,
        input_size: a.size,
        train_samples: a.train_samples,
        warmup_steps: a.schedule.warmup_steps,
        flip: a.flip,
        lr_schedule: a.schedule.lr_schedule,
        resume: a.resume,
        time_limit,
        ..Ablation::new(a.rows.clone(), a.trials, a.preset_scale)
    };
    let mut console = ConsoleProgress::new();
    let table = ponnet_train::ablation::ablate(&a.data, &a.out, &plan, &device, &mut |e| match e {
        AblationEvent::Trial { row, trial, trials } => {
            console.finish();
            eprintln!("{row}, trial {}/{trials}", trial + 1);
        }
        AblationEvent::Train(e) => console.show(e),
        AblationEvent::Note(note) => {
            console.finish();
            eprintln!("note: {note}");
        }
    });
    console.finish();
    print!("{}", table?.markdown());
    Ok(())
}

/// `ponnet attention-eval`: the attention maps of a checkpoint against the damaging
/// contacts of a simulated split.
pub fn attention_eval(a: &AttentionEvalArgs) -> Result<(), CliError> {
    use ponnet_train::attention::{AttentionEvalConfig, Phase};
    let cfg = AttentionEvalConfig {
        split: a.split,
        tolerance: a.tolerance,
        curve_samples: a.curve_samples,
        steps: a.steps,
        overlays: a.overlays,
        seed: a.seed,
    };
    cfg.check()?;
    let device = device(&a.device.choice)?;
    let model = PonNet::from_checkpoint(&a.model.checkpoint, None, &device)?.into_inference();
    let dc = Splits::open(&a.model.data, ponnet_train::SPLIT_SEED)?
        .records(a.split)
        .iter()
        .filter(|(_, r)| r.labels.any == 1)
        .count();
    let pointing = ponnet_train::bar(true, dc as u64, "attention: pointing");
    // The curves' bar starts when the pointing pass is done.
    let mut curves: Option<ponnet_train::Progress> = None;
    let mut progress = |phase, n: usize| match phase {
        Phase::Pointing => pointing.inc(n as u64),
        Phase::Curves => curves
            .get_or_insert_with(|| {
                pointing.finish_and_clear();
                let n = a.curve_samples.min(dc) as u64;
                ponnet_train::bar(true, n, "attention: curves")
            })
            .inc(n as u64),
    };
    let result = ponnet_train::attention::attention_eval(
        &model,
        &a.model.data,
        &cfg,
        &a.out,
        &device,
        &mut progress,
    );
    pointing.finish_and_clear();
    if let Some(c) = curves {
        c.finish_and_clear();
    }
    let report = result?;
    let files = report.write(&a.out, &a.title)?;
    print!("{}", report.markdown());
    for f in &files {
        eprintln!("wrote {}", f.display());
    }
    eprintln!(
        "wrote {} overlays under {}",
        report.overlays.len(),
        a.out.join("overlays").display()
    );
    Ok(())
}

/// `ponnet curve`: the learning curve of finished ablations.
pub fn curve(a: &CurveArgs) -> Result<(), CliError> {
    let mut curve = ponnet_train::ablation::LearningCurve::read(&a.ablations)?;
    if !a.rows.is_empty() {
        curve.keep_rows(&a.rows)?;
    }
    ponnet_fs::create_dir_all(&a.out)?;
    let md = curve.markdown();
    ponnet_fs::write_bytes_atomic(&a.out.join("curve.md"), &md)?;
    let json = serde_json::to_string_pretty(&curve).map_err(CliError::json("learning curve"))?;
    ponnet_fs::write_bytes_atomic(&a.out.join("curve.json"), json)?;
    curve.plot(&a.out.join("curve.png"), &a.title)?;
    print!("{md}");
    eprintln!("wrote {}/curve.{{md,json,png}}", a.out.display());
    Ok(())
}

/// `ponnet compare`: a row of one ablation against a row of another, paired over the same
/// test samples.
pub fn compare(a: &CompareArgs) -> Result<(), CliError> {
    let c = ponnet_train::ablation::compare(&a.a, &a.b)?;
    if a.json {
        let json = serde_json::to_string_pretty(&c).map_err(CliError::json("comparison"))?;
        println!("{json}");
    } else {
        println!("{c}");
    }
    Ok(())
}

/// `ponnet calibrate`: temperature scaling and the operating point, both fit on the
/// validation split, checked on test, written into a new checkpoint's metadata.
pub fn calibrate(a: &CalibrateArgs) -> Result<(), CliError> {
    let &CalibrateArgs {
        model: ModelOnData {
            ref data,
            ref checkpoint,
        },
        ref out,
        max_fnr,
        force,
        device: ref device_arg,
    } = a;
    let device_choice = &device_arg.choice;
    if !(max_fnr.is_finite() && (0.0..1.0).contains(&max_fnr)) {
        return Err(CliError::Flag {
            flag: "--max-fnr",
            value: max_fnr.to_string(),
            rule: "must be within [0, 1)",
        });
    }
    if out.exists() && !force {
        return Err(CliError::Exists(out.clone()));
    }
    let device = device(device_choice)?;
    let trained = PonNet::from_checkpoint(checkpoint, None, &device)?;
    let folded = trained.clone().into_inference();
    let size = trained.config().input_size;
    let predictions = |split: Split| -> Result<Vec<ponnet_train::SamplePrediction>, CliError> {
        let ds = open_split(data, split, size, None)?;
        let bar = ponnet_train::bar(
            true,
            burn::data::dataset::Dataset::len(&ds) as u64,
            &format!("{split}"),
        );
        let (_, preds) = ponnet_train::evaluate(&folded, &ds, 32, &device, |n| bar.inc(n as u64))?;
        bar.finish_and_clear();
        Ok(preds)
    };
    let (valid, test) = (predictions(Split::Valid)?, predictions(Split::Test)?);
    // The checkpoint's own probabilities are at its stored temperature: fit on margins.
    let t = calibration::fit_temperature(&valid);
    let threshold = calibration::operating_point(&calibration::scored(&valid, t), max_fnr)
        .ok_or(CliError::NoPositives)?;
    let old = trained.config().clone();
    let report = serde_json::json!({
        "checkpoint": checkpoint.display().to_string(),
        "calibrated": out.display().to_string(),
        "max_fnr": max_fnr,
        "valid": {
            "before": CalibrationReport::of(&valid, old.temperature, old.threshold),
            "after": CalibrationReport::of(&valid, t, threshold),
        },
        "test": {
            "before": CalibrationReport::of(&test, old.temperature, old.threshold),
            "after": CalibrationReport::of(&test, t, threshold),
        },
    });
    let mut calibrated = trained;
    calibrated.config.temperature = t;
    calibrated.config.threshold = threshold;
    calibrated.save_reference(out)?;
    let plots = out.with_extension("calibration");
    calibration::write_plots(&plots, &test, &[("before", old.temperature), ("after", t)])?;
    println!("{report}");
    Ok(())
}

/// The device, the inference model and the two images of a [`LiveFrame`].
fn open_live(
    live: &LiveFrame,
) -> Result<(Device, InferencePonNet, RgbFrame, DepthFrame), CliError> {
    let device = device(&live.device.choice)?;
    let model = PonNet::from_checkpoint(&live.checkpoint, None, &device)?.into_inference();
    let rgb = load_rgb(&live.rgb)?;
    let depth = load_depth(
        &live.depth,
        DepthEncoding::Png16,
        0.001,
        (rgb.width, rgb.height),
    )?;
    Ok((device, model, rgb, depth))
}

impl LiveFrame {
    /// The frame with placing area `roi`.
    fn frame<'a>(&self, rgb: &'a RgbFrame, depth: &'a DepthFrame, roi: Roi) -> Frame<'a> {
        Frame {
            rgb,
            depth,
            intrinsics: self.intrinsics,
            roi,
            target: self.target,
            camera_height: self.camera_height,
        }
    }
}

/// `ponnet rank`: the candidates (given, or on a grid) ranked by p(DC), lowest first.
pub fn rank(a: &RankArgs) -> Result<(), CliError> {
    if a.roi.is_empty() && a.grid.is_none() {
        return Err(CliError::NoCandidates);
    }
    let (device, model, rgb, depth) = open_live(&a.frame)?;
    let mut rois = a.roi.clone();
    if let Some(side) = a.grid {
        let grid = ponnet_data::grid_rois(rgb.width, rgb.height, side, (side / 2).max(1));
        if grid.is_empty() && rois.is_empty() {
            return Err(CliError::Flag {
                flag: "--grid",
                value: side.to_string(),
                rule: "no square of that side fits the frame",
            });
        }
        rois.extend(grid);
    }
    let frame = a.frame.frame(&rgb, &depth, rois[0]);
    let ranked =
        ponnet_data::rank_rois(&model, &frame, &rois, &device).map_err(|e| CliError::Frame {
            path: a.frame.rgb.clone(),
            source: e.into(),
        })?;
    let threshold = model.config().threshold;
    if let Some(path) = &a.heatmap {
        save_image(&ponnet_train::plots::risk_map(&rgb, &ranked), path)?;
    }
    if a.json {
        let list: Vec<serde_json::Value> = ranked
            .iter()
            .map(|r| {
                serde_json::json!({
                    "roi": [r.roi.x, r.roi.y, r.roi.w, r.roi.h],
                    "p_dc": r.p_dc,
                    "damaging_collision": r.p_dc as f64 >= threshold,
                })
            })
            .collect();
        let value = serde_json::json!({"threshold": threshold, "ranked": list});
        println!("{value}");
    } else {
        for (k, r) in ranked.iter().enumerate() {
            println!(
                "{:>3}. roi {},{},{},{}  p(DC) {:.4}  {}",
                k + 1,
                r.roi.x,
                r.roi.y,
                r.roi.w,
                r.roi.h,
                r.p_dc,
                if r.p_dc as f64 >= threshold {
                    "DC"
                } else {
                    "place"
                }
            );
        }
    }
    Ok(())
}
