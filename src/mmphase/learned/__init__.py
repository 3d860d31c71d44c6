"""The learned baseline: a milliEgo-style radar + IMU ego-velocity network.

- :mod:`~mmphase.learned.heatmap`: range-azimuth heatmaps from raw ADC on a fixed grid
  (numpy only);
- :mod:`~mmphase.learned.imu_window`: the IMU samples between consecutive frames (numpy);
- :mod:`~mmphase.learned.features`, :mod:`~mmphase.learned.data`: network inputs and
  campaign loading (numpy);
- :mod:`~mmphase.learned.model`, :mod:`~mmphase.learned.train`,
  :mod:`~mmphase.learned.infer`: the network, its training and inference (need the
  ``learned`` extra: JAX, Equinox, Optax; import them lazily, after
  :func:`require_extra`);
- :mod:`~mmphase.learned.options`: the training settings (no JAX);
- :mod:`~mmphase.learned.card`: the model card (JSON, Markdown, loss figure) and the
  all-or-none writing of a model;
- :mod:`~mmphase.learned.campaign`: :func:`~mmphase.learned.campaign.train_campaign`,
  ``mmphase learned train`` as one call;
- :mod:`~mmphase.learned.rows`: the ``estimate --method learned`` rows.

:data:`DEFAULT_MODEL` is the pre-trained model shipped in the package.
"""

from __future__ import annotations

from pathlib import Path

from mmphase.errors import MmphaseError

__all__ = ["DEFAULT_MODEL", "EXTRA_MESSAGE", "require_extra"]

DEFAULT_MODEL = Path(__file__).resolve().parent / "model" / "milliego.npz"
"""The shipped pre-trained model (see ``model/milliego.card.md``)."""

EXTRA_MESSAGE = "the learned baseline needs JAX, Equinox and Optax: pip install 'mmphase[learned]'"


def require_extra() -> None:
    """Raise a one-line :class:`MmphaseError` when the ``learned`` extra is missing."""
    try:
        import equinox  # noqa: F401
        import jax  # noqa: F401
        import optax  # noqa: F401
    except ImportError as exc:
        raise MmphaseError(f"{EXTRA_MESSAGE} ({exc.name or 'import'} is missing)") from None
