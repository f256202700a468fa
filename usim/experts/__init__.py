"""Ground-truth experts with noise injection (DART labels); see docs/usim_experts.md.

```python
expert = usim.experts.make_expert(env, noise=True, seed=seed)   # picks the expert for env's task
expert.reset(obs, info)
label, executed = expert.act(obs, info)   # float32 (13,) each, in [-1, 1]
```
"""

from usim.experts.base import Expert, GoalShift
from usim.experts.noise import NoiseConfig, NoiseInjector
from usim.experts.registry import expert_class_for, make_expert, task_ids

__all__ = [
    "Expert",
    "GoalShift",
    "NoiseConfig",
    "NoiseInjector",
    "expert_class_for",
    "make_expert",
    "task_ids",
]
