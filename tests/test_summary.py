"""The typed run summary: its JSON form keeps the written summaries' bytes, and reads back."""

import json
import re
from pathlib import Path

import pytest

from olsf.policies.registry import make_policy
from olsf.simulator.instances import generate
from olsf.simulator.simulation import Simulation
from olsf.simulator.summary import Summary

#: the keys of every written summary (``olsf simulate --json``, the trace's last line, the
#: bench rows), in the order they were written before the summary was typed
WRITTEN_KEYS = [
    "instance", "system", "z_final", "retrievals", "returns", "transfers", "lb_z", "z_over_lb", "orders",
    "orders_done", "makespan_s", "end_s", "throughput_oph", "cycle_p50_s", "cycle_p95_s", "robot_travel_m",
    "robot_utilisation", "station_utilisation", "epochs", "decision_ms_p50", "decision_ms_p99", "decision_ms_mean",
]  # fmt: skip


@pytest.fixture(scope="module")
def summary() -> Summary:
    return Simulation(generate("S-1", "hai", 0), make_policy("r3")).run()


def test_the_json_form_keeps_the_written_key_order(summary):
    assert list(summary.as_dict()) == WRITTEN_KEYS
    assert summary.as_dict()["z_final"] == summary.z_final > 0


def test_a_written_summary_reads_back_equal(summary):
    written = json.loads(json.dumps({**summary.as_dict(), "policy": "r3"}))  # as olsf simulate --json prints it
    assert Summary.from_json(written) == summary


def test_a_summary_missing_a_field_names_it(summary):
    written = summary.as_dict()
    del written["lb_z"]
    with pytest.raises(ValueError, match="'lb_z'"):
        Summary.from_json(written)


def test_docs_problem_lists_the_fields_in_their_order():
    """docs/problem.md section 4 says its table gives the JSON form's keys in order."""
    table = (Path(__file__).parents[1] / "docs" / "problem.md").read_text().split("| field | meaning |", 1)[1]
    rows = table.split("\n\n", 1)[0].splitlines()[2:]
    assert [name for row in rows for name in re.findall(r"`(\w+)`", row.split("|")[1])] == WRITTEN_KEYS
