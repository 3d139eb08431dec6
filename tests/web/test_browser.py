"""The participant's page in a real headless Chromium against a real server: a whole training trial, stored."""

from __future__ import annotations

import csv as csv_module
import io
import json
import sqlite3
from typing import Any

import pytest
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

from tests.web.conftest import WebStudy, wait_for

pytestmark = pytest.mark.browser


def _consent(driver: Any, link: str) -> None:
    driver.get(link)
    wait_for(driver, "window.cosurgeonPage && window.cosurgeonPage.step === 'consent'")
    driver.find_element(By.ID, "agree").click()
    driver.find_element(By.ID, "consent-btn").click()
    wait_for(driver, "window.cosurgeonPage.step === 'trial'")


def _hold(driver: Any, key: str, seconds: float) -> None:
    chain = ActionChains(driver)
    chain.key_down(key).pause(seconds).key_up(key).perform()


def _rows(db: Any, sql: str) -> list[tuple[Any, ...]]:
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


def test_a_whole_training_trial_from_key_presses_is_stored_with_its_latency(web_study: WebStudy, browser: Any) -> None:
    (link,) = web_study.invite(1)
    _consent(browser, link)
    assert "trial 1 (training): mode FC" in browser.find_element(By.ID, "announce").text
    browser.find_element(By.ID, "start-btn").click()
    wait_for(browser, "window.cosurgeonPage.frames > 5")
    body = browser.find_element(By.TAG_NAME, "body")
    _hold(browser, "d", 0.5)  # right
    _hold(browser, "q", 0.4)  # down
    body.send_keys(" ")  # close the jaws
    _hold(browser, "w", 0.3)
    end = wait_for(browser, "window.cosurgeonPage.trialEnd", timeout=30)
    page = browser.execute_script("return window.cosurgeonPage;")
    assert end["stored"] is True and end["status"] in ("timeout", "success") and end["trial_index"] == 0
    assert page["scene"]["geoms"] > 10 and page["hud"]["mode"] == "fc" and page["view"] in ("webgl", "canvas2d")
    # 2 s at 50 Hz is 100 frames and about 110 input messages; the server sends only the latest frame to a page that
    # falls behind, and a loaded CI machine (software WebGL in headless Chromium) delays the page's timers.
    assert page["frames"] >= 25

    (trial,) = _rows(web_study.db, "SELECT participant, trial_index, phase, mode, status, hand_path FROM trials")
    assert trial[:4] == (0, 0, "training", "fc") and trial[5] > 0  # the keys moved the hand
    (net,) = _rows(web_study.db, "SELECT transport, rtt_p50_ms, rtt_p99_ms, rtt_samples, input_frames, "
                   "dropped_frames FROM network")  # fmt: skip
    assert net[0] == "web" and net[3] >= 5 and 0 < net[1] <= net[2] < 2000 and net[4] >= 25 and net[5] >= 0
    events = {k for (k,) in _rows(web_study.db, "SELECT kind FROM events")}
    assert "abort" not in events
    # The experimenter sees it, and the export labels it remote.
    status, raw = web_study.get("/api/experimenter/status", {"X-Experimenter-Token": web_study.token})
    assert status == 200
    (person,) = json.loads(raw)["participants"]
    assert person["trials_done"] == 1 and person["trials"][0]["rtt_p99_ms"] == net[2]
    status, csv = web_study.get(f"/api/experimenter/export.csv?token={web_study.token}")
    (cols,) = list(csv_module.DictReader(io.StringIO(csv.decode())))
    assert status == 200 and cols["remote"] == "1" and float(cols["rtt_p99_ms"]) == net[2]
