"""Every shell command of README.md, docs/*.md and the CLIs' docstrings runs as written.

Each command is extracted from the fenced ```bash blocks (and the indented examples of
``lerobot_grasp/scripts/*.py``) and

* parsed by its tool's real parser (ours, LeRobot's, argparse, ``bash -n``), then validated as
  the tool validates it: the flags exist and the values are accepted;
* where it runs on a CPU in seconds, run in this process through the tool's ``main()``, with the
  sizes of :data:`SMALL` and the output paths moved to a temporary folder (:func:`shorten`).

Commands needing a GPU, torchrun, ROS 2 / DDS, or elided arguments (``...``, ``DIR``) are parsed
only.  The Hub is tests/hub_server.py: the repos the docs pull (``me/...``) are pushed to it first
from the shipped sample data.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from unittest import mock

import pytest

# Env, policy and robot types for LeRobot's parsers; imported at collection, before any test renders
# (importing triton after MuJoCo's EGL rendering in one process segfaults).
import lerobot_grasp.plugin  # noqa: F401
from cli_helpers import BIN, REPO, parse_config

DOC_FILES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SCRIPT_FILES = sorted((REPO / "lerobot_grasp" / "scripts").glob("*.py"))

#: Programs the docs may use, and how each is checked.
LEROBOT_CLIS = {  # LeRobot's own tools: module, config class
    "lerobot-eval": ("lerobot.scripts.lerobot_eval", "lerobot.configs.eval:EvalPipelineConfig"),
    "lerobot-train": ("lerobot.scripts.lerobot_train", "lerobot.configs.train:TrainPipelineConfig"),
    "lerobot-record": ("lerobot.scripts.lerobot_record", "lerobot.scripts.lerobot_record:RecordConfig"),
    "lerobot-rollout": ("lerobot.scripts.lerobot_rollout", "lerobot.rollout.configs:RolloutConfig"),
    "lerobot-teleoperate": ("lerobot.scripts.lerobot_teleoperate", "lerobot.scripts.lerobot_teleoperate:TeleoperateConfig"),
    "lerobot-env-server": ("lerobot.scripts.lerobot_env_server", "lerobot.scripts.lerobot_env_server:EnvServerLaunchConfig"),
}
OUR_MODULES = {f"lerobot-grasp-{m.replace('_', '-')}": m for m in
               ("train", "distill", "eval", "record", "replay", "push", "export", "deploy", "convert", "sim_bridge",
                "env_server_config")}

#: Small sizes for the runs: flag -> value, replacing the command's own.
SMALL = {
    "num_episodes": "1", "n_episodes": "1", "eval.n_episodes": "1", "eval.batch_size": "1",
    "max_iterations": "1", "num_envs": "1", "episodes": "1", "env.image_size": "32",
}
#: ... and added where the command leaves them at their (large) defaults.
ALWAYS = {
    "lerobot-grasp-eval": {"n_episodes": "1", "env.episode_length": "15"},
    "lerobot-grasp-record": {"num_episodes": "1", "num_envs": "1", "env.episode_length": "15", "progress_bar": "false"},
    "lerobot-grasp-train": {"max_iterations": "1", "num_envs": "8", "policy.num_steps_per_env": "4",
                            "policy.num_mini_batches": "1", "eval_freq": "0", "save_freq": "1",
                            "progress_bar": "false", "env.episode_length": "15"},
    "lerobot-eval": {"eval.n_episodes": "1", "eval.batch_size": "1", "env.episode_length": "15",
                     "env.render_height": "48", "env.render_width": "64"},
}
#: Default output folders (inside the checkout) of the tools, moved under the temporary folder.
DEFAULT_OUTPUTS = {"lerobot-grasp-eval": "output_dir", "lerobot-grasp-record": "dataset.root",
                   "lerobot-grasp-train": "output_dir", "lerobot-eval": "output_dir",
                   "lerobot-grasp-export": "output_dir", "lerobot-grasp-replay": "output"}
#: Flags whose value is a path the command writes: moved under the test's temporary folder.
OUTPUT_FLAGS = {"output_dir", "output", "out"}
OUTPUT_FLAGS_OF = {"lerobot-grasp-record": {"dataset.root"}, "lerobot-grasp-convert": {"root"}}
#: Commands run short (the rest are parsed): the CPU tools that finish in seconds.
RUNNABLE = {"lerobot-grasp-eval", "lerobot-grasp-record", "lerobot-grasp-replay", "lerobot-grasp-export",
            "lerobot-grasp-push", "lerobot-grasp-train", "lerobot-eval", "python-c"}
#: Hub repos the docs pull, pushed to the test Hub from the shipped data before the commands run.
HUB_REPOS = {("dataset", "me/demos"): REPO / "datasets" / "grasp_cube_expert_state",
             ("model", "me/grasp_cube_ppo"): REPO / "policies" / "grasp_cube_ppo"}


@dataclass
class Command:
    where: str  # file:line
    text: str
    env: dict[str, str] = field(default_factory=dict)
    argv: list[str] = field(default_factory=list)  # program first
    background: bool = False

    @property
    def program(self) -> str:
        prog = self.argv[0]
        if prog == "python" and self.argv[1:2] == ["-c"]:
            return "python-c"
        return prog

    @property
    def elided(self) -> bool:
        """Arguments left out (``...``, ``DIR``): the command is a fragment, parsed only."""
        return any(a == "..." or is_placeholder(a) for a in self.argv)


def is_placeholder(arg: str) -> bool:
    value = arg.split("=", 1)[1] if arg.startswith("--") and "=" in arg else None
    return value is not None and (value in ("...", "user/name") or re.fullmatch(r"[A-Z][A-Z_]*", value) is not None)


def split_command(where: str, line: str) -> Command | None:
    tokens = shlex.split(line, comments=True)
    if not tokens:
        return None
    cmd = Command(where, line)
    if tokens[-1] == "&":
        cmd.background = True
        tokens = tokens[:-1]
    while tokens and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", tokens[0]):
        k, v = tokens.pop(0).split("=", 1)
        cmd.env[k] = v
    cmd.argv = tokens
    return cmd


def _logical_lines(text: str) -> list[tuple[int, str]]:
    out, buf, start = [], "", None
    for i, raw in enumerate(text.splitlines()):
        line = raw.rstrip()
        if start is None:
            start = i
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        out.append((start, buf + line))
        buf, start = "", None
    return out


def extract() -> list[Command]:
    cmds = []
    for f in DOC_FILES:
        text = f.read_text()
        for m in re.finditer(r"^```bash\n(.*?)^```", text, re.S | re.M):
            first = text[: m.start(1)].count("\n") + 1
            for i, line in _logical_lines(m.group(1)):
                cmd = split_command(f"{f.relative_to(REPO)}:{first + i}", line)
                if cmd:
                    cmds.append(cmd)
    for f in SCRIPT_FILES:
        doc = f.read_text().split('"""')[1] if f.read_text().lstrip().startswith('"""') else ""
        doc = doc.replace("\\\\\n", "\\\n")  # a docstring's "\\" is one backslash
        for i, line in _logical_lines(doc):
            if re.match(r"\s{4}(lerobot-|torchrun |rerun )", line):
                cmd = split_command(f"{f.relative_to(REPO)}:{i + 1}", line.strip())
                if cmd:
                    cmds.append(cmd)
    return cmds


COMMANDS = extract()


def test_the_docs_have_commands_and_every_one_is_checked():
    assert len(COMMANDS) >= 40
    known = {*OUR_MODULES, *LEROBOT_CLIS, "torchrun", "bash", "python-c", "python", "rerun"}
    unknown = [(c.where, c.program) for c in COMMANDS if c.program not in known]
    assert not unknown, f"commands this test cannot check: {unknown}"
    wheres = {c.where.split(":")[0] for c in COMMANDS}
    assert {"README.md", "docs/DATASETS.md", "docs/DEPLOY.md", "docs/STACK_BLOCKS.md",
            "lerobot_grasp/scripts/eval.py"} <= wheres


# ------------------------------------------------------------------ parsing
def expand(argv: list[str]) -> list[list[str]]:
    """Doc notation: ``[--flag=v]`` optional (included), ``--mode=a|b`` alternatives (each one)."""
    variants = [[]]
    for a in argv:
        if a.startswith("[--") and a.endswith("]"):
            a = a[1:-1]
        if a.startswith("--") and "=" in a and "|" in a.split("=", 1)[1] and "[" not in a:
            flag, alts = a.split("=", 1)
            variants = [v + [f"{flag}={alt}"] for v in variants for alt in alts.split("|")]
        else:
            variants = [v + [a] for v in variants]
    return variants


#: Placeholders of required fields, and a real value to parse them with.
PLACEHOLDER_VALUES = {"--teleop.type=TELEOP": "--teleop.type=keyboard_ee"}


def concrete(args: list[str]) -> list[str]:
    args = [PLACEHOLDER_VALUES.get(a, a) for a in args]
    return [a for a in args if a != "..." and not is_placeholder(a)]


#: Tools that read ``--dataset.root`` (the others write it).
READS_DATASET_ROOT = {"lerobot-grasp-replay", "lerobot-train"}


def missing_inputs(args: list[str], prog: str = "") -> bool:
    """A path flag naming an output of an earlier doc step (``outputs/...``) or a user file."""
    for a in args:
        if a.startswith("--") and "=" in a:
            flag, value = a[2:].split("=", 1)
            reads = flag.endswith(("path", "input")) or (flag == "dataset.root" and prog in READS_DATASET_ROOT)
            if reads and not value.startswith("me/") and not (REPO / value).exists():
                return True
            if flag == "source" and ":" in value and not (REPO / value.split(":", 1)[1]).exists():
                return True
    return False


#: Flags that need a running ``lerobot-env-server`` (its client connects while parsing): parsed without
#: them, not run (tests/test_env_server.py runs a server).
NEEDS_SERVER = ("env.server.endpoint", "robot.env.server.endpoint")


def stand_in(arg: str, server_yaml: Path, prog: str) -> str | None:
    """An output of an earlier doc step (``outputs/...``), replaced for parsing by what it would be:
    a grasp_ppo policy dir (LeRobot's tools load ``--policy.path`` while parsing; ours parse without it),
    or a server YAML that ``lerobot-grasp-env-server-config`` wrote.  None: drop the flag (it needs a
    running server)."""
    if not arg.startswith("--") or "=" not in arg:
        return arg
    flag, value = arg[2:].split("=", 1)
    if flag in NEEDS_SERVER:
        return None
    if value.startswith("outputs/") and not (REPO / value).exists():
        if flag == "config_path" and value.endswith(".yaml"):
            return f"--{flag}={server_yaml}"
        if flag == "policy.path" and prog in LEROBOT_CLIS:
            return f"--{flag}={REPO / 'policies' / 'grasp_cube_ppo'}"
    return arg


@pytest.fixture(scope="module")
def server_yaml(tmp_path_factory):
    """What ``lerobot-grasp-env-server-config`` writes (the docs serve it with ``lerobot-env-server``)."""
    from lerobot_grasp.scripts import env_server_config

    out = tmp_path_factory.mktemp("server") / "server.yaml"
    with mock.patch.object(sys, "argv", ["lerobot-grasp-env-server-config", "--env.type=grasp_cube",
                                         f"--output={out}"]):
        env_server_config.main()
    assert out.is_file()
    return out


def parse_lerobot(program: str, args: list[str], validate: bool):
    import importlib

    from cli_helpers import _clear_lerobot_parser_state

    module, target = LEROBOT_CLIS[program]
    mod_name, cls_name = target.split(":")
    cls = getattr(importlib.import_module(mod_name), cls_name)
    from lerobot.configs import parser

    def identity(cfg):
        return cfg

    identity.__annotations__ = {"cfg": cls}
    with mock.patch.object(sys, "argv", [program, *args]):
        _clear_lerobot_parser_state()
        cfg = parser.wrap()(identity)()
        if validate and hasattr(cfg, "validate"):
            cfg.validate()
    return cfg


@pytest.fixture(scope="module")
def hub_repos():
    from lerobot_grasp.datasets.hub import push_dataset, push_policy

    for (kind, repo_id), path in HUB_REPOS.items():
        push_dataset(repo_id, path) if kind == "dataset" else push_policy(path, repo_id)


def check_parses(cmd: Command, server_yaml: Path) -> None:
    prog, args = cmd.program, cmd.argv[1:]
    if prog == "torchrun":
        inner = next(i for i, a in enumerate(args) if "lerobot-grasp-train" in a)
        assert all(a.startswith("--") or a == "$(which" for a in args[:inner]), cmd.text
        args, prog = args[inner + 1:], "lerobot-grasp-train"
    if prog == "bash":
        script = REPO / args[0]
        assert script.is_file(), cmd.text
        assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
        return
    if prog == "rerun":
        assert (BIN / "rerun").exists() or shutil.which("rerun"), "the rerun viewer is not installed"
        return
    if prog == "python-c":
        compile(args[1], cmd.where, "exec")
        return
    if prog == "python":
        script = REPO / args[0]
        out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=REPO,
                             timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        for a in args[1:]:
            assert a.split("=")[0] in out.stdout, f"{a} is not a flag of {args[0]}"
        return
    for variant in expand(args):
        validate = not cmd.elided and not missing_inputs(variant, prog)
        argv = [s for s in (stand_in(a, server_yaml, prog) for a in concrete(variant)) if s is not None]
        if prog in LEROBOT_CLIS:
            parse_lerobot(prog, argv, validate)
        else:
            parse_config(prog, argv, validate=validate)


@pytest.mark.parametrize("cmd", COMMANDS, ids=[c.where for c in COMMANDS])
def test_command_parses(cmd, hub_repos, server_yaml, monkeypatch):
    monkeypatch.chdir(REPO)
    check_parses(cmd, server_yaml)


# ------------------------------------------------------------------ short runs
def flags(argv: list[str]) -> dict[str, str]:
    return dict(a[2:].split("=", 1) for a in argv if a.startswith("--") and "=" in a)


def shorten(cmd: Command, tmp: Path) -> list[str]:
    """The command with small sizes and its outputs under ``tmp``."""
    prog, args = cmd.program, cmd.argv[1:]
    small = {**SMALL, **ALWAYS.get(prog, {})}
    out = []
    for a in args:
        if a.startswith("--") and "=" in a:
            flag, value = a[2:].split("=", 1)
            if flag == "max_minutes":
                continue
            if flag in OUTPUT_FLAGS | OUTPUT_FLAGS_OF.get(prog, set()):
                value = str(tmp / flag.replace(".", "_") / Path(value).name)
            a = f"--{flag}={small.get(flag, value)}"
        out.append(a)
    have = flags(out)
    extra = dict(ALWAYS.get(prog, {}))
    if prog in DEFAULT_OUTPUTS:
        extra[DEFAULT_OUTPUTS[prog]] = str(tmp / "out" / ("out.rrd" if prog == "lerobot-grasp-replay" else "dir"))
    return out + [f"--{k}={v}" for k, v in extra.items() if k not in have]


def runnable(cmd: Command) -> bool:
    if cmd.program not in RUNNABLE or cmd.elided or cmd.background or cmd.env:
        return False
    if "--resume=true" in cmd.argv:  # continues an earlier run
        return False
    if any(a.startswith(tuple(f"--{f}=" for f in NEEDS_SERVER)) for a in cmd.argv):
        return False
    args = cmd.argv[1:]
    if any(a.startswith("[") for a in args) or missing_inputs(args, cmd.program):
        return False
    return "--policy.device=cuda" not in args  # GPU commands are parsed only


_seen: set[str] = set()
RUNS = []
for _c in COMMANDS:
    if runnable(_c) and _c.text.strip() not in _seen:
        _seen.add(_c.text.strip())
        RUNS.append(_c)


def run_in_process(prog: str, args: list[str]) -> None:
    import importlib

    if prog == "python-c":
        exec(compile(args[1], "<doc>", "exec"), {"__name__": "__doc_command__"})
        return
    module = LEROBOT_CLIS[prog][0] if prog in LEROBOT_CLIS else f"lerobot_grasp.scripts.{OUR_MODULES[prog]}"
    with mock.patch.object(sys, "argv", [prog, *args]):
        if prog in LEROBOT_CLIS:
            from cli_helpers import _clear_lerobot_parser_state

            _clear_lerobot_parser_state()
        try:
            importlib.import_module(module).main()
        except SystemExit as exc:
            assert exc.code in (0, None), f"{prog} exited with {exc.code!r}"


def test_runs_cover_each_runnable_tool():
    assert {c.program for c in RUNS} >= {"lerobot-grasp-eval", "lerobot-grasp-record", "lerobot-grasp-replay",
                                          "lerobot-grasp-export", "lerobot-grasp-push", "lerobot-grasp-train",
                                          "lerobot-eval", "python-c"}


@pytest.mark.parametrize("cmd", RUNS, ids=[c.where for c in RUNS])
def test_command_runs_short(cmd, hub_repos, tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)
    before = (REPO / "outputs").exists()
    args = shorten(cmd, tmp_path)
    run_in_process(cmd.program, args if cmd.program != "python-c" else cmd.argv[1:])
    if not before:
        assert not (REPO / "outputs").exists(), f"{cmd.where} wrote into the checkout's outputs/"
    if cmd.program in PRODUCES:
        assert list(tmp_path.rglob(PRODUCES[cmd.program])), f"{cmd.where}: no {PRODUCES[cmd.program]} written"
    if cmd.program == "lerobot-grasp-push":
        from conftest import HUB

        repo_id = flags(cmd.argv)["repo_id"]
        assert any(rid == repo_id and repo.commits for (_, rid), repo in HUB.hub.repos.items())


#: What each short run leaves under its temporary folder.
PRODUCES = {"lerobot-grasp-eval": "eval_info.json", "lerobot-eval": "eval_info.json",
            "lerobot-grasp-record": "meta/info.json", "lerobot-grasp-train": "checkpoints/last/pretrained_model/*.safetensors",
            "lerobot-grasp-replay": "*.rrd", "lerobot-grasp-export": "export.json"}
