"""Export a ``grasp_ppo`` or ``grasp_vision`` policy to TorchScript (``torch.jit.trace``) and ONNX.

The exported graph takes *raw* observations and returns the deterministic action in [-1, 1]:

* ``grasp_ppo``: ``observation.state`` and ``observation.environment_state``, float32 ``(B, dim)``;
  the model's running normalisation, the actor MLP and the clip: ``GraspPPOPolicy.select_action``.
* ``grasp_vision`` (the camera-only student): every camera as the robot delivers it, uint8 RGB
  ``(B, H, W, 3)`` (``observation.images.front``, ``observation.images.wrist``), then
  ``observation.state`` float32 ``(B, dim)``; the graph does LeRobot's image conversion (to float
  CHW in [0, 1]), the CNN encoders, the state normaliser and the head: ``GraspVisionPolicy.select_action``
  on LeRobot's preprocessed observation.
  ``export.json`` beside the models records input/output names and shapes, the
action mode and control rate the policy was trained at, and SHA-256 of each file.

Loading never unpickles Python objects: ``torch.jit.load`` reads a TorchScript zip archive (code
+ tensors, restricted unpickler of TorchScript's own types), ONNX files are protobuf run by
onnxruntime.  :func:`load_exported` checks the hashes first.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE
from torch import nn

from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import flatten_obs, split_obs

EXPORT_META = "export.json"
TORCHSCRIPT_FILE = "policy.pt"
ONNX_FILE = "policy.onnx"
INPUT_NAMES = (OBS_STATE, OBS_ENV_STATE)
PARITY_TOL = 1e-5


class ExportedVision(nn.Module):
    """uint8 HWC camera images + raw robot state -> deterministic action in [-1, 1]."""

    def __init__(self, policy) -> None:
        super().__init__()
        self.encoders = nn.ModuleList([policy.encoders[k.replace(".", "_")] for k in policy.image_keys])
        self.state_norm, self.head = policy.state_norm, policy.head

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        *images, state = inputs
        parts = [enc(img.permute(0, 3, 1, 2).to(torch.float32) / 255.0) for enc, img in zip(self.encoders, images)]
        parts.append(self.state_norm(state))
        return torch.clamp(self.head(torch.cat(parts, dim=-1)), -1.0, 1.0)


class ExportedActor(nn.Module):
    """Raw observations -> deterministic action in [-1, 1] (what is traced / exported)."""

    def __init__(self, model: nn.Module, dims: list[int]) -> None:
        super().__init__()
        self.model = model
        self.dims = dims

    def forward(self, state: torch.Tensor, env_state: torch.Tensor) -> torch.Tensor:
        obs = flatten_obs(dict(zip(INPUT_NAMES, (state, env_state))), INPUT_NAMES)
        return torch.clamp(self.model.actor(self.model.normalize(obs)), -1.0, 1.0)


def load_policy(path: str | Path):
    """A ``grasp_ppo`` pretrained directory -> (policy, env info from ``train_config.json``)."""
    path = Path(path)
    cfg_file = path / "config.json"
    if not cfg_file.is_file():
        raise FileNotFoundError(f"{path} is not a LeRobot pretrained policy directory (no config.json)")
    cfg = json.loads(cfg_file.read_text())
    if cfg.get("type") not in ("grasp_ppo", "grasp_vision"):
        raise ValueError(
            f"{path}: policy type {cfg.get('type')!r} cannot be exported; only 'grasp_ppo' (an MLP "
            "actor on state vectors) and 'grasp_vision' (the camera student) are supported"
        )
    import lerobot_grasp.plugin  # noqa: F401

    if cfg["type"] == "grasp_vision":
        from lerobot_grasp.policies.grasp_vision.modeling_grasp_vision import GraspVisionPolicy as cls
    else:
        from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import GraspPPOPolicy as cls
    policy = cls.from_pretrained(str(path))  # safetensors
    policy.eval().to("cpu")
    env = {}
    for name in ("train_config.json", "distill_config.json"):
        if (path / name).is_file():
            env = json.loads((path / name).read_text()).get("env") or {}
            break
    return policy, env


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sample_observations(policy, n: int = 256, seed: int = 0) -> list[np.ndarray]:
    """Observations to check parity on: the policy's normaliser mean +- 3 std (its training range)."""
    rng = np.random.default_rng(seed)
    norm = policy.model.obs_norm
    dims = policy.obs_dims
    if hasattr(norm, "mean"):
        mean = norm.mean.numpy()
        std = np.sqrt(norm.var.numpy())
    else:
        mean, std = np.zeros(sum(dims)), np.ones(sum(dims))
    x = (mean + std * rng.uniform(-3, 3, (n, sum(dims)))).astype(np.float32)
    return split_obs(x, dims)


