"""The runs of a campaign: discovery, manifests, methods, checks and fingerprints.

- :func:`discover_campaign`: the runs of a campaign directory (one sub-directory per
  run) or of a CSV / TOML manifest (:func:`read_manifest`), as :class:`RunSpec`;
- methods: a name maps to a function (:func:`frame_estimator`, :data:`RUN_METHODS`);
- :func:`check_run`: every problem of a run before any work (:class:`CheckedRun`);
- :func:`fingerprint` / :func:`is_complete`: what a run's outputs were made from, for
  resuming a campaign.

Examples
--------
>>> parse_methods("phase,doppler,my=pkg.mod:factory")
('phase', 'doppler', 'my=pkg.mod:factory')
>>> method_name("my=pkg.mod:factory")
'my'
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import importlib
import io
import json
import math
import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from mmphase import __version__
from mmphase.errors import ConfigError, MmphaseError
from mmphase.radar.mount import Mount

DEFAULT_METHODS = ("phase", "doppler", "doppler-interp", "imu")

RUN_FILE = "run.json"
CAMPAIGN_FILES = ("campaign.json", "campaign.md", "figures")
"""Names in OUT that are not runs."""

CAPTURE_NAMES = ("adc_data.bin",)
CONFIG_NAMES = ("radar.cfg", "radar.mmwave.json", "adc_data.cfg")
CONFIG_PATTERNS = ("*.cfg", "*.mmwave.json", "*.setup.json")
TRUTH_NAMES = ("vicon.csv", "trajectory.csv", "truth.tum", "groundtruth.csv")
IMU_NAMES = ("imu.csv",)

# run-level keys of a manifest row / [[run]] table; every other key is an estimator option
RUN_KEYS = {
    "name": str,
    "capture": str,
    "config": str,
    "truth": str,
    "imu": str,
    "methods": str,
    "align": str,
    "time_offset_s": float,
    "max_offset_s": float,
    "truth_format": str,
    "truth_motion": str,
    "forward_axis": str,
    "markers": str,
    "max_gap_s": float,
    "smooth_s": float,
    "imu_time_offset_s": float,
    "imu_forward_axis": str,
    "imu_orientation": str,
    "zupt": bool,
    "packet_headers": str,
    "layout": str,
    "calibration": str,
}
SETTING_CHOICES = {
    "align": ("auto", "none"),
    "truth_format": ("auto", "vicon", "csv", "tum"),
    "truth_motion": ("forward", "planar"),
    "imu_orientation": ("auto", "gyro", "fixed"),
    "packet_headers": ("auto", "yes", "no"),
    "layout": ("2lane", "4lane"),
}


# ====================================================================== runs
@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: its files and options.

    Attributes
    ----------
    name : str
        Directory name of its outputs (``OUT/<name>/``).
    capture : tuple of Path
        ``adc_data.bin``, a ``*_Raw_0.bin`` (siblings appended), or files read back to back.
    config : Path or None
    truth : Path or None
        Vicon CSV, ``time_s,x,y,z`` CSV, TUM or per-frame truth CSV.
    imu : Path or None
        IMU log for the ``imu`` method.
    methods : tuple of str or None
        This run's methods (default: the campaign's).
    settings : dict
        Run-level options of :data:`RUN_KEYS` (alignment, truth and IMU options).
    options : dict
        Estimator options for every frame method (keyword arguments of
        :func:`mmphase.velocity.make_estimator`).
    method_options : dict of str to dict
        Options for one method only (``phase.peaks = 8``).
    source : str
        Where the run was found (directory or manifest line).
    """

    name: str
    capture: tuple[Path, ...]
    config: Path | None
    truth: Path | None = None
    imu: Path | None = None
    methods: tuple[str, ...] | None = None
    settings: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    method_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: str = ""

    def inputs(self) -> list[Path]:
        """Every input file of the run (for the fingerprint)."""
        files = list(self.capture)
        if len(files) == 1 and files[0].name.endswith("_Raw_0.bin"):
            stem = files[0].name[: -len("0.bin")]
            k = 1
            while (files[0].parent / f"{stem}{k}.bin").exists():
                files.append(files[0].parent / f"{stem}{k}.bin")
                k += 1
        for p in (self.config, self.truth, self.imu, self.calibration):
            if p is not None:
                files.append(p)
        return files

    @property
    def calibration(self) -> Path | None:
        """The phase method's channel calibration (``calibration`` setting), if any."""
        c = self.settings.get("calibration")
        return None if c is None else Path(str(c))


