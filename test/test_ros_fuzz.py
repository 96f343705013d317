"""Property-based fuzzing (hypothesis) of every subscribed topic of every node, over real DDS.

Five nodes, each in a namespace of its own so that the fuzz of one never reaches another:

* ``/fz_sim``: the simulator (a process) in lockstep mode, fuzzed on ``leg_forces``: messages, and raw
  CDR bytes (the simulator decodes them itself). After each chunk a valid marker command, and the
  state it produces, show the chunk taken. Whenever its status has counted every command sent, its
  received/clamped/rejected counters must be the contract's; on a mismatch the states (one per
  applied command in lockstep, effort = the command) name the commands at fault.
* ``/fz_ida``: inverse_dynamics with ``trigger: state``, fuzzed on ``platform/pose`` and
  ``platform/twist``. By contract this node reads only the newest state (depth 1): a state sent
  before the previous one was taken replaces it, unseen. So each fuzzed state must be taken before
  the next is sent, and nothing it publishes says so for a rejected state; this one node therefore
  runs in this process (on its own executor thread, over DDS all the same), where the test sees
  its counters and its newest state change after each message.
  By contract a state is refused when it is not finite, its quaternion is not unit, a leg is more
  than 10 mm beyond a stroke limit or it moves faster than max_state_speed / max_state_angular_speed;
  every other state is answered with finite forces (``commands_withheld`` stays 0).
* ``/fz_idb``, ``/fz_idc``: inverse_dynamics processes with ``trigger: timer`` on the wall clock,
  fuzzed on ``platform/trajectory`` (the subscription holds one: the next goes once a status has
  counted the last) and ``platform/pose_setpoint``. Their counters are checked whenever a status
  has counted all of one kind.
* ``/fz_viz``: rerun_viz (a process) saving an .rrd, fuzzed on ``platform/pose``, ``platform/twist``,
  ``joint_states``, ``leg_forces``, ``platform/desired_pose`` and ``platform/desired_twist``. It
  must count what the contract says it ignores, stay up, exit 0 and write a readable recording
  with every state it counted as logged and no non-finite value.

Every example (one hypothesis draw) is a batch for all of them. A subscriber here checks every float
of everything the nodes publish (joint_states, pose, twist, leg_forces, desired pose and twist), and
prints any non-finite number in /diagnostics. What is malformed is decided from msg_docs/README.md by the generator,
independently of the nodes' code: wrong lengths, non-finite or huge values, zero and non-unit
quaternions, poses outside the stroke limits or near the singularity, times that do not increase,
empty messages, layouts with offsets or extra dimensions, truncated CDR. Borderline cases (a
quaternion norm between 1.0001 and 1.01, a force within 0.01 N of max_force, a pose within 1 mm of
a stroke limit or within 20 % of max_jacobian_condition) are not generated, nor two things the
middleware changes before a node sees them: a CDR payload cut short by 1-3 bytes (padded back to a
whole 4-byte word) and an empty payload (which stalls the publisher's stream).

The state of the nodes carries over from one example to the next, so shrinking (replaying a smaller
example against changed state) would mislead: it is off, and a failure names the chunk it saw.
STEWART_FUZZ_EXAMPLES sets the number of examples (default 75, about 40 messages each; every run draws
anew, and a deeper search sets more, e.g. 300, with the same checks).
"""

from __future__ import annotations

import signal
import time

import pytest
from hypothesis import HealthCheck, Phase, given, settings

from ros_helpers import Processes, RosSession
from support.fuzzing import EXAMPLES, NAMESPACES, Fuzzer, batches, rrd_contents


@pytest.fixture(scope="module")
def fuzz(tmp_path_factory):
    ros = RosSession()
    processes = Processes(tmp_path_factory.mktemp("fuzz"))
    fuzzer = Fuzzer(ros, processes, tmp_path_factory.mktemp("fuzz_rrd"))
    try:
        fuzzer.start()
        yield fuzzer
    finally:
        processes.close()
        if getattr(fuzzer, "controller", None) is not None:
            fuzzer.controller.close()
        ros.close()


