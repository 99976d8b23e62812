//! How much of a label the camera cannot see: a sample's settled scene placed again at other
//! hand speeds. The hand speed (0.05–0.10 m/s, [`ARM_SPEEDS`]) is drawn per sample and shows
//! in no pixel, so the share of speeds at which the same scene ends in a damaging collision
//! is the label's spread given everything a picture could show.

use std::collections::BTreeMap;
use std::path::Path;

use ponnet_domain::{SampleRecord, SplitMix64};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::generate::{SimConfig, SimError, record_of, sample_seed, valid_scene};
use crate::physics::simulate;
use crate::scene::ARM_SPEEDS;

/// One sample placed again at every speed of a grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Relabelled {
    /// The sample's id.
    pub id: String,
    /// The hand speed the sample was recorded at, m/s.
    pub recorded_speed: f32,
    /// Its label (any damaging collision) at that speed, as recorded.
    pub recorded_dc: bool,
    /// The grid's speeds, m/s.
    pub speeds: Vec<f32>,
    /// The label at each of them.
    pub dc: Vec<bool>,
}

impl Relabelled {
    /// The share of the grid's speeds that end in a damaging collision: p(DC) for this scene
    /// when the speed is unknown (the grid stands for the uniform draw).
    pub fn p_dc(&self) -> f64 {
        self.dc.iter().filter(|d| **d).count() as f64 / self.dc.len().max(1) as f64
    }
}

/// `k` speeds at the midpoints of `k` equal strata of [`ARM_SPEEDS`] (a quadrature of the
/// uniform draw that never repeats a recorded speed on purpose).
pub fn speed_grid(k: usize) -> Vec<f32> {
    let (lo, hi) = ARM_SPEEDS;
    (0..k)
        .map(|i| lo + (hi - lo) * (i as f32 + 0.5) / k as f32)
        .collect()
}

/// Makes `record`'s scene again from the dataset's `seed` and `cfg` (the `simulate` flags),
/// checks that it is the recorded one (hand speed, ROI and every label), then places the
/// target at each of `speeds`.
///
/// # Errors
/// [`SimError::Mismatch`] when the id is not a sample index or the scene made again is not
/// the recorded one (another seed, frame size, `v_dc` or simulator version).
pub fn relabel(
    seed: u64,
    record: &SampleRecord,
    cfg: &SimConfig,
    speeds: &[f32],
) -> Result<Relabelled, SimError> {
    let mismatch = |rule: String| SimError::Mismatch {
        id: record.id.clone(),
        rule,
    };
    let index: u64 = record.id.parse().map_err(|_| {
        mismatch("its id is not a sample index (a simulated dataset's ids are)".into())
    })?;
    let mut rng = SplitMix64(sample_seed(seed, index));
    let (scene, outcome, rejected) = valid_scene(&mut rng, cfg);
    let made = record_of(index, &scene, &outcome, &rejected, cfg);
    let recorded_speed = record
        .extras
        .get("arm_speed")
        .and_then(serde_json::Value::as_f64)
        .ok_or_else(|| mismatch("the record has no arm_speed extra".into()))?
        as f32;
    if recorded_speed != scene.arm_speed || made.roi != record.roi || made.labels != record.labels {
        return Err(mismatch(format!(
            "made again with seed {seed} at {}×{}, v_dc {} m/s, it has hand speed {} m/s, ROI {:?} and labels {:?}, the record {recorded_speed} m/s, {:?} and {:?}: pass the dataset's own `simulate` settings",
            cfg.width,
            cfg.height,
            cfg.physics.v_dc,
            scene.arm_speed,
            made.roi,
            made.labels,
            record.roi,
            record.labels
        )));
    }
    let dc = speeds
        .iter()
        .map(|&speed| {
            let mut at = scene.clone();
            at.arm_speed = speed;
            // Settling does not read the speed, so the recorded scene stays valid.
            match simulate(&at, &cfg.physics) {
                Ok(o) => Ok(o.any(cfg.physics.v_dc)),
                Err(why) => Err(mismatch(format!(
                    "the recorded scene was invalid ({}) at hand speed {speed} m/s",
                    why.name()
                ))),
            }
        })
        .collect::<Result<_, _>>()?;
    Ok(Relabelled {
        id: record.id.clone(),
        recorded_speed,
        recorded_dc: record.labels.any == 1,
        speeds: speeds.to_vec(),
        dc,
    })
}

