"""Write generated Markdown into README.md between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->``.

The README's tables and figures come from the scripts in this folder; none
of their numbers is typed in by hand.  Each block records the command that
produced it.
"""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def replace_block(name: str, text: str, readme: Path = README) -> bool:
    """Replace the block ``name`` in the README; returns False (and changes nothing) when the markers are absent."""
    src = readme.read_text()
    pattern = re.compile(rf"(<!-- {re.escape(name)}:start -->\n).*?(<!-- {re.escape(name)}:end -->)", re.S)
    if not pattern.search(src):
        return False
    readme.write_text(pattern.sub(lambda m: m.group(1) + text.rstrip() + "\n" + m.group(2), src))
    return True
