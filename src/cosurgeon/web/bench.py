"""How many remote participants one machine serves: N simulated pages against a real ``cosurgeon web serve``.

For each N, a fresh server (its own process and database, on a free loopback port) and N participants. Each page is
a WebSocket client in this process (asyncio), which does what the browser page does: ``ready``, its input state
every 20 ms, each ping answered at once. All N play their first two trials at the same time: the simulation
protocol's training trial (FC, no agent) and then their first test trial (SUP or SEG-S by their block order: the
agent and its reference-path planner in the loop). The numbers are the server's own measurements, as stored with
every remote trial, and the frames each page received:

- tick work [ms]: from the operator's read to the frame's hand-off, per tick (the loop's budget is 20 ms);
- tick period p99 [ms]: the time between two ticks' reads (50 Hz is 20 ms);
- frames/s: frames a page received over the trial;
- round-trip latency p50/p99 [ms]: ping to its echo, on loopback.

N "fits" when every trial's tick work p99 is within the budget and every page received at least 95 % of 50 frames/s.
The clients run on the same cores as the server, so the figures are a lower bound for a server on its own machine.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

from cosurgeon.errors import CosurgeonError, require

__all__ = ["bench_web"]


def _start(db: Path, seconds: float, max_sessions: int) -> tuple[subprocess.Popen[str], str]:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "web", "serve", "--db", str(db), "--protocol", "simulation",
           "--host", "127.0.0.1", "--port", "0", "--time-limit", str(seconds),
           "--max-sessions", str(max_sessions)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    assert proc.stdout is not None
    url = None
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.strip())
        if line.startswith("experimenter: "):
            url = line.split(" ", 1)[1].strip()
        if line.startswith("serving "):
            break
    if url is None:
        proc.kill()
        raise CosurgeonError("the study server did not start: " + " | ".join(lines[-3:]))
    m = re.match(r"(http://[^/]+)/experimenter\?token=(.+)$", url)
    assert m is not None
    return proc, m.group(1) + "|" + m.group(2)


def _post(url: str, body: dict[str, Any], token: str | None = None) -> Any:
    headers = {"Content-Type": "application/json", **({"X-Experimenter-Token": token} if token else {})}
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST", headers=headers)
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


async def _page(ws_url: str, keys: str) -> dict[str, Any]:
    """One trial as a page plays it; returns the server's ``trial_end`` and the frames received."""
    import websockets

    frames: list[float] = []
    async with websockets.connect(ws_url, open_timeout=60, max_size=2**20) as ws:
        hello = json.loads(await ws.recv())
        assert hello["type"] == "hello", hello
        await ws.send(json.dumps({"type": "ready"}))
        state: dict[str, Any] = {"seq": 0, "echo": None}

        async def send() -> None:
            msg: dict[str, Any] = {"type": "input", "seq": state["seq"], "keys": keys, "jaw": 0}
            if state["echo"] is not None:
                msg["echo"], state["echo"] = state["echo"], None
            state["seq"] += 1
            await ws.send(json.dumps(msg))

        async def every_20ms() -> None:
            while True:
                await send()
                await asyncio.sleep(0.02)

        ticker = asyncio.create_task(every_20ms())
        end: dict[str, Any] = {}
        try:
            async for raw in ws:
                msg = json.loads(raw)
                if msg["type"] == "frame":
                    frames.append(time.perf_counter())
                    if "ping" in msg:
                        state["echo"] = msg["ping"]
                        await send()
                elif msg["type"] == "trial_end":
                    end = msg
                    break
        finally:
            ticker.cancel()
    span = frames[-1] - frames[0] if len(frames) > 1 else 0.0
    end["frames_received"] = len(frames)
    end["frames_per_s"] = (len(frames) - 1) / span if span > 0 else 0.0
    return end


async def _round(base: str, tokens: list[str]) -> list[dict[str, Any]]:
    ws_base = base.replace("http://", "ws://")
    return list(await asyncio.gather(*(_page(f"{ws_base}/ws/p/{t}", "D") for t in tokens)))


def _one_n(n: int, seconds: float, workdir: Path) -> dict[str, Any]:
    proc, joined = _start(workdir / f"bench_n{n}.db", seconds, max(n, 1))
    base, token = joined.split("|", 1)
    try:
        invited = _post(f"{base}/api/experimenter/invite", {"n": n}, token)["invited"]
        tokens = [row["link"].rsplit("/", 1)[1] for row in invited]
        for t in tokens:
            _post(f"{base}/api/p/{t}/consent", {})
        trials: list[dict[str, Any]] = []
        for _ in range(2):  # the training trial (FC), then the first test trial (SUP or SEG-S)
            trials += asyncio.run(_round(base, tokens))
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
    if not all(t.get("stored") for t in trials):
        bad = next(t for t in trials if not t.get("stored"))
        raise CosurgeonError(f"a benchmark trial was not stored with {n} pages: {bad.get('message')}")
    tick_p99 = [t["timing"]["tick_p99_ms"] for t in trials]
    period_p99 = [t["timing"]["period_p99_ms"] for t in trials]
    fps = [t["frames_per_s"] for t in trials]
    rtt50 = [t["network"]["rtt_p50_ms"] for t in trials if t["network"]["rtt_p50_ms"] is not None]
    rtt99 = [t["network"]["rtt_p99_ms"] for t in trials if t["network"]["rtt_p99_ms"] is not None]
    budget = trials[0]["timing"]["budget_ms"]
    return {
        "n": n,
        "trials": len(trials),
        "modes": sorted({str(t.get("mode", "?")) for t in trials}),
        "tick_p99_ms_worst": max(tick_p99),
        "tick_p50_ms_median": float(np.median([t["timing"]["tick_p50_ms"] for t in trials])),
        "period_p99_ms_worst": max(period_p99),
        "ticks_over_budget": int(sum(t["timing"]["over_budget"] for t in trials)),
        "frames_per_s_min": min(fps),
        "frames_per_s_median": float(np.median(fps)),
        "rtt_p50_ms_median": float(np.median(rtt50)) if rtt50 else None,
        "rtt_p99_ms_worst": max(rtt99) if rtt99 else None,
        "dropped_frames": int(sum(t["network"]["dropped_frames"] for t in trials)),
        "late_ticks": int(sum(t["network"]["late_ticks"] for t in trials)),
        "fits": max(tick_p99) <= budget and min(fps) >= 0.95 * 1000.0 / budget,
    }


def bench_web(ns: tuple[int, ...] = (1, 2, 4, 8), seconds: float = 8.0) -> dict[str, Any]:
    """Run the benchmark for each N in ``ns`` with trials of ``seconds`` [s]; see the module docstring.

    Returns:
        ``{"rounds": [per-N results], "largest_fitting_n", "budget_ms", "seconds", "load_before"}``; the load
        average before the run says whether another job shared the cores.
    """
    require("websockets", "web", what="the web benchmark")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    rounds = []
    with tempfile.TemporaryDirectory(prefix="cosurgeon-bench-web-") as tmp:
        for n in ns:
            rounds.append(_one_n(int(n), seconds, Path(tmp)))
    largest = 0
    for r in sorted(rounds, key=lambda r: int(r["n"])):
        if not r["fits"]:
            break
        largest = int(r["n"])
    return {
        "rounds": rounds,
        "largest_fitting_n": largest,
        "budget_ms": 20.0,
        "seconds": seconds,
        "cpus": os.cpu_count(),
        "load_before": [round(v, 2) for v in load],
    }
