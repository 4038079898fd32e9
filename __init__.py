"""Assimilate: physics-driven motion reuse for characters of other builds (Blender extension)."""


def register():
    from .assimilate.blender import addon
    addon.register()


def unregister():
    from .assimilate.blender import addon
    addon.unregister()
