"""The lowest layer: what every other layer shares, and none of it a pose.

The payloads and the contract of every learning-side slot (:mod:`~viewatlas.core.contracts`),
the hook specs and the registry of slots, the TOML configuration, the errors, seeding and
atomic writing. It imports no other layer of viewatlas.
"""
