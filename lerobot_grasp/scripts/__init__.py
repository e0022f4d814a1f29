"""The command-line tools (``lerobot-grasp-*``).

Light on purpose (no torch or LeRobot at import): :mod:`lerobot_grasp.scripts.entry` answers
``--help`` before the tools import their stacks.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

#: The env types of this package (the hint of a missing ``--env.type``).
ENV_TYPES = ("grasp_cube", "stack_blocks")


def root_cause(exc: BaseException) -> BaseException:
    """The innermost cause (draccus wraps config validation errors in ParsingError)."""
    while exc.__cause__ is not None:
        exc = exc.__cause__
    return exc


# ---------------------------------------------------------------------------- command-line arguments
def flag_name(arg: str) -> str | None:
    """``"--env.type=x"`` -> ``"env.type"``; None for a value (not a ``--`` flag)."""
    if not arg.startswith("--"):
        return None
    return arg[2:].split("=", 1)[0]


def arg_value(args: Sequence[str], name: str) -> str | None:
    """The value of ``--name=V`` or ``--name V`` in ``args`` (the last one wins), else None."""
    value = None
    for i, arg in enumerate(args):
        if arg.startswith(f"--{name}="):
            value = arg.split("=", 1)[1]
        elif arg == f"--{name}" and i + 1 < len(args) and not args[i + 1].startswith("--"):
            value = args[i + 1]
    return value


def is_true(value: str | None) -> bool:
    return value is not None and value.strip().lower() in ("true", "1", "yes", "on")


def _config_env(path: str | os.PathLike) -> dict | None:
    """The ``env`` mapping of a YAML/JSON config file; None if it has none or cannot be read."""
    p = Path(path)
    try:
        text = p.read_text()
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception:  # noqa: BLE001  (unreadable or broken: the parser reports it)
        return None
    env = data.get("env") if isinstance(data, dict) else None
    return env if isinstance(env, dict) else None


def with_default_env_type(args: Sequence[str], defaults: dict[str, str],
                          config_files: Iterable[str | os.PathLike | None] = ()) -> list[str]:
    """``args`` plus ``--env.type=...`` (and the tool's other env defaults) where the env has no type.

    draccus refuses ``--env.curriculum_level=2`` alone ("Expected a dict with a 'type' key"):
    LeRobot's env config is a choice of types.  When ``--env.*`` flags (or a config file's ``env:``)
    come without a type, the tool's default env is meant: its type and the fields it sets
    (``defaults``, e.g. ``{"type": "grasp_cube", "action_mode": "ee_delta_pos_yaw"}``) are added,
    except those the command line or the config file set.  A config file naming ``env.type``
    (``--config_path``, a resumed run's ``train_config.json``) leaves ``args`` as they are.
    """
    args = list(args)
    given = {n for n in map(flag_name, args) if n and n.startswith("env.")}
    given.discard("env.discover_packages_path")  # LeRobot's plugin flag, not a field
    if "env.type" in given:
        return args
    files = [arg_value(args, "config_path"), *config_files]
    file_keys: set[str] = set()
    for f in files:
        env = _config_env(f) if f else None
        if env is None:
            continue
        if env.get("type"):
            return args
        file_keys |= {f"env.{k}" for k in env}
    if not given and not file_keys:
        return args
    extra = [f"--env.{k}={v}" for k, v in defaults.items() if f"env.{k}" not in given | file_keys]
    return extra + args


def policy_env_type(args: Sequence[str]) -> str | None:
    """The env type a local ``--policy.path`` directory was trained on (its ``train_config.json``)."""
    path = arg_value(args, "policy.path")
    if not path:
        return None
    env = _config_env(Path(path) / "train_config.json")
    env_type = env.get("type") if env else None
    return env_type if env_type in ENV_TYPES else None


def default_env(args: Sequence[str]) -> tuple[dict[str, str], list[Path]]:
    """The env that ``--env.*`` flags without ``--env.type`` mean (``lerobot-grasp-eval``, ``-record``).

    The ``--policy.path``'s env type, else grasp_cube; no config files besides ``--config_path``.
    Returns the ``defaults`` and ``config_files`` of :func:`with_default_env_type`.
    """
    return {"type": policy_env_type(args) or "grasp_cube"}, []


# ---------------------------------------------------------------------------- one-line errors
def safetensors_file(exc: BaseException) -> str | None:
    """The ``.safetensors`` file a SafetensorError was raised on (read from its traceback), if any."""
    found = None
    tb = exc.__traceback__
    while tb is not None:
        for value in tb.tb_frame.f_locals.values():
            if isinstance(value, (str, os.PathLike)) and str(value).endswith(".safetensors"):
                found = str(value)  # the innermost frame's wins
        tb = tb.tb_next
    return found


def _chain(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def user_error(exc: BaseException, errors: tuple[type[BaseException], ...] = ()) -> str | None:
    """The one-line message of a user error (bad flag, file, Hub, weights), None for a bug."""
    import draccus
    from safetensors import SafetensorError

    from lerobot_grasp.datasets.hub import HubError

    for e in _chain(exc):
        if isinstance(e, SafetensorError):
            path = safetensors_file(e) or "the weights file"
            return (f"{path}: not a valid safetensors file (truncated or corrupt: {e}); "
                    "re-download or re-export it")
    if isinstance(exc, HubError):
        return str(exc)
    if isinstance(exc, (ValueError, FileNotFoundError, draccus.utils.ParsingError, *errors)):
        msg = str(root_cause(exc))
        if "Expected a dict with a 'type' key" in msg and "EnvConfig" in msg:
            msg += "; add " + " or ".join(f"--env.type={t}" for t in ENV_TYPES)
        return msg
    return None


def run_cli(name: str, cli: Callable[[], object], errors: tuple[type[BaseException], ...] = (),
            default_env: Callable[[Sequence[str]], tuple[dict[str, str], list]] | None = None) -> None:
    """Run a CLI; user errors (bad flags, files, Hub, corrupt weights) exit with one ``name: error: ...`` line.

    ``default_env(args)``: the tool's default env (see :func:`default_env`), added to ``sys.argv``
    (LeRobot's parser reads it) when ``--env.*`` flags come without ``--env.type``.
    """
    if default_env is not None:
        sys.argv[1:] = with_default_env_type(sys.argv[1:], *default_env(sys.argv[1:]))
    try:
        cli()
    except Exception as exc:  # noqa: BLE001
        msg = user_error(exc, errors)
        if msg is None:
            raise
        raise SystemExit(f"{name}: error: {msg}") from None
