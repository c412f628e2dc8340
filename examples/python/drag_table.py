"""Open the shipped tables decoder, mesh shape 3, drag the centre of its top up by
0.05, and write both meshes as OBJ with trimesh.

    pip install ./python trimesh
    python examples/python/drag_table.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np
import trimesh

import idrag


def top_centre(model: idrag.Model) -> np.ndarray:
    """The first point inside the shape on the way down the vertical axis."""
    ys = np.linspace(1.0, -1.0, 2001)
    line = np.stack([np.zeros_like(ys), ys, np.zeros_like(ys)], axis=1)
    f = model.values(line)
    k = int(np.argmax(f < 0))
    # The zero between the last point outside and the first inside, linearly.
    t = f[k - 1] / (f[k - 1] - f[k])
    return line[k - 1] + t * (line[k] - line[k - 1])


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    table = idrag.open("checkpoints/tables", shape=3)
    top = top_centre(table)
    spec = {
        "constraints": [
            {
                "kind": "drag",
                "source": top.tolist(),
                "target": (top + [0.0, 0.05, 0.0]).tolist(),
                "terms": {"orientation": 0.01, "curvature": 0.01},
            }
        ],
        "solver": {"method": "lm"},
    }
    edit = table.edit(spec, progress=lambda e: None)
    print(edit.summary)
    for name, model in [("before", table), ("after", edit.model)]:
        vertices, faces = model.mesh(resolution=128)
        trimesh.Trimesh(vertices, faces, process=False).export(out / f"{name}.obj")
        print(f"wrote {out / name}.obj ({len(vertices)} vertices, {len(faces)} faces)")
    moved = top_centre(edit.model)[1] - top[1]
    print(f"the top's centre moved up {moved:.4f} (asked: 0.05)")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "drag-table-out"))
