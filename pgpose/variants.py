"""Named variants: a variant is a full, serialisable choice of components plus overrides.

Every row of the paper's ablation table (Table 2) is a named variant. Variants can also be
written as composite strings ``representation+initializer+refiner`` (``pgs+pnp+gs``,
``vanilla+retrieval+none``) and adjusted with dotted overrides::

    resolve("no-coplanarity")
    resolve("pgs+pnp+gs", ["representation.coplanarity_weight=0"])   # the same components

An override ``slot=name`` swaps the component of a slot (``initializer=retrieval``); an
override ``slot.field=value`` sets a config field of that slot's component. Resolution checks
that every component is registered and fills in every config default, so the JSON written next
to a result re-runs that result exactly.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from pgpose import config as _config
from pgpose import registry
from pgpose.errors import ConfigError, UnknownComponentError

#: Slots of a variant and the registry kind each one draws from.
SLOTS: dict[str, str] = {
    "representation": "representation",
    "initializer": "initializer",
    "refiner": "refiner",
    "segmenter": "segmenter",
    "rasterizer": "rasterizer",
    "pipeline": "pipeline",
}

#: Slots named by a composite string, in order.
COMPOSITE_SLOTS = ("representation", "initializer", "refiner")

#: Components used for slots a variant does not name.
DEFAULTS: dict[str, str] = {"segmenter": "dataset", "rasterizer": "auto", "pipeline": "default"}


@dataclass(frozen=True)
class VariantSpec:
    """An unresolved variant: component names per slot plus override strings.

    Attributes:
        name: the variant's name (``full``, ``no-planar`` ...).
        description: one line for ``pgpose variants`` and tables.
        components: component name per slot; slots not given use :data:`DEFAULTS`.
        overrides: ``key=value`` strings applied in order.
    """

    name: str
    description: str
    components: dict[str, str]
    overrides: tuple[str, ...] = ()


#: Overrides of the ``local-planes`` variant: planar GS with the paper's tight local plane
#: thresholds (DESIGN.md section 5), each plane through its inliers' centroid, lambda_plane 0.05
#: (the defaults before the face planes; README, Reconstruction).
LOCAL_PLANES: tuple[str, ...] = (
    "representation.planes.distance_threshold=0.01",
    "representation.planes.normal_threshold_deg=20",
    "representation.planes.merge_angle_deg=5",
    "representation.planes.offset_quantile=none",
    "representation.assign_distance=0.02",
    "representation.coplanarity_weight=0.05",
)

#: The paper's Table 2 rows, plus a row using classical SIFT correspondences and one with the
#: paper's local plane thresholds.
NAMED: dict[str, VariantSpec] = {
    v.name: v
    for v in [
        VariantSpec("full", "PG-Pose: planar GS + PnP initialisation + GS-Refiner",
                    {"representation": "pgs", "initializer": "pnp", "refiner": "gs"}),
        VariantSpec("no-planar", "w/o planar priors: vanilla 3DGS (photometric only)",
                    {"representation": "vanilla", "initializer": "pnp", "refiner": "gs"}),
        VariantSpec("no-coplanarity", "w/o coplanarity regularisation (planar GS, lambda_plane = 0)",
                    {"representation": "pgs", "initializer": "pnp", "refiner": "gs"},
                    ("representation.coplanarity_weight=0",)),
        VariantSpec("no-pnp", "w/o PnP initialisation: GS-Pose style template retrieval",
                    {"representation": "pgs", "initializer": "retrieval", "refiner": "gs"}),
        VariantSpec("no-refiner", "w/o GS-Refiner: the initial pose is the answer",
                    {"representation": "pgs", "initializer": "pnp", "refiner": "none"}),
        VariantSpec("pnp-sift", "PnP with classical SIFT correspondences instead of the learned ones",
                    {"representation": "pgs", "initializer": "pnp", "refiner": "gs"},
                    ("initializer.features=sift",)),
        VariantSpec("local-planes", "planar GS with the paper's tight local plane thresholds, planes through centroids",
                    {"representation": "pgs", "initializer": "pnp", "refiner": "gs"}, LOCAL_PLANES),
    ]
}

#: The rows of ``pgpose ablate --all``, in table order.
ABLATION_ROWS = ["full", "no-planar", "no-coplanarity", "no-pnp", "no-refiner", "pnp-sift"]


@dataclass
class ResolvedVariant:
    """A variant with every component checked and every config field filled in.

    Attributes:
        name: the variant name or the string it was resolved from.
        components: component name per slot.
        configs: full config dict per slot (every field, defaults included).
        overrides: the override strings that were applied.
        description: one line of description.
    """

    name: str
    components: dict[str, str]
    configs: dict[str, dict[str, Any]]
    overrides: list[str] = field(default_factory=list)
    description: str = ""

    def config(self, slot: str) -> Any:
        """The config dataclass instance of ``slot``."""
        return registry.make_config(SLOTS[slot], self.components[slot], self.configs[slot])

    def build(self, slot: str) -> Any:
        """Instantiate the component of ``slot``."""
        return registry.build(SLOTS[slot], self.components[slot], self.configs[slot])

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (see :meth:`from_dict`)."""
        return {
            "name": self.name,
            "description": self.description,
            "components": dict(self.components),
            "configs": copy.deepcopy(self.configs),
            "overrides": list(self.overrides),
        }

    def to_json(self) -> str:
        """Canonical JSON (sorted keys)."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ResolvedVariant:
        """Rebuild from :meth:`to_dict` output; re-validates against the registry."""
        try:
            comps = dict(data["components"])
            cfgs = dict(data["configs"])
        except (KeyError, TypeError):
            raise ConfigError("resolved variant JSON must have 'components' and 'configs' mappings") from None
        for slot, name in comps.items():
            if slot not in SLOTS:
                raise ConfigError(f"resolved variant: unknown slot {slot!r}; slots: {list(SLOTS)}")
            cfg = registry.make_config(SLOTS[slot], name, cfgs.get(slot) or {})
            cfgs[slot] = _config.to_dict(cfg) if cfg is not None else {}
        return cls(data.get("name", "custom"), comps, cfgs, list(data.get("overrides", [])), data.get("description", ""))

    def slot_key(self, *slots: str) -> str:
        """A short stable hash of the components and configs of ``slots`` (record cache key)."""
        payload = {s: [self.components[s], self.configs[s]] for s in slots}
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:12]


def parse(text: str) -> VariantSpec:
    """A named variant or a composite string ``repr+init+refiner`` as a :class:`VariantSpec`.

    Raises:
        ConfigError: the text is neither a named variant nor a composite of three parts.
    """
    text = text.strip()
    if text in NAMED:
        return NAMED[text]
    parts = [p.strip() for p in text.split("+")]
    if len(parts) != len(COMPOSITE_SLOTS) or not all(parts):
        raise ConfigError(
            f"unknown variant {text!r}: expected one of {sorted(NAMED)} or a composite "
            f"'{'+'.join(COMPOSITE_SLOTS)}' such as 'pgs+pnp+gs'"
        )
    return VariantSpec(text, "composite variant", dict(zip(COMPOSITE_SLOTS, parts)))


def resolve(
    text: str | VariantSpec = "full",
    overrides: list[str] | tuple[str, ...] = (),
    require: tuple[str, ...] | None = None,
) -> ResolvedVariant:
    """Resolve a variant string plus override strings into a :class:`ResolvedVariant`.

    Args:
        text: a named variant or a composite string.
        overrides: ``slot=name`` and ``slot.field=value`` strings.
        require: slots whose components must be available (default: all). The other slots
            keep their names; when their component is not registered and no field override
            targets it, its config is left empty (the offline build, for example, needs only
            the representation and the segmenter).

    Raises:
        ConfigError: malformed variant or override, unknown slot or field.
        UnknownComponentError: a component is not registered (the message lists what is).
    """
    spec = parse(text) if isinstance(text, str) else text
    components = {**DEFAULTS, **spec.components}
    field_overrides: dict[str, dict[str, Any]] = {s: {} for s in SLOTS}
    all_overrides = list(spec.overrides) + list(overrides)
    for ov in all_overrides:
        key, value = _config.parse_override(ov)
        slot, _, rest = key.partition(".")
        if slot not in SLOTS:
            raise ConfigError(f"override {ov!r}: unknown slot {slot!r}; slots: {list(SLOTS)}")
        if not rest:
            components[slot] = value
            field_overrides[slot] = {}  # a swapped component starts from its own defaults
        else:
            _config.set_dotted(field_overrides[slot], rest, value)
    configs: dict[str, dict[str, Any]] = {}
    for slot, kind in SLOTS.items():
        name = components[slot]
        if require is not None and slot not in require and not field_overrides[slot] and not registry.has(kind, name):
            configs[slot] = {}
            continue
        try:
            cfg = registry.make_config(kind, name, field_overrides[slot])
        except UnknownComponentError as e:
            raise UnknownComponentError(f"variant {spec.name!r}, slot {slot}: {e}") from None
        if callable(getattr(cfg, "check", None)):
            cfg.check()  # a config's own value checks, before any work is done with it
        configs[slot] = _config.to_dict(cfg) if cfg is not None else {}
    return ResolvedVariant(spec.name, components, configs, all_overrides, spec.description)
