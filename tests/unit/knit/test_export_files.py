"""The export files read back with readers nobody here wrote: rhino3dm for the 3dm, trimesh for
the glb, Pillow for the stitch map; the CSVs and the manifest agree with the pattern."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from PIL import Image

from core.knit.export import export_files
from core.knit.plan import LEGEND
from core.shell.evaluation import evaluate
from core.shell.presets import preset


@pytest.fixture(scope="module")
def study():
    design = preset("study-1-10")
    ev = evaluate(design)
    files, manifest = export_files(design, {"stitchmap", "assembly", "obj", "glb", "3dm", "manifest", "compas",
                                            "speckle"}, evaluation=ev, name="study-1-10")
    return design, ev, files, manifest


def test_3dm_reads_back_with_the_expected_objects(study) -> None:
    import rhino3dm

    _, ev, files, _ = study
    model = rhino3dm.File3dm.FromByteArray(files["shell.3dm"])
    assert model is not None
    layers = {model.Layers[k].Name: k for k in range(len(model.Layers))}
    assert set(layers) == {"membrane", "struts", "cables"}
    count = {name: 0 for name in layers}
    for obj in model.Objects:
        count[next(n for n, k in layers.items() if k == obj.Attributes.LayerIndex)] += 1
    assert count == {"membrane": 1, "struts": ev.pattern.n_struts, "cables": len(ev.cable_net.edges)}
    mesh = next(o.Geometry for o in model.Objects if o.Attributes.LayerIndex == layers["membrane"])
    assert len(mesh.Faces) == len(ev.cable_net.triangles) and len(mesh.Vertices) == len(ev.result.nodes)
    strut = next(o.Geometry for o in model.Objects if o.Attributes.LayerIndex == layers["struts"])
    a, b = ev.result.nodes[0], ev.result.nodes[1]
    assert abs(strut.PointAtStart.X - a[0]) < 1e-9 and abs(strut.PointAtEnd.Z - b[2]) < 1e-9


def _cut_letters(files: dict[str, bytes]) -> dict[int, str]:
    """Each strut's letter, read from the cut list (struts.csv)."""
    rows = list(csv.DictReader(io.StringIO(files["struts.csv"].decode())))
    return {int(s): r["id"] for r in rows for s in r["struts"].split()}


def test_3dm_names_every_object_and_labels_each_strut_with_user_text(study) -> None:
    import rhino3dm

    design, ev, files, manifest = study
    model = rhino3dm.File3dm.FromByteArray(files["shell.3dm"])
    letters = _cut_letters(files)
    sections = {p["strut"]: p["section"] for p in manifest["pockets"]}
    forces = ev.model.strut_forces(ev.result.forces)
    struts = [o for o in model.Objects if o.Attributes.Name.startswith("strut ")]
    assert len(struts) == ev.pattern.n_struts
    for obj in struts:
        text = dict(obj.Attributes.GetUserStrings())
        k = int(text["strut"])
        assert obj.Attributes.Name == f"strut {k} ({letters[k]})" and text["cut"] == letters[k]
        assert text["unit"] == (f"P{ev.pattern.petal[k] + 1}-R{ev.pattern.row[k] + 1}-C{ev.pattern.column[k] + 1}")
        assert text["section"] == sections[k] and text["kind"] in ("course", "wale")
        assert float(text["length_m"]) == pytest.approx(ev.pattern.physical_length[k], abs=1e-4)
        # the linear sketch model's forces are abstract: labelled so, never as newtons
        assert "force_N" not in text and float(text["force_sketch"]) == pytest.approx(forces[k], abs=1e-3)
        assert "utilization" not in text  # no structure stage: no demand is reported
    names = sorted(o.Attributes.Name for o in model.Objects)
    assert "membrane" in names and sum(n.startswith("cable ") for n in names) == len(ev.cable_net.edges)
    assert model.Strings["knitshell.verdict"].startswith("form only")
    assert model.Strings["knitshell.name"] == "study-1-10"
    assert json.loads(model.Strings["knitshell.design"]) == design.model_dump(mode="json")


def test_compas_data_reads_back_as_compas_mesh_and_graph(study) -> None:
    import compas
    from compas.datastructures import Graph, Mesh

    design, ev, files, _ = study
    doc = compas.json_loads(files["shell.compas.json"].decode())
    mesh, graph = doc["membrane"], doc["network"]
    assert isinstance(mesh, Mesh) and isinstance(graph, Graph) and doc["units"] == "m"
    assert mesh.number_of_faces() == len(ev.cable_net.triangles)
    assert mesh.number_of_vertices() == len(ev.result.nodes)
    assert np.allclose(mesh.vertex_coordinates(5), ev.result.nodes[5])
    struts = [(u, v) for u, v in graph.edges() if graph.edge_attribute((u, v), "member") == "strut"]
    assert len(struts) == ev.pattern.n_struts
    assert graph.number_of_edges() == ev.pattern.n_struts + len(ev.cable_net.edges)
    letters = _cut_letters(files)
    for u, v in struts:
        attrs = graph.edge_attributes((u, v))
        assert {u, v} == {2 * attrs["strut"], 2 * attrs["strut"] + 1} and attrs["cut"] == letters[attrs["strut"]]
    feet = [n for n in graph.nodes() if graph.node_attribute(n, "foot")]
    assert sorted(feet) == sorted(ev.pattern.feet.tolist())
    assert json.loads(doc["design"]) == design.model_dump(mode="json")


