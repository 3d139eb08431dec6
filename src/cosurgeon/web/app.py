"""The study server: a handful of routes and one WebSocket per trial (Starlette), the trial itself on the server.

Routes (``P`` is a participant's link token, ``E`` the experimenter's):

- ``GET /p/P``: the participant's page; ``GET /api/p/P/state``: where they are
  (:func:`~cosurgeon.web.session.participant_state`); ``POST /api/p/P/consent``; ``POST /api/p/P/form``
  (``{"form_id", "answers"}``); ``WS /ws/p/P``: one trial.
- ``GET /experimenter?token=E``: the experimenter's page; ``GET /api/experimenter/status``, ``POST
  /api/experimenter/invite`` (``{"n"}``), ``POST /api/experimenter/session`` (``{"participant", "state"}``: pause,
  resume, end), ``GET /api/experimenter/export.csv`` and ``export.parquet``: each with ``?token=E`` or the
  ``X-Experimenter-Token`` header.

Without the experimenter's token those answer 403; a participant's route with a wrong token answers 403 (a refused
WebSocket handshake is a 403 too). Nothing lists participants without the experimenter's token: a participant's
routes answer about that participant only.

The trial's WebSocket: the server sends ``hello`` (the slot), the page sends ``ready`` and then its input
(:class:`~cosurgeon.web.operator.InputMessage`) about every 20 ms; the server sends ``scene`` once, a ``frame`` per
tick (a ping in every fifth), and ``trial_end``, then closes. Every message is checked: a binary, oversized
(:attr:`Limits.max_message_bytes`), non-JSON or invalid one closes the connection with code 1003, 1009 or 1007 and
a reason, and stops the trial, which is then not stored; more than :attr:`Limits.messages_per_s` (with a burst of
:attr:`Limits.burst`) closes it with 1008. At most :attr:`Limits.max_sessions` trials run at once (1013 beyond); a
participant's new connection replaces their old one (whose trial stops, not stored).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import time
from dataclasses import dataclass
from importlib import resources
from typing import Annotated, Any

from cosurgeon.errors import ConfigError, CosurgeonError, optional_imports

with optional_imports("web", what="the study server"):
    from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.middleware import Middleware
    from starlette.middleware.base import BaseHTTPMiddleware
    from starlette.requests import Request
    from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.websockets import WebSocket, WebSocketDisconnect

from cosurgeon.study.storage import StudyDB
from cosurgeon.web.access import (
    check_experimenter,
    invite,
    participant_by_token,
    record_consent,
    set_state,
    web_participants,
)
from cosurgeon.web.forms import FormAnswerError, due_form, submit_form
from cosurgeon.web.operator import InputMessage, ReadyMessage
from cosurgeon.web.session import StudySettings, TrialSession, participant_state, progress

__all__ = ["Limits", "StudyServer"]

_STATIC = resources.files("cosurgeon.web") / "static"

_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self' ws: wss:; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
)


@dataclass(frozen=True)
class Limits:
    """What one connection and the server accept."""

    max_sessions: int = 8
    """Trials running at once (each is a 50 Hz loop on this machine: see docs/web-study.md for how many fit)."""
    max_message_bytes: int = 4096
    """The largest WebSocket message [bytes] (an input message is about 100)."""
    messages_per_s: float = 100.0
    """Sustained messages per second per connection (the page sends about 55)."""
    burst: int = 50
    """Messages a connection may send at once beyond the sustained rate."""
    max_body_bytes: int = 65536
    """The largest HTTP request body [bytes]."""

    def __post_init__(self) -> None:
        if self.max_sessions < 1 or self.max_message_bytes < 64 or self.messages_per_s <= 0 or self.burst < 1:
            raise ConfigError("limits must be positive (max_sessions >= 1, max_message_bytes >= 64)")


class _Bucket:
    """A token bucket: ``rate`` tokens per second, at most ``burst`` + ``rate`` held."""

    def __init__(self, rate: float, burst: int) -> None:
        self.rate, self.capacity = rate, burst + rate
        self.tokens, self.at = self.capacity, time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.capacity, self.tokens + (now - self.at) * self.rate)
        self.at = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


_CLIENT_MESSAGE: TypeAdapter[InputMessage | ReadyMessage] = TypeAdapter(
    Annotated[InputMessage | ReadyMessage, Field(discriminator="type")]
)


class _FormAnswers(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    form_id: str = Field(max_length=64)
    answers: list[str] = Field(max_length=64)


class _InviteRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    n: int = Field(ge=1, le=100)


class _SessionRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    participant: int = Field(ge=0)
    state: str = Field(max_length=16)


class _ClosedError(Exception):
    """The connection was closed for a reason (code, reason)."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code, self.reason = code, reason[:120]


