"""Train-step parity fixtures of more seeds and sizes, from the project's PyTorch reference.

One train-mode forward + backward of PonNet (the weights of `../shared/fixtures/
ponnet.safetensors`, the reference checkpoint layout) on inputs drawn from `--seed` (the first
well-conditioned draw, see `conditioned_inputs`), computed
in float64 from the float32 weights and inputs and rounded once to float32, like the shared
fixtures. Stored (safetensors):

- `x_r`, `x_d` [B,3,S,S], `x_h` [B,4], `y` [B] (int64): the inputs;
- `loss_total` []: λ_r J_r + λ_d J_d + 0.3 J_p;
- `grad.<param>`: d loss_total / d param, whole for tensors of at most `FULL` elements;
  for larger ones `FULL_SAMPLE` elements at `index.<param>` (int64, flat indices, seeded);
- `after.<buffer>`: every BatchNorm running mean and variance after the step.

`--check FIXTURE` recomputes an existing fixture (the shared `ponnet_train_io`) from its own
inputs and prints the largest difference per stored tensor: that is how this generator is
shown to implement the same network as the independent one. With `--float32` it computes
in float32: how far a correct f32 implementation lands from the stored values.

    python train_fixture.py --weights ../../../shared/fixtures/ponnet.safetensors \
        --seed 11 --size 64 --out ../../tests/fixtures/train/seed11-64.safetensors
"""
import argparse
import copy

import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision
from safetensors.torch import load_file, save_file

# The blocks of the timing reference (run from this folder, as the docstring says).
from ponnet_torch import AttentionBranch, Fusion

FULL = 16384
FULL_SAMPLE = 1024
# The test's tolerance is 1e-3 of a tensor's largest value; draws where float32 itself
# strays more than a tenth of that are skipped (see `conditioned_inputs`).
WELL_CONDITIONED = 1e-4
TRIES = 400
# ReLU inputs (and max-pool runner-up gaps) closer to the switch than this, in units of the
# tensor's standard deviation, are within float32's reach: f32 BatchNorm outputs of the
# attention blocks sit up to 2e-5 from f64 ones. Checked where one element carries at least
# 1/SMALL_MAP of a channel's batch statistics (the attention branch, layer3, layer4, the head),
# where one flipped switch moves whole gradient tensors by a few per cent (seed12-64 had an
# `att_rgb.blocks.0.bn2` output 3.1e-6 from 0: flipping it in float64 gives Flex's 2.6-3.5e-2).
SWITCH_MARGIN = 5e-6
SMALL_MAP = 256


class PonNet(nn.Module):
    """The reference checkpoint layout: `backbone.*` is torchvision's resnet18 without fc."""

    def __init__(self):
        super().__init__()
        self.backbone = torchvision.models.resnet18(weights=None)
        del self.backbone.fc
        self.att_rgb = AttentionBranch()
        self.att_depth = AttentionBranch()
        self.fc_rgb = nn.Linear(512, 256)
        self.fc_depth = nn.Linear(512, 256)
        self.fusion = Fusion()
        self.head = nn.Sequential(nn.Linear(260, 256), nn.ReLU(), nn.Linear(256, 16), nn.ReLU(), nn.Linear(16, 2))

    def pre(self, x):
        b = self.backbone
        x = b.maxpool(b.relu(b.bn1(b.conv1(x))))
        return b.layer3(b.layer2(b.layer1(x)))

    def post(self, x):
        return self.backbone.layer4(x).mean(dim=(2, 3))

    def forward(self, x_r, x_d, x_h):
        # One backbone call per stream (RGB first): each backbone BN is updated twice.
        l_r, _, w_r = self.att_rgb(self.pre(x_r))
        l_d, _, w_d = self.att_depth(self.pre(x_d))
        m, _ = self.fusion(self.fc_rgb(self.post(w_r)), self.fc_depth(self.post(w_d)))
        return self.head(torch.cat([m, x_h], 1)), l_r, l_d


def model(weights, dtype=torch.float64):
    net = PonNet().to(dtype)
    state = {k: v.to(dtype) if v.is_floating_point() else v for k, v in load_file(weights).items()}
    net.load_state_dict(state, strict=True)
    return net.train()


