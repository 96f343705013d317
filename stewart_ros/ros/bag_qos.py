"""QoS of the bag recorder and player, adapted as rosbag2 adapts it: the profiles the publishers
offer (from the graph) stored as rosbags Qos, the recorder's request from those offers, and the
player's offer from the recorded ones."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime


def qos_from_rclpy(profile):
    """An rclpy QoSProfile (e.g. a publisher's, from the graph) as a rosbags Qos; durations in
    whole sec + nsec, so rclpy's Infinite becomes rmw's RMW_DURATION_INFINITE (9223372036 s
    854775807 ns), as rosbag2 writes it."""

    def duration(d):
        return QosTime(*divmod(int(d.nanoseconds), 1_000_000_000))

    def enum(kind, policy):
        try:
            return kind(int(policy))
        except ValueError:
            return kind.UNKNOWN

    return Qos(
        enum(QosHistory, profile.history),
        int(profile.depth),
        enum(QosReliability, profile.reliability),
        enum(QosDurability, profile.durability),
        duration(profile.deadline),
        duration(profile.lifespan),
        enum(QosLiveliness, profile.liveliness),
        duration(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offers) -> object:
    """What the recorder requests, given the publishers' offers (rclpy QoSProfiles): reliable if
    all offer reliable, transient local if all offer it (rosbag2's adapt_request_to_offers); keep
    all, so a burst is never dropped on the recorder's side."""
    reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def playback_qos(offers, burst: int = 0):
    """What the player offers, from the recorded offers (rosbags Qos): their reliability and
    durability when all agree (rosbag2's adapt_offer_to_recorded_offers), else reliable volatile.
    Depth 1 for transient local (a late subscriber gets the latest message, as from the original
    publisher), else ``burst`` (the most messages the topic has in a second of playback) and at least
    100: a reliable subscriber that falls a second behind still gets every message, as from the
    contract's publishers (a graph's offers do not carry the depth, so the bag cannot tell it)."""
    reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if offers and len({(o.reliability, o.durability) for o in offers}) == 1:
        if offers[0].reliability == QosReliability.BEST_EFFORT:
            reliability = ReliabilityPolicy.BEST_EFFORT
        if offers[0].durability == QosDurability.TRANSIENT_LOCAL:
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    depth = 1 if durability == DurabilityPolicy.TRANSIENT_LOCAL else max(100, int(burst))
    return QoSProfile(depth=depth, reliability=reliability, durability=durability)


def densest_second(stamps_ns, rate: float = 1.0) -> int:
    """The most of these bag times (ns, sorted) that fall in one second of playback at ``rate``
    (``rate`` seconds of bag time)."""
    import numpy as np

    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if stamps.size == 0:
        return 0
    window = round(rate * 1e9)
    return int((np.searchsorted(stamps, stamps + window, side="left") - np.arange(stamps.size)).max())