def _denied(text: str = "forbidden") -> Response:
    return JSONResponse({"error": text}, status_code=403)


class StudyServer:
    """The served study: its settings, its limits and the trials running now.

    Args:
        settings: the study (database, protocol, seed, agent, shared-control settings).
        limits: what connections may do.
    """

    def __init__(self, settings: StudySettings, limits: Limits | None = None) -> None:
        self.settings = settings
        self.limits = limits or Limits()
        self.sessions: dict[int, TrialSession] = {}
        self.timings: list[dict[str, Any]] = []

    def _db(self) -> StudyDB:
        return StudyDB.open(self.settings.db_path, create=False)

    # ------------------------------------------------------------------ the app
    def app(self) -> Starlette:
        """The ASGI application."""
        routes = [
            Route("/", self.index),
            Route("/p/{token}", self.participant_page),
            Route("/api/p/{token}/state", self.p_state),
            Route("/api/p/{token}/consent", self.p_consent, methods=["POST"]),
            Route("/api/p/{token}/form", self.p_form, methods=["POST"]),
            WebSocketRoute("/ws/p/{token}", self.ws_trial),
            Route("/experimenter", self.experimenter_page),
            Route("/api/experimenter/status", self.e_status),
            Route("/api/experimenter/invite", self.e_invite, methods=["POST"]),
            Route("/api/experimenter/session", self.e_session, methods=["POST"]),
            Route("/api/experimenter/export.{fmt}", self.e_export),
            Mount("/static", StaticFiles(directory=str(_STATIC)), name="static"),
        ]
        return Starlette(routes=routes, middleware=[Middleware(BaseHTTPMiddleware, dispatch=self._headers)])

    async def _headers(self, request: Request, call_next: Any) -> Response:
        """Refuse oversized bodies; set the security headers of every answer."""
        length = request.headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.limits.max_body_bytes):
            return JSONResponse({"error": "request body too large"}, status_code=413)
        response: Response = await call_next(request)
        response.headers["Content-Security-Policy"] = _CSP
        response.headers["Referrer-Policy"] = "no-referrer"  # the links carry tokens
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["X-Frame-Options"] = "DENY"
        response.headers["Cache-Control"] = "no-store"
        return response

    async def _json_body(self, request: Request, model: type[BaseModel]) -> Any:
        body = await request.body()
        if len(body) > self.limits.max_body_bytes:
            raise _ClosedError(413, "request body too large")
        try:
            return model.model_validate_json(body)
        except ValidationError as exc:
            raise _ClosedError(422, f"malformed request: {exc.errors()[0]['msg']}") from None

    # ------------------------------------------------------------------ participant routes
    async def index(self, request: Request) -> Response:
        return HTMLResponse("<!doctype html><title>cosurgeon</title><p>cosurgeon study server. Use your link.</p>")

    def _state(self, token: str) -> dict[str, Any] | None:
        with self._db() as db:
            return participant_state(db, self.settings, token)

    async def participant_page(self, request: Request) -> Response:
        token = request.path_params["token"]
        who = await run_in_threadpool(self._who, token)
        if who is None:
            return HTMLResponse("<!doctype html><title>cosurgeon</title><p>This link is not valid.</p>", 403)
        return FileResponse(str(_STATIC / "participant.html"), media_type="text/html")

    def _who(self, token: str) -> int | None:
        with self._db() as db:
            who = participant_by_token(db, token)
        return None if who is None else who.participant

    async def p_state(self, request: Request) -> Response:
        state = await run_in_threadpool(self._state, request.path_params["token"])
        return _denied() if state is None else JSONResponse(state)

    async def p_consent(self, request: Request) -> Response:
        token = request.path_params["token"]

        def consent() -> dict[str, Any] | None:
            with self._db() as db:
                who = participant_by_token(db, token)
                if who is None:
                    return None
                record_consent(db, who.participant)
                return participant_state(db, self.settings, token)

        state = await run_in_threadpool(consent)
        return _denied() if state is None else JSONResponse(state)

    async def p_form(self, request: Request) -> Response:
        token = request.path_params["token"]
        try:
            body: _FormAnswers = await self._json_body(request, _FormAnswers)
        except _ClosedError as exc:
            return JSONResponse({"error": exc.reason}, status_code=exc.code)

        def submit() -> tuple[int, dict[str, Any]]:
            with self._db() as db:
                who = participant_by_token(db, token)
                if who is None:
                    return 403, {"error": "forbidden"}
                if who.state != "active" or who.consent_utc is None:
                    return 409, {"error": f"the session is {who.state}"}
                form = due_form(db, self.settings.protocol, who.participant, self.settings.tlx)
                if form is None or form.form_id != body.form_id:
                    return 409, {"error": "this form is not due; reload the page"}
                try:
                    submit_form(db, self.settings.protocol, who.participant, form, body.answers)
                except FormAnswerError as exc:
                    return 422, {"error": str(exc)}
                state = participant_state(db, self.settings, token)
                return 200, state or {}

        code, payload = await run_in_threadpool(submit)
        return JSONResponse(payload, status_code=code)

    # ------------------------------------------------------------------ the trial's WebSocket
    async def ws_trial(self, websocket: WebSocket) -> None:
        token = websocket.path_params["token"]
        state = await run_in_threadpool(self._state, token)
        if state is None:
            await websocket.close(code=1008, reason="not a valid link")  # before accept: the handshake gets a 403
            return
        await websocket.accept()
        if state["step"] != "trial":
            await websocket.close(code=4009, reason=f"no trial to run now ({state['step']})")
            return
        p = int(state["participant"])
        old = self.sessions.get(p)
        if old is not None:
            old.stop("replaced by a newer connection")
            await asyncio.to_thread(old.finished.wait, 10.0)
        elif len(self.sessions) >= self.limits.max_sessions:
            await websocket.close(code=1013, reason="the server is full; try again in a few minutes")
            return
        loop = asyncio.get_running_loop()
        wake = asyncio.Event()

        def wake_up() -> None:
            loop.call_soon_threadsafe(wake.set)

        session = TrialSession(self.settings, p, wake_up)
        self.sessions[p] = session
        sender = asyncio.create_task(self._send_loop(websocket, session, wake))
        try:
            await websocket.send_text(json.dumps({"type": "hello", "trial": state}))
            await self._receive_loop(websocket, session)
        except _ClosedError as exc:
            session.stop(exc.reason)
            with contextlib.suppress(Exception):
                await websocket.close(code=exc.code, reason=exc.reason)
        except WebSocketDisconnect:
            session.stop("the page went away")
        finally:
            session.stop("the connection ended")
            if session.thread is None:
                session.finished.set()
            await asyncio.to_thread(session.finished.wait, 30.0)
            wake.set()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(sender, 5.0)
            if self.sessions.get(p) is session:
                del self.sessions[p]
            if session.thread is not None:
                self.timings.append(session.timing())

    async def _receive_loop(self, websocket: WebSocket, session: TrialSession) -> None:
        bucket = _Bucket(self.limits.messages_per_s, self.limits.burst)
        while not session.finished.is_set():
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                raise WebSocketDisconnect(msg.get("code", 1000))
            text = msg.get("text")
            if text is None:
                raise _ClosedError(1003, "text messages only")
            if len(text.encode("utf-8")) > self.limits.max_message_bytes:
                raise _ClosedError(1009, f"message larger than {self.limits.max_message_bytes} bytes")
            if not bucket.take():
                raise _ClosedError(1008, f"too many messages (more than {self.limits.messages_per_s:g} per second)")
            try:
                parsed = _CLIENT_MESSAGE.validate_json(text)
            except ValidationError as exc:
                err = exc.errors()[0]
                where = ".".join(str(x) for x in err.get("loc", ()))
                raise _ClosedError(1007, f"malformed message: {where} {err['msg']}".strip()) from None
            if isinstance(parsed, ReadyMessage):
                session.start()
            else:
                session.operator.receive(parsed)

    async def _send_loop(self, websocket: WebSocket, session: TrialSession, wake: asyncio.Event) -> None:
        try:
            while True:
                await wake.wait()
                wake.clear()
                done = False
                for msg in session.take():
                    await websocket.send_text(json.dumps(msg))
                    done = done or msg["type"] == "trial_end"
                if done:
                    await websocket.close(code=1000, reason="trial over")
                    return
        except Exception:  # the connection went away: the receive loop ends the session
            return

    # ------------------------------------------------------------------ experimenter routes
    def _is_experimenter(self, request: Request) -> bool:
        token = request.query_params.get("token") or request.headers.get("x-experimenter-token")
        with self._db() as db:
            return check_experimenter(db, token)

    async def experimenter_page(self, request: Request) -> Response:
        if not await run_in_threadpool(self._is_experimenter, request):
            return HTMLResponse("<!doctype html><title>cosurgeon</title><p>Forbidden.</p>", 403)
        return FileResponse(str(_STATIC / "experimenter.html"), media_type="text/html")

    def status(self) -> dict[str, Any]:
        """Every remote participant's session state and progress, and the trials running now."""
        with self._db() as db:
            people = []
            for wp in web_participants(db):
                rows = db.trials(wp.participant)
                net = {r["trial_index"]: r for r in db.network(wp.participant)}
                people.append(
                    {
                        "participant": wp.participant,
                        "state": wp.state,
                        "consent": wp.consent_utc is not None,
                        "running": wp.participant in self.sessions,
                        **progress(db, wp.participant),
                        "questionnaires": len(db.questionnaires(wp.participant)),
                        "trials": [
                            {
                                "trial_index": r["trial_index"],
                                "phase": r["phase"],
                                "mode": r["mode"],
                                "status": r["status"],
                                "success": r["success"],
                                "completion_time": r["completion_time"],
                                "rtt_p99_ms": net.get(r["trial_index"], {}).get("rtt_p99_ms"),
                                "dropped_frames": net.get(r["trial_index"], {}).get("dropped_frames"),
                            }
                            for r in rows
                        ],
                    }
                )
            meta = db.meta()
        return {"protocol": meta.get("protocol"), "seed": meta.get("seed"), "participants": people}

    async def e_status(self, request: Request) -> Response:
        if not await run_in_threadpool(self._is_experimenter, request):
            return _denied()
        return JSONResponse(await run_in_threadpool(self.status))

    async def e_invite(self, request: Request) -> Response:
        if not await run_in_threadpool(self._is_experimenter, request):
            return _denied()
        try:
            body: _InviteRequest = await self._json_body(request, _InviteRequest)
        except _ClosedError as exc:
            return JSONResponse({"error": exc.reason}, status_code=exc.code)
        base = str(request.base_url).rstrip("/")

        def add() -> list[dict[str, Any]]:
            with self._db() as db:
                return [{"participant": i.participant, "link": i.link(base)} for i in invite(db, body.n)]

        return JSONResponse({"invited": await run_in_threadpool(add)})

    async def e_session(self, request: Request) -> Response:
        if not await run_in_threadpool(self._is_experimenter, request):
            return _denied()
        try:
            body: _SessionRequest = await self._json_body(request, _SessionRequest)
        except _ClosedError as exc:
            return JSONResponse({"error": exc.reason}, status_code=exc.code)

        def change() -> None:
            with self._db() as db:
                set_state(db, body.participant, body.state)

        try:
            await run_in_threadpool(change)
        except ConfigError as exc:
            return JSONResponse({"error": str(exc)}, status_code=422)
        running = self.sessions.get(body.participant)
        if running is not None and body.state != "active":
            running.stop(f"the experimenter set the session to {body.state}")
        return JSONResponse({"participant": body.participant, "state": body.state})

    async def e_export(self, request: Request) -> Response:
        if not await run_in_threadpool(self._is_experimenter, request):
            return _denied()
        fmt = request.path_params["fmt"]
        if fmt not in ("csv", "parquet"):
            return JSONResponse({"error": "export.csv or export.parquet"}, status_code=404)

        def export() -> bytes:
            from cosurgeon.study.export import export_frame

            frame = export_frame(self.settings.db_path)
            buf = io.BytesIO()
            if fmt == "csv":
                buf.write(frame.to_csv(index=False).encode("utf-8"))
            else:
                frame.to_parquet(buf, index=False)
            return buf.getvalue()

        try:
            data = await run_in_threadpool(export)
        except CosurgeonError as exc:
            return JSONResponse({"error": str(exc)}, status_code=409)
        media = "text/csv" if fmt == "csv" else "application/vnd.apache.parquet"
        name = f"{self.settings.db_path.stem}_trials.{fmt}"
        return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})
