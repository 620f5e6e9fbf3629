"""Bayesian Policy Morphing: the ensemble (ensemble.py), β (belief.py), ρ (value_improvement.py),
eq. 3 (selection.py), the prior library (library.py), and the algorithm (bpm.py)."""

from bpm_control.learning.bpm.bpm import BPM
from bpm_control.learning.bpm.config import BPMConfig

__all__ = ["BPM", "BPMConfig"]
