"""Campaign specs and scores, computed by hand; the search is reproducible and counts its budget."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from core.explore.objective import FAILED, PENALTY, CampaignSpec, apply_point, needs_form, point_of, score
from core.explore.optimizer import local_evaluator, search
from core.shell.design import Design
from core.shell.presets import PRESETS

VARS = {"row_spacing": (0.45, 0.62), "column_spacing": (0.22, 0.34)}


def spec(**kw) -> CampaignSpec:
    return CampaignSpec(**{"preset": "pavilion-2019-linear", "variables": VARS, **kw})


def test_paper_criterion_and_penalties_by_hand() -> None:
    s = spec()
    assert score(s, {"pocket_intersections": 12, "petal_width": 1.30}, 1.25) == pytest.approx((17.0, 17.0))
    assert score(s, {"pocket_intersections": 0, "petal_width": 1.20}, 1.25) == (0.0, 0.0)
    assert score(s, None, 1.25) == (FAILED, None)
    c = spec(objective={"maximize": "apex_height"}, constraints={"min_opening_height": [">=", 2.5], "feasible": True})
    ok = {"apex_height": 3.0, "min_opening_height": 2.6, "feasible": True}
    assert score(c, ok, 1.25) == (-3.0, -3.0)
    low = {**ok, "min_opening_height": 2.0, "feasible": False}
    value, raw = score(c, low, 1.25)
    assert raw == -3.0 and value == pytest.approx(-3.0 + PENALTY * (1 + 0.5 / 2.5) + 2 * PENALTY)
    assert score(c, {**ok, "apex_height": None}, 1.25)[0] == FAILED  # form-finding gave no value
    # a text constraint: the linear sketch model passes as "form only", never "feasible"
    v = spec(objective={"maximize": "apex_height"}, constraints={"verdict": ["in", ["feasible", "form only"]]})
    assert score(v, {"apex_height": 3.0, "verdict": "form only"}, 1.25) == (-3.0, -3.0)
    assert score(v, {"apex_height": 3.0, "verdict": "infeasible"}, 1.25) == (-3.0 + 2 * PENALTY, -3.0)
    with pytest.raises(ValueError, match=r'\["in", \[text'):
        spec(constraints={"verdict": ["in", [1, 2]]})


def test_weighted_and_tchebycheff_by_hand() -> None:
    w = spec(objective={"weights": {"apex_height": -1.0, "petal_width": 2.0}})
    assert score(w, {"apex_height": 3.0, "petal_width": 1.2}, 1.25)[0] == pytest.approx(-3.0 + 2.4)
    t = spec(objective={"tchebycheff": {"apex_height": "max", "petal_width": "min"},
                        "ideal": {"apex_height": 4.0, "petal_width": 1.0}, "scale": {"apex_height": 2.0},
                        "rho": 0.1})
    # d = (4 - 3) / 2 = 0.5 and (1.2 - 1.0) / 1 = 0.2: max 0.5 + 0.1 * 0.7
    assert score(t, {"apex_height": 3.0, "petal_width": 1.2}, 1.25)[0] == pytest.approx(0.57)


def test_bad_specs_name_the_field() -> None:
    cases = [
        ({"variables": {"colour": (0, 1)}}, "colour"),
        ({"variables": {"stagger": (0.5, 0.5)}}, "empty bounds"),
        ({"variables": {"stagger": (0.0, 2.0)}}, "field's range"),
        ({"variables": {}}, "at least one"),
        ({"budget": 0}, "budget"),
        ({"budget": 10_000}, "budget"),
        ({"objective": {"minimise": "apex_height"}}, "objective"),
        ({"objective": {"tchebycheff": {"apex_height": "max", "petal_width": "min"}}}, "ideal"),
        ({"constraints": {"min_opening_height": ["~", 2.5]}}, "min_opening_height"),
    ]
    for kw, expected in cases:
        with pytest.raises(ValidationError) as info:
            spec(**kw)
        assert expected in str(info.value), (kw, str(info.value))


def test_fields_of_a_designs_parts_are_variables() -> None:
    """``footing.base_mass``, ``strut_section.outer_diameter``: a campaign varies the pavilion's bases and tubes;
    the rest of the part stays as the base design has it, and the bounds are the part's own."""
    base = dict(PRESETS["pavilion-2019"])
    params = apply_point(base, {"footing.base_mass": 25.0, "strut_section.outer_diameter": 0.018})
    design = Design(**params)
    assert design.footing.base_mass == 25.0 and design.footing.kind == "socket"  # the preset's kind kept
    assert design.strut_section.outer_diameter == 0.018 and design.strut_section.wall == 0.001
    assert base["footing"] == {"kind": "socket", "base_mass": 10.0}  # the base untouched
    stored = design.model_dump(mode="json")
    assert point_of(stored, ["footing.base_mass", "strut_section.outer_diameter"]) == {
        "footing.base_mass": 25.0, "strut_section.outer_diameter": 0.018}
    assert point_of(Design(**PRESETS["pavilion-2019-linear"]).model_dump(mode="json"), ["footing.base_mass"]) is None
    s = CampaignSpec(preset="pavilion-2019", variables={"footing.base_mass": (5.0, 50.0)}, objective={
        "minimize": "max_footing_utilization"}, budget=4)
    assert s.bounds()["footing.base_mass"] == (5.0, 50.0, False)
    with pytest.raises(ValidationError, match=r"footing.base_mass: bounds \[-1.0, 50.0\] leave the field's range"):
        CampaignSpec(preset="pavilion-2019", variables={"footing.base_mass": (-1.0, 50.0)}, budget=4)
    with pytest.raises(ValidationError, match=r"pocket_yarn.thickness: not a numeric design parameter"):
        CampaignSpec(preset="pavilion-2019", variables={"pocket_yarn.thickness": (0.001, 0.002)}, budget=4)
    # the body knit's numbers are (its yarn's plies, for one)
    assert CampaignSpec(preset="pavilion-2019", variables={"knit.plies": (1.0, 4.0)}, budget=4).bounds()[
        "knit.plies"] == (1.0, 4.0, False)
    assert apply_point({"knit": {"thickness": 0.002}}, {"knit.plies": 2.0}) == {"knit": {"thickness": 0.002,
                                                                                       "plies": 2.0}}
    with pytest.raises(ValidationError, match=r"footing.kind: not a numeric design parameter"):
        CampaignSpec(preset="pavilion-2019", variables={"footing.kind": (0.0, 1.0)}, budget=4)


