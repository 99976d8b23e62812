//! The checkpoint layout of every preset, pinned: the reference names and shapes of every
//! tensor a checkpoint holds, as the code that wrote the existing checkpoints (commit
//! 993d176) laid them out (`tests/data/reference-layout.json`). A change of the model's
//! types that renames, drops or reshapes a tensor breaks every checkpoint in the field, so
//! it fails here first. `PONNET_BLESS=1` rewrites the file (only for a deliberate change
//! of the format).

use std::collections::BTreeMap;
use std::path::Path;

use burn::tensor::Device;
use ponnet_model::{Preset, reference_key_map};
use ponnet_resnet::torch_io::torch_shapes;

type Layout = BTreeMap<String, BTreeMap<String, Vec<usize>>>;

fn layouts() -> Layout {
    let device = Device::flex();
    Preset::all()
        .map(|p| {
            let config = p.config();
            let model = config.init(&device);
            (
                p.name().to_string(),
                torch_shapes(&model, &reference_key_map(&config)),
            )
        })
        .collect()
}

/// One tensor per line, so that a change of the format reads as a diff.
fn to_json(layout: &Layout) -> String {
    let presets: Vec<String> = layout
        .iter()
        .map(|(preset, keys)| {
            let lines: Vec<String> = keys
                .iter()
                .map(|(k, s)| format!("    {k:?}: {}", serde_json::to_string(s).unwrap()))
                .collect();
            format!("  {preset:?}: {{\n{}\n  }}", lines.join(",\n"))
        })
        .collect();
    format!("{{\n{}\n}}\n", presets.join(",\n"))
}

#[test]
fn every_preset_keeps_the_checkpoint_layout() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/reference-layout.json");
    let now = layouts();
    if std::env::var_os("PONNET_BLESS").is_some() {
        std::fs::write(&path, to_json(&now)).unwrap();
    }
    let pinned: Layout = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(
        pinned.len(),
        Preset::all().count(),
        "a preset is missing from the file"
    );
    for (preset, keys) in &pinned {
        let have = &now[preset];
        let missing: Vec<_> = keys.keys().filter(|k| !have.contains_key(*k)).collect();
        let extra: Vec<_> = have.keys().filter(|k| !keys.contains_key(*k)).collect();
        let reshaped: Vec<_> = keys
            .iter()
            .filter(|(k, s)| have.get(*k).is_some_and(|h| h != *s))
            .collect();
        assert!(
            missing.is_empty() && extra.is_empty() && reshaped.is_empty(),
            "{preset}: missing {missing:?}, new {extra:?}, reshaped {reshaped:?}"
        );
    }
}
