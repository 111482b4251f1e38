"""The kernel's warm-up: its call graph, the schedule over worker processes, the scopes, the background warm-up
that ``idapbc run`` starts while it designs, and the CLI flags."""

import io
import json
import os
import subprocess
import sys
import threading
import time

import pytest

from idapbc.sim import _warmup


def test_the_call_graph_is_read_from_the_code_and_ordered_callees_first():
    graph = _warmup.kernel_graph()
    name = {k.rsplit(":", 1)[1]: k for k in graph}
    below = {c.rsplit(":", 1)[1] for c in _warmup._closure(graph, graph[name["run_one"]])}
    assert {"stages853", "_stage", "error853", "initial_step", "record"} <= below  # called, or called by a callee
    assert name["run_one"] in graph[name["run_one_f"]] and name["lane_group"] in graph[name["lanes_batch"]]
    order = list(graph)
    for node, callees in graph.items():  # callees first, as numba needs them
        assert all(order.index(c) < order.index(node) for c in callees), node


def test_the_run_scope_is_closed_under_calls_and_leaves_the_batch_drivers_out():
    graph = _warmup.kernel_graph()
    run = _warmup.scope_functions("run")
    assert set(run) <= set(graph) and len(run) < len(graph)
    for node in run:
        assert set(graph[node]) <= set(run), node
    short = {k.rsplit(":", 1)[1] for k in run}
    assert {"run_one_f", "outputs_at_f", "sample_errors", "make_functions"} <= short
    # a smooth law's first run compiles neither the batch drivers nor the Filippov driver ("all" has them)
    assert not short & {"run_batch", "lanes_batch", "lane_group", "run_filippov_f", "run_filippov"}
    everything = {k.rsplit(":", 1)[1] for k in _warmup.scope_functions("all")}
    assert {"run_filippov_f", "lane_group"} <= everything
    assert _warmup.scope_functions("all") == list(graph)


def test_the_plan_waits_for_callees_and_starts_the_longest_chain_first():
    graph = {"a": (), "b": (), "c": ("a",), "d": ("c",), "e": ("b",)}
    cost = {"a": 1.0, "b": 5.0, "c": 1.0, "d": 10.0, "e": 1.0}
    # a heads a -> c -> d (12), b heads b -> e (6): a first although b costs more by itself
    assert _warmup.plan(graph, cost, set(), set()) == ["a", "b"]
    assert _warmup.plan(graph, cost, set(), {"a"}) == ["b"]
    assert _warmup.plan(graph, cost, {"a"}, {"b"}) == ["c"]
    assert _warmup.plan(graph, cost, {"a", "b", "c"}, set()) == ["d", "e"]
    assert _warmup.plan(graph, cost, set(graph), set()) == []


def _simulate_schedule(graph, cost, jobs):
    """Run the plan as the warm-up does, with virtual time: the finish time of the last function."""
    done, running, now = set(), {}, 0.0
    while len(done) < len(graph):
        for n in _warmup.plan(graph, cost, done, set(running))[: jobs - len(running)]:
            running[n] = now + cost[n]
        n = min(running, key=running.get)
        now = running.pop(n)
        done.add(n)
    return now


def test_two_jobs_shorten_the_kernel_schedule_by_its_own_cost_estimates():
    keys = _warmup.scope_functions("run")
    full = _warmup.kernel_graph()
    graph = {k: tuple(c for c in full[k] if c in keys) for k in keys}
    cost = {k: _warmup._cost(k) for k in keys}
    one, two = _simulate_schedule(graph, cost, 1), _simulate_schedule(graph, cost, 2)
    assert one == pytest.approx(sum(cost.values()))
    assert two < 0.85 * one  # the leaves in parallel, the batch-free tail beside run_one


