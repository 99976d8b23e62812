//! Plane extraction on an organized point cloud, after PEAC (Feng, Taguchi & Kamat, ICRA
//! 2014): 10×10-pixel blocks fitted by least squares, a block graph, agglomerative merging
//! of the best-fitting node with its best neighbour while the merged fit stays within a
//! depth-dependent MSE tolerance, then a per-pixel refinement.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

use ponnet_domain::Intrinsics;

/// PEAC's parameters (defaults of the public tool where it has them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneParams {
    /// Block side, pixels.
    pub block: usize,
    /// Minimum inlier pixels of a plane.
    pub min_support: usize,
    /// Depth-discontinuity threshold `T_dz = a·|z| + b` (metres).
    pub dz_a: f32,
    /// See `dz_a`.
    pub dz_b: f32,
    /// MSE tolerance `(σ·z² + ε)²`.
    pub mse_sigma: f32,
    /// See `mse_sigma`.
    pub mse_eps: f32,
    /// Cosine of the max angle between normals of merged nodes.
    pub merge_cos: f32,
    /// Cosine of the max angle between a pixel's plane and its block's plane in refinement.
    pub refine_cos: f32,
}

impl Default for PlaneParams {
    fn default() -> Self {
        Self {
            block: 10,
            min_support: 3000,
            dz_a: 0.04,
            dz_b: 0.02,
            mse_sigma: 1.6e-3,
            mse_eps: 3e-3,
            merge_cos: 60f32.to_radians().cos(),
            refine_cos: 30f32.to_radians().cos(),
        }
    }
}

/// Running sums of points for exact least-squares plane fits of unions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    n: f64,
    s: [f64; 3],
    ss: [f64; 6], // xx, xy, xz, yy, yz, zz
}

impl Stats {
    fn push(&mut self, p: [f32; 3]) {
        let [x, y, z] = p.map(f64::from);
        self.n += 1.0;
        self.s[0] += x;
        self.s[1] += y;
        self.s[2] += z;
        self.ss[0] += x * x;
        self.ss[1] += x * y;
        self.ss[2] += x * z;
        self.ss[3] += y * y;
        self.ss[4] += y * z;
        self.ss[5] += z * z;
    }

    fn merged(&self, o: &Stats) -> Stats {
        let mut r = *self;
        r.n += o.n;
        for i in 0..3 {
            r.s[i] += o.s[i];
        }
        for i in 0..6 {
            r.ss[i] += o.ss[i];
        }
        r
    }

    /// Plane fit: (unit normal facing the camera, centroid, mean squared distance).
    pub fn fit(&self) -> ([f32; 3], [f32; 3], f64) {
        let n = self.n.max(1.0);
        let c = self.s.map(|v| v / n);
        let cov = [
            [
                self.ss[0] / n - c[0] * c[0],
                self.ss[1] / n - c[0] * c[1],
                self.ss[2] / n - c[0] * c[2],
            ],
            [
                self.ss[1] / n - c[0] * c[1],
                self.ss[3] / n - c[1] * c[1],
                self.ss[4] / n - c[1] * c[2],
            ],
            [
                self.ss[2] / n - c[0] * c[2],
                self.ss[4] / n - c[1] * c[2],
                self.ss[5] / n - c[2] * c[2],
            ],
        ];
        let (lambda, v) = smallest_eigen(cov);
        let mut normal = v;
        // Face the camera (origin): n · (0 − c) > 0.
        if normal[0] * c[0] + normal[1] * c[1] + normal[2] * c[2] > 0.0 {
            normal = normal.map(|x| -x);
        }
        (
            normal.map(|x| x as f32),
            c.map(|x| x as f32),
            lambda.max(0.0),
        )
    }

    /// Number of points.
    pub fn count(&self) -> usize {
        self.n as usize
    }
}

