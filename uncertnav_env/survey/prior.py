"""Prior maps: the collision benchmark's map of one method (:data:`~.methods.METHODS`) for one world, from its
mapping run of that world (seed :data:`SURVEY_SEED`), built once and kept on disk.

A map is the SLAM map and, for an uncertainty method, its uncertainty map (Algorithm 1) as the map_server
images the benchmark's costmaps read (:func:`~.mapping_run.layered_costs` stacks them). They are what
``uncertnav-benchmark`` builds for that world with the same settings, bit for bit.

**Cache.** Maps live in ``<cache>/prior_maps/<world>-<method>-<key>.npz``, ``<cache>`` being
``$UNCERTNAV_CACHE_DIR`` (a literal path), else ``$XDG_CACHE_HOME/uncertnav_env``, else
``~/.cache/uncertnav_env``. The key is a sha256 over what makes the map: the world's content (its solids,
goals and start, not its file's layout or name), the method, the settings (:class:`~.mapping_run.SurveyConfig`
less the weights folder), the sha256 of the method's weights file, the seed, :data:`PRIOR_MAP_VERSION` and the
package version. A missing entry, or one made from anything else (another key), is built (the mapping run and
the map: about 20 s for the university floor on an idle machine, with a progress bar on stderr); a file that
cannot be read back whole and checked (its checksum, key, grid and images) is rebuilt with a
:class:`PriorMapCacheWarning`, never used. Files are written atomically, and one lock
(``prior_maps/.build.lock``) keeps two processes from building at once: the second waits, then reads what the
first wrote.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import sys
import warnings
import zipfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from uncertnav_env.atomic import atomic_write_bytes
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap
from uncertnav_env.models.registry import weights_files
from uncertnav_env.planning.costmap import CostmapParams
from uncertnav_env.provenance import file_sha256, package_version
from uncertnav_env.safe_io import check_archive, parse_json
from uncertnav_env.survey.mapping_run import SurveyConfig, layered_costs, survey_world
from uncertnav_env.survey.methods import METHODS, MapMethod
from uncertnav_env.world.model import World

PRIOR_MAP_VERSION = 1
"""Format and content version of the cached maps: bumped whenever the code changes what a map holds (the key
covers the inputs, not the code)."""
SURVEY_SEED = 0
"""The mapping run's seed: the benchmark's default (``BenchmarkConfig.seeds``)."""
CACHE_DIR_ENV = "UNCERTNAV_CACHE_DIR"
"""The environment variable naming the cache folder (default: ``$XDG_CACHE_HOME/uncertnav_env`` or
``~/.cache/uncertnav_env``)."""
FOLDER = "prior_maps"
"""The cache folder's subfolder of prior maps."""
_MAX_UNPACKED = 2**30
"""Most bytes a cached map may unpack to (a 4,000 x 4,000-cell floor takes 32 MB)."""


class PriorMapCacheWarning(UserWarning):
    """A cached prior map could not be used (unreadable, truncated, altered) and is being rebuilt."""


@dataclass(frozen=True, eq=False)
class PriorMap:
    """One world's map of one method: the SLAM map ``slam`` and the method's uncertainty map ``layer`` (None for
    ``"slam"``), both on ``grid``; ``key`` is its cache key, ``path`` its cache file."""

    world: str
    method: MapMethod
    slam: RosMap
    layer: RosMap | None
    key: str
    path: Path

    @property
    def grid(self) -> GridSpec:
        return self.slam.grid

    def costs(self, params: CostmapParams) -> np.ndarray:
        """The method's layered costmap (uint8 ``(rows, cols)``), as the benchmark plans on it."""
        return layered_costs(self.slam, self.layer, params)


