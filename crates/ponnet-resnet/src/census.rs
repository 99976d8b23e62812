//! Where a module's BatchNorms are, found by Burn's own walk of the module tree
//! ([`ModuleVisitor`]) rather than by a hand-written list: what the one hand-written walk
//! left (`ResNet::norms_mut`, behind the depth stream's statistics) and folding are checked
//! against, so a layer added to a network cannot be skipped by them unnoticed.

use burn::module::{Module, ModuleVisitor};

/// Collects the path of every [`crate::BatchNorm`] (one per `gamma` it owns).
#[derive(Default)]
struct BatchNormPaths {
    path: Vec<String>,
    found: Vec<String>,
}

impl ModuleVisitor for BatchNormPaths {
    fn enter_module(&mut self, name: &str, container_type: &str) {
        if container_type == "Struct:BatchNorm" && name == "gamma" {
            self.found.push(self.path.join("."));
        }
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
}

/// The module path of every BatchNorm in `module`, in visiting order (enum variants
/// included, e.g. `layer1.0.Basic.bn1`).
pub fn batch_norm_paths<M: Module>(module: &M) -> Vec<String> {
    let mut v = BatchNormPaths::default();
    module.visit(&mut v);
    v.found
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ResNetConfig;
    use burn::tensor::Device;

    #[test]
    fn every_batch_norm_of_a_resnet_is_found_and_the_hand_walk_reaches_them_all() {
        for config in [ResNetConfig::resnet18(), ResNetConfig::resnet50()] {
            let mut net = config.init(&Device::flex());
            let paths = batch_norm_paths(&net);
            assert!(paths.contains(&"bn1".to_string()), "{paths:?}");
            assert!(
                paths.iter().any(|p| p.ends_with("downsample.bn")),
                "{paths:?}"
            );
            assert_eq!(net.batch_norms_mut().len(), paths.len());
            let folded = net.fold_batch_norm();
            assert_eq!(
                batch_norm_paths(&folded),
                Vec::<String>::new(),
                "every BatchNorm of a ResNet follows a convolution"
            );
        }
    }
}
