"""The live link between stations and browsers: the station socket and its HTTP side, the
attempt page's and the monitor's sockets, and the coalescing fan-out between them.

These are entry points of the Django project, like ``lms.consumers`` and ``lms.views``: thin
layers over the services of :mod:`assignments` and :mod:`lms.stations`, which never import them.
"""
