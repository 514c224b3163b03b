"""Validation tools: the BEM cross-check and the reproduction of the paper's claims.

Built on :mod:`roughcharge.core` and :mod:`roughcharge.service.pipeline`; not imported by the
HTTP service.
"""
