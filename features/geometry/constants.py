"""The map index's constants: query radii, weights and caps, cell sizes, and the layout of the
grids' cell codes that the compiled kernels decode."""

from __future__ import annotations

import numpy as np

from features.catalogue import SIGNALS

_CAPS = {s.name: s.cap for s in SIGNALS}
#: Signed-distance caps [m] that region grids are built for (the catalogue's channel caps);
#: a query may ask for any cap up to its region's.
REGION_CAPS_M: dict[str, float] = {
    "drivable": _CAPS["drivable_margin"], "intersections": _CAPS["in_intersection"],
    "crosswalks": _CAPS["in_crosswalk"], "carpark_areas": _CAPS["in_carpark"]}
DEFAULT_REGION_CAP_M = 5.0  # other polygon layers, e.g. "walkways"
LOCATE_RADIUS_M = 6.0  # a point farther than this from every baseline has no lane
HEADING_WEIGHT_M_PER_RAD = 5.0  # as NuPlanMap.lanes_at
CORRIDOR_TOLERANCE_M = 0.01  # a corridor holds points up to width / 2 + this from its baseline
LANE_CELL_M = 1.0  # cell of the lane grid
SAMPLE_SPACING_M = 1.0  # baseline samples (curvature, LaneFix.sample) are at most this apart
TURN_THRESHOLD_RAD = np.radians(30.0)  # a connector turning more than this is a turn
STOP_LINE_MIN_CROSSING_RAD = np.radians(30.0)  # baselines must cross elongated stop lines
STOP_KINDS = {"none": 0, "traffic_light": 1, "stop_sign": 2, "other": 3}
AHEAD = ("stop_line", "intersection", "crosswalk", "route_end")  # what dist_ahead measures

_LUT_STEP_M = 0.5  # arc-length lookup table of the baselines
_REFINE = 5  # candidate lists are refined on a 5 × 5 lattice of samples per cell …
_REGION_REFINE = 9  # … 9 × 9 for region grids (docs/tuning.md, "Region grid lattice")
_PAGE_BITS = 4  # the grids' cell tables come in pages of 16 × 16 cells
_PAGE = 1 << _PAGE_BITS
_TIER_BITS = 3  # cell code = row << 3 | tier
_TIER_SIZES = (4, 8, 16, 32, 64)  # padded lengths of candidate lists (+ the longest one)
_OUTSIDE, _INSIDE = -1, -2  # codes of cells without candidates
_FAR = 1e9  # where the padding segment lies
_ROUTE_CACHE = 16  # successor chains kept per index (one per route mask)
