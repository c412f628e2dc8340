"""implicit-drag from Python: neural and procedural implicit shapes with numpy arrays
in and out.

Open a model (a built-in procedural model, a model JSON file, a mesh, or a trained
checkpoint at a shape or latent code), evaluate its field and derivatives at points,
mesh it, render it, and edit it by drag constraints (the full method, or the
level-set-only baseline beside it). Make datasets, train auto-decoders, fit codes to
new shapes and score them, as the `idrag` command line does.

    import idrag
    table = idrag.open("checkpoints/tables", shape=3)
    vertices, faces = table.mesh(resolution=128)
    edited = table.edit("table-raise")

The guide is docs/python.md in the repository.
"""

import os as _os

from . import _native

# Without a Wayland session, Mesa's Vulkan driver prints "error: XDG_RUNTIME_DIR is
# invalid or not set" at every GPU device survey; the library names the absent
# display that silences it, as the command line sets it.
if _native._absent_wayland_display is not None:
    _os.environ["WAYLAND_DISPLAY"] = _native._absent_wayland_display

from ._native import (
    EditResult,
    LiveDrag,
    Model,
    NumericalError,
    Reconstruction,
    __version__,
    eval,
    examples,
    gen,
    models,
    open,
    reconstruct,
    train,
)

__all__ = [
    "EditResult",
    "LiveDrag",
    "Model",
    "NumericalError",
    "Reconstruction",
    "__version__",
    "eval",
    "examples",
    "gen",
    "models",
    "open",
    "reconstruct",
    "train",
]