def test_tuple_entries_are_variables() -> None:
    base = dict(PRESETS["pavilion-2019-linear"])
    params = apply_point(base, {"wale_strut_lengths[1]": 1.6, "row_spacing": 0.5})
    assert tuple(params["wale_strut_lengths"]) == (base["wale_strut_lengths"][0], 1.6)
    assert params["row_spacing"] == 0.5 and base["wale_strut_lengths"][1] != 1.6  # the base is untouched
    assert Design(**params).wale_strut_lengths[1] == 1.6
    stored = Design(**params).model_dump(mode="json")  # as the catalog holds it: lists
    assert point_of(stored, ["wale_strut_lengths[1]", "row_spacing"]) == {"wale_strut_lengths[1]": 1.6,
                                                                           "row_spacing": 0.5}
    assert point_of(stored, ["wale_strut_lengths[5]"]) is None
    with pytest.raises(ValueError, match=r"wale_strut_lengths\[2\].*2 entries"):
        apply_point(base, {"wale_strut_lengths[2]": 1.0})
    with pytest.raises(ValidationError, match=r"wale_strut_lengths\[2\] is past the end"):
        spec(variables={"wale_strut_lengths[2]": (1.0, 1.5)})
    with pytest.raises(ValidationError, match=r"rows\[0\]: not a numeric design parameter"):
        spec(variables={"rows[0]": (1, 2)})
    s = spec(variables={"wale_strut_lengths[0]": (1.3, 1.6), "course_strut_length": (0.7, 1.0)}, budget=6,
             method="lhs", seed=2)
    record: list = []
    search(s, local_evaluator(s, PRESETS["pavilion-2019-linear"], record))
    assert all(1.3 <= p["wale_strut_lengths[0]"] <= 1.6 for p, _, _ in record)
    assert all(m is None or m["n_struts"] == 90 for _, _, m in record)


def test_fabrication_objectives_skip_form_finding() -> None:
    assert not needs_form(spec())
    assert not needs_form(spec(objective={"minimize": "pocket_intersections"}, constraints={"fabricable": True}))
    assert needs_form(spec(constraints={"min_opening_height": [">=", 2.5]}))
    assert needs_form(spec(objective={"maximize": "apex_height"}))


