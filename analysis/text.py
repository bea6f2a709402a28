"""Numbers and tables as text, the way the paper's SPSS output prints them."""

from __future__ import annotations

import math
from collections.abc import Sequence


def fmt(v: float | None, digits: int = 3) -> str:
    """Fixed decimals like SPSS; ``inf`` and missing values in words."""
    if v is None:
        return "n/a"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if math.isnan(v):
        return "undefined"
    text = f"{v:.{digits}f}"
    return text[1:] if text.startswith("-") and not text.strip("-0.") else text  # no "-0.000"


def fmt_p(p: float) -> str:
    """p as SPSS prints it (0.000 when below 0.0005), with a scientific form for small ones."""
    if p < 0.0005:
        return f"0.000 ({p:.1e})" if p > 0 else "0.000"
    return f"{p:.3f}"


def grid(headers: Sequence[str], rows: Sequence[Sequence[str]], *, markdown: bool) -> str:
    """A text table: pipes for Markdown, aligned columns for a terminal."""
    if markdown:
        out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
        out.extend("| " + " | ".join(r) + " |" for r in rows)
        return "\n".join(out)
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
    out = [line, "  ".join("-" * w for w in widths)]
    for r in rows:
        cells = [
            c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        out.append("  ".join(cells))
    return "\n".join(out)


def heading(text: str, level: int, markdown: bool) -> str:
    """``#`` headings for Markdown; underlined ones for a terminal."""
    if markdown:
        return "#" * level + " " + text
    return text + "\n" + ("=" if level <= 2 else "-") * len(text)
