"""benchmarks/device/: the wheel set is pinned by uv.lock and checked; the runner refuses to start without it."""

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEVICE = REPO / "benchmarks" / "device"


def fetch_wheels():
    spec = importlib.util.spec_from_file_location("fetch_wheels", DEVICE / "fetch_wheels.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(shutil.which("uv") is None, reason="uv not installed")
def test_every_device_wheel_is_pinned_by_the_lock_and_torch_is_not_carried():
    fw = fetch_wheels()
    names = fw.wanted_names()
    requirements = fw.pinned(names, fw.locked_versions())
    assert len(requirements) == len(names) and all("==" in r for r in requirements)
    assert not {"torch", "numpy", "jax", "triton"} & set(names)
    assert not any(n.startswith("nvidia") for n in names)


def test_check_names_a_missing_wheel_and_a_folder_over_the_limit(tmp_path, capsys):
    fw = fetch_wheels()
    (tmp_path / "six-1.17.0-py2.py3-none-any.whl").write_bytes(b"x" * 2**20)
    (tmp_path / f"{fw.project_name().replace('-', '_')}-0.2.0-py3-none-any.whl").write_bytes(b"x")
    assert fw.check(tmp_path, ["six==1.17.0"], limit_mib=64) == []
    problems = fw.check(tmp_path, ["six==1.17.0", "mujoco==4.0.1"], limit_mib=0.5)
    assert problems == ["missing mujoco==4.0.1", "1.0 MiB is over the 0.5 MiB a device call carries"]
    (tmp_path / "six-1.17.0-py2.py3-none-any.whl").unlink()
    assert fw.check(tmp_path, ["six==1.17.0"], limit_mib=64) == ["missing six==1.17.0"]


def test_runner_without_wheels_is_a_clear_error(tmp_path):
    assert subprocess.run(["bash", "-n", str(DEVICE / "run.sh")]).returncode == 0
    out = subprocess.run(["bash", str(DEVICE / "run.sh"), "benchmarks/bench_render.py"], cwd=REPO, text=True,
                         capture_output=True, env={"PATH": "/usr/bin:/bin", "WHEELS": str(tmp_path / "none"),
                                                   "OUT": str(tmp_path / "out")})
    assert out.returncode == 2 and "fetch_wheels.py" in out.stderr
