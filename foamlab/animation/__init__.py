"""foamlab.animation: a preset's clip, simulated once and rendered frame by frame in parallel.

Data flow: ``Scene`` -> ``Simulator`` (sequential in time, in the calling process) -> one
``FoamState`` a frame -> a farm (foamlab/animation/farm.py: this process, or Dask workers on this
machine or a cluster) renders it with ``foamlab.render`` -> a PNG a frame with its metadata
(foamlab/animation/frames.py: names, the key that lets a rerun skip finished frames) -> a video
(foamlab/animation/encode.py: MP4 H.264 and GIF). ``python -m foamlab animate`` is the command
(foamlab/animation/command.py); docs/animate.md tells the whole story.
"""

from .encode import encode_gif, encode_mp4
from .frames import FramePlan, frame_key, is_done

__all__ = ["FramePlan", "frame_key", "is_done", "encode_mp4", "encode_gif"]
