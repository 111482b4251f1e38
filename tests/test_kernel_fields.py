"""The kernel's one driver on two fields (idapbc.sim._kernel._fields): every kind of field implements every hook, and
the warm-up's call graph follows each driver into its own field's hooks only."""

from idapbc.sim import _warmup
from idapbc.sim._kernel import _fields
from idapbc.sim._kernel._filippov import FilippovField
from idapbc.sim._kernel._scalar import Plain

HOOKS = (
    "stage",
    "field",
    "start",
    "margins",
    "event_law",
    "accepted",
    "crossing",
    "prepare",
    "prepare_row",
    "metrics_at",
    "metrics_point",
    "jump",
)


def test_every_field_kind_implements_every_hook():
    for name in HOOKS:
        kinds = [kind for kind, _ in getattr(_fields, name).impls]
        assert Plain in kinds and FilippovField in kinds, name
        assert len(kinds) == len(set(kinds)), name


def test_the_warmup_graph_follows_each_driver_into_its_own_fields_hooks_only():
    graph = _warmup.kernel_graph()
    name = {k.rsplit(":", 1)[1]: k for k in graph}
    scalar = {c.rsplit(":", 1)[1] for c in _warmup._closure(graph, graph[name["run_one"]])}
    filippov = {c.rsplit(":", 1)[1] for c in _warmup._closure(graph, graph[name["run_filippov"]])}
    assert {"_stage", "law_at", "accumulate_point", "crossings", "stages853", "record"} <= scalar
    assert not scalar & {"settle", "_frhs", "_margins", "init_modes", "_try_slide", "_effect"}
    assert {"settle", "_frhs", "_margins", "init_modes", "_try_slide", "_effect", "record", "accumulate"} <= filippov
