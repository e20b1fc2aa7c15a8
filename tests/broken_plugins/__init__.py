"""Plugins for testing the conformance kit: one correct reference, and broken ones.

``correct`` registers a real ray-casting sensor (``ring``) that passes every check. Every other
module breaks it in exactly one way, named by the module; ``tests/test_conformance.py`` asserts
that the kit rejects each with the message a plugin author needs.
"""
