//! Weights in PyTorch naming (torchvision `state_dict` keys, Linear `[out, in]`), read from
//! safetensors or `.pth` and written to safetensors.
//!
//! Loading is strict: every key of the file must land on a parameter of the same shape and
//! every parameter must be found, or the error lists the offending keys in PyTorch names.
//! Keys matched by [`LoadOptions::ignore`] are the explicit opt-in to partial loading: they
//! keep their initial value. `.pth` files are read by burn-store's `pytorch-reader`, a pickle
//! interpreter that only rebuilds tensors and `OrderedDict`s and never imports or executes
//! Python code (any other callable stays an opaque value).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::{
    BurnToPyTorchAdapter, ModuleSnapshot, ModuleStore, PyTorchToBurnAdapter, PytorchStore,
    SafetensorsStore, bridge, burn_pack::Tensor as PackTensor,
};
use burn::tensor::TensorData;
use regex::Regex;

/// An error reading, matching or writing PyTorch-named weights. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be opened or parsed.
    #[error("cannot read weights from {path}: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The file's keys do not fit the model.
    #[error("weights in {path} do not fit the model:{}", mismatch_report(.missing, .unexpected, .mis_shaped))]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// Parameters of the model with no key in the file (PyTorch names).
        missing: Vec<String>,
        /// Keys of the file that are not parameters of the model.
        unexpected: Vec<String>,
        /// `key: expected [..], found [..]`.
        mis_shaped: Vec<String>,
    },
    /// A float tensor holds NaN or infinite values (a diverged or corrupted model would
    /// predict garbage with confidence).
    #[error("weights in {path}: tensor '{key}' has {count} NaN or infinite values")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The tensor's key (PyTorch name).
        key: String,
        /// How many values.
        count: usize,
    },
    /// The file could not be written.
    #[error("cannot write weights to {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

fn mismatch_report(missing: &[String], unexpected: &[String], mis_shaped: &[String]) -> String {
    let mut out = String::new();
    for (title, list) in [
        ("missing keys", missing),
        ("unexpected keys", unexpected),
        ("mis-shaped keys", mis_shaped),
    ] {
        if !list.is_empty() {
            out.push_str(&format!(
                "\n  {title} ({}): {}",
                list.len(),
                list.join(", ")
            ));
        }
    }
    out
}

/// Renaming between PyTorch keys and Burn module paths (both without the `weight`/`gamma`
/// parameter renaming, which burn-store's adapters do for BatchNorm and Linear).
#[derive(Debug, Clone, Default)]
pub struct KeyMap {
    to_burn: Vec<(Regex, String)>,
    to_torch: Vec<(Regex, String)>,
}

impl KeyMap {
    /// Adds a rule in both directions: `torch` and `burn` are literal path fragments
    /// (e.g. `downsample.0.` ↔ `downsample.conv.`), matched anywhere in the key.
    pub fn rename(mut self, torch: &str, burn: &str) -> Self {
        let lit = |s: &str| Regex::new(&regex::escape(s)).expect("escaped literal is a regex");
        self.to_burn.push((lit(torch), burn.replace('$', "$$")));
        self.to_torch.push((lit(burn), torch.replace('$', "$$")));
        self
    }

    /// Adds a rule in both directions from two regexes with replacement templates
    /// (`$1` … refer to capture groups); an invalid regex is an error.
    pub fn try_rename_regex(
        mut self,
        torch: &str,
        to_burn: &str,
        burn: &str,
        to_torch: &str,
    ) -> Result<Self, regex::Error> {
        self.to_burn.push((Regex::new(torch)?, to_burn.into()));
        self.to_torch.push((Regex::new(burn)?, to_torch.into()));
        Ok(self)
    }

    /// [`KeyMap::try_rename_regex`] for the program's own constant patterns.
    ///
    /// # Panics
    /// On an invalid regex: use [`KeyMap::try_rename_regex`] for patterns from users.
    pub fn rename_regex(self, torch: &str, to_burn: &str, burn: &str, to_torch: &str) -> Self {
        self.try_rename_regex(torch, to_burn, burn, to_torch)
            .expect("a constant, valid regex")
    }

    /// PyTorch key → Burn path.
    pub fn to_burn(&self, key: &str) -> String {
        apply_rules(self.to_burn.iter(), key)
    }

    /// Burn path → PyTorch key (the rules undone in reverse order).
    pub fn to_torch(&self, path: &str) -> String {
        apply_rules(self.to_torch.iter().rev(), path)
    }

