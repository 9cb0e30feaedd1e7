"""The form-found shell for designers' tools beside Rhino's 3dm (``geometry``): COMPAS data and Speckle objects.

- **COMPAS** (``compas_json``): a JSON document of the ``compas`` package's own data: ``membrane``, a
  ``compas.datastructures.Mesh`` of the membrane's triangles; ``network``, a ``compas.datastructures.Graph`` of
  every member (edge attribute ``member`` is ``strut`` or ``cable``, with the strut's record and each member's
  force, ``force_N`` in newtons or ``force_sketch`` for the linear sketch model, and rest length in metres;
  node attribute ``foot``); and the design, the verdict and the
  solver version. ``compas.json_loads`` reads it back into those objects.
- **Speckle** (``speckle_collection``): a ``Collection`` named after the shell holding the collections
  ``membrane`` (one ``DataObject`` displayed as a ``Mesh``), ``struts`` (a ``DataObject`` per strut, displayed
  as a ``Line``, its record as ``properties``) and ``cables``. Metres. Sending it to a Speckle server, or to a
  local transport, is the service's (``service.export.speckle``).

Both take the same inputs as the 3dm: the form's nodes, struts, cables and triangles, and each strut's record
(``core.knit.assembly.strut_records``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.types import FloatArray, IntArray

__all__ = ["compas_json", "speckle_collection"]


def compas_json(nodes: FloatArray, struts: IntArray, cables: IntArray, triangles: IntArray, feet: IntArray,
                strut_info: list[dict[str, Any]], member_forces: FloatArray | None, rest_lengths: FloatArray | None,
                header: dict[str, Any]) -> str:
    """The COMPAS document (see the module): ``member_forces`` and ``rest_lengths`` are the struts' then the
    cables' (None: no form was found, the members carry no force)."""
    import compas
    from compas.datastructures import Graph, Mesh

    x = np.asarray(nodes, dtype=float)
    mesh = Mesh.from_vertices_and_faces(x.tolist(), np.asarray(triangles, dtype=int).tolist())
    mesh.name = "membrane"
    graph = Graph(name="network")
    foot = set(np.asarray(feet, dtype=int).tolist())
    for k, (px, py, pz) in enumerate(x.tolist()):
        graph.add_node(k, x=px, y=py, z=pz, foot=k in foot)
    n_struts = len(struts)
    force_key = "force_sketch" if any("force_sketch" in r for r in strut_info) else "force_N"
    for m, (a, b) in enumerate(np.r_[np.asarray(struts, dtype=int).reshape(-1, 2),
                                     np.asarray(cables, dtype=int).reshape(-1, 2)].tolist()):
        attrs: dict[str, Any] = {"member": "strut" if m < n_struts else "cable"}
        if m < n_struts:
            attrs.update({k: v for k, v in strut_info[m].items() if v is not None})
        if member_forces is not None:
            attrs[force_key] = float(member_forces[m])
        if rest_lengths is not None:
            attrs["rest_length_m"] = float(rest_lengths[m])
        graph.add_edge(a, b, **attrs)
    return str(compas.json_dumps({**header, "units": "m", "membrane": mesh, "network": graph}))


def speckle_collection(name: str, nodes: FloatArray, struts: IntArray, cables: IntArray, triangles: IntArray,
                       strut_info: list[dict[str, Any]], header: dict[str, Any]) -> Any:
    """The Speckle collection of the shell (see the module); ``header`` becomes the shell collection's
    properties (the verdict, the solver version, the design as JSON text)."""
    from specklepy.objects.data_objects import DataObject
    from specklepy.objects.geometry import Line, Mesh, Point
    from specklepy.objects.models.collections.collection import Collection

    x = np.asarray(nodes, dtype=float)

    def point(k: int) -> Point:
        return Point(x=float(x[k, 0]), y=float(x[k, 1]), z=float(x[k, 2]), units="m")

    tri = np.asarray(triangles, dtype=int).reshape(-1, 3)
    faces = np.c_[np.full(len(tri), 3), tri].ravel().tolist()  # Speckle's faces: n, then n vertex indices
    membrane = DataObject(name="membrane", properties={"triangles": len(tri)},
                          displayValue=[Mesh(vertices=x.ravel().tolist(), faces=faces, units="m")])
    strut_objects = []
    for k, (a, b) in enumerate(np.asarray(struts, dtype=int).reshape(-1, 2).tolist()):
        info = {key: v for key, v in strut_info[k].items() if v is not None}
        label = f"strut {k}" + (f" ({info['cut']})" if info.get("cut") else "")
        strut_objects.append(DataObject(name=label, properties=info,
                                        displayValue=[Line(start=point(a), end=point(b), units="m")]))
    cable_objects = [DataObject(name=f"cable {k}", properties={"cable": k},
                                displayValue=[Line(start=point(a), end=point(b), units="m")])
                     for k, (a, b) in enumerate(np.asarray(cables, dtype=int).reshape(-1, 2).tolist())]
    shell = Collection(name=name, elements=[Collection(name="membrane", elements=[membrane]),
                                            Collection(name="struts", elements=strut_objects),
                                            Collection(name="cables", elements=cable_objects)])
    shell["properties"] = dict(header)
    return shell
