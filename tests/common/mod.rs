//! Shared helpers of the integration tests: fixture access and tolerance checks.
#![allow(dead_code)]

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use burn::module::{Module, ModuleVisitor, Param};
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot};
use burn::tensor::Gradients;
use burn::tensor::{Device, Int, Tensor, TensorData};
use ponnet_resnet::KeyMap;

/// `../shared/fixtures` beside the checkout (override with `PONNET_FIXTURES`).
pub fn fixtures_dir() -> PathBuf {
    std::env::var_os("PONNET_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures"))
}

pub fn fixture_path(name: &str) -> PathBuf {
    let p = fixtures_dir().join(name);
    assert!(
        p.is_file(),
        "fixture {} not found (set PONNET_FIXTURES)",
        p.display()
    );
    p
}

/// The CPU devices every parity test runs on.
pub fn cpu_devices() -> Vec<(&'static str, Device)> {
    #[allow(deprecated)] // NdArray is deprecated in Burn 0.22, but the design card asks for it.
    let ndarray = Device::ndarray();
    vec![("flex", Device::flex()), ("ndarray", ndarray)]
}

/// The wgpu device for the test `test`, or `None` with a `SKIPPED` line in the test output
/// when the machine has no adapter (`PONNET_REQUIRE_WGPU=1` makes that a failure).
pub fn wgpu_device(test: &str) -> Option<ponnet::device::OpenDevice> {
    ponnet::device::testing::wgpu_or_skip(test)
}

/// A line in the test output even when the harness captures it.
pub fn notice(line: &str) {
    ponnet::device::testing::notice(line);
}

/// One fixture tensor: its shape, and its values as f32 or as i64 (the other one empty).
type HostTensor = (Vec<usize>, Vec<f32>, Vec<i64>);

/// The tensors of one fixture file, as f32 / i64 host data.
pub struct Fixture {
    tensors: HashMap<String, HostTensor>,
}

impl Fixture {
    pub fn open(name: &str) -> Self {
        Self::open_path(&fixture_path(name))
    }

    pub fn open_path(path: &std::path::Path) -> Self {
        let bytes = std::fs::read(path).expect("read safetensors file");
        let st = safetensors::SafeTensors::deserialize(&bytes).expect("fixture is safetensors");
        let mut tensors = HashMap::new();
        for (key, view) in st.tensors() {
            let shape = view.shape().to_vec();
            let (f, i) = match view.dtype() {
                safetensors::Dtype::F32 => (
                    view.data()
                        .chunks_exact(4)
                        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                        .collect(),
                    vec![],
                ),
                safetensors::Dtype::I64 => (
                    vec![],
                    view.data()
                        .chunks_exact(8)
                        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
                        .collect(),
                ),
                other => panic!("fixture tensor {key}: unexpected dtype {other:?}"),
            };
            tensors.insert(key, (shape, f, i));
        }
        Self { tensors }
    }

    pub fn keys(&self) -> Vec<String> {
        let mut k: Vec<String> = self.tensors.keys().cloned().collect();
        k.sort();
        k
    }

    pub fn has(&self, key: &str) -> bool {
        self.tensors.contains_key(key)
    }

    pub fn ints(&self, key: &str) -> Vec<i64> {
        let (_, _, i) = self
            .tensors
            .get(key)
            .unwrap_or_else(|| panic!("fixture has no '{key}'"));
        i.clone()
    }

    pub fn f32(&self, key: &str) -> (Vec<usize>, Vec<f32>) {
        let (s, f, _) = self
            .tensors
            .get(key)
            .unwrap_or_else(|| panic!("fixture has no '{key}'"));
        (s.clone(), f.clone())
    }

    pub fn tensor<const D: usize>(&self, key: &str, device: &Device) -> Tensor<D> {
        let (shape, values) = self.f32(key);
        Tensor::from_data(TensorData::new(values, shape), device)
    }

    pub fn int(&self, key: &str, device: &Device) -> Tensor<1, Int> {
        let (shape, _, values) = self
            .tensors
            .get(key)
            .unwrap_or_else(|| panic!("no '{key}'"));
        Tensor::from_data(TensorData::new(values.clone(), shape.clone()), device)
    }
}

/// Checks `|got − want| ≤ atol + rtol·|want|` with `atol = atol_frac · max|want|` (the
/// fixture README's rule) and returns the max abs difference.
pub fn assert_close(label: &str, got: &[f32], want: &[f32], rtol: f32, atol_frac: f32) -> f32 {
    assert_eq!(
        got.len(),
        want.len(),
        "{label}: {} values, expected {}",
        got.len(),
        want.len()
    );
    let max_want = want.iter().fold(0f32, |m, v| m.max(v.abs()));
    let atol = atol_frac * max_want;
    let mut max_diff = 0f32;
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let d = (g - w).abs();
        assert!(g.is_finite(), "{label}[{i}] = {g}");
        assert!(
            d <= atol + rtol * w.abs(),
            "{label}[{i}]: got {g}, want {w} (diff {d:e}, atol {atol:e})"
        );
        max_diff = max_diff.max(d);
    }
    eprintln!(
        "{label}: max |diff| = {max_diff:.3e} (max |want| {max_want:.3}, limit ≥ {atol:.1e})"
    );
    max_diff
}

pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 data")
}

struct GradCollector<'a> {
    grads: &'a Gradients,
    out: HashMap<u64, (Vec<usize>, Vec<f32>)>,
}

impl ModuleVisitor for GradCollector<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            self.out
                .insert(param.id.val(), (g.dims().to_vec(), values(g)));
        }
    }
}

/// Every gradient of `module`, keyed by PyTorch name and in PyTorch layout.
pub fn grads_by_torch_name<M: Module>(
    module: &M,
    grads: &Gradients,
    map: &KeyMap,
) -> BTreeMap<String, (Vec<usize>, Vec<f32>)> {
    let mut collector = GradCollector {
        grads,
        out: HashMap::new(),
    };
    module.visit(&mut collector);
    let mut named = BTreeMap::new();
    for t in module.collect(None, Some(Box::new(BurnToPyTorchAdapter)), true) {
        let Some((shape, g)) = t.param_id.and_then(|id| collector.out.remove(&id)) else {
            continue;
        };
        let torch_shape = t.shape.to_vec();
        // Every 2-D parameter here is a Linear weight: Burn [in, out] → PyTorch [out, in],
        // square ones (fusion's 256×256) too, where the shapes alone cannot tell.
        let g = if shape.len() == 2 {
            assert_eq!(
                [shape[1], shape[0]],
                torch_shape[..],
                "{}: a 2-D parameter that is not a Linear weight",
                t.name
            );
            let (r, c) = (shape[0], shape[1]);
            (0..c)
                .flat_map(|j| (0..r).map(move |i| (i, j)))
                .map(|(i, j)| g[i * c + j])
                .collect()
        } else {
            g
        };
        named.insert(map.to_torch(&t.name), (torch_shape, g));
    }
    named
}