    /// This map's rules followed by `other`'s.
    pub fn extend(mut self, other: KeyMap) -> Self {
        self.to_burn.extend(other.to_burn);
        self.to_torch.extend(other.to_torch);
        self
    }
}

fn apply_rules<'a>(rules: impl Iterator<Item = &'a (Regex, String)>, key: &str) -> String {
    rules.fold(key.to_string(), |k, (re, rep)| {
        re.replace_all(&k, rep.as_str()).into_owned()
    })
}

/// How strictly a checkpoint must fit the model.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// PyTorch keys (regexes) allowed to be missing, unexpected or mis-shaped; such
    /// parameters keep their current value. Empty = strict.
    pub ignore: Vec<Regex>,
}

impl LoadOptions {
    /// Strict loading: the file and the model must match key for key and shape for shape.
    pub fn strict() -> Self {
        Self::default()
    }

    /// Also tolerate the keys matching `pattern` (a regex over PyTorch keys); an invalid
    /// regex is an error.
    pub fn ignoring(mut self, pattern: &str) -> Result<Self, regex::Error> {
        self.ignore.push(Regex::new(pattern)?);
        Ok(self)
    }

    fn ignores(&self, key: &str) -> bool {
        self.ignore.iter().any(|r| r.is_match(key))
    }
}

/// `num_batches_tracked` buffers: in PyTorch checkpoints, meaningless for inference.
fn is_bookkeeping(key: &str) -> bool {
    key.ends_with("num_batches_tracked")
}

/// Reads every tensor of a safetensors or `.pth`/`.pt` file, keyed by its PyTorch name.
pub fn read_tensors(path: &Path) -> Result<BTreeMap<String, PackTensor>, WeightsError> {
    let read_err = |message: String| WeightsError::Read {
        path: path.to_path_buf(),
        message,
    };
    if !path.is_file() {
        return Err(read_err("no such file".into()));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "safetensors" => SafetensorsStore::from_file(path)
            .get_all_tensors()
            .cloned()
            .map_err(|e| read_err(e.to_string())),
        "pth" | "pt" | "bin" => PytorchStore::from_file(path)
            .get_all_tensors()
            .cloned()
            .map_err(|e| read_err(e.to_string())),
        other => Err(read_err(format!(
            "unknown extension '.{other}' (expected .safetensors, .pth or .pt)"
        ))),
    }
}

/// The model's parameters and buffers in PyTorch names and layout: key → shape.
pub fn torch_shapes<M: Module>(module: &M, map: &KeyMap) -> BTreeMap<String, Vec<usize>> {
    collect_torch(module, map)
        .into_iter()
        .map(|(k, t)| (k, t.shape.to_vec()))
        .collect()
}

fn collect_torch<M: Module>(module: &M, map: &KeyMap) -> Vec<(String, PackTensor)> {
    module
        .collect(None, Some(Box::new(BurnToPyTorchAdapter)), true)
        .into_iter()
        .map(|t| (map.to_torch(&t.name), t))
        .collect()
}

/// Applies PyTorch-named tensors to `module`, strictly unless `options` ignores some keys;
/// a float tensor with a NaN or infinite value is refused. `source` names the file in
/// error messages.
pub fn apply_tensors<M: Module>(
    mut module: M,
    tensors: BTreeMap<String, PackTensor>,
    map: &KeyMap,
    options: &LoadOptions,
    source: &Path,
) -> Result<M, WeightsError> {
    let expected = torch_shapes(&module, map);
    let mut missing = Vec::new();
    let mut mis_shaped = Vec::new();
    for (key, shape) in &expected {
        match tensors.get(key) {
            None if !options.ignores(key) => missing.push(key.clone()),
            Some(t) if t.shape.as_slice() != shape.as_slice() && !options.ignores(key) => {
                mis_shaped.push(format!(
                    "{key}: expected {shape:?}, found {:?}",
                    t.shape.as_slice()
                ))
            }
            _ => {}
        }
    }
    let unexpected: Vec<String> = tensors
        .keys()
        .filter(|k| !expected.contains_key(*k) && !is_bookkeeping(k) && !options.ignores(k))
        .cloned()
        .collect();
    if !(missing.is_empty() && unexpected.is_empty() && mis_shaped.is_empty()) {
        return Err(WeightsError::Mismatch {
            path: source.to_path_buf(),
            missing,
            unexpected,
            mis_shaped,
        });
    }
    // Every float tensor the model takes must be finite, whatever the file's source.
    for (key, t) in tensors
        .iter()
        .filter(|(k, t)| expected.contains_key(*k) && t.dtype.is_float())
    {
        let data = bridge::to_data(t).map_err(|e| WeightsError::Read {
            path: source.to_path_buf(),
            message: format!("{key}: {e}"),
        })?;
        let count = data.iter::<f64>().filter(|v| !v.is_finite()).count();
        if count > 0 {
            return Err(WeightsError::NonFinite {
                path: source.to_path_buf(),
                key: key.clone(),
                count,
            });
        }
    }
    let to_apply: Vec<PackTensor> = tensors
        .into_iter()
        .filter(|(k, t)| {
            expected
                .get(k)
                .is_some_and(|s| t.shape.as_slice() == s.as_slice())
        })
        .map(|(k, mut t)| {
            t.name = map.to_burn(&k);
            t
        })
        .collect();
    let n = to_apply.len();
    let result = module.apply(to_apply, None, Some(Box::new(PyTorchToBurnAdapter)), true);
    if !result.errors.is_empty() || result.applied.len() != n {
        return Err(WeightsError::Read {
            path: source.to_path_buf(),
            message: format!(
                "{} of {n} tensors applied; errors: {}; not matched: {}",
                result.applied.len(),
                result
                    .errors
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; "),
                result.unused.join(", ")
            ),
        });
    }
    Ok(module)
}