def cache_dir() -> Path:
    """The cache folder: ``$UNCERTNAV_CACHE_DIR``, else ``$XDG_CACHE_HOME/uncertnav_env`` (an absolute
    ``XDG_CACHE_HOME``), else ``~/.cache/uncertnav_env``."""
    named = os.environ.get(CACHE_DIR_ENV)
    if named:
        return Path(named)
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    return (Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache") / "uncertnav_env"


def world_digest(world: World) -> str:
    """sha256 (hex) of what the maps of ``world`` depend on: every solid (footprint, material, height interval,
    obstacle and part, in order), the goals and the start; not its name, description or file layout."""
    digest = hashlib.sha256()
    shape = {
        "start": [float(v) for v in world.start],
        "goals": [[g.name, float(g.xy[0]), float(g.xy[1])] for g in world.goals],
        "solids": [
            [s.material, float(s.z_min), float(s.z_max), int(s.obstacle), s.part] for s in world.solids
        ],
    }
    digest.update(json.dumps(shape).encode())
    for s in world.solids:
        digest.update(np.ascontiguousarray(s.polygon, dtype=np.float64).tobytes())
    return digest.hexdigest()


def method(name: str) -> MapMethod:
    """The map method ``name`` (a key of :data:`~.methods.METHODS`), else ``ValueError`` listing them."""
    if not isinstance(name, str) or name not in METHODS:
        raise ValueError(f"unknown map {name!r} (known: {', '.join(METHODS)})")
    return METHODS[name]


def cache_key(world: World, map_method: MapMethod, config: SurveyConfig) -> str:
    """The cache key (sha256 hex) of ``world``'s map of ``map_method`` under ``config`` (module docstring);
    a weights file the method needs but ``config.weights_dir`` lacks is a ``FileNotFoundError`` naming it."""
    weights = {}
    for path in weights_files([map_method.estimator], config.weights_dir):
        if not path.is_file():
            raise FileNotFoundError(
                f"the {map_method.key!r} map needs the weights file {str(path)!r}: not found"
            )
        weights[path.name] = file_sha256(path)
    inputs = {
        "format": PRIOR_MAP_VERSION,
        "package": package_version(),
        "world": world_digest(world),
        "seed": SURVEY_SEED,
        "method": asdict(map_method),
        "settings": asdict(replace(config, methods=(), weights_dir=None)),
        "weights": weights,
    }
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def cache_path(world: World, map_method: MapMethod, key: str, folder: Path | None = None) -> Path:
    """The cache file of a map: ``<folder>/prior_maps/<world>-<method>-<key[:16]>.npz`` (default folder:
    :func:`cache_dir`; the world name with other characters than letters, digits, ``_.-`` replaced)."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", world.name)[:48] or "world"
    return (
        (cache_dir() if folder is None else Path(folder)) / FOLDER / f"{name}-{map_method.key}-{key[:16]}.npz"
    )


def prior_maps(
    world: World, names: Sequence[str], config: SurveyConfig | None = None, folder: Path | None = None
) -> dict[str, PriorMap]:
    """``world``'s maps of the methods ``names`` under ``config`` (default :class:`SurveyConfig`; its
    ``methods`` are ignored): read from the cache (``folder``, default :func:`cache_dir`), the missing ones
    built by one mapping run and written there."""
    config = SurveyConfig() if config is None else config
    methods = [method(n) for n in dict.fromkeys(names)]
    where = {}
    for m in methods:
        key = cache_key(world, m, config)
        where[m.key] = (m, key, cache_path(world, m, key, folder))
    found = {k: _read(world, m, key, path) for k, (m, key, path) in where.items()}
    if all(found.values()):
        return found
    lock = next(iter(where.values()))[2].parent / ".build.lock"
    with _BuildLock(lock):
        for k, (m, key, path) in where.items():  # another process may have built them while we waited
            found[k] = found[k] or _read(world, m, key, path, quiet=True)
        todo = [where[k] for k, v in found.items() if v is None]
        if todo:
            found.update(_build(world, todo, config))
    return found


def prior_map(
    world: World, name: str, config: SurveyConfig | None = None, folder: Path | None = None
) -> PriorMap:
    """``world``'s map of the method ``name`` (:func:`prior_maps`)."""
    return prior_maps(world, [name], config, folder)[method(name).key]


def _build(
    world: World, todo: list[tuple[MapMethod, str, Path]], config: SurveyConfig
) -> dict[str, PriorMap]:
    """Survey ``world`` once for the methods of ``todo`` and write each map to its cache file."""
    methods = tuple(m for m, _, _ in todo)
    stages = ["mapping run", "SLAM map", *(f"{m.key} map" for m in methods if m.estimator is not None)]
    keys = ", ".join(m.key for m in methods)
    with tqdm(
        total=len(stages), desc=f"prior map of {world.name} ({keys})", unit="stage", file=sys.stderr
    ) as bar:

        def progress(stage: str) -> None:
            bar.update(stages.index(stage) - bar.n)
            bar.set_postfix_str(stage)

        survey = survey_world(
            world,
            replace(config, methods=tuple(dict.fromkeys((METHODS["slam"], *methods)))),
            SURVEY_SEED,
            progress,
        )
        bar.update(len(stages) - bar.n)
    out = {}
    for m, key, path in todo:
        prior = PriorMap(world.name, m, survey.maps["slam"], survey.maps.get(m.key) if m.estimator else None,
                         key, path)  # fmt: skip
        _write(prior)
        out[m.key] = prior
    return out


