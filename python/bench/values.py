"""`Model.values` on 100k points against the command line's value kernel
(`idrag bench values`), on the same model and the same number of points.

    python3 python/bench/values.py [--model checkpoints/tables --shape 3] [--idrag PATH]

Prints the median seconds of each, and their ratio for float32 (read in place) and
float64 (converted once) input.
"""

import argparse
import json
import subprocess
import time

import numpy as np

import idrag


def median_seconds(call, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        call()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main():
    a = argparse.ArgumentParser()
    a.add_argument("--model", default="checkpoints/tables")
    a.add_argument("--shape", type=int, default=3)
    a.add_argument("--points", type=int, default=100_000)
    a.add_argument("--repeats", type=int, default=7)
    a.add_argument("--idrag", default="target/release/idrag")
    o = a.parse_args()
    cli = json.loads(subprocess.run(
        [o.idrag, "bench", "values", "--model", o.model, "--shape", str(o.shape),
         "--points", str(o.points), "--repeats", str(o.repeats), "--json"],
        check=True, capture_output=True, text=True).stdout)
    model = idrag.open(o.model, shape=o.shape)
    x64 = np.random.default_rng(0).uniform(-1, 1, (o.points, model.dim))
    x32 = x64.astype(np.float32)
    model.values(x32)  # the thread pool's start
    rows = {"cli kernel": cli["median_seconds"]}
    rows["Model.values, float32"] = median_seconds(lambda: model.values(x32), o.repeats)
    rows["Model.values, float64"] = median_seconds(lambda: model.values(x64), o.repeats)
    for name, s in rows.items():
        print(f"{name:<24} {s * 1e3:8.1f} ms   {s / rows['cli kernel']:.3f}x")


if __name__ == "__main__":
    main()
