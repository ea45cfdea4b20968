"""Bus ids as the emulator's constructor and ``softrigid emulate`` take them: ``"1,3"`` or a
sequence, checked (integers 0..252, distinct), and ``"none"`` for a bus without the encoder board.
"""

from __future__ import annotations

from collections.abc import Sequence


def parse_ids(text: Sequence[int] | str) -> list[int]:
    """``"1,3"`` (or ``[1, 3]``) -> ``[1, 3]``; ``ValueError`` for anything that is not a list of
    distinct bus ids 0..252."""
    if isinstance(text, str):
        try:
            ids = [int(part) for part in text.replace(" ", "").split(",") if part]
        except ValueError:
            raise ValueError(
                f"bus ids {text!r}: expected integers separated by commas, e.g. 1,3"
            ) from None
    else:
        ids = list(text)
    if not ids:
        raise ValueError(f"bus ids {text!r}: expected at least one id")
    for dxl_id in ids:
        if isinstance(dxl_id, bool) or not isinstance(dxl_id, int) or not 0 <= dxl_id <= 252:
            raise ValueError(f"bus id {dxl_id!r}: expected an integer 0..252")
    if len(set(ids)) != len(ids):
        raise ValueError(f"bus ids {text!r}: an id appears twice")
    return ids


def id_or_none(text: str) -> int | None:
    """``"2"`` -> 2, ``"none"`` -> None (a bus without the encoder board); ``ValueError`` else."""
    if text.lower() in ("none", "-", ""):
        return None
    (value,) = parse_ids(text)
    return value
