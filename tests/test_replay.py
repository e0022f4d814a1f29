"""Rerun replay of recorded episodes (our CLI and LeRobot's lerobot-dataset-viz), read back from .rrd."""

import collections
import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "datasets" / "grasp_cube_expert_cams"
REPO_ID = "lerobot-grasp/grasp_cube_expert_cams"


def rrd_rows(path: Path) -> tuple[dict[str, int], dict[str, set]]:
    from rerun.chunk import RrdReader

    rows, timelines = collections.Counter(), collections.defaultdict(set)
    for chunk in RrdReader(str(path)).store().stream():
        rows[chunk.entity_path] += chunk.num_rows
        timelines[chunk.entity_path] |= set(chunk.timeline_names)
    return rows, timelines


def run(name, *args):
    return subprocess.run([str(BIN / name), *args], capture_output=True, text=True, timeout=300, cwd=REPO,
                          env=dict(os.environ, MUJOCO_GL="egl"))


def test_replay_cli_writes_rrd_with_scene_videos_plots_and_markers(tmp_path):
    out = tmp_path / "ep3.rrd"
    proc = run("lerobot-grasp-replay", f"--dataset.repo_id={REPO_ID}", f"--dataset.root={SAMPLE}",
               "--episode_index=3", f"--output={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "125 frames" in proc.stdout
    rows, timelines = rrd_rows(out)
    n = 125
    # 3D scene: every moving body of the Panda and the cube has one transform per frame, shapes are static
    for body in ("link1", "link7", "hand", "left_finger", "right_finger", "cube"):
        assert rows[f"/world/{body}"] == n and "frame" in timelines[f"/world/{body}"]
    assert rows["/world/cube/cube"] >= 1 and timelines["/world/cube/cube"] == set()
    assert rows["/world/world/table"] >= 1
    # camera videos: the asset plus one frame reference per frame
    for cam in ("front", "wrist"):
        assert rows[f"/cameras/{cam}"] == n + 1
    # plots
    assert sum(1 for e in rows if e.startswith("/plots/action/")) == 8
    assert rows["/plots/joints/joint1.pos"] == n and rows["/plots/joints/gripper.opening"] == n
    for term in ("total", "approach", "grasp", "lift", "hold"):
        assert rows[f"/plots/reward/{term}"] == n
    assert rows["/plots/phase/is_success"] == n
    # markers: grasped, lifted, held, success, end of episode (the expert succeeds in every demo)
    assert rows["/events"] == 5
    assert "time" in timelines["/plots/reward/total"]


def test_replay_bad_input_is_a_clear_error_and_writes_nothing(tmp_path):
    import pytest

    from lerobot_grasp.viz.replay import replay_episode

    with pytest.raises(ValueError, match=r"episode_index 99 out of range: the dataset has 12 episodes \(0..11\)"):
        replay_episode(REPO_ID, SAMPLE, 99, output=tmp_path / "x.rrd")
    state_only = REPO / "datasets" / "grasp_cube_expert_state"
    out = tmp_path / "state.rrd"
    res = replay_episode("lerobot-grasp/grasp_cube_expert_state", state_only, 5, output=out)  # no cameras: scene + plots
    assert res["cameras"] == [] and res["frames"] == 125
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.rrd"]
    rows, _ = rrd_rows(out)
    assert rows["/world/cube"] == 125 and not any(e.startswith("/cameras") for e in rows)


def test_lerobot_dataset_viz_replays_our_dataset(tmp_path):
    proc = run("lerobot-dataset-viz", "--repo-id", REPO_ID, "--root", str(SAMPLE), "--episode-index", "1",
               "--save", "1", "--output-dir", str(tmp_path), "--num-workers", "0")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rrd = tmp_path / "lerobot-grasp_grasp_cube_expert_cams_episode_1.rrd"
    rows, _ = rrd_rows(rrd)
    assert rows["/observation.images.front"] == 125 and rows["/observation.images.wrist"] == 125
    for entity in ("/action", "/state", "/next.reward", "/next.success", "/next.done"):  # observation.state -> /state
        assert rows[entity] == 125


def test_stack_blocks_sample_dataset_loads_and_replays_three_blocks(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_grasp.viz.replay import replay_episode

    root = REPO / "datasets" / "stack_blocks_expert_cams"
    ds = LeRobotDataset("lerobot-grasp/stack_blocks_expert_cams", root=root)
    assert ds.meta.total_episodes == 6 and ds.meta.total_frames == 6 * 375
    eps = ds.meta.episodes
    assert list(eps["success"]) == [True] * 6 and list(eps["curriculum_level"]) == [2] * 6
    assert {"observation.images.front", "observation.images.wrist", "observation.environment_state"} <= set(ds.features)
    last = ds[374]  # the last frame of episode 0: the expert's tower is finished and released
    assert bool(last["next.success"]) and int(last["episode_index"]) == 0
    assert tuple(last["observation.images.front"].shape) == (3, 96, 96)

    out = tmp_path / "stack.rrd"
    res = replay_episode("lerobot-grasp/stack_blocks_expert_cams", root, 2, output=out)
    assert res["frames"] == 375 and res["cameras"] == ["front", "wrist"]
    rows, _ = rrd_rows(out)
    for body in ("red", "green", "blue", "hand"):
        assert rows[f"/world/{body}"] == 375
    for term in ("reach", "grasp", "lift", "carry", "place", "stack", "done", "total"):
        assert rows[f"/plots/reward/{term}"] == 375
    for flag in ("is_stacked2", "is_stacked3", "is_released", "is_success"):
        assert rows[f"/plots/phase/{flag}"] == 375
    assert rows["/cameras/front"] == 376
