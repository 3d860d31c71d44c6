"""File formats, each reader next to its writer: estimate tables, TUM, IMU and calibration
files, ROS 2 messages (MCAP, rosbag2), a live Foxglove view, public raw-ADC datasets.

Nothing here needs a ROS installation: ROS 2 messages are built and CDR-serialised with
``rosbags`` (its type store), MCAP files are written with ``mcap``, the live view uses the
Foxglove SDK (``foxglove``). These are the ``ros`` extra (``pip install 'mmphase[ros]'``)
and are imported lazily, inside the functions that need them.
"""

from __future__ import annotations

ROS_INSTALL_HINT = "pip install 'mmphase[ros]'"
"""How to install the libraries of this package (named in the error messages)."""
