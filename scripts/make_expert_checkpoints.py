"""Write the scripted experts as LeRobot checkpoint folders (``policies/grasp_expert``, ``policies/stack_expert``).

``lerobot-rollout`` loads its policy only from ``--policy.path`` (a folder with ``config.json``, weights and
processors), never from ``--policy.type``; the experts have no weights, so these folders hold their config,
the one placeholder parameter and LeRobot's default (identity) processors. Regenerate with
``python scripts/make_expert_checkpoints.py`` after changing an expert's config.
"""

from __future__ import annotations

import sys
from pathlib import Path

import lerobot_grasp.plugin  # noqa: F401  (registers the policy types)
from lerobot.policies import make_pre_post_processors
from lerobot.policies.factory import get_policy_class

from lerobot_grasp.datasets import cards
from lerobot_grasp.policies.grasp_expert.configuration_grasp_expert import GraspExpertConfig
from lerobot_grasp.policies.stack_expert.configuration_stack_expert import StackExpertConfig

CARD = """{front}
# {name}: the scripted {task} expert as a LeRobot checkpoint folder

Part of [lerobot-grasp]({url}).

No learned weights (one placeholder parameter): `lerobot-rollout` needs `--policy.path`, so this folder
lets LeRobot's own rollout/recorder drive the expert, e.g.

```bash
{cmd}
```

`--policy.type={name}` remains the way for `lerobot-eval`. Regenerate with
`python scripts/make_expert_checkpoints.py`.

{sections}
"""

CMDS = {
    "grasp_expert": "lerobot-rollout --robot.type=sim --robot.env.type=grasp_cube --policy.path=policies/grasp_expert "
    "--fps=25 --strategy.type=episodic --dataset.repo_id=local/rollout_grasp_demos ...",
    "stack_expert": "lerobot-rollout --robot.type=sim --robot.env.type=stack_blocks --policy.path=policies/stack_expert "
    "--fps=25 --strategy.type=episodic --dataset.repo_id=local/rollout_stack_demos ...",
}


def card(cfg, task: str, env_type: str) -> str:
    """The folder's model card (YAML, sensors, limitations: lerobot_grasp.datasets.cards)."""
    features = {k: {"shape": list(f.shape)} for k, f in cfg.input_features.items()}
    sec = cards.policy_sections(features, env_type, cards.EXPERT_NO_DATASET, kind="expert")
    body = "\n".join([*sec["statement"], "", *sec["training_data"], "", *sec["sensors"], "", *sec["limitations"]])
    front = cards.front_matter(cards.card_yaml("policy", env_type, ["scripted-expert", cfg.type]))
    return CARD.format(front=front, url=cards.PROJECT_URL, name=cfg.type, task=task, cmd=CMDS[cfg.type],
                       sections=body)


def write(cfg, out: Path, task: str, env_type: str) -> None:
    cfg.device = "cpu"
    policy = get_policy_class(cfg.type)(cfg)
    pre, post = make_pre_post_processors(cfg)
    out.mkdir(parents=True, exist_ok=True)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    (out / "README.md").write_text(card(cfg, task, env_type))


def main(root: str = "policies") -> None:
    write(GraspExpertConfig(), Path(root) / "grasp_expert", "GraspCube", "grasp_cube")
    write(StackExpertConfig(), Path(root) / "stack_expert", "StackBlocks", "stack_blocks")


if __name__ == "__main__":
    main(*sys.argv[1:])