/// Reads `path` and applies it to `module` (see [`apply_tensors`]).
pub fn load_file<M: Module>(
    module: M,
    path: &Path,
    map: &KeyMap,
    options: &LoadOptions,
) -> Result<M, WeightsError> {
    let tensors = read_tensors(path)?;
    apply_tensors(module, tensors, map, options, path)
}

/// Writes `module` as a PyTorch-named safetensors file, with an int64 `num_batches_tracked`
/// (0) beside every BatchNorm as torchvision writes them. The write is atomic (temporary
/// file + rename), so a crash never leaves a half-written checkpoint.
pub fn save_file<M: Module>(module: &M, path: &Path, map: &KeyMap) -> Result<(), WeightsError> {
    save_file_with_metadata(module, path, map, HashMap::new())
}

/// [`save_file`] with extra string metadata in the safetensors header.
pub fn save_file_with_metadata<M: Module>(
    module: &M,
    path: &Path,
    map: &KeyMap,
    mut metadata: HashMap<String, String>,
) -> Result<(), WeightsError> {
    let write_err = |message: String| WeightsError::Write {
        path: path.to_path_buf(),
        message,
    };
    let mut named: Vec<(String, Vec<usize>, safetensors::Dtype, Vec<u8>)> = Vec::new();
    for (key, t) in collect_torch(module, map) {
        let data: TensorData = bridge::into_data(t).map_err(|e| write_err(e.to_string()))?;
        let shape = data.shape().to_vec();
        let values: Vec<f32> = data
            .convert::<f32>()
            .try_into_vec()
            .map_err(|e| write_err(format!("{e:?}")))?;
        if let Some(prefix) = key.strip_suffix("running_mean") {
            named.push((
                format!("{prefix}num_batches_tracked"),
                vec![],
                safetensors::Dtype::I64,
                0i64.to_le_bytes().to_vec(),
            ));
        }
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        named.push((key, shape, safetensors::Dtype::F32, bytes));
    }
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = named
        .iter()
        .map(|(k, s, d, b)| {
            safetensors::tensor::TensorView::new(*d, s.clone(), b)
                .map(|v| (k.clone(), v))
                .map_err(|e| write_err(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    metadata.insert("format".to_string(), "pt".to_string());
    ponnet_fs::write_atomic(
        path,
        |tmp| {
            safetensors::serialize_to_file(views, Some(metadata), tmp)
                .map_err(|e| write_err(e.to_string()))
        },
        |p, e| WeightsError::Write {
            path: p.to_path_buf(),
            message: e.to_string(),
        },
    )
}

/// Trainable parameters of a module: every float tensor except BatchNorm running statistics
/// (what PyTorch counts with `p.requires_grad`).
pub fn trainable_param_count<M: Module>(module: &M) -> usize {
    module
        .collect(None, None, true)
        .iter()
        .filter(|t| {
            ![
                "running_mean",
                "running_var",
                "running_mean_depth",
                "running_var_depth",
            ]
            .iter()
            .any(|s| t.name.ends_with(s))
        })
        .map(|t| t.shape.num_elements())
        .sum()
}
