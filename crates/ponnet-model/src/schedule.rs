//! How a two-stream model runs its RGB and depth calls: one after the other, as one batch,
//! or side by side on the CPU's threads.

use burn::tensor::Device;

/// The order of the two streams' calls in [`TwoStreams`](crate::TwoStreams)'s forward pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum StreamSchedule {
    /// `rgb(a)`, then `depth(b)`: training and BatchNorm re-estimation, where each stream's
    /// BatchNorm sees its own batch and writes the graph and the statistics in one order.
    Sequential,
    /// One call `rgb([a; b])` split back into its halves: one backbone with one set of
    /// running statistics in evaluation, off the CPU kernels (wgpu, NdArray).
    Batched,
    /// Each stream start to end at once, on two threads of the pool (`rayon::join`):
    /// evaluation on Flex's kernels, where one frame's convolutions are too small to keep
    /// the cores busy and each parallel region costs its threads' wake-ups.
    Concurrent,
}

impl StreamSchedule {
    /// The schedule on `device`: `batch_statistics` when the BatchNorms use (and may store)
    /// batch statistics, `one_backbone` when a single set of weights and running statistics
    /// serves both streams.
    pub(crate) fn choose(device: &Device, batch_statistics: bool, one_backbone: bool) -> Self {
        if batch_statistics || device.is_autodiff() {
            Self::Sequential
        } else if ponnet_ops::runs_extension(device) {
            Self::Concurrent
        } else if one_backbone {
            Self::Batched
        } else {
            Self::Sequential
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluation_on_flex_runs_the_streams_concurrently_and_training_in_order() {
        let flex = Device::flex();
        use StreamSchedule::*;
        assert_eq!(StreamSchedule::choose(&flex, false, true), Concurrent);
        assert_eq!(StreamSchedule::choose(&flex, false, false), Concurrent);
        assert_eq!(StreamSchedule::choose(&flex, true, true), Sequential);
        assert_eq!(
            StreamSchedule::choose(&flex.clone().autodiff(), false, true),
            Sequential
        );
        // Off the extension (Burn's own ops: the reference path, wgpu), one batch where one
        // set of weights and statistics serves both streams.
        ponnet_ops::with_burn_ops(|| {
            assert_eq!(StreamSchedule::choose(&flex, false, true), Batched);
            assert_eq!(StreamSchedule::choose(&flex, false, false), Sequential);
        });
    }
}
