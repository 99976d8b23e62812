//! Every BatchNorm's running statistics read, replaced and put into re-estimation mode
//! through Burn's own walks of the module tree ([`ModuleVisitor`], [`ModuleMapper`]), keyed
//! by module path: what the end-of-epoch re-estimation uses, so that a BatchNorm added
//! anywhere in a network is reached without a hand-written list of layers.

use std::collections::BTreeMap;

use burn::module::{Flag, Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;

/// Running statistics by module path, e.g. `layer1.0.Basic.bn1.running_mean` (and
/// `…running_mean_depth` for a shared backbone's depth stream).
pub type RunningStatistics = BTreeMap<String, Tensor<1>>;

/// A [`crate::BatchNorm`] field that holds a running statistic.
fn is_running(field: &str) -> bool {
    field.starts_with("running_")
}

/// The module path as the walk enters and leaves modules.
#[derive(Default)]
struct Path(Vec<String>);

impl Path {
    fn enter(&mut self, name: &str) {
        self.0.push(name.to_string());
    }
    fn exit(&mut self) {
        self.0.pop();
    }
    fn field(&self) -> &str {
        self.0.last().map_or("", String::as_str)
    }
    fn joined(&self) -> String {
        self.0.join(".")
    }
}

/// The `enter_module` / `exit_module` pair of a walk that keeps its module path in
/// `self.path`.
macro_rules! track_path {
    () => {
        fn enter_module(&mut self, name: &str, _container_type: &str) {
            self.path.enter(name);
        }
        fn exit_module(&mut self, _name: &str, _container_type: &str) {
            self.path.exit();
        }
    };
}

#[derive(Default)]
struct Reader {
    path: Path,
    found: RunningStatistics,
}

impl ModuleVisitor for Reader {
    track_path!();
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if is_running(self.path.field()) {
            let n = param.dims().iter().product::<usize>();
            self.found
                .insert(self.path.joined(), param.val().reshape([n]));
        }
    }
}

/// Every running statistic of `module`, by path, without autodiff. Read from
/// `module.valid()`, which first merges the updates a forward left pending (a
/// [`burn::module::RunningState`] applies an update lazily, at the next one).
pub fn running_statistics<M: Module>(module: &M) -> RunningStatistics {
    let mut reader = Reader::default();
    module.valid().visit(&mut reader);
    reader.found
}

struct Writer<'a> {
    path: Path,
    stats: &'a RunningStatistics,
    written: usize,
}

impl ModuleMapper for Writer<'_> {
    track_path!();
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if !is_running(self.path.field()) {
            return param;
        }
        let Some(new) = self.stats.get(&self.path.joined()) else {
            return param;
        };
        let dims = param.dims();
        let (id, old, _) = param.consume();
        let device = old.device();
        // Statistics measured without autodiff enter an autodiff model as constants.
        let new = if device.is_autodiff() {
            Tensor::from_inner(new.clone().inner())
        } else {
            new.clone()
        };
        self.written += 1;
        Param::initialized(id, new.to_device(&device).reshape(dims))
    }
}

/// `module` with the running statistics at the paths of `stats` replaced by them; also
/// returns how many were replaced (paths `module` does not have are left out). Burn's
/// mapper writes a [`burn::module::RunningState`] in place: clones of `module` share its
/// running statistics and see the new values too.
pub fn with_running_statistics<M: Module>(module: M, stats: &RunningStatistics) -> (M, usize) {
    let mut writer = Writer {
        path: Path::default(),
        stats,
        written: 0,
    };
    let module = module.map(&mut writer);
    (module, writer.written)
}

struct Estimation {
    path: Path,
    on: bool,
}

impl ModuleMapper for Estimation {
    track_path!();
    fn map_flag(&mut self, flag: Param<Flag>) -> Param<Flag> {
        if self.path.field() == "batch_statistics" {
            flag.with_value(self.on)
        } else {
            flag
        }
    }
}

/// `module` with every BatchNorm's re-estimation mode on or off: on, a forward on any
/// device normalises with the batch's statistics and stores them as the running ones.
pub fn with_statistics_estimation<M: Module>(module: M, on: bool) -> M {
    module.map(&mut Estimation {
        path: Path::default(),
        on,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ResNetConfig, batch_norm_paths};
    use burn::tensor::{Device, Distribution};

    #[test]
    fn every_running_statistic_is_read_and_replaced_and_estimation_stores_the_batch() {
        let device = Device::flex();
        let net = ResNetConfig::resnet18()
            .init(&device)
            .with_depth_statistics();
        let paths = batch_norm_paths(&net);
        let stats = running_statistics(&net);
        assert_eq!(
            stats.len(),
            4 * paths.len(),
            "mean, var, and the depth pair"
        );
        assert!(stats.contains_key("layer1.0.Basic.bn1.running_var_depth"));
        let moved: RunningStatistics = stats
            .iter()
            .map(|(k, v)| (k.clone(), v.clone().add_scalar(1.0)))
            .collect();
        let (net, written) = with_running_statistics(net, &moved);
        assert_eq!(written, stats.len());
        let back = running_statistics(&net);
        for (k, v) in &back {
            let d: f32 = (v.clone() - moved[k].clone()).abs().max().into_scalar();
            assert_eq!(d, 0.0, "{k}");
        }
        // Estimation on: one forward leaves the batch's mean as the stem's running mean.
        let x = Tensor::<4>::random([2, 3, 32, 32], Distribution::Default, &device);
        let mut on = with_statistics_estimation(net.clone(), true);
        assert!(on.bn1.batch_statistics.is_enabled());
        let _ = on.forward(x.clone());
        let stem = crate::conv_forward(&on.conv1, x, crate::Fused::none());
        let [b, c, h, w] = stem.dims();
        let want = stem
            .swap_dims(0, 1)
            .reshape([c, b * h * w])
            .mean_dim(1)
            .reshape([c]);
        let got = running_statistics(&on)["bn1.running_mean"].clone();
        let d: f32 = (got - want).abs().max().into_scalar();
        assert!(d < 1e-5, "the running mean is not the batch's: {d}");
        on = with_statistics_estimation(on, false);
        assert!(!on.bn1.batch_statistics.is_enabled());
    }
}
