"""Colours and labels of primitives, shared by the figures, the replay and the map pictures."""

from __future__ import annotations

#: Primitive colours: tab10, then the light tab20 shades (cycled beyond 20).
_PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
    "#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5",
    "#c49c94", "#f7b6d2", "#c7c7c7", "#dbdb8d", "#9edae5",
)  # fmt: skip
_STOP_COLOR = (0.6, 0.6, 0.6)


def primitive_color(signed_primitive: int) -> tuple[float, float, float]:
    """RGB colour in [0, 1] of a signed primitive (shared by the figures and the viewer).

    ``+i`` gets the palette colour of ``i``; ``-i`` the same hue darkened by
    35 %; ``0`` (stop) is grey.
    """
    if signed_primitive == 0:
        return _STOP_COLOR
    hex_color = _PALETTE[(abs(signed_primitive) - 1) % len(_PALETTE)]
    rgb = tuple(int(hex_color[k : k + 2], 16) / 255 for k in (1, 3, 5))
    if signed_primitive < 0:
        rgb = tuple(0.65 * c for c in rgb)
    return rgb  # type: ignore[return-value]


def signed_label(signed_primitive: int) -> str:
    """``"+2"``, ``"-2"`` or ``"0"``."""
    return f"{signed_primitive:+d}" if signed_primitive else "0"
