"""Running and parsing the ``lerobot-grasp-*`` tools from tests.

``parse_config`` goes through a tool's own argument handling (its default env for ``--env.*``
flags without ``--env.type``, LeRobot's parser for the tools built on it, then ``validate()``)
without running the tool, in this process: a new interpreter costs ~10 s of torch/LeRobot import.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]


def run(name: str, *args: str, env: dict | None = None, timeout: int = 300, cwd=REPO) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / name), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env=dict(os.environ, MUJOCO_GL="egl", OMP_NUM_THREADS="1", **(env or {})))


def config_class(tool: str):
    from lerobot_grasp.scripts.cli_help import TOOLS

    module, cls = TOOLS[tool].config.split(":")
    mod = importlib.import_module(module)
    return mod, getattr(mod, cls)


def _clear_lerobot_parser_state() -> None:
    """LeRobot's parser keeps ``--config_path`` files' ``policy.path`` in module globals across calls."""
    from lerobot.configs import parser

    parser._config_path_args.clear()
    parser._config_yaml_overrides.clear()


def parse_config(tool: str, argv: list[str], validate: bool = True):
    """The config ``tool`` would run with for ``argv`` (raises what the tool would report)."""
    import draccus

    from lerobot_grasp.scripts import with_default_env_type

    mod, cls = config_class(tool)
    argv = list(argv)
    if hasattr(mod, "default_env"):
        argv = with_default_env_type(argv, *mod.default_env(argv))
    with mock.patch.object(sys, "argv", [tool, *argv]):  # LeRobot's parser and validate() read sys.argv
        if getattr(mod, "parser", None) is not None and hasattr(mod.parser, "wrap"):
            _clear_lerobot_parser_state()

            def identity(cfg):
                return cfg

            identity.__annotations__ = {"cfg": cls}
            cfg = mod.parser.wrap()(identity)()
        else:
            cfg = draccus.parse(config_class=cls, args=argv)
        if validate and hasattr(cfg, "validate"):
            cfg.validate()
    return cfg


def attr(obj, dotted: str):
    for name in dotted.split("."):
        obj = getattr(obj, name)
    return obj
