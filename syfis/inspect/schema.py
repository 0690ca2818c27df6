"""The columns every SyFiS shard must have (issue #5's contract), as type tests on pyarrow types.

Integer and float widths are free (a writer may choose int8 for view indices or float32 for scores);
what other tools rely on is the kind of each column.
"""

from __future__ import annotations

from collections.abc import Callable


def _is_string(t) -> bool:
    import pyarrow as pa

    return (
        pa.types.is_string(t)
        or pa.types.is_large_string(t)
        or pa.types.is_dictionary(t)
        and (pa.types.is_string(t.value_type) or pa.types.is_large_string(t.value_type))
    )


def _is_int(t) -> bool:
    import pyarrow as pa

    return pa.types.is_integer(t)


def _is_float(t) -> bool:
    import pyarrow as pa

    return pa.types.is_floating(t)


def _is_bool(t) -> bool:
    import pyarrow as pa

    return pa.types.is_boolean(t)


def _list_of(inner: Callable) -> Callable:
    def test(t) -> bool:
        import pyarrow as pa

        return (pa.types.is_list(t) or pa.types.is_large_list(t)) and inner(t.value_type)

    return test


def _negative_struct(t) -> bool:
    import pyarrow as pa

    if not pa.types.is_struct(t):
        return False
    fields = {t.field(i).name: t.field(i).type for i in range(t.num_fields)}
    return all(name in fields and _is_string(fields[name]) for name in ("text", "landmark", "kind"))


EXPECTED_COLUMNS: dict[str, tuple[Callable, str]] = {
    "split": (_is_string, "string"),
    "scan": (_is_string, "string"),
    "path_id": (lambda t: _is_string(t) or _is_int(t), "string or integer"),
    "traj_id": (lambda t: _is_string(t) or _is_int(t), "string or integer"),
    "step": (_is_int, "integer"),
    "num_steps": (_is_int, "integer"),
    "viewpoint": (_is_string, "string"),
    "next_viewpoint": (_is_string, "string (null at STOP)"),
    "agent_view": (_is_int, "integer view index"),
    "target_view": (_is_int, "integer view index"),
    "rel_heading_deg": (_is_float, "float"),
    "elevation_deg": (_is_float, "float"),
    "category": (_is_string, "string"),
    "verb": (_is_string, "string"),
    "landmark": (_is_string, "string"),
    "positive": (_is_string, "string"),
    "anchor": (_is_string, "string"),
    "negatives": (_list_of(_negative_struct), "list<struct<text: string, landmark: string, kind: string>>"),
    "distinctive": (_list_of(_is_string), "list<string>"),
    "hard": (_list_of(_is_string), "list<string>"),
    "easy": (_list_of(_is_string), "list<string>"),
    "target_scores": (_list_of(_is_float), "list<float>"),
    "fallback": (_is_bool, "bool"),
    "candidates": (_list_of(_is_string), "list<string>"),
    "candidate_views": (_list_of(_is_int), "list<int>"),
}


def schema_problems(schema) -> list[tuple[str, str]]:
    """(column, what is wrong) for every expected column that is missing or has the wrong type."""
    found = {schema.field(i).name: schema.field(i).type for i in range(len(schema.names))}
    problems = []
    for name, (test, description) in EXPECTED_COLUMNS.items():
        if name not in found:
            problems.append((name, f"column {name!r} is missing (expected {description})"))
        elif not test(found[name]):
            problems.append((name, f"column {name!r} has type {found[name]}, expected {description}"))
    return problems
