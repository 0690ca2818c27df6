"""A small row-filter language for `syfis inspect --where`.

``EXPR`` is one or more conditions joined by ``,`` or ``AND`` (all must hold)::

    category=UP                      equality (category values are case-insensitive)
    landmark=oven,fallback=false     several conditions
    scan=17DRP5sb8fy AND step>=2     comparisons: = != < <= > >=
    category=LEFT|RIGHT              alternatives with |
    positive~kitchen                 substring (~) or its negation (!~)
    distinctive=oven                 on a list column, = means "the list contains"
    negative=oven                    a negative whose landmark is oven (negative_kind=hard: its kind)

Values are typed by the column: ``true``/``false`` for booleans, numbers for numeric columns.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from syfis.errors import SyfisError
from syfis.inspect.stats import CATEGORIES, NEGATIVE_KINDS

OPERATORS = ("!=", "<=", ">=", "!~", "=", "<", ">", "~")
_CONDITION = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_.]*)\s*(!=|<=|>=|!~|=|<|>|~)\s*(.*?)\s*$")
# Pseudo-columns that look inside the negatives' structs.
NESTED = {
    "negative": ("negatives", "landmark"),
    "negative_text": ("negatives", "text"),
    "negative_kind": ("negatives", "kind"),
}


@dataclass(frozen=True)
class Condition:
    column: str
    op: str
    values: tuple[str, ...]

    def __str__(self) -> str:
        return f"{self.column}{self.op}{'|'.join(self.values)}"


def parse_where(expr: str) -> list[Condition]:
    """Parse ``EXPR`` into conditions; a :class:`SyfisError` names the part it cannot read."""
    parts = [p for p in re.split(r",|\s+AND\s+", expr.strip(), flags=re.IGNORECASE) if p.strip()]
    if not parts:
        raise SyfisError(f"--where {expr!r}: empty filter (example: --where category=UP,landmark=oven)")
    conditions = []
    for part in parts:
        m = _CONDITION.match(part)
        if not m or not m.group(3):
            raise SyfisError(
                f"--where: cannot read {part.strip()!r}; write COLUMN OP VALUE with OP one of "
                f"{' '.join(OPERATORS)} (example: category=UP)"
            )
        column, op, value = m.groups()
        values = tuple(v.strip() for v in value.split("|")) if op in ("=", "!=") else (value,)
        conditions.append(Condition(column, op, values))
    return conditions


def filter_mask(table, conditions: list[Condition]):
    """A numpy boolean mask of the rows of a pyarrow ``table`` meeting every condition."""
    import numpy as np

    mask = np.ones(table.num_rows, dtype=bool)
    for cond in conditions:
        mask &= _condition_mask(table, cond)
    return mask


def apply_where(table, expr: str | None):
    """The rows of ``table`` that meet ``expr`` (all rows when ``expr`` is empty)."""
    if not expr:
        return table
    import pyarrow as pa

    return table.filter(pa.array(filter_mask(table, parse_where(expr))))


def _condition_mask(table, cond: Condition):
    import numpy as np
    import pyarrow as pa
    import pyarrow.compute as pc

    name, field_name = NESTED.get(cond.column, (cond.column, None))
    if name not in table.column_names:
        have = ", ".join(sorted(table.column_names))
        raise SyfisError(
            f"--where {cond}: no column {cond.column!r} (columns: {have}; "
            f"also negative, negative_text, negative_kind)"
        )
    column = table.column(name).combine_chunks()
    _check_known(column, cond)
    if pa.types.is_list(column.type) or pa.types.is_large_list(column.type):
        values = pc.list_flatten(column)
        parents = pc.list_parent_indices(column).to_numpy()
        if field_name is not None:
            values = pc.struct_field(values, field_name)
        elif pa.types.is_struct(values.type):
            raise SyfisError(
                f"--where {cond}: {name} holds records; use negative=, negative_text= or negative_kind="
            )
        hit = _match_mask(values, cond)
        contains = np.zeros(table.num_rows, dtype=bool)
        contains[parents[hit]] = True
        # On a list, "!=" and "!~" mean "no element matches".
        return ~contains if cond.op in ("!=", "!~") else contains
    if field_name is not None:
        raise SyfisError(f"--where {cond}: column {name} is not a list of negatives")
    hit = _match_mask(column, cond)
    return ~hit if cond.op in ("!=", "!~") else hit


# Columns of a closed set of values: a value outside it is a typo, not a filter that matches no row.
# None: the set is the values the dataset holds (its splits, its motion phrases).
CLOSED = {"category": CATEGORIES, "negative_kind": NEGATIVE_KINDS, "split": None, "verb": None}


def _check_known(column, cond: Condition) -> None:
    """An ``=`` / ``!=`` value of a closed column that no row can have is an error listing the known
    values (``category=UPP`` would otherwise select 0 rows and end well)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if cond.column not in CLOSED or cond.op not in ("=", "!="):
        return
    known = CLOSED[cond.column]
    where = "" if known is not None else " in this dataset"
    if known is None:
        values = pc.list_flatten(column) if pa.types.is_list(column.type) else column
        known = tuple(sorted(v for v in pc.unique(values).to_pylist() if v is not None))
    fold = str.upper if cond.column == "category" else str.lower if cond.column == "negative_kind" else str
    allowed = {fold(k) for k in known}
    unknown = [v for v in cond.values if v.lower() not in ("null", "none") and fold(v) not in allowed]
    if unknown:
        shown = ", ".join(known[:30]) + (f", … ({len(known)} in all)" if len(known) > 30 else "")
        raise SyfisError(f"--where {cond}: no row can have {cond.column} {unknown[0]!r} ({cond.column} "
                         f"values{where}: {shown or 'none'})")


