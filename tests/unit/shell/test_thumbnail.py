"""The catalog thumbnail (core.shell.preview.thumbnail_svg): a well-formed SVG whose drawing fills its box, up is
up, and a fine mesh is thinned to a bounded size."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np

from core.shell.preview import THUMBNAIL_CABLES, thumbnail_svg

SVG = "{http://www.w3.org/2000/svg}"


def _points(d: str) -> np.ndarray:
    return np.array([[float(a), float(b)] for a, b in re.findall(r"[ML]([-\d.]+) ([-\d.]+)", d)])


def test_a_tripod_is_drawn_inside_its_box_apex_up_feet_marked() -> None:
    apex = [0.0, 0.0, 2.0]
    feet = [[np.cos(a), np.sin(a), 0.0] for a in np.radians([90, 210, 330])]
    nodes = np.array([apex, apex, apex, *feet])
    struts = np.array([[0, 3], [1, 4], [2, 5]])
    cables = np.array([[3, 4], [4, 5], [5, 3]])
    svg = ET.fromstring(thumbnail_svg(nodes, struts, cables, np.array([3, 4, 5]), 160, 120, title="a & b"))
    assert svg.get("viewBox") == "0 0 160 120" and svg.find(f"{SVG}title").text == "a & b"
    cable_path, strut_path = svg.findall(f"{SVG}path")
    xy = _points(strut_path.get("d"))
    assert len(xy) == 6 and (xy >= 0).all() and (xy[:, 0] <= 160).all() and (xy[:, 1] <= 120).all()
    assert np.ptp(xy, axis=0).max() > 100  # the drawing fills its box
    apex_y, feet_y = xy[0::2, 1], xy[1::2, 1]
    assert (apex_y < feet_y.min()).all()  # the apex is drawn above every foot (SVG's y grows downwards)
    assert len(svg.findall(f"{SVG}g/{SVG}circle")) == 3 and len(_points(cable_path.get("d"))) == 6


def test_a_fine_mesh_is_thinned_and_an_empty_form_is_still_an_svg() -> None:
    rng = np.random.default_rng(0)
    nodes = rng.uniform(0, 1, (3000, 3))
    cables = rng.integers(0, 3000, (20_000, 2))
    svg = thumbnail_svg(nodes, np.zeros((0, 2), dtype=int), cables, np.zeros(0, dtype=int))
    cable_path = ET.fromstring(svg).findall(f"{SVG}path")[0]
    assert cable_path.get("d").count("M") == THUMBNAIL_CABLES and len(svg) < 60_000
    empty = ET.fromstring(thumbnail_svg(np.zeros((0, 3)), np.zeros((0, 2), dtype=int), np.zeros((0, 2), dtype=int),
                                        np.zeros(0, dtype=int)))
    assert empty.get("width") == "160"