def _find_capture(d: Path) -> tuple[Path, ...]:
    for name in CAPTURE_NAMES:
        if (d / name).is_file():
            return (d / name,)
    raw0 = sorted(d.glob("*_Raw_0.bin"))
    return (raw0[0],) if raw0 else ()


def _find_config(d: Path) -> Path | None:
    for name in CONFIG_NAMES:
        if (d / name).is_file():
            return d / name
    for pattern in CONFIG_PATTERNS:
        found = sorted(d.glob(pattern))
        if found:
            return found[0]
    return None


def _find_first(d: Path, names: Sequence[str], pattern: str | None = None) -> Path | None:
    for name in names:
        if (d / name).is_file():
            return d / name
    if pattern:
        found = sorted(d.glob(pattern))
        if found:
            return found[0]
    return None


def run_from_directory(d: Path, name: str | None = None, **changes: Any) -> RunSpec:
    """The run of a directory: its capture, config, truth (``vicon.csv``, ``*.tum``, ...)
    and ``imu.csv``, found by name (missing files are reported by :func:`check_runs`)."""
    spec = RunSpec(
        name=name or d.name,
        capture=_find_capture(d),
        config=_find_config(d),
        truth=_find_first(d, TRUTH_NAMES, "*.tum"),
        imu=_find_first(d, IMU_NAMES),
        source=str(d),
    )
    return dataclasses.replace(spec, **changes) if changes else spec


def _parse_cell(text: str) -> Any:
    """A manifest CSV cell: bool, int, float or the string."""
    s = text.strip()
    if s.lower() in ("true", "yes"):
        return True
    if s.lower() in ("false", "no"):
        return False
    for kind in (int, float):
        try:
            return kind(s)
        except ValueError:
            pass
    return s


