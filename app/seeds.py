"""Seed lists as users type them: ``"0-49"``, ``"0,3,7"`` or a mix (``"0-4,9"``)."""

from __future__ import annotations

from app.errors import shorten

MAX_SEEDS = 100_000  # a typo like 0-10000000000 is refused before a set of it is built


def parse_seeds(text: str) -> list[int]:
    """The sorted distinct seeds of ``text``; ``ValueError`` naming the bad part."""
    parts = [p.strip() for p in text.split(",")]
    ranges: list[tuple[int, int]] = []
    for part in parts:
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"{shorten(part)!r} is not a seed or a range like 0-9") from None
        if a < 0 or b < a:
            raise ValueError(f"{shorten(part)!r} is not a range of seeds ≥ 0")
        ranges.append((a, b))
    if sum(b - a + 1 for a, b in ranges) > MAX_SEEDS:
        raise ValueError(f"{shorten(text)!r} names more than {MAX_SEEDS} seeds")
    return sorted({s for a, b in ranges for s in range(a, b + 1)})
