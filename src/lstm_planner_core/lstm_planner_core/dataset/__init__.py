"""Dataset builder and loader: expert paths on many maps, one shard per map, resumable.

Building (the paper's training-data phase): for every map, ``pairs_per_map`` start/goal pairs
(``paper``: start in Cs, goal in Cg; ``anywhere``: any free points; drawn by
:func:`lstm_planner_core.queries.sample_queries`), one expert query per pair
(:mod:`lstm_planner_core.expert`), then a node-count filter so that all kept paths of a shard
have the same node count T: ``mode`` keeps the paths whose node count equals the most common
one (the paper's filter; a tie goes to the smaller count), ``resample`` resamples every path by
arc length to ``resample_nodes`` nodes, and ``vertices`` keeps every vertex of the expert's path
and spreads the remaining nodes over its longest segments (the same polyline, so it stays
collision-free however tight its corners are; arc-length resampling cuts corners, and on maps
with narrow passages most of its paths then collide and are dropped). Every stored path is
re-checked after rounding to float32 with the exact segment check, and dropped if it collides.

Maps are processed in parallel (a process pool with the spawn start method; ``workers=1`` runs
in the calling process; ``backend=BuildBackend("ray")``: one Ray task per map, see
:mod:`lstm_planner_core.dataset_ray`). Each map's shard is written atomically (temporary
file + os.replace, reproducible bytes), then recorded in ``manifest.json`` (also written
atomically). A build that is interrupted
(Ctrl-C, ``should_cancel``, or kill -9) resumes when run again with the same arguments and
output directory: recorded shards are kept (their sha256 is verified), a shard written but not
yet recorded is adopted after verification, and only missing maps are built. Shards are
deterministic: the same configuration gives the same bytes whatever the number of workers and
however often the build was interrupted (the npz members carry a fixed timestamp).

The builder never deletes or replaces a file it did not create: a ``shard_NNNNN.npz`` that the
manifest does not record and that is not a shard of this build, or any symlink in place of the
manifest or a shard, stops the build with a :class:`DatasetError` and is left untouched. Its
temporary files are named ``.<file>.lstm-planner-tmp-<pid>-<thread>``; only such files left by
a killed build are removed.

Worker processes die with the builder, whatever kills it: on Linux each sets a parent-death
signal (``PR_SET_PDEATHSIG``, SIGKILL) as it starts, and everywhere a watcher thread exits the
worker once its parent process is gone.

Directory layout::

    manifest.json        format_version, config (+ config_hash), teacher, seeds, counts,
                         complete flag, and one entry per finished shard
    shard_00000.npz      one per map, index = map index

Shard format (``numpy.load``; all arrays, world metres, REP 103 map frame):

    grid          int8    [H, W]     occupancy (-1 unknown, 0..100), row 0 = smallest y
    resolution_m  float64 []         cell size (m)
    origin_xy_m   float64 [2]        world (x, y) of the corner of cell (0, 0)
    obstacles     float64 [K, 4]     rectangles (x_min, y_min, x_max, y_max); K = 0 when unknown
    obstacle_groups int64 [K]        optional: shape index of each rectangle (multi-box shapes
                                     of the varied generator; absent = one shape per box)
    starts        float32 [N, 2]     start of each kept path (= paths[:, 0])
    goals         float32 [N, 2]     goal of each kept path (= paths[:, -1])
    paths         float32 [N, T, 2]  kept paths, start first, goal last, same T within a shard
    attempted     int64   []         number of start/goal pairs planned for this map
    map_seed      int64   []         generator seed of the map (-1 for given maps)
    map_index     int64   []         index of the map in the build
    node_counts   int32   [M]        node count of every solved path before filtering
    config_hash   str     []         the manifest's config_hash (guards against mixing builds)
    format_version int64  []

See docs/DATASET_FORMAT.md for the same description with the manifest's fields.

Modules: :mod:`.config` (settings, errors, typed results), :mod:`.filters` (node-count filters),
:mod:`.files` (names, hashes, atomic writes, the manifest's reading), :mod:`.shards` (one
map's shard), :mod:`.workers` (worker lifetime), :mod:`.build` (the build), :mod:`.load`.
"""

from lstm_planner_core.dataset.build import build_dataset
from lstm_planner_core.dataset.config import (
    FORMAT_VERSION,
    MANIFEST_NAME,
    NODE_FILTERS,
    PAIR_SAMPLINGS,
    BuildProgress,
    BuildSummary,
    DatasetConfig,
    DatasetError,
    MapSamples,
)
from lstm_planner_core.dataset.files import manifest_hash, shard_name
from lstm_planner_core.dataset.filters import mode_filter, resample_keep_vertices, resample_path
from lstm_planner_core.dataset.load import load_dataset
from lstm_planner_core.dataset.shards import write_shard

__all__ = [
    "FORMAT_VERSION", "MANIFEST_NAME", "NODE_FILTERS", "PAIR_SAMPLINGS", "BuildProgress",
    "BuildSummary", "DatasetConfig", "DatasetError", "MapSamples", "build_dataset",
    "load_dataset", "manifest_hash", "mode_filter", "resample_keep_vertices", "resample_path",
    "shard_name", "write_shard",
]
