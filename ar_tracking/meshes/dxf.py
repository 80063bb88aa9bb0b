"""DXF meshes: 3DFACE entities and POLYFACE (polyface-mesh POLYLINE) entities, via ezdxf."""
from pathlib import Path

import numpy as np

from ar_tracking.meshes.cao import MeshFileError


def load_dxf(path):
    """(vertices (N, 3), faces (M, 3)) from a DXF file's modelspace 3DFACEs and POLYFACEs.

    Quadrilateral faces are split in two; a 3DFACE whose 4th corner repeats the 3rd is a
    triangle. Coordinates stay in the drawing's units (``$INSUNITS``); scale is the
    caller's parameter.
    """
    import ezdxf
    from ezdxf.render import MeshVertexMerger

    path = Path(path)
    try:
        doc = ezdxf.readfile(str(path))
    except OSError as exc:
        raise MeshFileError(f'{path}: cannot read DXF ({exc})') from exc
    except ezdxf.DXFStructureError as exc:
        raise MeshFileError(f'{path}: not a valid DXF file ({exc})') from exc
    merger = MeshVertexMerger()
    for entity in doc.modelspace():
        kind = entity.dxftype()
        if kind == '3DFACE':
            corners = [tuple(entity.dxf.get(f'vtx{k}')) for k in range(4)]
            if np.allclose(corners[3], corners[2]):
                corners = corners[:3]
            merger.add_face(corners)
        elif kind == 'POLYLINE' and entity.is_poly_face_mesh:
            for face in entity.faces():
                # faces() yields the face's vertices and then the face record itself.
                merger.add_face([tuple(v.dxf.location) for v in face[:-1]])
    vertices = np.asarray(merger.vertices, dtype=float).reshape(-1, 3)
    polygons = [list(f) for f in merger.faces]
    tris = [(p[0], p[k], p[k + 1]) for p in polygons for k in range(1, len(p) - 1)]
    return vertices, np.asarray(tris, dtype=np.int64).reshape(-1, 3)
