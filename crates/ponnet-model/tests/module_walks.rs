//! The hand-written walks over the model (every BatchNorm for recalibration and per-stream
//! statistics, folding for inference) against Burn's own walk of the module tree, for
//! every preset: a layer added to a variant cannot be skipped by them unnoticed.

use burn::tensor::Device;
use ponnet_model::Preset;
use ponnet_resnet::batch_norm_paths;

#[test]
fn every_preset_walks_reach_every_batch_norm_and_folding_leaves_only_the_unfoldable() {
    let device = Device::flex();
    for preset in Preset::all() {
        let mut model = preset.config().with_input_size(32).init(&device);
        let paths = batch_norm_paths(&model);
        assert!(!paths.is_empty(), "{preset:?}");
        let walked = model.batch_norms_mut();
        assert_eq!(
            walked.len(),
            paths.len(),
            "{preset:?}: batch_norms_mut misses some"
        );
        // Each one once: the walk's layers are distinct (by the ids of their γ).
        let mut ids: Vec<_> = walked.iter().map(|bn| bn.gamma.id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(
            ids.len(),
            paths.len(),
            "{preset:?}: a BatchNorm walked twice"
        );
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