def _split_methods(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        parts = [m.strip() for m in value.replace(";", ",").replace("|", ",").split(",")]
    elif isinstance(value, list | tuple):
        parts = [str(m).strip() for m in value]
    else:
        raise ConfigError(f"{where}: methods must be a list or a string, got {value!r}")
    parts = [m for m in parts if m]
    if not parts:
        raise ConfigError(f"{where}: empty methods")
    return tuple(parts)


def _spec_from_record(record: Mapping[str, Any], base: Path, where: str) -> RunSpec:
    """A :class:`RunSpec` from a manifest record (paths relative to ``base``)."""
    rec = {str(k).strip(): v for k, v in record.items() if v is not None and v != ""}
    if "capture" not in rec and "directory" not in rec:
        raise ConfigError(f"{where}: a run needs 'capture' (or 'directory')")

    def path(value: Any) -> Path:
        p = Path(str(value)).expanduser()
        return p if p.is_absolute() else base / p

    directory = rec.pop("directory", None)
    if directory is not None:
        spec = run_from_directory(path(directory), rec.get("name"))
    else:
        capture = rec["capture"]
        captures = capture if isinstance(capture, list) else [capture]
        spec = RunSpec(
            name=str(rec.get("name") or path(captures[0]).parent.name),
            capture=tuple(path(c) for c in captures),
            config=None,
        )
    changes: dict[str, Any] = {"source": where}
    if "name" in rec:
        changes["name"] = str(rec["name"])
    for key in ("config", "truth", "imu"):
        if key in rec:
            changes[key] = path(rec[key])
    if "capture" in rec and directory is not None:
        c = rec["capture"]
        changes["capture"] = tuple(path(x) for x in (c if isinstance(c, list) else [c]))
    if "methods" in rec:
        changes["methods"] = parse_methods(rec["methods"], f"{where}: methods")
    settings: dict[str, Any] = {}
    options: dict[str, Any] = {}
    method_options: dict[str, dict[str, Any]] = {}
    for key, value in rec.items():
        if key in ("name", "capture", "config", "truth", "imu", "methods", "directory"):
            continue
        if key == "options" and isinstance(value, Mapping):  # TOML [run.options]
            for k, v in value.items():
                if isinstance(v, Mapping):
                    method_options.setdefault(str(k), {}).update(v)
                else:
                    options[str(k)] = v
            continue
        if key == "calibration":  # a file, like the run's others
            settings[key] = str(path(value))
        elif key in RUN_KEYS:
            kind = RUN_KEYS[key]
            try:
                settings[key] = kind(value) if kind is not bool else _as_bool(value)
            except (TypeError, ValueError):
                raise ConfigError(f"{where}: {key} = {value!r} is not a {kind.__name__}") from None
        elif "." in key:
            method, _, opt = key.partition(".")
            method_options.setdefault(method, {})[opt] = value
        else:
            options[key] = value
    if "model" in method_options.get("learned", {}):  # a path, like the run's files
        method_options["learned"]["model"] = str(path(method_options["learned"]["model"]))
    changes.update(settings=settings, options=options, method_options=method_options)
    return dataclasses.replace(spec, **changes)


def _as_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("1", "true", "yes"):
        return True
    if isinstance(value, str) and value.strip().lower() in ("0", "false", "no", ""):
        return False
    if isinstance(value, int):
        return bool(value)
    raise ValueError(value)


def read_manifest(path: str | os.PathLike[str]) -> list[RunSpec]:
    """Runs of a CSV or TOML manifest (paths relative to the manifest's directory).

    CSV: a header row with ``name,capture,config,truth,imu`` (or ``directory``) and any
    of :data:`RUN_KEYS`; other columns are estimator options for every frame method
    (``peaks``, ``min_range_m``) or, as ``METHOD.OPTION``, for one method. Empty cells
    are left out; ``methods`` is separated by ``;``.

    TOML: ``[defaults]`` (keys of every run) and ``[[run]]`` tables with the same keys
    and an optional ``[run.options]`` (sub-tables per method).

    Raises
    ------
    ConfigError
        Unreadable or malformed manifest, a run without a capture.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the manifest: {exc.strerror}") from None
    base = p.parent
    records: list[tuple[str, dict[str, Any]]] = []
    if p.suffix.lower() == ".toml":
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from None
        unknown = set(doc) - {"defaults", "run"}
        if unknown:
            raise ConfigError(f"{p}: unknown table(s) {sorted(unknown)}; use [defaults], [[run]]")
        defaults = doc.get("defaults", {})
        runs = doc.get("run", [])
        if not isinstance(runs, list):
            raise ConfigError(f"{p}: 'run' must be an array of tables ([[run]])")
        for k, run in enumerate(runs):
            merged = {**defaults, **run}
            if isinstance(defaults.get("options"), Mapping) and isinstance(
                run.get("options"), Mapping
            ):
                merged["options"] = {**defaults["options"], **run["options"]}
            records.append((f"{p} [[run]] #{k + 1}", merged))
    elif p.suffix.lower() == ".csv":
        lines = [
            (n, ln) for n, ln in enumerate(text.splitlines(), 1) if ln.strip() and ln[0] != "#"
        ]
        if not lines:
            raise ConfigError(f"{p}: empty manifest")
        reader = csv.reader(io.StringIO("\n".join(ln for _, ln in lines)))
        rows = list(reader)
        header = [h.strip() for h in rows[0]]
        for (n, _), row in zip(lines[1:], rows[1:], strict=True):
            if len(row) > len(header):
                raise ConfigError(f"{p}:{n}: {len(row)} cells, the header has {len(header)}")
            rec = {
                h: c.strip() if RUN_KEYS.get(h) is str or h == "directory" else _parse_cell(c)
                for h, c in zip(header, row, strict=False)
                if c.strip()
            }
            records.append((f"{p}:{n}", rec))
    else:
        raise ConfigError(f"{p}: a manifest is a .csv or .toml file")
    if not records:
        raise ConfigError(f"{p}: no runs in the manifest")
    return [_spec_from_record(rec, base, where) for where, rec in records]


def discover_campaign(path: str | os.PathLike[str]) -> list[RunSpec]:
    """The runs of a campaign directory (one sub-directory per run) or manifest.

    Sub-directories whose names start with ``.`` or ``_`` are ignored; a directory
    holding ``campaign.toml`` or ``campaign.csv`` is read through that manifest.

    Raises
    ------
    ConfigError
        No such campaign, no runs, repeated or unusable run names.
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such campaign directory or manifest")
    if p.is_file():
        runs = read_manifest(p)
    else:
        manifest = next(
            (p / n for n in ("campaign.toml", "campaign.csv") if (p / n).is_file()), None
        )
        if manifest is not None:
            runs = read_manifest(manifest)
        else:
            dirs = sorted(d for d in p.iterdir() if d.is_dir() and d.name[0] not in "._")
            runs = [run_from_directory(d) for d in dirs]
    if not runs:
        raise ConfigError(f"{p}: no runs (expected one sub-directory per run, or a manifest)")
    seen: dict[str, str] = {}
    for r in runs:
        bad = not r.name or r.name in (".", "..") or "/" in r.name or os.sep in r.name
        if bad or r.name[0] == "." or r.name in CAMPAIGN_FILES:
            raise ConfigError(f"{r.source}: {r.name!r} cannot name a run's output directory")
        if r.name in seen:
            raise ConfigError(f"{r.source}: run name {r.name!r} repeats ({seen[r.name]})")
        seen[r.name] = r.source
    return runs


# ====================================================================== methods
def _imu_method(spec: RunSpec, config: Any, n_frames: int):
    """The IMU baseline of ``mmphase imu LOG --config CFG --frames N`` (a FrameTruth)."""
    from mmphase.pipeline.run import imu_baseline

    if spec.imu is None:
        raise MmphaseError(f"run {spec.name}: the imu method needs an IMU log")
    return imu_baseline(spec.imu, config, n_frames, spec.settings)


LEARNED_OPTIONS = ("model",)
"""Options of the ``learned`` method (``learned.model = "tuned.npz"`` in a manifest)."""


def _learned_model(spec: RunSpec) -> Path | None:
    model = spec.method_options.get("learned", {}).get("model")
    return Path(str(model)).expanduser() if model is not None else None


def _learned_method(spec: RunSpec, config: Any, n_frames: int) -> list[dict[str, Any]]:
    """The learned baseline of ``mmphase estimate --method learned`` (the shipped model, or
    the run's ``learned.model``) with the run's IMU log when it has one: estimate rows."""
    from mmphase.learned import require_extra

    require_extra()
    from mmphase.pipeline.run import learned_baseline

    with open_run_capture(spec, config) as capture:
        rows, _info = learned_baseline(
            capture, config, spec.imu, model=_learned_model(spec), stop=n_frames
        )
    return rows


RUN_METHODS: dict[str, Callable[[RunSpec, Any, int], Any]] = {
    "imu": _imu_method,
    "learned": _learned_method,
}
"""Methods that take a whole run: ``fn(spec, config, n_frames)`` -> an object with
``frame``, ``time_s`` and ``velocity_mps`` arrays (written as ``mmphase imu`` does), or a
list of estimate-table rows (written as ``mmphase estimate`` does); they need ``needs``
files (below)."""

RUN_METHOD_NEEDS = {"imu": "imu"}
"""The RunSpec attribute a run method needs (the method is left out when it is None)."""

RADAR_RUN_METHODS = ("learned",)
"""Run methods that estimate from the radar (a run may have only these; the alignment
reference is a frame method when there is one)."""


def method_name(method: str) -> str:
    """The output name of a method (``NAME`` of ``NAME=module:factory``)."""
    return method.partition("=")[0] if "=" in method else method


def frame_estimator(config: Any, method: str, options: Mapping[str, Any]) -> Any:
    """The per-frame estimator of a frame method (see the module notes).

    Raises
    ------
    ConfigError
        Unknown method, an option the estimator does not take.
    """
    if "=" in method:
        _, _, target = method.partition("=")
        module, _, attr = target.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"method {method!r}: cannot import {target}: {exc}") from None
        return factory(config, **options)
    from mmphase.velocity import make_estimator

    try:
        return make_estimator(config, method, options)
    except TypeError as exc:
        raise ConfigError(f"method {method}: {exc}") from None