def reference_action(policy, inputs: list[np.ndarray]) -> np.ndarray:
    batch = {k: torch.from_numpy(v) for k, v in zip(policy.obs_keys, inputs)}
    return policy.select_action(batch).numpy()


def vision_inputs(policy, n: int = 64, seed: int = 0) -> tuple[list[str], list[np.ndarray]]:
    """Random camera images and states in the normaliser's range +- 3 std (parity inputs)."""
    rng = np.random.default_rng(seed)
    names = [*policy.image_keys, OBS_STATE]
    images = [rng.integers(0, 256, (n, *policy.config.input_features[k].shape[1:], 3), dtype=np.uint8)
              for k in policy.image_keys]
    mean, std = policy.state_norm.mean.numpy(), np.sqrt(policy.state_norm.var.numpy())
    state = (mean + std * rng.uniform(-3, 3, (n, len(mean)))).astype(np.float32)
    return names, [*images, state]


def vision_reference_action(policy, inputs: list[np.ndarray]) -> np.ndarray:
    """``GraspVisionPolicy.select_action`` on LeRobot's preprocessing of the uint8 images."""
    from lerobot.envs.utils import preprocess_observation

    *images, state = inputs
    batch = preprocess_observation({"pixels": {k.rsplit(".", 1)[-1]: v for k, v in zip(policy.image_keys, images)},
                                    "agent_pos": state})
    return policy.select_action(batch).numpy()


def export_policy(policy_path: str | Path, output_dir: str | Path, formats=("torchscript", "onnx")) -> dict:
    """Write the exports and ``export.json`` to ``output_dir`` (atomically); return the metadata."""
    policy, env = load_policy(policy_path)
    if policy.name == "grasp_vision":
        wrapper = ExportedVision(policy).eval()
        names, inputs = vision_inputs(policy)
        ref = vision_reference_action(policy, inputs)
        spec = [{"name": k, "shape": list(v.shape[1:]), "dtype": str(v.dtype)} for k, v in zip(names, inputs)]
    else:
        if list(policy.obs_keys) != list(INPUT_NAMES):
            raise ValueError(f"expected a policy reading {INPUT_NAMES}, this one reads {policy.obs_keys}")
        dims = policy.obs_dims
        wrapper = ExportedActor(policy.model, dims).eval()
        names, inputs = list(INPUT_NAMES), sample_observations(policy)
        ref = reference_action(policy, inputs)
        spec = [{"name": k, "shape": [d], "dtype": "float32"} for k, d in zip(INPUT_NAMES, dims)]
    output_dir = Path(output_dir)
    output_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".export_", dir=output_dir.parent))
    example = tuple(torch.from_numpy(v[:1]) for v in inputs)
    files, parity = {}, {}
    with torch.no_grad():
        if "torchscript" in formats:
            traced = torch.jit.trace(wrapper, example, check_trace=True)
            traced.save(str(tmp / TORCHSCRIPT_FILE))
            files["torchscript"] = TORCHSCRIPT_FILE
        if "onnx" in formats:
            _export_onnx(wrapper, example, tmp / ONNX_FILE, names)
            files["onnx"] = ONNX_FILE
    meta = {
        "format_version": 1,
        "policy_type": policy.name,
        "source": str(Path(policy_path).resolve()),
        "inputs": spec,
        "output": {"name": "action", "shape": [policy.action_dim], "range": [-1.0, 1.0]},
        "action_mode": env.get("action_mode"),
        "control_freq": env.get("fps"),
        "env_type": env.get("type"),
        "files": {fmt: {"path": name, "sha256": _sha256(tmp / name)} for fmt, name in files.items()},
    }
    for fmt in files:
        exported = ExportedPolicy(tmp, fmt, meta=meta)
        parity[fmt] = float(np.abs(exported(*inputs) - ref).max())
        if parity[fmt] > PARITY_TOL:
            raise RuntimeError(f"{fmt} export differs from the PyTorch policy by {parity[fmt]:.2e} > {PARITY_TOL}")
    meta["parity_max_abs_diff"] = parity
    (tmp / EXPORT_META).write_text(json.dumps(meta, indent=2))
    if output_dir.exists():  # replace a previous export only once the new one is complete
        old = output_dir.with_name(f".old_{output_dir.name}_{os.getpid()}")
        os.rename(output_dir, old)
        os.rename(tmp, output_dir)
        import shutil

        shutil.rmtree(old)
    else:
        os.rename(tmp, output_dir)
    return meta


