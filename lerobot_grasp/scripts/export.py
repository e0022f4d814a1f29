"""``lerobot-grasp-export --policy.path=DIR --output_dir=OUT``: TorchScript + ONNX, parity-checked."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field

import draccus

from lerobot_grasp.scripts import run_cli


@dataclass
class PolicyArgs:
    path: str = ""


@dataclass
class ExportConfig:
    policy: PolicyArgs = field(default_factory=PolicyArgs)
    output_dir: str = "outputs/export"
    formats: list[str] = field(default_factory=lambda: ["torchscript", "onnx"])


def export_cli() -> None:
    cfg = draccus.parse(config_class=ExportConfig)
    if not cfg.policy.path:
        raise SystemExit("give --policy.path=DIR (a LeRobot grasp_ppo pretrained directory)")
    bad = set(cfg.formats) - {"torchscript", "onnx"}
    if bad:
        raise SystemExit(f"--formats: unknown {sorted(bad)}; choose from torchscript, onnx")
    from lerobot_grasp.deploy.export import export_policy

    meta = export_policy(cfg.policy.path, cfg.output_dir, tuple(cfg.formats))
    print(json.dumps({"output_dir": cfg.output_dir, "files": meta["files"], "parity_max_abs_diff": meta["parity_max_abs_diff"]}, indent=2))


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    run_cli("lerobot-grasp-export", export_cli)


if __name__ == "__main__":
    main()
