"""Griffe extension for the docs: let the docstrings' Markdown lists render as lists.

jaxsnake's docstrings write a bold heading straight above its list
(`**Arguments:**` then `- `x`: ...`), which reads well in `help()`; Python-Markdown
only starts a list after a blank line. This inserts that blank line in the rendered
copy of each docstring (the source is untouched).
"""

import re

import griffe

_ITEM = re.compile(r"^\s*[-*] ")


def _with_blank_lines(text: str) -> str:
    out: list[str] = []
    for line in text.splitlines():
        if _ITEM.match(line) and out and out[-1].strip() and not _ITEM.match(out[-1]):
            prev_indent = len(out[-1]) - len(out[-1].lstrip())
            this_indent = len(line) - len(line.lstrip())
            # A line indented past this item's dash continues the item before it.
            if prev_indent <= this_indent:
                out.append("")
        out.append(line)
    return "\n".join(out)


class MarkdownLists(griffe.Extension):
    def on_object(self, *, obj, **kwargs):
        if obj.docstring is not None:
            obj.docstring.value = _with_blank_lines(obj.docstring.value)
