"""Hugging Face Hub push and pull of recorded datasets and trained policies.

A dataset push is ``create_repo`` -> one ``upload_folder`` commit (all files, the dataset card
included) -> the ``v3.0`` codebase tag.  LeRobot only loads a Hub dataset that carries the tag, and
the tag moves last: a push that fails midway leaves the repo as it was (at worst an untagged
commit, which ``LeRobotDataset(repo_id)`` refuses), and rerunning the push completes it.

The card is written locally by the recorder (``README.md``) and uploaded as a plain file:
``RepoCard.push_to_hub`` validates YAML against the production Hub whatever ``HF_ENDPOINT`` says.

Tokens come from huggingface_hub's usual sources (``HF_TOKEN``, ``hf auth login``) and are never
logged.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

log = logging.getLogger("lerobot_grasp.hub")


class HubError(RuntimeError):
    """A Hub operation failed; the message says what and how to retry."""


def endpoint() -> str:
    from huggingface_hub import constants

    return constants.ENDPOINT


def _explain(exc: BaseException, what: str, retry: str) -> HubError:
    exc = _hub_cause(exc)
    import httpx
    from huggingface_hub.errors import HfHubHTTPError, RepositoryNotFoundError

    if isinstance(exc, RepositoryNotFoundError):
        reason = "repository not found (or no access with the current token)"
    elif isinstance(exc, HfHubHTTPError):
        code = getattr(exc.response, "status_code", "?")
        reason = f"the Hub answered HTTP {code}: {str(exc).splitlines()[0]}"
    elif isinstance(exc, (httpx.HTTPError, OSError)):
        reason = f"cannot reach the Hub at {endpoint()} ({type(exc).__name__}: {exc}); check the network or HF_ENDPOINT"
    else:
        reason = f"{type(exc).__name__}: {exc}"
    return HubError(f"{what} failed: {reason}. {retry}")


def _hub_errors():
    """Exceptions a Hub call may end in (huggingface_hub wraps LFS upload errors in RuntimeError)."""
    import httpx
    from huggingface_hub.errors import HfHubHTTPError

    return (HfHubHTTPError, httpx.HTTPError, OSError, RuntimeError)


def _hub_cause(exc: BaseException) -> BaseException:
    """The HTTP or network error inside ``exc``'s cause chain (``exc`` itself if none)."""
    import httpx
    from huggingface_hub.errors import HfHubHTTPError

    cur = exc
    while cur is not None:
        if isinstance(cur, (HfHubHTTPError, httpx.HTTPError, OSError)):
            return cur
        cur = cur.__cause__ or cur.__context__
    return exc


def probe(retry: str) -> None:
    """Fail fast (one request, no back-off retries) when the endpoint cannot be reached at all."""
    import httpx

    try:
        httpx.get(f"{endpoint()}/api/whoami-v2", timeout=10.0)
    except httpx.TransportError as exc:
        raise HubError(f"cannot reach the Hub at {endpoint()} ({type(exc).__name__}: {exc}); check the network or "
                       f"HF_ENDPOINT. {retry}") from exc


def check_complete_dataset(root: Path) -> dict:
    """``root`` must be a finalized local LeRobot v3 dataset (not a recorder's staging folder)."""
    info_path = Path(root) / "meta" / "info.json"
    if not info_path.exists():
        raise FileNotFoundError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    info = json.loads(info_path.read_text())
    if info.get("codebase_version") != "v3.0":
        raise ValueError(f"{root} is a {info.get('codebase_version')} dataset; only v3.0 is pushed")
    if Path(root).name.endswith(".staging"):
        raise ValueError(f"{root} is an uncommitted staging folder; push the dataset root instead")
    return info


def push_dataset(repo_id: str, root: Path, private: bool = False, branch: str | None = None) -> str:
    """Upload a local dataset; the ``v3.0`` tag is created last (the 'complete' mark)."""
    from huggingface_hub import HfApi
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    root = Path(root)
    check_complete_dataset(root)
    api = HfApi()
    retry = (f"The local dataset at {root} is unchanged; rerun the push (lerobot-grasp-push --path={root} "
             f"--repo_id={repo_id} --repo_type=dataset) to complete it.")
    probe(retry)
    try:
        api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
        if branch:
            api.create_branch(repo_id, branch=branch, repo_type="dataset", exist_ok=True)
        api.upload_folder(repo_id=repo_id, folder_path=root, repo_type="dataset", revision=branch,
                          ignore_patterns=["images/*", "images/**", "*.tmp"],
                          commit_message=f"lerobot-grasp: dataset {root.name}")
        refs = api.list_repo_refs(repo_id, repo_type="dataset")
        if any(t.name == CODEBASE_VERSION for t in refs.tags):
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        api.create_tag(repo_id, tag=CODEBASE_VERSION, revision=branch, repo_type="dataset")
    except _hub_errors() as exc:
        raise _explain(exc, f"pushing dataset {repo_id}", retry) from exc
    url = f"{endpoint()}/datasets/{repo_id}"
    log.info("pushed dataset to %s", url)
    return url


