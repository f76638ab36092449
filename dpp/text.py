"""Text tables for terminals: columns padded to their widths and folded to the terminal's width.

A wide table (an experiment's summary over four episode windows, with intervals, is ~270 characters)
is printed in blocks of columns, each repeating the key columns, instead of letting the terminal wrap
every line in the middle of a cell.

Examples
--------
>>> print("\\n".join(text_table(["method", "a", "b"], [["am", "0.5", "0.25"]], width=60)))
method  a    b
am      0.5  0.25
>>> print("\\n".join(text_table(["method", "aaaa", "bbbb"], [["am", "1", "2"]], width=14)))
method  aaaa
am      1
<BLANKLINE>
method  bbbb
am      2
"""

from __future__ import annotations

__all__ = ["table_width", "text_table"]


def table_width() -> int:
    """The width text tables fit: the terminal's (``$COLUMNS`` first), 100 when there is no terminal."""
    import shutil

    return max(60, shutil.get_terminal_size((100, 24)).columns)


def text_table(head: list[str], rows: list[list[str]], width: int | None = None, keep: int = 1,
               gap: str = "  ") -> list[str]:
    """A text table whose columns are padded to their widths, folded to fit ``width`` characters.

    A table wider than ``width`` (default :func:`table_width`) is printed in blocks of columns, one
    under the other, each block repeating the first ``keep`` (key) columns, instead of letting the
    terminal wrap every line in the middle of a cell.

    Returns
    -------
    list of str
        The lines (blocks separated by an empty line).
    """
    width = table_width() if width is None else int(width)
    cols = len(head)
    widths = [max(len(str(head[i])), *(len(str(r[i])) for r in rows)) if rows else len(str(head[i])) for i in range(cols)]
    keep = min(keep, cols)
    key_w = sum(widths[:keep]) + len(gap) * keep
    blocks: list[list[int]] = []
    cur: list[int] = []
    used = key_w
    for i in range(keep, cols):
        if cur and used + widths[i] > width:
            blocks.append(cur)
            cur, used = [], key_w
        cur.append(i)
        used += widths[i] + len(gap)
    if cur or not blocks:
        blocks.append(cur)
    out: list[str] = []
    for b, block in enumerate(blocks):
        idx = list(range(keep)) + block
        if b:
            out.append("")
        out.append(gap.join(str(head[i]).ljust(widths[i]) for i in idx).rstrip())
        out += [gap.join(str(r[i]).ljust(widths[i]) for i in idx).rstrip() for r in rows]
    return out