def estimator_options(spec: RunSpec, method: str) -> dict[str, Any]:
    """The estimator options of one method of a run (the run's, then the method's own)."""
    return {**spec.options, **spec.method_options.get(method_name(method), {})}


def frame_options(spec: RunSpec, config: Any, method: str) -> dict[str, Any]:
    """The estimator options of a frame method on a run, as ``mmphase estimate`` gives them:
    the run's options and, for the phase method, its channel calibration (the run's
    ``calibration`` file, else the config's ``compRangeBiasAndRxChanPhase``).

    Raises
    ------
    ConfigError
        An unreadable calibration file, or one without a channel of the config.
    """
    options = estimator_options(spec, method)
    if method != "phase":
        return options
    from mmphase.io.calibration import calibration_options

    motion = str(options.get("motion", "forward"))
    return {**calibration_options(spec.calibration, config, motion), **options}


def vector_motion(spec: RunSpec, method: str) -> bool:
    """True when a frame method of the run fits a velocity vector (``motion`` planar/3d)."""
    if method in RUN_METHODS:
        return False
    return estimator_options(spec, method).get("motion", "forward") != "forward"


def motion_overrides(specs: Sequence[RunSpec], motion: Mapping[str, Any]) -> list[str]:
    """One line per run whose own (manifest) value of a motion option differs from the
    command line's and is kept (see :func:`with_motion_defaults`)."""
    lines = []
    for spec in specs:
        own = estimator_options(spec, "phase")
        for key, value in motion.items():
            given = list(value) if isinstance(value, tuple) else value
            if key in own and own[key] != given:
                lines.append(
                    f"run {spec.name}: its own {key} {own[key]!r} kept over the command line's "
                    f"{given!r}"
                )
    return lines


