"""Who may reach what: the experimenter's token and one unguessable link per remote participant, in the study database.

Two tables beside the study's own (:mod:`cosurgeon.study.storage`), created on first use:

- ``web_meta(key PRIMARY KEY, value)``: ``experimenter_token`` (kept, so that a restarted server prints the same
  link) and ``study_seed``.
- ``web_participants(participant PRIMARY KEY, token_sha256 UNIQUE, state, consent_utc, created_utc, updated_utc)``:
  a participant's link is ``/p/<token>``; only the token's SHA-256 is stored, so the database does not hold the links
  (the experimenter gets each one once, from ``web invite`` or the experimenter's page). ``state`` is ``active``,
  ``paused`` or ``ended`` (the experimenter's page sets it).

A remote participant is also an ordinary participant of the study (``participants`` table, kind ``person``, device
``browser``), registered with the block order :func:`cosurgeon.study.schedule.person_seed` gives, as
:func:`cosurgeon.study.runner.run_person` registers a person at a local device.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import secrets
from typing import Any

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.study.protocol import Protocol, get_protocol
from cosurgeon.study.schedule import person_seed
from cosurgeon.study.storage import StudyDB

__all__ = [
    "SESSION_STATES",
    "Invite",
    "WebParticipant",
    "bind_web_study",
    "check_experimenter",
    "experimenter_token",
    "invite",
    "participant_by_token",
    "record_consent",
    "set_state",
    "web_participants",
]

#: What the experimenter can set a participant's session to.
SESSION_STATES: tuple[str, ...] = ("active", "paused", "ended")

#: The device recorded for a remote participant (``participants.params``).
BROWSER_DEVICE = "browser"

_DDL = """
CREATE TABLE IF NOT EXISTS web_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS web_participants (
    participant INTEGER PRIMARY KEY, token_sha256 TEXT NOT NULL UNIQUE, state TEXT NOT NULL, consent_utc TEXT,
    created_utc TEXT NOT NULL, updated_utc TEXT NOT NULL
);
"""


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def _ensure(db: StudyDB) -> None:
    with db.conn:
        db.conn.executescript(_DDL)


@dataclasses.dataclass(frozen=True)
class WebParticipant:
    """A remote participant's access record."""

    participant: int
    state: str
    consent_utc: str | None


@dataclasses.dataclass(frozen=True)
class Invite:
    """A new participant and their link's token (shown once, never stored)."""

    participant: int
    token: str

    def link(self, base_url: str) -> str:
        """The participant's link under ``base_url`` (e.g. ``http://lab.example:8080``)."""
        return f"{base_url.rstrip('/')}/p/{self.token}"


def bind_web_study(
    db: StudyDB, protocol: Protocol, seed: int, config: dict[str, Any], versions: dict[str, str]
) -> None:
    """Bind the database to ``protocol`` and ``seed`` for people in browsers (or check that it is that study).

    Raises:
        StudyDBError: the database holds another protocol or seed.
        ConfigError: the database holds a simulated study (its participants are not people).
    """
    meta = db.meta()
    if "config" in meta:
        operator = json.loads(meta["config"]).get("operator", "simulated")
        if operator != "person":
            raise ConfigError(
                f"{db.path} holds a study of {operator} participants; remote participants are people: pass a new --db"
            )
    db.bind(protocol.name, seed, config, versions)
    _ensure(db)


def _bound_protocol(db: StudyDB) -> tuple[Protocol, int]:
    meta = db.meta()
    if "protocol" not in meta:
        raise CosurgeonError(
            f"{db.path} holds no study yet; start it with `cosurgeon web serve --db {db.path} --protocol P` first"
        )
    return get_protocol(meta["protocol"]), int(meta["seed"])


