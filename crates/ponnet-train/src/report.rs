//! The run's artefacts after training: curves, test evaluation at the best-validation
//! epoch (paper protocol), attention overlays and a Markdown report.

use std::path::{Path, PathBuf};

use burn::data::dataset::Dataset;
use burn::tensor::Device;
use ponnet_data::preprocess::{MAX_INPUT_SIZE, crop_resize};
use ponnet_data::{DataError, PonNetDataset, PonNetSample, Roi, load_record_sizes};
use ponnet_model::{InferencePonNet, PonNet};
use serde::Serialize;

use crate::checkpoint::TrainState;
use crate::evaluate::{SamplePrediction, evaluate};
use crate::metrics::SplitMetrics;
use crate::plots::{PlotError, Series, map_values, overlay, save_image, xy_plot};
use crate::trainer::TrainError;

/// Test figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct TestReport {
    /// Epoch of the best validation accuracy (whose model is evaluated).
    pub best_epoch: usize,
    /// Validation accuracy at that epoch.
    pub best_valid_accuracy: f64,
    /// Test metrics.
    pub test: SplitMetrics,
    /// Accuracy of always answering the test set's majority class.
    pub majority_rate: f64,
    /// Each test sample's prediction, in the split's order (not in `test.json`).
    #[serde(skip)]
    pub predictions: Vec<SamplePrediction>,
}

/// `RUN/plots/loss.png` (train and valid) and `accuracy.png` (train and valid perception,
/// valid RGB and depth branches), with titles, axis labels and legends.
pub fn write_curves(run: &Path, state: &TrainState) -> Result<Vec<PathBuf>, PlotError> {
    let dir = run.join("plots");
    ponnet_fs::create_dir_all(&dir)?;
    let h = &state.history;
    let get =
        |f: &dyn Fn(&crate::metrics::EpochRecord) -> f64| h.iter().map(f).collect::<Vec<f64>>();
    let (tl, vl) = (get(&|r| r.train.loss as f64), get(&|r| r.valid.loss as f64));
    let (ta, va) = (get(&|r| r.train.accuracy()), get(&|r| r.valid.accuracy()));
    let vr = get(&|r| r.valid.rgb.map_or(f64::NAN, |c| c.accuracy()));
    let vd = get(&|r| r.valid.depth.map_or(f64::NAN, |c| c.accuracy()));
    let loss = dir.join("loss.png");
    let acc = dir.join("accuracy.png");
    // Per epoch (1-based); undefined values (no RGB branch in a depth-only row) are left out.
    let points = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .filter(|(_, y)| y.is_finite())
            .map(|(i, y)| (i as f64 + 1.0, *y))
            .collect()
    };
    let epochs = (1.0, (h.len() as f64).max(2.0));
    fn line<'a>(name: &'a str, points: &'a [(f64, f64)]) -> Series<'a> {
        Series {
            name,
            points,
            dots: points.len() == 1,
            intervals: None,
        }
    }
    let (tl, vl) = (points(&tl), points(&vl));
    let top = tl
        .iter()
        .chain(&vl)
        .map(|p| p.1)
        .fold(0.0, f64::max)
        .max(1e-3)
        * 1.1;
    xy_plot(
        &loss,
        "LOSS PER EPOCH",
        ("EPOCH", "WEIGHTED LOSS"),
        &[line("train", &tl), line("valid", &vl)],
        (epochs, (0.0, top)),
    )?;
    let (ta, va, vr, vd) = (points(&ta), points(&va), points(&vr), points(&vd));
    xy_plot(
        &acc,
        "ACCURACY PER EPOCH",
        ("EPOCH", "ACCURACY"),
        &[
            line("train (perception)", &ta),
            line("valid (perception)", &va),
            line("valid RGB branch", &vr),
            line("valid depth branch", &vd),
        ],
        (epochs, (0.0, 1.0)),
    )?;
    Ok(vec![loss, acc])
}

