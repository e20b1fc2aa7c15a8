"""The default plugins of viewatlas.

They register through the entry-point group ``viewatlas.plugins`` exactly as a third-party
plugin would; nothing in the framework imports them by name.
"""
