"""An outside check of the difficulty report's free-distance rule (docs/results.md).

RANSAC support plane under the ROI (refit by SVD), the nearest point more than 1 cm above it
over the whole frame, its distance from where the ROI centre's ray meets the plane (in the
plane, or in 3-D, or with points over 0.4 m above the plane left out); a stump tuned on a
sample of the train split, scored on a sample of test.

    python benches/free_distance_check.py DATASET SAMPLES_PER_SPLIT

Needs numpy and Pillow (e.g. the venv of benches/pytorch); reads only the dataset.
"""
import json, sys, numpy as np
from PIL import Image
root = sys.argv[1]; n = int(sys.argv[2])
recs = [json.loads(l) for l in open(f"{root}/manifest.jsonl")]
rng = np.random.default_rng(0)
def feats(r):
    d = np.asarray(Image.open(f"{root}/{r['depth']}"), dtype=np.float32) * r['depth_scale']
    k = r['intrinsics']; h, w = d.shape
    v, u = np.mgrid[0:h, 0:w]
    P = np.stack([(u - k['cx']) * d / k['fx'], (v - k['cy']) * d / k['fy'], d], -1)
    valid = d > 0
    roi = r['roi']; m = np.zeros_like(valid); m[roi['y']:roi['y']+roi['h'], roi['x']:roi['x']+roi['w']] = True
    Q = P[valid & m]
    if len(Q) < 50: return None
    best = (0, None)
    for _ in range(150):
        a, b, c = Q[rng.choice(len(Q), 3, replace=False)]
        nrm = np.cross(b - a, c - a); l = np.linalg.norm(nrm)
        if l < 1e-9: continue
        nrm /= l
        if nrm[1] > 0: nrm = -nrm          # facing the camera / up (y down)
        if nrm[1] > -0.5: continue           # not a horizontal-ish plane
        cnt = (np.abs((Q - a) @ nrm) < 0.01).sum()
        if cnt > best[0]: best = (cnt, (nrm, a))
    if best[1] is None: return None
    nrm, a = best[1]
    inl = Q[np.abs((Q - a) @ nrm) < 0.01]
    c0 = inl.mean(0); _, _, vt = np.linalg.svd(inl - c0, full_matrices=False); nrm = vt[2]
    if nrm[1] > 0: nrm = -nrm
    cu, cv = roi['x'] + roi['w'] / 2, roi['y'] + roi['h'] / 2
    ray = np.array([(cu - k['cx']) / k['fx'], (cv - k['cy']) / k['fy'], 1.0])
    p0 = ray * (nrm @ c0) / (nrm @ ray)
    A = P[valid]; hgt = (A - c0) @ nrm
    rel = A - p0; rel -= np.outer(rel @ nrm, nrm)
    dist = np.linalg.norm(rel, axis=1)
    d3 = np.linalg.norm(A - p0, axis=1)
    out = []
    for sel, dd in [(hgt > 0.01, dist), (hgt > 0.01, d3), ((hgt > 0.01) & (hgt < 0.4), dist), ((hgt > 0.01) & (hgt < 0.4), d3), ((hgt > 0.02) & (hgt < 0.4), dist)]:
        out.append(dd[sel].min() if sel.any() else 1.0)
    return out
def split(name):
    s = [r for r in recs if r.get('split') == name]
    idx = rng.choice(len(s), min(n, len(s)), replace=False)
    out = []
    for i in idx:
        f = feats(s[i])
        out.append(([0.0]*5 if f is None else f) + [s[i]['labels']['any']])
    return np.array(out)
tr, te = split('train'), split('test')
for j, name in enumerate(['in-plane', '3d', 'in-plane h<0.4', '3d h<0.4', 'in-plane 2cm<h<0.4']):
    best = max(((((tr[:,j] < t) == tr[:,-1]).mean(), t) for t in np.unique(tr[:,j])))
    acc = (((te[:,j] < best[1]) == te[:,-1]).mean())
    print(f"{name}: train acc {best[0]:.4f} at t={best[1]:.3f} m; test acc {acc:.4f} on {len(te)}")
