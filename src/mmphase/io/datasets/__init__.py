"""Readers of public raw-ADC radar datasets, turning a run into a mmphase recording.

Each reader documents the source of every format fact it relies on (see
``docs/datasets.md``) and says which facts are not verified against a real download.
The converted directory holds what ``mmphase estimate``, ``truth`` and ``batch`` take:
``adc_data.bin`` + ``radar.cfg`` (DCA1000 layout), ``frame_times.csv`` (wall-clock frame
stamps, for ``estimate --time-base wallclock``), and where the dataset has poses
``groundtruth.tum`` (radar poses) and ``truth.csv`` (per-frame forward velocity).
"""

from __future__ import annotations