def _images(prior: PriorMap) -> dict[str, RosMap]:
    return {"slam": prior.slam} if prior.layer is None else {"slam": prior.slam, "layer": prior.layer}


def _checksum(arrays: dict[str, np.ndarray], meta: dict) -> str:
    """sha256 (hex) of the stored ``arrays`` and the metadata ``meta`` (without its checksum)."""
    digest = hashlib.sha256(
        json.dumps({k: v for k, v in meta.items() if k != "checksum"}, sort_keys=True).encode()
    )
    for name in sorted(arrays):
        digest.update(f"{name}:{arrays[name].dtype.str}:{arrays[name].shape}".encode())
        digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    return digest.hexdigest()


def _write(prior: PriorMap) -> None:
    """Write ``prior`` to its cache file atomically: the images, and JSON metadata with the key, the grid, each
    map's encoding and a checksum over all of it."""
    grid = prior.grid
    maps = _images(prior)
    arrays = {name: m.image for name, m in maps.items()}
    meta = {
        "format": PRIOR_MAP_VERSION,
        "key": prior.key,
        "world": prior.world,
        "method": prior.method.key,
        "grid": {"origin": list(grid.origin), "resolution": grid.resolution, "shape": list(grid.shape)},
        "maps": {
            name: {"mode": m.mode, "negate": m.negate, "occupied": m.occupied_thresh, "free": m.free_thresh}
            for name, m in maps.items()
        },
    }
    meta["checksum"] = _checksum(arrays, meta)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta=np.array(json.dumps(meta)), **arrays)
    atomic_write_bytes(prior.path, buffer.getvalue())


def _read(world: World, m: MapMethod, key: str, path: Path, quiet: bool = False) -> PriorMap | None:
    """The cached map at ``path`` if it is there, whole and made for ``key``; None otherwise (with a
    :class:`PriorMapCacheWarning` for a file that exists but cannot be used, unless ``quiet``)."""
    if not path.exists():
        return None
    try:
        prior = _parse(world, m, key, path)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError, zipfile.BadZipFile) as exc:
        if not quiet:
            warnings.warn(f"prior map cache {path}: unusable ({exc}); rebuilding it", PriorMapCacheWarning,
                          stacklevel=3)  # fmt: skip
        return None
    return prior


def _parse(world: World, m: MapMethod, key: str, path: Path) -> PriorMap:
    check_archive(path, limit=_MAX_UNPACKED)
    with np.load(path, allow_pickle=False) as data:
        meta = parse_json(str(data["meta"][()]), f"{path} meta")
        names = ["slam"] if m.estimator is None else ["slam", "layer"]
        if sorted(data.files) != sorted(["meta", *names]):
            raise ValueError(f"holds {sorted(data.files)}")
        arrays = {name: data[name] for name in names}
    if meta.get("checksum") != _checksum(arrays, meta):
        raise ValueError("checksum mismatch")
    if meta.get("format") != PRIOR_MAP_VERSION or meta.get("key") != key or meta.get("method") != m.key:
        raise ValueError("made for another key")
    g = meta["grid"]
    grid = GridSpec(tuple(g["origin"]), g["resolution"], tuple(g["shape"]))
    maps = {}
    for name in names:
        e = meta["maps"][name]
        maps[name] = RosMap(arrays[name], grid, e["mode"], bool(e["negate"]), e["occupied"], e["free"])
    return PriorMap(world.name, m, maps["slam"], maps.get("layer"), key, path)


class _BuildLock:
    """The advisory ``flock`` of the prior-map folder's ``.build.lock`` (kept, never deleted): held while maps
    are built; a second process says on stderr that it waits, then waits."""

    def __init__(self, path: Path):
        self.path, self._fd = path, None

    def __enter__(self) -> _BuildLock:
        import fcntl

        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise OSError(
                f"prior maps: cannot write the cache folder {self.path.parent} ({exc.strerror or exc}); set "
                f"{CACHE_DIR_ENV} to a folder you can write"
            ) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another process building prior maps (lock {self.path})", file=sys.stderr)
            fcntl.flock(fd, fcntl.LOCK_EX)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the flock
            self._fd = None
