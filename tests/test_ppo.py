"""PPO: math against plain references, learning smoke test, checkpoints, resume, distributed."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig
from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import ActorCritic, RunningNorm
from lerobot_grasp.rl.ppo import PPO, TrainingDiverged, gaussian_kl, surrogate_loss, value_loss
from lerobot_grasp.rl.storage import compute_gae

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]
TINY = [
    "--num_envs=32", "--policy.num_steps_per_env=8", "--policy.num_mini_batches=2", "--policy.num_learning_epochs=2",
    "--policy.actor_hidden_dims=[32,32]", "--policy.critic_hidden_dims=[32,32]", "--eval_freq=0",
    "--progress_bar=false", "--env.type=grasp_cube", "--env.action_mode=ee_delta_pos",
]


def run_cli(*args, timeout=600, env_extra=None, exe="lerobot-grasp-train"):
    env = dict(os.environ, MUJOCO_GL="egl", OMP_NUM_THREADS="1", **(env_extra or {}))
    return subprocess.run([str(BIN / exe), *args], capture_output=True, text=True, timeout=timeout, env=env)


def test_gae_matches_plain_reference(rng):
    T, N, gamma, lam = 7, 3, 0.97, 0.9
    rewards, values = rng.normal(size=(T, N)), rng.normal(size=(T, N))
    dones = (rng.random((T, N)) < 0.25).astype(float)
    last_value = rng.normal(size=N)
    ref_adv = np.zeros((T, N))
    for n in range(N):  # the textbook recursion, one env at a time
        gae = 0.0
        for t in reversed(range(T)):
            nv = last_value[n] if t == T - 1 else values[t + 1, n]
            delta = rewards[t, n] + gamma * nv * (1 - dones[t, n]) - values[t, n]
            gae = delta + gamma * lam * (1 - dones[t, n]) * gae
            ref_adv[t, n] = gae
    adv, ret = compute_gae(*(torch.tensor(x) for x in (rewards, values, dones, last_value)), gamma, lam)
    np.testing.assert_allclose(adv.numpy(), ref_adv, atol=1e-12)
    np.testing.assert_allclose(ret.numpy(), ref_adv + values, atol=1e-12)


def test_clipped_losses_match_reference(rng):
    logp, old, adv = (torch.tensor(rng.normal(size=50) * s) for s in (0.5, 0.5, 1.0))
    clip = 0.2
    ratio = np.exp(logp.numpy() - old.numpy())
    ref = np.mean(np.maximum(-adv.numpy() * ratio, -adv.numpy() * np.clip(ratio, 1 - clip, 1 + clip)))
    assert surrogate_loss(logp, old, adv, clip).item() == pytest.approx(ref, abs=1e-12)
    v, v_old, ret = (torch.tensor(rng.normal(size=50)) for _ in range(3))
    vc = v_old.numpy() + np.clip(v.numpy() - v_old.numpy(), -clip, clip)
    ref_v = np.mean(np.maximum((v.numpy() - ret.numpy()) ** 2, (vc - ret.numpy()) ** 2))
    assert value_loss(v, v_old, ret, clip, True).item() == pytest.approx(ref_v, abs=1e-12)
    assert value_loss(v, v_old, ret, clip, False).item() == pytest.approx(np.mean((ret.numpy() - v.numpy()) ** 2))


def test_gaussian_kl_matches_torch(rng):
    mu0, mu1 = (torch.tensor(rng.normal(size=(20, 4))) for _ in range(2))
    s0, s1 = (torch.tensor(rng.uniform(0.2, 2.0, size=(20, 4))) for _ in range(2))
    ref = torch.distributions.kl_divergence(torch.distributions.Normal(mu0, s0), torch.distributions.Normal(mu1, s1)).sum(-1)
    torch.testing.assert_close(gaussian_kl(mu0, s0, mu1, s1), ref)


def test_running_norm_matches_numpy(rng):
    norm = RunningNorm(3)
    chunks = [rng.normal(loc=2.0, scale=3.0, size=(n, 3)) for n in (5, 17, 40)]
    for c in chunks:
        norm.update(torch.tensor(c))
    allx = np.concatenate(chunks)
    np.testing.assert_allclose(norm.mean.numpy(), allx.mean(0), atol=1e-10)
    np.testing.assert_allclose(norm.var.numpy(), allx.var(0), atol=1e-10)


def test_nan_guard_stops_with_a_clear_message():
    cfg = GraspPPOConfig(num_steps_per_env=4)
    model = ActorCritic(5, 2, cfg)
    ppo = PPO(model, cfg, "cpu", generator=torch.Generator().manual_seed(0))
    ppo.init_storage(num_envs=8, obs_dim=5, action_dim=2)
    st = ppo.storage
    for _ in range(4):
        st.add(torch.randn(8, 5), torch.randn(8, 2), torch.zeros(8), torch.zeros(8), torch.full((8,), float("nan")),
               torch.zeros(8), torch.zeros(8, 2), torch.ones(8, 2))
    st.finish(torch.zeros(8), 0.99, 0.95)
    with pytest.raises(TrainingDiverged, match="not finite"):
        ppo.update()


def test_process_env_step_scales_rewards_and_bootstraps_time_outs():
    """act -> process_env_step stores the step; a time-out (truncated, not terminated) gets
    + gamma * V(final obs), a termination does not; compute_returns fills the returns."""
    cfg = GraspPPOConfig(num_steps_per_env=1, reward_scale=0.5, gamma=0.9)
    model = ActorCritic(3, 2, cfg)
    ppo = PPO(model, cfg, "cpu", generator=torch.Generator().manual_seed(0))
    ppo.init_storage(num_envs=3, obs_dim=3, action_dim=2)
    obs, final = torch.randn(3, 3), torch.randn(3, 3)
    actions = ppo.act(obs)
    assert actions.shape == (3, 2)
    # Same generator seed, same model: the same sampled actions (the noise comes from the generator).
    again = PPO(model, cfg, "cpu", generator=torch.Generator().manual_seed(0))
    again.init_storage(3, 3, 2)
    torch.testing.assert_close(again.act(obs), actions, rtol=0, atol=0)
    rewards = np.array([1.0, 2.0, 3.0])
    term, trunc = np.array([False, True, False]), np.array([False, True, True])
    ppo.process_env_step(rewards, term, trunc, final)
    with torch.no_grad():
        v_final = model.value(model.normalize(final))
    expected = torch.tensor(rewards * 0.5, dtype=torch.float32) + 0.9 * v_final * torch.tensor([0.0, 0.0, 1.0])
    torch.testing.assert_close(ppo.storage.rewards[0], expected)
    torch.testing.assert_close(ppo.storage.dones[0], torch.tensor([0.0, 1.0, 1.0]))
    torch.testing.assert_close(ppo.storage.actions[0], actions)
    ppo.compute_returns(obs)
    assert torch.isfinite(ppo.storage.returns).all()


def test_bc_weight_decays_linearly_and_needs_expert_actions():
    cfg = GraspPPOConfig(num_steps_per_env=2)
    model = ActorCritic(3, 2, cfg)
    ppo = PPO(model, cfg, "cpu", bc_coef=2.0, bc_decay_iterations=4)
    ppo.init_storage(4, 3, 2, expert_actions=True)
    assert [ppo.bc_weight(i) for i in (0, 2, 4, 9)] == [2.0, 1.0, 0.0, 0.0]
    ppo.init_storage(4, 3, 2, expert_actions=False)  # no expert: no BC term, whatever the coefficient
    assert ppo.bc_weight(0) == 0.0


def test_runner_config_rejects_bad_loop_values():
    from lerobot_grasp.rl.config import RunnerConfig

    RunnerConfig().validate()
    for kwargs, message in [({"log_freq": 0}, "log_freq must be >= 1"), ({"save_freq": 0}, "save_freq must be >= 1"),
                            ({"expert": "stack_expert"}, "bc_coef is 0"), ({"target_success": 1.5}, "target_success")]:
        with pytest.raises(ValueError, match=message):
            RunnerConfig(**kwargs).validate()


@pytest.mark.parametrize(
    "flag, message",
    [("--policy.learning_rate=-1", "learning_rate must be > 0"), ("--num_envs=0", "num_envs must be >= 1"),
     ("--policy.activation=gelu2", "activation must be one of"), ("--curriculum.success_threshold=2", "success_threshold")],
)
def test_bad_config_values_rejected(tmp_path, flag, message):
    proc = run_cli("--max_iterations=1", f"--output_dir={tmp_path / 'x'}", flag, timeout=120)
    assert proc.returncode != 0
    assert message in proc.stderr + proc.stdout
    assert not (tmp_path / "x" / "checkpoints").exists()


def test_smoke_learning_return_rises(tmp_path):
    """A tiny config of the real preset raises the reward it collects within a minute on 2 cores."""
    out = tmp_path / "smoke"
    proc = run_cli(
        f"--config_path={ROOT / 'configs' / 'grasp_cube_ppo_cpu.yaml'}", "--num_envs=128", "--max_iterations=20",
        "--policy.actor_hidden_dims=[64,64]", "--policy.critic_hidden_dims=[64,64]", "--eval_freq=0",
        "--progress_bar=false", f"--output_dir={out}", timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    hist = json.loads((out / "checkpoints" / "last" / "training_state" / "trainer_state.json").read_text())["history"]
    reward = [h["mean_step_reward"] for h in hist]  # env reward per step, before any scaling
    assert len(reward) == 20
    assert np.mean(reward[-3:]) > np.mean(reward[:3]) * 1.3, reward
    assert (out / "learning_curve.png").stat().st_size > 10_000
    assert list((out / "tensorboard").iterdir())


def test_resume_is_exact(tmp_path):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert run_cli(*TINY, "--max_iterations=4", "--save_freq=2", f"--output_dir={straight}").returncode == 0
    p = run_cli(*TINY, "--max_iterations=2", "--save_freq=2", f"--output_dir={resumed}")
    assert p.returncode == 0, p.stderr[-2000:]
    # Resuming takes the saved config; only the iteration budget comes from this command line.
    p = run_cli(f"--output_dir={resumed}", "--resume=true", "--max_iterations=4")
    assert p.returncode == 0, p.stderr[-3000:]
    a = load_file(straight / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
    b = load_file(resumed / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    # Refuses to overwrite a run, and to resume nothing.
    p = run_cli(*TINY, "--max_iterations=2", f"--output_dir={straight}")
    assert p.returncode != 0 and "--resume=true" in p.stderr
    p = run_cli(f"--output_dir={tmp_path / 'none'}", "--resume=true")
    assert p.returncode != 0 and "does not exist" in p.stderr


def test_best_checkpoint_is_the_best_evaluation(tmp_path):
    """checkpoints/best = the first checkpoint with the highest in-training evaluation; last moves on."""
    out = tmp_path / "run"
    args = [a for a in TINY if not a.startswith("--eval_freq")]
    p = run_cli(*args, "--max_iterations=4", "--curriculum.start_level=3", "--eval_freq=1", "--eval_episodes=4",
                "--save_freq=100", f"--output_dir={out}")
    assert p.returncode == 0, p.stderr[-3000:]
    hist = json.loads((out / "checkpoints" / "last" / "training_state" / "trainer_state.json").read_text())["history"]
    evals = [(h["iteration"], h["eval_success"]) for h in hist if "eval_success" in h]
    assert len(evals) == 4
    best_it = max(evals, key=lambda e: (e[1], -e[0]))[0]
    best = out / "checkpoints" / "best"
    assert best.is_symlink() and best.resolve().name == f"{best_it:06d}"
    assert (best / "pretrained_model" / "model.safetensors").exists()
    assert (out / "checkpoints" / "last").resolve().name == "000004"
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["best_iteration"] == best_it and summary["best_eval_success"] == max(e[1] for e in evals)


def test_saved_policy_runs_in_lerobot_eval(tmp_path):
    out = tmp_path / "run"
    assert run_cli(*TINY, "--max_iterations=1", f"--output_dir={out}").returncode == 0
    pm = out / "checkpoints" / "last" / "pretrained_model"
    ev = tmp_path / "eval"
    proc = run_cli(
        f"--policy.path={pm}", "--env.type=grasp_cube", "--env.action_mode=ee_delta_pos", "--eval.n_episodes=2",
        "--eval.batch_size=2", "--env.render_height=64", "--env.render_width=64", f"--output_dir={ev}",
        exe="lerobot-eval",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((ev / "eval_info.json").read_text())["overall"]
    assert info["n_episodes"] == 2


def test_two_process_distributed_run(tmp_path):
    out = tmp_path / "ddp"
    cmd = [str(BIN / "torchrun"), "--nproc_per_node=2", "--master_port=29517", str(BIN / "lerobot-grasp-train"),
           *TINY, "--max_iterations=3", "--save_freq=3", f"--output_dir={out}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, MUJOCO_GL="egl", OMP_NUM_THREADS="1"))
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "ranks in sync" in proc.stderr
    state = json.loads((out / "checkpoints" / "last" / "training_state" / "trainer_state.json").read_text())
    assert state["world_size"] == 2 and state["iteration"] == 3
    # Both ranks' env batches were stepped: env steps count the two batches.
    assert state["env_steps"] == 3 * 8 * 32 * 2
    assert (out / "checkpoints" / "last" / "training_state" / "rank1_state.safetensors").exists()
    # Resumable with a different number of ranks: weights, optimiser and curriculum carry over.
    proc = subprocess.run([str(BIN / "lerobot-grasp-train"), f"--output_dir={out}", "--resume=true",
                           "--max_iterations=4"], capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, MUJOCO_GL="egl"))
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "written by 2 rank(s), this run has 1" in proc.stderr
    state = json.loads((out / "checkpoints" / "last" / "training_state" / "trainer_state.json").read_text())
    assert state["world_size"] == 1 and state["iteration"] == 4
    assert state["env_steps"] == 3 * 8 * 32 * 2 + 8 * 32


def test_shipped_policy_still_grasps(tmp_path):
    """policies/grasp_cube_ppo keeps working with the current env (a physics/obs regression guard)."""
    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.eval.evaluate import Condition, LeRobotPolicyRunner, run_condition

    env_cfg = GraspCubeEnv(action_mode="ee_delta_pos_yaw")
    path = Path(__file__).resolve().parents[1] / "policies" / "grasp_cube_ppo"
    runner = LeRobotPolicyRunner.from_pretrained(path, env_cfg, device="cpu")
    row = run_condition(runner, Condition("level3", 3), 20, env_cfg, seed=777)
    assert row["success_rate"] >= 0.85, row