def experimenter_token(db: StudyDB) -> str:
    """The experimenter's token of this database, made (``secrets.token_urlsafe``) and stored on first use."""
    _ensure(db)
    row = db.conn.execute("SELECT value FROM web_meta WHERE key = 'experimenter_token'").fetchone()
    if row is not None:
        return str(row[0])
    token = secrets.token_urlsafe(32)
    with db.conn:
        db.conn.execute("INSERT OR IGNORE INTO web_meta VALUES ('experimenter_token', ?)", (token,))
    return str(db.conn.execute("SELECT value FROM web_meta WHERE key = 'experimenter_token'").fetchone()[0])


def check_experimenter(db: StudyDB, token: str | None) -> bool:
    """Whether ``token`` is the experimenter's (compared in constant time)."""
    return token is not None and secrets.compare_digest(token.encode(), experimenter_token(db).encode())


def invite(db: StudyDB, n: int = 1) -> list[Invite]:
    """Add ``n`` remote participants (the next free ids) and return their one-time tokens.

    Each one is registered as a person of the study with their randomised block order, as a person at a local
    device is.

    Raises:
        CosurgeonError: the database holds no study yet (``web serve`` binds it).
        ConfigError: ``n`` below 1 or above 1000.
    """
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
        raise ConfigError(f"invite 1..1000 participants at a time, got {n!r}")
    protocol, seed = _bound_protocol(db)
    _ensure(db)
    out: list[Invite] = []
    for _ in range(n):
        row = db.conn.execute("SELECT COALESCE(MAX(participant), -1) FROM participants").fetchone()
        p = int(row[0]) + 1
        blocks = protocol.blocks(person_seed(seed, p))
        token = secrets.token_urlsafe(24)
        now = _now()
        with db.conn:
            db.conn.execute(
                "INSERT INTO participants VALUES (?, ?, ?, ?, ?)",
                (
                    p,
                    person_seed(seed, p),
                    "person",
                    json.dumps({"device": BROWSER_DEVICE, "remote": True}),
                    json.dumps([dataclasses.asdict(b) for b in blocks]),
                ),
            )
            db.conn.execute(
                "INSERT INTO web_participants VALUES (?, ?, 'active', NULL, ?, ?)", (p, _digest(token), now, now)
            )
        out.append(Invite(p, token))
    return out


def participant_by_token(db: StudyDB, token: str) -> WebParticipant | None:
    """The remote participant whose link holds ``token``, or None (a wrong or malformed token)."""
    if not isinstance(token, str) or not 16 <= len(token) <= 64:
        return None
    _ensure(db)
    row = db.conn.execute(
        "SELECT participant, state, consent_utc FROM web_participants WHERE token_sha256 = ?", (_digest(token),)
    ).fetchone()
    return None if row is None else WebParticipant(int(row[0]), str(row[1]), row[2])


def web_participants(db: StudyDB) -> list[WebParticipant]:
    """Every remote participant (for the experimenter only)."""
    _ensure(db)
    rows = db.conn.execute("SELECT participant, state, consent_utc FROM web_participants ORDER BY participant")
    return [WebParticipant(int(p), str(s), c) for p, s, c in rows]


def set_state(db: StudyDB, participant: int, state: str) -> None:
    """Set a remote participant's session to ``state`` (:data:`SESSION_STATES`).

    Raises:
        ConfigError: an unknown state or participant.
    """
    if state not in SESSION_STATES:
        raise ConfigError(f"unknown session state {state!r}; use one of {', '.join(SESSION_STATES)}")
    _ensure(db)
    with db.conn:
        cur = db.conn.execute(
            "UPDATE web_participants SET state = ?, updated_utc = ? WHERE participant = ?", (state, _now(), participant)
        )
    if cur.rowcount == 0:
        raise ConfigError(f"no remote participant {participant} in {db.path}")


def record_consent(db: StudyDB, participant: int) -> None:
    """Store that ``participant`` gave consent (now), once."""
    _ensure(db)
    with db.conn:
        db.conn.execute(
            "UPDATE web_participants SET consent_utc = COALESCE(consent_utc, ?) WHERE participant = ?",
            (_now(), participant),
        )
