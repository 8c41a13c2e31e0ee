"""Backend options: the user's options laid over defaults.

Options pass through to the backend untouched; hybrid_qp only sets defaults beneath them
(silent output, an interface's and a backend's required settings). A nested dict -- a CasADi
plugin's own options, ``{"osqp": {...}}`` -- is merged one level deep, so a user value for
one plugin setting does not drop the silent defaults beside it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["merge_options"]


def merge_options(defaults: Mapping[str, Any], user: Mapping[str, Any]) -> dict[str, Any]:
    """User options over defaults; a nested dict is merged one level deep (a new dict)."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in defaults.items()}
    for k, v in user.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out
