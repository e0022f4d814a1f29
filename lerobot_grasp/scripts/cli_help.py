"""``--help`` of the ``lerobot-grasp-*`` tools: their own fields, defaults and one line each.

Printed by :mod:`lerobot_grasp.scripts.entry` before torch and LeRobot are imported (LeRobot's
parser needs both, several seconds, and lists every registered env type without field help).
``--help-all`` still prints LeRobot's full parser help.  tests/test_cli_help.py checks that
every flag here parses and that each default is the one the tool's config really has.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

from lerobot_grasp.eval import HELDOUT_SEED
from lerobot_grasp.scripts import ENV_TYPES, arg_value, policy_env_type

#: A default that is not checked against the config (machine- or policy-dependent).
UNCHECKED = object()


@dataclass(frozen=True)
class Opt:
    flag: str
    #: The value the tool's config holds when the flag is not given (a dict: per env type).
    default: object
    help: str
    #: How the default reads, where ``str(default)`` would not say it.
    shown: str | None = None

    def default_for(self, env_type: str) -> object:
        return self.default.get(env_type) if isinstance(self.default, dict) else self.default

    def shown_for(self, env_type: str) -> str:
        if self.shown is not None:
            return self.shown
        value = self.default_for(env_type)
        if isinstance(value, bool):
            return str(value).lower()
        if isinstance(value, list):
            return "[" + ",".join(map(str, value)) + "]"
        return "" if value == "" else str(value)


@dataclass(frozen=True)
class Tool:
    name: str
    summary: str
    config: str  # module:Class of the parsed config (tests/test_cli_help.py)
    examples: tuple[str, ...]
    sections: tuple[tuple[str, tuple[Opt, ...]], ...]
    #: Has an ``env`` (LeRobot env config) field: the env section follows ``--env.type``.
    env: bool = False
    footer: tuple[str, ...] = field(default_factory=tuple)

    def options(self, env_type: str = "grasp_cube", explicit_env_type: bool = False) -> list[Opt]:
        opts = [o for _, sec in self.sections for o in sec]
        return opts + (list(env_options(self.name, env_type, explicit_env_type)) if self.env else [])


ACTION_MODES = "joint_pos | joint_vel | ee_delta | ee_delta_pos | ee_delta_pos_yaw"


def env_options(tool: str, env_type: str, explicit_env_type: bool = False) -> tuple[Opt, ...]:
    """The env fields; ``explicit_env_type``: ``--env.type`` is on the command line."""
    # The task's default action mode; lerobot-grasp-train's own default env (no --env.type) sets its own.
    action_default = {"grasp_cube": "joint_pos", "stack_blocks": "ee_delta_pos_yaw"}
    if tool == "lerobot-grasp-train" and not explicit_env_type:
        action_default = "ee_delta_pos_yaw"
    opts = [
        Opt("env.type", env_type, "grasp_cube | stack_blocks (default grasp_cube, or the --policy.path's task)"),
        Opt("env.curriculum_level", 0, "level every episode starts at (grasp_cube 0-3, stack_blocks 0-2)"),
        Opt("env.action_mode", action_default, ACTION_MODES),
        Opt("env.obs_type", "state", "state (joints + object pose) | pixels_state (adds front + wrist cameras) | pixels (cameras + proprioception only)"),
        Opt("env.image_size", 128, "camera image side for obs_type=pixels_state / pixels [px]"),
        Opt("env.visual_randomization", "none", "lights, colours, cameras, pixel noise: none | train | heldout"),
        Opt("env.episode_length", {"grasp_cube": 125, "stack_blocks": 375}, "control steps per episode (25 Hz)"),
    ]
    if env_type == "stack_blocks":
        opts.append(Opt("env.intermediate_starts", False, "start some episodes mid-task (training)"))
    else:
        opts.append(Opt("env.randomization", "none", "domain randomisation: none | train | heldout"))
    opts.append(Opt("env.vectorization", "batched", "batched (one MuJoCo batch, C threads) | gym (one env each)"))
    return tuple(opts)


POLICY_PATH = Opt("policy.path", None, "a pretrained policy dir or Hub repo id", shown="")
POLICY_TYPE = Opt("policy.type", None, "or a weightless policy: grasp_expert | stack_expert", shown="")
POLICY_DEVICE = Opt("policy.device", UNCHECKED, "cpu | cuda | mps", shown="auto")
CONFIG_PATH = Opt("config_path", None, "a YAML/JSON file of these fields (flags override it)", shown="")

TOOLS: dict[str, Tool] = {}


def _tool(t: Tool) -> None:
    TOOLS[t.name] = t


_tool(Tool(
    "lerobot-grasp-train", "PPO on a lerobot_grasp task (grasp_ppo policy), in lerobot-train's CLI style.",
    "lerobot_grasp.scripts.train:TrainPPOConfig",
    ("lerobot-grasp-train --config_path=configs/grasp_cube_ppo_cpu.yaml --max_minutes=10 --output_dir=outputs/run1",
     "lerobot-grasp-train --output_dir=outputs/run1 --resume=true"),
    (
        ("run", (
            CONFIG_PATH,
            Opt("output_dir", None, "run folder (checkpoints, tensorboard)", shown="outputs/train/<date>_<env>_ppo"),
            Opt("resume", False, "continue the run in --output_dir"),
            Opt("num_envs", 2048, "parallel envs in one batched simulator"),
            Opt("max_iterations", 5000, "PPO iterations (num_envs x policy.num_steps_per_env env steps each)"),
            Opt("max_minutes", None, "wall-clock budget, stops after the iteration that crosses it"),
            Opt("seed", 1, "random seed"),
            Opt("save_freq", 50, "iterations between checkpoints"),
            Opt("eval_freq", 10, "iterations between held-out evaluations at the last level (0: never)"),
            Opt("eval_episodes", 100, "episodes of each evaluation"),
            Opt("target_success", None, "stop once evaluation success reaches it (0-1]"),
            Opt("num_threads", None, "MuJoCo threads (None: one per core)"),
            Opt("log_freq", 10, "iterations between log lines"),
            Opt("progress_bar", True, "tqdm progress bar"),
            Opt("dist_backend", None, "under torchrun: nccl | gloo (None: nccl on CUDA, else gloo)"),
            Opt("expert", None, "auxiliary behaviour cloning from a scripted expert (stack_expert)"),
            Opt("bc_coef", 0.0, "weight of that behaviour-cloning loss"),
        )),
        ("curriculum", (
            Opt("curriculum.enabled", True, "success-gated curriculum over the env's levels"),
            Opt("curriculum.success_threshold", 0.7, "success rate at a level that promotes to the next"),
            Opt("curriculum.min_episodes", 256, "episodes at a level before promotion"),
        )),
        ("policy (grasp_ppo)", (
            Opt("policy.path", None, "start from a pretrained grasp_ppo dir (e.g. behaviour-cloned)", shown=""),
            POLICY_DEVICE,
            Opt("policy.learning_rate", 3e-4, "Adam learning rate"),
            Opt("policy.num_steps_per_env", 24, "rollout steps per env per iteration"),
            Opt("policy.num_mini_batches", 4, "mini-batches per epoch"),
            Opt("policy.num_learning_epochs", 5, "epochs per iteration"),
            Opt("policy.actor_hidden_dims", [256, 128, 64], "actor MLP (critic: policy.critic_hidden_dims)"),
            Opt("policy.push_to_hub", False, "upload the last checkpoint (with policy.repo_id=user/name)"),
        )),
    ),
    env=True,
))

_tool(Tool(
    "lerobot-grasp-eval", "Success / grasp / lift / hold rates per curriculum level and under shift.",
    "lerobot_grasp.scripts.eval:EvalConfig",
    ("lerobot-grasp-eval --policy.path=policies/grasp_cube_ppo --suite=levels --n_episodes=50",
     "lerobot-grasp-eval --env.type=stack_blocks --policy.type=stack_expert --suite=levels"),
    (
        ("run", (
            POLICY_PATH, POLICY_TYPE, POLICY_DEVICE,
            Opt("suite", "all", "levels | generalization (grasp_cube) | all"),
            Opt("n_episodes", 100, "episodes per condition"),
            Opt("seed", HELDOUT_SEED, "seed of the first episode (held-out seeds)"),
            Opt("output_dir", "outputs/eval", "eval_info.json, report.md, eval.png"),
            Opt("num_threads", None, "MuJoCo threads (None: one per core)"),
        )),
    ),
    env=True,
))

_tool(Tool(
    "lerobot-grasp-record", "Rollouts of any policy as a LeRobotDataset v3 (crash-safe, resumable).",
    "lerobot_grasp.scripts.record:RecordConfig",
    ("lerobot-grasp-record --policy.type=grasp_expert --env.obs_type=pixels_state --num_episodes=20 "
     "--dataset.repo_id=me/demos",
     "lerobot-grasp-record ... --resume=true          # continue an interrupted recording"),
    (
        ("run", (
            POLICY_PATH, Opt("policy.type", None, "or a weightless policy: grasp_expert | stack_expert", shown=""),
            POLICY_DEVICE,
            Opt("num_episodes", 10, "episodes to record"),
            Opt("num_envs", 8, "episodes simulated at once (one round, committed atomically)"),
            Opt("seed", 0, "seed of the first episode"),
            Opt("levels", None, "curriculum level of each episode, cycled (None: env.curriculum_level)"),
            Opt("resume", False, "continue the recording in dataset.root"),
            Opt("push_to_hub", False, "upload it when done (HF_ENDPOINT / HF_TOKEN)"),
            Opt("num_threads", None, "MuJoCo threads (None: one per core)"),
            Opt("progress_bar", True, "tqdm progress bar"),
        )),
        ("dataset", (
            Opt("dataset.repo_id", "local/grasp_cube_rollouts", "user/name"),
            Opt("dataset.root", None, "local folder", shown="outputs/datasets/<repo_id>"),
            Opt("dataset.video", True, "cameras as video (false: PNG images in parquet)"),
            Opt("dataset.private", False, "private Hub repo"),
        )),
    ),
    env=True,
))

_tool(Tool(
    "lerobot-grasp-replay", "A recorded episode in Rerun (3D scene from the recorded states, videos, plots).",
    "lerobot_grasp.scripts.replay:ReplayConfig",
    ("lerobot-grasp-replay --dataset.root=datasets/grasp_cube_expert_cams --episode_index=0 --output=ep0.rrd",),
    (("run", (
        Opt("dataset.repo_id", "lerobot-grasp/grasp_cube_expert_cams", "user/name (downloaded without dataset.root)"),
        Opt("dataset.root", None, "local dataset folder", shown=""),
        Opt("episode_index", 0, "episode to replay"),
        Opt("output", None, "write this .rrd file (without it: spawn the Rerun viewer)", shown=""),
    )),),
))

_tool(Tool(
    "lerobot-grasp-push", "Upload a recorded dataset or a pretrained policy (with a model card) to the Hub.",
    "lerobot_grasp.scripts.push:PushConfig",
    ("lerobot-grasp-push --path=outputs/datasets/me/demos --repo_id=me/demos",),
    (("run", (
        Opt("path", None, "a dataset root (meta/info.json) or a pretrained policy dir (config.json)", shown=""),
        Opt("repo_id", None, "user/name", shown=""),
        Opt("repo_type", "auto", "auto | dataset | model"),
        Opt("private", False, "private Hub repo"),
    )),),
    footer=("Endpoint and token: HF_ENDPOINT / HF_TOKEN.",),
))

_tool(Tool(
    "lerobot-grasp-export", "A grasp_ppo policy as TorchScript + ONNX, parity-checked (for -deploy).",
    "lerobot_grasp.scripts.export:ExportConfig",
    ("lerobot-grasp-export --policy.path=policies/grasp_cube_ppo --output_dir=outputs/export",),
    (("run", (
        Opt("policy.path", "", "a LeRobot grasp_ppo pretrained dir"),
        Opt("output_dir", "outputs/export", "export folder"),
        Opt("formats", ["torchscript", "onnx"], "torchscript and/or onnx"),
    )),),
))

_tool(Tool(
    "lerobot-grasp-deploy", "Run an exported (or LeRobot) policy on a robot over ROS 2.",
    "lerobot_grasp.scripts.deploy:DeployConfig",
    ("lerobot-grasp-deploy --policy.path=outputs/export --source=mcap:run.mcap --dry_run_out=commands.mcap",),
    (("run", (
        Opt("policy.path", "", "a lerobot-grasp-export folder or a LeRobot grasp_ppo dir"),
        Opt("policy.backend", "torchscript", "torchscript | onnx (export folders)"),
        Opt("adapter.config", "configs/deploy_panda_ros2.yaml", "topics, joint names, limits"),
        Opt("source", "dds", "mcap:FILE | bag:PATH (replays) | dds (Cyclone DDS) | rclpy"),
        Opt("dry_run_out", None, "write the commands to this MCAP file instead of publishing", shown=""),
        Opt("rate_hz", 50.0, "command loop rate"),
        Opt("mode", "hold", "hold | interpolate (between 25 Hz policy steps)"),
        Opt("trigger", "message", "message (tick per joint state) | timer"),
        Opt("duration_s", None, "stop after this long (live sources)"),
        Opt("max_episodes", None, "stop after this many sim-bridge episodes"),
        Opt("episode_topic", None, "the sim bridge's episode topic (rehearsals)"),
        Opt("loopback", False, "DDS on 127.0.0.1 only"),
        Opt("strict", False, "refuse damaged recordings instead of salvaging"),
        Opt("stats_out", None, "JSON summary (latency, holds, errors)", shown=""),
        Opt("topic_wait_s", 10.0, "wait this long for the robot's topics"),
    )),),
))

_tool(Tool(
    "lerobot-grasp-convert", "A ROS 2 recording (MCAP / rosbag2) -> LeRobotDataset with the sim's feature names.",
    "lerobot_grasp.scripts.convert:ConvertConfig",
    ("lerobot-grasp-convert --input=run.mcap --repo_id=local/panda_real --root=datasets/panda_real",),
    (("run", (
        Opt("input", "", "the recording: .mcap, a rosbag2 folder or .db3"),
        Opt("root", "", "output dataset folder"),
        Opt("repo_id", "local/panda_ros2", "user/name"),
        Opt("adapter.config", "configs/deploy_panda_ros2.yaml", "topics, joint names, limits"),
        Opt("fps", 25, "dataset frame rate"),
        Opt("action_mode", "joint_pos", ACTION_MODES),
        Opt("task", "Grasp the red cube and lift it.", "task string of every episode"),
        Opt("episode_gap_s", 1.0, "a gap this long between messages starts a new episode"),
        Opt("image_size", 128, "camera image side [px]"),
        Opt("strict", False, "refuse damaged recordings instead of salvaging"),
    )),),
))

_tool(Tool(
    "lerobot-grasp-sim-bridge", "GraspCube in MuJoCo as a ROS 2 robot over DDS (deployment rehearsals).",
    "lerobot_grasp.scripts.sim_bridge:BridgeConfig",
    ("lerobot-grasp-sim-bridge --episodes=20 --seed=1000 --loopback=true --out=bridge.json",),
    (("run", (
        Opt("adapter_config", "configs/deploy_panda_ros2.yaml", "topics, joint names, limits"),
        Opt("action_mode", "ee_delta_pos_yaw", "the env's step/obs layout (commands are joint targets)"),
        Opt("curriculum_level", 3, "GraspCube level of the episodes"),
        Opt("episodes", 10, "episodes to run"),
        Opt("seed", 1000, "seed of the first episode"),
        Opt("rate_hz", 50.0, "joint-state publishing rate"),
        Opt("loopback", False, "DDS on 127.0.0.1 only"),
        Opt("wait_runner_s", 60.0, "wait this long for a runner to subscribe"),
        Opt("out", None, "JSON summary file", shown=""),
    )),),
))


_tool(Tool(
    "lerobot-grasp-env-server-config", "The lerobot-env-server YAML that serves a lerobot_grasp env.",
    "lerobot_grasp.scripts.env_server_config:EnvServerYamlConfig",
    ("lerobot-grasp-env-server-config --env.type=grasp_cube --output=outputs/grasp_cube_server.yaml",
     "lerobot-env-server --config_path=outputs/grasp_cube_server.yaml"),
    (("run", (
        Opt("output", "outputs/env_server.yaml", "where to write the YAML"),
        Opt("listen", ["tcp/127.0.0.1:7448"], "Zenoh endpoint(s) the server listens on"),
        Opt("deployment", None, "name clients find the server under (None: the env type)"),
        Opt("max_envs", 32, "most envs one session may run (a client's --eval.batch_size)"),
    )),),
    env=True,
))


_tool(Tool(
    "lerobot-grasp-distill", "DAgger: a camera-only grasp_vision student labelled by the state PPO teacher.",
    "lerobot_grasp.scripts.distill:DistillConfig",
    ("lerobot-grasp-distill --output_dir=outputs/distill/run1 --max_minutes=90",
     "lerobot-grasp-distill --output_dir=outputs/distill/run1 --resume=true"),
    (
        ("run", (
            CONFIG_PATH,
            Opt("output_dir", None, "run folder (checkpoints, data, history.json, learning_curve.png)",
                shown="outputs/distill/<date>"),
            Opt("resume", False, "continue the run in --output_dir exactly"),
            Opt("teacher_path", "policies/grasp_cube_ppo", "the state grasp_ppo teacher (dir or Hub repo id)"),
            Opt("num_envs", 32, "parallel envs; each iteration runs one episode in each"),
            Opt("iterations", 60, "DAgger iterations"),
            Opt("updates_per_iter", 100, "gradient steps on the aggregated buffer per iteration"),
            Opt("batch_size", 256, "samples per gradient step"),
            Opt("buffer_size", 150000, "frames the aggregated buffer keeps (oldest dropped first)"),
            Opt("beta_decay_iters", 8, "teacher-driven share of envs decays 1 -> beta_min over these iterations"),
            Opt("beta_min", 0.0, "floor of that share"),
            Opt("levels", [2, 3], "curriculum levels the episodes draw from"),
            Opt("seed", 0, "random seed"),
            Opt("max_minutes", None, "wall-clock budget (checkpoint, then stop; --resume continues)"),
            Opt("save_freq", 5, "iterations between checkpoints"),
            Opt("num_threads", None, "MuJoCo / torch threads (None: one per core)"),
        )),
        ("env (the student's: cameras + proprioception)", (
            Opt("env.type", "grasp_cube", "the task"),
            Opt("env.obs_type", "pixels", "must be pixels (front + wrist cameras + proprioception)"),
            Opt("env.image_size", 64, "camera image side [px]"),
            Opt("env.visual_randomization", "train", "none | train | heldout"),
            Opt("env.action_mode", "ee_delta_pos_yaw", "the teacher's action mode"),
        )),
        ("policy (grasp_vision)", (
            Opt("policy.conv_channels", [16, 32, 64, 64], "CNN channels per camera (3x3, stride 2)"),
            Opt("policy.num_keypoints", 32, "spatial-softmax keypoints per camera"),
            Opt("policy.learning_rate", 3e-4, "AdamW learning rate"),
            Opt("policy.augment_shift_px", 4, "random-shift augmentation [px]"),
            POLICY_DEVICE,
        )),
    ),
))


def selected_env_type(args: Sequence[str]) -> str:
    t = arg_value(args, "env.type") or policy_env_type(args) or "grasp_cube"
    return t if t in ENV_TYPES else "grasp_cube"


def render(name: str, args: Sequence[str] = ()) -> str:
    tool = TOOLS[name]
    env_type = selected_env_type(args)
    explicit = arg_value(args, "env.type") is not None
    lines = [f"usage: {name} [--FIELD=VALUE ...]", tool.summary, ""]
    lines += [f"  {e}" for e in tool.examples] + [""]
    sections = list(tool.sections)
    if tool.env:
        sections.append((f"env (--env.type={env_type})", env_options(name, env_type, explicit)))
    width = max(len(o.flag) for _, opts in sections for o in opts) + 4
    dwidth = min(26, max(len(o.shown_for(env_type)) for _, opts in sections for o in opts))
    for title, opts in sections:
        lines.append(f"{title}:")
        if title.startswith("env") and name != "lerobot-grasp-train":
            lines.append("  (action_mode, obs_type, image_size left unset: the --policy.path's, else these)")
        for o in opts:
            shown = o.shown_for(env_type)
            lines.append(f"{'  --' + o.flag:<{width}} {shown:<{dwidth}} {o.help}".rstrip())
    lines += ["", *tool.footer, f"{name} --help-all: every field (LeRobot's parser; slower)."]
    return "\n".join(lines)


def print_help_if_asked(name: str, args: Sequence[str]) -> None:
    """Print this tool's help and exit 0 on ``-h`` / ``--help``."""
    if "-h" in args or "--help" in args:
        print(render(name, args))
        sys.exit(0)
