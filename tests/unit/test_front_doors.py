"""Each package's front door: the names it exports are pinned, and each one is the object of the
module it lives in (the lazy re-export hands out the real thing)."""

from __future__ import annotations

import importlib

import pytest

FRONT_DOORS = {
    "core.engine": ["CONTACT_SETS", "SOLVER_VERSION", "InputError", "Network", "NetworkError", "SolveResult",
                    "SolverOptions", "Status", "build_network", "contact_gradient", "pack_form", "parse_problem",
                    "polish", "solve", "solve_problem", "stopped_at", "unpack_form"],
    "core.shell": ["DESIGN_VERSION", "PRESETS", "Compute", "Design", "Evaluation", "MachineProfile", "evaluate",
                   "preset", "preview_png"],
    "core.knit": ["FORMATS", "NEEDS_FORM", "KnitPlan", "KnitPlanError", "export_files", "knit_plan",
                  "knitout_for_bed", "section_names"],
    "core.explore": ["CampaignSpec", "SearchResult", "convergence_png", "pareto_front", "sample", "score", "search"],
    "service.store": ["CatalogError", "campaign_status", "cancel_campaign", "cancel_sweep", "check_quota",
                      "design_from_request", "expand_sweeps",
                      "catalog_rows",
                      "fields_info", "find_shell",
                      "get_shell", "health", "job_status", "list_runs", "retry_job", "list_shells",
                      "pareto",
                      "sample_shells", "submit_campaign", "submit_design", "submit_sweep", "sweep_count",
                      "sweep_jobs", "sweep_progress", "varying_columns"],
}


@pytest.mark.parametrize("package", sorted(FRONT_DOORS))
def test_front_door_exports_are_pinned(package: str) -> None:
    module = importlib.import_module(package)
    assert sorted(module.__all__) == sorted(FRONT_DOORS[package])
    assert sorted(dir(module)) == sorted(FRONT_DOORS[package])
    for name in module.__all__:
        obj = getattr(module, name)
        home = importlib.import_module(f"{package}.{module._HOMES[name]}")
        assert obj is getattr(home, name), name
        assert name in home.__all__, f"{name} is not public in {home.__name__}"


def test_an_unknown_name_is_an_attribute_error() -> None:
    import core.engine

    with pytest.raises(AttributeError, match="has no attribute 'relax_kernel'"):
        _ = core.engine.relax_kernel  # type: ignore[attr-defined]


def test_the_design_model_does_not_load_the_engine() -> None:
    import subprocess
    import sys

    code = "import sys, core.shell.design; print('core.engine.relax' in sys.modules, 'numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
