"""The LLM prompt styles of the paper (list chain-of-thought, single chain-of-thought, single binary)
and the parsers of their replies.

Each parser first looks for the JSON answer the prompt asks for (the last
JSON object in the reply, code fences allowed), then falls back to a looser
reading (a bare JSON list, an ``Answer:`` line, the last yes/no word); when
nothing can be read it returns ``None`` and the caller counts a parse failure
and chooses nothing.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any

__all__ = [
    "PROMPT_STYLES",
    "LIST_COT_PROMPT",
    "SINGLE_COT_PROMPT",
    "SINGLE_BINARY_PROMPT",
    "build_prompt",
    "parse_list_reply",
    "parse_bool_reply",
    "json_values",
]

#: The three prompt styles, in the order of the paper's Table II.
PROMPT_STYLES = ("list_cot", "single_cot", "single_binary")

LIST_COT_PROMPT = (
    "A person in a household is about to start this activity: {activity}.\n"
    "The person does not know where the following objects currently are: {objects}.\n"
    "Which of these objects will the person need for the activity, so that a helper robot should tell them "
    "where it is? Think step by step about what the activity involves and which objects are used for it. "
    'Then finish with one line holding only a JSON object of the form {{"relevant": ["object", ...]}}, '
    "using the object names exactly as listed (an empty list if none is needed)."
)

SINGLE_COT_PROMPT = (
    "A person in a household is about to start this activity: {activity}.\n"
    "The person does not know where the {object} currently is.\n"
    "Will the person need the {object} for the activity, so that a helper robot should tell them where it is? "
    "Think step by step, then finish with one line holding only a JSON object: "
    '{{"relevant": true}} or {{"relevant": false}}.'
)

SINGLE_BINARY_PROMPT = (
    "A person in a household is about to start this activity: {activity}.\n"
    "Will the person need the {object} for this activity? Answer with a single word: yes or no."
)

_TEMPLATES = {"list_cot": LIST_COT_PROMPT, "single_cot": SINGLE_COT_PROMPT, "single_binary": SINGLE_BINARY_PROMPT}


def build_prompt(style: str, activity: str, objects: Sequence[str] | str) -> str:
    """The prompt text: ``objects`` is the list of spoken names (list style) or one name (single styles)."""
    if style not in _TEMPLATES:
        raise ValueError(f"style must be one of {PROMPT_STYLES}, got {style!r}")
    if style == "list_cot":
        names = [objects] if isinstance(objects, str) else list(objects)
        return LIST_COT_PROMPT.format(activity=activity, objects=", ".join(names))
    if not isinstance(objects, str):
        raise TypeError(f"style {style!r} takes one object name, got {objects!r}")
    return _TEMPLATES[style].format(activity=activity, object=objects)


def json_values(text: str) -> list[Any]:
    """Every JSON object or array that can be decoded from a position in ``text``, in order of position."""
    dec = json.JSONDecoder()
    out: list[Any] = []
    i = 0
    while i < len(text):
        if text[i] in "{[":
            try:
                value, end = dec.raw_decode(text, i)
            except json.JSONDecodeError:
                i += 1
                continue
            out.append(value)
            i = end
        else:
            i += 1
    return out


def _norm(s: str) -> str:
    s = s.lower().strip().strip(".\"'`*")
    s = re.sub(r"^(a|an|the)\s+", "", s)
    return re.sub(r"[^a-z0-9]", "", s)


def _match_names(items: Sequence[Any], names: Sequence[str]) -> set[str]:
    lookup = {_norm(n): n for n in names}
    out = set()
    for it in items:
        if isinstance(it, str):
            key = _norm(it)
            if key in lookup:
                out.add(lookup[key])
            elif key.endswith("s") and key[:-1] in lookup:  # plural
                out.add(lookup[key[:-1]])
    return out


def parse_list_reply(text: str, names: Sequence[str]) -> set[str] | None:
    """The object names a list-style reply calls relevant, or None if it cannot be read.

    Reads, in order: the last JSON object with a list under ``"relevant"`` (or
    any single list value); the last bare JSON list of strings; names found on
    the last line that starts with ``Answer``/``Relevant``/``Final``.
    """
    values = json_values(text)
    for v in reversed(values):
        if isinstance(v, dict):
            lst = v.get("relevant")
            if lst is None:
                lists = [x for x in v.values() if isinstance(x, list)]
                lst = lists[0] if len(lists) == 1 else None
            if isinstance(lst, list):
                return _match_names(lst, names)
    for v in reversed(values):
        if isinstance(v, list) and all(isinstance(x, str) for x in v):
            return _match_names(v, names)
    lines = [ln for ln in text.splitlines() if re.match(r"\s*\**\s*(final answer|answer|relevant)\b", ln, re.I)]
    if lines:
        line = lines[-1].split(":", 1)[-1]
        if re.search(r"\bnone\b", line, re.I):
            return set()
        found = {n for n in names if re.search(r"\b" + re.escape(n.lower()) + r"s?\b", line.lower())}
        return found if found else None
    return None


_WORD_TRUE = {"yes", "true"}
_WORD_FALSE = {"no", "false"}


def parse_bool_reply(text: str, first_word: bool = False) -> bool | None:
    """The yes/no of a single-object reply, or None if it cannot be read.

    Reads the last JSON object with a boolean (or yes/no string) under
    ``"relevant"`` / ``"answer"``; else the first word (``first_word``, for the
    binary style) or the last yes/no/true/false word of the reply.
    """
    for v in reversed(json_values(text)):
        if isinstance(v, dict):
            for key in ("relevant", "answer", "needed"):
                x = v.get(key)
                if isinstance(x, bool):
                    return x
                if isinstance(x, str) and x.strip().lower() in _WORD_TRUE | _WORD_FALSE:
                    return x.strip().lower() in _WORD_TRUE
    words = re.findall(r"[a-z]+", text.lower())
    if first_word and words and words[0] in _WORD_TRUE | _WORD_FALSE:
        return words[0] in _WORD_TRUE
    for w in reversed(words):
        if w in _WORD_TRUE | _WORD_FALSE:
            return w in _WORD_TRUE
    return None