def test_warmup_in_worker_processes_loads_the_cached_kernel_and_reports_it(tmp_path):
    """A first warm-up (no stamp in a new cache directory) in two spawned workers: numba's cache is warm here, so
    the workers load and the scope's entries are loaded after them."""
    env = dict(os.environ, IDAPBC_CACHE_DIR=str(tmp_path))
    cmd = [sys.executable, "-m", "idapbc", "warmup", "--scope", "run", "--jobs", "2", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["scope"] == "run" and info["jobs"] == 2 and "2 worker processes" in info["state"]
    assert info["functions"] == len(_warmup.scope_functions("run"))
    assert (tmp_path / os.path.basename(info["stamp"])).is_file()
    again = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert again.returncode == 0 and json.loads(again.stdout)["state"] == "loaded from numba's cache"


def test_warmup_jobs_must_be_positive():
    proc = subprocess.run([sys.executable, "-m", "idapbc", "warmup", "--jobs", "0"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "--jobs 0" in proc.stderr and "Traceback" not in proc.stderr


def test_a_background_warmup_is_awaited_with_its_progress(monkeypatch):
    """``idapbc run`` starts the warm-up in the background; the loop waits for it, saying how far it is."""
    monkeypatch.setattr(_warmup, "_BACKGROUND", None)
    monkeypatch.setattr(_warmup, "_compiled", lambda scope: False)
    monkeypatch.setattr(_warmup, "_loaded", lambda: False)
    release = threading.Event()

    def fake(stream, progress, scope, observer, cancel):
        for name in ("a", "b", "c"):
            observer(name)
            release.wait(5)
            observer(None)

    monkeypatch.setattr(_warmup, "warm_kernel", fake)
    monkeypatch.setattr(_warmup, "scope_functions", lambda scope: ["m:a", "m:b", "m:c"])
    assert _warmup.start_background("run", jobs=2)
    assert not _warmup.start_background("run", jobs=2)  # one at a time
    out = io.StringIO()
    threading.Timer(0.3, release.set).start()
    start = time.perf_counter()
    _warmup.await_kernel(out)
    assert time.perf_counter() - start >= 0.25 and not _warmup._BACKGROUND.thread.is_alive()
    text = out.getvalue()
    assert "waiting for the simulation kernel's first compile" in text and "/3 functions done" in text
    assert "\r" not in text  # not a terminal: one plain line


def test_no_background_warmup_on_one_core_or_when_compiled(monkeypatch):
    monkeypatch.setattr(_warmup, "_BACKGROUND", None)
    monkeypatch.setattr(_warmup, "_compiled", lambda scope: False)
    monkeypatch.setattr(_warmup, "_loaded", lambda: False)
    assert not _warmup.start_background("run", jobs=1)
    monkeypatch.setattr(_warmup, "_compiled", lambda scope: True)
    assert not _warmup.start_background("run", jobs=2)
    assert _warmup._BACKGROUND is None


def test_the_run_summary_is_its_head_and_its_tail():
    from idapbc.cli._main import summary, summary_head, summary_tail
    from idapbc.scenarios import load_scenario

    sc = load_scenario("ball-beam")
    traj = sc.run()
    cert = sc.certificate.summary()
    assert summary(traj, cert) == summary_head(sc.name, sc.source, sc.description, cert) + "\n" + summary_tail(traj)
    assert summary_tail(traj).startswith("closed loop:")


def test_warmup_jobs_from_the_environment(monkeypatch):
    monkeypatch.setenv("IDAPBC_WARMUP_JOBS", "3")
    assert _warmup.default_jobs() == 3
    monkeypatch.setenv("IDAPBC_WARMUP_JOBS", "1")
    monkeypatch.setattr(_warmup, "_BACKGROUND", None)
    monkeypatch.setattr(_warmup, "_compiled", lambda scope: False)
    monkeypatch.setattr(_warmup, "_loaded", lambda: False)
    assert not _warmup.start_background("run")  # one job: the kernel compiles in the process, at first use
    for bad in ("0", "two"):
        monkeypatch.setenv("IDAPBC_WARMUP_JOBS", bad)
        with pytest.raises(ValueError, match="IDAPBC_WARMUP_JOBS"):
            _warmup.default_jobs()


def test_the_cold_start_benchmark_checks_its_arguments():
    script = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "bench_cold_start.py")
    proc = subprocess.run([sys.executable, script, "--repeat", "0"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--repeat must be at least 1" in proc.stderr
