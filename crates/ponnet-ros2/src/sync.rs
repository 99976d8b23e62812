//! Pairing two streams by stamp: each arrival is matched with the other stream's queued
//! message of the nearest stamp, if it lies within the tolerance.

use std::collections::VecDeque;

/// Two queues of stamped messages (`A` = RGB, `B` = depth in the node), each holding at
/// most `capacity` of the newest unmatched messages.
#[derive(Debug)]
pub struct StampSync<A, B> {
    tolerance_ns: i64,
    capacity: usize,
    a: VecDeque<(i64, A)>,
    b: VecDeque<(i64, B)>,
}

impl<A, B> StampSync<A, B> {
    /// Pairs stamps at most `tolerance_ns` apart; `capacity` (≥ 1) unmatched messages are
    /// kept per stream.
    pub fn new(tolerance_ns: i64, capacity: usize) -> Self {
        Self {
            tolerance_ns: tolerance_ns.max(0),
            capacity: capacity.max(1),
            a: VecDeque::new(),
            b: VecDeque::new(),
        }
    }

    /// A message of the first stream: the pair it completes, if any.
    pub fn push_a(&mut self, stamp: i64, a: A) -> Option<(A, B)> {
        let (tolerance, capacity) = (self.tolerance_ns, self.capacity);
        pair(&mut self.a, &mut self.b, stamp, a, tolerance, capacity)
    }

    /// A message of the second stream: the pair it completes, if any.
    pub fn push_b(&mut self, stamp: i64, b: B) -> Option<(A, B)> {
        let (tolerance, capacity) = (self.tolerance_ns, self.capacity);
        pair(&mut self.b, &mut self.a, stamp, b, tolerance, capacity).map(|(b, a)| (a, b))
    }

    /// Unmatched messages queued (first stream, second stream).
    pub fn queued(&self) -> (usize, usize) {
        (self.a.len(), self.b.len())
    }
}

/// A message `m` of one stream (`mine`) against the other stream's queue: the pair if a
/// stamp within `tolerance` is queued there (the older messages of both streams go, as
/// nothing newer can pair with them), else `m` waits in `mine`.
fn pair<M, O>(
    mine: &mut VecDeque<(i64, M)>,
    other: &mut VecDeque<(i64, O)>,
    stamp: i64,
    m: M,
    tolerance: i64,
    capacity: usize,
) -> Option<(M, O)> {
    match take_nearest(other, stamp, tolerance) {
        Some(o) => {
            mine.retain(|(s, _)| *s > stamp);
            Some((m, o))
        }
        None => {
            push_bounded(mine, stamp, m, capacity);
            None
        }
    }
}

/// Removes and returns the message nearest to `stamp` if within `tolerance`, dropping the
/// messages older than it.
fn take_nearest<T>(queue: &mut VecDeque<(i64, T)>, stamp: i64, tolerance: i64) -> Option<T> {
    let (i, _) = queue
        .iter()
        .enumerate()
        .map(|(i, (s, _))| (i, (s - stamp).abs()))
        .filter(|(_, d)| *d <= tolerance)
        .min_by_key(|(_, d)| *d)?;
    queue.drain(..i);
    queue.pop_front().map(|(_, m)| m)
}

fn push_bounded<T>(queue: &mut VecDeque<(i64, T)>, stamp: i64, m: T, capacity: usize) {
    queue.push_back((stamp, m));
    while queue.len() > capacity {
        queue.pop_front();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_stamp_within_tolerance() {
        let mut sync = StampSync::new(10, 4);
        assert_eq!(sync.push_a(100, "a100"), None);
        assert_eq!(sync.push_a(130, "a130"), None);
        // 125 is 5 from a130 and 25 from a100: a130, and a100 is dropped with it.
        assert_eq!(sync.push_b(125, "b125"), Some(("a130", "b125")));
        assert_eq!(sync.queued(), (0, 0));
        // Too far apart: both wait.
        assert_eq!(sync.push_b(200, "b200"), None);
        assert_eq!(sync.push_a(300, "a300"), None);
        assert_eq!(sync.queued(), (1, 1));
        assert_eq!(sync.push_b(295, "b295"), Some(("a300", "b295")));
        // b200 is older than the matched b295 and goes.
        assert_eq!(sync.queued(), (0, 0));
    }

    #[test]
    fn queues_are_bounded() {
        let mut sync = StampSync::<u32, u32>::new(0, 2);
        for s in 0..5 {
            assert_eq!(sync.push_a(s, s as u32), None);
        }
        assert_eq!(sync.queued(), (2, 0));
        assert_eq!(sync.push_b(2, 0), None, "stamp 2 was dropped as the oldest");
        assert_eq!(sync.push_b(4, 9), Some((4, 9)));
    }
}
