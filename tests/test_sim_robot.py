"""The sim as a LeRobot robot (``--robot.type=sim --robot.env.type=grasp_cube|stack_blocks``), for real.

LeRobot 0.7.1's own CLIs in subprocesses, real MuJoCo, tiny episode counts:

* ``lerobot-rollout`` runs the shipped PPO policies (episodic strategy: it records a dataset);
* ``lerobot-rollout`` records the scripted expert (``policies/grasp_expert``) as a LeRobotDataset that
  our replay and ``lerobot-train`` (grasp_ppo BC config, tiny ACT) read;
* human teleoperation of the end effector: ``--teleop.type=grasp_keyboard_ee`` (real X key events
  under Xvfb + xdotool when installed; synthetic events in-process through LeRobot's teleop loop
  otherwise) and ``--teleop.type=grasp_gamepad`` (a virtual SDL game controller read by LeRobot's own
  gamepad reader), with the hand moving the commanded way in MuJoCo.
"""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, MUJOCO_GL="egl")
ENV.pop("DISPLAY", None)  # headless unless a test gives one

# lerobot-rollout: one frame per control step at the sims' 25 Hz; no "return to the start pose" moves
# (LeRobot's takes the state's *.pos entries as joint targets, which a Cartesian sim robot does not take).
ROLLOUT = ["--fps=25", "--strategy.type=episodic", "--strategy.reset_to_initial_position=false",
           "--return_to_initial_position=false", "--dataset.fps=25", "--dataset.reset_time_s=0",
           "--dataset.push_to_hub=false", "--play_sounds=false", "--device=cpu"]


def run(name, *args, timeout=600, env=None):
    proc = subprocess.run([str(BIN / name), *args], capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          env=env or ENV)
    assert proc.returncode == 0, f"{name} failed:\n{proc.stderr[-4000:]}"
    return proc


def frames(root: Path):
    """(info, per-episode dict of stacked columns) of a LeRobot dataset on disk."""
    import pandas as pd

    info = json.loads((root / "meta" / "info.json").read_text())
    df = pd.concat(pd.read_parquet(f) for f in sorted((root / "data").rglob("*.parquet")))
    eps = {}
    for e, g in df.groupby("episode_index"):
        eps[int(e)] = {k: np.stack(g[k].to_numpy()) for k in ("observation.state", "action")}
    return info, eps


def column(info, ep, name):
    return ep["observation.state"][:, info["features"]["observation.state"]["names"].index(name)]


def tcp(info, ep):
    """The point between the fingertips (robot base frame) per frame."""
    names = info["features"]["observation.state"]["names"]
    s = ep["observation.state"]
    left = s[:, [names.index(f"left_fingertip.{a}") for a in "xyz"]]
    right = s[:, [names.index(f"right_fingertip.{a}") for a in "xyz"]]
    return (left + right) / 2, left - right


def expected_names(env_type: str, action_mode: str):
    import lerobot_grasp.plugin  # noqa: F401
    from lerobot.envs.configs import EnvConfig

    from lerobot_grasp.envs.names import action_names, state_names

    task = EnvConfig.get_choice_class(env_type).TASK_CLS
    return state_names(action_mode) + list(task.env_state_names), action_names(action_mode)


# ---------------------------------------------------------------- 1. the shipped PPO policies
def test_rollout_runs_shipped_grasp_ppo_on_the_sim_robot(tmp_path):
    root = tmp_path / "ppo"
    run("lerobot-rollout", "--robot.type=sim", "--robot.env.type=grasp_cube", "--policy.path=policies/grasp_cube_ppo",
        *ROLLOUT, "--dataset.repo_id=local/rollout_grasp_ppo", f"--dataset.root={root}", "--dataset.num_episodes=1",
        "--dataset.episode_time_s=6", "--dataset.single_task=Grasp the red cube and lift it.")
    info, eps = frames(root)
    states, actions = expected_names("grasp_cube", "ee_delta_pos_yaw")  # the policy's mode, taken by the env
    assert info["features"]["observation.state"]["names"] == states
    assert info["features"]["action"]["names"] == actions
    assert info["fps"] == 25 and info["robot_type"] == "franka_panda"
    assert len(eps) == 1 and len(eps[0]["action"]) == 125  # the env's 5 s episode, one frame per step
    cube_z = column(info, eps[0], "cube.z")
    assert cube_z[0] < 0.03 and cube_z[-1] > 0.1 + 0.025, cube_z[-5:]  # resting, then lifted (success height)


