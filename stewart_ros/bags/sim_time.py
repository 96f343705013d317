"""Bag times on the simulation clock: each message's publication mapped to simulated time through the
/clock messages, whatever order the recorder's callbacks take them in. No ROS import: the recorder
(stewart_ros.ros.bag_recorder) gives it the middleware's source timestamps.

Every message carries the time its publisher wrote it (rmw's ``source_timestamp``, ns of the
publishing machine's system clock), /clock messages too. The /clock messages give simulated time
against that clock at their points; a message published between two of them is logged at the
linear interpolation between them, the simulated time at its publication. A message is held until a
/clock published after it has arrived (the simulator publishes a step's state just before that
step's /clock, so a state is logged at its own stamp), and written then, in publication order. Before
the first /clock every message is held. A message published before the first /clock (a latched one,
published before the recorder started) is logged at the first /clock's time. One published after the
last /clock (at a stop, or when no /clock has come for HOLD_LIMIT_NS) is extrapolated at the clock's
rate over the last RATE_WINDOW_NS, by at most EXTRAPOLATION_LIMIT_NS of the publisher's clock.
"""

from __future__ import annotations

import bisect
import heapq
import itertools
from typing import Any

# ns of the publisher's clock a message may lie beyond the last /clock and still be placed at the
# simulation clock's rate; beyond that it is placed at that limit.
EXTRAPOLATION_LIMIT_NS = 50_000_000
# ns of the publisher's clock over which that rate is taken: a loaded simulator publishes late steps
# in bursts, ten steps in a fraction of a millisecond, whose rate alone would be far off.
RATE_WINDOW_NS = 200_000_000
# ns of reception time a message waits for a later /clock before it is extrapolated (longer than the
# lockstep simulator's 0.2 s re-send period while it waits for a command).
HOLD_LIMIT_NS = 1_000_000_000
# ns of publisher time of /clock messages kept for messages taken late (a recorder's backlog).
HISTORY_NS = 30_000_000_000


class SimTimeStamper:
    """Maps source timestamps (ns, the publishers' system clock) to simulated time (ns) from the
    /clock messages seen so far, and holds messages until they can be mapped.

    ``add_clock`` and ``add_message`` return the messages they release, each as ``(sim time ns,
    item)``, in publication order; ``release_overdue`` those held longer than HOLD_LIMIT_NS;
    ``flush`` everything still held (extrapolated; at time 0 when no /clock ever came)."""

    def __init__(self) -> None:
        self._sources: list[int] = []  # source timestamps of the /clock messages, sorted
        self._values: list[int] = []  # their simulated times, ns
        self._held: list[tuple[int, int, int, Any]] = []  # heap of (source ns, order, received ns, item)
        self._order = itertools.count()
        self.held_longest = 0  # ns of reception time the longest-held message waited (a figure for tests)

    @property
    def held(self) -> int:
        return len(self._held)

    @property
    def clocks(self) -> int:
        return len(self._sources)

    def add_clock(self, source_ns: int, value_ns: int, received_ns: int) -> list[tuple[int, Any]]:
        """A /clock message (its source timestamp and its time); the held messages it releases. A
        second copy (the same source timestamp and time, from a second subscription) changes nothing."""
        if self._sources and source_ns <= self._sources[-1]:  # a copy, another publisher's, or a reordered one
            index = bisect.bisect_left(self._sources, source_ns)
            while index < len(self._sources) and self._sources[index] == source_ns:
                if self._values[index] == value_ns:
                    return []
                index += 1
            self._sources.insert(index, source_ns)
            self._values.insert(index, value_ns)
        else:
            self._sources.append(source_ns)
            self._values.append(value_ns)
        if self._sources[-1] - self._sources[0] > 2 * HISTORY_NS:
            cut = bisect.bisect_left(self._sources, self._sources[-1] - HISTORY_NS)
            del self._sources[:cut], self._values[:cut]
        released = []
        while self._held and self._held[0][0] <= self._sources[-1]:
            released.append(self._release(heapq.heappop(self._held), received_ns))
        return released

    def add_message(self, source_ns: int, item: Any, received_ns: int) -> list[tuple[int, Any]]:
        """A message (its source timestamp); released at once when a /clock published after it has
        come (every held message was published after the last /clock), else held."""
        if self._sources and source_ns <= self._sources[-1]:
            return [(self.sim_time(source_ns), item)]
        heapq.heappush(self._held, (source_ns, next(self._order), received_ns, item))
        return []

    def release_overdue(self, now_ns: int) -> list[tuple[int, Any]]:
        """Messages received more than HOLD_LIMIT_NS before ``now_ns`` (reception clock) while no
        later /clock came: extrapolated from the last /clock messages. None before the first /clock."""
        if not self._sources:
            return []
        released = []
        while self._held and now_ns - self._held[0][2] > HOLD_LIMIT_NS:
            released.append(self._release(heapq.heappop(self._held), now_ns))
        return released

    def flush(self, now_ns: int | None = None) -> list[tuple[int, Any]]:
        """Every held message, in publication order (at a stop: nothing held is lost)."""
        released = []
        while self._held:
            released.append(self._release(heapq.heappop(self._held), now_ns))
        return released

    def _release(self, entry: tuple[int, int, int, Any], now_ns: int | None) -> tuple[int, Any]:
        source_ns, _, received_ns, item = entry
        if now_ns is not None:
            self.held_longest = max(self.held_longest, now_ns - received_ns)
        return self.sim_time(source_ns), item

    def sim_time(self, source_ns: int) -> int:
        """Simulated time (ns) at a publication at ``source_ns``: interpolated between the /clock
        messages around it; the first /clock's before it; extrapolated after the last (by at most
        EXTRAPOLATION_LIMIT_NS); 0 with no /clock."""
        sources, values = self._sources, self._values
        if not sources:
            return 0
        index = bisect.bisect_right(sources, source_ns)
        if 0 < index < len(sources):
            (s0, s1), (v0, v1) = sources[index - 1 : index + 1], values[index - 1 : index + 1]
            if v1 < v0:  # time jumped back (a looped bag, a reset): the publication belongs to the later /clock
                return v1
            return v0 + (v1 - v0) * (source_ns - s0) // max(s1 - s0, 1)
        if index == 0:
            return values[0]
        # After the last /clock: at the clock's rate over the last RATE_WINDOW_NS.
        last = len(sources) - 1
        other = max(0, min(last - 1, bisect.bisect_right(sources, sources[last] - RATE_WINDOW_NS) - 1))
        value = values[last]
        if sources[last] > sources[other] and values[last] > values[other]:
            offset = min(EXTRAPOLATION_LIMIT_NS, source_ns - sources[last])
            value += (values[last] - values[other]) * offset // (sources[last] - sources[other])
        return value
