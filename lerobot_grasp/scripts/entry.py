"""Console entry points of the ``lerobot-grasp-*`` tools.

``-h`` / ``--help`` is answered here from :mod:`lerobot_grasp.scripts.cli_help`, before a tool
imports torch and LeRobot (seconds); ``--help-all`` runs the tool's own parser help instead.
"""

from __future__ import annotations

import importlib
import sys


def _run(name: str, module: str) -> None:
    args = sys.argv[1:]
    if "--help-all" in args:
        sys.argv[1:] = ["--help" if a == "--help-all" else a for a in args]
    else:
        from lerobot_grasp.scripts.cli_help import print_help_if_asked

        print_help_if_asked(name, args)
    try:
        importlib.import_module(f"lerobot_grasp.scripts.{module}").main()
    except ModuleNotFoundError as exc:
        extra = _EXTRAS.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        raise SystemExit(
            f"{name}: error: {exc.name} is not installed; it comes with the {extra!r} extra: "
            f"pip install 'lerobot_env_grasp[{extra}]'"
        ) from None


#: Optional dependencies -> the extra of pyproject.toml that installs them.
_EXTRAS = {
    "mcap": "deploy", "mcap_ros2": "deploy", "rosbags": "deploy", "cyclonedds": "deploy",
    "onnx": "deploy", "onnxruntime": "deploy", "onnxscript": "deploy", "zenoh": "remote",
    "pynput": "teleop", "pygame": "teleop", "hid": "teleop", "diffusers": "diffusion",
}


def train() -> None:
    _run("lerobot-grasp-train", "train")


def distill() -> None:
    _run("lerobot-grasp-distill", "distill")


def eval() -> None:  # noqa: A001  (the tool's name)
    _run("lerobot-grasp-eval", "eval")


def record() -> None:
    _run("lerobot-grasp-record", "record")


def replay() -> None:
    _run("lerobot-grasp-replay", "replay")


def push() -> None:
    _run("lerobot-grasp-push", "push")


def export() -> None:
    _run("lerobot-grasp-export", "export")


def deploy() -> None:
    _run("lerobot-grasp-deploy", "deploy")


def convert() -> None:
    _run("lerobot-grasp-convert", "convert")


def sim_bridge() -> None:
    _run("lerobot-grasp-sim-bridge", "sim_bridge")


def env_server_config() -> None:
    _run("lerobot-grasp-env-server-config", "env_server_config")
