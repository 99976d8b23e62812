//! The attention report: every map's pointing game and mass share with 95 % bootstrap
//! intervals, the model's maps against the centre prior (paired over samples), the mean
//! deletion and insertion curves with their areas against the random and centre orders;
//! as JSON, Markdown and one plot per stream.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::curves::{CurveKind, Order, Stream, area};
use super::{AttentionError, AttentionEvalConfig, CurveValues, Scores};
use crate::plots::{Series, xy_plot};
use crate::stats::{PairedTest, RESAMPLES, bootstrap_interval, paired_bootstrap};
use ponnet_data::Split;

/// A map scored by the pointing game.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapName {
    /// The model's RGB attention map.
    AttR,
    /// The model's depth attention map.
    AttD,
    /// A Gaussian at the placing point ([`ponnet_data::pointing::centre_prior`]).
    Centre,
    /// A flat map ([`ponnet_data::pointing::uniform`]).
    Uniform,
}

impl MapName {
    /// In the order of the report's rows.
    pub const ALL: [MapName; 4] = [
        MapName::AttR,
        MapName::AttD,
        MapName::Centre,
        MapName::Uniform,
    ];

    /// The row's name.
    pub fn label(self) -> &'static str {
        match self {
            MapName::AttR => "att_r (RGB)",
            MapName::AttD => "att_d (depth)",
            MapName::Centre => "centre prior",
            MapName::Uniform => "uniform map",
        }
    }
}

/// One map's scores over the scored samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapScore {
    /// Which map.
    pub map: MapName,
    /// Pointing-game hit rate.
    pub pointing: f64,
    /// Its 95 % bootstrap interval over samples.
    pub pointing_interval: (f64, f64),
    /// Mean share of the map's mass on involved cells.
    pub mass_share: f64,
    /// Its 95 % bootstrap interval.
    pub mass_interval: (f64, f64),
}

/// A model map against the centre prior, paired over the same samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointingTest {
    /// The model's map.
    pub map: MapName,
    /// Its hit rate over the centre prior's (the goal is ≥ 2).
    pub ratio: f64,
    /// Hit-rate difference, map − centre prior.
    pub pointing: PairedTest,
    /// Mass-share difference, map − centre prior.
    pub mass_share: PairedTest,
}

/// The mean curve of one stream, order and kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveSummary {
    /// The edited stream.
    pub stream: Stream,
    /// The pixel order.
    pub order: Order,
    /// Deletion or insertion.
    pub kind: CurveKind,
    /// (fraction of pixels removed or revealed, mean p(DC)).
    pub points: Vec<(f64, f64)>,
    /// Mean area under the curve.
    pub area: f64,
}

/// The attention order's areas against another order's, paired over samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AreaTest {
    /// The edited stream.
    pub stream: Stream,
    /// Deletion (attention better when negative) or insertion (better when positive).
    pub kind: CurveKind,
    /// The order compared with.
    pub versus: Order,
    /// Area difference, attention − `versus`.
    pub test: PairedTest,
}

/// Everything `ponnet attention-eval` measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttentionReport {
    /// The dataset.
    pub data: PathBuf,
    /// The split.
    pub split: Split,
    /// The CPU (or device) it ran on.
    pub machine: String,
    /// The model's input side `S` (maps are scored at `S × S`).
    pub input_size: usize,
    /// Pointing-game tolerance, input pixels (Chebyshev).
    pub tolerance: usize,
    /// DC samples of the split.
    pub dc_samples: usize,
    /// Those without an involved body inside the ROI (not scored).
    pub not_in_view: usize,
    /// Samples scored.
    pub scored: usize,
    /// Mean fusion weights `(α_r, α_d)` over the scored samples (self-attention fusion
    /// only): how much each stream's features weigh in p(DC).
    pub alpha: Option<(f64, f64)>,
    /// One row per map the model has, then the priors.
    pub maps: Vec<MapScore>,
    /// The model's maps against the centre prior.
    pub versus_centre: Vec<PointingTest>,
    /// Samples with curves.
    pub curve_samples: usize,
    /// Steps of each curve.
    pub steps: usize,
    /// Mean curves.
    pub curves: Vec<CurveSummary>,
    /// Attention areas against the random and centre orders.
    pub area_tests: Vec<AreaTest>,
    /// Overlay files written.
    pub overlays: Vec<PathBuf>,
}

/// The mean of `v` and its 95 % bootstrap interval.
fn mean_interval(v: &[f64], seed: u64) -> (f64, (f64, f64)) {
    match bootstrap_interval(v, RESAMPLES, seed) {
        Some(interval) => (v.iter().sum::<f64>() / v.len() as f64, interval),
        None => (0.0, (0.0, 1.0)),
    }
}