def test_default_variables_are_the_pattern_sliders_around_the_base_design() -> None:
    b = CampaignSpec(preset="pavilion-2019-linear").bounds()
    # spacing, angle and strut lengths (paper Sec. 2.2), one variable per wale strut length
    assert list(b) == ["row_spacing", "column_spacing", "column_offset", "stagger", "cross_angle",
                       "course_strut_length", "wale_strut_lengths[0]", "wale_strut_lengths[1]"]
    assert len(PRESETS["pavilion-2019-linear"]["wale_strut_lengths"]) == 2
    # +-25 % of the base value, inside the schema (cross_angle -17.4 deg: -21.7 to -13.0 deg)
    assert b["cross_angle"] == pytest.approx((-17.379 * 1.25, -17.379 * 0.75, False))
    lo, hi, _ = b["wale_strut_lengths[1]"]  # 2.14 m is no valid design: that end is pulled back
    assert lo == pytest.approx(1.71 * 0.75) and 1.71 < hi < 1.71 * 1.25
    assert CampaignSpec(preset="pavilion-2019-linear", variables={"rows": (3, 6)}).bounds()["rows"][2] is True


@pytest.mark.parametrize("method", ["rbfopt", "random", "lhs"])
def test_search_is_reproducible_and_spends_its_budget(method: str) -> None:
    s = spec(budget=14, seed=3, method=method, parallelism=3)
    runs = []
    for _ in range(2):
        record: list = []
        result = search(s, local_evaluator(s, PRESETS["pavilion-2019-linear"], record))
        runs.append(([p for p, _, _ in record], [v for _, v, _ in record], result))
    (pa, va, ra), (pb, vb, rb) = runs
    assert pa == pb and va == vb and ra.best_value == rb.best_value
    assert len(pa) == 14 and ra.evaluations == 14
    assert ra.best_value == min(va) and math.isfinite(ra.best_value)
    lo, hi = VARS["row_spacing"]
    assert all(lo <= p["row_spacing"] <= hi for p in pa)


def test_rbfopt_resumes_from_its_saved_state() -> None:
    """Stop after the state of iteration k, resume from those bytes: the same points follow."""
    s = spec(budget=16, seed=5)
    states: list[bytes] = []
    full: list = []
    search(s, local_evaluator(s, PRESETS["pavilion-2019-linear"], full), on_state=states.append)
    resumed: list = []
    k = len(states) // 2
    search(s, local_evaluator(s, PRESETS["pavilion-2019-linear"], resumed), state=states[k])
    tail = [p for p, _, _ in resumed]
    points = [p for p, _, _ in full]
    assert tail and points[-len(tail):] == tail


def test_two_objective_tchebycheff_campaign_runs() -> None:
    s = CampaignSpec(preset="study-1-10", variables={"wale_stretch": (1.9, 2.4), "footprint_contraction": (0.45, 0.75)},
                     objective={"tchebycheff": {"apex_height": "max", "footprint_diameter": "min"},
                                "ideal": {"apex_height": 0.4, "footprint_diameter": 0.3},
                                "scale": {"apex_height": 0.1, "footprint_diameter": 0.1}}, budget=10, seed=1)
    record: list = []
    result = search(s, local_evaluator(s, PRESETS["study-1-10"], record))
    assert len(record) == 10 and result.best_value == min(v for _, v, _ in record)
    for _, value, metrics in record:  # each value is the scalarization of its metrics, by hand
        d1 = max(0.4 - metrics["apex_height"], 0) / 0.1
        d2 = max(metrics["footprint_diameter"] - 0.3, 0) / 0.1
        assert value == pytest.approx(max(d1, d2) + 0.05 * (d1 + d2))


def _evaluations(spec_: CampaignSpec, compute: str):
    from pydantic import ValidationError

    from core.explore.objective import apply_point, invalid_score
    from core.shell.design import Design
    from core.shell.evaluation import evaluate

    base = spec_.base_params()
    seen = {"valid": 0, "invalid": []}

    def run(points):
        out = []
        for p in points:
            try:
                d = Design(**apply_point(base, p))
            except (ValidationError, ValueError):
                seen["invalid"].append(invalid_score(spec_, p))
                out.append(seen["invalid"][-1])
                continue
            seen["valid"] += 1
            out.append(score(spec_, evaluate(d, compute=compute).metrics, d.machine.bed_width)[0])
        return out

    return run, seen


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_a_default_campaign_finds_valid_designs_whatever_its_seed(seed: int) -> None:
    """The preset, the paper's objective, budget 80 and nothing else. The default
    variables range around the base design, so most points are designs (before: 0 of 80)."""
    from core.explore.optimizer import search

    s = CampaignSpec(preset="pavilion-2019-linear", objective="paper", budget=80, seed=seed)
    run, seen = _evaluations(s, "fabrication")
    result = search(s, run)
    assert result.evaluations == 80 and seen["valid"] >= 40, seen["valid"]
    assert result.best_value < FAILED


