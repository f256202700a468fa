"""``policy=lerobot:<pretrained_model folder>``: any lerobot policy, scored by sim_eval's loops and metrics.

The folder is what ``lerobot-train`` writes (config.json, model.safetensors, the processor pipelines). It is
opened through lerobot's own factory (``make_policy`` against the ``usim`` env config, then
``make_pre_post_processors`` from the folder), so normalisation and tokenisation are the policy's own.

Control: lerobot policies keep their own action queue (ACT plays ``n_action_steps`` of each chunk,
diffusion also stacks ``n_obs_steps`` observations), so sim_eval calls ``select_action`` at every 0.1 s
step (``control_mode = "receding"``, chunks of 1) and lerobot decides when to infer - the same loop
lerobot-eval runs. ``mode=async`` then charges each call's measured wall time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError

PREFIX = "lerobot:"
# USIM's dataset camera slots and the env cameras that fill them (arm: ego/wrist, stereo: left/right).
SLOT_SOURCES = {"ego": ("ego", "left"), "wrist": ("wrist", "right")}


class LeRobotPolicy:
    """A lerobot ``PreTrainedPolicy`` behind sim_eval's policy interface (unbatched numpy observations)."""

    control_mode = "receding"
    chunk_size = 1
    n_action_steps = 1

    def __init__(self, policy: Any, preprocessor: Any, postprocessor: Any, folder: Path):
        self.policy = policy
        self.preprocessor = preprocessor
        self.postprocessor = postprocessor
        self.folder = folder
        self.config = policy.config
        self.lerobot_type = policy.config.type
        self._checked = False

    def reset(self) -> None:
        self.policy.reset()
        for pipeline in (self.preprocessor, self.postprocessor):
            pipeline.reset()

    def to_batch(self, obs: dict[str, Any]) -> dict[str, Any]:
        """sim_eval observation -> lerobot batch of 1 (float CxHxW images in [0, 1] under the slot names)."""
        import torch

        batch: dict[str, Any] = {}
        for slot, names in SLOT_SOURCES.items():
            key = f"observation.images.{slot}"
            if key not in self.config.input_features:
                continue
            found = [n for n in names if f"observation.images.{n}" in obs]
            if found:
                img = torch.from_numpy(np.ascontiguousarray(obs[f"observation.images.{found[0]}"]))
                batch[key] = img.permute(2, 0, 1).unsqueeze(0).float() / 255.0
        batch["observation.state"] = torch.as_tensor(np.asarray(obs["observation.state"], np.float32))[None]
        task = obs.get("task", "")
        batch["task"] = [task] if isinstance(task, str) else list(task)
        return batch

    def _check(self, batch: dict[str, Any]) -> None:
        from lerobot.configs import FeatureType, PolicyFeature

        from lerobot_env_usim.check import FeatureMismatchError, feature_mismatches

        provided = {
            k: PolicyFeature(type=FeatureType.VISUAL, shape=tuple(v.shape[1:]))
            for k, v in batch.items()
            if k.startswith("observation.images.")
        }
        provided["observation.state"] = PolicyFeature(
            FeatureType.STATE, tuple(batch["observation.state"].shape[1:])
        )
        problems = feature_mismatches(self.config.input_features, provided)
        if problems:
            raise FeatureMismatchError(
                f"lerobot policy {self.folder} does not match the USIM env:\n  - " + "\n  - ".join(problems)
            )
        self._checked = True

    def predict_action_chunk(self, obs: dict[str, Any]) -> np.ndarray:
        import torch

        batch = self.to_batch(obs)
        if not self._checked:
            self._check(batch)
        batch = self.preprocessor(batch)
        with torch.inference_mode():
            action = self.policy.select_action(batch)
        action = self.postprocessor(action)
        return action.detach().float().cpu().numpy().reshape(1, -1).astype(np.float32)

    def select_action(self, obs: dict[str, Any]) -> np.ndarray:
        return self.predict_action_chunk(obs)[0]


class _Physical:
    """The identity normaliser: the adapter's predictions are already in physical units."""

    def unnormalize(self, key: str, x: Any) -> Any:
        return x


