"""The radar and its files: configurations, boards, captures and their consistency.

The bottom layer of the data flow: everything else reads a :class:`RadarConfig` and a
:class:`Capture` from here. Nothing in it imports another layer of mmphase.
"""
