"""The table pipeline: specs, builds, table files, stores, distributed builds, topography I/O.

Used by the HTTP service (:mod:`roughcharge.service.api`) and by the CLI; imports nothing of
either.
"""
