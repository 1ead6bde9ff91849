"""draccus' lookup of a config field's help text, indexed once per class.

Every draccus parse (each ``lerobot-*`` and ``lerobot-o2o-*`` command, each config a benchmark resolves)
builds an argument for every field of every registered config, LeRobot's ~20 policies included (~1,400
fields), and draccus 0.11 finds each field's comment by scanning its class's source lines with a regex,
once per field: fields x lines matches, ~2 s of a parse's CPU here. :func:`install` replaces that lookup by
the same search on an index of each class's field lines, built once per class and kept for the process; the
help texts are the same (``tests/test_cli.py`` compares every lookup of two real parses). Installed by
the console scripts, by the LeRobot plugin (``lerobot_policy_o2o``) before LeRobot's commands parse, and
by the benchmark's cell runner.
"""

from __future__ import annotations

import functools
import inspect

from draccus.wrappers import docstring

DRACCUS_LOOKUP = docstring.get_attribute_docstring  # draccus' own (what the test compares against)


@functools.cache
def _field_lines(cls: type) -> tuple[list[str], dict[str, int]] | None:
    """The class's source lines and, per field name, the first line that defines it (as draccus reads
    them: the text before a ``:`` on a line that looks like an annotated attribute)."""
    code_lines = docstring._get_class_source(cls)
    if code_lines is None:
        return None
    first: dict[str, int] = {}
    for i, line in enumerate(code_lines):
        if docstring._contains_attribute_definition(line):
            first.setdefault(line.split(":", maxsplit=1)[0].strip(), i)
    return code_lines, first


@functools.cache
def get_attribute_docstring(cls: type, field_name: str) -> docstring.AttributeDocString:
    """draccus' ``get_attribute_docstring``, the same result: the field's comments where the class defines
    it, else those of the first base class that does."""
    found = _field_lines(cls)
    if found is None:
        return docstring.AttributeDocString()
    code_lines, first = found
    if field_name in first:
        i = first[field_name]
        return docstring.AttributeDocString(
            docstring._get_comment_ending_at_line(code_lines, i - 1),
            docstring._get_inline_comment_at_line(code_lines, i),
            docstring._get_docstring_starting_at_line(code_lines, i + 1),
        )
    mro = inspect.getmro(cls)
    if len(mro) == 1:
        raise RuntimeWarning(f"Couldn't find the given attribute name {field_name}' within the given class.")
    for base in mro[1:]:
        try:
            return get_attribute_docstring(base, field_name)
        except OSError:
            continue
    return docstring.AttributeDocString()


def install() -> None:
    """Use the indexed lookup for every later draccus parse in this process (idempotent)."""
    docstring.get_attribute_docstring = get_attribute_docstring
