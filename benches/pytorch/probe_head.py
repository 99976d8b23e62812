"""Which hidden units of a trained run's head fire, measured outside the project: the run's
`best.safetensors` loaded into PyTorch (torchvision's ResNet-18/50 and the reference PonNet
of `ponnet_torch.py`), run on the run's own validation cache (`cache/valid-<S>.cache`).

    python probe_head.py RUN [RUN ...] [--samples 2000]

Prints per run: the validation accuracy it reproduces (compare with the run's
`metrics.jsonl` at its best epoch), how many of the 256 units of `head.0` and of the 16 of
`head.2` fire on at least one sample, the share of samples on which each `head.2` unit
fires, and the spread of p(DC). Rows: type1/type2 (one plain stream), type4 and PonNet
(two streams with branches, shared backbone with per-stream statistics).
"""
import argparse
import json
import struct

import numpy as np
import torch
import torchvision

import ponnet_torch as P

DTYPES = {"F32": np.float32, "F64": np.float64, "I64": np.int64}
MEAN = np.array([0.485, 0.456, 0.406], np.float32)[:, None, None]
STD = np.array([0.229, 0.224, 0.225], np.float32)[:, None, None]


def load_safetensors(path):
    """The tensors of a safetensors file as numpy arrays (no dependency beyond numpy)."""
    raw = open(path, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + n])
    out = {}
    for key, v in header.items():
        if key == "__metadata__" or v["dtype"] not in DTYPES:
            continue
        s, e = v["data_offsets"]
        out[key] = np.frombuffer(raw[8 + n + s : 8 + n + e], DTYPES[v["dtype"]]).reshape(v["shape"])
    return out


def read_cache(path, size, samples):
    """`(x_r, x_d, x_h, labels)` of the first `samples` records of a PONNETC4 cache: RGB and
    normals ImageNet-normalised as the project's batcher does."""
    raw = open(path, "rb").read()
    assert raw[:8] == b"PONNETC4", f"{path}: not a PONNETC4 cache"
    rec = struct.unpack("<Q", raw[24:32])[0]
    count = struct.unpack("<Q", raw[16:24])[0]
    n = 3 * size * size
    xs, hs, ys = [], [], []
    for i in range(min(samples, count)):
        r = raw[64 + i * rec : 64 + (i + 1) * rec]
        xs.append(np.frombuffer(r[: 2 * n], np.uint8).reshape(6, size, size) / 255.0)
        hs.append(np.frombuffer(r[2 * n : 2 * n + 16], np.float32))
        ys.append(r[2 * n + 16])
    x = np.stack(xs).astype(np.float32)
    x_r, x_d = (x[:, :3] - MEAN) / STD, (x[:, 3:] - MEAN) / STD
    return torch.tensor(x_r), torch.tensor(x_d), torch.tensor(np.stack(hs)), np.array(ys)


def tensor(d, key):
    return torch.tensor(d[key].copy())


def plain_stream(d, cfg, x_r, x_d):
    """`m` of a type1/type2 model: backbone, average pool, `fc_rgb`."""
    net = {"ResNet18": torchvision.models.resnet18, "ResNet50": torchvision.models.resnet50}[cfg["backbone"]]()
    net.fc = torch.nn.Identity()
    net.conv1 = torch.nn.Conv2d(d["backbone.conv1.weight"].shape[1], 64, 7, 2, 3, bias=False)
    sd = {k[len("backbone.") :]: tensor(d, k) for k in d if k.startswith("backbone.")}
    missing = net.load_state_dict(sd, strict=False).missing_keys
    assert not missing, missing
    x = {"Rgb": x_r, "Depth": x_d, "Rgbd": torch.cat([x_r, x_d], 1)}[cfg["modality"]]
    return net.eval()(x) @ tensor(d, "fc_rgb.weight").T + tensor(d, "fc_rgb.bias")


def stream_net(d, suffix):
    """The reference PonNet with the shared backbone's statistics of one stream (`""` RGB,
    `"_depth"` depth) and both branches."""
    net = P.PonNet()
    names = {"conv1": "0", "bn1": "1", "layer1": "4", "layer2": "5", "layer3": "6"}
    sd = {k: tensor(d, k) for k in d if k.startswith("att_")}
    for k in d:
        if not k.startswith("backbone."):
            continue
        k2 = k[len("backbone.") :]
        stat = "running_mean" in k2 or "running_var" in k2
        if stat and suffix:
            if not k2.endswith(suffix):
                continue
            k2 = k2[: -len(suffix)]
        elif k2.endswith("_depth"):
            continue
        top, rest = k2.split(".", 1)
        sd["post." + rest if top == "layer4" else "pre." + names[top] + "." + rest] = tensor(d, k)
    missing = [m for m in net.load_state_dict(sd, strict=False).missing_keys if m.startswith(("pre", "post", "att"))]
    assert not missing, missing
    return net.eval()


def two_streams(d, cfg, x_r, x_d):
    """`m` of type4 (concatenated) or PonNet (self-attention fusion)."""
    nr, nd = stream_net(d, ""), stream_net(d, "_depth")
    _, _, w_r = nr.att_rgb(nr.pre(x_r))
    _, _, w_d = nd.att_depth(nd.pre(x_d))
    o_r = nr.post(w_r).mean(dim=(2, 3)) @ tensor(d, "fc_rgb.weight").T + tensor(d, "fc_rgb.bias")
    o_d = nd.post(w_d).mean(dim=(2, 3)) @ tensor(d, "fc_depth.weight").T + tensor(d, "fc_depth.bias")
    if cfg["fusion"] == "Concat":
        return torch.cat([o_r, o_d], 1)
    fusion = P.Fusion()
    fusion.load_state_dict({k[len("fusion.") :]: tensor(d, k) for k in d if k.startswith("fusion.")})
    return fusion(o_r, o_d)[0]


def probe(run, samples):
    d = load_safetensors(f"{run}/best.safetensors")
    cfg = json.load(open(f"{run}/config.json"))["model"]
    size = cfg["input_size"]
    x_r, x_d, x_h, y = read_cache(f"{run}/cache/valid-{size}.cache", size, samples)
    with torch.no_grad():
        plain = cfg["attention"] == "None"
        m = plain_stream(d, cfg, x_r, x_d) if plain else two_streams(d, cfg, x_r, x_d)
        z = torch.relu(torch.cat([m, x_h], 1) @ tensor(d, "head.0.weight").T + tensor(d, "head.0.bias"))
        hidden = torch.relu(z @ tensor(d, "head.2.weight").T + tensor(d, "head.2.bias"))
        logits = hidden @ tensor(d, "head.4.weight").T + tensor(d, "head.4.bias")
    p = torch.softmax(logits, 1)[:, 1].numpy()
    fired = (hidden > 0).float().mean(0).numpy()
    print(
        f"{run}: valid accuracy {((p > 0.5) == (y == 1)).mean():.4f} on {len(y)}; "
        f"head.0 live {int(((z > 0).float().mean(0) > 0).sum())}/{z.shape[1]}, "
        f"head.2 live {int((fired > 0).sum())}/{len(fired)}; p(DC) std {p.std():.3g}"
    )
    print("  share of samples each head.2 unit fires on:", " ".join(f"{v:.2f}" for v in fired))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    for run in a.runs:
        probe(run, a.samples)


if __name__ == "__main__":
    main()
