"""LinearMap: named outputs that are linear in named inputs, built from Drake primitives."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer


def positive_gains(owner: str, field: str, values: Sequence[float]) -> np.ndarray:
    """Per-joint gains as a 1-D array; ``ValueError`` naming the field unless all are > 0."""
    try:
        gains = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner} {field} = {values!r}: expected a sequence of numbers") from None
    if gains.ndim != 1 or gains.size == 0:
        raise ValueError(
            f"{owner} {field} = {values!r}: expected a non-empty sequence of per-joint gains"
        )
    if not np.all(np.isfinite(gains) & (gains > 0.0)):
        raise ValueError(f"{owner} {field} = {gains.tolist()!r}: expected finite gains > 0")
    return gains


class LinearMap(Diagram):
    """A Diagram whose outputs are ``y = sum_k D_k x_k`` over named inputs and earlier outputs.

    Every input and output has the same size n. Each output is one ``MatrixGain`` (behind a
    ``Multiplexer`` of its sources when it has more than one), so:

    * an output depends only on the inputs its formula uses (Drake's feedthrough and cache
      invalidation see exactly that), and
    * evaluating it runs no Python: the errors and reference signals the controllers evaluate
      at every integrator stage cost a few C++ calls instead of Python callbacks.

    A term's source may be an earlier output, so formulas keep their operation order, e.g.
    ``r = edot + Lambda e`` from the outputs e and edot rather than from q, v, q_d, v_d.

    Args:
        inputs: names of the input ports, in port order.
        size: n.
        outputs: ``(name, terms)`` in port order; ``terms`` is a sequence of
            ``(source, matrix)`` with matrices n x n (scalars and 1-D diagonals are allowed).
    """

    def __init__(self, inputs: Sequence[str], size: int, outputs: Sequence[tuple[str, Sequence]]):
        super().__init__()
        n = int(size)
        builder = DiagramBuilder()
        sinks = {name: [] for name in inputs}  # input name -> the primitive ports it feeds
        outputs_so_far = {}  # output name -> its MatrixGain's output port
        for name, terms in outputs:
            matrices, names = [], []
            for source, matrix in terms:
                if source not in sinks and source not in outputs_so_far:
                    raise ValueError(f"LinearMap output {name!r}: unknown source {source!r}")
                matrices.append(_square(matrix, n, f"{name} <- {source}"))
                names.append(source)
            gain = builder.AddNamedSystem(name, MatrixGain(np.hstack(matrices)))
            if len(names) == 1:
                ports = [gain.get_input_port()]
            else:
                mux = builder.AddNamedSystem(f"{name}_sources", Multiplexer([n] * len(names)))
                builder.Connect(mux.get_output_port(), gain.get_input_port())
                ports = [mux.get_input_port(k) for k in range(len(names))]
            for source, port in zip(names, ports, strict=True):
                if source in outputs_so_far:
                    builder.Connect(outputs_so_far[source], port)
                else:
                    sinks[source].append(port)
            outputs_so_far[name] = gain.get_output_port()
            builder.ExportOutput(gain.get_output_port(), name)
        for name, ports in sinks.items():  # exported in the order of ``inputs``
            if not ports:
                raise ValueError(f"LinearMap input {name!r} is used by no output")
            builder.ExportInput(ports[0], name)
            for port in ports[1:]:
                builder.ConnectInput(name, port)
        builder.BuildInto(self)


def _square(matrix, n: int, what: str) -> np.ndarray:
    m = np.asarray(matrix, dtype=float)
    if m.ndim == 0:
        return float(m) * np.eye(n)
    if m.ndim == 1:
        m = np.diag(m)
    if m.shape != (n, n):
        raise ValueError(f"LinearMap term {what}: matrix of shape {m.shape}, expected ({n}, {n})")
    return m