def test_rollout_runs_shipped_stack_ppo_on_the_sim_robot(tmp_path):
    root = tmp_path / "stack"
    run("lerobot-rollout", "--robot.type=sim", "--robot.env.type=stack_blocks", "--robot.env.curriculum_level=2",
        "--policy.path=policies/stack_blocks_ppo", *ROLLOUT, "--dataset.repo_id=local/rollout_stack_ppo",
        f"--dataset.root={root}", "--dataset.num_episodes=1", "--dataset.episode_time_s=20",
        "--dataset.single_task=Stack the blocks.")
    info, eps = frames(root)
    states, actions = expected_names("stack_blocks", "ee_delta_pos_yaw")
    assert info["features"]["observation.state"]["names"] == states
    assert info["features"]["action"]["names"] == actions
    assert len(eps[0]["action"]) == 375
    z = {c: column(info, eps[0], f"{c}.z") for c in ("red", "green", "blue")}
    # green goes onto red first: it was carried well above its resting height (the policy stacks 95-97%)
    assert z["green"].max() > 0.06
    tower = z["red"][-1] < 0.03 and 0.06 < z["green"][-1] < 0.09 and 0.11 < z["blue"][-1] < 0.14
    print(f"stack_blocks_ppo on the sim robot: final block heights "
          f"{ {c: round(float(v[-1]), 3) for c, v in z.items()} }, three-block tower: {tower}")


# ---------------------------------------------------------------- 2. expert demos by LeRobot's own recorder
@pytest.fixture(scope="module")
def expert_demos(tmp_path_factory):
    """Two grasp_expert episodes (level 3) recorded by lerobot-rollout's episodic strategy."""
    root = tmp_path_factory.mktemp("demos") / "rollout_grasp_demos"
    t0 = time.perf_counter()
    run("lerobot-rollout", "--robot.type=sim", "--robot.env.type=grasp_cube", "--robot.env.curriculum_level=3",
        "--policy.path=policies/grasp_expert", *ROLLOUT, "--dataset.repo_id=local/rollout_grasp_demos",
        f"--dataset.root={root}", "--dataset.num_episodes=2", "--dataset.episode_time_s=6",
        "--dataset.single_task=Grasp the red cube and lift it.")
    print(f"recorded 2 expert episodes in {time.perf_counter() - t0:.1f} s")
    return root


def test_expert_demos_recorded_with_sim_names(expert_demos):
    info, eps = frames(expert_demos)
    states, actions = expected_names("grasp_cube", "joint_pos")  # the expert's mode
    assert info["features"]["observation.state"]["names"] == states
    assert info["features"]["action"]["names"] == actions
    assert "observation.environment_state" not in info["features"]  # a Robot has one state vector
    assert info["features"]["observation.images.front"]["dtype"] == "video"  # the preview camera
    assert info["total_episodes"] == 2 and info["total_frames"] == 250
    for ep in eps.values():
        assert column(info, ep, "cube.z")[-1] > 0.125  # every demo lifts the cube


def test_our_replay_reads_a_lerobot_recorded_dataset(expert_demos, tmp_path):
    from test_replay import rrd_rows

    out = tmp_path / "ep1.rrd"
    proc = run("lerobot-grasp-replay", "--dataset.repo_id=local/rollout_grasp_demos", f"--dataset.root={expert_demos}",
               "--episode_index=1", f"--output={out}")
    assert "125 frames" in proc.stdout and "3D scene rebuilt from the named states" in proc.stdout
    rows, _ = rrd_rows(out)
    for body in ("link1", "link7", "hand", "left_finger", "right_finger", "cube"):
        assert rows[f"/world/{body}"] == 125
    assert not any(e.startswith("/world/distractor") for e in rows)  # not in the state: left out
    assert rows["/cameras/front"] == 126  # video asset + one frame reference per frame
    assert sum(1 for e in rows if e.startswith("/plots/action/")) == 8
    assert rows["/plots/joints/joint1.pos"] == 125 and "/plots/joints/prev_action.joint1.pos" not in rows
    assert rows["/plots/objects/cube.z"] == 125


