"""Bayesian Policy Morphing."""
from bpm_control.learning.bpm.bpm import BPM, BPMConfig

__all__ = ["BPM", "BPMConfig"]
