"""What every benchmark shares: its standard options and its JSON file, stamped with where it ran.

    from _common import parser, write_json      # benchmarks/ is the script's folder: on sys.path

    p = parser(__doc__, repeats=3)              # --json (default on), --plot, --repeats, --seed
    args = p.parse_args()
    ...
    write_json(args.json, results)              # + "run_info": machine, versions, date, command

``run_info`` (:func:`run_info`): host, CPU model, usable cores, GPU (if torch is imported and sees
one), the versions of Python, numpy, MuJoCo, torch, LeRobot and lerobot_grasp, the UTC date and
the command line -- the same keys in every results file of docs/results/.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def parser(doc: str | None, *, json: bool = True, plot: bool = False, repeats: int | None = None,
           seed: int | None = None, **kwargs) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` described by ``doc``'s first line, with the options every benchmark names alike."""
    kwargs.setdefault("description", doc.strip().splitlines()[0] if doc else None)
    p = argparse.ArgumentParser(**kwargs)
    if json:
        p.add_argument("--json", type=Path, default=None, help="write the results here (with run_info)")
    if plot:
        p.add_argument("--plot", type=Path, default=None, help="write the figure here (PNG)")
    if repeats is not None:
        p.add_argument("--repeats", type=int, default=repeats, help="timed repeats (medians are reported)")
    if seed is not None:
        p.add_argument("--seed", type=int, default=seed)
    return p


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _version(dist: str) -> str | None:
    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def run_info() -> dict:
    """Where and how this process runs (see the module docstring)."""
    gpu = None
    torch = sys.modules.get("torch")  # never imported just for this (seconds)
    if torch is not None and torch.cuda.is_available():
        gpu = torch.cuda.get_device_name(0)
    return {
        "host": platform.node(),
        "cpu": cpu_model(),
        "usable_cores": usable_cores(),
        "cpus": os.cpu_count(),
        "gpu": gpu,
        "versions": {"python": platform.python_version(),
                     **{name: _version(dist) for name, dist in [
                         ("numpy", "numpy"), ("mujoco", "mujoco"), ("torch", "torch"), ("lerobot", "lerobot")]},
                     "lerobot_grasp": getattr(sys.modules.get("lerobot_grasp"), "__version__", None)
                     or _version("lerobot_env_grasp")},
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": shlex.join(["python", *sys.argv]),
    }


def write_json(path: Path | str | None, payload: dict) -> None:
    """``payload`` + ``run_info`` as JSON at ``path`` (atomically; folders made); nothing if ``path`` is None."""
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps({**payload, "run_info": run_info()}, indent=1, default=str))
    os.replace(tmp, path)
