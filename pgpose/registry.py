"""The component registry: every interchangeable part of pgpose registers itself here.

A component is a class whose ``__init__`` takes one config dataclass (or nothing). It is
registered under a *kind* (``representation``, ``initializer``, ...) and a *name*::

    from pgpose.registry import register
    from pgpose.config import cfg_field

    @dataclass
    class MyConfig:
        ratio: float = cfg_field(0.8, "Lowe ratio for matching")

    @register("feature", "my-feature", config=MyConfig)
    class MyFeature:
        def __init__(self, cfg: MyConfig): ...

    extractor = build("feature", "my-feature", {"ratio": 0.7})

Built-in components live in the modules of :data:`BUILTIN_MODULES`; they are imported the first
time the registry is queried. Third-party packages declare an entry point in the group
``pgpose.plugins`` whose value is a module; loading it runs its ``@register`` calls. Discovery is
lazy and guarded: a plugin that fails to import is recorded in :func:`plugin_failures` (shown by
``pgpose plugins``) and never breaks the rest of the toolkit. Each entry remembers where it came
from: ``"builtin"`` or the distribution name of the plugin.
"""

from __future__ import annotations

import builtins
import contextlib
import dataclasses
import fnmatch
import importlib
import importlib.metadata
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from pgpose import config as _config
from pgpose.errors import DuplicateComponentError, PgposeError, UnknownComponentError

#: Entry-point group scanned for third-party plugins.
ENTRY_POINT_GROUP = "pgpose.plugins"

#: Component kinds and what they are for. Plugins may add kinds with :func:`add_kind`.
KINDS: dict[str, str] = {
    "representation": "3D object representation trained from reference frames (vanilla 3DGS, planar GS)",
    "segmenter": "how an object mask is obtained for a frame",
    "feature": "2D keypoint detector and descriptor",
    "correspondence": "2D-3D correspondence source for PnP (template matching, learned coordinates)",
    "initializer": "initial pose from a query crop (PnP, retrieval)",
    "refiner": "pose refinement (render-and-compare, none)",
    "rasterizer": "differentiable Gaussian rasterizer backend",
    "dataset": "dataset layout reader",
    "metric": "pose error metric",
    "pipeline": "settings of the pose pipeline between its components (crop, query masks, hypotheses, flip check)",
}

#: Modules whose import registers the built-in components. Missing modules are skipped
#: silently only if they do not exist yet in this checkout; import errors inside them raise.
BUILTIN_MODULES: list[str] = [
    "pgpose.render",
    "pgpose.representations",
    "pgpose.segmenters",
    "pgpose.features",
    "pgpose.correspondences",
    "pgpose.templates",
    "pgpose.initializers",
    "pgpose.refiners",
    "pgpose.data",
    "pgpose.eval.metrics",
    "pgpose.pose.settings",
]


@dataclass
class Entry:
    """One registered component.

    Attributes:
        kind: the component kind, a key of :data:`KINDS`.
        name: the name used in configuration strings.
        obj: the class (or factory callable) that builds the component.
        config: the config dataclass its constructor takes, or None.
        source: ``"builtin"`` or the name of the distribution that registered it.
        module: the module that defines ``obj``.
        description: the first paragraph of the object's docstring, on one line.
    """

    kind: str
    name: str
    obj: Any
    config: type | None
    source: str
    module: str
    description: str = ""

    def default_config(self) -> Any:
        """A config instance with every default, or None when the component takes none."""
        return self.config() if self.config is not None else None


@dataclass
class PluginFailure:
    """A plugin entry point that could not be loaded."""

    name: str
    value: str
    distribution: str
    error: str
    traceback: str = field(repr=False, default="")


