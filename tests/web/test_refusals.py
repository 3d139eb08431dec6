"""Safe with strangers: wrong tokens, malformed, oversized and binary messages, floods and a full server are refused,
and none of them stores anything. Against a real server; the malformed message and the flood also from Chromium."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from tests.web.conftest import WebStudy, consent, token_of, wait_for, ws_url

BAD = "x" * 32  # a well-formed token that is nobody's


@pytest.fixture(scope="module")
def study(shared_web_study: WebStudy) -> WebStudy:
    """One server for this module: every test invites its own participants."""
    return shared_web_study


def _count(study: WebStudy, table: str, participant: int | None = None) -> int:
    where = "" if participant is None else f" WHERE participant = {int(participant)}"
    with sqlite3.connect(study.db) as conn:
        return int(conn.execute(f"SELECT COUNT(*) FROM {table}{where}").fetchone()[0])


def test_wrong_tokens_get_403_and_nothing_lists_participants(study: WebStudy) -> None:
    link = study.invite(2)[0]
    for path in ("/p/" + BAD, f"/api/p/{BAD}/state", "/experimenter", f"/experimenter?token={BAD}",
                 "/api/experimenter/status", f"/api/experimenter/status?token={BAD}",
                 f"/api/experimenter/export.csv?token={BAD}"):  # fmt: skip
        status, body = study.get(path)
        assert status == 403, path
        assert b'participant"' not in body
    assert study.post(f"/api/p/{BAD}/consent", {})[0] == 403
    assert study.post("/api/experimenter/invite", {"n": 1})[0] == 403
    assert study.post("/api/experimenter/session", {"participant": 0, "state": "ended"})[0] == 403
    with pytest.raises(InvalidStatus) as exc:
        connect(ws_url(study, "/p/" + BAD), open_timeout=10)
    assert exc.value.response.status_code == 403
    # A participant's own link answers about that participant only.
    status, state = study.get_json(f"/api/p/{token_of(link)}/state")
    assert status == 200 and state["participant"] == 0 and "participants" not in state
    assert study.get(f"/experimenter?token={study.token}")[0] == 200
    assert _count(study, "questionnaires") == 0


def _closed_with(study: WebStudy, link: str, payloads: list[Any]) -> tuple[int, str]:
    with connect(ws_url(study, link), open_timeout=30, max_size=None) as ws:
        assert json.loads(ws.recv(timeout=30))["type"] == "hello"
        try:
            for p in payloads:
                ws.send(p)
            while True:
                ws.recv(timeout=30)
        except ConnectionClosed as exc:
            assert exc.rcvd is not None
            return exc.rcvd.code, exc.rcvd.reason
    raise AssertionError("not closed")


@pytest.mark.parametrize(
    ("payloads", "code", "reason"),
    [
        (['{"type": "input", "seq": -1, "keys": "W", "jaw": 0}'], 1007, "malformed message: input.seq"),
        (['{"type": "input", "seq": 0, "keys": "W; DROP", "jaw": 0}'], 1007, "malformed message"),
        (['{"type": "input", "seq": 0, "keys": "", "jaw": 0, "admin": true}'], 1007, "malformed message"),
        (["not json"], 1007, "malformed message"),
        (
            [
                '{"type": "input", "seq": 0, "keys": "", "jaw": 0, "pad": {"axes": [9, 0, 0, 0], "trigger": 0, '
                '"clutch": false, "pedal": false}}'
            ],
            1007,
            "malformed message",
        ),
        (["x" * 5000], 1009, "message larger than 4096 bytes"),
        ([b"\x00\x01"], 1003, "text messages only"),
        (
            ['{"type": "ready"}'] + [json.dumps({"type": "input", "seq": i, "keys": "", "jaw": 0}) for i in range(400)],
            1008,
            "too many messages",
        ),
    ],
    ids=["negative-seq", "bad-keys", "extra-field", "not-json", "axis-out-of-range", "oversized", "binary", "flood"],
)
def test_a_bad_message_closes_the_connection_with_a_reason_and_stores_nothing(
    study: WebStudy, payloads: list[Any], code: int, reason: str
) -> None:
    (link,) = study.invite(1)
    p = consent(study, link)["participant"]
    got_code, got_reason = _closed_with(study, link, payloads)
    assert got_code == code and got_reason.startswith(reason), (got_code, got_reason)
    assert _count(study, "trials", p) == 0 and _count(study, "network", p) == 0
    # The participant can go on: the next connection gets the same first trial.
    _, state = study.get_json(f"/api/p/{token_of(link)}/state")
    assert state["step"] == "trial" and state["trial_index"] == 0


@pytest.mark.browser
def test_chromium_sending_a_malformed_message_and_a_flood_is_closed(study: WebStudy, browser: Any) -> None:
    (link,) = study.invite(1)
    p = consent(study, link)["participant"]
    browser.get(link)
    wait_for(browser, "window.cosurgeonPage.step === 'trial'")
    script = """
      const [url, flood, done] = arguments;
      const ws = new WebSocket(url);
      ws.onmessage = () => {
        if (flood) { for (let i = 0; i < 400; i++) ws.send(JSON.stringify({type: 'input', seq: i, keys: '', jaw: 0})); }
        else ws.send(JSON.stringify({type: 'input', seq: 'one', keys: '', jaw: 0}));
      };
      ws.onclose = (ev) => done([ev.code, ev.reason]);
    """
    browser.set_script_timeout(30)
    for flood, code, reason in ((False, 1007, "malformed message"), (True, 1008, "too many messages")):
        got = browser.execute_async_script(script, ws_url(study, link), flood)
        assert got[0] == code and got[1].startswith(reason), got
    assert _count(study, "trials", p) == 0


def test_the_experimenter_pauses_and_ends_a_session(study: WebStudy) -> None:
    (link,) = study.invite(1)
    p = consent(study, link)["participant"]
    hdr = {"X-Experimenter-Token": study.token}
    assert study.post("/api/experimenter/session", {"participant": p, "state": "paused"}, hdr)[0] == 200
    assert study.get_json(f"/api/p/{token_of(link)}/state")[1]["step"] == "paused"
    with connect(ws_url(study, link), open_timeout=30) as ws, pytest.raises(ConnectionClosed) as exc:
        ws.recv(timeout=10)
    assert exc.value.rcvd is not None and exc.value.rcvd.code == 4009
    assert study.post("/api/experimenter/session", {"participant": p, "state": "bogus"}, hdr)[0] == 422
    assert study.post("/api/experimenter/session", {"participant": p, "state": "ended"}, hdr)[0] == 200
    assert study.get_json(f"/api/p/{token_of(link)}/state")[1]["step"] == "ended"
    status, out = study.post("/api/experimenter/invite", {"n": 2}, hdr)
    assert status == 200 and [r["participant"] for r in out["invited"]] == [p + 1, p + 2]
    assert all(r["link"].startswith(study.base + "/p/") for r in out["invited"])
