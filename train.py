"""Train any registered policy from a Hydra recipe.

python train.py recipe=u0_tiny data.root=/data/usim
accelerate launch train.py recipe=u0_full data.root=/data/usim policy.backbone.checkpoint=/ckpt/gr00t
python train.py recipe=u0_tiny data.root=... output_dir=outputs/train/run1 resume=true
"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="recipes", config_name="config", version_base=None)
def main(cfg: DictConfig) -> None:
    from u0.training.loop import train

    run_dir = train(cfg)
    print(f"run folder: {run_dir}")


if __name__ == "__main__":
    main()
