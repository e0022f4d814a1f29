"""What every lerobot-grasp Hub card says: YAML metadata, sensors, limitations, the producing command.

Shared by the model card (:func:`lerobot_grasp.datasets.hub.policy_card`, benchmarks/ship_stack_policy.py)
and the dataset card (:func:`write_dataset_card`, written by the recorder at every commit), which
lives here; :func:`command_line` is the producing command a card or sidecar names.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
from pathlib import Path

from lerobot_grasp.datasets.staging import write_text_atomic

PROJECT_URL = "https://github.com/lerobot-grasp/lerobot-grasp"
LICENSE = "apache-2.0"
PIPELINE_TAG = "robotics"

#: ``observation.environment_state`` of each task, in words.
ENV_STATE = {
    "grasp_cube": "the cube's position and orientation (quaternion) and the cube-minus-TCP offset",
    "stack_blocks": "each block's position and orientation (quaternion), its offsets to the TCP and to its "
                    "target on the tower, the offsets of the block to move next, and which block that is",
}
CAMERAS = {"front": "fixed camera in front of the table", "wrist": "camera on the Panda's hand"}


def is_privileged(features) -> bool:
    """Whether ``features`` (observation keys) include the simulator's exact object state."""
    return "observation.environment_state" in features


def simulated_statement(kind: str, privileged: bool = True) -> str:
    """The one paragraph every card carries (``kind``: ``dataset``, ``policy`` or ``expert``;
    ``privileged``: the features include ``observation.environment_state``)."""
    what = {"dataset": "Every frame of this dataset was generated",
            "expert": "This scripted policy was designed and evaluated"}.get(kind, "This policy was trained and evaluated")
    if not privileged:
        return (f"**Simulated, cameras and proprioception only.** {what} in MuJoCo simulation (a Franka "
                "Panda model), not on a real robot.  No privileged state: no `observation.environment_state`; "
                "the cube is seen only through the rendered cameras.")
    return (f"**Simulated, with privileged state.** {what} in MuJoCo simulation "
            "(a Franka Panda model), not on a real robot.  `observation.environment_state` is the exact "
            "object pose read from the simulator (privileged state): a real robot does not have it and "
            "needs a pose estimate from its own perception instead (docs/DEPLOY.md takes it from a ROS 2 "
            "pose topic).")


def sensors(features: dict[str, dict], env_type: str | None) -> list[str]:
    """A "Sensors" section: what each observation feature is (``features``: key -> {"shape": ...})."""
    lines = ["## Sensors", ""]
    for key, feat in features.items():
        shape = list(feat.get("shape") or [])
        dims = "x".join(map(str, shape))
        if key == "observation.state":
            lines.append(f"- `observation.state` ({dims}): the robot's own state, as a real Panda reports it: "
                         "joint positions and velocities, gripper opening, fingertip positions and the previous "
                         "action.")
        elif key == "observation.environment_state":
            what = ENV_STATE.get(env_type or "", "the objects' poses")
            lines.append(f"- `observation.environment_state` ({dims}): {what} -- **privileged**: exact, from the "
                         "simulator, not a sensor reading.")
        elif key.startswith("observation.images."):
            cam = key.rsplit(".", 1)[1]
            h, w = (shape[-3], shape[-2]) if len(shape) == 3 and shape[-1] == 3 else (shape[-2], shape[-1])
            lines.append(f"- `{key}` ({h}x{w} RGB): rendered {CAMERAS.get(cam, cam + ' camera')}.")
        elif key == "sim.qpos":
            lines.append(f"- `sim.qpos` ({dims}): MuJoCo joint positions of the whole scene (privileged; "
                         "replay and exact reproduction only).")
        elif key in ("next.reward", "next.success", "next.info"):
            lines.append(f"- `{key}` ({dims}): computed from the simulator's state (privileged).")
    has_cam = any(k.startswith("observation.images.") for k in features)
    lines += ["", "Cameras: " + ("rendered by MuJoCo (no noise, blur or exposure effects)." if has_cam else
                                 "none (state only).")]
    return lines


def limitations(kind: str, env_type: str | None, privileged: bool = True) -> list[str]:
    """A "Limitations" section (``kind``: ``dataset`` or ``policy``)."""
    lines = [
        "## Limitations",
        "",
        "- Simulation only: no claim is made about a real robot; the dynamics, contacts and (if any) rendered "
        "images differ from the real world.",
        "- Privileged object state: on a real robot `observation.environment_state` must come from a pose "
        "estimator, with its noise, latency and failures, none of which is simulated here." if privileged else
        "- Rendered cameras: MuJoCo images of a simplified Panda model (collision geometry) with randomised lights, "
        "colours, camera poses and pixel noise; real camera images (textures, the real links, motion blur, "
        "exposure) differ.",
        f"- One task distribution: {'three 5 cm blocks' if env_type == 'stack_blocks' else 'a 5 cm cube (distractors at the last level)'} on a "
        "table, the curriculum levels and randomisation presets of lerobot-grasp; other objects, scenes or "
        "robots are out of distribution.",
    ]
    if kind == "policy":
        lines.append("- Success rates are measured in the same simulator, on held-out seeds of that distribution.")
    else:
        lines.append("- Demonstrations by a scripted or learned policy, not by people: one strategy, "
                     "no recoveries from human-like mistakes.")
    return lines