def test_replay_without_qpos_or_named_scene_gives_videos_and_plots(expert_demos, tmp_path):
    """A dataset whose states name no lerobot_grasp scene still replays: no 3D scene, no error."""
    from test_replay import rrd_rows

    from lerobot_grasp.viz.replay import replay_episode

    root = tmp_path / "renamed"
    shutil.copytree(expert_demos, root)
    info_path = root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    names = info["features"]["observation.state"]["names"]
    info["features"]["observation.state"]["names"] = [n.replace("cube", "object") for n in names]
    info_path.write_text(json.dumps(info))
    out = tmp_path / "noscene.rrd"
    res = replay_episode("local/renamed", root, 0, output=out)
    assert res["scene"] is None and res["bodies"] == 0 and res["cameras"] == ["front"]
    rows, _ = rrd_rows(out)
    assert not any(e.startswith("/world") for e in rows)
    assert rows["/cameras/front"] == 126 and rows["/plots/joints/joint1.pos"] == 125


def test_lerobot_train_grasp_ppo_bc_config_on_the_recorded_demos(expert_demos, tmp_path):
    """Our BC config pointed at the new dataset; the env (eval) takes the dataset's joined layout itself."""
    out = tmp_path / "bc"
    run("lerobot-train", "--config_path=configs/grasp_ppo_bc_grasp_cube.yaml",
        "--dataset.repo_id=local/rollout_grasp_demos", f"--dataset.root={expert_demos}", "--steps=4",
        "--batch_size=8", "--env_eval_freq=4", "--save_freq=4", "--eval.n_episodes=1", "--eval.batch_size=1",
        "--num_workers=0", "--log_freq=2", "--env.episode_length=20", "--env.render_height=48",
        "--env.render_width=64", f"--output_dir={out}")
    pretrained = out / "checkpoints" / "last" / "pretrained_model"
    cfg = json.loads((pretrained / "config.json").read_text())
    assert cfg["type"] == "grasp_ppo" and cfg["input_features"]["observation.state"]["shape"] == [39]
    assert json.loads((pretrained / "train_config.json").read_text())["env"]["state_layout"] == "joined"
    assert sorted((out / "eval" / "videos_step_000004").rglob("*.mp4"))  # the env evaluation ran
    # and the trained policy drives the sim robot again (its joined layout read from train_config.json)
    run("lerobot-rollout", "--robot.type=sim", "--robot.env.type=grasp_cube", f"--policy.path={pretrained}",
        "--fps=25", "--duration=1", "--play_sounds=false", "--device=cpu", "--return_to_initial_position=false")


