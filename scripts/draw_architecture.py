"""Draw drake_rbfn's layers and the imports between them: ``docs/figures/architecture.svg``.

The graph is read from the source (``scripts/import_graph.py``, the analysis that
``tests/test_layers.py`` checks). Each layer is a box holding its modules
(``mechanisms.fivebar``, ``studies.sweep`` and ``wire`` in boxes of their own), stacked
bottom to top:
mechanisms, systems, the pipeline, viz, studies, cli, and the facade
(``drake_rbfn/__init__.py``). Thin arrows are the imports inside a layer (importer ->
imported); one thick arrow between two boxes stands for every import from one layer into the
other, labelled with the number of (importer, imported) module pairs it stands for. A package
``__init__`` that imports nothing and is imported by no module is left out.

    python scripts/draw_architecture.py [--out docs/figures/architecture.svg]

A ``.dot`` name writes the Graphviz source instead; the SVG needs Graphviz's ``dot``.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import pydot

sys.path.insert(0, str(Path(__file__).resolve().parent))
import import_graph as ig  # noqa: E402 (a sibling file, found once scripts/ is on the path)

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "architecture.svg"
TITLES = {
    "mechanisms": "mechanisms: a mechanism as data and its mathematics",
    "systems": "systems: the closed loop's LeafSystems",
    "pipeline": "pipeline: scenario -> plants, diagram -> simulate, metrics; the wire",
    "viz": "viz: figures, diagram pictures, animations",
    "studies": "studies: reproduce, compare, analysis, demo, sweep, tune",
    "cli": "cli: the drake-rbfn command",
    "facade": "facade: the public names",
}
SUBPACKAGES = {"mechanisms": f"{ig.CLOSED_FORMS}", "studies": f"{ig.PACKAGE}.studies.sweep",
               "pipeline": f"{ig.PACKAGE}.wire"}
"""The nested box of a layer: the modules of this subpackage."""
COLOURS = {"mechanisms": "#e8f1fa", "systems": "#eaf6ea", "pipeline": "#fdf3e1",
           "viz": "#f6eaf6", "studies": "#fbeaea", "cli": "#eeeeee", "facade": "#ffffff"}
"""Each layer's box."""
INKS = {"mechanisms": "#2b5d8a", "systems": "#2f7a2f", "pipeline": "#a36b00",
        "viz": "#7d3a7d", "studies": "#a83232", "cli": "#555555", "facade": "#000000"}
"""The arrows out of each layer."""


def edge_id(source: str, target: str) -> str:
    """The SVG ``id`` of the arrow for the import source -> target (module names)."""
    return f"{source}--{target}"


def layer_edge_id(source: str, target: str) -> str:
    """The SVG ``id`` of the arrow for the imports from layer ``source`` into ``target``."""
    return f"layer-{source}--{target}"


def drawn_modules(graph: ig.Graph) -> list[str]:
    """The modules drawn: every one but the package ``__init__`` modules without imports."""
    touched = {m for edge in graph.edges() for m in edge}
    return [name for name, m in graph.modules.items() if not m.is_package or name in touched]


def layer_edges(graph: ig.Graph) -> Counter:
    """(importer's layer, imported layer) -> number of imports between different layers."""
    layer = {name: ig.layer_of(name, graph.modules) for name in graph.modules}
    return Counter((layer[s], layer[t]) for s, t in graph.edges() if layer[s] != layer[t])


def _label(name: str, box: str) -> str:
    """A module's name inside its box (``__init__`` for the package itself)."""
    if name == box:
        return "__init__" if name != ig.PACKAGE else "drake_rbfn/__init__.py"
    return name.removeprefix(box + ".")


def architecture(graph: ig.Graph) -> pydot.Dot:
    """The picture of ``graph`` (see the module docstring)."""
    modules = graph.modules
    layer = {name: ig.layer_of(name, modules) for name in modules}
    shown = drawn_modules(graph)
    dot = pydot.Dot("architecture", graph_type="digraph", rankdir="TB", compound="true",
                    newrank="true", nodesep="0.12", ranksep="0.3", fontname="Helvetica",
                    fontsize="11", id="architecture")
    dot.set_node_defaults(shape="box", style="rounded,filled", fillcolor="white",
                          fontname="Helvetica", fontsize="10", height="0.3")
    dot.set_edge_defaults(color="#808080", arrowsize="0.6")
    invisible = {"shape": "point", "style": "invis", "width": "0", "height": "0"}
    stacked = [name for name in reversed(ig.LAYERS) if any(layer[m] == name for m in shown)]
    for name in stacked:
        members = [m for m in shown if layer[m] == name]
        box = pydot.Cluster(name, label=TITLES[name], style="rounded,filled",
                            fillcolor=COLOURS[name], color="#606060", fontname="Helvetica",
                            fontsize="12", labeljust="l", id=f"cluster-{name}")
        prefix = ig.PACKAGE if name in ("pipeline", "cli", "facade") else f"{ig.PACKAGE}.{name}"
        inner_name = SUBPACKAGES.get(name)
        inner = None
        if inner_name and any(ig.inside(m, inner_name) for m in members):
            inner = pydot.Cluster(inner_name.replace(".", "_"), label=_label(inner_name, prefix),
                                  style="rounded,dashed", color="#606060", fontname="Helvetica",
                                  fontsize="11", id=f"cluster-{inner_name}")
            box.add_subgraph(inner)
        top, bottom = f"top_{name}", f"bottom_{name}"
        box.add_node(pydot.Node(top, **invisible))
        box.add_node(pydot.Node(bottom, **invisible))
        for m in members:
            nested = inner is not None and ig.inside(m, inner_name)
            label = _label(m, inner_name if nested else prefix)
            (inner if nested else box).add_node(pydot.Node(m, label=label, id=m))
            # the layer's rows stay between its top and bottom: the layers stack
            dot.add_edge(pydot.Edge(top, m, style="invis"))
            dot.add_edge(pydot.Edge(m, bottom, style="invis"))
        dot.add_subgraph(box)
    for upper, lower in zip(stacked, stacked[1:], strict=False):
        dot.add_edge(pydot.Edge(f"bottom_{upper}", f"top_{lower}", style="invis"))
    for source, target in sorted(graph.edges()):
        if layer[source] == layer[target] and source in shown and target in shown:
            dot.add_edge(pydot.Edge(source, target, id=edge_id(source, target)))
    for (source, target), count in sorted(layer_edges(graph).items()):
        dot.add_edge(pydot.Edge(
            f"bottom_{source}", f"top_{target}", ltail=f"cluster_{source}",
            lhead=f"cluster_{target}", constraint="false", penwidth="1.8", color=INKS[source],
            arrowsize="0.9", label=f" {count}", fontname="Helvetica", fontsize="10",
            fontcolor=INKS[source], id=layer_edge_id(source, target),
        ))
    return dot


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=OUT,
                        help="SVG file (a .dot name writes the Graphviz source)")
    parser.add_argument("--src", type=Path, default=ig.SRC, help="the folder holding drake_rbfn")
    args = parser.parse_args(argv)
    dot = architecture(ig.read_graph(args.src))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.out.suffix == ".dot":
        args.out.write_text(dot.to_string())
    else:
        args.out.write_bytes(dot.create(prog="dot", format="svg"))
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
