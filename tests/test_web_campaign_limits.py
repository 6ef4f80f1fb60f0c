"""Campaigns a client cannot pile up: each one is a process that may run for an hour, so the
server runs at most RUNNING_CAMPAIGNS at once, and a running one is never forgotten (it
stays cancellable, and shutdown still kills it)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from test_web_jobs import make_client, planned, scene_of, wait_for

from microdex.web import create_app
from microdex.web.state import RUNNING_CAMPAIGNS, Store

LONG = {"trials": 400, "vary": {"friction": {"dist": "uniform", "low": 0.26, "high": 0.32}}}


def test_at_most_running_campaigns_at_once_then_a_freed_slot_is_used(tmp_path: Path) -> None:
    """Every POST started a process of its own: a client could start hundreds."""
    c = make_client(tmp_path)
    body = {"scene": scene_of(c), "campaign": LONG, "plan_id": planned(c)}
    with ThreadPoolExecutor(RUNNING_CAMPAIGNS + 2) as pool:
        answers = list(pool.map(lambda _: c.post("/api/campaigns", json=body),
                                range(RUNNING_CAMPAIGNS + 2)))
    started = [r.json() for r in answers if r.status_code == 200]
    refused = [r for r in answers if r.status_code != 200]
    assert len(started) == RUNNING_CAMPAIGNS, [r.text for r in answers]
    for r in refused:
        assert r.status_code == 503
        assert f"{RUNNING_CAMPAIGNS} campaigns are running" in r.json()["error"]
    for job in started:
        c.post(f"/api/campaigns/{job['id']}/cancel")
    for job in started:
        wait_for(lambda j=job: c.get(f"/api/campaigns/{j['id']}").json()["status"]
                 != "running")
    short: dict[str, Any] = {**body, "campaign": {**LONG, "trials": 2}}
    job = wait_for(lambda: (r := c.post("/api/campaigns", json=short)).status_code == 200
                   and r.json())
    end = wait_for(lambda: (j := c.get(f"/api/campaigns/{job['id']}").json())["status"]
                   != "running" and j)
    assert end["status"] == "completed" and end["progress"]["done"] == 2


def test_a_refused_campaign_gives_its_slot_back(tmp_path: Path) -> None:
    c = make_client(tmp_path)
    for _ in range(RUNNING_CAMPAIGNS + 1):
        r = c.post("/api/campaigns", json={"scene": scene_of(c), "campaign": {"trials": 0}})
        assert r.status_code == 422 and "campaign.trials" in r.json()["error"], r.text


def test_a_store_never_drops_what_it_must_keep() -> None:
    store: Store[str] = Store("x", 3, keep=lambda v: v.startswith("busy"))
    busy = store.add("busy 0")
    for i in range(10):
        store.add(f"done {i}")
    assert store.get(busy) == "busy 0"
    assert store.values() == ["busy 0", "done 8", "done 9"]
    for i in range(1, 5):
        store.add(f"busy {i}")
    assert store.values() == [f"busy {i}" for i in range(5)]  # over capacity: all kept


def test_the_apps_campaign_store_keeps_every_running_campaign() -> None:
    """The 17th campaign pushed out the first while it still ran: no cancel could reach
    it, and shutdown (which kills the stored ones) left its process running."""
    campaigns = create_app().state.web.campaigns
    running = campaigns.add(SimpleNamespace(status="running"))
    for _ in range(40):
        campaigns.add(SimpleNamespace(status="completed"))
    assert campaigns.get(running).status == "running"
    assert len(campaigns.values()) == campaigns.capacity
