"""What a new user hits first: env flags without --env.type, corrupt weights, CPU-only hosts,
--help, and the video decoder's fallback -- through the real CLIs."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import draccus
import pytest

# LeRobot (torch, torchvision -> triton) is imported at collection, before any test renders: importing
# triton after MuJoCo's EGL rendering in the same process segfaults (torch 2.15, mujoco 4).
import lerobot_grasp.plugin  # noqa: F401
from cli_helpers import REPO, attr, config_class, parse_config, run

PPO = REPO / "policies" / "grasp_cube_ppo"
STACK_PPO = REPO / "policies" / "stack_blocks_ppo"
TOOLS = ("train", "distill", "eval", "record", "replay", "push", "export", "deploy", "convert", "sim-bridge", "env-server-config")


# ------------------------------------------------------------------ --env.* without --env.type
@pytest.mark.parametrize("tool, extra, env_cls, action_mode", [
    ("lerobot-grasp-train", [], "GraspCubeEnv", "ee_delta_pos_yaw"),  # train's default env keeps its action mode
    ("lerobot-grasp-eval", ["--policy.type=grasp_expert"], "GraspCubeEnv", "joint_pos"),
    ("lerobot-grasp-record", ["--policy.type=grasp_expert"], "GraspCubeEnv", "joint_pos"),
    ("lerobot-grasp-eval", [f"--policy.path={STACK_PPO}"], "StackBlocksEnv", "ee_delta_pos_yaw"),  # the policy's task
])
def test_env_flags_without_env_type_mean_the_default_env(tool, extra, env_cls, action_mode):
    cfg = parse_config(tool, ["--env.curriculum_level=2", *extra])
    assert type(cfg.env).__name__ == env_cls
    assert cfg.env.curriculum_level == 2 and cfg.env.action_mode == action_mode


def test_env_type_from_a_config_file_or_a_resumed_run_is_kept(tmp_path):
    cfg = parse_config("lerobot-grasp-train", ["--config_path=configs/stack_blocks_ppo_cpu.yaml",
                                               "--env.curriculum_level=1"], validate=False)
    assert cfg.env.type == "stack_blocks" and cfg.env.curriculum_level == 1
    # a config file whose env has no type: the default type is added, its fields kept
    (tmp_path / "c.yaml").write_text("env:\n  action_mode: joint_pos\n  curriculum_level: 3\nnum_envs: 4\n")
    cfg = parse_config("lerobot-grasp-train", [f"--config_path={tmp_path / 'c.yaml'}"], validate=False)
    assert cfg.env.type == "grasp_cube" and cfg.env.action_mode == "joint_pos" and cfg.env.curriculum_level == 3
    # --resume=true: the saved run names its env, --env.* flags are not re-typed to grasp_cube
    from lerobot_grasp.scripts.train import default_env

    saved = tmp_path / "run" / "checkpoints" / "last" / "pretrained_model"
    saved.mkdir(parents=True)
    shutil.copy(STACK_PPO / "train_config.json", saved / "train_config.json")
    from lerobot_grasp.scripts import with_default_env_type

    args = [f"--output_dir={tmp_path / 'run'}", "--resume=true", "--env.curriculum_level=1"]
    assert with_default_env_type(args, *default_env(args)) == args


def test_missing_env_type_error_names_the_flag_to_add():
    from lerobot_grasp.scripts import user_error

    _, cls = config_class("lerobot-grasp-eval")
    with pytest.raises(draccus.utils.ParsingError) as err:  # draccus on its own, no default added
        draccus.parse(config_class=cls, args=["--env.curriculum_level=2"])
    msg = user_error(err.value)
    assert "Expected a dict with a 'type' key" in msg
    assert msg.endswith("add --env.type=grasp_cube or --env.type=stack_blocks") and "\n" not in msg


def test_eval_cli_runs_with_env_flags_and_no_env_type(tmp_path):
    out = tmp_path / "eval"
    proc = run("lerobot-grasp-eval", "--env.curriculum_level=2", "--env.episode_length=10", "--policy.type=grasp_expert",
               "--suite=levels", "--n_episodes=1", f"--output_dir={out}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["env"] == "grasp_cube" and len(info["suites"]["levels"]) == 4


# ------------------------------------------------------------------ corrupt weights
@pytest.fixture(scope="module")
def corrupt_policies(tmp_path_factory):
    root = tmp_path_factory.mktemp("corrupt")
    truncated, garbage = root / "truncated", root / "garbage"
    for d in (truncated, garbage):
        shutil.copytree(PPO, d)
    weights = (PPO / "model.safetensors").read_bytes()
    (truncated / "model.safetensors").write_bytes(weights[: len(weights) // 2])
    (garbage / "model.safetensors").write_text("<html>404: this is what a failed download saves</html>\n")
    return truncated, garbage


@pytest.mark.parametrize("tool, which", [("lerobot-grasp-eval", 0), ("lerobot-grasp-export", 0),
                                         ("lerobot-grasp-export", 1)])
def test_corrupt_safetensors_is_one_error_line_naming_the_file(corrupt_policies, tmp_path, tool, which):
    policy = corrupt_policies[which]
    extra = ["--n_episodes=1", "--suite=levels"] if tool == "lerobot-grasp-eval" else []
    proc = run(tool, f"--policy.path={policy}", f"--output_dir={tmp_path / 'out'}", *extra)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    errors = [line for line in proc.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, proc.stderr[-3000:]
    assert errors[0].startswith(f"{tool}: error: {policy / 'model.safetensors'}: not a valid safetensors file")
    assert "re-download or re-export it" in errors[0]
    assert not (tmp_path / "out" / "policy.pt").exists()


# ------------------------------------------------------------------ processors on a CPU-only host
LOAD_PROCESSORS = """
import json, sys, torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import make_pre_post_processors
import lerobot_grasp.plugin
assert not torch.cuda.is_available()
for d in sys.argv[1:]:
    cfg = PreTrainedConfig.from_pretrained(d)
    pre, post = make_pre_post_processors(cfg, pretrained_path=d)  # no device override: as saved
    obs = {k: torch.randn(f.shape) for k, f in cfg.input_features.items()}
    batch = pre(obs)
    action = post(torch.zeros(1, cfg.output_features["action"].shape[0]))
    print(json.dumps({"dir": d, "shapes": {k: list(v.shape) for k, v in batch.items() if torch.is_tensor(v)},
                      "devices": sorted({str(v.device) for v in batch.values() if torch.is_tensor(v)}),
                      "action": [list(action.shape), str(action.device)]}))
