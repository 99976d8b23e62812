"""Side-by-side CPU timing of PonNet: Burn (the `speed` example) vs PyTorch
(`ponnet_torch.py`) and, for inference, ONNX Runtime on the same reference network exported
once (`ponnet_ort.py`), interleaved round by round in one session so that drift hits all.

    cargo build --release --example speed
    python benches/pytorch/compare.py [--rounds 3] [--bin target/release/examples/speed] [--no-ort]

Prints the machine (CPU model and ISA from /proc/cpuinfo) and a Markdown table (medians over
rounds of each round's median, min–max over rounds, ratio = Burn / PyTorch and Burn / ORT per
round, with the rounds in which Burn was faster and their two-sided sign test), then each
case's dense GFLOP and the GFLOP/s every implementation reaches on it, and writes the raw
JSON lines to --out. The first case, `matmul b1 2048²` (one product of two 2048² matrices:
`torch.matmul`, an ONNX MatMul node, Flex's `matmul` on gemm's kernels), is the machine's
GEMM floor as each side runs it, in the same interleaved rounds.
"""
import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CASES = [  # (case, batch, size, reps)
    ("matmul", 1, 2048, 10),  # the machine's GEMM floor, as each implementation runs it
    ("forward", 1, 224, 10),
    ("forward", 8, 224, 5),
    ("train", 8, 64, 5),
    ("train", 8, 96, 4),
    ("train", 8, 128, 4),
    ("train", 8, 224, 3),
]


def run(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--bin", default=os.path.join(
        os.environ.get("CARGO_TARGET_DIR", "target"), "release", "examples", "speed"))
    p.add_argument("--variants", default="plain,folded", help="Burn forward variants")
    p.add_argument("--train-variants", default="plain",
                   help="Burn train variants (burn-ops: Burn's own conv, BatchNorm and Adam)")
    p.add_argument("--cases", default="", help="comma list like forward-1-224,train-8-64")
    p.add_argument("--out", default="compare.jsonl")
    p.add_argument("--no-ort", action="store_true", help="skip ONNX Runtime (forward cases)")
    a = p.parse_args()
    cases = CASES
    if a.cases:
        want = set(a.cases.split(","))
        known = {f"{c[0]}-{c[1]}-{c[2]}" for c in CASES}
        if want - known:
            p.error(f"--cases: unknown {', '.join(sorted(want - known))}; "
                    f"known: {', '.join(sorted(known))}")
        cases = [c for c in CASES if f"{c[0]}-{c[1]}-{c[2]}" in want]
    variants = a.variants.split(",")
    train_variants = a.train_variants.split(",")
    rows = {}  # key -> {"torch": [...], variant: [...]}
    gflops = {}  # key -> the case's dense GFLOP, as PyTorch counts it
    with open(a.out, "w") as log:
        for r in range(a.rounds):
            for case, b, s, reps in cases:
                key = (case, b, s)
                entry = rows.setdefault(key, {})
                jobs = [("pytorch", [sys.executable, os.path.join(HERE, "ponnet_torch.py"),
                                     case, str(b), str(s), "--reps", str(reps)])]
                if case in ("forward", "matmul") and not a.no_ort:
                    jobs.append(("ort", [sys.executable, os.path.join(HERE, "ponnet_ort.py"),
                                         case, str(b), str(s), "--reps", str(reps)]))
                for v in {"forward": variants, "train": train_variants}.get(case, ["plain"]):
                    jobs.append((f"burn-{v}", [a.bin, case, str(b), str(s), "--reps", str(reps),
                                               "--variant", v]))
                if r % 2:  # alternate who goes first
                    jobs.reverse()
                for name, cmd in jobs:
                    res = run(cmd)
                    res["round"] = r
                    log.write(json.dumps(res) + "\n")
                    log.flush()
                    entry.setdefault(name, []).append(res["median_ms"])
                    if "gflop" in res:
                        gflops[key] = res["gflop"]
                    print(f"round {r} {case} b{b} {s}²: {name} {res['median_ms']:.1f} ms",
                          file=sys.stderr)
    print(f"\nMachine: {cpu()}, {os.cpu_count()} CPUs; "
          f"{time.strftime('%Y-%m-%d')}; {a.rounds} interleaved rounds; ms = median of the "
          f"per-round medians (min–max over rounds).\n")
    names = [f"burn-{v}" for v in dict.fromkeys(variants + train_variants)]
    head = "| case | PyTorch | ONNX Runtime | " + " | ".join(
        f"{n} | / PyTorch | / ORT" for n in names) + " |"
    print(head)
    print("|" + "---|" * (3 + 3 * len(names)))
    for (case, b, s), entry in rows.items():
        torch_ms, ort_ms = entry["pytorch"], entry.get("ort")
        cells = [f"{case} b{b} {s}²", fmt(torch_ms), fmt(ort_ms) if ort_ms else "–"]
        for n in names:
            if n not in entry:
                cells += ["–", "–", "–"]
                continue
            cells += [fmt(entry[n]), ratio(entry[n], torch_ms),
                      ratio(entry[n], ort_ms) if ort_ms else "–"]
        print("| " + " | ".join(cells) + " |")
    print_rates(rows, gflops, ["pytorch", "ort"] + names)


