//! Burn's walks over the model for every preset: every BatchNorm's running statistics are
//! reached by the re-estimation's walk (`ponnet_resnet::running_statistics`), and folding
//! for inference leaves only the BatchNorms that follow no convolution.

use burn::tensor::Device;
use ponnet_model::Preset;
use ponnet_resnet::{batch_norm_paths, running_statistics};

#[test]
fn every_preset_walks_reach_every_batch_norm_and_folding_leaves_only_the_unfoldable() {
    let device = Device::flex();
    for preset in Preset::all() {
        let model = preset.config().with_input_size(32).init(&device);
        let paths = batch_norm_paths(&model);
        assert!(!paths.is_empty(), "{preset:?}");
        let stats = running_statistics(&model);
        for path in &paths {
            for stat in ["running_mean", "running_var"] {
                let key = format!("{path}.{stat}");
                assert!(stats.contains_key(&key), "{preset:?}: {key} not reached");
            }
        }
        // A shared backbone's BatchNorms also keep the depth stream's pair.
        let depth = stats.keys().filter(|k| k.ends_with("_depth")).count();
        assert_eq!(stats.len(), 2 * paths.len() + depth, "{preset:?}");
        assert!(depth % 2 == 0, "{preset:?}");
        let unfolded = model.into_inference().unfolded_batch_norms();
        let unfoldable = |p: &String| {
            p.contains("att_")
                && (p.ends_with(".bn_att") || p.contains(".blocks.") && p.ends_with(".bn1"))
        };
        assert!(unfolded.iter().all(unfoldable), "{preset:?}: {unfolded:?}");
        let branches = paths.iter().filter(|p| p.ends_with(".bn_att")).count();
        assert_eq!(unfolded.len(), 4 * branches, "{preset:?}: {unfolded:?}");
    }
}
