"""Time as integer nanoseconds, and the builtin_interfaces stamps that carry it."""

from __future__ import annotations


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


INT32_MAX = 2**31 - 1


def stamp_fields(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a Time or Duration for ns. Normalised (nanosec < 1e9) where sec fits its
    int32; beyond, sec stays at its maximum and nanosec (uint32) carries the rest, as the stamp it
    answers was written: a stamp of sec 2^31-1, nanosec 4e9 reads as that many ns (rclpy's Time),
    and an answer to it must carry the same time."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    if sec > INT32_MAX:
        sec, nanosec = INT32_MAX, int(ns) - INT32_MAX * 1_000_000_000
    if not (-(2**31) <= sec and nanosec < 2**32):
        raise ValueError(f"{ns} ns cannot be a builtin_interfaces stamp")
    return sec, nanosec


def ns_to_stamp(ns: int, stamp_type):
    stamp = stamp_type()
    stamp.sec, stamp.nanosec = stamp_fields(ns)
    return stamp
