"""The plugin modules `viewatlas new-plugin` writes, one per slot (`viewatlas.testing.scaffold`).

Each is a complete, minimal plugin of its slot that passes the conformance kit as it is, under
an example name (``example-sensor``, ``viewatlas_example_sensor``, ``ExampleSensor``) that
``new-plugin`` replaces with the plugin's own. ``docs/plugins.md`` shows each of them.
"""
