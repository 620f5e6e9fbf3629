"""The baselines BPM is compared with: DDPG fine-tuning / from scratch, IT&E, the fault-aware oracle."""

from bpm_control.learning.baselines.finetune import ddpg_finetune, ddpg_scratch

__all__ = ["ddpg_finetune", "ddpg_scratch"]
