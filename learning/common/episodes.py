"""The record of one finished episode, as every learner and the evaluation keep it."""

from __future__ import annotations

from typing import Any

EPISODE_FIELDS = ("episode", "return", "success", "position_error_m", "orientation_error_rad")


def episode_record(episode: int, episode_return: float, info: dict, **extra: Any) -> dict:
    """episode, return, success and final errors (from the last step's info), plus `extra`."""
    return {
        "episode": episode,
        "return": float(episode_return),
        "success": bool(info["is_success"]),
        "position_error_m": info["position_error_m"],
        "orientation_error_rad": info["orientation_error_rad"],
        **extra,
    }


def summary_records(records: list[dict]) -> list[dict]:
    """Only the common fields (what a report keeps per adaptation episode)."""
    return [{k: r[k] for k in EPISODE_FIELDS} for r in records]
