"""Policies: everything that implements ``decide(state, deadline) -> Decision``.

The heuristics (R³, G³, C-SGH), the rolling-horizon CP-SAT optimizer ``cpsat-rh``, and the
learned heads' run time (``learned/``, no torch). :mod:`olsf.policies.registry`, on top of
this layer, builds them by name.
"""
