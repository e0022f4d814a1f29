"""Hub push and pull through the real huggingface_hub client and the real LeRobot loaders.

The server is tests/hub_server.py (started by conftest on 127.0.0.1; HF_ENDPOINT points to it): a
local re-implementation of the Hub protocol, not the production Hub.  The contract test pins the
response shapes the client relies on, so a client upgrade that changes them fails here first.
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from conftest import HUB

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]
STATE = REPO / "datasets" / "grasp_cube_expert_state"
CAMS = REPO / "datasets" / "grasp_cube_expert_cams"
PPO = REPO / "policies" / "grasp_cube_ppo"


def run(name, *args, env=None, timeout=300):
    return subprocess.run([str(BIN / name), *args], capture_output=True, text=True, timeout=timeout, cwd=REPO,
                          env=dict(os.environ, MUJOCO_GL="egl", **(env or {})))


def test_hub_protocol_contract(tmp_path):
    from huggingface_hub import HfApi, hf_hub_download, snapshot_download

    api = HfApi()
    assert api.whoami()["name"] == "tester"
    api.create_repo("contract/model", exist_ok=True)
    api.create_repo("contract/model", exist_ok=True)  # 409 -> exist_ok
    (tmp_path / "up").mkdir()
    (tmp_path / "up" / "a.json").write_text('{"x": 1}')
    (tmp_path / "up" / "w.safetensors").write_bytes(os.urandom(70_000))  # LFS path
    info = api.upload_folder(repo_id="contract/model", folder_path=tmp_path / "up")
    repo = api.repo_info("contract/model")
    assert repo.sha == info.oid and {s.rfilename for s in repo.siblings} >= {"a.json", "w.safetensors"}
    api.create_tag("contract/model", tag="v1")
    refs = api.list_repo_refs("contract/model")
    assert [t.name for t in refs.tags] == ["v1"] and refs.tags[0].target_commit == info.oid
    tree = {f.path: f for f in api.list_repo_tree("contract/model", recursive=True)}
    assert tree["w.safetensors"].lfs is not None and tree["a.json"].lfs is None
    got = hf_hub_download("contract/model", "w.safetensors", revision="v1", cache_dir=tmp_path / "c")
    assert Path(got).read_bytes() == (tmp_path / "up" / "w.safetensors").read_bytes()
    snap = snapshot_download("contract/model", local_dir=tmp_path / "snap")
    assert json.loads((Path(snap) / "a.json").read_text()) == {"x": 1}


def _frames_equal(a, b, idx):
    for key in ("observation.state", "action", "next.reward", "sim.qpos"):
        np.testing.assert_array_equal(a[idx][key].numpy(), b[idx][key].numpy())


def test_dataset_push_and_load_by_repo_id(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_grasp.datasets.hub import push_dataset
    from lerobot_grasp.datasets.recorder import load_episode_table

    url = push_dataset("tester/grasp_state", STATE)
    assert url.endswith("/datasets/tester/grasp_state")
    pulled = LeRobotDataset("tester/grasp_state", root=tmp_path / "pulled")
    local = LeRobotDataset("lerobot-grasp/grasp_cube_expert_state", root=STATE)
    assert pulled.num_episodes == local.num_episodes and pulled.num_frames == local.num_frames
    for idx in (0, 1234, local.num_frames - 1):
        _frames_equal(pulled, local, idx)
    assert load_episode_table(tmp_path / "pulled")["seed"].tolist() == list(range(local.num_episodes))
    card = (tmp_path / "pulled" / "README.md").read_text()
    assert "lerobot-grasp-record" in card and "success rate" in card


def test_push_failing_midway_is_reported_and_a_retry_completes(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_grasp.datasets.hub import HubError, push_dataset

    src = tmp_path / "src"
    shutil.copytree(CAMS, src)
    import hashlib

    with HUB.hub.lock:  # other tests may have pushed these files: make their LFS objects new to the server
        for f in src.rglob("*"):
            if f.is_file():
                HUB.hub.lfs.pop(hashlib.sha256(f.read_bytes()).hexdigest(), None)
    HUB.hub.fail["lfs_put"] = 2  # the storage backend fails after the upload has started
    try:
        with pytest.raises(HubError) as err:
            push_dataset("tester/flaky", src)
    finally:
        HUB.hub.fail.clear()  # never leak the injected failure into another test
    msg = str(err.value)
    assert "pushing dataset tester/flaky failed" in msg and "HTTP 507" in msg and "rerun the push" in msg
    HUB.hub.fail.clear()
    repo = HUB.hub.repos[("dataset", "tester/flaky")]
    assert "v3.0" not in repo.tags  # nothing claims to be a complete dataset
    assert all("meta/info.json" not in files for _, files, _ in repo.commits)
    # LeRobot 0.6 refused the untagged repo; 0.7 finds no meta/info.json in it: either way not loadable
    with pytest.raises(Exception, match=r"(?i)tag|version|revision|meta/info\.json"):
        LeRobotDataset("tester/flaky", root=tmp_path / "too_early")
    push_dataset("tester/flaky", src)  # the retry
    assert "v3.0" in repo.tags
    ds = LeRobotDataset("tester/flaky", root=tmp_path / "pulled", video_backend="pyav")
    assert ds.num_episodes == json.loads((src / "meta" / "info.json").read_text())["total_episodes"]
    assert tuple(ds[130]["observation.images.front"].shape) == (3, 96, 96)  # videos came through


def test_unreachable_hub_is_a_clear_error_and_local_data_is_kept(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(STATE, src)
    before = sorted(p.relative_to(src) for p in src.rglob("*"))
    proc = run("lerobot-grasp-push", f"--path={src}", "--repo_id=tester/nowhere",
               env={"HF_ENDPOINT": "http://127.0.0.1:9"})  # nothing listens on port 9
    assert proc.returncode != 0
    assert "cannot reach the Hub at http://127.0.0.1:9" in proc.stderr and "unchanged" in proc.stderr
    assert "hf_test_token" not in proc.stderr + proc.stdout  # tokens never logged
    assert sorted(p.relative_to(src) for p in src.rglob("*")) == before


def test_policy_push_with_card_then_lerobot_eval_by_repo_id(tmp_path):
    from lerobot_grasp.datasets.hub import push_policy, resolve_pretrained

    push_policy(PPO, "tester/grasp_ppo")
    local = resolve_pretrained("tester/grasp_ppo")  # what --policy.path=<repo_id> of our CLIs does
    assert (local / "model.safetensors").read_bytes() == (PPO / "model.safetensors").read_bytes()
    files = HUB.hub.repos[("model", "tester/grasp_ppo")].commits[-1][1]
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json", "README.md"):
        assert name in files
    out = tmp_path / "eval"
    proc = run("lerobot-eval", "--policy.path=tester/grasp_ppo", "--env.type=grasp_cube",
               "--env.action_mode=ee_delta_pos_yaw", "--eval.n_episodes=2", "--eval.batch_size=2",
               "--env.render_height=64", "--env.render_width=64", f"--output_dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 2


def test_generated_model_card_carries_metrics_curriculum_env_and_command(tmp_path):
    from huggingface_hub import ModelCard

    import lerobot_grasp
    from lerobot_grasp.datasets.hub import policy_card, push_policy

    pol = tmp_path / "pol"
    shutil.copytree(PPO, pol)
    (pol / "README.md").unlink()
    card = policy_card(pol, "tester/ppo_card", command="lerobot-grasp-train --config_path=configs/grasp_cube_ppo.yaml")
    for text in ("level3", "success", "curriculum", "success_threshold", "ee_delta_pos_yaw", f"lerobot_grasp {lerobot_grasp.__version__}",
                 "lerobot-grasp-train --config_path=configs/grasp_cube_ppo.yaml", "lerobot-eval --policy.path=tester/ppo_card"):
        assert text in card, text
    assert ModelCard(card).data.library_name == "lerobot"
    push_policy(pol, "tester/ppo_card", card=card)
    assert not (pol / "README.md").exists()  # the local dir is not modified
    files = HUB.hub.repos[("model", "tester/ppo_card")].commits[-1][1]
    assert files["README.md"].decode() == card


def test_record_push_to_hub_then_replay_by_repo_id(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from test_recorder import record_in_process
    from lerobot_grasp.viz.replay import replay_episode

    summary = record_in_process(tmp_path / "rec", n=2, num_envs=2, push_to_hub=True, repo_id="tester/recorded")
    assert summary["hub_url"].endswith("/datasets/tester/recorded")
    assert LeRobotDataset("tester/recorded", root=tmp_path / "pulled").num_episodes == 2
    res = replay_episode("tester/recorded", None, 1, output=tmp_path / "ep1.rrd")  # no root: from the Hub
    assert res["frames"] == 125 and (tmp_path / "ep1.rrd").stat().st_size > 10_000


# ------------------------------------------------------------------ card metadata and sections
TMP_MARKERS = ("/tmp/", "pytest-of", ".sample_datasets.")


def _card_yaml(card: str) -> dict:
    import yaml

    assert card.startswith("---\n")
    return yaml.safe_load(card.split("---\n", 2)[1])


def _check_common(card: str, kind: str, privileged: bool = True) -> dict:
    from lerobot_grasp.datasets import cards

    meta = _card_yaml(card)
    assert meta["pipeline_tag"] == "robotics" and meta["license"] == "apache-2.0"
    assert cards.PROJECT_URL in card
    assert "privileged" in card.lower() and cards.simulated_statement(kind, privileged) in card
    for marker in TMP_MARKERS:
        assert marker not in card, marker
    heading = "###" if kind == "dataset" else "##"
    for section in ("Sensors", "Limitations"):
        assert f"\n{heading} {section}\n" in card, section
    return meta


def test_model_card_yaml_sections_and_a_command_without_temporary_paths(tmp_path):
    from huggingface_hub import ModelCard

    from lerobot_grasp.datasets.hub import policy_card

    pol = tmp_path / "pol"
    shutil.copytree(PPO, pol)
    (pol / "README.md").unlink()
    card = policy_card(pol, "tester/ppo", command=f"lerobot-grasp-train --output_dir={tmp_path / 'run'} "
                                                   "--config_path=configs/grasp_cube_ppo.yaml")
    meta = _check_common(card, "policy")
    assert ModelCard(card).data.pipeline_tag == "robotics" and meta["library_name"] == "lerobot"
    assert "datasets" not in meta and "**no dataset**" in card and "reinforcement learning" in card
    assert "--output_dir=<tmp>/run --config_path=configs/grasp_cube_ppo.yaml" in card
    assert "`observation.environment_state` (10)" in card and "Cameras: none" in card
    # the env version it was trained with (policies/grasp_cube_ppo/train_summary.json), and the card's
    trained = json.loads((PPO / "train_summary.json").read_text())["versions"]
    assert trained["lerobot_grasp"] and trained["mujoco"]
    line = ", ".join(f"{k} {v}" for k, v in trained.items())
    assert f"versions: {line} at training; card written with lerobot_grasp" in card


def test_model_card_names_the_dataset_it_was_trained_on(tmp_path):
    pol = tmp_path / "act"
    shutil.copytree(PPO, pol)
    (pol / "README.md").unlink()
    cfg = json.loads((pol / "config.json").read_text())
    cfg["input_features"]["observation.images.front"] = {"type": "VISUAL", "shape": [3, 96, 96]}
    (pol / "config.json").write_text(json.dumps(cfg))
    (pol / "train_config.json").write_text(json.dumps({  # the keys lerobot-train's train_config.json has
        "dataset": {"repo_id": "lerobot-grasp/grasp_cube_expert_cams", "root": str(tmp_path / "ds")},
        "env": {"type": "grasp_cube", "action_mode": "joint_pos", "obs_type": "pixels_state"},
        "policy": {"type": "act", "pretrained_path": None}}))
    from lerobot_grasp.datasets.hub import policy_card

    card = policy_card(pol, "tester/act")
    meta = _check_common(card, "policy")
    assert meta["datasets"] == ["lerobot-grasp/grasp_cube_expert_cams"] and "imitation-learning" in meta["tags"]
    assert "Trained by imitation on the dataset `lerobot-grasp/grasp_cube_expert_cams`" in card
    assert "`observation.images.front` (96x96 RGB): rendered fixed camera" in card


def test_dataset_card_of_a_cli_recording_in_a_temporary_folder(tmp_path):
    from huggingface_hub import DatasetCard

    root = tmp_path / "rec"
    proc = run("lerobot-grasp-record", "--env.type=grasp_cube", "--policy.type=grasp_expert", "--num_episodes=1",
               "--num_envs=1", "--env.episode_length=10", "--dataset.repo_id=tester/card", f"--dataset.root={root}",
               "--progress_bar=false")
    assert proc.returncode == 0, proc.stderr[-3000:]
    card = (root / "README.md").read_text()
    meta = _check_common(card, "dataset")
    assert DatasetCard(card).data.task_categories == ["robotics"] and "datasets" not in meta
    assert str(tmp_path) not in card and "--dataset.root=<tmp>/rec" in card
    assert "lerobot-grasp-record" in card and "success rate" in card
    side = json.loads((root / "meta" / "lerobot_grasp.json").read_text())
    assert str(tmp_path) not in side["provenance"]["command"]  # nor in the pushed sidecar


def test_shipped_cards_are_what_the_card_code_writes(tmp_path):
    from lerobot_grasp.datasets import cards
    from lerobot_grasp.datasets.cards import rewrite_dataset_card

    experts = {"grasp_expert": "grasp_cube", "stack_expert": "stack_blocks"}
    for d in sorted((REPO / "policies").iterdir()):
        card = (d / "README.md").read_text()
        cfg = json.loads((d / "config.json").read_text())
        kind = "expert" if cfg["type"] in experts else "policy"
        meta = _check_common(card, kind, cards.is_privileged(cfg["input_features"]))
        assert meta["library_name"] == "lerobot" and "datasets" not in meta  # PPO, DAgger in simulation, experts: no dataset
        run_config = d / ("distill_config.json" if cfg["type"] == "grasp_vision" else "train_config.json")
        env_type = experts.get(cfg["type"]) or json.loads(run_config.read_text())["env"]["type"]
        for section in ("statement", "sensors", "limitations"):
            text = "\n".join(cards.policy_sections(cfg["input_features"], env_type, "", kind)[section])
            assert text in card, (d.name, section)
        no_dataset = {"expert": cards.EXPERT_NO_DATASET}.get(kind) or \
            (cards.DAGGER_NO_DATASET if cfg["type"] == "grasp_vision" else cards.RL_NO_DATASET)
        assert no_dataset in card, d.name
    vision = json.loads((REPO / "policies" / "grasp_cube_vision" / "config.json").read_text())
    assert not cards.is_privileged(vision["input_features"])  # the camera student's card says so
    for d in sorted((REPO / "datasets").iterdir()):
        card = (d / "README.md").read_text()
        _check_common(card, "dataset")
        copy = tmp_path / d.name
        shutil.copytree(d, copy)
        assert rewrite_dataset_card(copy).read_text() == card, f"{d.name}: card is stale; rewrite_dataset_card it"


def test_no_placeholder_project_links_in_the_repo():
    import re

    files = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=REPO, check=True).stdout.split()
    bad = []
    for name in files:
        p = REPO / name
        if p.suffix in (".md", ".py", ".toml", ".yaml", ".json", ".sh", ".txt") and p.is_file():
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
                if re.search(r"https://github\.com/?(?=[)\s\"'`>]|$)", line):
                    bad.append(f"{name}:{i}")
    assert not bad, bad
    assert (REPO / "LICENSE").read_text().lstrip().startswith("Apache License\n                           Version 2.0")


def test_public_command_replaces_temporary_and_machine_paths(tmp_path):
    from lerobot_grasp.datasets.cards import public_command

    cmd = (f"lerobot-grasp-record --dataset.root={tmp_path / 'ds'} --policy.path={REPO / 'policies' / 'grasp_cube_ppo'} "
           "--dataset.repo_id=me/demos --levels=[0,1] --output_dir=outputs/.sample_datasets.AbCd/demos "
           "--env.type=grasp_cube")
    out = public_command(cmd, cwd=str(REPO))
    assert out == ("lerobot-grasp-record --dataset.root=<tmp>/ds --policy.path=policies/grasp_cube_ppo "
                   "--dataset.repo_id=me/demos --levels=[0,1] --output_dir=<tmp>/demos --env.type=grasp_cube")
    assert public_command(out, cwd=str(REPO)) == out


def test_train_push_card_names_its_versions_and_no_temporary_paths(tmp_path):
    import lerobot_grasp

    out = tmp_path / "run"
    proc = run("lerobot-grasp-train", "--num_envs=8", "--policy.num_steps_per_env=4", "--policy.num_mini_batches=1",
               "--policy.actor_hidden_dims=[16]", "--policy.critic_hidden_dims=[16]", "--eval_freq=0",
               "--progress_bar=false", "--env.curriculum_level=1", "--max_iterations=1", f"--output_dir={out}",
               "--policy.push_to_hub=true", "--policy.repo_id=tester/fresh_ppo")
    assert proc.returncode == 0, proc.stderr[-3000:]
    card = HUB.hub.repos[("model", "tester/fresh_ppo")].commits[-1][1]["README.md"].decode()
    meta = _check_common(card, "policy")
    assert "datasets" not in meta and "**no dataset**" in card
    assert f"versions: lerobot_grasp {lerobot_grasp.__version__}, lerobot " in card
    assert "--output_dir=<tmp>/run" in card and str(tmp_path) not in card
    env = json.loads((out / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())["env"]
    assert (env["type"], env["curriculum_level"]) == ("grasp_cube", 1)  # --env.* without --env.type


def test_public_command_of_a_checkout_inside_a_temporary_dir(tmp_path):
    from lerobot_grasp.datasets.cards import public_command

    clone = Path(tempfile.mkdtemp(prefix="clone"))  # a checkout cloned into /tmp
    try:
        cmd = f"lerobot-grasp-record --policy.path={clone / 'policies' / 'grasp_cube_ppo'} --dataset.root={tmp_path / 'ds'}"
        assert public_command(cmd, cwd=str(clone)) == (
            "lerobot-grasp-record --policy.path=policies/grasp_cube_ppo --dataset.root=<tmp>/ds")
    finally:
        shutil.rmtree(clone)
