"""What a campaign produced: :class:`CampaignResult`, the run records and the file names both
the campaign (:mod:`mmphase.pipeline.campaign`) and its report
(:mod:`mmphase.pipeline.report`) use."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

AXES_FILE = "per_frame_axes.csv"
"""A run's per-frame per-axis truth, estimates and stds of its vector methods (the pooled
per-axis metrics of the campaign are computed from these)."""

CAMPAIGN_JSON = "campaign.json"


@dataclass
class CampaignResult:
    """What :func:`mmphase.pipeline.campaign.run_campaign` did.

    Attributes
    ----------
    runs : list of dict
        Per run: ``name``, ``status`` (``ok``/``failed``), ``error``, ``metrics``,
        ``timings``, ``skipped`` (resumed from an earlier run).
    pooled : dict
        Method -> frame-weighted metrics over every scored run.
    paths : dict
        ``json``, ``report`` and figure paths.
    wall_s : float
        Wall time of the campaign, s.
    pooled_axes : dict
        Vector method -> frame-weighted per-axis metrics (``campaign.json``'s
        ``pooled_axes``; empty without a vector-motion run).
    """

    runs: list[dict[str, Any]]
    pooled: dict[str, Any]
    paths: dict[str, Path]
    wall_s: float = 0.0
    pooled_axes: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.runs)


def failed_record(name: str, error: str, timings: dict[str, Any]) -> dict[str, Any]:
    """The record of a run that failed (or could not start)."""
    return {"name": name, "status": "failed", "error": error, "metrics": {}, "timings": timings}


def read_campaign(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """``OUT/campaign.json`` as a dict."""
    return json.loads((Path(out_dir) / CAMPAIGN_JSON).read_text(encoding="utf-8"))
