//! What the simulator knows of a placing and a camera cannot label (beyond the paper): per-type
//! peak contact speeds, whether the swept path hits an obstacle, the most-displaced obstacle's
//! travel and the phase of the first damaging collision. Auxiliary heads learn them in
//! training; a model's inputs at test time are unchanged.

use crate::format::SampleRecord;

/// The phase of the motion in which the first damaging collision happened, as the simulator
/// writes it to a sample's `dc_phase` (`null`: none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DcPhase {
    /// No damaging collision.
    None,
    /// The arm extends over the destination.
    Extend,
    /// The hand lowers the target.
    Lower,
    /// The hand holds still after the release.
    Release,
    /// The hand lifts and the arm retracts.
    Retract,
    /// Everything comes to rest.
    Rest,
}

impl DcPhase {
    /// Every value, in class order (the auxiliary head's logits).
    pub const ALL: [DcPhase; 6] = [
        DcPhase::None,
        DcPhase::Extend,
        DcPhase::Lower,
        DcPhase::Release,
        DcPhase::Retract,
        DcPhase::Rest,
    ];

    /// Its class index in [`DcPhase::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The value of a `dc_phase` extra (`None` for a word the simulator does not write).
    pub fn from_extra(v: &serde_json::Value) -> Option<Self> {
        Some(match v {
            serde_json::Value::Null => DcPhase::None,
            serde_json::Value::String(s) => match s.as_str() {
                "extend" => DcPhase::Extend,
                "lower" => DcPhase::Lower,
                "release" => DcPhase::Release,
                "retract" => DcPhase::Retract,
                "rest" => DcPhase::Rest,
                _ => return None,
            },
            _ => return None,
        })
    }
}

/// A simulated sample's privileged labels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Privileged {
    /// Peak relative contact speed per collision type, m/s, in
    /// [`crate::CollisionType::ALL`] order.
    pub peak_speeds: [f32; 4],
    /// The arm, hand and target moved along the reference path meet a settled obstacle.
    pub swept_path_hit: bool,
    /// How far the most-displaced obstacle travelled, m.
    pub max_displacement: f32,
    /// The phase of the first damaging collision.
    pub dc_phase: DcPhase,
}

/// The largest speed (m/s) and travel (m) taken as a privileged label: beyond them a record
/// is taken as broken, not as a fast collision.
pub const MAX_PRIVILEGED: f32 = 100.0;

impl SampleRecord {
    /// The privileged labels in the record's extras, when it has all of them with values in
    /// range (finite, ≥ 0, ≤ [`MAX_PRIVILEGED`]); `None` for a record not made by the
    /// simulator, or one with an extra missing or out of range.
    pub fn privileged(&self) -> Option<Privileged> {
        let x = &self.extras;
        let in_range = |v: &serde_json::Value| {
            let v = v.as_f64()? as f32;
            (v.is_finite() && (0.0..=MAX_PRIVILEGED).contains(&v)).then_some(v)
        };
        let speeds = x.get("max_speed")?.as_object()?;
        let mut peak_speeds = [0f32; 4];
        for (slot, t) in peak_speeds.iter_mut().zip(crate::CollisionType::ALL) {
            *slot = in_range(speeds.get(t.name())?)?;
        }
        Some(Privileged {
            peak_speeds,
            swept_path_hit: x.get("swept_path_hit")?.as_bool()?,
            max_displacement: in_range(x.get("max_displacement")?)?,
            dc_phase: DcPhase::from_extra(x.get("dc_phase")?)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn privileged_labels_are_read_from_the_simulators_extras_or_not_at_all() {
        let line = json!({
            "id": "a", "rgb": "a.png", "depth": "a_d.png", "depth_encoding": "png16",
            "intrinsics": {"fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0},
            "camera_height": 1.0, "target": {"w": 0.1, "h": 0.1, "l": 0.1},
            "roi": {"x": 0, "y": 0, "w": 1, "h": 1}, "labels": {"any": 1},
            "extras": {
                "max_speed": {"AO": 0.25, "TO": 0.0, "OO": 0.5, "OD": 0.125},
                "swept_path_hit": true, "max_displacement": 0.03, "dc_phase": "lower"
            }
        });
        let mut r: SampleRecord = serde_json::from_value(line).unwrap();
        let p = r.privileged().expect("every extra is there");
        assert_eq!(p.peak_speeds, [0.25, 0.0, 0.5, 0.125]);
        assert!(p.swept_path_hit);
        assert_eq!(p.max_displacement, 0.03);
        assert_eq!(p.dc_phase, DcPhase::Lower);
        r.extras.insert("dc_phase".into(), json!(null));
        assert_eq!(r.privileged().unwrap().dc_phase, DcPhase::None);
        for (key, bad) in [
            ("dc_phase", json!("sideways")),
            ("max_displacement", json!(-1.0)),
            ("max_displacement", json!(1e9)),
            ("swept_path_hit", json!(1)),
            ("max_speed", json!({"AO": 0.1})),
        ] {
            let mut broken = r.clone();
            broken.extras.insert(key.into(), bad.clone());
            assert_eq!(broken.privileged(), None, "{key}: {bad}");
        }
        r.extras.clear();
        assert_eq!(r.privileged(), None, "not a simulated record");
    }
}
