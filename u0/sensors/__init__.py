"""Sensor side: state transform, normalisers, per-embodiment state encoder."""

from u0.sensors.normalizer import NORM_MODES, Normalizer
from u0.sensors.state_mlp import CategorySpecificLinear, CategorySpecificMLP
from u0.sensors.state_transform import pad_to, transform_state, transformed_dim

__all__ = [
    "NORM_MODES",
    "Normalizer",
    "CategorySpecificLinear",
    "CategorySpecificMLP",
    "pad_to",
    "transform_state",
    "transformed_dim",
]
