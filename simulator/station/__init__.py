"""The station program: what runs on the PC beside the remote.

:mod:`~simulator.station.practice` is the practice window (the fixed-step loop, the devices,
the HUD and the cameras), :mod:`~simulator.station.results` the results screen and the files a
session leaves behind.

Connected to the LMS (``python -m simulator station``): :mod:`~simulator.station.program` runs
the attempts the server launches here, :mod:`~simulator.station.link` is the websocket to the
server (its own thread), :mod:`~simulator.station.outbox` keeps finished attempts' results on
disk until they are stored, :mod:`~simulator.station.uploader` uploads them (and downloads
environments), and :mod:`~simulator.station.protocol` is the message schema both sides share.
"""