/// The report from the per-sample results.
#[allow(clippy::too_many_arguments)]
pub(super) fn summarise(
    data: &Path,
    cfg: &AttentionEvalConfig,
    input_size: usize,
    tolerance: usize,
    scores: &Scores,
    curves: &CurveValues,
    curve_samples: usize,
    overlays: Vec<PathBuf>,
) -> AttentionReport {
    let seed = cfg.seed;
    let maps = MapName::ALL
        .iter()
        .zip(scores.hits.iter().zip(&scores.mass))
        .filter(|(_, (h, _))| !h.is_empty())
        .map(|(&map, (h, m))| {
            let (pointing, pointing_interval) = mean_interval(h, seed);
            let (mass_share, mass_interval) = mean_interval(m, seed);
            MapScore {
                map,
                pointing,
                pointing_interval,
                mass_share,
                mass_interval,
            }
        })
        .collect::<Vec<_>>();
    let centre = 2;
    let versus_centre = [MapName::AttR, MapName::AttD]
        .iter()
        .enumerate()
        .filter(|(i, _)| !scores.hits[*i].is_empty())
        .filter_map(|(i, &map)| {
            let (h, c) = (&scores.hits[i], &scores.hits[centre]);
            let ratio = h.iter().sum::<f64>() / c.iter().sum::<f64>().max(f64::MIN_POSITIVE);
            Some(PointingTest {
                map,
                ratio,
                pointing: paired_bootstrap(h, c, RESAMPLES, seed)?,
                mass_share: paired_bootstrap(
                    &scores.mass[i],
                    &scores.mass[centre],
                    RESAMPLES,
                    seed,
                )?,
            })
        })
        .collect();
    let (curves, area_tests) = summarise_curves(curves, cfg.steps, seed);
    AttentionReport {
        data: data.to_path_buf(),
        split: cfg.split,
        machine: crate::machine::describe(),
        input_size,
        tolerance,
        dc_samples: scores.dc_samples,
        not_in_view: scores.not_in_view,
        scored: scores.hits[3].len(),
        alpha: mean_alpha(&scores.alpha),
        maps,
        versus_centre,
        curve_samples,
        steps: cfg.steps,
        curves,
        area_tests,
        overlays,
    }
}

fn mean_alpha(alpha: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = alpha.len() as f64;
    let sum = alpha.iter().fold((0.0, 0.0), |s, a| (s.0 + a.0, s.1 + a.1));
    (!alpha.is_empty()).then(|| (sum.0 / n, sum.1 / n))
}

fn summarise_curves(
    values: &CurveValues,
    steps: usize,
    seed: u64,
) -> (Vec<CurveSummary>, Vec<AreaTest>) {
    let areas = |key| -> Option<Vec<f64>> {
        let (_, v) = values.iter().find(|(k, _)| *k == key)?;
        Some(v.iter().map(|c| area(c)).collect())
    };
    let curves = values
        .iter()
        .map(|((stream, order, kind), v)| {
            let (stream, order, kind) = (*stream, *order, *kind);
            let points = (0..=steps)
                .map(|k| {
                    let mean = v.iter().map(|c| c[k]).sum::<f64>() / v.len() as f64;
                    (k as f64 / steps as f64, mean)
                })
                .collect();
            let area = v.iter().map(|c| area(c)).sum::<f64>() / v.len() as f64;
            CurveSummary {
                stream,
                order,
                kind,
                points,
                area,
            }
        })
        .collect();
    let mut tests = Vec::new();
    for stream in Stream::ALL {
        for kind in CurveKind::ALL {
            let Some(own) = areas((stream, Order::Attention, kind)) else {
                continue;
            };
            for versus in [Order::Random, Order::Centre] {
                let other = areas((stream, versus, kind)).unwrap_or_default();
                if let Some(test) = paired_bootstrap(&own, &other, RESAMPLES, seed) {
                    tests.push(AreaTest {
                        stream,
                        kind,
                        versus,
                        test,
                    });
                }
            }
        }
    }
    (curves, tests)
}

