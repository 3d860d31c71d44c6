"""Radar configuration: one frozen dataclass, its derived quantities, and the parsers.

A :class:`RadarConfig` holds what is needed to decode a raw capture and to turn phase
into velocity: the chirp profile, the chirp-to-TX mapping of one loop, the frame, and the
LVDS layout. Everything is in SI units (Hz, s, Hz/s); the parsers convert from the units
of the files (GHz, us, MHz/us, ksps, ms).

Three file kinds are read, told apart by their content (not only their name):

- a mmWave SDK CLI ``.cfg`` (``channelCfg``, ``adcCfg``, ``profileCfg``, ...);
- a mmWave Studio ``*.mmwave.json`` (``mmWaveDevices[0].rfConfig``);
- a mmWave Studio ``*.setup.json`` (``configUsed`` points at the mmwave.json).

Examples
--------
>>> cfg = parse_sdk_cfg('''
... channelCfg 15 5 0
... adcCfg 2 1
... profileCfg 0 77 10 6 50 0 0 21.002 1 128 4000 0 0 30
... chirpCfg 0 0 0 0 0 0 0 1
... chirpCfg 1 1 0 0 0 0 0 4
... frameCfg 0 1 255 4 100 1 0
... ''')
>>> cfg.tx_order, cfg.n_rx, cfg.frame_bytes
((0, 2), 4, 1044480)
>>> round(cfg.chirp_repeat_s * 1e6, 3)
120.0
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import numpy as np

from mmphase.errors import ConfigError

SPEED_OF_LIGHT_MPS = 299_792_458.0
"""Speed of light in vacuum, m/s."""

WALKING_SPEED_MPS = 1.4
"""Typical walking speed, m/s; below it a max unambiguous velocity is worth a warning."""

# Positions of the AWR1843BOOST antennas in units of half a wavelength:
# (azimuth x, elevation z). TX1 is raised by lambda/2 and shifted by lambda.
AWR1843BOOST_TX_POSITIONS = ((0.0, 0.0), (2.0, 1.0), (4.0, 0.0))
AWR1843BOOST_RX_POSITIONS = ((0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0))

MAX_TX = 3
MAX_RX = 4

AWR1843_LIMITS: dict[str, Any] = {
    "start_freq_hz": (76e9, 81e9),  # the RF band
    "slope_hz_per_s": 100e12,  # 100 MHz/us
    "num_samples": 1024,  # ADC samples per chirp (the ADC buffer)
    "sample_rate_hz_complex": 12.5e6,  # complex 1x sampling, 12.5 Msps
    "sample_rate_hz_real": 25e6,  # real sampling, 25 Msps
    "chirp_index": 511,  # chirpCfg indices 0..511
    "loops_per_frame": 255,  # frameCfg numLoops 1..255
    "num_frames": 65535,  # frameCfg numFrames 0..65535 (0 = endless)
    "frame_period_s": (1 << 28) * 5e-9,  # 28-bit count of 5 ns: 1342.177 ms
    "ramp_end_time_s": 500e-6,
    "idle_time_s": 5.24e-3,
}
"""What the AWR1843 accepts (mmwavelink ranges); see :meth:`RadarConfig.check_device_limits`."""
ADC_BITS_BY_CODE = {0: 12, 1: 14, 2: 16}


class LaneLayout(enum.Enum):
    """How the DCA1000 lays out the LVDS lanes in the byte stream."""

    TWO_LANE = "2lane"
    """xWR16xx / xWR18xx / xWR68xx: per RX block, groups ``[A0 A1 B0 B1]``."""

    FOUR_LANE = "4lane"
    """xWR12xx / xWR14xx: lane = RX, samples interleaved across RX."""

    @classmethod
    def parse(cls, value: str | LaneLayout) -> LaneLayout:
        """Accept a layout, its value (``2lane``/``4lane``) or a device name."""
        if isinstance(value, LaneLayout):
            return value
        text = str(value).strip().lower()
        for member in cls:
            if text == member.value:
                return member
        digits = "".join(ch for ch in text if ch.isdigit())
        family = digits[:2]
        if family in {"12", "14"}:
            return cls.FOUR_LANE
        if family in {"16", "18", "68", "64"}:
            return cls.TWO_LANE
        raise ConfigError(
            f"unknown LVDS layout or device {value!r}: use 2lane (xWR16/18/68xx) "
            "or 4lane (xWR12/14xx)"
        )


def _bits(mask: int, limit: int) -> tuple[int, ...]:
    return tuple(i for i in range(limit) if mask >> i & 1)


@dataclass(frozen=True)
class RadarConfig:
    """Waveform and capture layout of a TDM-MIMO FMCW radar, in SI units.

    Parameters
    ----------
    start_freq_hz : float
        Chirp start frequency, Hz (77e9 for 77 GHz).
    idle_time_s, adc_start_time_s, ramp_end_time_s : float
        Idle time before the ramp, ADC start after ramp start, ramp length; s.
    slope_hz_per_s : float
        Frequency slope, Hz/s (MHz/us x 1e12).
    num_samples : int
        ADC samples per chirp.
    sample_rate_hz : float
        ADC sample rate, samples/s (ksps x 1e3).
    rx_mask : int
        Enabled receivers, bit i = RX i.
    chirp_tx_masks : tuple of int
        TX enable mask of each chirp of one loop, in transmit order
        (``frameCfg chirpStart..chirpEnd``). One TX per chirp (TDM).
    loops_per_frame : int
        Loops of the chirp sequence in a frame.
    num_frames : int
        Frames configured; 0 means endless.
    frame_period_s : float
        Frame periodicity, s.
    adc_bits : int
        12, 14 or 16; 12- and 14-bit samples are sign-extended to int16.
    is_complex : bool
        Complex (I/Q) samples; False for real-only output.
    iq_swap : bool
        True when Q comes first in each pair (SDK ``SampleSwap = 1``,
        Studio ``iqSwapSel = 1``).
    layout : LaneLayout
        2-lane non-interleaved (xWR16/18/68xx) or 4-lane interleaved (xWR12/14xx).
    rx_gain_db : float
        RX gain, dB (informational).
    source : str
        Where the configuration came from (a path), for messages; not compared.
    notes : tuple of str
        Warnings found while parsing (a default taken for a missing command); reported
        by :meth:`warnings`; not compared.
    """

    start_freq_hz: float
    idle_time_s: float
    adc_start_time_s: float
    ramp_end_time_s: float
    slope_hz_per_s: float
    num_samples: int
    sample_rate_hz: float
    rx_mask: int
    chirp_tx_masks: tuple[int, ...]
    loops_per_frame: int
    num_frames: int = 0
    frame_period_s: float = 0.1
    adc_bits: int = 16
    is_complex: bool = True
    iq_swap: bool = False
    layout: LaneLayout = LaneLayout.TWO_LANE
    rx_gain_db: float = 30.0
    source: str = field(default="<memory>", compare=False)
    notes: tuple[str, ...] = field(default=(), compare=False, repr=False)
    rx_channel_comp: tuple[complex, ...] | None = field(default=None, compare=False)
    range_bias_m: float = field(default=0.0, compare=False)

    def __post_init__(self) -> None:
        where = f"{self.source}: "

        def fail(name: str, message: str) -> None:
            exc = ConfigError(f"{where}{message}")
            exc.field = name  # type: ignore[attr-defined]  # for the line of a file
            raise exc

        positives = {
            "start_freq_hz": ("start frequency", self.start_freq_hz),
            "ramp_end_time_s": ("ramp end time", self.ramp_end_time_s),
            "slope_hz_per_s": ("slope", self.slope_hz_per_s),
            "sample_rate_hz": ("sample rate", self.sample_rate_hz),
            "frame_period_s": ("frame period", self.frame_period_s),
        }
        for key, (name, value) in positives.items():
            if not (math.isfinite(value) and value > 0):
                fail(key, f"{name} must be positive, got {value}")
        for key, (name, value) in {
            "idle_time_s": ("idle time", self.idle_time_s),
            "adc_start_time_s": ("ADC start", self.adc_start_time_s),
        }.items():
            if not (math.isfinite(value) and value >= 0):
                fail(key, f"{name} must be >= 0, got {value}")
        if self.num_samples < 1:
            fail("num_samples", f"number of ADC samples must be >= 1, got {self.num_samples}")
        if self.is_complex and self.layout is LaneLayout.TWO_LANE and self.num_samples % 2:
            fail(
                "num_samples",
                "the 2-lane complex layout needs an even number of samples, "
                f"got {self.num_samples}",
            )
        if not 0 < self.rx_mask < 1 << MAX_RX:
            fail("rx_mask", f"RX mask {self.rx_mask:#x} enables no receiver of 4")
        if self.loops_per_frame < 1:
            fail("loops_per_frame", f"loops per frame must be >= 1, got {self.loops_per_frame}")
        if self.num_frames < 0:
            fail("num_frames", f"number of frames must be >= 0, got {self.num_frames}")
        if self.adc_bits not in (12, 14, 16):
            fail("adc_bits", f"ADC bits must be 12, 14 or 16, got {self.adc_bits}")
        if not self.chirp_tx_masks:
            fail("chirp_tx_masks", "a loop needs at least one chirp")
        seen: set[int] = set()
        for k, mask in enumerate(self.chirp_tx_masks):
            txs = _bits(mask, MAX_TX)
            if mask >> MAX_TX or len(txs) != 1:
                fail(
                    "chirp_tx_masks",
                    f"chirp {k} of the loop transmits on TX mask {mask:#x}; "
                    "only one of TX0-TX2 per chirp (TDM-MIMO) is supported",
                )
            if txs[0] in seen:
                fail(
                    "chirp_tx_masks",
                    f"TX{txs[0]} transmits twice in one loop (chirp {k}); "
                    "each TX must appear once per loop",
                )
            seen.add(txs[0])
        if not isinstance(self.layout, LaneLayout):
            object.__setattr__(self, "layout", LaneLayout.parse(self.layout))

    # ------------------------------------------------------------------ layout
    @property
    def chirps_per_loop(self) -> int:
        """Chirps (TX slots) in one loop."""
        return len(self.chirp_tx_masks)

    @property
    def tx_order(self) -> tuple[int, ...]:
        """Physical TX index of each chirp slot of a loop, in transmit order."""
        return tuple(_bits(mask, MAX_TX)[0] for mask in self.chirp_tx_masks)

    @property
    def tx_indices(self) -> tuple[int, ...]:
        """Physical TX antennas used, ascending (the ``tx`` axis of a frame cube)."""
        return tuple(sorted(self.tx_order))

    @property
    def tx_slots(self) -> tuple[int, ...]:
        """Slot of each TX of :attr:`tx_indices` within the loop (time offset / Tc)."""
        order = self.tx_order
        return tuple(order.index(tx) for tx in self.tx_indices)

    @property
    def n_tx(self) -> int:
        """Number of TX antennas used."""
        return len(self.chirp_tx_masks)

    @property
    def rx_indices(self) -> tuple[int, ...]:
        """Enabled RX antennas, ascending."""
        return _bits(self.rx_mask, MAX_RX)

    @property
    def n_rx(self) -> int:
        """Number of enabled receivers."""
        return len(self.rx_indices)

    @property
    def tx_mask(self) -> int:
        """Union of the TX masks of the loop's chirps."""
        mask = 0
        for m in self.chirp_tx_masks:
            mask |= m
        return mask

    @property
    def values_per_sample(self) -> int:
        """int16 values per ADC sample: 2 for complex, 1 for real."""
        return 2 if self.is_complex else 1

    @property
    def chirp_values(self) -> int:
        """int16 values of one chirp, all enabled RX."""
        return self.n_rx * self.num_samples * self.values_per_sample

    @property
    def frame_values(self) -> int:
        """int16 values of one frame."""
        return self.loops_per_frame * self.chirps_per_loop * self.chirp_values

    @property
    def frame_bytes(self) -> int:
        """Bytes of one frame in a headerless capture."""
        return 2 * self.frame_values

    @property
    def cube_shape(self) -> tuple[int, int, int, int]:
        """Shape of a decoded frame: ``(loop, tx, rx, sample)``."""
        return (self.loops_per_frame, self.n_tx, self.n_rx, self.num_samples)

    # ------------------------------------------------------------------ timing
    @property
    def chirp_period_s(self) -> float:
        """Chirp period Tc = idle + ramp end, s (chirp start to chirp start)."""
        return self.idle_time_s + self.ramp_end_time_s

    @property
    def chirp_repeat_s(self) -> float:
        """Same-TX repeat period Tr = chirps per loop x Tc, s (the slow-time step)."""
        return self.chirps_per_loop * self.chirp_period_s

    @property
    def active_frame_time_s(self) -> float:
        """Time the chirps of one frame take, s."""
        return self.loops_per_frame * self.chirp_repeat_s

    @property
    def adc_window_s(self) -> float:
        """Length of the ADC sampling window, s."""
        return self.num_samples / self.sample_rate_hz

    @property
    def frame_rate_hz(self) -> float:
        """Frames per second."""
        return 1.0 / self.frame_period_s

    # ------------------------------------------------------------------ physics
    @property
    def center_freq_hz(self) -> float:
        """Carrier at the centre of the ADC window, Hz."""
        return self.start_freq_hz + self.slope_hz_per_s * (
            self.adc_start_time_s + self.adc_window_s / 2
        )

    @property
    def wavelength_m(self) -> float:
        """Wavelength at the centre of the ADC window, m."""
        return SPEED_OF_LIGHT_MPS / self.center_freq_hz

    @property
    def bandwidth_hz(self) -> float:
        """Sampled bandwidth B = slope x N / fs, Hz."""
        return self.slope_hz_per_s * self.adc_window_s

    @property
    def range_resolution_m(self) -> float:
        """Range resolution c / (2B), m (also the bin spacing of an N-point range FFT)."""
        return SPEED_OF_LIGHT_MPS / (2 * self.bandwidth_hz)

    @property
    def max_range_m(self) -> float:
        """Largest range the IF bandwidth covers, m (half of it for real sampling)."""
        full = self.sample_rate_hz * SPEED_OF_LIGHT_MPS / (2 * self.slope_hz_per_s)
        return full if self.is_complex else full / 2

    @property
    def n_range_bins(self) -> int:
        """Range bins of an N-point range FFT that map to positive ranges."""
        return self.num_samples if self.is_complex else self.num_samples // 2

    @property
    def velocity_resolution_mps(self) -> float:
        """Doppler-FFT velocity resolution lambda / (2 loops Tr), m/s."""
        return self.wavelength_m / (2 * self.loops_per_frame * self.chirp_repeat_s)

    @property
    def max_velocity_mps(self) -> float:
        """Largest unambiguous radial speed lambda / (4 Tr), m/s."""
        return self.wavelength_m / (4 * self.chirp_repeat_s)

    @property
    def virtual_positions(self) -> np.ndarray:
        """AWR1843BOOST virtual-array positions, shape ``(tx, rx, 2)``.

        Columns are (azimuth x, elevation z) in units of half the wavelength, for the
        TX of :attr:`tx_indices` and the RX of :attr:`rx_indices`.
        """
        tx = np.asarray(AWR1843BOOST_TX_POSITIONS)[list(self.tx_indices)]
        rx = np.asarray(AWR1843BOOST_RX_POSITIONS)[list(self.rx_indices)]
        return tx[:, None, :] + rx[None, :, :]

    @property
    def channel_compensation(self) -> np.ndarray | None:
        """Per-virtual-channel complex compensation of TI's ``compRangeBiasAndRxChanPhase``.

        Shape ``(n_tx * n_rx,)`` in :attr:`tx_indices` times :attr:`rx_indices` order (the
        order of the estimator's channel vectors): multiply a channel's value by it.
        None when the configuration carries none. The ``.cfg`` lists ``x[tx][rx]`` for
        the physical TX 0, 1, 2 and RX 0..3.
        """
        if self.rx_channel_comp is None:
            return None
        comp = np.asarray(self.rx_channel_comp, dtype=np.complex128)
        rows = comp.size // MAX_RX
        if any(t >= rows for t in self.tx_indices):
            return None
        grid = comp.reshape(rows, MAX_RX)
        return grid[np.ix_(list(self.tx_indices), list(self.rx_indices))].reshape(-1)

    # ------------------------------------------------------------------ checks
    def check_device_limits(self) -> None:
        """Refuse settings the AWR1843 cannot run (:data:`AWR1843_LIMITS`).

        Called by the file parsers (:func:`load_config`), so that a config asking for
        1e12 samples or 1e9 loops is refused before anything is allocated.

        Raises
        ------
        ConfigError
            Naming the setting, its value and the device limit.
        """
        lim = AWR1843_LIMITS
        where = f"{self.source}: "

        def fail(name: str, message: str) -> None:
            exc = ConfigError(f"{where}{message} (AWR1843 limit)")
            exc.field = name  # type: ignore[attr-defined]
            raise exc

        f0 = self.start_freq_hz
        if not lim["start_freq_hz"][0] <= f0 < lim["start_freq_hz"][1]:
            fail("start_freq_hz", f"start frequency {f0 / 1e9:g} GHz is outside 76-81 GHz")
        # a chirp that ends above 81 GHz is a warning (see warnings()), as before
        if self.slope_hz_per_s > lim["slope_hz_per_s"]:
            fail(
                "slope_hz_per_s",
                f"slope {self.slope_hz_per_s / 1e12:g} MHz/us is above 100 MHz/us",
            )
        if self.num_samples > lim["num_samples"]:
            fail(
                "num_samples",
                f"{self.num_samples} ADC samples per chirp; at most {lim['num_samples']}",
            )
        max_rate = lim["sample_rate_hz_complex" if self.is_complex else "sample_rate_hz_real"]
        if self.sample_rate_hz > max_rate:
            fail(
                "sample_rate_hz",
                f"sample rate {self.sample_rate_hz / 1e3:g} ksps is above {max_rate / 1e3:g} "
                f"ksps ({'complex' if self.is_complex else 'real'} sampling)",
            )
        if self.loops_per_frame > lim["loops_per_frame"]:
            fail(
                "loops_per_frame",
                f"{self.loops_per_frame} loops per frame; at most {lim['loops_per_frame']}",
            )
        if self.num_frames > lim["num_frames"]:
            fail(
                "num_frames",
                f"{self.num_frames} frames; at most {lim['num_frames']} (0 = endless)",
            )
        if self.frame_period_s > lim["frame_period_s"]:
            fail(
                "frame_period_s",
                f"frame period {self.frame_period_s * 1e3:g} ms is above "
                f"{lim['frame_period_s'] * 1e3:.3f} ms",
            )
        if self.ramp_end_time_s > lim["ramp_end_time_s"]:
            fail(
                "ramp_end_time_s",
                f"ramp end time {self.ramp_end_time_s * 1e6:g} us is above "
                f"{lim['ramp_end_time_s'] * 1e6:g} us",
            )
        if self.idle_time_s > lim["idle_time_s"]:
            fail(
                "idle_time_s",
                f"idle time {self.idle_time_s * 1e6:g} us is above {lim['idle_time_s'] * 1e6:g} us",
            )

    def warnings(self) -> list[str]:
        """Configurations that work against the phase method, in plain words."""
        found = list(self.notes)
        if self.max_velocity_mps < WALKING_SPEED_MPS:
            found.append(
                f"max unambiguous velocity {self.max_velocity_mps:.2f} m/s is below a "
                f"walking speed ({WALKING_SPEED_MPS} m/s): faster motion aliases; use "
                "fewer TX or shorter chirps"
            )
        if self.active_frame_time_s > self.frame_period_s:
            found.append(
                f"frame period {self.frame_period_s * 1e3:.3f} ms is shorter than the "
                f"active chirp time {self.active_frame_time_s * 1e3:.3f} ms"
            )
        adc_end = self.adc_start_time_s + self.adc_window_s
        if adc_end > self.ramp_end_time_s:
            found.append(
                f"ADC window ends at {adc_end * 1e6:.2f} us, after the ramp end "
                f"({self.ramp_end_time_s * 1e6:.2f} us)"
            )
        stop_freq = self.start_freq_hz + self.slope_hz_per_s * self.ramp_end_time_s
        if self.start_freq_hz < 76e9 or stop_freq > 81e9:
            found.append(
                f"chirp spans {self.start_freq_hz / 1e9:.3f}-{stop_freq / 1e9:.3f} GHz, "
                "outside the 76-81 GHz band of the AWR1843"
            )
        if self.loops_per_frame < 16:
            found.append(
                f"only {self.loops_per_frame} loops per frame: the slow-time phase fit "
                "has few points"
            )
        return found

    def summary(self) -> dict[str, Any]:
        """Derived quantities as a JSON-ready mapping (SI units in the key names)."""
        return {
            "wavelength_m": self.wavelength_m,
            "center_freq_hz": self.center_freq_hz,
            "bandwidth_hz": self.bandwidth_hz,
            "range_resolution_m": self.range_resolution_m,
            "max_range_m": self.max_range_m,
            "velocity_resolution_mps": self.velocity_resolution_mps,
            "max_velocity_mps": self.max_velocity_mps,
            "chirp_period_s": self.chirp_period_s,
            "chirp_repeat_s": self.chirp_repeat_s,
            "active_frame_time_s": self.active_frame_time_s,
            "frame_period_s": self.frame_period_s,
            "frame_bytes": self.frame_bytes,
            "num_frames": self.num_frames,
            "num_samples": self.num_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "slope_hz_per_s": self.slope_hz_per_s,
            "loops_per_frame": self.loops_per_frame,
            "tx_order": list(self.tx_order),
            "rx_indices": list(self.rx_indices),
            "n_virtual": self.n_tx * self.n_rx,
            "adc_bits": self.adc_bits,
            "is_complex": self.is_complex,
            "iq_order": "QI" if self.iq_swap else "IQ",
            "layout": self.layout.value,
            "warnings": self.warnings(),
        }

    def replace(self, **changes: Any) -> RadarConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def example_config(**changes: Any) -> RadarConfig:
    """The waveform of the real AWR1843 capture in ``../shared/data``, with changes.

    2 TX (TX0 then TX2) x 4 RX, 128 complex samples at 4 Msps, 21.002 MHz/us from
    77 GHz, Tc = 60 us, 255 loops, 100 ms frames: a valid starting point for tests and
    examples.

    Examples
    --------
    >>> example_config(loops_per_frame=64).frame_bytes
    262144
    """
    fields: dict[str, Any] = {
        "start_freq_hz": 77e9,
        "idle_time_s": 10e-6,
        "adc_start_time_s": 6e-6,
        "ramp_end_time_s": 50e-6,
        "slope_hz_per_s": 21.002e12,
        "num_samples": 128,
        "sample_rate_hz": 4e6,
        "rx_mask": 0b1111,
        "chirp_tx_masks": (1, 4),
        "loops_per_frame": 255,
        "frame_period_s": 0.1,
        "source": "example_config",
    }
    fields.update(changes)
    return RadarConfig(**fields)


