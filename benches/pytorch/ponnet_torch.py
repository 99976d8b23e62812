"""PonNet in PyTorch, built from the same spec as the Rust crate (shared ResNet-18 split
after layer3, two ABN attention branches, self-attention fusion, heuristic head), timed
on the CPU. The PyTorch half of `compare.py`; prints one JSON line per call.

    python ponnet_torch.py forward 1 224 [--reps 10]
    python ponnet_torch.py train 8 64 [--reps 10]

Weights are random (timing only). Threads: torch.set_num_threads(--threads, default 2).
"""
import argparse
import json
import time

import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision


class PreActBlock(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.bn1 = nn.BatchNorm2d(c)
        self.conv1 = nn.Conv2d(c, c, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, c, 3, padding=1, bias=False)

    def forward(self, x):
        h = self.conv1(F.relu(self.bn1(x)))
        h = self.conv2(F.relu(self.bn2(h)))
        return x + h


class AttentionBranch(nn.Module):
    def __init__(self, c=256, k=2, blocks=3):
        super().__init__()
        self.blocks = nn.Sequential(*[PreActBlock(c) for _ in range(blocks)])
        self.bn_att = nn.BatchNorm2d(c)
        self.att_conv = nn.Conv2d(c, k, 1, bias=False)
        self.bn_att2 = nn.BatchNorm2d(k)
        self.att_conv2 = nn.Conv2d(k, k, 1, bias=False)
        self.att_conv3 = nn.Conv2d(k, 1, 3, padding=1, bias=False)
        self.bn_att3 = nn.BatchNorm2d(1)

    def forward(self, f):
        x = self.blocks(f)
        h = F.relu(self.bn_att2(self.att_conv(self.bn_att(x))))
        logits = self.att_conv2(h).mean(dim=(2, 3))
        a = torch.sigmoid(self.bn_att3(self.att_conv3(h)))
        return logits, a, f * (1 + a)


class Fusion(nn.Module):
    def __init__(self, d=256):
        super().__init__()
        self.w_rgb = nn.Linear(d, d)
        self.w_depth = nn.Linear(d, d)
        self.v = nn.Linear(d, 1, bias=False)

    def forward(self, o_r, o_d):
        e = torch.cat([self.v(torch.tanh(self.w_rgb(o_r))), self.v(torch.tanh(self.w_depth(o_d)))], 1)
        alpha = torch.softmax(e, 1)
        return alpha[:, :1] * o_r + alpha[:, 1:] * o_d, alpha


class PonNet(nn.Module):
    def __init__(self):
        super().__init__()
        r = torchvision.models.resnet18(weights=None)
        self.pre = nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2, r.layer3)
        self.post = r.layer4
        self.att_rgb = AttentionBranch()
        self.att_depth = AttentionBranch()
        self.fc_rgb = nn.Linear(512, 256)
        self.fc_depth = nn.Linear(512, 256)
        self.fusion = Fusion()
        self.head = nn.Sequential(nn.Linear(260, 256), nn.ReLU(), nn.Linear(256, 16), nn.ReLU(), nn.Linear(16, 2))

    def forward(self, x_r, x_d, x_h):
        # One backbone call per stream (BN batch statistics per stream in training).
        l_r, a_r, w_r = self.att_rgb(self.pre(x_r))
        l_d, a_d, w_d = self.att_depth(self.pre(x_d))
        o_r = self.fc_rgb(self.post(w_r).mean(dim=(2, 3)))
        o_d = self.fc_depth(self.post(w_d).mean(dim=(2, 3)))
        m, alpha = self.fusion(o_r, o_d)
        return self.head(torch.cat([m, x_h], 1)), l_r, l_d, a_r, a_d, alpha


def report(impl, case, batch, size, times, gflop=None):
    """The one JSON line `compare.py` reads: median, min and max of `times` (ms), and the
    case's dense FLOPs where counted."""
    times = sorted(times)
    line = {
        "impl": impl, "case": case, "batch": batch, "size": size,
        "median_ms": round(times[len(times) // 2], 2), "min_ms": round(times[0], 2),
        "max_ms": round(times[-1], 2), "reps": len(times),
    }
    if gflop is not None:
        line["gflop"] = round(gflop, 3)
    print(json.dumps(line))


def timed(call, reps):
    """Milliseconds of each of `reps` calls of `call`, after two untimed warm-up calls."""
    times = []
    for i in range(reps + 2):
        t = time.perf_counter()
        call()
        if i >= 2:
            times.append((time.perf_counter() - t) * 1e3)
    return times


def matmul_gflop(batch, size):
    """GFLOP of `batch` products of two `size`² matrices (2 per multiply-add)."""
    return 2 * batch * size ** 3 / 1e9


def count_gflop(step):
    """Dense GFLOP of one call of `step` (convolutions and matrix products, 2 per
    multiply-add, backward included where `step` runs it), by PyTorch's FlopCounterMode."""
    from torch.utils.flop_counter import FlopCounterMode
    with FlopCounterMode(display=False) as counter:
        step()
    return counter.get_total_flops() / 1e9


def main():
    p = argparse.ArgumentParser()
    p.add_argument("case", choices=["forward", "train", "matmul"])
    p.add_argument("batch", type=int)
    p.add_argument("size", type=int)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    b, s = a.batch, a.size
    x_r, x_d = torch.randn(b, 3, s, s), torch.randn(b, 3, s, s)
    x_h = torch.rand(b, 4)
    y = torch.arange(b) % 2
    model = PonNet()
    if a.case == "matmul":
        # The GEMM floor: `batch` products of two size × size matrices.
        m, n = torch.randn(b, s, s), torch.randn(b, s, s)
        gflop = matmul_gflop(b, s)
        times = timed(lambda: torch.matmul(m, n), a.reps)
    elif a.case == "forward":
        model.eval()
        with torch.inference_mode():
            gflop = count_gflop(lambda: model(x_r, x_d, x_h))
            times = timed(lambda: model(x_r, x_d, x_h), a.reps)
    else:
        model.train()
        opt = torch.optim.Adam(model.parameters(), lr=5e-4, betas=(0.99, 0.9))

        def step():
            out = model(x_r, x_d, x_h)
            loss = 0.3 * F.cross_entropy(out[0], y) + F.cross_entropy(out[1], y) + F.cross_entropy(out[2], y)
            opt.zero_grad()
            loss.backward()
            opt.step()

        gflop = count_gflop(step)  # also a warm-up step
        times = timed(step, a.reps)
    report(f"pytorch-{torch.__version__}", a.case, b, s, times, gflop)


if __name__ == "__main__":
    main()
