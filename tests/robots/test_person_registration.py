"""``--registration`` on the person's commands (``study run --participant N --robot crtk:...``, ``demos record
--robot crtk:...``): refused where it means nothing, and a bad file is one line before anything is stored."""

from __future__ import annotations

from pathlib import Path

from tests.test_cli import run_cli


def test_registration_needs_a_person_on_a_crtk_robot(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    r = run_cli("study", "run", "--protocol", "dvrk", "--db", str(db), "--registration", "x.json", check=False)
    assert r.returncode == 2 and "--registration is for a person on a crtk robot" in r.stderr
    r = run_cli("demos", "record", "--out", str(tmp_path / "d"), "--registration", "x.json", check=False)
    assert r.returncode == 2 and "--registration are for --robot crtk:<ARM>" in r.stderr
    assert not db.exists()


def test_a_corrupt_registration_is_one_line_and_stores_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "board.json"
    bad.write_text('{"format": "cosurgeon.regis')
    db = tmp_path / "s.db"
    args = ["--participant", "3", "--robot", "crtk:PSM1", "--registration", str(bad)]
    r = run_cli("study", "run", "--protocol", "dvrk", "--db", str(db), *args, check=False)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not valid JSON" in r.stderr
    assert not db.exists()
    r = run_cli("demos", "record", "--out", str(tmp_path / "d"), "--robot", "crtk:PSM1", "--operator", "keyboard",
                "--registration", str(tmp_path / "missing.json"), check=False)  # fmt: skip
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "missing.json" in r.stderr
    assert not (tmp_path / "d").exists()
