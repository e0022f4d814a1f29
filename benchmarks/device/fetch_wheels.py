"""Download the wheels the GPU machine lacks into ``.device_wheels/`` (carried by the device call).

    python benchmarks/device/fetch_wheels.py            # download + build + size check
    python benchmarks/device/fetch_wheels.py --check    # only check the folder (no network)

The GPU machine has no network: what it needs beyond its image travels with the call, in a
git-ignored folder of the checkout (64 MiB per call).  This script (stdlib only, run on your
machine from the repository root) takes the names in ``benchmarks/device/wheels.txt``, pins each
to its version in ``uv.lock`` (``uv export --frozen``), downloads exactly those wheels for
CPython 3.12 / manylinux x86_64 (``pip download --no-deps --only-binary=:all:``), builds the
project wheel (``uv build --wheel``), drops wheels no longer pinned, and checks that every pinned
wheel is there and that the folder fits the limit.  ``benchmarks/device/run.sh`` installs them on
the device.  Needs ``uv`` and ``pip`` (any Python's) on PATH.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
NAMES = Path(__file__).with_name("wheels.txt")
PLATFORMS = ["manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64",
             "linux_x86_64"]
LIMIT_MIB = 64


def normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def wanted_names(path: Path = NAMES) -> list[str]:
    names = [line.split("#", 1)[0].strip() for line in path.read_text().splitlines()]
    return [normalize(n) for n in names if n]


def locked_versions() -> dict[str, str]:
    """``name -> version`` of every package of uv.lock (all extras), as ``uv export`` writes them."""
    text = subprocess.run(["uv", "export", "--frozen", "--no-hashes", "--no-emit-project", "--all-extras",
                           "--no-header", "--no-annotate"], cwd=REPO, check=True, capture_output=True,
                          text=True).stdout
    pins: dict[str, str] = {}
    for line in text.splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)", line.strip())
        if m:
            pins.setdefault(normalize(m.group(1)), m.group(2))
    return pins


def pinned(names: list[str], pins: dict[str, str]) -> list[str]:
    missing = [n for n in names if n not in pins]
    if missing:
        raise SystemExit(f"not in uv.lock: {', '.join(missing)} (fix {NAMES.relative_to(REPO)} or the lock)")
    return [f"{n}=={pins[n]}" for n in names]


def wheel_key(path: Path) -> tuple[str, str]:
    """``(normalized name, version)`` of a wheel file name."""
    name, version = path.name.split("-")[:2]
    return normalize(name), version


def project_name() -> str:
    m = re.search(r'^name\s*=\s*"([^"]+)"', (REPO / "pyproject.toml").read_text(), re.M)
    return normalize(m.group(1))


def check(dest: Path, requirements: list[str], limit_mib: float) -> list[str]:
    """Problems of ``dest``: a pinned wheel missing, no project wheel, over the size limit."""
    have = {wheel_key(p) for p in dest.glob("*.whl")}
    problems = [f"missing {r}" for r in requirements if tuple(r.split("==")) not in have]
    if not any(name == project_name() for name, _ in have):
        problems.append(f"missing the project wheel ({project_name()}): run without --check")
    total = sum(p.stat().st_size for p in dest.glob("*.whl")) / 2**20
    print(f"{dest}: {len(have)} wheels, {total:.1f} MiB (limit {limit_mib:g} MiB)")
    if total > limit_mib:
        problems.append(f"{total:.1f} MiB is over the {limit_mib:g} MiB a device call carries")
    return problems


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dest", type=Path, default=REPO / ".device_wheels")
    p.add_argument("--check", action="store_true", help="only check --dest against the lock (no download)")
    p.add_argument("--add", nargs="*", default=[], metavar="NAME",
                   help="more packages of uv.lock for this call (e.g. datasets pyarrow for bench_act_demos.py)")
    p.add_argument("--python", default=None,
                   help="interpreter for `uv build` (default: .venv/bin/python if there, else this one)")
    p.add_argument("--limit-mib", type=float, default=LIMIT_MIB)
    args = p.parse_args()

    requirements = pinned(list(dict.fromkeys(wanted_names() + [normalize(n) for n in args.add])), locked_versions())
    dest = args.dest
    if not args.check:
        dest.mkdir(parents=True, exist_ok=True)
        keep = {tuple(r.split("==")) for r in requirements}
        for old in dest.glob("*.whl"):  # stale pins and the previous project wheel
            if wheel_key(old) not in keep:
                old.unlink()
        (dest / "requirements.txt").write_text("\n".join(requirements) + "\n")
        pip = [sys.executable, "-m", "pip"] if _has_pip(sys.executable) else [shutil.which("pip") or "pip"]
        subprocess.run([*pip, "download", "--no-deps", "--only-binary=:all:", "--python-version", "3.12",
                        "--implementation", "cp", *[a for plat in PLATFORMS for a in ("--platform", plat)],
                        "-d", str(dest), "-r", str(dest / "requirements.txt")], check=True)
        venv = REPO / ".venv" / "bin" / "python"
        python = args.python or (str(venv) if venv.exists() else sys.executable)
        subprocess.run(["uv", "build", "--wheel", "--python", python, "-o", str(dest)], cwd=REPO, check=True)
    problems = check(dest, requirements, args.limit_mib)
    for problem in problems:
        print("error:", problem, file=sys.stderr)
    sys.exit(1 if problems else 0)


def _has_pip(python: str) -> bool:
    return subprocess.run([python, "-m", "pip", "--version"], capture_output=True).returncode == 0


if __name__ == "__main__":
    main()
