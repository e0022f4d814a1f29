"""Learning-curve figure: return, success per curriculum level, and the level, against env steps."""

from __future__ import annotations

from pathlib import Path


def _save(fig, path: Path, title: str) -> None:
    """Title, layout, and an atomic write (a temporary file renamed over ``path``)."""
    import matplotlib.pyplot as plt

    fig.suptitle(title)
    fig.tight_layout()
    tmp = Path(path).with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)


def plot_learning_curve(history: list[dict], path: Path, title: str = "PPO") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        return
    steps = [h["env_steps"] / 1e6 for h in history]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(steps, [h.get("mean_return", float("nan")) for h in history], color="tab:blue")
    axes[0].set_ylabel("episode return")
    levels = sorted({int(k[len("success_level"):]) for h in history for k in h if k.startswith("success_level")})
    for lv in levels:
        xs = [s for s, h in zip(steps, history) if f"success_level{lv}" in h]
        ys = [h[f"success_level{lv}"] for h in history if f"success_level{lv}" in h]
        axes[1].plot(xs, ys, label=f"level {lv} (train, stochastic)")
    ev = [(s, h["eval_success"]) for s, h in zip(steps, history) if "eval_success" in h]
    if ev:
        axes[1].plot(*zip(*ev), "k.-", label="eval, last level (deterministic)")
    axes[1].set_ylabel("success rate")
    axes[1].set_ylim(-0.02, 1.02)
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(fontsize=8, loc="lower right")
    axes[2].step(steps, [h["curriculum_level"] for h in history], where="post", color="tab:green")
    axes[2].set_ylabel("curriculum level")
    axes[2].set_xlabel("env steps (millions)")
    _save(fig, path, title)


def plot_distill_curve(history: list[dict], path: Path, title: str = "DAgger: camera student from the state teacher") -> None:
    """The student's success in the envs it drove (per level) and its imitation loss, per iteration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        return
    frames = [h["frames"] / 1e3 for h in history]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    levels = sorted({int(k[len("student_success_level"):]) for h in history for k in h
                     if k.startswith("student_success_level")})
    for lv in levels:
        pts = [(f, h[f"student_success_level{lv}"]) for f, h in zip(frames, history) if f"student_success_level{lv}" in h]
        axes[0].plot(*zip(*pts), ".-", label=f"student, level {lv}")
    axes[0].plot(frames, [h["beta"] for h in history], "k:", label="beta (share of teacher-driven envs)")
    axes[0].set_ylabel("success rate (training episodes)")
    axes[0].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[1].semilogy(frames, [h["loss"] for h in history], color="tab:red")
    axes[1].set_ylabel("imitation loss (MSE to teacher)")
    axes[1].set_xlabel("DAgger frames collected (thousands)")
    _save(fig, path, title)