@pytest.mark.slow
def test_a_default_campaign_maximizing_the_apex_finds_valid_forms() -> None:
    from core.explore.optimizer import search

    s = CampaignSpec(preset="pavilion-2019-linear", objective={"maximize": "apex_height"}, budget=40, seed=3)
    run, seen = _evaluations(s, "form")
    result = search(s, run)
    assert seen["valid"] >= 20 and result.best_value < -2.5  # an apex above 2.5 m


def test_default_ranges_surround_the_base_and_their_ends_are_valid_designs() -> None:
    from core.explore.objective import _valid, default_ranges, point_of
    from core.shell.presets import PRESETS

    base = PRESETS["pavilion-2019-linear"]
    ranges = default_ranges(base)
    here = point_of(base, list(ranges))
    for name, (lo, hi) in ranges.items():
        assert lo < here[name] < hi, name
        assert _valid(base, name, lo) and _valid(base, name, hi), name


def test_an_invalid_point_scores_more_the_farther_it_lies_from_the_base() -> None:
    from core.explore.objective import invalid_score, point_of

    s = CampaignSpec(preset="pavilion-2019-linear", budget=10)
    (lo, hi, _), base = s.bounds()["row_spacing"], point_of(s.base_params(), ["row_spacing"])["row_spacing"]
    near = invalid_score(s, {"row_spacing": base + 0.1 * (hi - lo)})
    far = invalid_score(s, {"row_spacing": base + 0.4 * (hi - lo)})
    assert FAILED < near < far


def test_a_maximized_objective_is_shown_as_itself_and_penalties_are_not_shown() -> None:
    from core.explore.objective import as_shown

    assert as_shown({"maximize": "apex_height"}, -3.169) == ("apex_height (maximized)", 3.169)
    assert as_shown({"minimize": "petal_width"}, 1.2) == ("petal_width (minimized)", 1.2)
    assert as_shown("paper", 4.0) == ("paper objective (minimized)", 4.0)
    assert as_shown("paper", 120.0) == ("paper objective (minimized)", 120.0)  # a raw value, however large
    assert as_shown("paper", None) is None and as_shown({"maximize": "apex_height"}, float("nan")) is None



GRADIENT = {"variables": {"cable_ea": (60000, 150000), "anisotropy": (2.5, 4.0)},
            "objective": {"minimize": "max_strut_compression"}, "constraints": {"apex_height": [">=", 3.15]},
            "method": "gradient"}


def test_the_gradient_method_takes_a_linear_objective_and_continuous_variables() -> None:
    for kw, expected in [
        ({"objective": "paper"}, "the 'gradient' method needs"),
        ({"objective": {"tchebycheff": {"apex_height": "max", "petal_width": "min"},
                        "ideal": {"apex_height": 4, "petal_width": 1}}}, "the 'gradient' method needs"),
        ({"variables": {"rows": (3, 6)}}, "rows take integer values"),
    ]:
        with pytest.raises(ValidationError) as info:
            spec(**{**GRADIENT, **kw})
        assert expected in str(info.value), (kw, str(info.value))


def test_the_gradient_method_ends_on_the_active_constraint_below_rbfopt_and_random() -> None:
    """Least strut compression with the apex kept at 3.15 m or more, over the cables' stiffness and anisotropy: the
    gradient method ends on the constraint (a lower apex needs less compression) in a handful of evaluations, at
    or below what RBFOpt and random search find that keeps the apex up with twice its budget."""
    from core.explore.optimizer import local_differentiator

    s = spec(**GRADIENT, budget=15)
    record: list = []
    found = search(s, lambda _: [], differentiate=local_differentiator(s, PRESETS["pavilion-2019-linear"], record))
    assert found.stopped == "converged" and found.evaluations == len(record) <= 10
    design = Design(**apply_point(PRESETS["pavilion-2019-linear"], found.best_point))
    from core.shell.evaluation import evaluate

    metrics = evaluate(design, compute="form").metrics
    assert metrics["apex_height"] == pytest.approx(3.15, abs=1e-6)
    assert found.best_value == pytest.approx(metrics["max_strut_compression"])
    for method in ("rbfopt", "random"):
        other = spec(**{**GRADIENT, "method": method}, budget=2 * found.evaluations, seed=2)
        theirs: list = []
        search(other, local_evaluator(other, PRESETS["pavilion-2019-linear"], theirs))
        # what they found that keeps the apex up (their scores' penalty of 100 does not outweigh 1e5 N)
        kept = [m["max_strut_compression"] for _, _, m in theirs if m and m["apex_height"] >= 3.15]
        assert kept and found.best_value <= min(kept) * (1 + 1e-9), method
