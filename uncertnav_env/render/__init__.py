"""Drawing what the env and the benchmark hold: frames as arrays (:mod:`.renderer`), their colours
(:mod:`.palette`), the pygame window (:mod:`.window`) and video files (:mod:`.video`).
Rendering only reads state. Names load on first use."""

from uncertnav_env.lazy import homes_of, lazy_getattr

_HOMES = homes_of(
    renderer="Renderer FrameState Layers LAYER_NAMES DEFAULT_LAYERS",
    window="Window",
    video="VideoWriter RecordVideo write_video",
)
__getattr__ = lazy_getattr(__name__, _HOMES)
__all__ = sorted(_HOMES)
