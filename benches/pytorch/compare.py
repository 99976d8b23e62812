"""Side-by-side CPU timing of PonNet: Burn (the `speed` example) vs PyTorch
(`ponnet_torch.py`), interleaved round by round in one session so that drift hits both.

    cargo build --release --example speed
    python benches/pytorch/compare.py [--rounds 3] [--bin target/release/examples/speed]

Prints a Markdown table (medians over rounds of each round's median, min–max over rounds,
ratio = Burn / PyTorch per round) and writes the raw JSON lines to --out.
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CASES = [  # (case, batch, size, reps)
    ("forward", 1, 224, 10),
    ("forward", 8, 224, 5),
    ("train", 8, 64, 5),
    ("train", 8, 96, 4),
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
    a = p.parse_args()
    cases = CASES
    if a.cases:
        want = set(a.cases.split(","))
        cases = [c for c in CASES if f"{c[0]}-{c[1]}-{c[2]}" in want]
    variants = a.variants.split(",")
    train_variants = a.train_variants.split(",")
    rows = {}  # key -> {"torch": [...], variant: [...]}
    with open(a.out, "w") as log:
        for r in range(a.rounds):
            for case, b, s, reps in cases:
                key = (case, b, s)
                entry = rows.setdefault(key, {})
                jobs = [("pytorch", [sys.executable, os.path.join(HERE, "ponnet_torch.py"),
                                     case, str(b), str(s), "--reps", str(reps)])]
                for v in (variants if case == "forward" else train_variants):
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
                    print(f"round {r} {case} b{b} {s}²: {name} {res['median_ms']:.1f} ms",
                          file=sys.stderr)
    print(f"\nMachine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; "
          f"{time.strftime('%Y-%m-%d')}; {a.rounds} interleaved rounds; ms = median of the "
          f"per-round medians (min–max over rounds).\n")
    names = [f"burn-{v}" for v in dict.fromkeys(variants + train_variants)]
    head = "| case | PyTorch | " + " | ".join(f"{n} | ratio" for n in names) + " |"
    print(head)
    print("|" + "---|" * (2 + 2 * len(names)))
    for (case, b, s), entry in rows.items():
        torch_ms = entry["pytorch"]
        cells = [f"{case} b{b} {s}²", fmt(torch_ms)]
        for n in names:
            if n not in entry:
                cells += ["–", "–"]
                continue
            ratios = [x / t for x, t in zip(entry[n], torch_ms)]
            cells += [fmt(entry[n]), f"{statistics.median(ratios):.2f}× "
                      f"({min(ratios):.2f}–{max(ratios):.2f})"]
        print("| " + " | ".join(cells) + " |")


def fmt(xs):
    return f"{statistics.median(xs):.0f} ({min(xs):.0f}–{max(xs):.0f})"


if __name__ == "__main__":
    main()
