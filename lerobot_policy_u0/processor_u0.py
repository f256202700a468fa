"""U0's lerobot processors: min-max action and CAP target (lerobot's own normaliser steps), sin/cos state.

Pre: rename -> batch -> device -> normalise action (min-max) -> normalise CAP target (min-max) -> sin/cos
state. Post: unnormalise action -> cpu. lerobot's min-max maps a constant dimension to -1 where u0's own
normaliser maps it to 0; only such dimensions differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs import FeatureType, NormalizationMode, PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.factory import make_policy_processor_pipelines
from lerobot.utils.constants import ACTION, OBS_STATE

from u0.sensors.state_transform import hide_state_dims, transform_state, transformed_dim


@dataclass
@ProcessorStepRegistry.register(name="u0_state_transform")
class SinCosStateStep(ObservationProcessorStep):
    """``observation.state`` -> u0's state transform (``sincos``: [sin(s), cos(s)], 29 -> 58), after
    zeroing u0's ``hidden_state_dims`` (as U0Policy does: the state is not normalised first)."""

    kind: str = "sincos"
    hidden: tuple[int, ...] = ()

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if OBS_STATE in observation:
            observation = dict(observation)
            state = observation[OBS_STATE].float()
            state = hide_state_dims(state, list(self.hidden), state.shape[-1])
            observation[OBS_STATE] = transform_state(state, self.kind)
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"kind": self.kind, "hidden": list(self.hidden)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = features.get(PipelineFeatureType.OBSERVATION, {})
        if OBS_STATE in obs:
            ft = obs[OBS_STATE]
            obs[OBS_STATE] = PolicyFeature(ft.type, (transformed_dim(ft.shape[0], self.kind),))
        return features


def make_u0_pre_post_processors(
    config, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    minmax = {FeatureType.ACTION: NormalizationMode.MIN_MAX, FeatureType.STATE: NormalizationMode.MIN_MAX}
    action = {ACTION: config.output_features[ACTION]}

    def only(
        key: str,
    ):  # each step gets its key's stats alone: a normaliser touches every key it has stats for
        return None if dataset_stats is None or key not in dataset_stats else {key: dataset_stats[key]}

    steps = [
        RenameObservationsProcessorStep(rename_map={}),
        AddBatchDimensionProcessorStep(),
        DeviceProcessorStep(device=config.device),
        NormalizerProcessorStep(features=action, norm_map=minmax, stats=only(ACTION)),
    ]
    if config.target_key in (config.input_features or {}):
        target = {config.target_key: config.input_features[config.target_key]}
        steps.append(NormalizerProcessorStep(features=target, norm_map=minmax, stats=only(config.target_key)))
    steps.append(SinCosStateStep(kind=config.state_transform, hidden=tuple(config.hidden_state_dims or ())))
    post = [
        UnnormalizerProcessorStep(features=action, norm_map=minmax, stats=only(ACTION)),
        DeviceProcessorStep(device="cpu"),
    ]
    return make_policy_processor_pipelines(input_steps=steps, output_steps=post)
