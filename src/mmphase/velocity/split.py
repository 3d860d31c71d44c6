"""Several directions in one detected range-Doppler cell.

For a platform moving along ``beta``, two static reflectors at ``beta + theta`` and
``beta - theta`` have the same radial velocity; at nearly the same range (within a range
bin or two of each other) they are one range-Doppler maximum, whose phase and array
vector mix both: its radial velocity and its angle are biased, and it is one reflector
where there are two. Doppler and range cannot separate them, the array can: the array
vector of the cell (each virtual channel's mean over the frame after the TDM
compensation) is ``a = b_1 e(u_1) + b_2 e(u_2) + noise`` with ``e_c(u, w) =
exp(-i pi (x_c u + z_c w))`` (positions in half wavelengths, the convention of
:class:`mmphase.velocity.dsp.AngleEstimator`), exactly, whatever the range offsets of the two
scatterers within the cell (they only scale ``b_1``, ``b_2``).

:class:`DirectionSplitter` fits that two-direction model by deterministic maximum
likelihood (alternating projection: each direction in turn maximises
``|e^H P a|^2 / (e^H P e)``, ``P`` the projection orthogonal to the other one's steering
vector, starting from the single-direction estimate) on a coarse ``(u, w)`` grid, a fine
local grid and a parabolic interpolation, then a few Gauss-Newton steps.
:func:`separate_cell` then beam-steers the cell's slow-time samples: the least-squares
pseudo-inverse of the two steering vectors gives each direction's own slow-time series
per loop (the other direction nulled), and each reflector's channel data is the cell's
minus the other's reconstruction. Each
direction then goes through the same phase-slope fit, origin correction and angle
estimate as any reflector, with its own track.

The angle of a direction estimated beside another is less precise than alone: the
first-order error of ``u_i`` from any per-channel error of the array vector (noise,
calibration) is larger by :attr:`TwoDirections.crb_ratio` in variance (the ratio of the
two-direction Cramer-Rao bound to the single-direction one, through the Fisher matrix
``Re{conj(b_i) b_j d_i^H P_perp d_j}``, ``d_i = de_i/du``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmphase.velocity import kernels
from mmphase.velocity.dsp import parabola_offset

__all__ = ["DirectionSplitter", "TwoDirections", "separate_cell"]


@dataclass
class TwoDirections:
    """Two-direction fit of one array vector.

    Attributes
    ----------
    u, w : ndarray, shape ``(2,)``
        Azimuth (``sin(az) cos(el)``) and elevation (``sin(el)``) direction cosines.
    amplitude : ndarray of complex, shape ``(2,)``
        Least-squares amplitude of each steering vector.
    steering : ndarray of complex, shape ``(channel, 2)``
    residual_one, residual_two : float
        Energy left by the best single direction and by the two directions.
    crb_ratio : ndarray, shape ``(2,)``
        Variance of each azimuth cosine with the other direction present over that of
        the same direction alone (>= 1; inf when the two cannot be told apart).
    """

    u: np.ndarray
    w: np.ndarray
    amplitude: np.ndarray
    steering: np.ndarray
    residual_one: float
    residual_two: float
    crb_ratio: np.ndarray


class DirectionSplitter:
    """Two-direction maximum-likelihood fit of array vectors (see the module docstring).

    Parameters
    ----------
    positions : ndarray, shape ``(channel, 2)``
        Virtual positions (azimuth x, elevation z) in half wavelengths.
    elevation : bool
        Fit an elevation cosine per direction when the array has distinct z (otherwise
        ``w = 0``).
    grid : int
        Coarse grid points over ``u`` in ``[-1, 1]``.
    iterations : int
        At most this many alternating-projection passes (each re-fits both directions).
    tolerance : float
        The passes stop when no direction cosine moved more than this.
    min_separation : float
        Directions whose steering vectors correlate above this (``|e_1^H e_2| / C``) are
        not told apart.
    """

    def __init__(
        self,
        positions: np.ndarray,
        *,
        elevation: bool = True,
        grid: int = 121,
        iterations: int = 6,
        tolerance: float = 2e-4,
        min_separation: float = 0.95,
    ) -> None:
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        self.x, self.z = np.ascontiguousarray(pos[:, 0]), np.ascontiguousarray(pos[:, 1])
        self.use_el = bool(elevation and np.unique(self.z).size > 1)
        self.grid_u = np.linspace(-1.0, 1.0, grid)
        self.grid_w = np.linspace(-0.8, 0.8, 33) if self.use_el else np.zeros(1)
        self.du = float(self.grid_u[1] - self.grid_u[0])
        self.dw = float(self.grid_w[1] - self.grid_w[0]) if self.use_el else 0.0
        # the beam is separable: sum_c conj(e_c) v_c = sum_g exp(i pi z_g w) sum_{c in g}
        # exp(i pi x_c u) v_c over the elevation levels g
        levels = np.unique(self.z) if self.use_el else np.zeros(1)
        self._levels = levels
        group = np.searchsorted(levels, self.z) if self.use_el else np.zeros(self.z.size, int)
        self._group = np.ascontiguousarray(group, dtype=np.intp)
        self._onehot = (group[:, None] == np.arange(levels.size)[None, :]).astype(np.float64)
        self._coarse_u = np.exp(1j * np.pi * np.multiply.outer(self.grid_u, self.x))  # (U, C)
        self._coarse_w = np.exp(1j * np.pi * np.multiply.outer(levels, self.grid_w))  # (L, W)
        self._coarse_ok = np.add.outer(self.grid_u**2, self.grid_w**2) < 1.0
        self._fine = np.arange(-4, 5) / 4.0
        self.iterations = int(iterations)
        self.tolerance = float(tolerance)
        self.min_separation = float(min_separation)
        n = self.x.size
        self._spread = float(((self.x - self.x.mean()) ** 2).sum())
        self._n = n
        # the grids and the array as the compiled search takes them
        # (:func:`mmphase.velocity.compiled_split.two_directions`)
        self._kernel_args = (
            (
                self.grid_u,
                self.grid_w,
                self._coarse_u,
                self._coarse_w,
                self._coarse_ok,
                self._fine,
                self.du,
                self.dw,
                self.min_separation,
            ),
            (self.x, self.z, self._group, np.asarray(levels, dtype=np.float64), self.use_el),
        )

    def steering(self, u: np.ndarray | float, w: np.ndarray | float) -> np.ndarray:
        """Steering vectors ``exp(-i pi (x u + z w))``, shape ``(len(u), channel)``."""
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        w = np.atleast_1d(np.asarray(w, dtype=np.float64))
        return np.exp(-1j * np.pi * (np.multiply.outer(u, self.x) + np.multiply.outer(w, self.z)))

    def _beams(self, v: np.ndarray, eu: np.ndarray, ew: np.ndarray) -> np.ndarray:
        """``e(u, w)^H v`` on a grid from its factors ``eu`` ``(U, C)`` and ``ew`` ``(L, W)``:
        ``(U, W)``."""
        return (eu @ (v[:, None] * self._onehot)) @ ew

    def _criterion(
        self,
        eu: np.ndarray,
        ew: np.ndarray,
        a: np.ndarray,
        e_other: np.ndarray,
        g: np.ndarray | None = None,
    ) -> np.ndarray:
        """``|e^H P a|^2 / (e^H P e)`` on a ``(u, w)`` grid, ``P`` orthogonal to
        ``e_other``; 0 where ``e`` is too close to ``e_other``. ``g``: the beams of ``a``
        on that grid when already computed (``self._beams(a, eu, ew)``)."""
        n = self._n
        c_other = np.vdot(e_other, a) / n
        if g is None:  # both beams in one pair of products
            v = np.stack((a, e_other), axis=1)[:, :, None] * self._onehot[:, None, :]
            gh = (eu @ v.reshape(n, -1)).reshape(eu.shape[0], 2, -1) @ ew  # (U, 2, W)
            g, h = gh[:, 0], gh[:, 1]
        else:
            h = self._beams(e_other, eu, ew)
        h2 = h.real**2 + h.imag**2
        den = n - h2 / n
        d = g - h * c_other
        num = d.real**2 + d.imag**2
        ok = h2 < (self.min_separation * n) ** 2
        return np.where(ok, num / np.where(ok, den, 1.0), 0.0)

    def _best_given(
        self,
        a: np.ndarray,
        e_other: np.ndarray,
        near: tuple[float, float] | None = None,
        coarse: np.ndarray | None = None,
    ) -> tuple[float, float]:
        """The direction that best explains ``a`` beside ``e_other`` (searched on the
        coarse grid, or only around ``near`` when given; ``coarse``: the beams of ``a``
        on the coarse grid, computed once per fit)."""
        if near is None:
            crit = self._criterion(self._coarse_u, self._coarse_w, a, e_other, coarse)
            crit *= self._coarse_ok  # finite values: times 1 or 0, as np.where(ok, crit, 0)
            i0, j0 = divmod(int(np.argmax(crit)), crit.shape[1])
            near = (float(self.grid_u[i0]), float(self.grid_w[j0]))
        fu = np.clip(near[0] + self._fine * self.du, -0.9999, 0.9999)
        fw = near[1] + self._fine * self.dw if self.use_el else np.zeros(1)
        eu = np.exp(1j * np.pi * np.multiply.outer(fu, self.x))
        ew = np.exp(1j * np.pi * np.multiply.outer(self._levels, fw))
        jf = self._criterion(eu, ew, a, e_other)
        jf *= np.add.outer(fu**2, fw**2) < 1.0
        ii, jj = divmod(int(np.argmax(jf)), jf.shape[1])
        u = float(fu[ii]) + parabola_offset(jf[:, jj], ii) * self.du / 4
        w = float(fw[jj])
        if self.use_el:
            w += parabola_offset(jf[ii, :], jj) * self.dw / 4
        return u, w

    def fit(self, channel_vector: np.ndarray, u0: float, w0: float = 0.0) -> TwoDirections:
        """Two directions of one array vector.

        Parameters
        ----------
        channel_vector : ndarray of complex, shape ``(channel,)``
            Calibrated, TDM-compensated array vector.
        u0, w0 : float
            Single-direction estimate (the start of the alternating projection).

        Returns
        -------
        TwoDirections
        """
        a = np.ascontiguousarray(channel_vector, dtype=np.complex128).reshape(-1)
        n = self._n
        w0 = w0 if self.use_el else 0.0
        e1 = self.steering(u0, w0)[0]
        energy = float(np.vdot(a, a).real)
        r1 = max(energy - abs(np.vdot(e1, a)) ** 2 / n, 0.0)
        fast = kernels.compiled()
        # non-finite inputs on the numpy path (its NaN fit; the kernel's LAPACK would raise)
        if fast is not None and np.isfinite(a).all() and np.isfinite(u0) and np.isfinite(w0):
            grid, geometry = self._kernel_args
            u, w = fast.two_directions(
                a, float(u0), float(w0), grid, geometry, self.iterations, self.tolerance, GRAM_MIN
            )
        else:
            u, w = self._search(a, e1, u0, w0)
        steer = self.steering(u, w).T
        b, g_inv = _least_squares_2(steer, a)
        r2 = float(np.linalg.norm(a - steer @ b) ** 2)
        return TwoDirections(u, w, b, steer, r1, r2, self.crb_ratio(steer, b, g_inv))

    def _search(
        self, a: np.ndarray, e1: np.ndarray, u0: float, w0: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The alternating projection from ``(u0, w0)`` (steering vector ``e1``), then
        :meth:`_polish`: the two directions ``(u, w)``."""
        u = np.array([u0, np.nan])
        w = np.array([w0, 0.0])
        coarse = self._beams(a, self._coarse_u, self._coarse_w)  # the same every pass
        for it in range(max(self.iterations, 1)):
            last = u.copy(), w.copy()
            # the first passes search the whole grid, then around the last estimate
            u[1], w[1] = self._best_given(a, e1, None if it < 2 else (u[1], w[1]), coarse)
            e2 = self.steering(u[1], w[1])[0]
            u[0], w[0] = self._best_given(a, e2, None if it < 1 else (u[0], w[0]), coarse)
            e1 = self.steering(u[0], w[0])[0]
            if (
                it
                and np.all(np.abs(u - last[0]) < self.tolerance)
                and np.all(np.abs(w - last[1]) < self.tolerance)
            ):
                break
        return self._polish(a, u, w)

    def _polish(
        self, a: np.ndarray, u: np.ndarray, w: np.ndarray, steps: int = 8
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Newton steps on the two directions (variable projection: the residual
        ``P_perp(u, w) a``, its Jacobian ``-P_perp de_k/dtheta b_k``), past the grid's
        resolution and the alternating projection's slow end; a step that does not lower
        the residual is halved."""
        u, w = u.copy(), w.copy()

        def resid(uu: np.ndarray, ww: np.ndarray):
            e = self.steering(uu, ww).T
            b, g_inv = _least_squares_2(e, a)
            r = a - e @ b
            return float(np.vdot(r, r).real), e, b, g_inv

        cost, e, b, g_inv = resid(u, w)
        x_or_z = (self.x, self.z) if self.use_el else (self.x,)
        for _ in range(steps):
            cols = np.stack([-1j * np.pi * p * e[:, k] * b[k] for p in x_or_z for k in range(2)], 1)
            if g_inv is None:  # nearly parallel steering vectors: the SVD's projection
                jac = (np.eye(self._n) - e @ np.linalg.pinv(e)) @ cols
            else:  # P_perp cols, P_perp = I - e (e^H e)^-1 e^H
                jac = cols - e @ (g_inv @ (e.conj().T @ cols))
            r = a - e @ b
            jh = jac.conj().T
            lhs = (jh @ jac).real
            rhs = (jh @ r).real
            try:
                delta = np.linalg.solve(lhs, rhs)
            except np.linalg.LinAlgError:
                break
            for _ in range(4):
                nu = np.clip(u + delta[:2], -0.9999, 0.9999)
                nw = w + delta[2:] if self.use_el else w
                ok = bool(np.all(nu**2 + nw**2 < 1.0))
                new_cost, ne, nb, ng = resid(nu, nw) if ok else (np.inf, e, b, g_inv)
                if new_cost < cost:
                    break
                delta = delta / 2
            else:
                break
            u, w, cost, e, b, g_inv = nu, nw, new_cost, ne, nb, ng
            if np.max(np.abs(delta)) < 1e-7:
                break
        return u, w

    def crb_ratio(
        self, steering: np.ndarray, amplitude: np.ndarray, gram_inverse: np.ndarray | None = None
    ) -> np.ndarray:
        """Azimuth-cosine variance of each direction beside the other over alone.

        Parameters
        ----------
        steering : ndarray of complex, shape ``(channel, 2)``
        amplitude : ndarray of complex, shape ``(2,)``
        gram_inverse : ndarray of complex, shape ``(2, 2)``, optional
            ``(e^H e)^-1`` of ``steering`` when known (:func:`_least_squares_2`): the
            projection onto the steering vectors without an SVD.

        Returns
        -------
        ndarray, shape ``(2,)``
        """
        e = np.asarray(steering)
        b = np.asarray(amplitude)
        d = -1j * np.pi * self.x[:, None] * e  # de/du, (C, 2)
        pinv = np.linalg.pinv(e) if gram_inverse is None else gram_inverse @ e.conj().T
        proj = e @ pinv
        pd = d - proj @ d
        g = (np.conj(b)[:, None] * b[None, :] * (d.conj().T @ pd)).real  # Fisher / (2/s^2)
        alone = np.abs(b) ** 2 * np.pi**2 * self._spread
        try:
            inv = np.linalg.inv(g)
        except np.linalg.LinAlgError:
            return np.full(2, np.inf)
        ratio = np.diag(inv) * alone
        return np.where(np.isfinite(ratio) & (ratio > 0), np.maximum(ratio, 1.0), np.inf)


GRAM_MIN = 1e-4
"""Two steering vectors are solved in closed form (their ``2 x 2`` Gram matrix) while
``det(G) / (G_00 G_11) = 1 - |correlation|^2`` stays above this (rounding then within
``~1e-12`` of the SVD's); closer ones go through ``numpy.linalg`` (SVD)."""


def _least_squares_2(e: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """``argmin_b |a - e b|`` for two columns ``e`` ``(C, 2)`` and the inverse of their Gram
    matrix ``(e^H e)^-1`` ``(2, 2)``: closed form (no SVD: a few microseconds, not tens);
    ``numpy.linalg.lstsq`` and None for the inverse when the columns are nearly
    parallel (:data:`GRAM_MIN`)."""
    eh = e.conj().T
    g = eh @ e
    g00, g11, g01 = g[0, 0].real, g[1, 1].real, g[0, 1]
    det = g00 * g11 - (g01.real**2 + g01.imag**2)
    if not det > GRAM_MIN * g00 * g11:
        return np.linalg.lstsq(e, a, rcond=None)[0], None
    g_inv = np.array([[g11, -g01], [-g[1, 0], g00]]) / det
    return g_inv @ (eh @ a), g_inv


def separate_cell(
    z: np.ndarray,
    frac: np.ndarray,
    step: float,
    steering: np.ndarray,
    calibration: np.ndarray | None = None,
) -> np.ndarray:
    """Each direction's own channel data of a cell holding two.

    Parameters
    ----------
    z : ndarray of complex, shape ``(loop, channel)``
        The cell's complex value per loop and virtual channel, as measured.
    frac : ndarray, shape ``(channel,)``
        Each channel's TDM time offset in units of the slow-time step.
    step : float
        The cell's phase step per unit time, radians (its TDM compensation).
    steering : ndarray of complex, shape ``(channel, 2)``
        The two directions' steering vectors (calibrated array).
    calibration : ndarray of complex, shape ``(channel,)``, optional
        Per-channel correction that makes the measured channels the calibrated array.

    Returns
    -------
    ndarray of complex, shape ``(loop, channel, 2)``
        ``[..., i]``: ``z`` minus the other direction's reconstruction (its slow-time
        series from the pseudo-inverse of ``steering``, which nulls direction ``i``,
        times its steering vector), in the measured channels.
    """
    z = np.asarray(z)
    cal = np.ones(z.shape[1]) if calibration is None else np.asarray(calibration)
    comp = np.exp(-1j * step * np.asarray(frac, dtype=np.float64)) * cal  # (C,)
    y = z * comp[None, :]
    series = y @ np.linalg.pinv(steering).T  # (loop, 2)
    back = steering / comp[:, None]  # (C, 2), in the measured channels
    out = np.empty((*z.shape, 2), dtype=np.result_type(z, np.complex64))
    out[..., 0] = z - np.multiply.outer(series[:, 1], back[:, 1])
    out[..., 1] = z - np.multiply.outer(series[:, 0], back[:, 0])
    return out
