"""A precomputed, vectorised index over one nuPlan map: the map side of per-step signals.

`MapIndex.of(nuplan_map)` is built once per `etl.nuplan.maps.NuPlanMap` object and cached
while that object lives. Its queries are plain numpy over many points at once, with no shapely
call per point. The signal code calls them for 15 candidate plans × 80 steps × 4 footprint
corners at a time, and the ETL calls them for whole logs.

Conventions, as in `etl.nuplan.maps`:

* Points ``xy`` are float64 ``[P, 2]`` in the map's projected CRS, in metres.
* Angles are in radians, counter-clockwise. Lateral offsets are positive to the left.
* A *node* is a `NuPlanMap` lane-graph node: the lanes ``0 … L-1``, then the connectors.
  ``s`` is the arc length in metres from the start of a node's baseline.
* Per-point results are arrays ``[P]``. ``node == -1`` means "no lane". Float queries answer
  NaN for such points, integer queries answer -1.

How it works:

* **Nearest segment on a grid.** Region boundaries and node baselines are cut into straight
  segments. A uniform grid lists for each cell every segment that can be the nearest one for
  some point of the cell, within a search radius (see `_candidates`). "Nearest" means of the
  whole region, or of one node for baselines. A query gathers its cell's list, stored as padded
  rows in tiers of similar length, and computes point–segment distances for all points at once.
* **Signed distance.** Distances are exact to float64 rounding. The sign comes from a per-cell
  side computed once at build time with `shapely.contains_xy`. In cells that the boundary
  crosses, the sign comes from the nearest segment instead. The rings are oriented, so the
  inside is on a segment's left. At a vertex, the sign uses the sum of the two edge normals.
* **Lane association.** `locate` works like `NuPlanMap.lanes_at`. A node's corridor
  (``|offset| ≤ width / 2``, flat ends) stands in for its polygon. Among the nodes whose
  corridor holds the point, `locate` picks the one with the least
  ``distance + HEADING_WEIGHT_M_PER_RAD × |heading error|``. It then gives the point's frame
  as `NuPlanMap.project_to_baseline` does.
* **Along the lanes.** "Ahead" follows one successor per node: the straightest one, or a route
  successor when a route mask is given. Per-node tables hold the distance from each node's start
  to the first event downstream, for each successor choice. A query therefore costs O(1) per
  point.

The package, lowest module first (each imports only those above it in this list):

* `constants`: query radii, weights and caps, cell sizes, the layout of the grids' cell codes.
* `results`: the result types `LaneFix`, `Ahead` and `LaneEvents`.
* `kit`: array helpers (point–segment distances, polygon rings, grouped sums, angle wrapping).
* `kernels`: the numba kernels (a cell's code, region distances, corridor pick, tie break).
* `grids`: segment grids (`_SegmentGrid`, `_candidates`) and region grids (`_RegionGrid`).
* `chains`: successor chains (`_Chain`) and their along-lane tables.
* `index`: `MapIndex`, the queries.
"""

from features.geometry.constants import (
    CORRIDOR_TOLERANCE_M,
    HEADING_WEIGHT_M_PER_RAD,
    LOCATE_RADIUS_M,
    REGION_CAPS_M,
    STOP_KINDS,
)
from features.geometry.index import MapIndex

__all__ = [
    "CORRIDOR_TOLERANCE_M",
    "HEADING_WEIGHT_M_PER_RAD",
    "LOCATE_RADIUS_M",
    "MapIndex",
    "REGION_CAPS_M",
    "STOP_KINDS",
]
