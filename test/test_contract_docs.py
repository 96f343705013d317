"""The files written from the nodes' interfaces (stewart_ros.contract_docs): each one in the repository
is what the generator writes now, and the generator's output says what the declarations say, read
back by a YAML parser and a markdown reader (not by the generator's own helpers)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from stewart_ros import contract, contract_docs
from stewart_ros.node_parameters import NODES, NodeInterface

from support.markdown import markdown_table


@pytest.mark.parametrize("path", sorted(contract_docs.generated_files(), key=str), ids=str)
def test_the_generated_file_is_current(repo_root: Path, path: Path) -> None:
    expected = contract_docs.generated_files(repo_root)[path]
    assert (repo_root / path).read_text() == expected, f"{path} is stale: run {contract_docs.COMMAND}"


def test_the_check_names_a_stale_file_and_write_makes_it_current(repo_root: Path, tmp_path: Path, capsys) -> None:
    """Run on a copy: a parameter file edited by hand is named by the check (exit 1) and written again."""
    for path in contract_docs.generated_files(repo_root):
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text((repo_root / path).read_text())
    edited = tmp_path / "config" / "simulator.yaml"
    edited.write_text(edited.read_text().replace("kp: 2500.0", "kp: 1.0"))
    assert contract_docs.main(["--root", str(tmp_path)]) == 1
    assert "stale: config/simulator.yaml" in capsys.readouterr().out
    assert contract_docs.main(["--root", str(tmp_path), "--write"]) == 0
    assert contract_docs.main(["--root", str(tmp_path)]) == 0
    assert edited.read_text() == (repo_root / "config" / "simulator.yaml").read_text()


def test_a_missing_marker_is_an_error_not_a_silent_skip() -> None:
    text = "# page\n" + contract_docs.sections()["publisher-qos"]
    with pytest.raises(ValueError, match="no markers for the generated section"):
        contract_docs.render_msg_docs(text)


def _section(text: str, key: str) -> str:
    return text.split(contract_docs._begin(key), 1)[1].split(contract_docs._end(key), 1)[0]


@pytest.mark.parametrize("node", NODES, ids=lambda n: n.name)
def test_msg_docs_parameter_section_says_the_live_column(repo_root: Path, node: NodeInterface) -> None:
    """Every live parameter, and no other, in the section's sentence on run-time changes."""
    section = _section((repo_root / "msg_docs" / "README.md").read_text(), f"parameters {node.name}")
    said = section.split("service): ", 1)
    listed = set(re.findall(r"`(\w+)`", said[1].split(". A change", 1)[0])) if len(said) == 2 else set()
    assert listed - {"trigger"} == {p.name for p in node.parameters if p.live}, node.name
    if not node.live:
        assert "Every parameter is read-only" in section


def test_msg_docs_subscription_table_is_the_contract(repo_root: Path) -> None:
    rows = markdown_table((repo_root / "msg_docs" / "README.md").read_text(), "| topic | subscriber | when |")
    plain = [[cell.replace("`", "") for cell in row] for row in rows]
    documented = [
        (row[0], tuple(n.strip() for n in row[1].split(",")), row[2], row[3], row[4], row[5].split(" ")[-1].strip("()"))
        for row in plain
    ]
    assert documented == [
        (s.topic, s.subscribers, s.case, s.qos.reliability, s.qos.durability, str(s.qos.depth))
        for s in contract.SUBSCRIPTIONS
    ]


def test_the_parameter_files_read_back_as_the_defaults(repo_root: Path) -> None:
    for node in NODES:
        document = yaml.safe_load((repo_root / "config" / f"{node.name}.yaml").read_text())
        assert document == {f"/**/{node.name}": {"ros__parameters": {p.name: p.default for p in node.parameters}}}
