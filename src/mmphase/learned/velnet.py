"""The ``learned`` velocity network: a CNN over range-Doppler-azimuth cubes with a sigma.

Input: one frame's normalised cube (:mod:`mmphase.learned.cube`), ``(band, velocity,
azimuth)``; the range bands are the input channels of 2-D convolutions over the
velocity x azimuth plane (where a static scene draws the curve ``v_r = -v_x cos(az) -
v_y sin(az)``), four layers with ReLU, then two linear layers. Output per frame:
``v_x, v_y`` (m/s, REP 103) and their standard deviations
``sigma = softplus(s) + min_sigma_mps`` (trained by the Gaussian negative log-likelihood,
so the sigma is the network's own estimate of its error).

Needs the ``learned`` extra (JAX, Equinox, Optax); import lazily. Weights are a plain
``.npz`` (no pickle): the format tag, the spec and the model card as JSON strings, then
every array leaf in :func:`jax.tree_util.tree_leaves` order; non-finite weights are
refused at load (:func:`~mmphase.learned.model.fill_weights`).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from mmphase.errors import MmphaseError
from mmphase.learned.cube import CubeGrid
from mmphase.learned.model import check_model_file, fill_weights, write_weights

__all__ = [
    "FORMAT",
    "VelNet",
    "VelNetSpec",
    "coordinates",
    "gaussian_nll",
    "load_velnet",
    "save_velnet",
    "with_sigma_scale",
]

FORMAT = "mmphase-velnet-1"


@dataclass(frozen=True)
class VelNetSpec:
    """Sizes of the network and its input grid.

    Parameters
    ----------
    grid : dict
        :meth:`CubeGrid.to_dict` of the input grid.
    channels : tuple of int
        Output channels of the four convolutions.
    hidden : int
        Width of the hidden linear layer.
    min_sigma_mps : float
        Floor of the output standard deviation, m/s.
    sigma_scale : float or tuple of float
        Factor on the output standard deviations, set after training so that 68.3 % of the
        validation frames fall within one sigma (:func:`with_sigma_scale`): one per axis
        ``(v_x, v_y)``, or one for both (models before per-axis calibration); 1 in training.
    """

    grid: dict
    channels: tuple[int, int, int, int] = (8, 16, 24, 32)
    hidden: int = 128
    min_sigma_mps: float = 0.002
    sigma_scale: float | tuple[float, float] = 1.0

    def __post_init__(self) -> None:
        # a model file's spec is data: anything a forward pass could not use is refused
        # here (load_velnet turns it into one line naming the file)
        ch = self.channels
        if len(ch) != 4 or not all(isinstance(c, int) and c >= 1 for c in ch):
            raise ValueError(f"channels must be four integers >= 1, got {list(ch)}")
        if not (isinstance(self.hidden, int) and self.hidden >= 1):
            raise ValueError(f"hidden must be an integer >= 1, got {self.hidden!r}")
        if not _positive(self.min_sigma_mps):
            raise ValueError(
                f"min_sigma_mps must be a finite number > 0, got {self.min_sigma_mps!r}"
            )
        scales = self.sigma_scale if isinstance(self.sigma_scale, tuple) else (self.sigma_scale,)
        if len(scales) not in (1, 2) or not all(_positive(v) for v in scales):
            raise ValueError(
                f"sigma_scale must be one or two finite numbers > 0, got {self.sigma_scale!r}"
            )

    def cube_grid(self) -> CubeGrid:
        """The :class:`CubeGrid` the model reads."""
        return CubeGrid.from_dict(self.grid)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> VelNetSpec:
        d = dict(d)
        d["channels"] = tuple(d["channels"])
        if isinstance(d.get("sigma_scale"), list):
            d["sigma_scale"] = tuple(d["sigma_scale"])  # checked by __post_init__
        return cls(**d)

    @classmethod
    def default(cls) -> VelNetSpec:
        return cls(grid=CubeGrid().to_dict())


def _positive(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _out(n: int, k: int, s: int, p: int) -> int:
    return (n + 2 * p - k) // s + 1


_LAYERS = (
    ((5, 3), (1, 1), (2, 1)),
    ((3, 3), (2, 1), (1, 1)),
    ((3, 3), (2, 2), (1, 1)),
    ((3, 3), (2, 2), (1, 1)),
)
"""(kernel, stride, padding) of the four convolutions over (velocity, azimuth)."""


def coordinates(grid: CubeGrid) -> np.ndarray:
    """The three coordinate channels ``(3, velocity, azimuth)`` the network gets beside the
    cube: the cell's radial velocity, the forward speed a static reflector in the cell
    implies (``-v_r / cos(az)``), both over ``max_velocity_mps``, and ``sin(az)``."""
    vr = grid.velocity_mps[:, None] * np.ones(grid.n_azimuth)
    az = np.radians(grid.azimuth_deg)[None, :] * np.ones((grid.n_velocity, 1))
    return np.stack(
        [vr / grid.max_velocity_mps, -vr / np.cos(az) / grid.max_velocity_mps, np.sin(az)]
    ).astype(np.float32)


class VelNet(eqx.Module):
    """Cube -> ``(v_x, v_y, sigma_x, sigma_y)`` (see the module docstring).

    Call on one frame ``(band, velocity, azimuth)``; returns ``(4,)``, m/s. ``v_x`` is an
    attention-weighted mean of the forward speed each cell implies (a softmax over cell
    scores from full-resolution features) plus a correction from the dense head.
    """

    convs: list
    score1: eqx.nn.Conv2d
    score2: eqx.nn.Conv2d
    power_gain: jax.Array
    fc: eqx.nn.Linear
    head: eqx.nn.Linear
    spec: VelNetSpec = eqx.field(static=True)

    def __init__(self, spec: VelNetSpec, *, key: jax.Array) -> None:
        keys = jax.random.split(key, 8)
        grid = spec.cube_grid()
        chans = (grid.n_bands + 3, *spec.channels)
        h, w = grid.n_velocity, grid.n_azimuth
        self.convs = []
        for i, (k, s, p) in enumerate(_LAYERS):
            self.convs.append(
                eqx.nn.Conv2d(chans[i], chans[i + 1], k, stride=s, padding=p, key=keys[i])
            )
            h, w = _out(h, k[0], s[0], p[0]), _out(w, k[1], s[1], p[1])
        self.score1 = eqx.nn.Conv2d(chans[1], 4, 3, padding=1, key=keys[6])
        self.score2 = eqx.nn.Conv2d(4, 1, 1, key=keys[7])
        # the cell scores start as the cube's power (times 20): at initialisation v_x is the
        # power-weighted forward speed the strong cells imply, a physical prior to refine
        self.power_gain = jnp.array(20.0)
        self.fc = eqx.nn.Linear(chans[-1] * h * w, spec.hidden, key=keys[4])
        self.head = eqx.nn.Linear(spec.hidden, 4, key=keys[5])
        self.spec = spec

    def __call__(self, x: jax.Array) -> jax.Array:
        grid = self.spec.cube_grid()
        coords = jnp.asarray(coordinates(grid))
        power = x.max(axis=0).reshape(-1)
        x = jnp.concatenate([x, coords])
        x = jax.nn.relu(self.convs[0](x))
        logits = self.score2(jax.nn.relu(self.score1(x)))[0].reshape(-1)
        logits = logits + self.power_gain * power
        implied = coords[1].reshape(-1) * grid.max_velocity_mps
        vx_soft = jnp.sum(jax.nn.softmax(logits) * implied)
        for conv in self.convs[1:]:
            x = jax.nn.relu(conv(x))
        z = self.head(jax.nn.relu(self.fc(x.reshape(-1))))
        scale = jnp.asarray(self.spec.sigma_scale, dtype=z.dtype)  # () or (2,)
        sigma = (jax.nn.softplus(z[2:]) + self.spec.min_sigma_mps) * scale
        return jnp.concatenate([jnp.stack([vx_soft + z[0], z[1]]), sigma])


def gaussian_nll(out: jax.Array, target: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean Gaussian negative log-likelihood over the masked entries.

    Parameters
    ----------
    out : (..., 4)
        ``v_x, v_y, sigma_x, sigma_y``.
    target, mask : (..., 2)
        Truth (m/s) and 1 where it is known.
    """
    mu, sigma = out[..., :2], out[..., 2:]
    nll = 0.5 * ((target - mu) / sigma) ** 2 + jnp.log(sigma)
    return jnp.sum(nll * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def with_sigma_scale(model: VelNet, scale: float | tuple[float, float]) -> VelNet:
    """The same weights with ``spec.sigma_scale = scale`` (one factor, or one per axis)."""
    import dataclasses

    if isinstance(scale, tuple):
        value: float | tuple[float, float] = (float(scale[0]), float(scale[1]))
    else:
        value = float(scale)
    spec = dataclasses.replace(model.spec, sigma_scale=value)
    skeleton = eqx.filter_eval_shape(VelNet, spec, key=jax.random.PRNGKey(0))
    leaves = jax.tree_util.tree_leaves(eqx.filter(model, eqx.is_array))
    shapes, static = eqx.partition(skeleton, lambda x: isinstance(x, jax.ShapeDtypeStruct))
    treedef = jax.tree_util.tree_structure(shapes)
    return eqx.combine(jax.tree_util.tree_unflatten(treedef, leaves), static)


def n_parameters(model: VelNet) -> int:
    """Number of trainable scalars."""
    return int(sum(x.size for x in jax.tree_util.tree_leaves(eqx.filter(model, eqx.is_array))))


def save_velnet(path: str | os.PathLike[str], model: VelNet, card: dict[str, Any]) -> Path:
    """Write ``model`` and its card to ``path`` (``.npz``), atomically."""
    return write_weights(path, model, FORMAT, card)


def model_format(path: str | os.PathLike[str]) -> str:
    """The ``__format__`` tag of a model file (``""`` when it has none).

    Raises
    ------
    MmphaseError
        Missing or not an ``.npz``.
    """
    p = Path(path)
    check_model_file(p)
    try:
        with np.load(p, allow_pickle=False) as data:
            return str(data["__format__"]) if "__format__" in data else ""
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
        raise MmphaseError(f"{p}: cannot read the model: {exc}") from None


def load_velnet(path: str | os.PathLike[str]) -> tuple[VelNet, dict[str, Any]]:
    """Read a model written by :func:`save_velnet`: ``(model, card)``.

    Raises
    ------
    MmphaseError
        Missing, unreadable, another format, wrong shapes or non-finite weights.
    """
    p = Path(path)
    fmt = model_format(p)
    if fmt != FORMAT:
        hint = " (a milliego model: use --method milliego)" if "milliego" in fmt else ""
        raise MmphaseError(f"{p}: not a learned velocity model ({FORMAT}){hint}")
    try:
        with np.load(p, allow_pickle=False) as data:
            spec = VelNetSpec.from_dict(json.loads(str(data["__spec__"])))
            card = json.loads(str(data["__card__"]))
            stored = {k: data[k] for k in data.files if k.startswith("p")}
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
        raise MmphaseError(f"{p}: cannot read the model: {exc}") from None
    return fill_weights(p, VelNet, spec, stored), card
