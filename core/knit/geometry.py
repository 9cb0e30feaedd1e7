"""The form-found shell as geometry for designers: OBJ, glTF binary (glb), Rhino 3dm.

Struts are line segments (layer/group ``struts``), the membrane a triangle mesh over the strut
ends (the cable net's triangles, group ``membrane``), cables line segments (``cables``). Metres,
z up. In the 3dm every object is named and each strut carries its record (unit, cut-list letter,
section, force, utilization) as user text. ``rhino3dm`` writes only to a path, so the 3dm goes through a temporary file.
"""

from __future__ import annotations

import os
import struct
import tempfile
from typing import Any

import numpy as np

from core.types import FloatArray, IntArray

__all__ = ["glb_bytes", "obj_text", "rhino_3dm_bytes"]


def obj_text(nodes: FloatArray, struts: IntArray, cables: IntArray, triangles: IntArray, name: str = "shell") -> str:
    out = [f"# knitshell {name}: {len(struts)} struts, {len(cables)} cables, {len(triangles)} membrane triangles; m",
           f"o {name}"]
    out += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in nodes]
    out.append("g membrane")
    out += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    out.append("g struts")
    out += [f"l {a + 1} {b + 1}" for a, b in struts]
    out.append("g cables")
    out += [f"l {a + 1} {b + 1}" for a, b in cables]
    return "\n".join(out) + "\n"


def glb_bytes(nodes: FloatArray, struts: IntArray, cables: IntArray, triangles: IntArray) -> bytes:
    import pygltflib as g

    pos = np.ascontiguousarray(nodes, dtype=np.float32)
    parts = [np.ascontiguousarray(a, dtype=np.uint32).ravel() for a in (triangles, struts, cables)]
    blob = pos.tobytes() + b"".join(p.tobytes() for p in parts)
    views = [g.BufferView(buffer=0, byteOffset=0, byteLength=pos.nbytes, target=g.ARRAY_BUFFER)]
    offset = pos.nbytes
    for p in parts:
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=p.nbytes, target=g.ELEMENT_ARRAY_BUFFER))
        offset += p.nbytes
    accessors = [g.Accessor(bufferView=0, componentType=g.FLOAT, count=len(pos), type=g.VEC3,
                            min=pos.min(axis=0).tolist(), max=pos.max(axis=0).tolist())]
    accessors += [g.Accessor(bufferView=k + 1, componentType=g.UNSIGNED_INT, count=int(p.size), type=g.SCALAR)
                  for k, p in enumerate(parts)]
    materials = [g.Material(name=n, doubleSided=True,
                            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=c, metallicFactor=0.0))
                 for n, c in (("membrane", [0.95, 0.91, 0.82, 0.8]), ("struts", [0.1, 0.1, 0.1, 1.0]),
                              ("cables", [0.6, 0.6, 0.6, 1.0]))]
    meshes, nodes_ = [], []
    for k, (name, mode) in enumerate((("membrane", g.TRIANGLES), ("struts", g.LINES), ("cables", g.LINES))):
        if parts[k].size == 0:
            continue
        meshes.append(g.Mesh(name=name, primitives=[g.Primitive(attributes=g.Attributes(POSITION=0),
                                                                indices=k + 1, mode=mode, material=k)]))
        nodes_.append(g.Node(name=name, mesh=len(meshes) - 1))
    gltf = g.GLTF2(
        asset=g.Asset(generator="knitshell", version="2.0"),
        scene=0, scenes=[g.Scene(nodes=list(range(len(nodes_))))], nodes=nodes_, meshes=meshes,
        accessors=accessors, bufferViews=views, buffers=[g.Buffer(byteLength=len(blob))], materials=materials)
    gltf.set_binary_blob(blob)
    data = b"".join(gltf.save_to_bytes())
    assert data[:4] == b"glTF" and struct.unpack("<I", data[8:12])[0] == len(data)
    return data


def _layers(model: Any) -> dict[str, int]:
    """The 3dm's layers membrane, struts and cables, by name."""
    import rhino3dm

    r: Any = rhino3dm
    layers = {}
    for name, colour in (("membrane", (240, 230, 210, 255)), ("struts", (20, 20, 20, 255)),
                         ("cables", (150, 150, 150, 255))):
        layer = r.Layer()
        layer.Name = name
        layer.Color = colour
        layers[name] = model.Layers.Add(layer)
    return layers


def rhino_3dm_bytes(nodes: FloatArray, struts: IntArray, cables: IntArray, triangles: IntArray,
                    strut_info: list[dict[str, Any]] | None = None, document: dict[str, str] | None = None) -> bytes:
    """The shell as a Rhino 3dm: layers membrane, struts and cables. Each strut line is named
    ``strut {id} ({cut letter})`` and carries its ``strut_info`` record as user text (Rhino's Attribute User
    Text: id, unit, cut, kind, length, section, force, utilization; a value not computed is left out);
    ``document`` becomes the document's user text (the design, the verdict, the solver version)."""
    import rhino3dm

    r: Any = rhino3dm  # its stubs mark settable properties read-only
    model = r.File3dm()
    model.Settings.ModelUnitSystem = r.UnitSystem.Meters
    layers = _layers(model)

    def attrs(layer: str, name: str = "", text: dict[str, Any] | None = None) -> Any:
        a = r.ObjectAttributes()
        a.LayerIndex = layers[layer]
        a.Name = name
        for k, v in (text or {}).items():
            if v is not None:
                a.SetUserString(k, str(v))
        return a

    for key, value in (document or {}).items():
        model.Strings[key] = value

    mesh = r.Mesh()
    for x, y, z in nodes:
        mesh.Vertices.Add(float(x), float(y), float(z))
    for a, b, c in triangles:
        mesh.Faces.AddFace(int(a), int(b), int(c))
    mesh.Normals.ComputeNormals()
    if len(triangles):
        model.Objects.AddMesh(mesh, attrs("membrane", "membrane"))

    def line(a: int, b: int) -> Any:
        return r.LineCurve(r.Point3d(*map(float, nodes[a])), r.Point3d(*map(float, nodes[b])))

    for k, (a, b) in enumerate(struts):
        info = strut_info[k] if strut_info is not None else {"strut": k}
        name = f"strut {k}" + (f" ({info['cut']})" if info.get("cut") else "")
        model.Objects.AddCurve(line(a, b), attrs("struts", name, info))
    for k, (a, b) in enumerate(cables):
        model.Objects.AddCurve(line(a, b), attrs("cables", f"cable {k}"))
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "shell.3dm")
        if not model.Write(path, 7):
            raise RuntimeError("rhino3dm could not write the 3dm file")
        with open(path, "rb") as fh:
            return fh.read()
