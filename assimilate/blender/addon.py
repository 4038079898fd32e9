"""Registration of the extension: an explicit class list, one PropertyGroup on ``Object``.

Nothing is written into the extension's folder; user presets go to
``bpy.utils.extension_path_user`` (see ``user_presets``). ``unregister`` removes every class and
the ``Object.assimilate`` property, so enable / disable / enable leaves nothing behind.
"""
from __future__ import annotations

import atexit

import bpy

from ..engine import workers
from . import adapt_list, bone_map_ops, cli_command, library_ops, live, operators, panel, properties, result_ops

CLASSES = (properties.CLASSES + operators.CLASSES + adapt_list.CLASSES + bone_map_ops.OPERATORS + result_ops.CLASSES
           + panel.CLASSES)


def _import_menu(self, context):
    self.layout.operator("assimilate.import_bvh", text="Motion Capture for Assimilate (.bvh)")


def register() -> None:
    """Register everything; it is unregistered again when Python exits unless :func:`unregister`
    comes first: Blender 4.2 as a Python module (``bpy``) crashes at exit (segmentation fault)
    with an operator, a menu entry or a CLI command still registered, and 4.5 hangs."""
    atexit.register(unregister)
    workers.set_count(1)  # inside Blender the engine starts no process of its own
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()
    library_ops.register()
    live.register()
    cli_command.register()  # blender --command assimilate ... (Blender 4.2+)
    bpy.types.TOPBAR_MT_file_import.append(_import_menu)


def unregister() -> None:
    atexit.unregister(unregister)
    bpy.types.TOPBAR_MT_file_import.remove(_import_menu)
    cli_command.unregister()
    live.unregister()
    library_ops.unregister()
    properties.unregister_properties()
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