impl AttentionReport {
    /// The report as Markdown: the pointing table, the tests against the centre prior, the
    /// curve areas.
    pub fn markdown(&self) -> String {
        let pct = |v: f64| format!("{:.1}", 100.0 * v);
        let mut s = format!(
            "# Attention against the damaging contact\n\nData `{}`, {} split: {} DC samples, {} scored ({} without an involved body inside the ROI). \
             Maps at the input's {size}×{size}, tolerance {} px (Chebyshev). Machine: {}.\n\n",
            self.data.display(),
            self.split,
            self.dc_samples,
            self.scored,
            self.not_in_view,
            self.tolerance,
            self.machine,
            size = self.input_size,
        );
        if let Some((r, d)) = self.alpha {
            s += &format!("Fusion weights (mean over scored samples): α_r {r:.3}, α_d {d:.3}.\n\n");
        }
        s += "| map | pointing game % (95 % CI) | attention mass on involved bodies % (95 % CI) |\n|---|---:|---:|\n";
        for m in &self.maps {
            s += &format!(
                "| {} | {} ({}–{}) | {} ({}–{}) |\n",
                m.map.label(),
                pct(m.pointing),
                pct(m.pointing_interval.0),
                pct(m.pointing_interval.1),
                pct(m.mass_share),
                pct(m.mass_interval.0),
                pct(m.mass_interval.1),
            );
        }
        s += "\n| map − centre prior | pointing Δ points (95 % CI) | p | ratio | mass Δ points (95 % CI) | p |\n|---|---:|---:|---:|---:|---:|\n";
        for t in &self.versus_centre {
            let (dp, pp) = t.pointing.markdown();
            let (dm, pm) = t.mass_share.markdown();
            s += &format!(
                "| {} | {dp} | {pp} | {:.2}× | {dm} | {pm} |\n",
                t.map.label(),
                t.ratio
            );
        }
        s += &format!(
            "\nDeletion / insertion ({} samples, {} steps; removed pixels take the ImageNet mean): mean area under p(DC).\n\n\
             | stream | kind | attention | centre prior | random | attention − random, ×100 (95 % CI) | p |\n|---|---|---:|---:|---:|---:|---:|\n",
            self.curve_samples, self.steps
        );
        s += &self.area_rows();
        s
    }

    fn area_rows(&self) -> String {
        let mut s = String::new();
        for stream in Stream::ALL {
            for kind in CurveKind::ALL {
                let of = |order| {
                    self.curves
                        .iter()
                        .find(|c| (c.stream, c.order, c.kind) == (stream, order, kind))
                        .map(|c| c.area)
                };
                let Some(own) = of(Order::Attention) else {
                    continue;
                };
                let test = self
                    .area_tests
                    .iter()
                    .find(|t| (t.stream, t.kind, t.versus) == (stream, kind, Order::Random));
                let (d, p) = test.map_or(("–".into(), "–".into()), |t| t.test.markdown());
                let f = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.3}"));
                s += &format!(
                    "| {} | {} | {own:.3} | {} | {} | {d} | {p} |\n",
                    stream.label(),
                    kind.label(),
                    f(of(Order::Centre)),
                    f(of(Order::Random)),
                );
            }
        }
        s
    }

    /// Writes `attention.json`, `attention.md` and `curves-rgb.png` / `curves-depth.png`
    /// (each stream's mean deletion and insertion curves per order) into `out`.
    pub fn write(&self, out: &Path, title: &str) -> Result<Vec<PathBuf>, AttentionError> {
        let json = serde_json::to_string_pretty(self)?;
        let mut files = Vec::new();
        for (name, body) in [("attention.json", json), ("attention.md", self.markdown())] {
            let path = out.join(name);
            ponnet_fs::write_bytes_atomic(&path, body)?;
            files.push(path);
        }
        for stream in Stream::ALL {
            let of: Vec<&CurveSummary> =
                self.curves.iter().filter(|c| c.stream == stream).collect();
            if of.is_empty() {
                continue;
            }
            let names: Vec<String> = of
                .iter()
                .map(|c| {
                    format!(
                        "{}, {} (area {:.3})",
                        c.kind.label(),
                        c.order.label(),
                        c.area
                    )
                })
                .collect();
            let series: Vec<Series<'_>> = of
                .iter()
                .zip(&names)
                .map(|(c, name)| Series {
                    name,
                    points: &c.points,
                    dots: false,
                    intervals: None,
                })
                .collect();
            let path = out.join(format!("curves-{}.png", stream.label().to_lowercase()));
            // The plot's one title line holds about 78 characters.
            let cpu = self.machine.split(',').next().unwrap_or_default();
            let plot_title = format!(
                "{title}: {}, {} samples, {cpu}",
                stream.label(),
                self.curve_samples,
            );
            xy_plot(
                &path,
                &plot_title,
                (
                    "fraction of pixels removed (deletion) or revealed (insertion)",
                    "mean p(DC)",
                ),
                &series,
                ((0.0, 1.0), (0.0, 1.0)),
            )?;
            files.push(path);
        }
        Ok(files)
    }
}