def _temp_roots() -> list[str]:
    roots = {tempfile.gettempdir(), "/tmp", "/var/tmp", "/dev/shm"}
    return sorted({os.path.realpath(r) for r in roots} | roots, key=len, reverse=True)


def public_path(path: str, cwd: str | None = None) -> str:
    """A path as a public card may show it: temporary dirs -> ``<tmp>/NAME``, the checkout -> relative."""
    name = Path(path).name
    parts = Path(path).parts
    if any(p.startswith("pytest-of-") for p in parts) or any(
            p.startswith(".") and p not in (".", "..") and i < len(parts) - 1 for i, p in enumerate(parts)):
        return f"<tmp>/{name}"  # pytest's tmp_path, or a hidden scratch dir (mktemp -d outputs/.x.XXXX)
    if os.path.isabs(path):
        real = os.path.realpath(path)
        roots = [r.rstrip("/") for r in _temp_roots()]
        here = os.path.realpath(cwd or os.getcwd())
        # Inside the checkout -> relative, also when the checkout itself lives in a temp dir
        # (a clone in /tmp); not when the working directory *is* a temp root.
        if real.startswith(here.rstrip("/") + "/") and here.rstrip("/") not in roots:
            return os.path.relpath(real, here)
        for root in roots:
            if real == root or real.startswith(root + "/") or path.startswith(root + "/"):
                return f"<tmp>/{name}"
        home = os.path.expanduser("~")
        if home not in ("", "/") and path.startswith(home.rstrip("/") + "/"):
            return "~/" + path[len(home.rstrip("/")) + 1:]
    return path


_PATHISH = re.compile(r"(?<![\w<])((?:/|\.{0,2}[\w-]*/)[^\s'\"=,\]]*)")


def public_command(command: str, cwd: str | None = None) -> str:
    """``command`` as a card shows it: temporary and machine-specific paths replaced (see :func:`public_path`)."""
    return _PATHISH.sub(lambda m: public_path(m.group(1), cwd), command)


def card_yaml(kind: str, env_type: str | None, tags: list[str], datasets: list[str] | None = None) -> dict:
    """The card's YAML metadata (``kind``: ``policy`` or ``dataset``)."""
    meta: dict = {"license": LICENSE, "pipeline_tag": PIPELINE_TAG,
                  "tags": ["lerobot", "lerobot-grasp", "robotics", "simulation", "mujoco", "franka",
                           *([env_type] if env_type else []), *tags]}
    if kind == "policy":
        meta["library_name"] = "lerobot"
        if datasets:
            meta["datasets"] = list(datasets)
    else:
        meta["task_categories"] = ["robotics"]
    meta["tags"] = list(dict.fromkeys(meta["tags"]))
    return meta


def front_matter(meta: dict) -> str:
    """``---`` YAML ``---`` of a model card."""
    from huggingface_hub import ModelCardData

    return f"---\n{ModelCardData(**meta).to_yaml()}\n---"


def policy_sections(features: dict[str, dict], env_type: str | None, training_data: str,
                    kind: str = "policy") -> dict[str, list[str]]:
    """The sections every policy card has: statement, training data, sensors, limitations (``kind``: ``expert``
    for a scripted one)."""
    privileged = is_privileged(features)
    return {
        "statement": [simulated_statement(kind, privileged)],
        "training_data": ["## Training data", "", training_data],
        "sensors": sensors(features, env_type),
        "limitations": limitations("policy", env_type, privileged),
    }


EXPERT_NO_DATASET = ("No training and **no dataset**: a scripted controller (inverse kinematics and phase logic "
                     "on the simulator's exact object pose); the weights file holds one placeholder parameter.")
RL_NO_DATASET = ("Trained in simulation by reinforcement learning (PPO, `lerobot-grasp-train`): **no dataset**; "
                 "the policy learned from its own rollouts in the simulator.")
DAGGER_NO_DATASET = ("Distilled in simulation by DAgger (`lerobot-grasp-distill`): **no dataset**; a state policy "
                     "labelled, with its actions on the simulator's exact state, the frames of episodes this "
                     "policy itself drove.")