/// Saves input, RGB-attention and depth-attention overlays for up to `per_case` true
/// positives, false positives, true negatives and false negatives (the paper's Fig.
/// "qualitative") under `out`, at the ROI's own resolution (its longer side, at least the
/// model input's): the frame is prepared again at that size and the attention map
/// upsampled bilinearly onto it. Returns `(case, id, files)`.
pub fn write_overlays(
    model: &InferencePonNet,
    dataset: &PonNetDataset,
    preds: &[SamplePrediction],
    threshold: f32,
    per_case: usize,
    out: &Path,
    device: &Device,
) -> Result<Vec<(String, String, Vec<PathBuf>)>, TrainError> {
    ponnet_fs::create_dir_all(out)?;
    let case = |p: &SamplePrediction| match (p.truth == 1, p.p_dc >= threshold) {
        (true, true) => "TP",
        (false, true) => "FP",
        (false, false) => "TN",
        (true, false) => "FN",
    };
    let chosen = ["TP", "FP", "TN", "FN"].into_iter().flat_map(|name| {
        let of_case = preds.iter().filter(move |p| case(p) == name);
        of_case.take(per_case).map(move |p| (name, p))
    });
    let mut written = Vec::new();
    for (name, p) in chosen {
        // The model input and the ROI-resolution picture from one decode of the files.
        let (_, record) = &dataset.records()[p.index];
        let size = dataset.size();
        let side = (record.roi.w.max(record.roi.h) as usize).clamp(size, MAX_INPUT_SIZE);
        let both = load_record_sizes(dataset.root(), record, &[size, side])?;
        let (sample, full) = (&both[0], &both[1].frame);
        let pred = model.predict(sample.frame.to_input(device));
        let upsample = |m: Option<Vec<f32>>| {
            let whole = Roi {
                x: 0,
                y: 0,
                w: size as u32,
                h: size as u32,
            };
            m.map(|m| crop_resize(&m, size, size, whole, side))
        };
        let (ar, ad) = (
            upsample(map_values(pred.att_r)),
            upsample(map_values(pred.att_d)),
        );
        let stem = format!("{name}-{}", p.id);
        let mut files = Vec::new();
        for (suffix, img, m) in [
            ("rgb", &full.rgb, None),
            ("depth", &full.normals, None),
            ("rgb-attention", &full.rgb, ar.as_deref()),
            ("depth-attention", &full.normals, ad.as_deref()),
        ] {
            if suffix.ends_with("attention") && m.is_none() {
                continue;
            }
            let path = out.join(format!("{stem}-{suffix}.png"));
            save_image(&overlay(img, m, side), &path)?;
            files.push(path);
        }
        written.push((name.to_string(), p.id.clone(), files));
    }
    Ok(written)
}

/// Evaluates the best-validation model of a run on `test` (paper protocol).
pub fn test_best<D: Dataset<PonNetSample, DataError>>(
    run: &Path,
    state: &TrainState,
    test: &D,
    device: &Device,
) -> Result<(TestReport, InferencePonNet), TrainError> {
    let best =
        PonNet::from_checkpoint(&run.join("best.safetensors"), None, device)?.into_inference();
    let (m, preds) = evaluate(&best, test, state.config.batch_size, device, |_| {})?;
    let report = TestReport {
        best_epoch: state.best_epoch,
        best_valid_accuracy: state.best_valid_accuracy,
        majority_rate: m.majority_rate(),
        test: m,
        predictions: preds,
    };
    Ok((report, best))
}

