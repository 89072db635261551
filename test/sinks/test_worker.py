"""The handover to the recorder's and the view's processes: batches keep their meaning."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from pendimpact_ros.core import records as R
from pendimpact_ros.sinks.worker import coalesce_outputs, Handover, LocalClient


def _output(rows: float, *rest: object) -> tuple[object, ...]:
    samples = np.full((1, R.NS), rows)
    return ('output', samples, np.empty((0, R.NE)), *rest)


def test_adjacent_outputs_merge_in_order() -> None:
    items = [_output(1.0), _output(2.0), _output(3.0)]
    merged = coalesce_outputs(items)
    assert len(merged) == 1
    assert merged[0][1][:, 0].tolist() == [1.0, 2.0, 3.0]


def test_a_command_a_new_parameter_set_or_episode_splits_the_batch() -> None:
    flat = {'absorber.restitution': 0.6}
    items = [
        _output(1.0, flat, 0), _output(2.0, None, 0),      # merge: nothing new
        ('command', 'excitation', [0.5, 1.2], 0.02),        # stays between them
        _output(3.0, None, 0),
        _output(4.0, {'absorber.restitution': 0.7}, 0),     # a new set: its own batch
        _output(5.0, None, 1),                              # a new episode: its own batch
    ]
    merged = coalesce_outputs(items)
    assert [m[0] for m in merged] == ['output', 'command', 'output', 'output', 'output']
    assert merged[0][1][:, 0].tolist() == [1.0, 2.0] and merged[0][3] == flat
    assert merged[2][1][:, 0].tolist() == [3.0]
    assert merged[3][3] == {'absorber.restitution': 0.7}
    assert merged[4][4] == 1
    # Nothing lost or reordered.
    rows = [float(v) for m in merged if m[0] == 'output' for v in m[1][:, 0]]
    assert rows == [1.0, 2.0, 3.0, 4.0, 5.0]


class _Sink:
    """A child's sink that notes what it is given."""

    def __init__(self) -> None:
        self.batches: list[list[tuple[Any, ...]]] = []
        self.closed = False

    def handle(self, items: Sequence[tuple[Any, ...]]) -> None:
        self.batches.append(list(items))

    def timeout(self) -> float | None:
        return None

    def tick(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def test_handover_holds_items_until_the_interval_has_passed() -> None:
    sink = _Sink()
    handover = Handover(LocalClient(sink), interval=3600.0)
    handover.put(('a',))
    handover.put(('b',))
    assert sink.batches == []
    handover.hand_over()
    handover.hand_over()                    # nothing queued: nothing sent
    assert sink.batches == [[('a',), ('b',)]]
    handover.put(('c',))
    handover.close()
    assert sink.batches[-1] == [('c',)] and sink.closed


def test_handover_with_no_interval_sends_every_item_at_once() -> None:
    sink = _Sink()
    handover = Handover(LocalClient(sink), interval=0.0)
    handover.put(('a',))
    handover.put(('b',))
    assert sink.batches == [[('a',)], [('b',)]]
