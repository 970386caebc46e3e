"""The tests' own toolkit (tests/support): the one wait, the process harness, the one stop."""

from __future__ import annotations

import asyncio
import signal
import sys
import time

import pytest

from tests.support.procs import Child, PortTaken, on_a_free_port, run, start, stop
from tests.support.wait import eventually, eventually_async


def test_eventually_returns_the_first_truthy_value() -> None:
    tries = iter([0, None, "", 7, 8])
    assert eventually(lambda: next(tries), 5.0, "a number") == 7


def test_eventually_names_what_it_waited_for_and_what_was_seen_at_the_deadline() -> None:
    t0 = time.monotonic()
    with pytest.raises(AssertionError, match=r"timed out after 0.1 s waiting for the door: it is shut"):
        eventually(lambda: False, 0.1, "the door", detail=lambda: "it is shut")
    assert time.monotonic() - t0 >= 0.1


def test_eventually_tries_once_more_at_the_deadline_and_calls_between_instead_of_sleeping() -> None:
    calls: list[str] = []
    state = {"open": False}

    def between() -> None:
        calls.append("between")
        time.sleep(0.06)
        state["open"] = True  # reached just as the deadline passes
    assert eventually(lambda: state["open"], 0.05, "open", between=between)
    assert calls == ["between"]


def test_eventually_async_awaits_a_coroutine_predicate() -> None:
    n = {"k": 0}

    async def ready() -> bool:
        n["k"] += 1
        return n["k"] >= 3

    assert asyncio.run(eventually_async(ready, 5.0, "three tries")) is True
    with pytest.raises(AssertionError, match="never"):
        asyncio.run(eventually_async(lambda: 0, 0.05, "never"))


@pytest.mark.e2e
def test_a_child_that_lost_the_bind_race_is_started_again_on_another_port() -> None:
    ports: list[int] = []
    code = "import sys; print('udp 127.0.0.1:%s is in use' % sys.argv[1], file=sys.stderr); sys.exit(2)"

    def attempt(port: int) -> int:
        ports.append(port)
        if len(ports) == 1:  # the first port was taken before the child could bind it
            run([sys.executable, "-c", code, str(port)], timeout_s=30)
        return port

    assert on_a_free_port(attempt) == ports[-1] and len(ports) == 2
    with pytest.raises(PortTaken):
        on_a_free_port(lambda port: run([sys.executable, "-c", code, str(port)], timeout_s=30), attempts=2)


@pytest.mark.e2e
def test_start_waits_for_the_ready_line_and_reads_the_port_from_it() -> None:
    with start([sys.executable, "-u", "-c", "import time; print('x listening on 127.0.0.1:4711,'); time.sleep(60)"],
               ready=r"listening on [^\s:]+:(?P<port>\d+),") as child:
        assert child.port == 4711 and child.poll() is None
    assert child.returncode == -signal.SIGTERM  # stopped on the way out
    with pytest.raises(AssertionError, match=r"exited \(3\) before"):
        start([sys.executable, "-c", "import sys; print('no'); sys.exit(3)"], ready="never printed")


@pytest.mark.e2e
def test_stop_kills_what_ignores_sigterm_after_the_grace() -> None:
    code = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('up', flush=True); time.sleep(60)"
    stubborn = Child([sys.executable, "-c", code])
    stubborn.wait_line("^up$")
    stop(stubborn, grace_s=0.2)
    assert stubborn.returncode == -signal.SIGKILL
