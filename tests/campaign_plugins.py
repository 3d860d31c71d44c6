"""Frame-method plugins for the campaign tests (imported by name on the Dask workers).

``mmphase batch --plugin NAME=campaign_plugins:FACTORY`` (a manifest's or ``--methods``'
``NAME`` then runs it) makes the worker import this module: ``crash`` kills the worker
process at the first frame (a dying worker), ``broken`` raises an ordinary exception (a
bug in a method).
"""

from __future__ import annotations

import os


class _Crash:
    method = "crash"

    def process_raw(self, values, frame_index):
        os._exit(13)


class _Broken:
    method = "broken"

    def process_raw(self, values, frame_index):
        raise RuntimeError(f"broken method at frame {frame_index}")


def crash(config, **options):
    """An estimator whose first frame kills its process."""
    return _Crash()


def broken(config, **options):
    """An estimator that raises RuntimeError at its first frame."""
    return _Broken()


def doppler(config, **options):
    """The built-in Doppler estimator under a plug-in's name (its outputs are real)."""
    from mmphase.velocity import make_estimator

    return make_estimator(config, "doppler", options)
