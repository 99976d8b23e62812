//! Per-stream running statistics for a backbone shared by two input streams.
//!
//! PonNet's RGB and depth streams share one backbone, and in training each stream's
//! BatchNorms normalise with that stream's own batch statistics. One running average per
//! BatchNorm would alternate between the two streams' batches, so evaluation would normalise
//! both streams with a blend that neither saw in training (on the simulated benchmark that
//! turned a model with 0.83 validation accuracy in training mode into a constant classifier
//! in evaluation). Here each BatchNorm of the shared backbone gets a second pair of running
//! statistics for the depth stream; the learnable weights (and so the parameter count) stay
//! shared.

use burn::module::RunningState;

use crate::batch_norm::BatchNorm;
use crate::block::ResidualBlock;
use crate::norm::Norm;
use crate::resnet::ResNet;

impl<N: Norm> ResNet<N> {
    /// Every normalisation layer of the network (stem, blocks, shortcuts).
    pub fn norms_mut(&mut self) -> Vec<&mut N> {
        let ResNet {
            bn1,
            layer1,
            layer2,
            layer3,
            layer4,
            ..
        } = self;
        let mut out = vec![bn1];
        for block in [layer1, layer2, layer3, layer4].into_iter().flatten() {
            match block {
                ResidualBlock::Basic(b) => {
                    out.extend([&mut b.bn1, &mut b.bn2]);
                    out.extend(b.downsample.as_mut().map(|d| &mut d.bn));
                }
                ResidualBlock::Bottleneck(b) => {
                    out.extend([&mut b.bn1, &mut b.bn2, &mut b.bn3]);
                    out.extend(b.downsample.as_mut().map(|d| &mut d.bn));
                }
            }
        }
        out
    }

    /// Whether the BatchNorms keep depth-stream statistics.
    pub fn has_depth_statistics(&self) -> bool {
        self.bn1.has_depth_statistics()
    }

    /// The network as the depth stream sees it: the same weights (one set of parameters:
    /// gradients of both streams meet in them) and the depth statistics as its running ones,
    /// shared with this network, so that training-mode updates through the view land in
    /// this network's depth statistics. Without depth statistics, a plain clone.
    pub fn depth_view(&self) -> Self {
        let mut view = self.clone();
        for norm in view.norms_mut() {
            norm.use_depth_statistics();
        }
        view
    }
}

impl ResNet {
    /// Every BatchNorm of the network (stem, blocks, shortcuts).
    pub fn batch_norms_mut(&mut self) -> Vec<&mut BatchNorm> {
        self.norms_mut()
    }

    /// The network with depth-stream running statistics in every BatchNorm, each a copy of
    /// its current (RGB) ones.
    pub fn with_depth_statistics(mut self) -> Self {
        self.copy_statistics_to_depth();
        self
    }

    fn copy_statistics_to_depth(&mut self) {
        for bn in self.batch_norms_mut() {
            bn.running_mean_depth = Some(RunningState::new(bn.running_mean.value_sync()));
            bn.running_var_depth = Some(RunningState::new(bn.running_var.value_sync()));
        }
    }

    /// The network without depth-stream statistics (one set, as torchvision's).
    pub fn without_depth_statistics(mut self) -> Self {
        self.drop_depth_statistics();
        self
    }

    fn drop_depth_statistics(&mut self) {
        for bn in self.batch_norms_mut() {
            bn.running_mean_depth = None;
            bn.running_var_depth = None;
        }
    }

    /// Runs `load` on `owner` with the depth statistics of its network (`net`) removed,
    /// then gives them back as copies of the loaded ones: how a file with one set of
    /// statistics (torchvision's, the PyTorch reference's) loads into a network with two.
    pub fn load_one_set<T, E>(
        mut owner: T,
        net: impl Fn(&mut T) -> &mut ResNet,
        load: impl FnOnce(T) -> Result<T, E>,
    ) -> Result<T, E> {
        let depth = net(&mut owner).has_depth_statistics();
        net(&mut owner).drop_depth_statistics();
        let mut owner = load(owner)?;
        if depth {
            net(&mut owner).copy_statistics_to_depth();
        }
        Ok(owner)
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Module;
    use burn::tensor::{Device, Distribution, Tensor};

    use crate::resnet::ResNetConfig;

    fn sum(bn: &crate::BatchNorm, depth: bool) -> f32 {
        let s = match depth {
            false => &bn.running_mean,
            true => bn.running_mean_depth.as_ref().expect("depth statistics"),
        };
        s.value_sync().sum().into_scalar()
    }

    #[test]
    fn training_through_the_depth_view_updates_only_the_depth_statistics() {
        let device = Device::flex().autodiff();
        let model = ResNetConfig::resnet18()
            .with_num_classes(None)
            .init(&device)
            .with_depth_statistics();
        let (rgb0, depth0) = (sum(&model.bn1, false), sum(&model.bn1, true));
        let x = Tensor::<4>::random([2, 3, 32, 32], Distribution::Normal(3.0, 1.0), &device);
        let _ = model.depth_view().forward_pre(x.clone());
        assert_eq!(sum(&model.bn1, false), rgb0, "the RGB statistics moved");
        assert_ne!(
            sum(&model.bn1, true),
            depth0,
            "the depth statistics did not move"
        );
        let depth1 = sum(&model.bn1, true);
        let _ = model.forward_pre(x.mul_scalar(-1.0));
        assert_ne!(sum(&model.bn1, false), rgb0);
        assert_eq!(sum(&model.bn1, true), depth1);

        // Evaluation: each stream normalises with its own statistics.
        let eval = model.valid();
        let x = Tensor::<4>::random(
            [1, 3, 32, 32],
            Distribution::Normal(0.0, 1.0),
            &Device::flex(),
        );
        let a: Tensor<2> = eval.forward_features(x.clone());
        let b: Tensor<2> = eval.depth_view().forward_features(x);
        let diff: f32 = (a - b).abs().max().into_scalar();
        assert!(diff > 0.0, "both streams normalised alike");
    }

    #[test]
    fn depth_statistics_start_as_copies_and_can_be_removed() {
        let device = Device::flex();
        let model = ResNetConfig::resnet18()
            .init(&device)
            .with_depth_statistics();
        assert!(model.has_depth_statistics());
        assert_eq!(sum(&model.bn1, false), sum(&model.bn1, true));
        assert!(!model.without_depth_statistics().has_depth_statistics());
    }
}
