"""The GraspCube scripted expert's joint-7 (wrist) target jumps and success, 100 level-3 episodes.

    python benchmarks/bench_expert_smoothness.py [--episodes 100] [--level 3] [--seed 5000] [--json OUT]

A demo must not contain one-frame wrist flips: counts the episodes whose joint-7 target moves by
more than 0.5 rad between consecutive control steps, the largest such jump, and the success rate.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from _common import parser, write_json  # noqa: E402

import lerobot_grasp.plugin  # noqa: E402,F401
from lerobot_grasp.envs.configs import GraspCubeEnv  # noqa: E402
from lerobot_grasp.envs.robot import unnormalize_joint_pos  # noqa: E402
from lerobot_grasp.policies.experts.grasp_cube_expert import GraspCubeExpert  # noqa: E402


def main() -> None:
    p = parser(__doc__, seed=5000)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--level", type=int, default=3)
    args = p.parse_args()
    cfg = GraspCubeEnv(action_mode="joint_pos", curriculum_level=args.level)
    env = cfg.make_batched(args.episodes, evaluation=True)
    obs, _ = env.reset(seed=list(range(args.seed, args.seed + args.episodes)))
    expert = GraspCubeExpert()
    success, jumps, largest, prev = np.zeros(args.episodes, bool), np.zeros(args.episodes, int), 0.0, None
    for _ in range(cfg.episode_length):
        action = expert.act(obs["agent_pos"], obs["environment_state"])
        q7 = unnormalize_joint_pos(action[:, :7])[:, 6]
        if prev is not None:
            d = np.abs(q7 - prev)
            jumps += d > 0.5
            largest = max(largest, float(d.max()))
        prev = q7
        obs, _r, _term, _trunc, info = env.step(action)
        success |= info["is_success"]
    env.close()
    out = {"episodes": args.episodes, "level": args.level, "seeds": [args.seed, args.seed + args.episodes - 1],
           "success_rate": float(success.mean()), "episodes_with_wrist_jump_over_0.5_rad": int((jumps > 0).sum()),
           "largest_wrist_target_jump_rad": largest}
    print(out)
    write_json(args.json, out)


if __name__ == "__main__":
    main()