"""


def test_shipped_processors_load_and_run_without_cuda():
    dirs = sorted(p for p in (REPO / "policies").iterdir() if (p / "policy_preprocessor.json").exists())
    assert len(dirs) >= 2
    for d in dirs:  # every shipped device step says cpu (LeRobot sets the runtime device at load)
        for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
            steps = json.loads((d / name).read_text())["steps"]
            assert [s["config"]["device"] for s in steps if s["registry_name"] == "device_processor"] == ["cpu"]
    proc = subprocess.run([sys.executable, "-c", LOAD_PROCESSORS, *map(str, dirs)], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ, CUDA_VISIBLE_DEVICES=""))
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["dir"] for r in results] == list(map(str, dirs))
    for r in results:
        cfg = json.loads((Path(r["dir"]) / "config.json").read_text())
        for key, feat in cfg["input_features"].items():
            assert r["shapes"][key] == [1, *feat["shape"]]  # batched
        assert r["devices"] == ["cpu"] and r["action"][1] == "cpu"


def test_trainer_saves_processors_on_cpu_whatever_the_training_device(tmp_path):
    from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig
    from lerobot_grasp.policies.grasp_ppo.processor_grasp_ppo import make_grasp_ppo_pre_post_processors
    from lerobot_grasp.scripts.train import portable_config

    cfg = GraspPPOConfig()
    cfg.device = "cuda"  # as on the GPU machine
    for proc in make_grasp_ppo_pre_post_processors(portable_config(cfg)):
        proc.save_pretrained(tmp_path)
    assert cfg.device == "cuda"  # the training config is not changed
    for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
        steps = json.loads((tmp_path / name).read_text())["steps"]
        assert [s["config"]["device"] for s in steps if s["registry_name"] == "device_processor"] == ["cpu"]


# ------------------------------------------------------------------ --help
@pytest.mark.parametrize("tool", TOOLS)
def test_help_lists_the_tools_own_fields_with_defaults(tool):
    from lerobot_grasp.scripts.cli_help import TOOLS as SPECS

    name = f"lerobot-grasp-{tool}"
    proc = run(name, "--help", timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == f"usage: {name} [--FIELD=VALUE ...]" and len(lines) < 60
    assert "envhub" not in proc.stdout and "libero" not in proc.stdout  # not every LeRobot env type
    for opt in SPECS[name].options():
        row = next(line for line in lines if line.split()[:1] == [f"--{opt.flag}"])
        assert opt.shown_for("grasp_cube") in row and opt.help in row
    if tool == "train":
        for flag, default in (("num_envs", "2048"), ("max_minutes", "None"), ("env.type", "grasp_cube")):
            assert next(line for line in lines if line.split()[:1] == [f"--{flag}"]).split()[1] == default


def test_help_follows_the_env_type():
    proc = run("lerobot-grasp-eval", "--help", "--env.type=stack_blocks", timeout=60)
    row = next(line for line in proc.stdout.splitlines() if "--env.episode_length" in line)
    assert row.split()[1] == "375" and "--env.intermediate_starts" in proc.stdout
    assert "--env.randomization" not in proc.stdout


@pytest.mark.parametrize("tool", [f"lerobot-grasp-{t}" for t in TOOLS])
def test_help_defaults_are_the_configs_defaults(tool):
    """Every flag of the help parses, and each default shown is the one the tool really uses."""
    from lerobot_grasp.scripts import ENV_TYPES
    from lerobot_grasp.scripts.cli_help import TOOLS as SPECS, UNCHECKED

    spec = SPECS[tool]
    cases = [("grasp_cube", False), *((t, True) for t in ENV_TYPES)] if spec.env else [("grasp_cube", False)]
    for env_type, explicit in cases:
        argv = [f"--env.type={env_type}"] if explicit else []
        cfg = parse_config(tool, argv, validate=False)
        for opt in spec.options(env_type, explicit_env_type=explicit):
            if opt.default is UNCHECKED or opt.flag == "config_path" or opt.flag.endswith(".path") \
                    or (opt.flag == "policy.type" and cfg.policy is None):
                continue
            value = attr(cfg, opt.flag)
            want = opt.default_for(env_type)
            assert (str(value) if want is not None and not isinstance(want, (bool, int, float, list)) else value) \
                == want, (tool, opt.flag)
            if want is not None:  # the flag exists and takes the value as the help writes it
                again = parse_config(tool, [*argv, f"--{opt.flag}={opt.shown_for(env_type)}"], validate=False)
                assert attr(again, opt.flag) == value, (tool, opt.flag)


# ------------------------------------------------------------------ video decoder
def test_record_with_cameras_says_the_decoder_in_one_line(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "ds"
    proc = run("lerobot-grasp-record", "--env.type=grasp_cube", "--policy.type=grasp_expert",
               "--env.obs_type=pixels_state", "--env.image_size=64", "--num_episodes=1", "--num_envs=1",
               "--env.episode_length=20", "--dataset.repo_id=test/decoder", f"--dataset.root={root}",
               "--progress_bar=false")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    torchcodec = [line for line in proc.stderr.splitlines() if "torchcodec" in line.lower()]
    assert len(torchcodec) <= 1, torchcodec
    from lerobot_grasp.datasets.video import video_backend

    ds = LeRobotDataset("test/decoder", root=root, video_backend=video_backend())
    assert ds.num_frames == 20 and tuple(ds[5]["observation.images.front"].shape) == (3, 64, 64)


def test_a_missing_optional_dependency_names_its_extra(tmp_path):
    """Without the [deploy] extra, a deploy tool says which extra to install (one line, no traceback)."""
    blocker = tmp_path / "no_mcap"
    blocker.mkdir()
    (blocker / "mcap.py").write_text("raise ModuleNotFoundError(\"No module named 'mcap'\", name='mcap')\n")
    env = dict(os.environ, PYTHONPATH=str(blocker), MUJOCO_GL="egl")
    (tmp_path / "x.mcap").write_bytes(b"\x89MCAP0\r\n")
    proc = subprocess.run(
        [str(Path(sys.executable).parent / "lerobot-grasp-convert"), f"--input={tmp_path / 'x.mcap'}",
         f"--root={tmp_path / 'out'}"], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode != 0
    assert "pip install 'lerobot_env_grasp[deploy]'" in proc.stderr and "Traceback" not in proc.stderr