def _export_onnx(wrapper: nn.Module, example, path: Path, input_names=INPUT_NAMES) -> None:
    names = [n.replace(".", "_") for n in input_names]
    torch.onnx.export(
        wrapper,
        example,
        str(path),
        input_names=names,
        output_names=["action"],
        dynamic_axes={**{n: {0: "batch"} for n in names}, "action": {0: "batch"}},
        opset_version=17,
        dynamo=False,
    )


@dataclass
class ExportedPolicy:
    """An exported policy, run on CPU: ``policy(*inputs) -> action`` (numpy; batched or one sample),
    inputs in ``export.json``'s order: ``(state, env_state)`` for grasp_ppo, ``(front, wrist, state)``
    (uint8 HWC images) for grasp_vision."""

    directory: Path
    backend: str = "torchscript"
    meta: dict | None = None

    def __post_init__(self) -> None:
        self.directory = Path(self.directory)
        if self.meta is None:
            meta_file = self.directory / EXPORT_META
            if not meta_file.is_file():
                raise FileNotFoundError(f"{self.directory} has no {EXPORT_META}: not a lerobot-grasp-export directory")
            self.meta = json.loads(meta_file.read_text())
        files = self.meta["files"]
        if self.backend not in files:
            raise ValueError(f"{self.directory} has no {self.backend!r} export (has {sorted(files)})")
        path = self.directory / files[self.backend]["path"]
        if _sha256(path) != files[self.backend]["sha256"]:
            raise ValueError(f"{path} does not match the SHA-256 in {EXPORT_META}: corrupted or replaced; re-export")
        self.input_dims = [int(i["shape"][0]) for i in self.meta["inputs"]]
        self.input_shapes = [tuple(int(d) for d in i["shape"]) for i in self.meta["inputs"]]
        self.input_dtypes = [np.dtype(i.get("dtype", "float32")) for i in self.meta["inputs"]]
        self.action_dim = int(self.meta["output"]["shape"][0])
        if self.backend == "torchscript":
            torch.set_num_threads(1)  # small models, one observation at a time: threads only add latency
            self._module = torch.jit.load(str(path), map_location="cpu").eval()
        elif self.backend == "onnx":
            import onnxruntime as ort

            opts = ort.SessionOptions()
            opts.intra_op_num_threads = 1
            opts.inter_op_num_threads = 1
            self._session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
            self._names = [i.name for i in self._session.get_inputs()]
        else:
            raise ValueError(f"unknown backend {self.backend!r}; choose 'torchscript' or 'onnx'")

    def __call__(self, *inputs: np.ndarray) -> np.ndarray:
        if len(inputs) != len(self.input_shapes):
            raise ValueError(f"the exported policy takes {len(self.input_shapes)} inputs "
                             f"({[i['name'] for i in self.meta['inputs']]}), got {len(inputs)}")
        arrays = [np.asarray(x, dtype=dt) for x, dt in zip(inputs, self.input_dtypes)]
        single = arrays[0].ndim == len(self.input_shapes[0])
        if single:
            arrays = [a[None] for a in arrays]
        for a, shape, spec in zip(arrays, self.input_shapes, self.meta["inputs"]):
            if tuple(a.shape[1:]) != shape:
                raise ValueError(f"{spec['name']}: expected shape (B, {', '.join(map(str, shape))}), got {a.shape}")
        if self.backend == "torchscript":
            with torch.inference_mode():
                out = self._module(*map(torch.from_numpy, arrays)).numpy()
        else:
            out = self._session.run(None, dict(zip(self._names, arrays)))[0]
        return out[0] if single else out
