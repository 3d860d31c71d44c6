"""Simulation of raw FMCW recordings, and writers of every format mmphase reads."""
