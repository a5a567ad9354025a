"""RGB-D templates rendered from an object's Gaussians (build stage ``templates``)."""

from pgpose.templates.render import TemplatesConfig, render_templates
from pgpose.templates.stage import TEMPLATES_FILE, load_templates, templates_stage
from pgpose.templates.templates import TemplateSet
from pgpose.templates.viewpoints import fibonacci_sphere, hemisphere_directions, look_at, rotation_between

__all__ = [
    "TEMPLATES_FILE",
    "TemplateSet",
    "TemplatesConfig",
    "fibonacci_sphere",
    "hemisphere_directions",
    "load_templates",
    "look_at",
    "render_templates",
    "rotation_between",
    "templates_stage",
]
