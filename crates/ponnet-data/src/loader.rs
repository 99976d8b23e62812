//! The one data loader of training, evaluation, overlays and caching: samples of a batch
//! decoded in parallel (rayon), the next batches decoded on a background thread while the
//! caller works on the current one.

use std::sync::mpsc::sync_channel;

use burn::data::dataset::Dataset;
use ponnet_domain::DataError;
use rayon::prelude::*;

use crate::dataset::PonNetSample;

/// Batches decoded ahead of the one in use.
pub const PREFETCH: usize = 2;

/// The samples at `indices`, decoded in parallel, in order; the first failure is returned.
pub fn load_samples<D>(dataset: &D, indices: &[usize]) -> Result<Vec<PonNetSample>, DataError>
where
    D: Dataset<PonNetSample, DataError> + ?Sized,
{
    indices.par_iter().map(|&i| dataset.get(i)).collect()
}

/// Loads `order` in batches of `batch_size` on a background thread, [`PREFETCH`] batches
/// ahead, turns each into a `T` there with `make` (given the batch's indices, e.g. to
/// flip or to build tensors), and hands `consume` the batches in order. When `consume`
/// returns early the loader stops after the batch in hand.
pub fn prefetch<D, T, R>(
    dataset: &D,
    order: &[usize],
    batch_size: usize,
    make: impl Fn(&[usize], Vec<PonNetSample>) -> T + Sync,
    consume: impl FnOnce(&mut dyn Iterator<Item = Result<T, DataError>>) -> R,
) -> R
where
    D: Dataset<PonNetSample, DataError> + Sync + ?Sized,
    T: Send,
{
    std::thread::scope(|scope| {
        let (tx, rx) = sync_channel(PREFETCH);
        let make = &make;
        scope.spawn(move || {
            for chunk in order.chunks(batch_size.max(1)) {
                let batch = load_samples(dataset, chunk).map(|samples| make(chunk, samples));
                if tx.send(batch).is_err() {
                    return;
                }
            }
        });
        let mut batches = rx.into_iter();
        consume(&mut batches)
        // `batches` (the receiver) drops here: a loader still sending stops.
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preprocess::PreparedFrame;
    use ponnet_domain::{InvalidReason, Labels};

    /// Sample `i` has id `i`; index 5 is a broken file.
    struct Numbers(usize);

    impl Dataset<PonNetSample, DataError> for Numbers {
        fn get(&self, index: usize) -> Result<PonNetSample, DataError> {
            if index == 5 {
                return Err(DataError::Invalid {
                    path: "5.png".into(),
                    reason: InvalidReason::EmptyDepth,
                });
            }
            Ok(PonNetSample {
                id: index.to_string(),
                frame: PreparedFrame {
                    size: 1,
                    rgb: vec![0.0; 3],
                    normals: vec![0.0; 3],
                    x_h: [0.0; 4],
                },
                privileged: None,
                involved: None,
                labels: Labels::default(),
            })
        }

        fn len(&self) -> usize {
            self.0
        }
    }

    #[test]
    fn batches_come_in_order_with_their_indices_and_a_broken_sample_fails_its_batch() {
        let ds = Numbers(9);
        let order = [4, 0, 3, 1, 2, 6, 5, 7, 8];
        let seen = prefetch(
            &ds,
            &order,
            2,
            |chunk, samples| {
                let ids: Vec<usize> = samples.iter().map(|s| s.id.parse().unwrap()).collect();
                assert_eq!(ids, chunk, "make sees the batch's own indices");
                ids
            },
            |batches| batches.collect::<Vec<_>>(),
        );
        assert_eq!(seen.len(), 5);
        assert_eq!(seen[0].as_ref().unwrap(), &vec![4, 0]);
        assert_eq!(seen[2].as_ref().unwrap(), &vec![2, 6]);
        let err = seen[3].as_ref().unwrap_err().to_string();
        assert!(err.contains("5.png"), "{err}");
        assert_eq!(seen[4].as_ref().unwrap(), &vec![8]);
    }

    #[test]
    fn an_early_return_stops_the_loader() {
        let ds = Numbers(1000);
        let order: Vec<usize> = (0..1000).filter(|i| *i != 5).collect();
        let first = prefetch(&ds, &order, 10, |_, s| s.len(), |b| b.next());
        assert_eq!(first.unwrap().unwrap(), 10);
    }
}
