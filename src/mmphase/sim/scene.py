"""What the simulated radar sees: point scatterers, extended objects, walkers, the
platform's own returns and multipath ghosts. Plain frozen dataclasses.

World coordinates (see :mod:`mmphase.sim.trajectory`): metres, ``x`` right, ``y``
forward, ``z`` up, the radar at the origin at radar time 0 with heading 0; ``z = 0`` is
the radar's height.

Examples
--------
A wall of five points 4 m ahead and a pillar to the left:

>>> scene = Scene(
...     reflectors=(Reflector((0.0, 4.0, 0.0), reflectivity=2.0, name="plate"),),
...     objects=(ExtendedObject("wall", (0.0, 6.0, 0.0), (2.0, 0.0, 1.0), points=5),
...              ExtendedObject("pillar", (-1.5, 3.0, 0.0), (0.0, 0.0, 1.5), points=3)),
... )
>>> len(scene.static_points()[0])
9
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmphase.errors import ConfigError

Vec3 = tuple[float, float, float]


def _vec3(value, what: str) -> Vec3:
    try:
        out = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: expected three numbers [x, y, z], got {value!r}") from None
    if len(out) != 3 or not all(math.isfinite(x) for x in out):
        raise ConfigError(f"{what}: expected three finite numbers [x, y, z], got {value!r}")
    return out


@dataclass(frozen=True)
class Reflector:
    """A static point scatterer.

    Parameters
    ----------
    position_m : (x, y, z)
        World position, m.
    reflectivity : float
        Amplitude factor (1 = the reference reflector of :class:`~mmphase.sim.Noise`);
        the received amplitude is ``reflectivity / R^2``.
    name : str
        Optional label (ghosts refer to reflectors by name).
    phase_deg : float or None
        Reflection phase; None draws it from the simulation seed.
    """

    position_m: Vec3
    reflectivity: float = 1.0
    name: str = ""
    phase_deg: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", _vec3(self.position_m, f"reflector {self.name}"))
        if not self.reflectivity >= 0:
            raise ConfigError(f"reflector {self.name!r}: reflectivity must be >= 0")


OBJECT_KINDS = ("box", "wall", "pillar", "line")


@dataclass(frozen=True)
class ExtendedObject:
    """A static object made of several close point scatterers.

    Parameters
    ----------
    kind : {"box", "wall", "pillar", "line"}
        Layout of the points: ``box`` fills the box (a deterministic low-discrepancy
        pattern), ``wall``/``line``/``pillar`` spread the points evenly along the
        largest extent of ``size_m`` (a pillar is a vertical line).
    center_m : (x, y, z)
        World centre, m.
    size_m : (dx, dy, dz)
        Extent, m.
    points : int
        Number of point scatterers.
    reflectivity : float
        Reflectivity of each point.
    name : str
    """

    kind: str
    center_m: Vec3
    size_m: Vec3 = (0.5, 0.5, 0.5)
    points: int = 4
    reflectivity: float = 1.0
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ConfigError(
                f"object {self.name!r}: kind {self.kind!r} is not one of {', '.join(OBJECT_KINDS)}"
            )
        object.__setattr__(self, "center_m", _vec3(self.center_m, f"object {self.name}"))
        object.__setattr__(self, "size_m", _vec3(self.size_m, f"object {self.name} size"))
        if self.points < 1:
            raise ConfigError(f"object {self.name!r}: needs at least one point")

    def point_positions(self) -> np.ndarray:
        """World positions of the points, shape ``(points, 3)``, m."""
        c = np.asarray(self.center_m)
        size = np.asarray(self.size_m)
        n = self.points
        if self.kind == "box":
            # R3 low-discrepancy sequence (Roberts), deterministic
            g = 1.2207440846057596
            alpha = np.array([1 / g, 1 / g**2, 1 / g**3])
            u = (0.5 + np.outer(np.arange(n), alpha)) % 1.0
            return c + (u - 0.5) * size
        axis = 2 if self.kind == "pillar" else int(np.argmax(size))
        frac = np.linspace(-0.5, 0.5, n) if n > 1 else np.zeros(1)
        pts = np.repeat(c[None, :], n, axis=0)
        pts[:, axis] += frac * (size[axis] if self.kind != "pillar" else max(size[2], 1e-9))
        return pts


@dataclass(frozen=True)
class Walker:
    """A person walking in a straight line, with swinging limbs (micro-Doppler).

    Parameters
    ----------
    start_m : (x, y, z)
        Torso position at ``start_s``, m (z = torso height relative to the radar).
    velocity_mps : (vx, vy, vz)
        Walking velocity in world axes, m/s (toward the radar ahead: negative vy).
    start_s, stop_s : float
        Radar-clock interval during which the person walks; still before and after.
    reflectivity : float
        Torso reflectivity (a person is roughly 1 m^2: a few times a small reflector).
    limb_reflectivity : float
        Reflectivity of each of the 4 limb points (0 = torso only).
    gait_hz : float
        Stride frequency, Hz.
    swing_m : float
        Peak swing of the limbs along the walking direction, m.
    name : str
    """

    start_m: Vec3
    velocity_mps: Vec3 = (0.0, -1.0, 0.0)
    start_s: float = 0.0
    stop_s: float = 1e9
    reflectivity: float = 3.0
    limb_reflectivity: float = 0.5
    gait_hz: float = 1.8
    swing_m: float = 0.25
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_m", _vec3(self.start_m, f"walker {self.name}"))
        object.__setattr__(
            self, "velocity_mps", _vec3(self.velocity_mps, f"walker {self.name} velocity")
        )
        if self.stop_s < self.start_s:
            raise ConfigError(f"walker {self.name!r}: stop_s before start_s")

    @property
    def n_points(self) -> int:
        """Torso plus limbs."""
        return 5 if self.limb_reflectivity > 0 else 1

    def reflectivities(self) -> np.ndarray:
        """Reflectivity of each point, shape ``(n_points,)``."""
        return np.array([self.reflectivity] + [self.limb_reflectivity] * (self.n_points - 1))

    def point_positions(self, t: np.ndarray) -> np.ndarray:
        """World positions of the points at times ``t``, shape ``(n_points,) + t.shape + (3,)``."""
        t = np.asarray(t, dtype=float)
        v = np.asarray(self.velocity_mps)
        walking = np.clip(t, self.start_s, self.stop_s) - self.start_s
        torso = np.asarray(self.start_m) + walking[..., None] * v
        if self.n_points == 1:
            return torso[None]
        speed = float(np.linalg.norm(v))
        direction = v / speed if speed > 0 else np.array([0.0, 1.0, 0.0])
        side = np.cross(direction, [0.0, 0.0, 1.0])
        if np.linalg.norm(side) < 1e-9:
            side = np.array([1.0, 0.0, 0.0])
        side = side / np.linalg.norm(side)
        moving = ((t >= self.start_s) & (t <= self.stop_s)).astype(float)
        phase = 2 * math.pi * self.gait_hz * walking
        # (offset side, offset up, swing sign): arms at shoulder height, legs at the knees
        limbs = ((-0.2, 0.3, 1.0), (0.2, 0.3, -1.0), (-0.1, -0.5, -1.0), (0.1, -0.5, 1.0))
        out = [torso]
        for off_side, off_up, sign in limbs:
            swing = sign * self.swing_m * np.sin(phase) * moving
            out.append(
                torso
                + off_side * side
                + np.array([0.0, 0.0, off_up])
                + swing[..., None] * direction
            )
        return np.stack(out)


@dataclass(frozen=True)
class PlatformReturn:
    """A return that moves with the radar: antenna leakage, the chassis, a bumper.

    Its range and direction are fixed in the radar frame.

    Parameters
    ----------
    range_m : float
        One-way range, m (leakage: a few cm).
    azimuth_deg, elevation_deg : float
        Direction in the radar frame, degrees (azimuth positive to the right).
    reflectivity : float
    name : str
    """

    range_m: float
    azimuth_deg: float = 0.0
    elevation_deg: float = 0.0
    reflectivity: float = 0.05
    name: str = ""

    def __post_init__(self) -> None:
        if not self.range_m > 0:
            raise ConfigError(f"platform return {self.name!r}: range_m must be positive")

    def direction(self) -> np.ndarray:
        """Unit vector in the radar frame (x right, y forward, z up)."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])


