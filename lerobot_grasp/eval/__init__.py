"""Evaluation of policies on lerobot_grasp tasks (:mod:`lerobot_grasp.eval.evaluate`)."""

#: Seed of the first evaluation episode (held-out seeds: training's stay far below it). Here, not in
#: ``evaluate``, so that ``--help`` (scripts/cli_help.py) reads it without importing torch.
HELDOUT_SEED = 20_000_000