def with_motion_defaults(
    specs: Sequence[RunSpec], motion: Mapping[str, Any], calibration: Path | None = None
) -> list[RunSpec]:
    """The runs with the command line's motion options (``--motion``, ``--platform``,
    ``--mount``: phase-estimator keyword arguments) and ``--calibration`` as defaults: a
    run's own (manifest) value of a key wins."""
    out = []
    for spec in specs:
        phase = dict(spec.method_options.get("phase", {}))
        for key, value in motion.items():
            value = value.as_tuple() if isinstance(value, Mount) else value
            if key not in spec.options and key not in phase:
                phase[key] = list(value) if isinstance(value, tuple) else value
        settings = dict(spec.settings)
        if calibration is not None and "calibration" not in settings:
            settings["calibration"] = str(calibration)
        method_options = dict(spec.method_options)
        if phase:
            method_options["phase"] = phase
        out.append(dataclasses.replace(spec, settings=settings, method_options=method_options))
    return out


def parse_methods(text: str | Sequence[str], where: str = "--methods") -> tuple[str, ...]:
    """``phase,doppler,imu`` -> a tuple (checked: no repeats, names usable as file stems)."""
    methods = _split_methods(text, where)
    names = [method_name(m) for m in methods]
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: a method repeats ({', '.join(names)})")
    for n in names:
        if not n or "/" in n or n.startswith("."):
            raise ConfigError(f"{where}: {n!r} cannot name an estimate file")
    from mmphase.velocity.names import METHODS

    known = (*METHODS, *RUN_METHODS)
    for m in methods:
        if "=" not in m and m not in known:
            raise ConfigError(
                f"{where}: unknown method {m!r}; choose from {', '.join(known)} "
                "or NAME=module:factory"
            )
    return methods


# ====================================================================== checks
@dataclass
class CheckedRun:
    """A run after :func:`check_runs`: what it will do, or why it cannot.

    Attributes
    ----------
    spec : RunSpec
    methods : tuple of str
        Methods it runs (run methods without their file left out).
    n_frames : int
    problems : list of str
        Errors: the run is recorded as failed with all of them (joined by "; ").
    warnings : list of str
    config : RadarConfig or None
    """

    spec: RunSpec
    methods: tuple[str, ...] = ()
    n_frames: int = 0
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    config: Any = None

    @property
    def ok(self) -> bool:
        return not self.problems


