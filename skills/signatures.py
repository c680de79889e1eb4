"""Keywords a backend's method takes: a caller passes newer keywords only to methods that know them.

A backend of the user's own, written before a keyword existed, keeps working as it did (an arm moves
without the approach check, a vision service measures without the taught reference). The signature is
read through ``__wrapped__`` (a journal's recording proxy exposes the backend's own there)."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any


def keywords_taken(method: Callable[..., Any], **keywords: Any) -> dict[str, Any]:
    """The items of ``keywords`` that ``method`` accepts (all of them when it takes ``**kwargs``);
    none when its signature cannot be read."""
    try:
        parameters = inspect.signature(method).parameters
    except (TypeError, ValueError):
        return {}
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return dict(keywords)
    return {name: value for name, value in keywords.items() if name in parameters}
