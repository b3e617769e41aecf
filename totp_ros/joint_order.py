"""Joints in any order: map the joint names of a message or file onto the retimed joints."""
from __future__ import annotations

from typing import Sequence

from .core.errors import RetimingError


def column_order(names: Sequence[str], retimed: Sequence[str]) -> list[int]:
    """Index into `names` (the caller's columns) of each retimed joint, in the retimer's order.

    `names` must name every retimed joint exactly once, in any order; RetimingError otherwise,
    with a message that names the joint. Back to the caller's order: numpy.argsort(order).
    """
    names = list(names)
    if not names:
        raise RetimingError(f"joint_names is empty; name the retimed joints "
                            f"({', '.join(retimed)})")
    seen: dict[str, int] = {}
    for k, name in enumerate(names):
        if name in seen:
            raise RetimingError(f"joint {name} is named twice in joint_names")
        if name not in retimed:
            raise RetimingError(f"unknown joint {name}: not one of the retimed joints "
                                f"({', '.join(retimed)})")
        seen[name] = k
    missing = [name for name in retimed if name not in seen]
    if missing:
        raise RetimingError(f"joint_names is missing {', '.join(missing)}: name every retimed "
                            f"joint ({', '.join(retimed)}), in any order")
    return [seen[name] for name in retimed]
