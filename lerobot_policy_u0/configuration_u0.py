"""``U0Config``: the lerobot-side config of U0, registered as lerobot policy type ``u0``.

Model options come from the project's own recipes (``--policy.recipe=u0_tiny`` by default; any option set
on the command line wins), so the plugin holds no second copy of U0's sizes. The lerobot side adds only
what lerobot's trainer reads (delta indices, optimiser and scheduler presets, normalisation). The
project's ``train.py`` and recipes stay the main path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lerobot.configs import FeatureType, NormalizationMode
from lerobot.configs.policies import PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from lerobot.utils.constants import ACTION, OBS_STATE

CAMERA_SLOTS = ("observation.images.ego", "observation.images.wrist")
RECIPES_DIR = Path(__file__).resolve().parents[1] / "recipes" / "recipe"
# Model options a recipe's `policy` section supplies unless given on the command line.
RECIPE_KEYS = (
    "chunk_size",
    "n_action_steps",
    "num_inference_steps",
    "max_state_dim",
    "max_action_dim",
    "embodiment_id",
    "state_transform",
    "hidden_state_dims",
    "backbone",
    "sensor_encoder",
    "action_expert",
    "head",
)


def u0_recipes() -> list[str]:
    return sorted(p.stem for p in RECIPES_DIR.glob("u0*.yaml"))


def recipe_policy(name: str) -> dict[str, Any]:
    """The ``policy`` section of ``recipes/recipe/<name>.yaml`` (the project's own recipes, resolved)."""
    from omegaconf import OmegaConf

    path = RECIPES_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown U0 recipe {name!r}; valid: {u0_recipes()}")
    policy = OmegaConf.to_container(OmegaConf.load(path), resolve=True)["policy"]
    if policy.get("kind") != "u0":
        raise ValueError(
            f"recipe {name!r} is not a U0 recipe (kind={policy.get('kind')!r}); valid: {u0_recipes()}"
        )
    return policy


@PreTrainedConfig.register_subclass("u0")
@dataclass
class U0Config(PreTrainedConfig):
    # The project's recipe whose `policy` section gives every model option left unset (None) here:
    # u0_tiny (CPU scale, random init, offline) | u0_full (the paper's; needs a local GR00T N1.5 folder).
    recipe: str | None = "u0_tiny"
    chunk_size: int | None = None  # H
    n_action_steps: int | None = None  # executed per chunk (the paper's chunk mode: all of it)
    num_inference_steps: int | None = None  # flow-matching steps K
    max_state_dim: int | None = None
    max_action_dim: int | None = None
    embodiment_id: int | None = None
    state_transform: str | None = None  # applied by the preprocessor (SinCosStateStep), not the model
    hidden_state_dims: list[int] | None = None  # state dims zeroed by the preprocessor (u0's option)
    # u0 registry parts: {"name": <registered name>, **options} (u0.registry.available(kind) lists them)
    backbone: dict[str, Any] | None = None
    sensor_encoder: dict[str, Any] | None = None
    action_expert: dict[str, Any] | None = None
    head: dict[str, Any] | None = None
    cap: bool = True  # train the CAP head when the recipe has one and the dataset has the target column
    target_key: str = "observation.target_pose"
    # The authors': min-max actions and CAP target to [-1, 1], state untouched (sin/cos instead).
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )
    # recipes/config.yaml's optimiser
    optimizer_lr: float = 1e-4
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_weight_decay: float = 1e-5
    optimizer_grad_clip_norm: float = 1.0
    scheduler_warmup_steps: int = 500
    scheduler_decay_steps: int = 30_000

    def __post_init__(self):
        super().__post_init__()
        if self.recipe is not None:
            section = recipe_policy(self.recipe)
            for key in RECIPE_KEYS:
                if getattr(self, key) is None:
                    setattr(self, key, section.get(key))
        if self.hidden_state_dims is None:
            self.hidden_state_dims = []
        missing = [k for k in RECIPE_KEYS if k != "head" and getattr(self, k) is None]
        if missing:
            raise ValueError(
                f"U0 options {missing} are unset: give --policy.recipe ({u0_recipes()}) or set them"
            )
        if self.n_action_steps > self.chunk_size:
            raise ValueError(f"n_action_steps ({self.n_action_steps}) > chunk_size ({self.chunk_size})")
        for kind in ("backbone", "sensor_encoder", "action_expert"):
            if "name" not in (getattr(self, kind) or {}):
                raise ValueError(f"policy.{kind} needs a 'name' (a u0 registry entry)")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None

    @property
    def state_dim(self) -> int:
        return int(self.input_features[OBS_STATE].shape[0])

    @property
    def action_dim(self) -> int:
        return int(self.output_features[ACTION].shape[0])

    @property
    def uses_cap(self) -> bool:
        return self.cap and bool(self.head) and self.target_key in (self.input_features or {})

    def validate_features(self) -> None:
        """U0 reads two camera slots and observation.state; say which is missing, by name."""
        missing = [k for k in (*CAMERA_SLOTS, OBS_STATE) if k not in (self.input_features or {})]
        if missing or ACTION not in (self.output_features or {}):
            raise ValueError(
                f"U0 needs inputs {[*CAMERA_SLOTS, OBS_STATE]} and output {ACTION!r}; missing "
                f"{missing or [ACTION]}; the dataset gives {sorted(self.input_features or {})}"
            )
        if self.input_features[OBS_STATE].type is not FeatureType.STATE:
            raise ValueError(f"{OBS_STATE} must be a STATE feature")

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
            peak_lr=self.optimizer_lr,
            decay_lr=0.0,
        )
