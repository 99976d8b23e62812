//! Data-path throughput at 224²: decoding PNGs + normals + ROI + resize (parallel), and
//! the memory-mapped cache; plus simulator samples/s at 224² and 640×480.
//!
//! `cargo bench --bench data`

use burn::data::dataset::Dataset;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ponnet::data::{CachedDataset, PonNetBatcher, PonNetDataset, Split, build_cache};
use ponnet::sim::{SimConfig, generate, make_sample};

fn data_path(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let n = 96;
    generate(
        dir.path(),
        n,
        9,
        (0, 1),
        &SimConfig::default(),
        ponnet::sim::WriteMode::New,
        |_| {},
    )
    .expect("simulate");
    let files = PonNetDataset::open(dir.path(), Split::Train, 224, 0).expect("dataset");
    let idx: Vec<usize> = (0..files.len()).collect();
    let cache = dir.path().join("train.cache");
    build_cache(&files, 224, &cache, 32, 0, |_| {}).expect("cache");
    let cached = CachedDataset::open(&cache).expect("open cache");
    let device = burn::tensor::Device::flex();

    let mut g = c.benchmark_group("data_224");
    g.sample_size(10);
    g.throughput(Throughput::Elements(idx.len() as u64));
    g.bench_function("decode_preprocess_parallel", |b| {
        b.iter(|| {
            ponnet::data::load_samples(&files, &idx)
                .expect("valid")
                .iter()
                .map(|s| s.frame.size)
                .sum::<usize>()
        })
    });
    g.bench_function("cache_read", |b| {
        b.iter(|| {
            idx.iter()
                .map(|&i| cached.get(i).expect("valid").frame.size)
                .sum::<usize>()
        })
    });
    g.bench_function("cache_read_and_batch", |b| {
        use burn::data::dataloader::batcher::Batcher;
        b.iter(|| {
            for chunk in idx.chunks(16) {
                let items = chunk
                    .iter()
                    .map(|&i| cached.get(i).expect("valid"))
                    .collect();
                let _ = PonNetBatcher.batch(items, &device);
            }
        })
    });
    g.finish();
}

fn simulator(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate_one_sample");
    g.sample_size(10);
    g.throughput(Throughput::Elements(1));
    for (w, h) in [(224u32, 224u32), (640, 480)] {
        let cfg = SimConfig {
            width: w,
            height: h,
            ..SimConfig::default()
        };
        let mut i = 0u64;
        g.bench_function(format!("{w}x{h}"), |b| {
            b.iter(|| {
                i += 1;
                make_sample(1, i, &cfg).record.labels.any
            })
        });
    }
    g.finish();
}

criterion_group!(benches, data_path, simulator);
criterion_main!(benches);
