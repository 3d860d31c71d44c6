"""Live DCA1000 streams: datagrams, frame assembly, the control protocol, an emulator.

Modules (each with one job):

- :mod:`~mmphase.stream.packets`: raw-data datagram parse/build (FORMATS.md section 3);
- :mod:`~mmphase.stream.assembler`: frames from datagrams, by byte count;
- :mod:`~mmphase.stream.receiver`: the UDP socket loop and a bounded frame queue;
- :mod:`~mmphase.stream.control`: the configuration protocol client (section 4);
- :mod:`~mmphase.stream.emulator`: a replay sender and a control-protocol server;
- :mod:`~mmphase.stream.live`: the live estimator loop.

Nothing here imports numpy at package import except through the submodules that need it.
"""