# ====================================================================== SDK .cfg
_TOKEN = re.compile(r""""([^"]*)"|'([^']*)'|(\S+)""")


def _sdk_number(token: str, line_no: int, command: str, source: str) -> float:
    try:
        value = float(int(token, 0)) if token.lower().startswith(("0x", "0b")) else float(token)
    except (ValueError, OverflowError):
        value = math.nan
    if not math.isfinite(value):
        raise ConfigError(f"{source}:{line_no}: {command}: {token!r} is not a number")
    return value


def parse_sdk_cfg(
    text: str, source: str = "<string>", layout: str | LaneLayout = LaneLayout.TWO_LANE
) -> RadarConfig:
    """Parse the text of a mmWave SDK CLI configuration (``.cfg``).

    Parameters
    ----------
    text : str
        File content; one command a line, ``%`` starts a comment.
    source : str
        Name for messages (the path).
    layout : str or LaneLayout
        LVDS layout; the SDK file does not say, the default is the xWR18xx 2-lane one.

    Returns
    -------
    RadarConfig

    Raises
    ------
    ConfigError
        On a malformed number (with its line), a missing command, or a frame that refers to
        undefined chirps.
    """
    # command -> list of (line number, numbers)
    want = {
        "channelCfg": 3,
        "adcCfg": 2,
        "adcbufCfg": 5,
        "profileCfg": 14,
        "chirpCfg": 8,
        "frameCfg": 7,
        "lvdsStreamCfg": 4,
        "compRangeBiasAndRxChanPhase": 1 + 2 * MAX_RX,
    }
    found: dict[str, list[tuple[int, list[float]]]] = {k: [] for k in want}
    for line_no, raw_line in enumerate(text.splitlines(), start=1):
        line = raw_line.split("%", 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        command = tokens[0]
        if command not in want:
            continue
        if '"' in line or "'" in line:
            tokens = [a or b or c for a, b, c in _TOKEN.findall(line)]  # linear, not shlex
        args = tokens[1:]
        if len(args) < want[command]:
            raise ConfigError(
                f"{source}:{line_no}: {command} needs {want[command]} values, got {len(args)}"
            )
        numbers = [_sdk_number(tok, line_no, command, source) for tok in args]
        found[command].append((line_no, numbers))

    for required in ("channelCfg", "profileCfg", "chirpCfg", "frameCfg"):
        if not found[required]:
            raise ConfigError(f"{source}: no {required} command")
    notes = [
        f"{source}: no {command}; assuming {default}"
        for command, default in (
            ("adcCfg", "16-bit complex samples (adcCfg 2 1)"),
            ("adcbufCfg", "complex, I first (adcbufCfg -1 0 0 1 1)"),
            ("lvdsStreamCfg", "headerless raw ADC data (lvdsStreamCfg -1 0 1 0)"),
        )
        if not found[command]
    ]
    profile_lines: dict[int, int] = {}
    for line_no, vals in found["profileCfg"]:
        pid = int(vals[0])
        if pid in profile_lines:
            raise ConfigError(
                f"{source}:{line_no}: profileCfg {pid} is defined again (first on line "
                f"{profile_lines[pid]}); remove one"
            )
        profile_lines[pid] = line_no
    chirp_max = AWR1843_LIMITS["chirp_index"]
    chirp_ranges: list[tuple[int, int, int]] = []
    for line_no, vals in found["chirpCfg"]:
        c0, c1 = int(vals[0]), int(vals[1])
        if not 0 <= c0 <= c1 <= chirp_max:
            raise ConfigError(
                f"{source}:{line_no}: chirpCfg chirps {c0}..{c1}: need 0 <= start <= end "
                f"<= {chirp_max} (AWR1843 limit)"
            )
        for other_line, o0, o1 in chirp_ranges:
            if c0 <= o1 and o0 <= c1:
                raise ConfigError(
                    f"{source}:{line_no}: chirpCfg {c0}..{c1} overlaps chirpCfg {o0}..{o1} "
                    f"on line {other_line}; define each chirp once"
                )
        chirp_ranges.append((line_no, c0, c1))

    def last(command: str) -> tuple[int, list[float]] | None:
        return found[command][-1] if found[command] else None

    _, chan = last("channelCfg")  # type: ignore[misc]
    rx_mask = int(chan[0])
    comp_fields = _channel_comp(last("compRangeBiasAndRxChanPhase"), source)
    channel_tx_mask = int(chan[1])

    adc_bits, is_complex = 16, True
    if (adc := last("adcCfg")) is not None:
        line_no, vals = adc
        code, fmt = int(vals[0]), int(vals[1])
        if code not in ADC_BITS_BY_CODE:
            raise ConfigError(f"{source}:{line_no}: adcCfg bits code {code} is not 0, 1 or 2")
        if fmt not in (0, 1, 2):
            raise ConfigError(f"{source}:{line_no}: adcCfg output format {fmt} is not 0, 1 or 2")
        adc_bits, is_complex = ADC_BITS_BY_CODE[code], fmt != 0

    iq_swap = False
    if (buf := last("adcbufCfg")) is not None:
        line_no, vals = buf
        buf_complex = int(vals[1]) == 0
        if adc is not None and buf_complex != is_complex:
            raise ConfigError(
                f"{source}:{line_no}: adcbufCfg says {'complex' if buf_complex else 'real'} "
                f"but adcCfg says {'complex' if is_complex else 'real'}"
            )
        is_complex = buf_complex
        iq_swap = int(vals[2]) == 1

    if (lvds := last("lvdsStreamCfg")) is not None:
        line_no, vals = lvds
        if int(vals[1]) != 0:
            raise ConfigError(
                f"{source}:{line_no}: lvdsStreamCfg enables the HSI header; only headerless "
                "raw ADC captures (lvdsStreamCfg -1 0 1 0) are supported"
            )

    frame_line, frame = last("frameCfg")  # type: ignore[misc]
    chirp_start, chirp_end = int(frame[0]), int(frame[1])
    if chirp_end < chirp_start:
        raise ConfigError(
            f"{source}:{frame_line}: frameCfg chirp end {chirp_end} < chirp start {chirp_start}"
        )
    if not 0 <= chirp_start <= chirp_end <= chirp_max:
        raise ConfigError(
            f"{source}:{frame_line}: frameCfg chirps {chirp_start}..{chirp_end}: at most "
            f"{chirp_max} (AWR1843 limit)"
        )
    chirp_masks: list[int] = []
    profile_ids: set[int] = set()
    for index in range(chirp_start, chirp_end + 1):
        match = None
        for line_no, vals in found["chirpCfg"]:
            if int(vals[0]) <= index <= int(vals[1]):
                match = (line_no, vals)
        if match is None:
            raise ConfigError(
                f"{source}:{frame_line}: frameCfg uses chirp {index} but no chirpCfg defines it"
            )
        line_no, vals = match
        profile_ids.add(int(vals[2]))
        if any(vals[3:7]):
            raise ConfigError(
                f"{source}:{line_no}: chirpCfg with frequency/slope/time variations is not "
                "supported"
            )
        mask = int(vals[7])
        if mask & ~channel_tx_mask:
            raise ConfigError(
                f"{source}:{line_no}: chirp {index} TX mask {mask:#x} uses a TX not enabled "
                f"by channelCfg ({channel_tx_mask:#x})"
            )
        chirp_masks.append(mask)
    if len(profile_ids) != 1:
        raise ConfigError(f"{source}: the frame mixes chirp profiles {sorted(profile_ids)}")
    profile_id = profile_ids.pop()
    profiles = [(ln, v) for ln, v in found["profileCfg"] if int(v[0]) == profile_id]
    if not profiles:
        raise ConfigError(f"{source}: no profileCfg with id {profile_id}")
    prof_line, prof = profiles[-1]
    chan_line = found["channelCfg"][-1][0]
    frame_fields = ("loops_per_frame", "num_frames", "frame_period_s", "chirp_tx_masks")
    lines = {name: frame_line for name in frame_fields}
    lines["rx_mask"] = chan_line
    if adc is not None:
        lines["adc_bits"] = adc[0]
    return _build(
        source,
        prof_line,
        lines=lines,
        notes=tuple(notes),
        start_freq_hz=prof[1] * 1e9,
        idle_time_s=prof[2] * 1e-6,
        adc_start_time_s=prof[3] * 1e-6,
        ramp_end_time_s=prof[4] * 1e-6,
        slope_hz_per_s=prof[7] * 1e12,
        num_samples=_as_int(prof[9], source, prof_line, "numAdcSamples"),
        sample_rate_hz=prof[10] * 1e3,
        rx_gain_db=prof[13],
        rx_mask=rx_mask,
        chirp_tx_masks=tuple(chirp_masks),
        loops_per_frame=_as_int(frame[2], source, frame_line, "numLoops"),
        num_frames=_as_int(frame[3], source, frame_line, "numFrames"),
        frame_period_s=frame[4] * 1e-3,
        adc_bits=adc_bits,
        is_complex=is_complex,
        iq_swap=iq_swap,
        layout=LaneLayout.parse(layout),
        **comp_fields,
    )


def _channel_comp(entry: tuple[int, list[float]] | None, source: str) -> dict[str, Any]:
    """``rx_channel_comp`` and ``range_bias_m`` of a ``compRangeBiasAndRxChanPhase`` line
    (``rangeBias`` then real, imaginary pairs for ``x[tx][rx]``), {} when absent."""
    if entry is None:
        return {}
    line_no, values = entry
    pairs = values[1:]
    if len(pairs) % (2 * MAX_RX) or not all(math.isfinite(v) for v in values):
        raise ConfigError(
            f"{source}:{line_no}: compRangeBiasAndRxChanPhase needs the range bias and "
            f"finite real/imaginary pairs for {MAX_RX} RX per TX, got {len(values)} values"
        )
    comp = tuple(complex(re, im) for re, im in zip(pairs[0::2], pairs[1::2], strict=True))
    if any(c == 0 for c in comp):
        raise ConfigError(f"{source}:{line_no}: compRangeBiasAndRxChanPhase has a zero factor")
    return {"rx_channel_comp": comp, "range_bias_m": float(values[0])}


def _as_int(value: float, source: str, line_no: int | None, name: str) -> int:
    if value != int(value):
        where = f"{source}:{line_no}" if line_no is not None else source
        raise ConfigError(f"{where}: {name} must be an integer, got {value}")
    return int(value)


def _build(
    source: str, line_no: int | None, lines: Mapping[str, int] | None = None, **fields: Any
) -> RadarConfig:
    """A RadarConfig within the AWR1843's limits; errors cite the line of the setting
    (``lines`` maps field names to line numbers, ``line_no`` is the default)."""
    try:
        config = RadarConfig(source=source, **fields)
        config.check_device_limits()
        return config
    except ConfigError as exc:
        message = str(exc)
        line = (lines or {}).get(getattr(exc, "field", ""), line_no)
        if line is not None and message.startswith(f"{source}: "):
            message = f"{source}:{line}: " + message[len(source) + 2 :]
        raise ConfigError(message) from None


# ====================================================================== Studio JSON
def _json_int(value: Any, where: str) -> int:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int):
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, str):
        try:
            return int(value.strip(), 0)
        except ValueError:
            pass
    raise ConfigError(f"{where}: {value!r} is not an integer or hex string")


