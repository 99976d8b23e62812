"""PonNet's inference forward in ONNX Runtime (CPU provider): the reference network of
`ponnet_torch.py` exported once to ONNX (BatchNorm folded by ORT's graph optimisation, as a
robotics user deploys it), timed like `ponnet_torch.py forward`.

    python benches/pytorch/ponnet_ort.py forward 1 224 [--reps 10] [--threads 2]
    python benches/pytorch/ponnet_ort.py matmul 1 2048      # the GEMM floor: one MatMul node

Prints one JSON line: impl, case, batch, size, median_ms, min_ms, max_ms, reps. The exported
model is cached under --cache (one file per batch and size).
"""
import argparse
import os

import numpy as np
import onnxruntime as ort
import torch

from ponnet_torch import PonNet, matmul_gflop, report, timed


def export(path, batch, size):
    """The eval-mode reference network as ONNX at `batch` × 3 × `size`², outputs the
    perception logits and both attention maps."""
    torch.manual_seed(0)
    model = PonNet().eval()

    class Inference(torch.nn.Module):
        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, x_r, x_d, x_h):
            out = self.net(x_r, x_d, x_h)
            return out[0], out[3], out[4]

    x = (torch.randn(batch, 3, size, size), torch.randn(batch, 3, size, size), torch.rand(batch, 4))
    # eval() on the wrapper too: export restores the wrapper's mode, recursively.
    net = Inference(model).eval()
    # The TorchScript exporter (dynamo=False): no onnxscript needed.
    torch.onnx.export(net, x, path, input_names=["x_r", "x_d", "x_h"],
                      output_names=["logits", "att_r", "att_d"], opset_version=17, dynamo=False)
    # The exported graph must compute what the reference computes (ORT folds BatchNorm).
    session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    got = session.run(None, dict(zip(["x_r", "x_d", "x_h"], (t.numpy() for t in x))))
    with torch.inference_mode():
        want = net(*x)
    for name, g, w in zip(["logits", "att_r", "att_d"], got, want):
        diff = float(np.abs(g - w.numpy()).max())
        if diff > 1e-3 * max(1.0, float(w.abs().max())):
            raise SystemExit(f"{path}: ONNX Runtime's {name} differs from PyTorch's by {diff}")


def matmul_model(path, batch, size):
    """A graph of one MatMul node, `batch` products of two `size`² matrices."""
    from onnx import TensorProto, helper, save
    shape = [batch, size, size]
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["a", "b"], ["c"])], "matmul",
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, shape) for n in ("a", "b")],
        [helper.make_tensor_value_info("c", TensorProto.FLOAT, shape)])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    save(model, path)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("case", choices=["forward", "matmul"])
    p.add_argument("batch", type=int)
    p.add_argument("size", type=int)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--cache", default=os.path.join(os.environ.get("TMPDIR", "/tmp"), "ponnet-onnx"))
    a = p.parse_args()
    os.makedirs(a.cache, exist_ok=True)
    path = os.path.join(a.cache, f"{a.case}-b{a.batch}-{a.size}.onnx")
    if not os.path.exists(path):
        (export if a.case == "forward" else matmul_model)(path + ".tmp", a.batch, a.size)
        os.replace(path + ".tmp", path)
    options = ort.SessionOptions()
    options.intra_op_num_threads = a.threads
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    b, s = a.batch, a.size
    if a.case == "matmul":
        feed = {n: rng.standard_normal((b, s, s), dtype=np.float32) for n in ("a", "b")}
    else:
        feed = {
            "x_r": rng.standard_normal((b, 3, s, s), dtype=np.float32),
            "x_d": rng.standard_normal((b, 3, s, s), dtype=np.float32),
            "x_h": rng.random((b, 4), dtype=np.float32),
        }
    times = timed(lambda: session.run(None, feed), a.reps)
    gflop = matmul_gflop(b, s) if a.case == "matmul" else None
    report(f"onnxruntime-{ort.__version__}", a.case, b, s, times, gflop)


if __name__ == "__main__":
    main()
