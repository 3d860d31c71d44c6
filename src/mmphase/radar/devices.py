"""Device and board facts: the AWR1843 and the AWR1843BOOST antenna array.

What the chip accepts (:data:`AWR1843_LIMITS`), how many TX/RX it has, how the ADC bit
codes of the config files map to bits, and where the antennas sit on the board.
"""

from __future__ import annotations

from typing import Any

SPEED_OF_LIGHT_MPS = 299_792_458.0
"""Speed of light in vacuum, m/s."""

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
"""What the AWR1843 accepts (mmwavelink ranges).

See :meth:`mmphase.radar.config.RadarConfig.check_device_limits`.
"""

ADC_BITS_BY_CODE = {0: 12, 1: 14, 2: 16}
"""ADC bits of the ``adcCfg`` / ``b2AdcBits`` code."""