def _headers(spec: RunSpec) -> bool | Literal["auto"]:
    value = str(spec.settings.get("packet_headers", "no")).lower()
    choices: dict[str, bool | Literal["auto"]] = {
        "auto": "auto",
        "yes": True,
        "true": True,
        "no": False,
        "false": False,
    }
    if value not in choices:
        raise ConfigError(f"packet_headers {value!r}: use auto, yes or no")
    return choices[value]


def open_run_capture(spec: RunSpec, config: Any) -> Any:
    """The run's capture (its files read back to back), opened."""
    from mmphase.radar.capture import open_capture

    paths = spec.capture if len(spec.capture) > 1 else spec.capture[0]
    return open_capture(paths, config, packet_headers=_headers(spec))


def load_run_config(spec: RunSpec) -> Any:
    """The run's radar config."""
    from mmphase.radar.load import load_config

    if spec.config is None:
        raise ConfigError(f"run {spec.name}: no radar config")
    return load_config(spec.config, layout=spec.settings.get("layout"))


def check_run(spec: RunSpec, methods: Sequence[str]) -> CheckedRun:
    """Check one run before any work: files, config, capture size, methods and options."""
    from mmphase.truth.motion_capture import detect_format

    out = CheckedRun(spec)
    run_methods = spec.methods or tuple(methods)
    if not spec.capture:
        out.problems.append(f"{spec.source}: no adc_data.bin or *_Raw_0.bin")
    for p in spec.capture:
        if not p.is_file():
            out.problems.append(f"{p}: capture not found")
    if spec.config is None:
        out.problems.append(f"{spec.source}: no config (*.cfg, *.mmwave.json, *.setup.json)")
    elif not spec.config.is_file():
        out.problems.append(f"{spec.config}: config not found")
    for key, choices in SETTING_CHOICES.items():
        value = spec.settings.get(key)
        if value is not None and value not in choices:
            out.problems.append(f"{spec.source}: {key} {value!r}: use {', '.join(choices)}")
    for key in ("time_offset_s", "max_offset_s", "imu_time_offset_s", "max_gap_s", "smooth_s"):
        v = spec.settings.get(key)
        if v is not None and not math.isfinite(v):
            out.problems.append(f"{spec.source}: {key} = {v} is not finite")
    for key in ("max_offset_s", "max_gap_s", "smooth_s"):
        v = spec.settings.get(key)
        if v is not None and not v > 0:
            out.problems.append(f"{spec.source}: {key} must be > 0, got {v}")
    if spec.calibration is not None and not spec.calibration.is_file():
        out.problems.append(f"{spec.calibration}: calibration file not found")
    if spec.truth is not None:
        if not spec.truth.is_file():
            out.problems.append(f"{spec.truth}: truth file not found")
        else:
            try:
                fmt = detect_format(spec.truth)
            except MmphaseError as exc:
                out.problems.append(str(exc))
            else:
                if spec.settings.get("truth_format", "auto") != "auto":
                    fmt = spec.settings["truth_format"]
                vector = {m for m in run_methods if vector_motion(spec, m)}
                planar = truth_motion(spec, fmt, bool(vector)) == "planar"
                if spec.settings.get("truth_motion") == "planar" and fmt != "tum":
                    out.problems.append(
                        f"{spec.truth}: truth_motion planar needs the radar's poses as a TUM "
                        f"trajectory (got {fmt})"
                    )
                if vector and not planar and fmt != "frames":
                    out.warnings.append(
                        f"methods {', '.join(sorted(vector))} fit a velocity vector but the "
                        "truth is the speed along one world axis (wrong on turning runs): "
                        "give the radar's TUM poses and truth_motion = planar"
                    )
    else:
        out.warnings.append("no truth file: estimates only, no metrics")
    kept = []
    for m in run_methods:
        need = RUN_METHOD_NEEDS.get(m)
        if need is not None and getattr(spec, need) is None:
            out.warnings.append(f"no {need} file: method {m} left out")
            continue
        if need is not None and not getattr(spec, need).is_file():
            out.problems.append(f"{getattr(spec, need)}: {need} file not found")
            continue
        kept.append(m)
    out.methods = tuple(kept)
    if "learned" in kept:
        from mmphase.learned import require_extra

        try:
            require_extra()
        except MmphaseError as exc:
            out.problems.append(f"method learned: {exc}")
        unknown = sorted(set(spec.method_options.get("learned", {})) - set(LEARNED_OPTIONS))
        if unknown:
            out.problems.append(f"method learned: unknown option(s) {', '.join(unknown)}")
        model = _learned_model(spec)
        if model is not None and not model.is_file():
            out.problems.append(f"{model}: learned model not found")
    radar = [m for m in kept if m not in RUN_METHODS or m in RADAR_RUN_METHODS]
    if not radar and not out.problems:
        out.problems.append(f"{spec.source}: no radar method among {', '.join(run_methods)}")
    if out.problems:
        return out
    try:
        config = load_run_config(spec)
        out.config = config
        with open_run_capture(spec, config) as capture:
            out.n_frames = len(capture)
            out.warnings.extend(capture.warnings)
        if out.n_frames < 1:
            out.problems.append(f"{spec.capture[0]}: no complete frame")
        for m in kept:
            if m not in RUN_METHODS:
                frame_estimator(config, m, frame_options(spec, config, m))
    except MmphaseError as exc:
        out.problems.append(str(exc))
    return out


