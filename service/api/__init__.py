"""The HTTP service: app factory, settings, dependencies, routes, build jobs and metrics.

Adapts HTTP to :mod:`roughcharge.service.pipeline` (specs, builds, the store) and
:mod:`roughcharge.core` (interpolation). Nothing here is needed offline.
"""
