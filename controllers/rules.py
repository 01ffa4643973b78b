"""The paper's rule tables (Tables I-IV) as data, laid out as printed.

Each table is kept as the text of the printed table and parsed by :func:`parse_table` into
``(row_labels, column_labels, cells)``. Rows are the terms of the first input, columns the terms
of the second; ``cells[i][j]`` is the consequent label. The tables are transcribed unchanged,
including the asymmetries of Tables III/IV noted below; how each controller reads the signs is
documented in its own module.

- Table I (fuzzy tracker): rows e_p (Near, and the paper's unlabeled second row, Far), columns
  e_phi (Negative, Zero, Positive); outputs v and w.
- Table II (wall-follower): rows dF (Near, and the unlabeled second row, Far), columns dL (Near,
  Medium, Far); outputs v and w. (The paper's caption, "errors in position and orientation", is
  copied from Table I; the table is the wall-follower's.)
- Tables III and IV (avoider): rows d (VS, S, M, L, VL), columns phi (NB ... PB); outputs V_R
  (Table III) and V_L (Table IV). Mirroring phi maps Table III onto Table IV except in three
  cells of Table IV: (L, PM) = B, (VL, NS) = VB and (VL, EZ) = VB, where the mirror image of
  Table III would give VB, B and B. They are kept as printed.
"""

from __future__ import annotations

_TABLE_I_V = """
e_p\\e_phi  Negative  Zero  Positive
Near        Z_v       Z_v   Z_v
Far         S_v       B_v   S_v
"""

_TABLE_I_W = """
e_p\\e_phi  Negative  Zero  Positive
Near        S_w       Z_w   -S_w
Far         B_w       Z_w   -B_w
"""

_TABLE_II_V = """
dF\\dL  Near  Medium  Far
Near    Z_v   S_v     S_v
Far     B_v   B_v     B_v
"""

_TABLE_II_W = """
dF\\dL  Near  Medium  Far
Near    -B_w  Z_w     -B_w
Far     Z_w   B_w     B_w
"""

_TABLE_III_V_R = """
d\\phi  NB  NM  NS  EZ  PS  PM  PB
VS      B   M   S   Z   Z   S   S
S       VB  B   M   S   S   S   M
M       VB  VB  B   M   S   M   B
L       VB  VB  VB  B   M   B   B
VL      VB  VB  VB  B   B   B   B
"""

_TABLE_IV_V_L = """
d\\phi  NB  NM  NS  EZ  PS  PM  PB
VS      S   S   Z   Z   S   M   B
S       M   S   S   S   M   B   VB
M       B   M   S   M   B   VB  VB
L       B   B   M   B   VB  B   VB
VL      B   B   VB  VB  VB  VB  VB
"""


def parse_table(text: str) -> tuple[tuple[str, ...], tuple[str, ...], list[list[str]]]:
    """Parse a whitespace-aligned rule table.

    The first line holds a corner cell (``row_var\\col_var``) and the column labels; every
    other line a row label and one consequent label per column.

    Args:
        text: The table.

    Returns:
        ``(row_labels, column_labels, cells)`` with ``cells[i][j]`` the label in row i, column j.
    """
    lines = [line.split() for line in text.strip().splitlines() if line.strip()]
    columns = tuple(lines[0][1:])
    rows: list[str] = []
    cells: list[list[str]] = []
    for parts in lines[1:]:
        if len(parts) != len(columns) + 1:
            raise ValueError(f"table row {parts!r} needs a label and {len(columns)} cells")
        rows.append(parts[0])
        cells.append(parts[1:])
    return tuple(rows), columns, cells


#: Table I: e_p rows, e_phi columns, one table per output.
TABLE_I: dict[str, tuple[tuple[str, ...], tuple[str, ...], list[list[str]]]] = {
    "v": parse_table(_TABLE_I_V),
    "w": parse_table(_TABLE_I_W),
}
#: Table II: dF rows, dL columns, one table per output.
TABLE_II = {"v": parse_table(_TABLE_II_V), "w": parse_table(_TABLE_II_W)}
#: Table III (V_R) and Table IV (V_L): d rows, phi columns.
TABLES_III_IV = {"V_R": parse_table(_TABLE_III_V_R), "V_L": parse_table(_TABLE_IV_V_L)}


def rule_tables(
    tables: dict[str, tuple[tuple[str, ...], tuple[str, ...], list[list[str]]]],
) -> tuple[tuple[str, ...], tuple[str, ...], dict[str, list[list[str]]]]:
    """Row labels, column labels and ``{output: 2-D cells}`` of a set of tables on one grid."""
    rows, cols, _ = next(iter(tables.values()))
    out = {}
    for name, (r, c, cells) in tables.items():
        if r != rows or c != cols:
            raise ValueError(f"table {name!r} has a different grid")
        out[name] = cells
    return rows, cols, out