class LeRobotOfflineAdapter:
    """A lerobot policy in the shape ``u0.ape.offline_ape`` scores (the one APE implementation): dataset
    batches in, physical action chunks out.

    The batch goes through the policy's own preprocessor (its normalisation), ``predict_action_chunk``
    (ACT: the whole chunk, latent zero as at inference) and its postprocessor (un-normalisation); u0's APE
    then puts prediction and label in the shared train-split min-max normalisation like every other family.
    Policies that stack past observations (diffusion's ``n_obs_steps``) would need an observation window
    per frame and are refused by name."""

    action_key = "action"

    def __init__(self, policy: LeRobotPolicy):
        cfg = policy.config
        if getattr(cfg, "observation_delta_indices", None) is not None:
            raise ConfigError(
                f"offline APE of lerobot {cfg.type!r} policies is not supported: it stacks past observations "
                "(observation_delta_indices); score it in closed loop"
            )
        if not hasattr(policy.policy, "predict_action_chunk") or not getattr(
            cfg, "action_delta_indices", None
        ):
            raise ConfigError(
                f"lerobot {cfg.type!r} policy predicts no action chunk; score it in closed loop"
            )
        self.lerobot = policy
        self.config = cfg
        self.normalizer = _Physical()
        self.training = False

    def dataset_features(self) -> list[str]:
        return [*self.config.input_features, self.action_key]

    def delta_timestamps(self, fps: float) -> dict[str, list[float]]:
        return {self.action_key: [int(k) / fps for k in self.config.action_delta_indices]}

    def eval(self) -> LeRobotOfflineAdapter:
        self.lerobot.policy.eval()
        return self

    def train(self, mode: bool = True) -> LeRobotOfflineAdapter:
        return self  # never trained here: the lerobot policy stays in eval mode

    def sample_actions(self, batch: dict[str, Any], generator: Any = None) -> Any:
        """(B, H, action_dim) physical actions for a dataset batch (labels dropped before the policy)."""
        import torch

        inputs = {k: v for k, v in batch.items() if not k.startswith(self.action_key)}
        inputs = self.lerobot.preprocessor(inputs)
        with torch.inference_mode():
            chunk = self.lerobot.policy.predict_action_chunk(inputs)
        return self.lerobot.postprocessor(chunk)


def lerobot_folder(spec: str) -> Path:
    folder = Path(spec[len(PREFIX) :]).expanduser()
    if not (folder / "config.json").is_file():
        raise ConfigError(
            f"policy={spec!r}: {folder} is not a lerobot pretrained_model folder (no config.json); give "
            "e.g. lerobot:outputs/train/<run>/checkpoints/last/pretrained_model"
        )
    return folder


def load_lerobot_policy(spec: str, device: str = "cpu") -> LeRobotPolicy:
    """Open ``lerobot:<folder>`` with lerobot's factory; a policy USIM cannot feed fails here, by name."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    from lerobot_env_usim import UsimEnvConfig
    from lerobot_env_usim.check import FeatureMismatchError, feature_mismatches

    folder = lerobot_folder(spec)
    register_third_party_plugins()  # policy types from plugins (e.g. u0) resolve like built-in ones
    try:
        cfg = PreTrainedConfig.from_pretrained(str(folder))
    except Exception as err:
        raise ConfigError(f"policy={spec!r}: lerobot cannot read {folder / 'config.json'}: {err}") from err
    cfg.pretrained_path = folder
    cfg.device = device
    cams = [s for s in SLOT_SOURCES if f"observation.images.{s}" in cfg.input_features]
    sizes = {cfg.input_features[f"observation.images.{s}"].shape[-1] for s in cams}
    env_cfg = UsimEnvConfig(image_size=sizes.pop() if len(sizes) == 1 else 128, cameras=cams)
    from lerobot.envs.utils import env_to_policy_features

    problems = feature_mismatches(cfg.input_features, env_to_policy_features(env_cfg), check_shapes=False)
    if problems:
        raise FeatureMismatchError(
            f"lerobot policy {folder} does not match USIM's cameras/state:\n  - " + "\n  - ".join(problems)
        )
    policy = make_policy(cfg, env_cfg=env_cfg)
    policy.eval()
    pre, post = make_pre_post_processors(
        cfg,
        pretrained_path=str(folder),
        preprocessor_overrides={"device_processor": {"device": device}},
        postprocessor_overrides={"device_processor": {"device": "cpu"}},
    )
    return LeRobotPolicy(policy, pre, post, folder)


def lerobot_policy_name(spec: str) -> str:
    """``lerobot_<type>_<run folder>`` for table rows (every run's last folder is pretrained_model)."""
    import json

    folder = Path(spec[len(PREFIX) :])
    try:
        kind = json.loads((folder / "config.json").read_text()).get("type", "policy")
    except (OSError, ValueError):
        kind = "policy"
    run = folder.resolve()
    skip = ("checkpoints", "last", "pretrained_model", "")
    parts = [p.name for p in run.parents if p.name not in skip and not p.name.isdigit()]
    return f"lerobot_{kind}_{parts[0]}" if parts else f"lerobot_{kind}"
