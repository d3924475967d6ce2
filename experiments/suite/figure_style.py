"""What every suite figure shares: one colour per control (the same in every figure of every
suite, so a reader learns it once), the order controls are drawn in, the print-size fonts,
and saving a figure in the three formats a paper needs (PNG at 300 dpi, PDF, SVG)."""

from __future__ import annotations

import logging
import os
import re
import zlib
from pathlib import Path
from typing import Any

# Okabe-Ito colours (distinguishable with the common colour-vision deficiencies), one per
# control family. A family is the control's name without its training seed ("sac-s1-first" is
# "sac-first"). The oracle is drawn in greys: it is a bound, not a control.
CONTROL_COLOURS: dict[str, str] = {
    "solo-human": "#E69F00",
    "solo-ai": "#56B4E9",
    "task-best": "#009E73",
    "random": "#9A9A9A",
    "sac": "#0072B2",
    "sac-first": "#CC79A7",
    "sb3": "#D55E00",
    "lookahead": "#5E3C99",
}
# For controls the table does not name (a team's third driver, a plugin manager): a stable
# choice by name, so that the colour does not depend on which other controls a figure has.
SPARE_COLOURS = ("#882255", "#44AA99", "#999933", "#AA4499", "#117733", "#661100")
ORACLE_KNOWN = "#E2E2E2"  # the oracle's proven lower bound
ORACLE_EDGE = "#4D4D4D"
ORACLE_HATCH = "////"  # the band the oracle's search left undecided

# Drawing order by family: drivers first, then the references and managers from the weakest.
FAMILY_ORDER = ("solo-", "task-best", "random", "sac", "sac-first", "sb3", "lookahead")

# Fonts for a figure printed at about 18 cm wide (a two-column page's full width).
PRINT_WIDTH_IN = 7.2
RC = {
    "font.size": 8,
    "axes.titlesize": 8.5,
    "axes.labelsize": 8,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "legend.fontsize": 7.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "svg.fonttype": "none",  # text stays text in the SVG (searchable, editable)
    "pdf.fonttype": 42,  # TrueType in the PDF, as journals ask
    "hatch.linewidth": 0.6,
}
PNG_DPI = 300
FORMATS = ("png", "pdf", "svg")

_SEED = re.compile(r"-s\d+")


def family(control: str) -> str:
    """The control without its training seed: the seeds of one manager share a colour."""
    return _SEED.sub("", control, count=1)


def colour(control: str) -> str:
    """The control's colour: by family from the table, else a stable spare by name."""
    fam = family(control)
    if fam in CONTROL_COLOURS:
        return CONTROL_COLOURS[fam]
    return SPARE_COLOURS[zlib.crc32(fam.encode()) % len(SPARE_COLOURS)]


def seed_shade(hex_colour: str, index: int) -> tuple[float, float, float]:
    """The family colour lightened for the index-th seed drawn on its own (no aggregate): the
    seeds stay recognisably one family and still tell apart."""
    r, g, b = (int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5))
    mix = min(0.3 * index, 0.6)
    return (r + (1 - r) * mix, g + (1 - g) * mix, b + (1 - b) * mix)


def order_key(control: str) -> tuple[int, str]:
    """Where a control goes in the drawing order (solo drivers first, unknown families last);
    within a family the caller's order is kept (sorting is stable)."""
    fam = family(control)
    for i, prefix in enumerate(FAMILY_ORDER):
        if fam == prefix or (prefix.endswith("-") and fam.startswith(prefix)):
            return (i, "")
    return (len(FAMILY_ORDER), fam)


def save(fig: Any, stem: Path) -> list[Path]:
    """Write ``stem.png`` (300 dpi), ``stem.pdf`` and ``stem.svg``. Each file is written beside
    itself under a temporary name and renamed, so an interrupted run leaves no half-written
    figure under the name the report links to."""
    paths = []
    fonts = logging.getLogger("fontTools")  # the PDF's font subsetting reports at INFO
    level = fonts.level
    fonts.setLevel(logging.WARNING)  # the programs log INFO on stderr: keep it theirs
    try:
        for fmt in FORMATS:
            path = stem.with_name(f"{stem.name}.{fmt}")
            tmp = stem.with_name(f".{stem.name}.{fmt}.part")
            fig.savefig(tmp, format=fmt, dpi=PNG_DPI if fmt == "png" else None)
            os.replace(tmp, path)
            paths.append(path)
    finally:
        fonts.setLevel(level)
    return paths