def print_rates(rows, gflops, impls):
    """Each case's dense GFLOP (PyTorch's FlopCounterMode on the reference network: the
    convolutions and matrix products, backward included for training) and the rate each
    implementation reaches on it at its median time: the same work for all, so a kernel
    that skips multiplications (Winograd) shows a rate above what it executes."""
    print("\n| case | GFLOP | " + " | ".join(f"GFLOP/s {n}" for n in impls) + " |")
    print("|" + "---|" * (2 + len(impls)))
    for (case, b, s), gflop in gflops.items():
        entry = rows[(case, b, s)]
        rates = [f"{gflop / (statistics.median(entry[n]) / 1e3):.0f}" if n in entry else "–"
                 for n in impls]
        print(f"| {case} b{b} {s}² | {gflop:.2f} | " + " | ".join(rates) + " |")


def ratio(ours, theirs):
    """Median (min–max) over rounds of each round's ours / theirs, the rounds in which ours
    was faster, and the two-sided sign test of "as often faster as slower" on them."""
    r = [x / t for x, t in zip(ours, theirs)]
    faster = sum(1 for x in r if x < 1.0)
    return (f"{statistics.median(r):.2f}× ({min(r):.2f}–{max(r):.2f}; "
            f"faster {faster}/{len(r)}, p = {sign_test(faster, len(r)):.2g})")


def sign_test(k, n):
    """Two-sided p of k successes in n fair coin flips (the exact binomial sign test)."""
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(k, n - k) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def cpu():
    """The CPU model and its widest x86 vector ISA, from /proc/cpuinfo where there is one."""
    try:
        with open("/proc/cpuinfo") as f:
            info = f.read()
    except OSError:
        return platform.processor() or platform.machine()
    def field(name):
        return next((l.split(":", 1)[1].strip() for l in info.splitlines()
                     if l.split(":", 1)[0].strip() == name), None)

    model = field("model name") or platform.machine()
    flags = (field("flags") or "").split()
    isa = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    # A virtual machine may name only the vendor line ("AMD EPYC"): family and model tell
    # the generation (AMD family 25 model 1 is Zen 3, model 17 Zen 4; family 26 is Zen 5).
    family, number = field("cpu family"), field("model")
    generation = f", family {family} model {number}" if family and number else ""
    return f"{model}{generation} ({isa})"


def fmt(xs):
    return f"{statistics.median(xs):.0f} ({min(xs):.0f}–{max(xs):.0f})"


if __name__ == "__main__":
    main()