def truth_motion(spec: RunSpec, fmt: str, vector: bool) -> str:
    """``planar`` when the run's truth is the radar's own poses (``truth_motion = planar``,
    or a TUM trajectory of a run whose methods fit a velocity vector), else ``forward``."""
    given = spec.settings.get("truth_motion")
    if given is not None:
        return str(given)
    return "planar" if vector and fmt == "tum" else "forward"


def check_runs(specs: Sequence[RunSpec], methods: Sequence[str]) -> list[CheckedRun]:
    """:func:`check_run` of every run."""
    return [check_run(s, methods) for s in specs]


# ====================================================================== fingerprint
def _file_digest(p: Path, whole_below: int = 4 << 20, edge: int = 1 << 20) -> str:
    """SHA-256 of a small file, or of its first and last MiB for a large one."""
    h = hashlib.sha256()
    size = p.stat().st_size
    with open(p, "rb") as fh:
        if size <= whole_below:
            h.update(fh.read())
        else:
            h.update(fh.read(edge))
            fh.seek(size - edge)
            h.update(fh.read(edge))
    return h.hexdigest()


def fingerprint(checked: CheckedRun, settings: Mapping[str, Any]) -> dict[str, Any]:
    """What the run's outputs depend on: every input's (and the learned model's) size, mtime
    and hash, the methods, options and campaign settings, and the mmphase version (compared
    on resume)."""
    files = []
    inputs = checked.spec.inputs()
    if "learned" in checked.methods:  # the model's weights too (a retrained file)
        from mmphase.learned import DEFAULT_MODEL

        inputs.append(_learned_model(checked.spec) or DEFAULT_MODEL)
    for p in inputs:
        st = p.stat()
        files.append(
            {"path": str(p.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns,
             "sha256": _file_digest(p)}
        )  # fmt: skip
    spec = checked.spec
    return {
        "files": files,
        "methods": list(checked.methods),
        "settings": spec.settings,
        "options": spec.options,
        "method_options": spec.method_options,
        "campaign": dict(settings),
        "mmphase": __version__,
    }


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, default=str)


def is_complete(run_dir: Path, expected: Mapping[str, Any]) -> bool:
    """True when ``run_dir/run.json`` says ok, lists outputs that all exist, and was
    made from the same inputs (:func:`fingerprint`)."""
    try:
        record = json.loads((run_dir / RUN_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if record.get("status") != "ok":
        return False
    if _canonical(record.get("inputs")) != _canonical(expected):
        return False
    return all((run_dir / rel).is_file() for rel in record.get("outputs", ()))
