"""The station's 3D view: a moderngl deferred renderer, its shaders, cameras, HUD and stereo.

:mod:`~simulator.render.renderer` draws :class:`~simulator.render.renderer.Frame` objects;
:mod:`~simulator.render.scene` builds them from a running session; :mod:`~simulator.render.cameras`
holds the camera modes; :mod:`~simulator.render.path_plot` draws the nozzle's path as an image.
The practice window is :mod:`simulator.station.practice`, and :mod:`simulator.snapshot`
renders recorded sessions headless. moderngl is imported by the modules that draw, so the rest
of the simulator never needs an OpenGL driver.
"""