def test_speckle_objects_round_trip_through_a_local_transport(study, tmp_path) -> None:
    from service.export.speckle import deserialize, receive_local, send_local

    _, ev, files, _ = study
    serialized = files["shell.speckle.json"].decode()
    sent = send_local(serialized, tmp_path)
    shell = receive_local(sent.object_id, tmp_path)
    assert shell.id == sent.object_id and deserialize(serialized).name == shell.name
    parts = {c.name: c for c in shell.elements}
    assert set(parts) == {"membrane", "struts", "cables"} and shell.name == "study-1-10"
    mesh = parts["membrane"].elements[0].displayValue[0]
    assert len(mesh.vertices) == 3 * len(ev.result.nodes) and mesh.units == "m"
    assert len(mesh.faces) == 4 * len(ev.cable_net.triangles) and mesh.faces[0] == 3
    struts = parts["struts"].elements
    assert len(struts) == ev.pattern.n_struts and len(parts["cables"].elements) == len(ev.cable_net.edges)
    k = 7
    line = struts[k].displayValue[0]
    assert [line.end.x, line.end.y, line.end.z] == pytest.approx(ev.result.nodes[2 * k + 1].tolist(), abs=1e-12)
    assert struts[k].properties["strut"] == k and struts[k].properties["cut"] == _cut_letters(files)[k]
    assert shell["properties"]["verdict"].startswith("form only")


def test_glb_loads_with_a_gltf_reader(study) -> None:
    import trimesh

    _, ev, files, _ = study
    scene = trimesh.load(io.BytesIO(files["shell.glb"]), file_type="glb", force="scene")
    meshes = [g for g in scene.geometry.values() if isinstance(g, trimesh.Trimesh)]
    assert len(meshes) == 1
    assert len(meshes[0].faces) == len(ev.cable_net.triangles)
    assert np.allclose(meshes[0].bounds[1, 2], ev.result.nodes[:, 2].max(), atol=1e-5)


def test_obj_holds_faces_and_lines(study) -> None:
    _, ev, files, _ = study
    lines = files["shell.obj"].decode().splitlines()
    assert sum(1 for ln in lines if ln.startswith("v ")) == len(ev.result.nodes)
    assert sum(1 for ln in lines if ln.startswith("f ")) == len(ev.cable_net.triangles)
    assert sum(1 for ln in lines if ln.startswith("l ")) == ev.pattern.n_struts + len(ev.cable_net.edges)


def test_stitch_map_is_indexed_one_pixel_a_stitch(study) -> None:
    design, _, files, manifest = study
    for sec in manifest["sections"]:
        img = Image.open(io.BytesIO(files[f"{sec['name']}-stitchmap.png"]))
        assert img.mode == "P"
        w, h = img.size
        assert w > sec["needles"] and h >= sec["courses"]
        pixels = np.asarray(img)
        bottom = pixels[h - sec["courses"]:, :sec["needles"]]
        counts = np.bincount(bottom.ravel(), minlength=5)
        assert counts[1] == sec["stitches"]["body"] and counts[3] == sec["stitches"]["pocket"]
        assert img.info["knitshell:index-1"] == LEGEND[1]
        # the legend panel: every label whole (its text's pixels reach no further than the panel's edge)
        panel = pixels[:, sec["needles"]:]
        text_columns = np.flatnonzero((panel == 5).any(axis=0))
        assert text_columns.size and text_columns.max() < panel.shape[1] - 4
    from PIL import ImageDraw

    from core.knit.stitchmap import LEGEND_WIDTH, _wrap

    draw = ImageDraw.Draw(Image.new("P", (1, 1)))
    for label in LEGEND.values():
        lines = _wrap(label, LEGEND_WIDTH - 46, draw)
        assert " ".join(lines) == label and all(draw.textlength(line) <= LEGEND_WIDTH - 46 for line in lines)
    assert any(len(_wrap(label, LEGEND_WIDTH - 46, draw)) > 1 for label in LEGEND.values())  # some do wrap


def test_cut_list_footings_and_insertion_order(study) -> None:
    design, ev, files, _ = study
    cut = list(csv.DictReader(io.StringIO(files["struts.csv"].decode())))
    assert sum(int(r["count"]) for r in cut) == ev.pattern.n_struts
    lengths = sorted({round(float(v), 4) for v in (design.course_strut_length, *design.wale_strut_lengths)})
    assert sorted(float(r["length_m"]) for r in cut) == lengths
    for r in cut:  # every study strut is shorter than the 0.8 m transport length: whole
        assert r["segments"] == "1" and int(r["end_caps"]) == 2 * int(r["count"])
    feet = list(csv.DictReader(io.StringIO(files["footings.csv"].decode())))
    assert len(feet) == len(ev.pattern.feet) and all(abs(float(f["z_m"])) < 1e-9 for f in feet)
    order = list(csv.DictReader(io.StringIO(files["insertion-order.csv"].decode())))
    assert sorted(int(r["strut"]) for r in order) == list(range(ev.pattern.n_struts))
    rows = [(int(r["row"]), r["kind"]) for r in order]
    assert rows == sorted(rows, key=lambda x: (x[0], x[1] != "course"))  # innermost first, course-wise first
    assert files["assembly.png"][:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_pavilion_struts_are_cut_in_two() -> None:
    """The pavilion's carbon tubes were all cut in two segments joined by a sleeve (Sec. 4.2)."""
    files, _ = export_files(preset("pavilion-2019-linear"), {"assembly"})
    cut = list(csv.DictReader(io.StringIO(files["struts.csv"].decode())))
    assert {(r["kind"], r["length_m"], r["count"]) for r in cut} == {
        ("course", "0.8900", "45"), ("wale", "1.5100", "30"), ("wale", "1.7100", "15")}
    assert all(r["segments"] == "2" for r in cut)
    assert json.loads(json.dumps(cut))  # plain strings