# ----------------------------------------------------------------------------- dataset card
def card_description(side: dict, meta=None) -> str:
    """The dataset card's description: provenance, sensors, limitations."""
    st = side.get("stats", {})
    prov = side.get("provenance", {})
    env = side.get("env", {})
    features = meta.info.features if meta is not None else {}
    lines = [
        f"Rollouts recorded with [lerobot-grasp]({PROJECT_URL}) (`lerobot-grasp-record`) in MuJoCo: "
        f"task `{env.get('type', '?')}` ({side.get('gym_id')}), \"{side.get('task_description')}\".",
        "",
        simulated_statement("dataset", meta is None or is_privileged(features)),
        "",
        f"- **Policy:** {prov.get('policy', '?')}",
        f"- **Episodes:** {st.get('episodes', 0)}, success rate "
        f"{100 * st.get('success_rate', 0):.1f}% ({st.get('successes', 0)} successes)",
        f"- **Curriculum levels:** " + ", ".join(
            f"level {lv}: {r['successes']}/{r['episodes']}" for lv, r in sorted(st.get("per_level", {}).items())),
        f"- **Env:** action_mode `{env.get('action_mode')}`, obs_type `{env.get('obs_type')}`, "
        f"image_size {env.get('image_size')}, fps {env.get('fps')}, episode_length {env.get('episode_length')}",
        f"- **Versions:** " + ", ".join(f"{k} {v}" for k, v in side.get("versions", {}).items()),
        f"- **Seeds:** episode `i` was played with seed `{side.get('seed')} + i` "
        "(`env.reset(seed=...)` reproduces it)",
        f"- **Command:** `{public_command(prov.get('command', '?'))}`",
        "",
        "Per-episode `success`, `sum_reward`, `curriculum_level` and `seed` are columns of "
        "`meta/episodes/`; `sim.qpos` (MuJoCo joint positions) drives `lerobot-grasp-replay`'s 3D scene; "
        "`next.info` holds the reward terms and phase flags named in `meta/info.json`.",
        "",
        *[line.replace("## ", "### ", 1) for line in sensors(features, env.get("type"))],
        "",
        *[line.replace("## ", "### ", 1) for line in limitations("dataset", env.get("type"),
                                                                  meta is None or is_privileged(features))],
    ]
    return "\n".join(lines)


def dataset_card(side: dict, meta) -> str:
    """``README.md`` of a dataset: LeRobot's dataset card with our YAML and the recording's provenance."""
    from lerobot.datasets.utils import create_lerobot_dataset_card

    env_type = side.get("env", {}).get("type")
    yaml_meta = card_yaml("dataset", env_type, [])
    card = create_lerobot_dataset_card(
        tags=[t for t in yaml_meta["tags"] if t.lower() != "lerobot"], dataset_info=meta.info,
        license=LICENSE, repo_id=meta.repo_id, url=PROJECT_URL, paper="none (a software project)",
        dataset_description=card_description(side, meta),
        citation_bibtex=("@software{lerobot_grasp,\n  title = {lerobot-grasp: MuJoCo Franka manipulation for LeRobot},\n"
                         f"  url = {{{PROJECT_URL}}},\n  version = {{{side.get('versions', {}).get('lerobot_grasp', '')}}}\n}}"),
    )
    card.data.pipeline_tag = PIPELINE_TAG
    return str(card)


def write_dataset_card(root: Path, side: dict, meta) -> None:
    """Write :func:`dataset_card` as ``root/README.md`` (atomically)."""
    write_text_atomic(root / "README.md", dataset_card(side, meta))


def rewrite_dataset_card(root: Path) -> Path:
    """Regenerate ``root/README.md`` of a recorded dataset from its metadata and sidecar (no re-recording)."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from lerobot_grasp.datasets.recorder import SIDECAR

    root = Path(root)
    side_path = root / SIDECAR
    if not side_path.exists():
        raise FileNotFoundError(f"{root} has no {SIDECAR}: not recorded by lerobot-grasp-record")
    side = json.loads(side_path.read_text())
    repo_id = side.get("repo_id") or _card_repo_id(root)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    write_dataset_card(root, side, meta)
    return root / "README.md"


def _card_repo_id(root: Path) -> str:
    """The repo id the existing card names (its visualizer link), else ``local/<dir name>``."""
    card = root / "README.md"
    m = re.search(r"visualize_dataset\?path=([\w.-]+/[\w.-]+)", card.read_text()) if card.exists() else None
    return m.group(1) if m else f"local/{root.name}"


def command_line() -> str:
    """This process's command line, as a card or sidecar may show it (temporary paths replaced)."""
    return public_command(" ".join([Path(sys.argv[0]).name, *sys.argv[1:]]))
