"""The stored form reads back digit for digit and matches Evaluation.form_json."""

from __future__ import annotations

from core.engine.formpack import pack_form, unpack_form
from core.shell.evaluation import evaluate
from core.shell.presets import preset


def test_round_trip_equals_form_json() -> None:
    ev = evaluate(preset("study-1-10"))
    net = ev.model.network
    blob = pack_form(nodes=ev.result.nodes, edges=net.edges, forces=ev.result.forces, rest_length=net.rest_length,
                     feet=ev.pattern.feet, n_struts=ev.model.n_struts, status=ev.result.status.value)
    assert unpack_form(blob) == ev.form_json()
    assert len(blob) < 40_000