def draw_inputs(seed, batch, size):
    """Standard-normal RGB, depth half noise and half a smooth pattern, x_h in the ranges of
    the shared fixture, labels with both classes."""
    g = torch.Generator().manual_seed(seed)
    x_r = torch.randn(batch, 3, size, size, generator=g)
    u = torch.linspace(-1, 1, size)
    pattern = torch.sin(3 * u)[None, :] * torch.cos(2 * u)[:, None]
    x_d = 0.5 * torch.randn(batch, 3, size, size, generator=g) + pattern
    x_h = torch.stack([
        0.05 + 0.15 * torch.rand(batch, generator=g),
        0.05 + 0.15 * torch.rand(batch, generator=g),
        0.05 + 0.15 * torch.rand(batch, generator=g),
        0.7 + 0.4 * torch.rand(batch, generator=g),
    ], 1)
    y = torch.arange(batch) % 2
    y = y[torch.randperm(batch, generator=g)]
    return {"x_r": x_r.float(), "x_d": x_d.float(), "x_h": x_h.float(), "y": y.long()}


def step(net, inputs):
    """loss_total, {param: grad}, {buffer: value after} of one train-mode step, on a copy of
    `net` (its running statistics stay those of the weights file)."""
    net = copy.deepcopy(net)
    dtype = next(net.parameters()).dtype
    x = [inputs[k].to(dtype) for k in ("x_r", "x_d", "x_h")]
    y = inputs["y"]
    logits_p, logits_r, logits_d = net(*x)
    loss = F.cross_entropy(logits_r, y) + F.cross_entropy(logits_d, y) + 0.3 * F.cross_entropy(logits_p, y)
    net.zero_grad()
    loss.backward()
    grads = {k: p.grad for k, p in net.named_parameters()}
    after = {k: b for k, b in net.named_buffers() if k.endswith(("running_mean", "running_var"))}
    return loss.detach(), grads, after


def fixture(net, inputs, seed):
    loss, grads, after = step(net, inputs)
    out = dict(inputs)
    out["loss_total"] = loss.float()
    g = torch.Generator().manual_seed(seed + 1)
    for k, v in grads.items():
        flat = v.detach().reshape(-1)
        if flat.numel() <= FULL:
            out[f"grad.{k}"] = v.detach().float().contiguous()
        else:
            idx = torch.randperm(flat.numel(), generator=g)[:FULL_SAMPLE].sort().values
            out[f"index.{k}"] = idx.long()
            out[f"grad.{k}"] = flat[idx].float().contiguous()
    for k, v in after.items():
        out[f"after.{k}"] = v.detach().float().contiguous()
    return out


def f32_deviation(f64_net, f32_net, inputs):
    """Largest |f32 − f64| of the step relative to each tensor's largest |f64| value, over
    the loss, every gradient (but those zero by construction) and every running statistic."""
    a, b = step(f64_net, inputs), step(f32_net, inputs)
    pairs = [(a[0], b[0])] + [(a[1][k], b[1][k]) for k in a[1]] + [(a[2][k], b[2][k]) for k in a[2]]
    largest = max(g.abs().max().item() for g in a[1].values())
    worst = 0.0
    for x, y in pairs:
        scale = x.abs().max().item()
        if scale > 1e-6 * largest:
            worst = max(worst, (x - y.double()).abs().max().item() / scale)
    return worst


