"""Tables of the docs read as rows: what the docs tests compare with the contract and the code."""

import re


def markdown_table(text: str, header: str) -> list[list[str]]:
    """The rows (cells stripped of their backticks) of the table whose header row starts with header."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        rows.append(cells)
    return rows