class Registry:
    """A registry of components by kind and name (see the module docstring)."""

    def __init__(self, *, builtin_modules: list[str] | None = None, entry_point_group: str | None = ENTRY_POINT_GROUP):
        self._entries: dict[str, dict[str, Entry]] = {k: {} for k in KINDS}
        self._kinds: dict[str, str] = dict(KINDS)
        self._builtin_modules = builtins.list(BUILTIN_MODULES if builtin_modules is None else builtin_modules)
        self._group = entry_point_group
        self._builtins_loaded = False
        self._plugins_loaded = False
        self._loading = False
        self._source_stack: list[str] = []
        self.failures: list[PluginFailure] = []

    # -- registration ---------------------------------------------------------------------
    def add_kind(self, kind: str, description: str) -> None:
        """Declare a new component kind (idempotent)."""
        self._kinds.setdefault(kind, description)
        self._entries.setdefault(kind, {})

    def register(self, kind: str, name: str, config: type | None = None) -> Callable[[Any], Any]:
        """Class decorator registering ``obj`` as component ``name`` of ``kind``.

        Args:
            kind: one of :func:`kinds`.
            name: the component's name; lower-case words joined by ``-`` by convention.
            config: the config dataclass the constructor takes (fields with defaults + help).

        Raises:
            UnknownComponentError: ``kind`` is not a known kind.
            DuplicateComponentError: ``name`` is already registered for ``kind``.
        """
        if kind not in self._kinds:
            raise UnknownComponentError(
                f"unknown component kind {kind!r}; known kinds: {sorted(self._kinds)} (plugins may add one with add_kind)"
            )
        if config is not None and not dataclasses.is_dataclass(config):
            raise TypeError(f"config of {kind} {name!r} must be a dataclass, got {config!r}")

        def deco(obj: Any) -> Any:
            existing = self._entries[kind].get(name)
            source = self._source_stack[-1] if self._source_stack else "builtin"
            if existing is not None:
                if existing.obj is obj:  # module imported twice under the same object: harmless
                    return obj
                raise DuplicateComponentError(
                    f"{kind} {name!r} is already registered by {existing.module} ({existing.source}); "
                    f"cannot register it again from {getattr(obj, '__module__', '?')} ({source})"
                )
            doc = (getattr(obj, "__doc__", None) or "").strip().split("\n\n")[0].split()
            self._entries[kind][name] = Entry(
                kind=kind,
                name=name,
                obj=obj,
                config=config,
                source=source,
                module=getattr(obj, "__module__", "?"),
                description=" ".join(doc),
            )
            return obj

        return deco

    def unregister(self, kind: str, name: str) -> None:
        """Remove a component (for tests)."""
        self._entries.get(kind, {}).pop(name, None)

    @contextlib.contextmanager
    def source(self, name: str) -> Iterator[None]:
        """Attribute registrations made inside the block to source ``name``."""
        self._source_stack.append(name)
        try:
            yield
        finally:
            self._source_stack.pop()

    # -- discovery --------------------------------------------------------------------------
    def _ensure_loaded(self) -> None:
        if self._loading:
            return
        self._loading = True
        try:
            if not self._builtins_loaded:
                self._builtins_loaded = True
                for mod in self._builtin_modules:
                    try:
                        importlib.import_module(mod)
                    except ModuleNotFoundError as e:
                        # Only tolerate the module itself being absent, not a missing import in it.
                        if e.name is None or not (mod == e.name or mod.startswith(e.name + ".")):
                            raise
            if not self._plugins_loaded:
                self._plugins_loaded = True
                self.load_plugins()
        finally:
            self._loading = False

    def load_plugins(self) -> list[PluginFailure]:
        """Import every module named in the ``pgpose.plugins`` entry-point group.

        Each load is guarded: failures are recorded and returned, never raised.
        """
        if self._group is None:
            return []
        try:
            eps = importlib.metadata.entry_points(group=self._group)
        except Exception as e:  # pragma: no cover - broken metadata on the path
            self.failures.append(PluginFailure("<entry points>", "", "", f"{type(e).__name__}: {e}"))
            return self.failures
        seen = set()
        for ep in eps:
            key = (ep.name, ep.value)
            if key in seen:
                continue
            seen.add(key)
            dist = getattr(getattr(ep, "dist", None), "name", None) or ep.name
            try:
                with self.source(dist):
                    ep.load()
            except Exception as e:  # noqa: BLE001 - a broken plugin must never break pgpose
                self.failures.append(
                    PluginFailure(ep.name, ep.value, dist, f"{type(e).__name__}: {e}", traceback.format_exc())
                )
        return self.failures

    def reload_plugins(self) -> list[PluginFailure]:
        """Forget plugin failures and scan entry points again (already registered names stay)."""
        self.failures = []
        self._plugins_loaded = True
        return self.load_plugins()

    # -- queries ----------------------------------------------------------------------------
    def kinds(self) -> dict[str, str]:
        """Known kinds and their descriptions."""
        self._ensure_loaded()
        return dict(self._kinds)

    def list(self, kind: str, pattern: str = "*") -> list[str]:
        """Sorted names registered for ``kind`` that match the shell-style ``pattern``."""
        self._ensure_loaded()
        self._check_kind(kind)
        return sorted(n for n in self._entries[kind] if fnmatch.fnmatchcase(n, pattern))

    def entries(self, kind: str | None = None) -> list[Entry]:
        """All entries, or those of one kind, sorted by kind and name."""
        self._ensure_loaded()
        kinds = [kind] if kind else sorted(self._entries)
        for k in kinds:
            self._check_kind(k)
        return [self._entries[k][n] for k in kinds for n in sorted(self._entries[k])]

    def has(self, kind: str, name: str) -> bool:
        """Whether ``name`` is registered for ``kind``."""
        self._ensure_loaded()
        return name in self._entries.get(kind, {})

    def get(self, kind: str, name: str) -> Entry:
        """The entry of component ``name`` of ``kind``.

        Raises:
            UnknownComponentError: the kind or name is unknown; the message lists the known names.
        """
        self._ensure_loaded()
        self._check_kind(kind)
        try:
            return self._entries[kind][name]
        except KeyError:
            known = sorted(self._entries[kind])
            hint = ", ".join(known) if known else "none registered"
            raise UnknownComponentError(f"unknown {kind} {name!r}; known {kind}s: {hint}") from None

    def build(self, kind: str, name: str, cfg: Any = None, **overrides: Any) -> Any:
        """Instantiate component ``name`` of ``kind``.

        Args:
            kind: component kind.
            name: component name.
            cfg: None (defaults), a mapping of field values, or an instance of the config class.
            **overrides: field values applied on top of ``cfg``.

        Returns:
            The component instance.
        """
        entry = self.get(kind, name)
        if entry.config is None:
            if cfg or overrides:
                raise PgposeError(f"{kind} {name!r} takes no configuration, got {cfg or overrides}")
            return entry.obj()
        return entry.obj(self.make_config(kind, name, cfg, **overrides))

    def make_config(self, kind: str, name: str, cfg: Any = None, **overrides: Any) -> Any:
        """The config instance for component ``name`` (see :meth:`build` for arguments)."""
        entry = self.get(kind, name)
        if entry.config is None:
            return None
        where = f"{kind} {name!r}"
        if cfg is None:
            data: dict[str, Any] = {}
        elif isinstance(cfg, entry.config):
            data = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
        elif isinstance(cfg, dict):
            data = dict(cfg)
        else:
            raise PgposeError(f"{where}: config must be a dict or {entry.config.__name__}, got {type(cfg).__name__}")
        data.update(overrides)
        return _config.from_dict(entry.config, data, where=where)

    def _check_kind(self, kind: str) -> None:
        if kind not in self._entries:
            raise UnknownComponentError(f"unknown component kind {kind!r}; known kinds: {sorted(self._kinds)}")


#: The process-wide registry used by pgpose.
REGISTRY = Registry()

register = REGISTRY.register
get = REGISTRY.get
build = REGISTRY.build
make_config = REGISTRY.make_config
entries = REGISTRY.entries
has = REGISTRY.has
add_kind = REGISTRY.add_kind


def list(kind: str, pattern: str = "*") -> list[str]:  # noqa: A001 - mirrors timm.list_models
    """Sorted names registered for ``kind`` matching ``pattern`` (see :meth:`Registry.list`)."""
    return REGISTRY.list(kind, pattern)


def kinds() -> dict[str, str]:
    """Known component kinds (see :meth:`Registry.kinds`)."""
    return REGISTRY.kinds()


def plugin_failures() -> list[PluginFailure]:
    """Plugins that failed to load, after discovery has run."""
    REGISTRY._ensure_loaded()
    return builtins.list(REGISTRY.failures)