def switch_margin(f64_net, inputs):
    """The smallest distance of a ReLU input from 0 (and of a max-pool window's maximum from
    its runner-up, where the maximum is positive), over the tensor's standard deviation, in
    the float64 forward of `inputs`, over tensors with at most `SMALL_MAP` elements per
    channel."""
    found = []
    relu, max_pool = F.relu, F.max_pool2d

    def per_channel(t):
        return t.numel() // t.shape[1]

    def watched_relu(t, *args, **kwargs):
        if per_channel(t) <= SMALL_MAP:
            found.append((t.abs().min() / t.std()).item())
        return relu(t, *args, **kwargs)

    def watched_max_pool(t, kernel_size, stride=None, padding=0, *args, **kwargs):
        if per_channel(t) <= SMALL_MAP:
            k, st = kernel_size, stride or kernel_size
            padded = F.pad(t, (padding,) * 4, value=float("-inf"))
            windows = padded.unfold(2, k, st).unfold(3, k, st).flatten(-2)
            top = windows.topk(2, dim=-1).values
            gap = (top[..., 0] - top[..., 1])[top[..., 0] > 0]
            if gap.numel():
                found.append((gap.min() / t.std()).item())
        return max_pool(t, kernel_size, stride, padding, *args, **kwargs)

    F.relu, F.max_pool2d = watched_relu, watched_max_pool
    try:
        with torch.no_grad():
            net = copy.deepcopy(f64_net)
            net(*[inputs[k].to(torch.float64) for k in ("x_r", "x_d", "x_h")])
    finally:
        F.relu, F.max_pool2d = relu, max_pool
    return min(found)


def conditioned_inputs(f64_net, f32_net, seed, batch, size):
    """The first draw (seed, seed + 1000, …) on which PyTorch's own float32 step stays within
    `WELL_CONDITIONED` of the float64 one. On most draws a pre-activation or a pooling
    window sits so close to a ReLU's or max's switch that float32 rounding flips it, and a
    correct f32 step then differs from the f64 one by up to 17 % of a gradient's largest
    value (seen on 5 of 9 draws): such a fixture cannot tell a bug from rounding. Torch's f32
    lands on the f64 side of most near switches by chance, another f32 implementation need
    not: draws with a switch nearer than `SWITCH_MARGIN` (see `switch_margin`) are skipped
    first."""
    for k in range(TRIES):
        inputs = draw_inputs(seed + 1000 * k, batch, size)
        margin = switch_margin(f64_net, inputs)
        if margin < SWITCH_MARGIN:
            print(f"draw seed {seed + 1000 * k}: a switch {margin:.1e} std from flipping")
            continue
        dev = f32_deviation(f64_net, f32_net, inputs)
        print(f"draw seed {seed + 1000 * k}: torch float32 within {dev:.2e} of float64")
        if dev <= WELL_CONDITIONED:
            return inputs, seed + 1000 * k, dev, margin
    raise SystemExit(f"no well-conditioned draw from seed {seed} in {TRIES} tries")


def check(net, path):
    stored = load_file(path)
    inputs = {k: stored[k] for k in ("x_r", "x_d", "x_h", "y")}
    loss, grads, after = step(net, inputs)
    mine = {"loss_total": loss}
    mine.update({f"grad.{k}": v for k, v in grads.items()})
    mine.update({f"after.{k}": v for k, v in after.items()})
    worst = 0.0
    for k, want in sorted(stored.items()):
        if k in inputs:
            continue
        if k.startswith("index."):
            continue
        got = mine[k].float()
        index = stored.get("index." + k[len("grad."):])
        if index is not None:
            got = got.reshape(-1)[index]
        diff = (got - want).abs().max().item()
        scale = want.abs().max().item()
        worst = max(worst, diff / max(scale, 1e-30))
        print(f"{k}: max |diff| {diff:.3g} (max |want| {scale:.3g})")
    print(f"largest difference relative to the tensor's max: {worst:.3g}")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--weights", required=True)
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--out")
    p.add_argument("--check")
    p.add_argument("--float32", action="store_true", help="with --check: compute in float32 (how far torch's own f32 is)")
    a = p.parse_args()
    torch.set_num_threads(2)
    net = model(a.weights, torch.float32 if a.float32 else torch.float64)
    if a.check:
        check(net, a.check)
        return
    if not a.out:
        p.error("--out or --check")
    inputs, draw, dev, margin = conditioned_inputs(net, model(a.weights, torch.float32), a.seed, a.batch, a.size)
    meta = {"seed": str(a.seed), "draw_seed": str(draw), "torch_float32_deviation": f"{dev:.3e}",
            "switch_margin": f"{margin:.3e}", "torch": torch.__version__}
    save_file(fixture(net, inputs, draw), a.out, metadata=meta)
    print(f"wrote {a.out} (draw seed {draw}, float32 within {dev:.2e})")


if __name__ == "__main__":
    main()
