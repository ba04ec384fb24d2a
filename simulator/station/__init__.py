"""The station program: what runs on the PC beside the remote.

:mod:`~simulator.station.practice` is the practice window (the fixed-step loop, the devices,
the HUD and the cameras), :mod:`~simulator.station.results` the results screen and the files a
session leaves behind.
"""
