"""Every parameter has a source, an assumption mark, a calibration knob or an origin in the code
(:mod:`cosurgeon.study.sources`), and docs/parameters.md is the table generated from it."""

from __future__ import annotations

import dataclasses
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.deviation import DeviationConfig
from cosurgeon.errors import ConfigError
from cosurgeon.experts.scripted import ExpertConfig
from cosurgeon.operators.population import DISTRIBUTIONS, TIMING_DISTRIBUTIONS
from cosurgeon.operators.simulated import SurgeonFactory, SurgeonParams
from cosurgeon.study import sources
from cosurgeon.study.calibration.knobs import KNOBS
from cosurgeon.study.sources import GROUPS, KINDS, ParameterSource, coverage, markdown, parameter_sources

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "parameters.md"

#: What each group must cover, named from the code itself (not from sources.py).
EXPECTED: dict[str, list[str]] = {
    "SurgeonParams": [f.name for f in dataclasses.fields(SurgeonParams)],
    "SurgeonFactory": [f.name for f in dataclasses.fields(SurgeonFactory)],
    "population": [d.name for d in (*DISTRIBUTIONS, *TIMING_DISTRIBUTIONS)],
    "SharedControlConfig": [f.name for f in dataclasses.fields(SharedControlConfig)],
    "DeviationConfig": [f.name for f in dataclasses.fields(DeviationConfig)],
    "KNOBS": [k.name for k in KNOBS],
}
KNOB_FIELDS = {k.name: {f for f, _ in k.fields} for k in KNOBS}
SCALED = set().union(*KNOB_FIELDS.values())


@pytest.fixture(scope="module")
def rows() -> tuple[ParameterSource, ...]:
    return parameter_sources()


def test_the_groups_are_the_covered_classes_distributions_and_knobs() -> None:
    assert [g.name for g in GROUPS] == list(EXPECTED)


@pytest.mark.parametrize("group", list(EXPECTED))
def test_every_parameter_has_exactly_one_entry_and_no_entry_names_a_missing_one(
    group: str, rows: tuple[ParameterSource, ...]
) -> None:
    missing, unknown = coverage()[group]
    assert missing == [], f"{group}: add an entry in cosurgeon/study/sources.py for {missing}"
    assert unknown == [], f"{group}: entries for parameters the code does not have: {unknown}"
    assert [r.name for r in rows if r.group == group] == EXPECTED[group]


def test_a_new_field_without_an_entry_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    notes = {k: v for k, v in sources.SURGEON_PARAMS.items() if k != "noise_tau"}
    monkeypatch.setattr(sources, "SURGEON_PARAMS", notes)
    monkeypatch.setattr(sources, "GROUPS", (sources.GROUPS[0]._replace(notes=lambda: notes), *sources.GROUPS[1:]))
    assert coverage()["SurgeonParams"] == (["noise_tau"], [])
    with pytest.raises(ConfigError, match="noise_tau"):
        parameter_sources()


def test_every_entry_has_a_kind_a_unit_and_a_basis(rows: tuple[ParameterSource, ...]) -> None:
    for r in rows:
        assert r.kind in KINDS, r
        assert r.basis.strip() and r.unit.strip() and r.value.strip(), r
        if r.kind == "assumption":
            assert r.basis.startswith("Assumption"), r
        assert (r.kind == "calibrated") == bool(r.knob), r


def test_calibrated_entries_name_a_knob_that_scales_them_and_every_scaled_field_is_calibrated(
    rows: tuple[ParameterSource, ...],
) -> None:
    for r in rows:
        if r.kind == "calibrated":
            assert r.knob in KNOB_FIELDS, r
            assert r.name in KNOB_FIELDS[r.knob], f"{r.name} is not among {r.knob}'s fields"
            assert f"`{r.knob}`" in r.basis, r
    for group in ("SurgeonParams", "population"):
        for r in (r for r in rows if r.group == group):
            assert (r.kind == "calibrated") == (r.name in SCALED), f"{group}.{r.name}: scaled by a knob iff calibrated"


def test_the_values_are_read_from_the_code(rows: tuple[ParameterSource, ...]) -> None:
    by = {(r.group, r.name): r.value for r in rows}
    assert by["SurgeonParams", "reaction_time"] == f"{SurgeonParams().reaction_time:.6g}"
    assert by["SurgeonParams", "max_attempts"] == str(SurgeonParams().max_attempts)
    assert by["SharedControlConfig", "d_min"] == f"{SharedControlConfig().d_min:.6g}"
    assert by["KNOBS", "pause_scale"] == f"log-uniform [{KNOBS[0].low:.6g}, {KNOBS[0].high:.6g}]"


def test_a_changed_default_shows_in_the_table(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(SurgeonParams, "__init__", _with_default(SurgeonParams, "noise_tau", 0.123))
    row = next(r for r in parameter_sources() if r.name == "noise_tau")
    assert row.value == "0.123"


def _with_default(cls: type, name: str, value: float) -> Callable[..., None]:
    init = cls.__init__

    def patched(self: object, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault(name, value)
        init(self, *args, **kwargs)

    return patched


def test_drawn_parameters_default_within_their_distributions() -> None:
    base = SurgeonParams()
    for d in (*DISTRIBUTIONS, *TIMING_DISTRIBUTIONS):
        assert d.low <= getattr(base, d.name) <= d.high, d.name


def test_the_derived_obstacle_margin_is_the_experts() -> None:
    assert SurgeonParams().obstacle_margin == ExpertConfig().obstacle_margin


def test_docs_parameters_md_is_the_generated_table() -> None:
    assert DOC.read_text() == markdown(), "docs/parameters.md is out of date: run python scripts/parameter-table.py"


def test_the_table_has_one_row_per_entry_and_escapes_its_cells(rows: tuple[ParameterSource, ...]) -> None:
    text = markdown(rows)
    body = [line for line in text.splitlines() if line.startswith("| `")]
    assert len(body) == len(rows)
    assert all(line.replace("\\|", "").count("|") == 6 for line in body)
    for g in GROUPS:
        assert f"## {g.title}" in text


def test_the_script_checks_and_writes(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("parameter_table", ROOT / "scripts" / "parameter-table.py")
    assert spec and spec.loader
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "parameters.md"
    assert script.main(["--check", "--out", str(out)]) == 1
    assert script.main(["--out", str(out)]) == 0
    assert script.main(["--check", "--out", str(out)]) == 0
    out.write_text(out.read_text() + "edited\n")
    assert script.main(["--check", "--out", str(out)]) == 1
