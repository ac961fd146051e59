"""What a person reads, in one place: joints numbered as in the paper and tables that fit.

Numbering rule (docs/notation.md, "Joint numbering"): everything a person reads (printed
tables, summaries, figure labels, log and command-line messages) numbers the joints 1..n, as
the paper does ("joint 4"); the programming interfaces (arrays, returned indices, the JSON and
CSV fields programs read, named `index` or `*_index`, and the configuration's list indices such
as thresholds.r_low[3] or contacts[].body) are 0-based. joint_label() is the one place that
turns an index into what a person reads.

table() lays out a text table whose column widths come from the content (the longest of the
header and the cells), so long joint or contact names never run into the next column.
"""

from __future__ import annotations

from typing import Sequence

# The plots' colour of a contact's class (docs/classification.md); any other kind is grey.
CLASS_COLOURS = {"collision": "C3", "intended": "C0"}


def joint_number(index: int) -> int:
    """The paper's joint number (1..n) of a 0-based joint index."""
    return int(index) + 1


def joint_label(index, names=None, what: str = "joint") -> str:
    """"joint 4 (lwr3_joint_4)" for index 3: 1-based, with the name when names are given;
    "–" for None or a negative index (none). what: "joint" or "link" (the body moved by it)."""
    if index is None or index < 0:
        return "–"
    name = f" ({names[index]})" if names is not None else ""
    return f"{what} {joint_number(index)}{name}"


def table(header: Sequence[str] | None, rows: Sequence[Sequence], align: str | None = None, indent: str = "  ",
          gap: int = 2) -> str:
    """The rows under the header (None: no header row) as aligned text, no trailing newline.
    Cells are str() of the given values; align: one character per column, "<" left or ">" right
    (default: the first column left, the others right). Each column is as wide as its longest
    cell or header, columns `gap` spaces apart."""
    n = len(header) if header is not None else len(rows[0]) if rows else 0
    align = align or "<" + ">" * (n - 1)
    if len(align) != n or any(len(r) != n for r in rows):
        raise ValueError(f"table: expected {n} cells per row and alignment, got {[len(r) for r in rows]} and {align!r}")
    cells = ([[str(c) for c in header]] if header is not None else []) + [[str(c) for c in r] for r in rows]
    widths = [max(len(row[j]) for row in cells) for j in range(n)]
    sep = " " * gap
    lines = [indent + sep.join(f"{c:{a}{w}}" for c, a, w in zip(row, align, widths)).rstrip() for row in cells]
    return "\n".join(lines)