/// Smallest eigenpair of a symmetric 3×3 matrix (inverse iteration on a shifted matrix,
/// started from the cross product of two rows, robust enough for covariances).
fn smallest_eigen(a: [[f64; 3]; 3]) -> (f64, [f64; 3]) {
    // Characteristic roots by the trigonometric method.
    let p1 = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let p2 = (a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let lambda = if p < 1e-18 {
        q
    } else {
        let b: Vec<Vec<f64>> = (0..3)
            .map(|i| {
                (0..3)
                    .map(|j| (a[i][j] - if i == j { q } else { 0.0 }) / p)
                    .collect()
            })
            .collect();
        let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
            - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
            + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
        let r = (det / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
    };
    // Eigenvector: the largest cross product of rows of (A − λI).
    let m: Vec<[f64; 3]> = (0..3)
        .map(|i| {
            [
                a[i][0] - if i == 0 { lambda } else { 0.0 },
                a[i][1] - if i == 1 { lambda } else { 0.0 },
                a[i][2] - if i == 2 { lambda } else { 0.0 },
            ]
        })
        .collect();
    let cross = |u: [f64; 3], v: [f64; 3]| {
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    };
    let cands = [cross(m[0], m[1]), cross(m[0], m[2]), cross(m[1], m[2])];
    let best = cands
        .iter()
        .copied()
        .max_by(|x, y| norm(*x).partial_cmp(&norm(*y)).unwrap_or(Ordering::Equal))
        .expect("3 candidates");
    let n = norm(best);
    if n < 1e-30 {
        (lambda, [0.0, 0.0, 1.0])
    } else {
        (lambda, best.map(|x| x / n))
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// A detected plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    /// Unit normal in camera coordinates (x right, y down, z forward), facing the camera.
    pub normal: [f32; 3],
    /// Centroid of its points.
    pub center: [f32; 3],
    /// Mean squared point-plane distance.
    pub mse: f64,
    /// Inlier pixels after refinement.
    pub pixels: usize,
}

impl Plane {
    /// Signed distance of `p` from the plane (positive on the camera's side).
    pub fn distance(&self, p: [f32; 3]) -> f32 {
        (0..3)
            .map(|i| self.normal[i] * (p[i] - self.center[i]))
            .sum()
    }
}

/// Planes of a frame and the per-pixel labels (`-1` = none).
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Back-projected points (`None` where depth is missing).
    pub points: Vec<Option<[f32; 3]>>,
    /// The planes, largest first.
    pub planes: Vec<Plane>,
    /// Plane index per pixel, or -1.
    pub labels: Vec<i32>,
}

/// Back-projection `x = (u − cx) z / fx`, `y = (v − cy) z / fy`; invalid where z ≤ 0 or NaN.
pub fn organized_cloud(
    depth: &[f32],
    width: usize,
    height: usize,
    k: Intrinsics,
) -> Vec<Option<[f32; 3]>> {
    (0..width * height)
        .map(|i| {
            let z = depth[i];
            (z.is_finite() && z > 0.0).then(|| {
                let (u, v) = ((i % width) as f32, (i / width) as f32);
                [(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z]
            })
        })
        .collect()
}

#[derive(PartialEq)]
struct HeapItem(f64, usize);
impl Eq for HeapItem {}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for HeapItem {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.partial_cmp(&self.0)
            .unwrap_or(Ordering::Equal)
            .then(o.1.cmp(&self.1)) // min-heap on MSE
    }
}

/// Extracts planes (see the module docs).
pub fn extract_planes(
    depth: &[f32],
    width: usize,
    height: usize,
    k: Intrinsics,
    params: &PlaneParams,
) -> Segmentation {
    let points = organized_cloud(depth, width, height, k);
    let bs = params.block;
    let grid = Grid {
        bs,
        bw: width / bs,
        bh: height / bs,
        width,
    };
    let block_stats = planar_blocks(&points, &grid, params);
    let (node_of, finished) = merge_blocks(&block_stats, &grid, params);
    assign_pixels(points, &block_stats, node_of, &finished, &grid, params)
}

/// The block grid: `bs`-pixel blocks, `bw × bh` of them, over rows `width` pixels long.
#[derive(Debug, Clone, Copy)]
struct Grid {
    bs: usize,
    bw: usize,
    bh: usize,
    width: usize,
}

/// The plane-fit tolerance (squared) at depth `z`.
fn tolerance(params: &PlaneParams, z: f64) -> f64 {
    (params.mse_sigma as f64 * z * z + params.mse_eps as f64).powi(2)
}

/// Union-find root of `i`, with path halving.
fn find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

/// Step 1: the statistics of each block whose points are all valid, without a depth
/// discontinuity, and planar within the tolerance (`None` for the others).
fn planar_blocks(
    points: &[Option<[f32; 3]>],
    g: &Grid,
    params: &PlaneParams,
) -> Vec<Option<Stats>> {
    let Grid { bs, bw, bh, width } = *g;
    let mut block_stats: Vec<Option<Stats>> = vec![None; bw * bh];
    for by in 0..bh {
        for bx in 0..bw {
            let mut st = Stats::default();
            let mut ok = true;
            'px: for v in by * bs..(by + 1) * bs {
                for u in bx * bs..(bx + 1) * bs {
                    let Some(p) = points[v * width + u] else {
                        ok = false;
                        break 'px;
                    };
                    let t = params.dz_a * p[2].abs() + params.dz_b;
                    for (du, dv) in [(1usize, 0usize), (0, 1)] {
                        let (nu, nv) = (u + du, v + dv);
                        if nu < (bx + 1) * bs
                            && nv < (by + 1) * bs
                            && let Some(q) = points[nv * width + nu]
                            && (q[2] - p[2]).abs() > t
                        {
                            ok = false;
                            break 'px;
                        }
                    }
                    st.push(p);
                }
            }
            if ok {
                let (_, c, mse) = st.fit();
                if mse <= tolerance(params, c[2] as f64) {
                    block_stats[by * bw + bx] = Some(st);
                }
            }
        }
    }
    block_stats
}

/// Step 2: agglomerative merging on the block graph, smallest fit error first. Returns
/// the union-find parents and the roots of the finished planes with enough support.
fn merge_blocks(
    block_stats: &[Option<Stats>],
    g: &Grid,
    params: &PlaneParams,
) -> (Vec<usize>, Vec<usize>) {
    let Grid { bw, bh, .. } = *g;
    let nb = bw * bh;
    let mut node_of: Vec<usize> = (0..nb).collect(); // union-find parent
    let mut stats: Vec<Option<Stats>> = block_stats.to_vec();
    let mut neighbours: Vec<HashSet<usize>> = vec![HashSet::new(); nb];
    for by in 0..bh {
        for bx in 0..bw {
            let i = by * bw + bx;
            if stats[i].is_none() {
                continue;
            }
            for (nx, ny) in [(bx + 1, by), (bx, by + 1)] {
                if nx < bw && ny < bh && stats[ny * bw + nx].is_some() {
                    neighbours[i].insert(ny * bw + nx);
                    neighbours[ny * bw + nx].insert(i);
                }
            }
        }
    }
    let mut heap: BinaryHeap<HeapItem> = (0..nb)
        .filter_map(|i| stats[i].map(|s| HeapItem(s.fit().2, i)))
        .collect();
    let mut finished: Vec<usize> = Vec::new();
    let mut version = vec![0u32; nb];
    let mut alive = vec![true; nb];
    let mut heap_version: Vec<u32> = vec![0; nb];
    while let Some(HeapItem(mse, i)) = heap.pop() {
        if !alive[i] || stats[i].map(|s| s.fit().2) != Some(mse) || heap_version[i] != version[i] {
            continue;
        }
        let si = stats[i].expect("alive node has stats");
        let (ni, _, _) = si.fit();
        let mut best: Option<(f64, usize, Stats)> = None;
        for &j in &neighbours[i] {
            let sj = stats[j].expect("neighbour alive");
            let (nj, _, _) = sj.fit();
            let cos = (0..3).map(|k| ni[k] * nj[k]).sum::<f32>();
            if cos < params.merge_cos {
                continue;
            }
            let m = si.merged(&sj);
            let (_, c, e) = m.fit();
            if e <= tolerance(params, c[2] as f64) && best.as_ref().is_none_or(|b| e < b.0) {
                best = Some((e, j, m));
            }
        }
        match best {
            Some((e, j, m)) => {
                // Merge j into i.
                alive[j] = false;
                stats[j] = None;
                node_of[j] = i;
                stats[i] = Some(m);
                let nj: Vec<usize> = neighbours[j].drain().collect();
                for k in nj {
                    neighbours[k].remove(&j);
                    if k != i {
                        neighbours[k].insert(i);
                        neighbours[i].insert(k);
                    }
                }
                neighbours[i].remove(&i);
                version[i] += 1;
                heap_version[i] = version[i];
                heap.push(HeapItem(e, i));
            }
            None => {
                alive[i] = false;
                if si.count() >= params.min_support {
                    finished.push(i);
                }
                // It no longer merges; neighbours forget it.
                let ns: Vec<usize> = neighbours[i].drain().collect();
                for k in ns {
                    neighbours[k].remove(&i);
                }
            }
        }
    }
    (node_of, finished)
}

/// Step 3: planes and refinement: each valid pixel joins the plane of its block (or of a
/// neighbouring block) it is closest to, if within the tolerance and not across a fold.
fn assign_pixels(
    points: Vec<Option<[f32; 3]>>,
    block_stats: &[Option<Stats>],
    mut node_of: Vec<usize>,
    finished: &[usize],
    g: &Grid,
    params: &PlaneParams,
) -> Segmentation {
    let Grid { bs, bw, bh, width } = *g;
    let nb = bw * bh;
    let height = points.len() / width.max(1);
    let mut planes: Vec<(Plane, usize, usize)> = finished
        .iter()
        .map(|&i| {
            let s = stats_of_root(block_stats, &mut node_of, i);
            let (normal, center, mse) = s.fit();
            (
                Plane {
                    normal,
                    center,
                    mse,
                    pixels: 0,
                },
                i,
                s.count(),
            )
        })
        .collect();
    planes.sort_by_key(|(_, root, count)| (std::cmp::Reverse(*count), *root));
    let root_to_plane: std::collections::HashMap<usize, usize> = planes
        .iter()
        .enumerate()
        .map(|(k, (_, r, _))| (*r, k))
        .collect();
    let block_plane: Vec<i32> = (0..nb)
        .map(|b| {
            if block_stats[b].is_some() {
                root_to_plane
                    .get(&find(&mut node_of, b))
                    .map_or(-1, |k| *k as i32)
            } else {
                -1
            }
        })
        .collect();
    let mut labels = vec![-1i32; width * height];
    for v in 0..bh * bs {
        for u in 0..bw * bs {
            let Some(p) = points[v * width + u] else {
                continue;
            };
            let (bx, by) = (u / bs, v / bs);
            let mut best: Option<(f32, i32)> = None;
            for (dx, dy) in [(0i64, 0i64), (-1, 0), (1, 0), (0, -1), (0, 1)] {
                let (nx, ny) = (bx as i64 + dx, by as i64 + dy);
                if nx < 0 || ny < 0 || nx >= bw as i64 || ny >= bh as i64 {
                    continue;
                }
                let k = block_plane[ny as usize * bw + nx as usize];
                if k < 0 {
                    continue;
                }
                let pl = &planes[k as usize].0;
                let d = pl.distance(p).abs();
                let t = 3.0 * (tolerance(params, p[2] as f64).sqrt() as f32);
                if d <= t && best.is_none_or(|b| d < b.0) {
                    best = Some((d, k));
                }
            }
            if let Some((_, k)) = best {
                labels[v * width + u] = k;
            }
        }
    }
    let mut planes: Vec<Plane> = planes.into_iter().map(|(p, _, _)| p).collect();
    for &l in &labels {
        if l >= 0 {
            planes[l as usize].pixels += 1;
        }
    }
    Segmentation {
        width,
        height,
        points,
        planes,
        labels,
    }
}

fn stats_of_root(blocks: &[Option<Stats>], parent: &mut [usize], root: usize) -> Stats {
    let mut s = Stats::default();
    for (b, block) in blocks.iter().enumerate() {
        if let Some(bs) = block {
            let mut i = b;
            while parent[i] != i {
                i = parent[i];
            }
            if i == root {
                s = s.merged(bs);
            }
        }
    }
    s
}
