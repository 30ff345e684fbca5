"""The node graph as the paper's Figure 5 shows it, without rqt_graph (not packaged here).

``system_state`` asks the master (XML-RPC through rosgraph, no rospy) who
publishes and subscribes what; ``to_dot`` draws it as rqt_graph does: nodes
as ellipses, topics as boxes, an arrow from each publisher to its topic and
from each topic to its subscribers. ``rosrun person_following graph`` writes
the DOT and a PNG (graphviz's ``dot``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

# Plumbing every ROS graph has; rqt_graph hides it by default too.
HIDDEN_NODES = ("/rosout",)
HIDDEN_TOPICS = ("/rosout", "/rosout_agg")


@dataclass(frozen=True)
class Graph:
    """publishers/subscribers: topic -> sorted node names."""

    publishers: dict[str, list[str]]
    subscribers: dict[str, list[str]]

    def edges(self) -> set[tuple[str, str]]:
        """(node, topic) for each publication and (topic, node) for each subscription."""
        pub = {(n, t) for t, ns in self.publishers.items() for n in ns}
        sub = {(t, n) for t, ns in self.subscribers.items() for n in ns}
        return pub | sub


def system_state(caller_id: str = "/graph_probe", hide: tuple[str, ...] = ()) -> Graph:
    """The master's current graph, without the rosout plumbing and nodes named in ``hide``."""
    import rosgraph

    pubs, subs, _ = rosgraph.Master(caller_id).getSystemState()
    skip = set(HIDDEN_NODES) | set(hide) | {caller_id}

    def table(rows: list) -> dict[str, list[str]]:
        return {
            t: sorted(n for n in ns if n not in skip)
            for t, ns in rows
            if t not in HIDDEN_TOPICS and any(n not in skip for n in ns)
        }

    return Graph(table(pubs), table(subs))


def _id(name: str) -> str:
    return '"' + name.replace('"', r"\"") + '"'


def to_dot(graph: Graph) -> str:
    """rqt_graph's 'Nodes/Topics (all)' view: ellipses for nodes, boxes for topics."""
    topics = sorted(set(graph.publishers) | set(graph.subscribers))
    nodes = sorted(
        {n for ns in (*graph.publishers.values(), *graph.subscribers.values()) for n in ns}
    )
    lines = ["digraph ros_graph {", "  rankdir=LR;", '  node [fontname="Helvetica"];']
    lines += [f"  {_id(n)} [shape=ellipse];" for n in nodes]
    lines += [f"  {_id('topic:' + t)} [shape=box, label={_id(t)}];" for t in topics]
    for a, b in sorted(graph.edges()):
        a_id = _id(a) if a in nodes else _id("topic:" + a)
        b_id = _id(b) if b in nodes else _id("topic:" + b)
        lines.append(f"  {a_id} -> {b_id};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write(graph: Graph, out_stem: Path) -> list[Path]:
    """Write ``out_stem``.dot, and .png when graphviz is installed; the paths written."""
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    dot_path = out_stem.with_suffix(".dot")
    dot_path.write_text(to_dot(graph))
    written = [dot_path]
    if shutil.which("dot"):
        png = out_stem.with_suffix(".png")
        subprocess.run(["dot", "-Tpng", str(dot_path), "-o", str(png)], check=True)
        written.append(png)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="graph",
        description="Write the running ROS graph as "
        "DOT and PNG (rqt_graph style) and print its edges.",
    )
    ap.add_argument(
        "-o",
        "--output",
        default="results/graph/ros_graph",
        help="output path without suffix (default results/graph/ros_graph)",
    )
    args = ap.parse_args(argv)
    try:
        graph = system_state()
    except OSError as exc:
        print(f"error: no ROS master reachable ({exc}); start roscore first", file=sys.stderr)
        return 2
    for a, b in sorted(graph.edges()):
        print(f"{a} -> {b}")
    for path in write(graph, Path(args.output)):
        print(f"wrote {path}")
    return 0