def test_lerobot_train_tiny_act_on_the_recorded_demos(expert_demos, tmp_path):
    out = tmp_path / "act"
    run("lerobot-train", "--policy.type=act", "--dataset.repo_id=local/rollout_grasp_demos",
        f"--dataset.root={expert_demos}", "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=2",
        "--batch_size=2", "--num_workers=0", "--log_freq=1", "--save_freq=2", "--policy.dim_model=32",
        "--policy.dim_feedforward=64", "--policy.n_heads=2", "--policy.n_encoder_layers=1", "--policy.chunk_size=10",
        "--policy.n_action_steps=10", "--policy.pretrained_backbone_weights=null", "--trackio.enable=false",
        f"--output_dir={out}")
    cfg = json.loads((out / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    assert cfg["input_features"]["observation.state"]["shape"] == [39]
    assert cfg["input_features"]["observation.images.front"]["shape"] == [3, 96, 96]
    assert cfg["output_features"]["action"]["shape"] == [8]


def test_expert_checkpoint_folders_are_current(tmp_path):
    """policies/grasp_expert and policies/stack_expert are what scripts/make_expert_checkpoints.py writes."""
    subprocess.run([sys.executable, "scripts/make_expert_checkpoints.py", str(tmp_path)], check=True, cwd=REPO,
                   capture_output=True, env=ENV)
    for name in ("grasp_expert", "stack_expert"):
        for f in ("config.json", "policy_preprocessor.json", "policy_postprocessor.json", "README.md"):
            assert (tmp_path / name / f).read_text() == (REPO / "policies" / name / f).read_text(), (name, f)


# ---------------------------------------------------------------- 3. human teleoperation of the end effector
def _segments(info, ep, axis: int):
    """Frames where the recorded action's component ``axis`` is positive."""
    return np.flatnonzero(ep["action"][:, axis] > 0.1)


@pytest.mark.skipif(not (shutil.which("Xvfb") and shutil.which("xdotool")),
                    reason="needs Xvfb and xdotool (apt-get install xvfb xdotool)")
def test_keyboard_teleop_records_under_xvfb(tmp_path):
    """lerobot-record + --teleop.type=grasp_keyboard_ee; real X key events (xdotool) captured by pynput."""
    # -displayfd: Xvfb picks a free display number and writes it once it accepts connections
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    root = tmp_path / "keyboard"
    rec = None
    try:
        env = dict(ENV, DISPLAY=":" + xvfb.stdout.readline().strip())
        log = (tmp_path / "record.log").open("w")
        rec = subprocess.Popen(
            [str(BIN / "lerobot-record"), "--robot.type=sim", "--robot.env.type=grasp_cube",
             "--robot.env.action_mode=ee_delta_pos_yaw", "--teleop.type=grasp_keyboard_ee",
             "--dataset.repo_id=local/teleop_keyboard", f"--dataset.root={root}", "--dataset.fps=25",
             "--dataset.num_episodes=1", "--dataset.episode_time_s=5", "--dataset.single_task=Grasp the red cube.",
             "--dataset.push_to_hub=false", "--play_sounds=false"],
            stdout=log, stderr=subprocess.STDOUT, cwd=REPO, env=env)
        deadline = time.time() + 180
        while "Recording episode" not in (tmp_path / "record.log").read_text():
            assert rec.poll() is None and time.time() < deadline, (tmp_path / "record.log").read_text()[-3000:]
            time.sleep(0.2)
        for key in ("w", "Up"):  # forward, then up, each held 1.2 s
            subprocess.run(["xdotool", "keydown", key], env=env, check=True)
            time.sleep(1.2)
            subprocess.run(["xdotool", "keyup", key], env=env, check=True)
        assert rec.wait(timeout=180) == 0, (tmp_path / "record.log").read_text()[-3000:]
    finally:
        for proc in (rec, xvfb):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    info, eps = frames(root)
    assert info["features"]["action"]["names"] == ["ee.dx", "ee.dy", "ee.dz", "ee.dyaw", "gripper.pos"]
    ep = eps[0]
    pos, _ = tcp(info, ep)
    fwd, up = _segments(info, ep, 0), _segments(info, ep, 2)
    assert len(fwd) > 15 and len(up) > 15, "the key presses were not recorded"
    assert pos[fwd[-1] + 1, 0] - pos[fwd[0], 0] > 0.08  # w: the hand went forward (+x) ...
    assert abs(pos[fwd[-1] + 1, 1] - pos[fwd[0], 1]) < 0.01  # ... and not sideways
    assert pos[up[-1] + 1, 2] - pos[up[0], 2] > 0.08  # up arrow: the hand rose


def test_keyboard_teleop_in_process_through_lerobots_teleop_loop():
    """Headless: synthetic key events (the listener's own path) drive SimRobot in LeRobot's teleop loop."""
    from lerobot.processor import make_default_processors
    from lerobot.robots.sim_robot import SimRobot, SimRobotConfig
    from lerobot.scripts.lerobot_teleoperate import teleop_loop

    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.teleop import GraspKeyboardEETeleop, GraspKeyboardEETeleopConfig

    robot = SimRobot(SimRobotConfig(env=GraspCubeEnv(action_mode="ee_delta_pos_yaw", state_layout="joined")))
    teleop = GraspKeyboardEETeleop(GraspKeyboardEETeleopConfig(action_mode="ee_delta_pos_yaw"))
    assert set(teleop.action_features) == set(robot.action_features)
    teleop.connect()
    robot.connect()
    procs = make_default_processors()

    def observe():
        obs = robot.get_observation()
        left = np.array([obs[f"left_fingertip.{a}"] for a in "xyz"])
        right = np.array([obs[f"right_fingertip.{a}"] for a in "xyz"])
        yaw = np.arctan2(*(left - right)[[1, 0]])
        return (left + right) / 2, yaw, obs["gripper.opening"]

    def hold(key, seconds=1.0):
        teleop.press(key)
        teleop_loop(teleop, robot, 25, *procs, duration=seconds)
        teleop.release(key)

    try:
        p0, yaw0, _ = observe()
        hold("a")  # +y
        p1, _, _ = observe()
        assert p1[1] - p0[1] > 0.08 and abs(p1[0] - p0[0]) < 0.02
        hold("down")  # -z
        p2, _, _ = observe()
        assert p1[2] - p2[2] > 0.08
        hold("z")  # yaw counter-clockwise (seen from above)
        _, yaw3, opening3 = observe()
        assert yaw3 - yaw0 > 0.3
        assert teleop.get_action()["gripper.pos"] == 1.0 and opening3 > 0.07  # open at connect
        hold("c", 0.6)  # close (latched: stays closed after the key is released)
        teleop_loop(teleop, robot, 25, *procs, duration=0.6)
        _, _, opening4 = observe()
        assert teleop.get_action()["gripper.pos"] == -1.0 and opening4 < 0.02
        assert teleop.get_action() == {"ee.dx": 0.0, "ee.dy": 0.0, "ee.dz": 0.0, "ee.dyaw": 0.0, "gripper.pos": -1.0}
    finally:
        teleop.disconnect()
        robot.disconnect()


def test_gamepad_teleop_records_with_a_virtual_sdl_controller(tmp_path):
    """lerobot-record + --teleop.type=grasp_gamepad; LeRobot's SDL reader reads a virtual game controller."""
    pytest.importorskip("pygame")
    root = tmp_path / "gamepad"
    script = [[1.2, {"lefty": -1.0}],  # left stick up: forward (+x)
              [1.2, {"lefty": 0.0, "leftx": -1.0}],  # left stick left: +y
              [1.2, {"leftx": 0.0, "rightx": 1.0}],  # right stick right: yaw clockwise
              [0.8, {"rightx": 0.0, "triggerleft": 1.0}]]  # left trigger: close the gripper
    proc = subprocess.run(
        [sys.executable, str(REPO / "tests" / "virtual_gamepad.py"), json.dumps(script), "lerobot-record",
         "--robot.type=sim", "--robot.env.type=grasp_cube", "--teleop.type=grasp_gamepad",
         "--dataset.repo_id=local/teleop_gamepad", f"--dataset.root={root}", "--dataset.fps=25",
         "--dataset.num_episodes=1", "--dataset.episode_time_s=5", "--dataset.single_task=Grasp the red cube.",
         "--dataset.push_to_hub=false", "--play_sounds=false"],
        capture_output=True, text=True, timeout=300, cwd=REPO, env=dict(ENV, SDL_AUDIODRIVER="dummy"))
    assert proc.returncode == 0, proc.stderr[-4000:]
    info, eps = frames(root)
    names = info["features"]["action"]["names"]
    assert names == ["ee.dx", "ee.dy", "ee.dz", "ee.dyaw", "gripper.pos"]  # the env took the teleop's mode
    ep = eps[0]
    pos, fingers = tcp(info, ep)
    yaw = np.arctan2(fingers[:, 1], fingers[:, 0])
    fwd, left = _segments(info, ep, 0), _segments(info, ep, 1)
    turn = np.flatnonzero(ep["action"][:, 3] < -0.1)
    closed = np.flatnonzero(ep["action"][:, 4] < 0)
    assert min(len(fwd), len(left), len(turn)) > 15 and len(closed) > 5
    assert pos[fwd[-1] + 1, 0] - pos[fwd[0], 0] > 0.08
    assert pos[left[-1] + 1, 1] - pos[left[0], 1] > 0.08
    assert yaw[turn[0]] - yaw[turn[-1] + 1] > 0.3  # clockwise
    assert column(info, ep, "gripper.opening")[-1] < column(info, ep, "gripper.opening")[closed[0]] - 0.03


def test_lerobot_teleoperate_runs_the_sim_robot_headless():
    proc = run("lerobot-teleoperate", "--robot.type=sim", "--robot.env.type=grasp_cube",
               "--teleop.type=grasp_keyboard_ee", "--fps=25", "--teleop_time_s=1")
    assert "grasp_keyboard_ee: no keyboard can be captured here" in proc.stderr


def test_teleop_refuses_a_joint_space_sim_robot_in_one_line():
    proc = subprocess.run([str(BIN / "lerobot-teleoperate"), "--robot.type=sim", "--robot.env.type=grasp_cube",
                           "--robot.env.action_mode=joint_pos", "--teleop.type=grasp_keyboard_ee",
                           "--fps=25", "--teleop_time_s=1"], capture_output=True, text=True, timeout=300, cwd=REPO, env=ENV)
    assert proc.returncode != 0
    assert "pass --robot.env.action_mode=ee_delta_pos_yaw" in proc.stderr
