"""Live DCA1000 streams: datagrams, frame assembly, the control protocol, an emulator.

Modules (each with one job):

- :mod:`~mmphase.radar.packets`: raw-data datagram parse/build (FORMATS.md section 3);
- :mod:`~mmphase.live.assembler`: frames from datagrams, by byte count;
- :mod:`~mmphase.live.receiver`: the UDP socket loop and a bounded frame queue;
- :mod:`~mmphase.live.control`: the configuration protocol client (section 4);
- :mod:`~mmphase.live.emulator`: a replay sender and a control-protocol server;
- :mod:`~mmphase.live.loop`: the live estimator loop;
- :mod:`~mmphase.live.bench`: the DCA1000's control, the radar's UART, a recording, the check;
- :mod:`~mmphase.live.session`: :class:`~mmphase.live.session.LiveSession`, ``mmphase stream``
  as a library object.

Nothing here imports numpy at package import except through the submodules that need it.
"""
