"""The ``templates`` build stage and :func:`load_templates`."""

from __future__ import annotations

from typing import Any

import numpy as np

from pgpose import config as _config
from pgpose.build import BuildContext, build_stage
from pgpose.templates.cache import cache_path, load_cached, save_cached
from pgpose.templates.render import TemplatesConfig, render_templates
from pgpose.templates.templates import TemplateSet

#: Record extra written by the stage.
TEMPLATES_FILE = "templates.npz"

#: Camera distance, in object diameters, of templates rendered for a record that has none.
FALLBACK_DISTANCE = 3.0


@build_stage("templates", config=TemplatesConfig, order=10)
def templates_stage(ctx: BuildContext, cfg: TemplatesConfig) -> dict[str, Any]:
    """Render the record's RGB-D templates (``templates.npz``).

    The cameras look at the centre of the object's box from ``cfg.distance_scale`` times the
    median distance of the reference cameras to that centre.
    """
    center = np.asarray(ctx.obj.box3d, dtype=np.float64).mean(axis=0)
    eyes = np.stack([_camera_centre(v.T_cam_obj.numpy()) for v in ctx.views])
    offsets = eyes - center
    distance = float(np.median(np.linalg.norm(offsets, axis=1))) * cfg.distance_scale
    up = offsets.mean(axis=0)
    tpl = render_templates(ctx.gaussians, center, distance, ctx.diameter, cfg, up=up, progress=ctx.progress)
    return {TEMPLATES_FILE: tpl.to_arrays()}


def _camera_centre(T_cam_obj: np.ndarray) -> np.ndarray:
    T = np.asarray(T_cam_obj, dtype=np.float64)
    return -T[:3, :3].T @ T[:3, 3]


def load_templates(record: Any, cfg: TemplatesConfig | None = None) -> TemplateSet:
    """The templates of an object record.

    Records built with the ``templates`` stage hold them (``templates.npz``). For others (e.g.
    a record written by hand) they are rendered now with ``cfg`` from the record's Gaussians,
    looking at the box centre from :data:`FALLBACK_DISTANCE` diameters, and cached under
    ``<record>/cache/``.

    Args:
        record: an :class:`~pgpose.record.ObjectRecord`.
        cfg: settings of templates rendered on demand (default :class:`TemplatesConfig`).

    Returns:
        The record's templates.

    Raises:
        RecordError: the stored templates are malformed.
    """
    if TEMPLATES_FILE in record.extra_names():
        return TemplateSet.from_arrays(record.extra(TEMPLATES_FILE), str(record.extra_path(TEMPLATES_FILE)))
    cfg = cfg or TemplatesConfig()
    path = cache_path(record, "templates", {"cfg": _config.to_dict(cfg), "gaussians": record.meta.checksums.get("gaussians.ply")})
    cached = load_cached(path)
    if cached is not None:
        return TemplateSet.from_arrays(cached, str(path))
    meta = record.meta
    g = record.gaussians
    tpl = render_templates(g, record.center, FALLBACK_DISTANCE * meta.diameter * cfg.distance_scale, meta.diameter, cfg)
    save_cached(path, tpl.to_arrays())
    return tpl
