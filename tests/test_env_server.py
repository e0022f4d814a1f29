"""``lerobot-env-server`` serving grasp_cube on loopback, ``lerobot-eval --env.server.endpoint=...`` through it.

The server config comes from ``lerobot-grasp-env-server-config`` (the same env config the client
builds, so LeRobot's served-env check passes); the server runs as a subprocess on a free port of
127.0.0.1 and is always stopped at the end.
"""

import contextlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("zenoh")  # the `remote` extra

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, MUJOCO_GL="egl")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def serve(tmp: Path, *env_args: str):
    """``lerobot-env-server`` for ``--env.type=grasp_cube`` + ``env_args`` on a free loopback port: its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = tmp / "grasp_cube_server.yaml"
    proc = subprocess.run([str(BIN / "lerobot-grasp-env-server-config"), "--env.type=grasp_cube", *env_args,
                           f"--listen=[{endpoint}]", f"--output={config}"],
                          capture_output=True, text=True, timeout=300, cwd=REPO, env=ENV)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"lerobot-env-server --config_path={config}" in proc.stdout
    log_path = tmp / "server.log"
    with log_path.open("w") as log:
        server = subprocess.Popen([str(BIN / "lerobot-env-server"), f"--config_path={config}"], stdout=log,
                                  stderr=subprocess.STDOUT, cwd=tmp, env=ENV)
    try:
        deadline = time.time() + 180
        while "Serving envhub task 'GraspCube-v0' as deployment 'grasp_cube'" not in log_path.read_text():
            assert server.poll() is None, log_path.read_text()[-3000:]
            assert time.time() < deadline, "the env server did not start:\n" + log_path.read_text()[-3000:]
            time.sleep(0.3)
        yield endpoint
    finally:
        server.terminate()  # SIGTERM: the server stops serving and exits
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


@pytest.fixture(scope="module")
def grasp_cube_server(tmp_path_factory):
    """A served grasp_cube in joint_pos (the expert's mode), split state (what lerobot-eval's env has)."""
    with serve(tmp_path_factory.mktemp("env_server"), "--env.action_mode=joint_pos") as endpoint:
        yield endpoint


def test_lerobot_eval_runs_the_expert_through_the_env_server(grasp_cube_server, tmp_path):
    endpoint = grasp_cube_server
    out = tmp_path / "eval"
    proc = subprocess.run([str(BIN / "lerobot-eval"), "--env.type=grasp_cube", f"--env.server.endpoint={endpoint}",
                           "--policy.type=grasp_expert", "--eval.n_episodes=2", "--eval.batch_size=2",
                           f"--output_dir={out}"], capture_output=True, text=True, timeout=600, cwd=REPO, env=ENV)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "differs in" not in proc.stderr  # the generated server config is exactly the client's env
    overall = json.loads((out / "eval_info.json").read_text())["overall"]
    assert overall["n_episodes"] == 2 and overall["pc_success"] == 100.0
    # the eval videos (frames from the server's preview camera); an integer fps is what PyAV takes as their rate
    assert len(overall["video_paths"]) == 2 and all(Path(p).stat().st_size > 0 for p in overall["video_paths"])


def test_a_client_for_another_env_is_refused_in_one_line(grasp_cube_server, tmp_path):
    """PPO acts in ee_delta_pos_yaw; the server runs joint_pos: LeRobot refuses before stepping anything."""
    endpoint = grasp_cube_server
    proc = subprocess.run([str(BIN / "lerobot-eval"), "--env.type=grasp_cube", f"--env.server.endpoint={endpoint}",
                           "--policy.path=policies/grasp_cube_ppo", "--eval.n_episodes=1", "--eval.batch_size=1",
                           f"--output_dir={tmp_path / 'eval'}"], capture_output=True, text=True, timeout=600, cwd=REPO,
                          env=ENV)
    assert proc.returncode != 0
    assert "runs another environment than this command describes" in proc.stderr
    assert "lerobot-grasp-ee-delta-pos-yaw-v1" in proc.stderr


def test_sim_robot_on_the_env_server_records_with_lerobot_rollout(tmp_path):
    """--robot.env.server.endpoint: the sim robot's env (joined state) runs in lerobot-env-server."""
    import pandas as pd

    root = tmp_path / "served"
    with serve(tmp_path, "--env.action_mode=joint_pos", "--env.state_layout=joined") as endpoint:
        proc = subprocess.run(
            [str(BIN / "lerobot-rollout"), "--robot.type=sim", "--robot.env.type=grasp_cube",
             f"--robot.env.server.endpoint={endpoint}", "--policy.path=policies/grasp_expert", "--fps=25",
             "--strategy.type=episodic", "--strategy.reset_to_initial_position=false",
             "--return_to_initial_position=false", "--dataset.fps=25", "--dataset.reset_time_s=0",
             "--dataset.push_to_hub=false", "--play_sounds=false", "--device=cpu",
             "--dataset.repo_id=local/rollout_served", f"--dataset.root={root}", "--dataset.num_episodes=1",
             "--dataset.episode_time_s=6", "--dataset.single_task=Grasp the red cube and lift it."],
            capture_output=True, text=True, timeout=600, cwd=REPO, env=ENV)
    assert proc.returncode == 0, proc.stderr[-4000:]
    info = json.loads((root / "meta" / "info.json").read_text())
    names = info["features"]["observation.state"]["names"]
    assert info["total_frames"] == 125 and names[0] == "joint1.pos" and names[-10:][0] == "cube.x"
    df = pd.concat(pd.read_parquet(f) for f in (root / "data").rglob("*.parquet"))
    assert df["observation.state"].iloc[-1][names.index("cube.z")] > 0.125  # the served sim lifted the cube
