"""Assimilate: physics-driven reuse of recorded motion on characters of other builds.

``assimilate.engine`` is pure numpy/scipy (no Blender); ``assimilate.blender`` converts Blender
data to and from the engine's arrays; ``assimilate.cli`` is the headless command line.
"""