def test_fuzz_every_subscribed_topic(fuzz):
    started = time.monotonic()

    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        phases=[Phase.explicit, Phase.generate],
        database=None,
        suppress_health_check=list(HealthCheck),
        print_blob=True,
    )
    @given(batch=batches())
    def run(batch):
        fuzz.run(batch)

    run()
    fuzz.wait_counters()
    fuzz_seconds = time.monotonic() - started
    e = fuzz.expected

    def totals():
        start = fuzz.seen_diag
        found = [
            fuzz.status(h, start)
            for h in ["/fz_sim/simulator", "/fz_ida/inverse_dynamics"] + [m.hardware_id for m in fuzz.motion]
        ]
        return found if all(found) else None

    sim, ida, *motion = fuzz.wait(totals, "the final statuses")
    # rerun_viz takes its (reliable, depth-100) bursts in its own time: wait until it has counted them all.
    viz_name = f"{NAMESPACES['viz']}/rerun_viz"
    try:
        viz = fuzz.wait(
            lambda: (v := fuzz.status(viz_name)) is not None and int(v["messages_ignored"]) >= e.viz_ignored and v,
            "rerun_viz counting what it ignored",
        )
    except AssertionError as timed_out:
        sent = sum(n for key, n in e.sent.items() if key.endswith("(rerun_viz)"))
        raise AssertionError(
            f"{timed_out}: sent it {sent} messages, {e.viz_ignored} of them to be ignored; its newest status "
            f"{fuzz.status(viz_name)}"
        ) from None
    c = e.commands
    print(
        f"\nfuzz: {fuzz.examples} examples in {fuzz_seconds:.1f} s; messages sent: {e.sent} "
        f"({sum(e.sent.values())} in all, plus {c['markers']} marker commands); "
        f"{fuzz.resets} resets of the faulted simulator; {fuzz.deferred} trajectories not sent (the last one not counted yet)"
    )
    print(
        f"  simulator: contract: valid {c['valid']} (+{c['markers']} markers), clamped {c['clamped']}, rejected "
        f"{c['rejected']}; its diagnostics: received {sim['commands_received']}, clamped {sim['commands_clamped']}, "
        f"rejected {sim['commands_rejected']}"
    )
    print(
        f"  state controller: states rejected: contract {e.states_rejected}, diagnostics {ida['states_rejected']}; "
        f"commands withheld (no finite forces): contract 0, diagnostics {ida['commands_withheld']}; "
        f"{ida['commands_published']} commands published"
    )
    for target, values in zip(fuzz.motion, motion):
        print(
            f"  motion controller {target.namespace}: contract: trajectories {target.trajectories}, setpoints "
            f"{target.setpoints}; diagnostics: trajectories {values['trajectories_received']}/"
            f"{values['trajectories_rejected']}, setpoints {values['setpoints_received']}/"
            f"{values['setpoints_rejected']}; {values['commands_published']} commands published"
        )
    print(
        f"  rerun_viz: ignored: contract {e.viz_ignored}, diagnostics {viz['messages_ignored']}; "
        f"{viz['states_logged']} states logged"
    )
    print(
        f"  outputs checked: {sum(fuzz.outputs.counts.values())} messages {fuzz.outputs.counts}; largest finite "
        f"leg force published {fuzz.outputs.peak_force:.3g} N"
    )
    print(f"  time spent waiting for the nodes: { {k: round(v, 1) for k, v in fuzz.sync_seconds.items()} } s")
    if fuzz.diag_numbers:
        print(f"  non-finite numbers in /diagnostics: {sorted(set(fuzz.diag_numbers))[:10]}")
    assert int(sim["commands_received"]) == c["valid"] + c["clamped"] + c["markers"]
    assert int(sim["commands_clamped"]) == c["clamped"]
    assert int(sim["commands_rejected"]) == c["rejected"]
    assert int(ida["states_rejected"]) == e.states_rejected
    assert int(ida["commands_withheld"]) == 0
    assert int(viz["messages_ignored"]) == e.viz_ignored
    for target, values in zip(fuzz.motion, motion):
        target.check(values)
    assert not fuzz.outputs.bad

    # Zero crashes: every node is still up, and exits 0 on SIGINT.
    fuzz.check_alive()
    codes = {tag: process.signal_and_wait(signal.SIGINT, 30.0) for tag, process in fuzz.nodes.items()}
    print(f"  SIGINT: { {tag: (code, round(seconds, 2)) for tag, (code, seconds) in codes.items()} }")
    for tag, (code, _) in codes.items():
        output = fuzz.nodes[tag].log_path.read_text(errors="replace")
        assert code == 0, f"{tag}: exit {code}\n{output[-3000:]}"
        assert "Traceback" not in output, f"{tag}:\n{output[-3000:]}"
    rows, nonfinite, poses = rrd_contents(fuzz.rrd)
    print(
        f"  rerun_viz .rrd: {rows} logged rows readable, {poses} poses; non-finite values logged: {nonfinite or 'none'}"
    )
    assert not nonfinite, nonfinite  # msg_docs: what is not finite is ignored, not logged
    # Every state its last status counted is in the file (a few more may have come before SIGINT).
    assert poses >= int(viz["states_logged"]) > 0, (poses, viz)
