"""The questionnaires on the page and the resume after a reload, in a real Chromium against a real server."""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from selenium.webdriver.common.by import By

from tests.web.conftest import WebStudy, cli, consent, play_trial, start_server, stop_server, token_of, wait_for

pytestmark = pytest.mark.browser


def _trials(db: Any) -> list[tuple[Any, ...]]:
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT trial_index, block, phase, mode, status FROM trials ORDER BY trial_index"
        ).fetchall()


def test_the_paper_tlx_after_a_test_block_is_asked_checked_and_stored(web_study: WebStudy, browser: Any) -> None:
    (link,) = web_study.invite(1)
    state = consent(web_study, link)
    # Real trials until the first test block is complete (training, then 8 attempts: 2 s trials rarely place).
    while state["step"] == "trial":
        end = play_trial(web_study, link)
        assert end["stored"], end
        _, state = web_study.get_json(f"/api/p/{token_of(link)}/state")
    assert state["step"] == "form" and state["instrument"] == "paper-tlx", state
    browser.get(link)
    wait_for(browser, "window.cosurgeonPage.step === 'form'")
    inputs = browser.find_elements(By.CSS_SELECTOR, "#form-el [data-answer]")
    assert len(inputs) == 4  # control, mental, temporal, physical for the block's mode
    questions = [q.text for q in browser.find_elements(By.CSS_SELECTOR, "#form-el .q")]
    assert questions[0].strip().startswith("Control") or "control" in questions[0].lower()
    for el, value in zip(inputs, ["7", "3", "11", "2"], strict=True):  # 11 is out of range (0..10)
        el.send_keys(value)
    browser.find_element(By.ID, "form-submit").click()
    error = wait_for(browser, "document.getElementById('form-error').textContent")
    assert "answer 3" in error
    with sqlite3.connect(web_study.db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM questionnaires").fetchone()[0] == 0  # nothing stored
    inputs[2].clear()
    inputs[2].send_keys("4")
    browser.find_element(By.ID, "form-submit").click()
    wait_for(browser, "window.cosurgeonPage.step === 'trial'")
    with sqlite3.connect(web_study.db) as conn:
        (row,) = conn.execute("SELECT participant, block, instrument, answers FROM questionnaires").fetchall()
    assert row[:3] == (0, 1, "paper-tlx") and '"control": 7' in row[3] and '"temporal": 4' in row[3]
    # The report analyses the remote test trials as any other and labels them.
    out = web_study.db.parent / "report"
    proc = cli("report", "--db", str(web_study.db), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    remote = json.loads((out / "report.json").read_text())["remote"]
    assert remote["test_trials"] == 8 and remote["participants"] == 1 and remote["rtt_p99_ms_max"] > 0
    assert "<b>Remote:</b> 8 of these test trials" in (out / "report.html").read_text()


@pytest.fixture
def long_trials(tmp_path: Path) -> Iterator[WebStudy]:
    """A server whose trials last 6 s: long enough to reload in the middle of one on a loaded machine."""
    study = start_server(tmp_path / "study.db", time_limit=6.0)
    yield study
    stop_server(study)


def test_a_reload_mid_trial_stores_nothing_and_resumes_at_the_same_trial(long_trials: WebStudy, browser: Any) -> None:
    web_study = long_trials
    (link,) = web_study.invite(1)
    consent(web_study, link)
    browser.get(link)
    wait_for(browser, "window.cosurgeonPage.step === 'trial'")
    browser.find_element(By.ID, "start-btn").click()
    wait_for(browser, "window.cosurgeonPage.frames > 3")
    browser.refresh()  # the page goes away mid-trial
    wait_for(browser, "window.cosurgeonPage && window.cosurgeonPage.step === 'trial'")
    assert "trial 1 (training)" in browser.find_element(By.ID, "announce").text
    assert _trials(web_study.db) == []  # the interrupted trial is not stored
    deadline = time.monotonic() + 10  # the server stops the trial at its next tick, then writes the aborted log
    while not (logs := list((web_study.db.parent / "study_logs").glob("p000_t000_aborted_*.parquet"))):
        assert time.monotonic() < deadline, "no aborted log"
        time.sleep(0.1)
    assert len(logs) == 1  # its log is kept, as for an aborted local trial
    browser.find_element(By.ID, "start-btn").click()
    end = wait_for(browser, "window.cosurgeonPage.trialEnd", timeout=30)
    assert end["stored"] and end["trial_index"] == 0
    assert [t[:3] for t in _trials(web_study.db)] == [(0, 0, "training")]
    browser.find_element(By.ID, "continue-btn").click()
    wait_for(browser, "window.cosurgeonPage.step === 'trial'")
    assert "trial 2 (test)" in browser.find_element(By.ID, "announce").text
