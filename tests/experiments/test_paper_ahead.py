"""The reproduction's runs computed ahead in worker processes: the same results to the bit, and a
plan that covers every run the study makes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from twolink_mj.errors import SimulationDiverged
from twolink_mj.experiments.paper import reproduce
from twolink_mj.experiments.paper.ahead import RunsAhead
from twolink_mj.experiments.paper.runs import paper_config
from twolink_mj.runs.config import RunConfig, RunResult, execute


def _same(a: RunResult, b: RunResult) -> None:
    assert a.config == b.config
    for field in dataclasses.fields(a.trajectory):
        x, y = getattr(a.trajectory, field.name), getattr(b.trajectory, field.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=field.name)
        else:
            assert x == y, field.name
    # assert_equal: a joint that never settles has a NaN settling time on both sides.
    np.testing.assert_equal(dataclasses.asdict(a.metrics), dataclasses.asdict(b.metrics))
    np.testing.assert_array_equal(a.q_linear, b.q_linear)
    np.testing.assert_array_equal(a.qdot_linear, b.qdot_linear)


def test_a_run_ahead_equals_the_run_here_bit_for_bit():
    configs = [
        paper_config(4.0, 10.0, duration=0.4),
        paper_config(1.0, 9.81, duration=0.3, hold="torque", control_every=10),
    ]
    with RunsAhead(configs, workers=2) as run:
        ahead = [run(c) for c in configs]
        unplanned = paper_config(8.0, 10.0, duration=0.2)
        here = run(unplanned)
        assert run.misses == 1  # run in this process, as execute would
    for config, result in zip(configs, ahead, strict=True):
        _same(result, execute(config))
    _same(here, execute(unplanned))


def test_a_run_no_worker_has_started_is_taken_here_with_the_same_result():
    # One worker besides this process, working from the longest down; the pool starts at most
    # three (the worker's and two queued), so the shortest, asked for at once, is not started
    # until the first two are done (70 ms of runs): this process runs it instead of waiting.
    configs = [paper_config(4.0, 10.0, duration=d) for d in (2.0, 1.5, 1.0, 0.5, 0.1)]
    with RunsAhead(configs, workers=2) as run:
        taken = run(configs[-1])
        assert run.taken == 1 and run.misses == 0
        ahead = [run(c) for c in configs[:-1]]
    _same(taken, execute(configs[-1]))
    for config, result in zip(configs, ahead, strict=False):
        _same(result, execute(config))


def test_while_a_worker_finishes_a_run_this_process_runs_the_shortest_not_started():
    # The pool starts at most three at a time (the worker's and two queued): while this
    # process waits for the first (10 s of torque hold, about 0.1 s), it runs at least the
    # last two, shortest first.
    long = paper_config(4.0, 10.0, duration=10.0, hold="torque")
    configs = [long, *(paper_config(4.0, 10.0, duration=d) for d in (0.3, 0.2, 0.1, 0.05))]
    with RunsAhead(configs, workers=2) as run:
        run(long)
        taken = run.taken
        assert taken >= 2 and run.misses == 0
        here = {c: run(c) for c in configs[-2:]}
        assert run.taken == taken  # already run, not again
    for config, result in here.items():
        _same(result, execute(config))


def test_a_run_that_fails_while_taken_early_fails_where_it_is_asked_for():
    long = paper_config(4.0, 10.0, duration=10.0, hold="torque")
    diverging = paper_config(1e6, 10.0, duration=0.05)  # k1 = 1e12: a huge torque at once
    configs = [long, *(paper_config(4.0, 10.0, duration=d) for d in (0.3, 0.2)), diverging]
    with RunsAhead(configs, workers=2) as run:
        run(long)  # meanwhile this process ran the diverging config, and kept its error
        assert run.taken >= 1
        with pytest.raises(SimulationDiverged, match="huge value in CTRL"):
            run(diverging)


def test_one_worker_runs_everything_here():
    config = paper_config(4.0, 10.0, duration=0.2)
    with RunsAhead([config], workers=1) as run:
        _same(run(config), execute(config))
        assert run.misses == 1


def test_the_plan_is_every_run_the_study_makes(monkeypatch):
    # The study with a runner that records what it is asked for, and runs a short stand-in of
    # each (the study only needs results of the right shape here).
    asked: list[RunConfig] = []
    planned: list[RunConfig] = []

    class Recording:
        def __init__(self, configs, *, workers=None):
            planned.extend(configs)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

        def __call__(self, config: RunConfig) -> RunResult:
            asked.append(config)
            return execute(dataclasses.replace(config, duration=0.05))

    monkeypatch.setattr(reproduce, "RunsAhead", Recording)
    reproduce.study()
    assert len(asked) == 28
    assert asked == planned  # the same runs, in the order the study makes them


def test_a_config_asked_for_twice_is_run_once():
    config = paper_config(4.0, 10.0, duration=0.2)
    with RunsAhead([], workers=1) as run:
        first = run(config)
        assert run(config) is first and run.misses == 1