@dataclass(frozen=True)
class Ghost:
    """A multipath ghost of a named static reflector via a flat mirror (a wall).

    Path: radar -> reflector -> wall -> radar. The delay is the sum of the two legs, the
    wave leaves toward the reflector and comes back from the reflector's mirror image;
    its range rate is the mean of the two legs' and does not match its angle of arrival
    as a static reflector's would.

    Parameters
    ----------
    of : str
        Name of a :class:`Reflector` of the scene.
    wall_point_m : (x, y, z)
        A point on the mirror plane, m.
    wall_normal : (nx, ny, nz)
        Normal of the mirror plane (any length).
    reflectivity : float
        Amplitude factor relative to the reflector's own return.
    name : str
    """

    of: str
    wall_point_m: Vec3
    wall_normal: Vec3 = (1.0, 0.0, 0.0)
    reflectivity: float = 0.3
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "wall_point_m", _vec3(self.wall_point_m, f"ghost {self.name}"))
        normal = _vec3(self.wall_normal, f"ghost {self.name} normal")
        if math.hypot(*normal) == 0:
            raise ConfigError(f"ghost {self.name!r}: wall_normal is zero")
        object.__setattr__(self, "wall_normal", normal)

    def mirror(self, points: np.ndarray) -> np.ndarray:
        """Mirror images of ``points`` (shape ``(..., 3)``) in the wall plane."""
        n = np.asarray(self.wall_normal, dtype=float)
        n = n / np.linalg.norm(n)
        d = (np.asarray(points) - np.asarray(self.wall_point_m)) @ n
        return points - 2 * d[..., None] * n


