#!/usr/bin/env python
"""The same starts in the env and deployed: an agent trained at the loop's rate, from the start seeds that
``cosurgeon evaluate deployed`` uses, once in its training env (``PegTransferEnv(decision_ticks=...)``) and once alone
in the 50 Hz shared-control loop (SUP, idle operator), with the same time limit. Prints per condition how many starts
succeed in each and on how many the two differ (the issue's "agree within their sampling error": here they agree
start for start, so the only difference between the two commands' numbers is their start sets).

    PYTHONPATH=src python scripts/env-vs-deployed.py tgail --n 200 [--seed 0] [--time-limit 60]
"""

from __future__ import annotations

import argparse
import json

from cosurgeon.agents.registry import load_policy, shared_control_agent
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.envs.rollout import rollout
from cosurgeon.trial.deployed import agent_alone_trial
from cosurgeon.trial.log import success


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("agent")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--conditions", default="close-none,far-none")
    a = ap.parse_args()
    policy = load_policy(a.agent)
    rate = getattr(policy, "rate", {})
    cfg = SharedControlConfig(time_limit=a.time_limit)
    out = {}
    for cond in a.conditions.split(","):
        target, obstacle = cond.split("-")
        env = PegTransferEnv(target=target, obstacle=obstacle, time_limit=a.time_limit, **rate)
        agent = shared_control_agent(a.agent, cfg)
        env_ok = loop_ok = differ = 0
        for i in range(a.n):
            s = a.seed * 100003 + i
            r = rollout(env, load_policy(a.agent), seed=s)
            t = agent_alone_trial(agent, target, obstacle, s, cfg)
            e, d = r.clean, success(t)
            env_ok += e
            loop_ok += d
            differ += e != d
        out[cond] = {
            "starts": a.n,
            "env_successes": env_ok,
            "deployed_successes": loop_ok,
            "starts_that_differ": differ,
        }
    print(json.dumps({"agent": a.agent, "rate": rate, "time_limit": a.time_limit, "conditions": out}))


if __name__ == "__main__":
    main()