def push_policy(path: Path, repo_id: str, private: bool = False, card: str | None = None) -> str:
    """Upload a pretrained policy dir (config, safetensors weights, processors) and its model card.

    One commit: the dir's own ``README.md`` if it has one, else ``card`` (or :func:`policy_card`).
    The local dir is not modified.
    """
    from huggingface_hub import CommitOperationAdd, HfApi

    path = Path(path)
    for needed in ("config.json", "model.safetensors"):
        if not (path / needed).exists():
            raise FileNotFoundError(f"{path} is not a pretrained policy dir (no {needed})")
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix in (".json", ".safetensors", ".png", ".md"))
    ops = [CommitOperationAdd(path_in_repo=p.name, path_or_fileobj=str(p)) for p in files]
    if not (path / "README.md").exists():
        ops.append(CommitOperationAdd(path_in_repo="README.md",
                                      path_or_fileobj=(card or policy_card(path, repo_id)).encode()))
    api = HfApi()
    retry = f"Rerun the push to complete it ({path} is unchanged)."
    probe(retry)
    try:
        api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        api.create_commit(repo_id=repo_id, repo_type="model", operations=ops,
                          commit_message=f"lerobot-grasp: policy {path.name}")
    except _hub_errors() as exc:
        raise _explain(exc, f"pushing policy {repo_id}", retry) from exc
    url = f"{endpoint()}/{repo_id}"
    log.info("pushed policy to %s", url)
    return url


def resolve_pretrained(path_or_repo: str) -> Path:
    """A local pretrained dir as is; otherwise a Hub model repo id, downloaded (safetensors + json only)."""
    p = Path(path_or_repo)
    if p.exists():
        return p
    if path_or_repo.count("/") != 1 or path_or_repo.startswith((".", "/")):
        raise FileNotFoundError(f"policy path {path_or_repo!r} does not exist (and is not a Hub repo id 'user/name')")
    from huggingface_hub import snapshot_download

    try:
        return Path(snapshot_download(path_or_repo, repo_type="model", allow_patterns=["*.json", "*.safetensors", "*.md"]))
    except _hub_errors() as exc:
        raise _explain(exc, f"downloading policy {path_or_repo}", "Check the repo id, the token and HF_ENDPOINT.") from exc


def policy_card(path: Path, repo_id: str, command: str | None = None) -> str:
    """Model card of a grasp_ppo (or any) pretrained dir: metrics, curriculum, env version, command.

    YAML: ``pipeline_tag: robotics``, ``license``, ``datasets`` (the ``train_config.json``'s
    dataset, if it was trained on one); sections on the training data, sensors and limitations,
    and the producing command with temporary paths replaced (:func:`cards.public_command`).
    """
    from huggingface_hub import ModelCard

    import lerobot_grasp
    from lerobot_grasp.datasets import cards

    path = Path(path)
    cfg = json.loads((path / "config.json").read_text())
    train = json.loads((path / "train_config.json").read_text()) if (path / "train_config.json").exists() else {}
    run_dir = path.parent.parent.parent if path.parent.parent.name == "checkpoints" else None
    summary_path = next((q for q in [path / "train_summary.json", run_dir and run_dir / "train_summary.json"]
                         if q and q.exists()), None)
    summary = json.loads(summary_path.read_text()) if summary_path else {}
    eval_path = path / "eval_info.json"
    evals = json.loads(eval_path.read_text()) if eval_path.exists() else {}
    env = train.get("env", {})
    env_type = env.get("type")
    dataset_id = (train.get("dataset") or {}).get("repo_id")
    datasets = [dataset_id] if dataset_id else []
    pretrained = (train.get("policy") or {}).get("pretrained_path")
    versions = summary.get("versions") or {}
    if datasets:
        data = [f"Trained by imitation on the dataset `{dataset_id}` (LeRobot's `lerobot-train`)."]
    else:
        data = [cards.RL_NO_DATASET]
    if pretrained:
        data.append(f"It started from the pretrained policy `{cards.public_path(str(pretrained))}`.")
    sections = cards.policy_sections(cfg.get("input_features", {}), env_type, " ".join(data))
    version_line = ((", ".join(f"{k} {v}" for k, v in versions.items()) + " at training" if versions else
                     "not recorded at training") + f"; card written with lerobot_grasp {lerobot_grasp.__version__}")
    lines = [
        f"# {repo_id}",
        "",
        f"A `{cfg.get('type')}` policy for the [lerobot-grasp]({cards.PROJECT_URL}) task `{env_type or '?'}` "
        "(MuJoCo, Franka Panda).",
        "",
        *sections["statement"],
        "",
        *sections["training_data"],
        "",
        "## Use",
        "",
        f"```bash\nlerobot-eval --policy.path={repo_id} --env.type={env_type or 'grasp_cube'} "
        f"--env.action_mode={env.get('action_mode', 'joint_pos')} --eval.n_episodes=50 --eval.batch_size=50\n```",
        "",
        "## Environment",
        "",
        f"- env `{env_type}`, action_mode `{env.get('action_mode')}`, obs_type `{env.get('obs_type')}`, "
        f"fps {env.get('fps')}, episode_length {env.get('episode_length')}",
        f"- curriculum: {json.dumps(train.get('curriculum', {}))}",
        f"- final curriculum level: {summary.get('final_curriculum_level', '?')}",
        f"- versions: {version_line}",
        "",
        *sections["sensors"],
        "",
        "## Metrics",
        "",
    ]
    if summary:
        lines += [f"- training: {summary.get('iterations')} iterations, {summary.get('env_steps')} env steps, "
                  f"best eval success {summary.get('best_eval_success')}"]
    for suite, rows in evals.get("suites", {}).items():
        lines += ["", f"### {suite}", "", "| condition | success | grasp | lift |", "|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['condition']} | {r['success_rate'] * 100:.0f}% | {r['grasp_rate'] * 100:.0f}% | "
                         f"{r['lift_rate'] * 100:.0f}% |")
    produced_by = cards.public_command(command or train.get("command") or "lerobot-grasp-train")
    lines += ["", *sections["limitations"], "", "## Produced by", "", f"```bash\n{produced_by}\n```"]
    meta = cards.card_yaml("policy", env_type, ["imitation-learning" if datasets else "reinforcement-learning",
                                                str(cfg.get("type"))], datasets)
    return str(ModelCard(cards.front_matter(meta) + "\n\n" + "\n".join(lines) + "\n"))