/// The Markdown report of a run.
pub fn markdown(state: &TrainState, test: &TestReport, extra: &str) -> String {
    let c = &state.config;
    let t = &test.test;
    let mut s = format!(
        "# PonNet run report\n\nModel: {}. \
         Adam lr {}{} β=({}, {}){}, batch {}, {} epochs, seed {}.\n\n",
        c.model.describe(),
        c.learning_rate,
        match c.lr_schedule {
            crate::LrSchedule::Constant => "",
            crate::LrSchedule::Cosine => " (cosine decay to 0)",
        },
        c.beta_1,
        c.beta_2,
        match c.warmup_steps {
            0 => String::new(),
            n => format!(" after a linear warm-up over {n} steps"),
        },
        c.batch_size,
        c.epochs,
        c.seed
    );
    if let Some(warning) = crate::progress::collapse_warning(t, ponnet_data::Split::Test) {
        s += &format!("**{warning}**\n\n");
    }
    s += &format!(
        "## Test (model of the best validation epoch: {} of {}, valid accuracy {:.3})\n\n\
         | | value |\n|---|---:|\n| test samples | {} |\n| test accuracy (perception) | **{:.3}** |\n| majority-class rate | {:.3} |\n| test loss | {:.4} |\n| head units live (fired on a test sample) | {} |\n",
        test.best_epoch,
        state.epochs_done,
        test.best_valid_accuracy,
        t.samples,
        t.accuracy(),
        test.majority_rate,
        t.loss,
        t.head
    );
    if let Some(r) = t.rgb {
        s += &format!("| RGB branch accuracy | {:.3} |\n", r.accuracy());
    }
    if let Some(d) = t.depth {
        s += &format!("| depth branch accuracy | {:.3} |\n", d.accuracy());
    }
    for (name, cm) in &t.types {
        s += &format!("| {name} head accuracy | {:.3} |\n", cm.accuracy());
    }
    s += "\n### Confusion matrices (test)\n\n";
    s += &t.perception.markdown("perception");
    if let Some(r) = t.rgb {
        s += "\n";
        s += &r.markdown("RGB branch");
    }
    if let Some(d) = t.depth {
        s += "\n";
        s += &d.markdown("depth branch");
    }
    s += "\n## Curves\n\n![loss](plots/loss.png)\n\nLoss per epoch: train (blue), valid (orange).\n\n\
          ![accuracy](plots/accuracy.png)\n\nAccuracy per epoch: train perception (blue), valid perception (orange), \
          valid RGB branch (green), valid depth branch (red).\n\n## Epochs\n\n| epoch | train loss | train acc | valid loss | valid acc | s |\n|---:|---:|---:|---:|---:|---:|\n";
    for r in &state.history {
        s += &format!(
            "| {} | {:.4} | {:.3} | {:.4} | {:.3} | {:.1} |\n",
            r.epoch,
            r.train.loss,
            r.train.accuracy(),
            r.valid.loss,
            r.valid.accuracy(),
            r.seconds
        );
    }
    s += extra;
    s
}

/// Curves, test evaluation at the best epoch, overlays and `report.md` of a finished run.
pub fn finish(
    data: &Path,
    out: &Path,
    state: &TrainState,
    device: &Device,
) -> Result<TestReport, TrainError> {
    write_curves(out, state)?;
    let test = PonNetDataset::open(
        data,
        ponnet_data::Split::Test,
        state.config.model.input_size,
        crate::SPLIT_SEED,
    )?;
    let (rep, best) = test_best(out, state, &test, device)?;
    let overlays = write_overlays(
        &best,
        &test,
        &rep.predictions,
        state.config.model.threshold as f32,
        2,
        &out.join("overlays"),
        device,
    )?;
    let mut extra = String::from("\n## Attention overlays (test)\n\n");
    for (case, id, files) in &overlays {
        let imgs: Vec<String> = files
            .iter()
            .filter_map(|f| f.file_name())
            .map(|f| format!("![](overlays/{})", f.to_string_lossy()))
            .collect();
        extra += &format!("{case} {id}: {}\n\n", imgs.join(" "));
    }
    let json = serde_json::to_string_pretty(&rep)
        .map_err(|e| TrainError::conversion("test report", &e))?;
    for (name, body) in [
        ("report.md", markdown(state, &rep, &extra)),
        ("test.json", json),
    ] {
        ponnet_fs::write_bytes_atomic(&out.join(name), body)?;
    }
    Ok(rep)
}
