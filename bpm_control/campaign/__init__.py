"""The fault campaign: the METHODS registry, one adaptation run, the resumable campaign, its report,
claims table and figures."""

from bpm_control.campaign.campaign import (
    RunSpec,
    check_writable,
    draw_faults,
    execute,
    plan,
    run_campaign,
    spec_config,
)
from bpm_control.campaign.methods import METHOD_NAMES, METHODS

__all__ = [
    "RunSpec",
    "plan",
    "run_campaign",
    "execute",
    "draw_faults",
    "spec_config",
    "check_writable",
    "METHODS",
    "METHOD_NAMES",
]