def _json_float(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{where}: {value!r} is not a number")
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(int(value, 0)) if value.strip().lower().startswith("0x") else float(value)
        except ValueError:
            pass
    raise ConfigError(f"{where}: {value!r} is not a number")


def _get(obj: Any, path: str, source: str) -> Any:
    node = obj
    walked = []
    for key in path.split("."):
        walked.append(key)
        if isinstance(node, list):
            try:
                node = node[int(key)]
            except (ValueError, IndexError):
                raise ConfigError(f"{source}: missing {'.'.join(walked)}") from None
        elif isinstance(node, Mapping) and key in node:
            node = node[key]
        else:
            raise ConfigError(f"{source}: missing {'.'.join(walked)}")
    return node


def parse_mmwave_json(obj: Mapping[str, Any], source: str = "<json>") -> RadarConfig:
    """Parse a mmWave Studio ``*.mmwave.json`` document (already loaded).

    Masks and codes may be hex strings (``"0x7"``) or integers. The LVDS layout comes
    from the number of enabled lanes (2 -> 2-lane, 4 -> 4-lane) and ``chInterleave``.
    """
    device = _get(obj, "mmWaveDevices.0", source)
    rf = _get(device, "rfConfig", source)
    g = lambda path: _get(rf, path, source)  # noqa: E731
    rx_mask = _json_int(g("rlChanCfg_t.rxChannelEn"), f"{source}: rxChannelEn")
    tx_mask = _json_int(g("rlChanCfg_t.txChannelEn"), f"{source}: txChannelEn")
    bits_code = _json_int(g("rlAdcOutCfg_t.fmt.b2AdcBits"), f"{source}: b2AdcBits")
    out_fmt = _json_int(g("rlAdcOutCfg_t.fmt.b2AdcOutFmt"), f"{source}: b2AdcOutFmt")
    if bits_code not in ADC_BITS_BY_CODE:
        raise ConfigError(f"{source}: b2AdcBits {bits_code} is not 0, 1 or 2")
    if out_fmt not in (0, 1, 2):
        raise ConfigError(f"{source}: b2AdcOutFmt {out_fmt} is not 0, 1 or 2")

    frame = g("rlFrameCfg_t")
    fi = lambda key: _json_int(_get(frame, key, source), f"{source}: rlFrameCfg_t.{key}")  # noqa: E731
    chirp_start, chirp_end = fi("chirpStartIdx"), fi("chirpEndIdx")
    if chirp_end < chirp_start:
        raise ConfigError(f"{source}: rlFrameCfg_t chirpEndIdx < chirpStartIdx")
    if not 0 <= chirp_start <= chirp_end <= AWR1843_LIMITS["chirp_index"]:
        raise ConfigError(
            f"{source}: rlFrameCfg_t chirps {chirp_start}..{chirp_end}: at most "
            f"{AWR1843_LIMITS['chirp_index']} (AWR1843 limit)"
        )
    chirps = []
    for k, entry in enumerate(g("rlChirps")):
        c = _get(entry, "rlChirpCfg_t", source)
        ci = lambda key, c=c, k=k: _json_int(  # noqa: E731
            _get(c, key, source), f"{source}: rlChirps[{k}].{key}"
        )
        chirps.append((ci("chirpStartIdx"), ci("chirpEndIdx"), ci("profileId"), ci("txEnable")))
    masks, profile_ids = [], set()
    for index in range(chirp_start, chirp_end + 1):
        match = [c for c in chirps if c[0] <= index <= c[1]]
        if not match:
            raise ConfigError(
                f"{source}: the frame uses chirp {index} but no rlChirps entry has it"
            )
        _, _, pid, mask = match[-1]
        if mask & ~tx_mask:
            raise ConfigError(
                f"{source}: chirp {index} TX mask {mask:#x} uses a TX not in txChannelEn "
                f"({tx_mask:#x})"
            )
        masks.append(mask)
        profile_ids.add(pid)
    if len(profile_ids) != 1:
        raise ConfigError(f"{source}: the frame mixes chirp profiles {sorted(profile_ids)}")
    pid = profile_ids.pop()
    profile = None
    for entry in g("rlProfiles"):
        p = _get(entry, "rlProfileCfg_t", source)
        if _json_int(_get(p, "profileId", source), f"{source}: profileId") == pid:
            profile = p
    if profile is None:
        raise ConfigError(f"{source}: no rlProfiles entry with profileId {pid}")
    pf = lambda key: _json_float(  # noqa: E731
        _get(profile, key, source), f"{source}: rlProfileCfg_t.{key}"
    )

    iq_swap, layout = False, LaneLayout.TWO_LANE
    capture = device.get("rawDataCaptureConfig") if isinstance(device, Mapping) else None
    if isinstance(capture, Mapping):
        fmt = capture.get("rlDevDataFmtCfg_t", {})
        if "iqSwapSel" in fmt:
            iq_swap = _json_int(fmt["iqSwapSel"], f"{source}: iqSwapSel") == 1
        lanes = capture.get("rlDevLaneEnable_t", {})
        if "laneEn" in lanes:
            n_lanes = bin(_json_int(lanes["laneEn"], f"{source}: laneEn")).count("1")
            if n_lanes == 4:
                layout = LaneLayout.FOUR_LANE
            elif n_lanes not in (1, 2):
                raise ConfigError(f"{source}: laneEn enables {n_lanes} lanes; expected 2 or 4")
    return _build(
        source,
        None,
        start_freq_hz=pf("startFreqConst_GHz") * 1e9,
        idle_time_s=pf("idleTimeConst_usec") * 1e-6,
        adc_start_time_s=pf("adcStartTimeConst_usec") * 1e-6,
        ramp_end_time_s=pf("rampEndTime_usec") * 1e-6,
        slope_hz_per_s=pf("freqSlopeConst_MHz_usec") * 1e12,
        num_samples=_json_int(_get(profile, "numAdcSamples", source), f"{source}: numAdcSamples"),
        sample_rate_hz=pf("digOutSampleRate") * 1e3,
        rx_gain_db=pf("rxGain_dB") if "rxGain_dB" in profile else 30.0,
        rx_mask=rx_mask,
        chirp_tx_masks=tuple(masks),
        loops_per_frame=fi("numLoops"),
        num_frames=fi("numFrames"),
        frame_period_s=_json_float(
            _get(frame, "framePeriodicity_msec", source), f"{source}: framePeriodicity_msec"
        )
        * 1e-3,
        adc_bits=ADC_BITS_BY_CODE[bits_code],
        is_complex=out_fmt != 0,
        iq_swap=iq_swap,
        layout=layout,
    )


@dataclass(frozen=True)
class StudioSetup:
    """What a mmWave Studio ``*.setup.json`` says: the config and the captured files."""

    config: RadarConfig
    config_path: Path
    raw_files: tuple[Path, ...]
    processed_files: tuple[Path, ...]
    device: str


def _resolve_beside(recorded: str, anchor: Path) -> Path:
    """A path from a (possibly Windows) file, or its name beside ``anchor`` if absent."""
    direct = Path(recorded)
    if not direct.is_absolute():
        direct = anchor / direct
    if direct.exists():
        return direct
    name = (PureWindowsPath(recorded) if "\\" in recorded else PurePosixPath(recorded)).name
    return anchor / name


def parse_setup_json(obj: Mapping[str, Any], path: str | os.PathLike[str]) -> StudioSetup:
    """Parse a mmWave Studio ``*.setup.json``: follow ``configUsed`` and list captures.

    The absolute ``configUsed`` path is tried first; when it does not exist (the file
    came from another machine) the file of the same name beside the setup file is used.
    """
    setup_path = Path(path)
    source = str(setup_path)
    used = obj.get("configUsed")
    if not isinstance(used, str) or not used:
        raise ConfigError(f"{source}: no configUsed path")
    config_path = _resolve_beside(used, setup_path.parent)
    if not config_path.exists():
        raise ConfigError(
            f"{source}: configUsed {used!r} not found, nor {config_path.name} beside the setup file"
        )
    mmwave = _read_json(config_path)
    config = parse_mmwave_json(mmwave, source=str(config_path))
    device = str(obj.get("mmWaveDevice", ""))
    if device:
        try:
            layout = LaneLayout.parse(device)
        except ConfigError:
            layout = config.layout
        if layout is not config.layout and layout is LaneLayout.FOUR_LANE:
            config = config.replace(layout=layout)
    raw, processed = [], []
    captured = obj.get("capturedFiles") or {}
    base = str(captured.get("fileBasePath", "") or "")
    base_dir = _resolve_beside(base, setup_path.parent) if base else setup_path.parent
    if not base_dir.is_dir():
        base_dir = setup_path.parent
    for entry in captured.get("files", []) or []:
        for key, bucket in (("rawFileName", raw), ("processedFileName", processed)):
            name = entry.get(key)
            if name:
                bucket.append(_resolve_beside(str(name), base_dir))
    return StudioSetup(config, config_path, tuple(raw), tuple(processed), device)


def _read_json(path: Path) -> Any:
    try:
        return _loads(path.read_text(encoding="utf-8-sig"), path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text") from None


MAX_JSON_DEPTH = 64
"""Deepest nesting of a configuration JSON accepted (Studio files nest about 8 deep)."""


def _loads(text: str, path: Path | str) -> Any:
    """``json.loads`` that refuses absurd nesting up front (no RecursionError)."""
    depth = deepest = 0
    in_string = escape = False
    if text.count("[") + text.count("{") > MAX_JSON_DEPTH:
        for ch in text:  # linear scan, brackets inside strings do not count
            if in_string:
                if escape:
                    escape = False
                elif ch == "\\":
                    escape = True
                elif ch == '"':
                    in_string = False
            elif ch == '"':
                in_string = True
            elif ch in "[{":
                depth += 1
                if depth > deepest:
                    deepest = depth
                    if deepest > MAX_JSON_DEPTH:
                        raise ConfigError(
                            f"{path}: JSON nested more than {MAX_JSON_DEPTH} levels deep"
                        )
            elif ch in "]}":
                depth -= 1
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}:{exc.lineno}: malformed JSON: {exc.msg}") from None
    except RecursionError:
        raise ConfigError(f"{path}: JSON nested too deeply") from None


def _looks_like_json(stripped: str, path: Path) -> bool:
    """JSON when it opens with ``{``/``[``, is named ``*.mmwave.json``/``*.setup.json``,
    or is a ``*.json`` that parses as JSON (a ``.cfg`` renamed ``.json`` does not)."""
    if stripped.startswith(("{", "[")):
        return True
    name = path.name.lower()
    if name.endswith((".mmwave.json", ".setup.json")):
        return True
    if name.endswith(".json"):
        try:
            json.loads(stripped)
        except (ValueError, RecursionError):
            return False
        return True
    return False


def _decode_cfg(data: bytes, path: Path) -> str:
    """UTF-8 text; a byte that is not UTF-8 is accepted in a ``%`` comment (replaced),
    refused elsewhere with its line."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        pass
    head = data[:4096]
    if b"\0" in head or sum(b >= 0x80 for b in head) > len(head) // 10:
        raise ConfigError(f"{path}: not a text file (is it a capture rather than a config?)")
    lines = []
    for line_no, raw in enumerate(data.removeprefix(b"\xef\xbb\xbf").split(b"\n"), start=1):
        code, pct, comment = raw.partition(b"%")
        try:
            text = code.decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(
                f"{path}:{line_no}: a byte that is not UTF-8 outside a % comment"
            ) from None
        lines.append(text + pct.decode() + comment.decode("utf-8", errors="replace"))
    return "\n".join(lines)


def load_config(
    path: str | os.PathLike[str], layout: str | LaneLayout | None = None
) -> RadarConfig:
    """Read an SDK ``.cfg``, a Studio ``*.mmwave.json`` or ``*.setup.json``.

    The kind is told by content: JSON with ``configUsed`` is a setup file, JSON with
    ``mmWaveDevices`` an mmwave.json, text with CLI commands an SDK cfg.

    Parameters
    ----------
    path : path-like
        The configuration file.
    layout : str or LaneLayout, optional
        Override of the LVDS layout (``2lane``/``4lane`` or a device name).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config: {exc.strerror}") from None
    text = _decode_cfg(data, p)
    stripped = text.lstrip()
    if _looks_like_json(stripped, p):
        obj = _loads(text, p)
        if not isinstance(obj, Mapping):
            raise ConfigError(
                f"{p}: JSON is not an object (a mmWave Studio *.mmwave.json or *.setup.json "
                "is one {...})"
            )
        if "configUsed" in obj:
            config = parse_setup_json(obj, p).config
        elif "mmWaveDevices" in obj:
            config = parse_mmwave_json(obj, source=str(p))
        else:
            raise ConfigError(f"{p}: JSON is neither a mmWave Studio mmwave.json nor a setup.json")
    else:
        config = parse_sdk_cfg(text, source=str(p))
    if layout is not None:
        config = config.replace(layout=LaneLayout.parse(layout))
    return config
