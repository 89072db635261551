"""The node's sink fan-out: every sink gets everything, a broken one is dropped, close once."""

from __future__ import annotations

from typing import Any

import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import ImpactEvents, Output, Samples
from pendimpact_ros.sinks.fanout import SinkFanout
from pendimpact_ros.sinks.worker import SinkStatus


class Keeper:
    """A sink that keeps what it is given; ``fail`` makes its on_output raise."""

    def __init__(self, fail: bool = False) -> None:
        self.fail = fail
        self.got: list[tuple[str, Any]] = []
        self.closed = 0

    def on_output(self, output: Output, params: Params, episode: int) -> None:
        if self.fail:
            raise OSError('disk full')
        self.got.append(('output', episode))

    def on_command(self, topic: str, message: Any, sim_time: float) -> None:
        self.got.append((topic, sim_time))

    def close(self) -> None:
        self.closed += 1


class Publishing(Keeper):
    """A sink that takes what the node publishes besides its output, too."""

    def on_published(self, topic: str, message: Any, sim_time: float) -> None:
        self.got.append((f'published {topic}', sim_time))


def output() -> Output:
    return Output(Samples(np.zeros((1, R.NS))), ImpactEvents(np.zeros((0, R.NE))))


def test_every_sink_gets_everything_and_a_broken_one_is_dropped_with_a_word() -> None:
    errors: list[str] = []
    fanout = SinkFanout(errors.append)
    plain, broken, publishing = Keeper(), Keeper(fail=True), Publishing()
    for sink in (plain, broken, publishing):
        fanout.add(sink)
    fanout.command('~/pause', object(), 1.5)
    fanout.output(output(), Params(), 2)
    fanout.published('/diagnostics', object(), 1.5)
    assert plain.got == [('~/pause', 1.5), ('output', 2)]
    assert publishing.got == [('~/pause', 1.5), ('output', 2), ('published /diagnostics', 1.5)]
    assert broken.got == [('~/pause', 1.5)]
    assert broken not in fanout and plain in fanout
    assert errors == ['Keeper failed and was removed: disk full']
    fanout.close()
    fanout.close()
    assert (plain.closed, publishing.closed, broken.closed) == (1, 1, 0)


class Reporting(Keeper):
    """A sink that says how it keeps up."""

    def status(self) -> SinkStatus:
        return SinkStatus(name='recorder', behind=2.0)


def test_the_sinks_that_report_a_status_give_it_and_a_dropped_one_no_longer() -> None:
    fanout = SinkFanout([].append)
    reporting, broken = Reporting(), Reporting(fail=True)
    for sink in (Keeper(), reporting, broken):
        fanout.add(sink)
    assert fanout.statuses() == [SinkStatus(name='recorder', behind=2.0)] * 2
    fanout.output(output(), Params(), 0)
    assert broken not in fanout
    assert fanout.statuses() == [reporting.status()]
