"""Inference latency of the exported policy on CPU: PyTorch vs TorchScript vs ONNX Runtime, batch 1.

    .venv/bin/python benchmarks/bench_export_latency.py --iters=5000 --out=docs/results/export_latency.json
    .venv/bin/python benchmarks/bench_export_latency.py --policy=policies/grasp_cube_vision --iters=2000 \
        --out=docs/results/export_latency_vision.json     # the camera student: two 64x64 frames + state

One thread per backend (what the deployment loop uses); inputs are raw observations from the
policy's training distribution; p50 / p99 / mean over ``--iters`` calls after a warm-up.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import parser, write_json

ROOT = Path(__file__).resolve().parents[1]


def timeit(fn, inputs, iters: int, warmup: int = 200) -> dict:
    n = len(inputs[0])
    for i in range(warmup):
        fn(*(x[i % n] for x in inputs))
    t = np.empty(iters)
    for i in range(iters):
        args = [x[i % n] for x in inputs]
        t0 = time.perf_counter_ns()
        fn(*args)
        t[i] = time.perf_counter_ns() - t0
    t /= 1e3
    return {"p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99)), "mean_us": float(t.mean())}


def main() -> None:
    ap = parser(__doc__, json=False)
    ap.add_argument("--policy", default=str(ROOT / "policies" / "grasp_cube_ppo"))
    ap.add_argument("--iters", type=int, default=5000)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results" / "export_latency.json"))
    args = ap.parse_args()
    import torch

    from lerobot_grasp.deploy.export import (ExportedPolicy, vision_inputs, export_policy, load_policy,
                                             sample_observations, vision_reference_action)

    torch.set_num_threads(1)
    policy, _ = load_policy(args.policy)
    if policy.name == "grasp_vision":  # uint8 frames + state; PyTorch = LeRobot's preprocessing + select_action
        _names, inputs = vision_inputs(policy, n=64, seed=1)

        def pytorch(*xs):
            with torch.inference_mode():
                return vision_reference_action(policy, [x[None] for x in xs])[0]
    else:
        inputs = sample_observations(policy, n=256, seed=1)
        keys = policy.obs_keys

        def pytorch(s, e):
            with torch.inference_mode():
                return policy.select_action({keys[0]: torch.from_numpy(s[None]), keys[1]: torch.from_numpy(e[None])})[0].numpy()

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        meta = export_policy(args.policy, Path(tmp) / "export")
        results["pytorch_select_action"] = timeit(pytorch, inputs, args.iters)
        for backend in ("torchscript", "onnx"):
            results[backend] = timeit(ExportedPolicy(Path(tmp) / "export", backend), inputs, args.iters)
    out = {"iters": args.iters, "batch": 1, "threads": 1, "parity_max_abs_diff": meta["parity_max_abs_diff"],
           "results": results, "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                                            "torch": torch.__version__}}
    write_json(args.out, out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