@dataclass(frozen=True)
class Scene:
    """Everything the radar sees.

    Parameters
    ----------
    reflectors : tuple of Reflector
    objects : tuple of ExtendedObject
    walkers : tuple of Walker
    platform : tuple of PlatformReturn
    ghosts : tuple of Ghost
    """

    reflectors: tuple[Reflector, ...] = ()
    objects: tuple[ExtendedObject, ...] = ()
    walkers: tuple[Walker, ...] = ()
    platform: tuple[PlatformReturn, ...] = ()
    ghosts: tuple[Ghost, ...] = ()

    def __post_init__(self) -> None:
        for name in ("reflectors", "objects", "walkers", "platform", "ghosts"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        names = {r.name for r in self.reflectors if r.name}
        for g in self.ghosts:
            if g.of not in names:
                raise ConfigError(
                    f"ghost {g.name!r} refers to reflector {g.of!r}, which the scene does not "
                    f"have (named reflectors: {', '.join(sorted(names)) or 'none'})"
                )

    def static_points(self) -> tuple[np.ndarray, np.ndarray, list[float | None]]:
        """Static scatterers: positions ``(P, 3)`` m, reflectivities ``(P,)``, phases (deg/None)."""
        pos, refl, phase = [], [], []
        for r in self.reflectors:
            pos.append(r.position_m)
            refl.append(r.reflectivity)
            phase.append(r.phase_deg)
        for obj in self.objects:
            for p in obj.point_positions():
                pos.append(tuple(p))
                refl.append(obj.reflectivity)
                phase.append(None)
        return np.asarray(pos, dtype=float).reshape(-1, 3), np.asarray(refl, dtype=float), phase

    def reflector(self, name: str) -> Reflector:
        """The reflector called ``name``."""
        for r in self.reflectors:
            if r.name == name:
                return r
        raise KeyError(name)

    @property
    def n_points(self) -> int:
        """Number of point scatterers (ghosts and limbs included)."""
        return (
            len(self.reflectors)
            + sum(o.points for o in self.objects)
            + sum(w.n_points for w in self.walkers)
            + len(self.platform)
            + len(self.ghosts)
        )
