"""The files written from the nodes' interfaces (stewart_ros.node_parameters.NodeInterface and
stewart_ros.contract): config/<node>.yaml, and the generated sections of msg_docs/README.md (the topic
table, the QoS tables and each node's parameter table), which sit between markers in the hand-written
page.

    python -m stewart_ros.contract_docs           # says which files are stale (exit 1), changes nothing
    python -m stewart_ros.contract_docs --write   # writes them

test/test_contract_docs.py fails while a file in the repository is not what this writes. No ROS import.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stewart_ros import contract
from stewart_ros.node_parameters import BY_NODE, NODES, NodeInterface, Param

COMMAND = "python -m stewart_ros.contract_docs --write"
REPO_ROOT = Path(__file__).resolve().parent.parent
MSG_DOCS = Path("msg_docs") / "README.md"


# -- config/<node>.yaml -------------------------------------------------------------------------------


def _yaml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    return repr(value)


def parameter_file(node: NodeInterface | str) -> str:
    """The text of config/<node>.yaml (a node's interface, or its name): every parameter of the node at
    its default, described, under a key that applies to the node of that name in any namespace."""
    node = BY_NODE[node] if isinstance(node, str) else node
    name = node.name
    lines = [
        f"# Defaults of the {name} node (ros2 run stewart_ros {name} --ros-args --params-file config/{name}.yaml).",
        f"# Meaning, units and choices: msg_docs/README.md, or --help. Written by {COMMAND}.",
        f"/**/{name}:",
        "  ros__parameters:",
    ]
    for p in node.parameters:
        lines.append(f"    {p.name}: {_yaml_value(p.default)}  # {p.description}")
    return "\n".join(lines) + "\n"


# -- msg_docs/README.md's generated sections ----------------------------------------------------------


def _begin(key: str) -> str:
    return f"<!-- BEGIN generated {key}: {COMMAND} -->"


def _end(key: str) -> str:
    return f"<!-- END generated {key} -->"


def documented_type(p: Param) -> str:
    """msg_docs' name of a parameter's type: double[3] for an array of three, double[] for any length."""
    if isinstance(p.default, list):
        return f"double[{p.length}]" if p.length else "double[]"
    return {str: "string", bool: "bool", int: "int", float: "double"}[type(p.default)]


def documented_default(p: Param) -> str:
    """A default as YAML writes it (`true`, `0.0`, `""`, `[0, 0, 0, 1]`), then what it means, if said."""
    value = p.default
    if isinstance(value, bool):
        shown = "true" if value else "false"
    elif isinstance(value, str):
        shown = value or '""'
    elif isinstance(value, list):
        shown = "[" + ", ".join(f"{v:g}" for v in value) + "]"
    else:
        shown = repr(value)
    return f"`{shown}`" + (f" = {p.default_doc}" if p.default_doc else "")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def parameter_rows(node: NodeInterface) -> Iterator[str]:
    """The rows of a node's parameter table: one per parameter, or one for consecutive parameters of
    one type, default and meaning, or one for those documented as another node's."""
    shared = {name: row for row in node.shared_rows for name in row.names}
    group: list[Param] = []

    def row(params: list[Param]) -> str:
        p = params[0]
        names = ", ".join(f"`{q.name}`" for q in params)
        return f"| {names} | {documented_type(p)} | {documented_default(p)} | {_cell(p.doc or p.description)} |"

    def key(p: Param) -> tuple:
        return documented_type(p), documented_default(p), p.doc or p.description

    for p in node.parameters:
        if p.name in shared:
            if group:
                yield row(group)
                group = []
            entry = shared[p.name]
            if p.name == entry.names[0]:
                yield f"| {', '.join(f'`{n}`' for n in entry.names)} | | as `{entry.node}` | {_cell(entry.note)} |"
            continue
        if group and key(group[0]) != key(p):
            yield row(group)
            group = []
        group.append(p)
    if group:
        yield row(group)


def _listed(names: list[str]) -> str:
    quoted = [f"`{n}`" for n in names]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " and " + quoted[-1]


def live_paragraph(node: NodeInterface) -> str:
    """What can change at run time, from the live column."""
    live = [p.name for p in node.parameters if p.live]
    if not live:
        return f"Every parameter is read-only: {node.live_note}." if node.live_note else "Every parameter is read-only."
    note = f" ({node.live_note})" if node.live_note else ""
    return (
        f"Parameters that can change at run time (`ros2 param set`, or the `SetParameters` service): {_listed(live)}"
        f"{note}. A change is validated as at start-up and swapped in whole. An invalid value, or a change of any "
        "other (read-only) parameter, is refused with the reason, and the node goes on as it was."
    )


def parameter_section(node: NodeInterface) -> str:
    lines = ["| parameter | type | default | meaning |", "|---|---|---|---|", *parameter_rows(node)]
    return "\n".join(lines) + "\n\n" + live_paragraph(node)


def topic_section() -> str:
    """The topic table: every topic of the contract, its type, what it carries, who publishes it (the
    row's words, or the publishers' names) and who takes it."""
    lines = ["| topic | type | units / content | publisher | subscribers |", "|---|---|---|---|---|"]
    for t in contract.TOPICS:
        publishers = t.publisher_doc or ", ".join(f"`{n}`" for n in t.publishers)
        lines.append(
            f"| `{t.name}` | `{t.type}` | {_cell(t.content)} | {_cell(publishers)} | {_cell(t.subscribers_doc)} |"
        )
    return "\n".join(lines)


def publisher_qos_section() -> str:
    lines = ["| topic | reliability | durability | depth |", "|---|---|---|---|"]
    for t in contract.TOPICS:
        lines.append(f"| `{t.name}` | `{t.qos.reliability}` | `{t.qos.durability}` | {t.qos.depth} |")
    return "\n".join(lines)


def subscription_qos_section() -> str:
    lines = ["| topic | subscriber | when | reliability | durability | depth |", "|---|---|---|---|---|---|"]
    for s in contract.SUBSCRIPTIONS:
        depth = f"`{s.depth_parameter}` ({s.qos.depth})" if s.depth_parameter else str(s.qos.depth)
        who = ", ".join(f"`{n}`" for n in s.subscribers)
        when = f"`{s.case}`" if ":" in s.case else s.case
        lines.append(f"| `{s.topic}` | {who} | {when} | `{s.qos.reliability}` | `{s.qos.durability}` | {depth} |")
    return "\n".join(lines)


def sections() -> dict[str, str]:
    """Key -> the text between its markers."""
    generated = {
        "topics": topic_section(),
        "publisher-qos": publisher_qos_section(),
        "subscription-qos": subscription_qos_section(),
    }
    generated.update({f"parameters {node.name}": parameter_section(node) for node in NODES})
    return generated


def render_msg_docs(text: str) -> str:
    """msg_docs/README.md with each generated section written anew between its markers; ValueError for
    a section whose markers are missing (the page must say where each goes)."""
    for key, body in sections().items():
        pattern = re.compile(re.escape(_begin(key)) + r"\n.*?" + re.escape(_end(key)), re.S)
        if not pattern.search(text):
            raise ValueError(f"{MSG_DOCS}: no markers for the generated section {key!r}: {_begin(key)} ... {_end(key)}")
        text = pattern.sub(lambda _: f"{_begin(key)}\n{body}\n{_end(key)}", text)
    return text


def generated_files(root: Path = REPO_ROOT) -> dict[Path, str]:
    """Every generated file (relative to the repository's root) and the text it should have."""
    files = {Path("config") / f"{node.name}.yaml": parameter_file(node) for node in NODES}
    files[MSG_DOCS] = render_msg_docs((root / MSG_DOCS).read_text())
    return files


def stale_files(root: Path = REPO_ROOT) -> list[Path]:
    """The generated files whose text in ``root`` is not what this writes."""
    return [
        path
        for path, text in generated_files(root).items()
        if not (root / path).exists() or (root / path).read_text() != text
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stewart_ros.contract_docs", description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="write the stale files (default: only name them)")
    parser.add_argument("--root", type=Path, default=REPO_ROOT, help="the repository (default: this source tree)")
    args = parser.parse_args(argv)
    stale = stale_files(args.root)
    if not args.write:
        for path in stale:
            print(f"stale: {path} (run {COMMAND})")
        return 1 if stale else 0
    for path, text in generated_files(args.root).items():
        if path in stale:
            (args.root / path).write_text(text)
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
