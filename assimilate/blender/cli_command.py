"""``blender --command assimilate ...``: the command line inside a Blender binary (4.2+).

Registered with ``bpy.utils.register_cli_command`` by the add-on's ``register()`` (call
:func:`register` / :func:`unregister` from there). The arguments are those of
``python -m assimilate`` (``rank``, ``batch``, ``run``, ``dynamics``, ``presets``). Inside a Blender
binary ``sys.executable`` is Blender's bundled Python, which cannot start a process with ``bpy``, so
``batch`` runs its clips in this process unless ``--workers`` is given explicitly (then each clip runs
in ``blender --background --factory-startup --python-expr`` with this package on ``sys.path``).
"""
from __future__ import annotations

import bpy

COMMAND = "assimilate"
_handle = None


def command(argv) -> int:
    """The CLI command's function: ``argv`` are the arguments after ``--command assimilate``."""
    from .. import cli

    argv = list(argv)
    if argv[:1] == ["batch"] and "--workers" not in argv and not any(a.startswith("--workers=") for a in argv) \
            and bpy.app.binary_path:
        argv += ["--workers", "0"]
    return cli.main(argv, task_launcher=_blender_task_command if bpy.app.binary_path else None)


def _blender_task_command() -> list:
    import os

    folder = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the package's folder
    root, name = os.path.dirname(folder), os.path.basename(folder)  # imported by its folder name, not as bl_ext.*
    code = (f"import sys; sys.path.insert(0, {root!r}); import importlib; "
            f"sys.exit(importlib.import_module({name + '.batch'!r}).task_main())")
    return [bpy.app.binary_path, "--background", "--factory-startup", "--python-exit-code", "1", "--python-expr", code]


def register() -> None:
    """Register the ``assimilate`` command (Blender 4.2+; older versions have no CLI commands)."""
    global _handle
    if _handle is None and hasattr(bpy.utils, "register_cli_command"):
        _handle = bpy.utils.register_cli_command(COMMAND, command)


def unregister() -> None:
    global _handle
    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None