/// [`relabel`] for every record, kept in the JSON-lines file `log` as each chunk finishes:
/// lines already there (a run stopped midway) are read back instead of made again, a torn
/// last line is cut. Returns the records' results in their order; `progress` gets each
/// finished count.
///
/// # Errors
/// A mismatch ([`relabel`]), a line of `log` that does not parse or was made on another
/// speed grid, or a failed read or write.
pub fn relabel_into(
    log: &Path,
    seed: u64,
    records: &[&SampleRecord],
    cfg: &SimConfig,
    speeds: &[f32],
    mut progress: impl FnMut(usize),
) -> Result<Vec<Relabelled>, SimError> {
    let io = |e: std::io::Error| SimError::Io {
        path: log.to_path_buf(),
        message: e.to_string(),
    };
    let mut done = read_log(log, speeds)?;
    progress(records.iter().filter(|r| done.contains_key(&r.id)).count());
    let todo: Vec<&SampleRecord> = records
        .iter()
        .copied()
        .filter(|r| !done.contains_key(&r.id))
        .collect();
    for chunk in todo.chunks(4 * rayon::current_num_threads()) {
        let made: Vec<Relabelled> = chunk
            .par_iter()
            .map(|r| relabel(seed, r, cfg, speeds))
            .collect::<Result<_, _>>()?;
        for r in made {
            let line = serde_json::to_vec(&r).map_err(|e| io(e.into()))?;
            ponnet_fs::append_line(log, &line).map_err(io)?;
            done.insert(r.id.clone(), r);
        }
        progress(chunk.len());
    }
    Ok(records.iter().map(|r| done[&r.id].clone()).collect())
}

/// The samples `log` holds by id (none when it does not exist), all on `speeds`.
fn read_log(log: &Path, speeds: &[f32]) -> Result<BTreeMap<String, Relabelled>, SimError> {
    let bad = |line: usize, message: String| SimError::Io {
        path: log.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let lines =
        ponnet_fs::read_record_lines(log, ponnet_fs::TornTail::Cut).map_err(|e| SimError::Io {
            path: e.path,
            message: e.source.to_string(),
        })?;
    let mut done = BTreeMap::new();
    for (n, line) in &lines.lines {
        let r: Relabelled = serde_json::from_str(line)
            .map_err(|e| bad(*n, format!("not a relabelled sample: {e}")))?;
        if r.speeds != speeds {
            return Err(bad(
                *n,
                format!(
                    "sample {} was placed at {} speeds {:?}, this run asks for {}: use another output folder",
                    r.id,
                    r.speeds.len(),
                    r.speeds,
                    speeds.len()
                ),
            ));
        }
        done.insert(r.id.clone(), r);
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::make_sample;

    fn cfg() -> SimConfig {
        SimConfig {
            width: 96,
            height: 72,
            ..Default::default()
        }
    }

    #[test]
    fn the_grid_holds_midpoints_of_equal_strata() {
        let g = speed_grid(4);
        let (lo, hi) = ARM_SPEEDS;
        assert_eq!(g.len(), 4);
        assert!((g[0] - (lo + (hi - lo) / 8.0)).abs() < 1e-7);
        assert!((g[3] - (hi - (hi - lo) / 8.0)).abs() < 1e-7);
        assert!(g.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn the_recorded_speed_gives_the_recorded_label() {
        let cfg = cfg();
        for index in 0..3 {
            let s = make_sample(7, index, &cfg);
            let r = relabel(7, &s.record, &cfg, &[s.scene.arm_speed]).unwrap();
            assert_eq!(r.dc, vec![s.record.labels.any == 1], "sample {index}");
            assert_eq!(r.recorded_speed, s.scene.arm_speed);
            assert_eq!(r.p_dc(), if r.recorded_dc { 1.0 } else { 0.0 });
        }
    }

    #[test]
    fn another_seed_is_named_a_mismatch() {
        let cfg = cfg();
        let s = make_sample(7, 1, &cfg);
        let e = relabel(8, &s.record, &cfg, &speed_grid(2)).unwrap_err();
        let text = e.to_string();
        assert!(matches!(e, SimError::Mismatch { .. }), "{text}");
        assert!(text.contains("000001") && text.contains("seed 8"), "{text}");
    }

    #[test]
    fn a_stopped_run_resumes_from_its_log() {
        let cfg = cfg();
        let samples: Vec<_> = (0..3).map(|i| make_sample(7, i, &cfg)).collect();
        let records: Vec<&SampleRecord> = samples.iter().map(|s| &s.record).collect();
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("relabel.jsonl");
        let grid = speed_grid(2);
        let first = relabel_into(&log, 7, &records[..2], &cfg, &grid, |_| {}).unwrap();
        // A torn line, as a killed run leaves, is cut; the two done samples are read back.
        std::fs::write(&log, std::fs::read_to_string(&log).unwrap() + "{\"id\":").unwrap();
        let mut counts = Vec::new();
        let all = relabel_into(&log, 7, &records, &cfg, &grid, |n| counts.push(n)).unwrap();
        assert_eq!(all[..2], first[..]);
        assert_eq!(all[2], relabel(7, records[2], &cfg, &grid).unwrap());
        assert_eq!(counts.iter().sum::<usize>(), 3);
        assert_eq!(counts[0], 2);
        assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 3);
        let e = relabel_into(&log, 7, &records, &cfg, &speed_grid(3), |_| {}).unwrap_err();
        assert!(e.to_string().contains("another output folder"), "{e}");
    }
}