def _match_mask(values, cond: Condition):
    """Mask over ``values`` (a pyarrow Array) of the *positive* form of the condition (= for !=, ~ for !~)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.compute as pc

    op = cond.op
    kind = values.type
    if op in ("~", "!~"):
        if not (pa.types.is_string(kind) or pa.types.is_large_string(kind)):
            raise SyfisError(f"--where {cond}: ~ needs a text column")
        hit = pc.match_substring(values, cond.values[0], ignore_case=True)
        return hit.fill_null(False).to_numpy(zero_copy_only=False)
    typed = [_typed_value(v, kind, cond) for v in cond.values]
    if cond.column == "category" or cond.column == "negative_kind":
        values = pc.utf8_upper(values) if cond.column == "category" else pc.utf8_lower(values)
        typed = [t.upper() if cond.column == "category" else t.lower() for t in typed]
    if op in ("=", "!="):
        hit = np.zeros(len(values), dtype=bool)
        for t in typed:
            if t is None:
                hit |= values.is_null().to_numpy(zero_copy_only=False)
            else:
                hit |= (
                    pc.equal(values, pa.scalar(t, type=kind)).fill_null(False).to_numpy(zero_copy_only=False)
                )
        return hit
    if typed[0] is None:
        raise SyfisError(f"--where {cond}: cannot compare with null")
    compare = {"<": pc.less, "<=": pc.less_equal, ">": pc.greater, ">=": pc.greater_equal}[op]
    return compare(values, pa.scalar(typed[0], type=kind)).fill_null(False).to_numpy(zero_copy_only=False)


def _typed_value(text: str, kind, cond: Condition):
    import pyarrow as pa

    if text.lower() in ("null", "none"):
        return None
    if pa.types.is_boolean(kind):
        low = text.lower()
        if low in ("true", "1", "yes"):
            return True
        if low in ("false", "0", "no"):
            return False
        raise SyfisError(f"--where {cond}: {cond.column} is true or false, not {text!r}")
    if pa.types.is_integer(kind):
        try:
            return int(text)
        except ValueError:
            raise SyfisError(f"--where {cond}: {cond.column} is a whole number, not {text!r}") from None
    if pa.types.is_floating(kind):
        try:
            return float(text)
        except ValueError:
            raise SyfisError(f"--where {cond}: {cond.column} is a number, not {text!r}") from None
    return text
