"""The figures and lists the README and msg_docs quote, against where they come from: the contract
(stewart_ros.contract), the nodes' parameter tables, the command's parser, and for the platform's
figures first principles (test/reference.py: the platform file read as YAML, geometry and virtual
work). A change on either side that the other does not follow fails here. (The README's tour is run
by test_ros_readme_tour.py.)"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from stewart_ros import contract
from stewart_ros.apps import cli
from stewart_ros.ros import inverse_dynamics_node, rerun_viz_node, simulator_node, topics

import reference
from support.markdown import markdown_table

REPO_ROOT = Path(__file__).resolve().parent.parent
README = (REPO_ROOT / "README.md").read_text()
MSG_DOCS = (REPO_ROOT / "msg_docs" / "README.md").read_text()


def default(module, name: str):
    return next(p.default for p in module.PARAMETERS if p.name == name)


def section(text: str, heading: str) -> str:
    """The text from a heading to the next heading of the same or a higher level (outside code blocks)."""
    level = len(heading.split(" ", 1)[0])
    lines = text.splitlines()
    start = lines.index(heading)
    fenced = False
    for end in range(start + 1, len(lines)):
        fenced ^= lines[end].startswith("```")
        mark = lines[end].split(" ", 1)[0]
        if not fenced and mark and set(mark) == {"#"} and len(mark) <= level:
            return "\n".join(lines[start:end])
    return "\n".join(lines[start:])


def flat(text: str) -> str:
    """The text with its line breaks as spaces: what it says, however it is wrapped."""
    return " ".join(text.split())


def quoted(text: str, template: str, value) -> None:
    """The docs quote ``template`` with ``value`` in it (formatted as %g)."""
    expected = template.format(f"{value:g}" if isinstance(value, (int, float)) else value)
    assert expected in flat(text), f"the docs do not say {expected!r}"


# (document, what it says with {} for the figure, where the figure comes from)
FIGURES = [
    (README, "`kp` {} 1/s²", lambda: default(inverse_dynamics_node, "kp")),
    (README, "`kd` {} 1/s", lambda: default(inverse_dynamics_node, "kd")),
    (README, "critically damped at {} rad/s", lambda: default(inverse_dynamics_node, "kp") ** 0.5),
    (README, "`command_timeout` ({} s of simulated time)", lambda: default(simulator_node, "command_timeout")),
    (MSG_DOCS, "Depth {} for the streams", lambda: contract.STREAM.depth),
    (
        MSG_DOCS,
        "gets a {} of a 1 kHz stream",
        lambda: {1000: "second"}.get(contract.STREAM.depth, contract.STREAM.depth),
    ),
    (MSG_DOCS, "`/clock` is published `reliable`, depth {}", lambda: contract.topic("/clock").qos.depth),
    (MSG_DOCS, "`platform/twist`; depth {})", lambda: topics.BEST_EFFORT_NEWEST_QOS.depth),
    (
        MSG_DOCS,
        "the default), depth {} (a controller acts on the newest state",
        lambda: topics.RELIABLE_NEWEST_QOS.depth,
    ),
    (
        MSG_DOCS,
        "depth `queue_depth` ({}: ten seconds of the stream, a second of a 1 kHz loop",
        lambda: default(rerun_viz_node, "queue_depth"),
    ),
]


@pytest.mark.parametrize("document, template, source", FIGURES, ids=[t for _, t, _ in FIGURES])
def test_a_figure_the_docs_quote_is_the_tables(document, template, source):
    quoted(document, template, source())


def test_the_platform_figures_are_those_of_first_principles():
    """msg_docs' table of the paper's platform at home, and the figures the README and the examples
    quote from it: the platform file's home pose and stroke, leg lengths by geometry, holding forces
    by virtual work (3.010725 N per leg), computed here, not copied."""
    home = reference.CONTRACT.home
    lengths, _ = reference.legs_and_condition(home, np.eye(3))
    forces = reference.holding_forces(home, np.eye(3))
    assert np.ptp(lengths) < 1e-9 and np.ptp(forces) < 1e-6  # one figure for every leg: the layout is symmetric
    rows = dict(row[:2] for row in markdown_table(MSG_DOCS, "| what | value |"))
    assert (
        rows["home pose"] == f"position (0, 0, {home[2]:g}) m in `base`, orientation (0, 0, 0, 1)"
        and not home[:2].any()
    )
    assert rows["leg lengths at home"] == f"{lengths[0]:.7g} m, every leg"
    assert rows["forces that hold it at rest at home"] == f"{forces[0]:.7g} N, every leg (+ = extension)"
    assert rows["stroke"] == f"{reference.CONTRACT.min_length:g} to {reference.CONTRACT.max_length:g} m per leg"
    assert rows["largest force"] == f"{reference.CONTRACT.max_force:g} N per leg (`max_force`)"
    quoted(README, "({} N per leg at the paper platform's home)", f"{forces[0]:.7g}")
    for example in ("leg_space_pd.py", "pose_space_pd.py"):
        text = (REPO_ROOT / "examples" / example).read_text()
        quoted(text, "HOME_HOLDING_FORCE = {} # N", f"{forces[0]:.7g}")
    quoted((REPO_ROOT / "examples" / "leg_space_pd.py").read_text(), "HOME_LEG_LENGTH = {} # m", f"{lengths[0]:.7g}")
    tour = section(README, "## A five-minute tour")
    assert f"return {forces[0]:.7g} + 3000.0 * ({lengths[0]:.7g} - legs.lengths)" in flat(tour)  # the tour's Python law


def test_the_command_line_reference_lists_every_subcommand():
    commands = next(a for a in cli.build_parser()._actions if a.dest == "command").choices
    block = section(README, "### Command line").split("```sh", 1)[1].split("```", 1)[0]
    listed = set(re.findall(r"^stewart-ros ([a-z-]+)", block, re.M))
    assert listed == set(commands), (sorted(set(commands) - listed), sorted(listed - set(commands)))


def test_what_bag_record_takes_by_default_is_the_contract():
    """Every topic of the contract but those the contract says are not recorded: the docs name those."""
    skipped = {t.name for t in contract.TOPICS if not t.recorded}
    readme = re.search(r"records the contract's topics but (.*?) \(the pose", flat(section(README, "### Command line")))
    docs = re.search(r"every topic of this page but (.*?)\. `-o`", flat(MSG_DOCS))
    for found in (readme, docs):
        assert found is not None
        assert set(re.findall(r"`([^`]+)`", found.group(1))) == skipped, found.group(1)


def test_the_tour_says_what_the_default_trigger_needs():
    """The inverse-dynamics node's default trigger answers states at their stamps: no use_sim_time
    (its parameter's description says so); only a timer needs it."""
    description = next(p.description for p in inverse_dynamics_node.PARAMETERS if p.name == "trigger")
    assert default(inverse_dynamics_node, "trigger") == "state" and "no use_sim_time needed" in description
    tour = flat(section(README, "## A five-minute tour"))
    assert "(`trigger: state`, its default) and needs nothing more; a controller on a timer" in tour
    assert "then start the controller with `-p use_sim_time:=true`" not in tour
