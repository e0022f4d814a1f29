"""``lerobot-grasp-push``: upload a recorded dataset or a pretrained policy to the Hub.

    lerobot-grasp-push --path=outputs/datasets/me/demos --repo_id=me/demos            # a dataset root
    lerobot-grasp-push --path=outputs/run/checkpoints/last/pretrained_model --repo_id=me/grasp_ppo

The kind is detected (``meta/info.json``: dataset; ``config.json`` + ``model.safetensors``: policy).
Policies get a model card (metrics, curriculum, env version, producing command) unless the dir has
its own ``README.md``.  The endpoint and token come from ``HF_ENDPOINT`` / ``HF_TOKEN``.
"""

import logging
from dataclasses import dataclass
from pathlib import Path

import draccus
from lerobot_grasp.scripts import run_cli

REPO_TYPES = ("auto", "dataset", "model")


@dataclass
class PushConfig:
    path: Path | None = None
    repo_id: str | None = None
    repo_type: str = "auto"
    private: bool = False

    def validate(self) -> str:
        if self.path is None or self.repo_id is None:
            raise ValueError("give --path=DIR and --repo_id=user/name")
        if self.repo_id.count("/") != 1:
            raise ValueError(f"repo_id must look like 'user/name', got {self.repo_id!r}")
        if self.repo_type not in REPO_TYPES:
            raise ValueError(f"repo_type must be one of {REPO_TYPES}, got {self.repo_type!r}")
        path = Path(self.path)
        if not path.is_dir():
            raise FileNotFoundError(f"{path} is not a directory")
        if self.repo_type != "auto":
            return self.repo_type
        if (path / "meta" / "info.json").exists():
            return "dataset"
        if (path / "config.json").exists():
            return "model"
        raise ValueError(f"{path} is neither a LeRobot dataset (meta/info.json) nor a pretrained policy (config.json)")


@draccus.wrap()
def push_cli(cfg: PushConfig) -> str:
    from lerobot_grasp.datasets.hub import push_dataset, push_policy

    kind = cfg.validate()
    if kind == "dataset":
        url = push_dataset(cfg.repo_id, Path(cfg.path), private=cfg.private)
    else:
        url = push_policy(Path(cfg.path), cfg.repo_id, private=cfg.private)
    print(f"pushed {kind} {cfg.path} -> {url}")
    return url


def main() -> None:
    logging.basicConfig(level=logging.WARNING)
    run_cli("lerobot-grasp-push", push_cli)


if __name__ == "__main__":
    main()
