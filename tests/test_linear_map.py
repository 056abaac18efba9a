"""LinearMap: outputs against numpy, chained outputs, feedthrough, and rejected definitions."""

from __future__ import annotations

import numpy as np
import pytest

from drake_rbfn.systems.linear_map import LinearMap


def test_outputs_match_numpy_with_chained_sources():
    rng = np.random.default_rng(3)
    A, B, C = rng.normal(size=(3, 3, 3))
    system = LinearMap(
        inputs=("a", "b", "c"),
        size=3,
        outputs=(
            ("y", (("a", A), ("b", B))),
            ("z", (("y", C), ("c", 2.0))),  # an earlier output as a source; scalar -> 2 I
            ("w", (("c", [1.0, -2.0, 3.0]),)),  # 1-D -> diagonal; one source, no multiplexer
        ),
    )
    assert [system.get_input_port(k).get_name() for k in range(3)] == ["a", "b", "c"]
    assert [system.get_output_port(k).get_name() for k in range(3)] == ["y", "z", "w"]
    a, b, c = rng.normal(size=(3, 3))
    context = system.CreateDefaultContext()
    for name, value in zip("abc", (a, b, c), strict=True):
        system.GetInputPort(name).FixValue(context, value)
    y = A @ a + B @ b
    # O(1) values through one or two 3 x 6 products: a few roundings each
    np.testing.assert_allclose(system.GetOutputPort("y").Eval(context), y, rtol=0, atol=1e-13)
    np.testing.assert_allclose(
        system.GetOutputPort("z").Eval(context), C @ y + 2.0 * c, rtol=0, atol=1e-13
    )
    np.testing.assert_array_equal(system.GetOutputPort("w").Eval(context), [1, -2, 3] * c)
    # feedthrough follows the formulas: z depends on a, b (through y) and c; w on c only
    fed = {
        out: {i for i in "abc" if system.HasDirectFeedthrough(
            system.GetInputPort(i).get_index(), system.GetOutputPort(out).get_index())}
        for out in "yzw"
    }
    assert fed == {"y": {"a", "b"}, "z": {"a", "b", "c"}, "w": {"c"}}


@pytest.mark.parametrize(
    "outputs, match",
    [
        ((("y", (("x", 1.0), ("nope", 1.0))),), "unknown source 'nope'"),
        ((("y", (("x", np.ones((2, 3))),)),), r"y <- x: matrix of shape \(2, 3\)"),
        ((("y", (("y", 1.0),)),), "unknown source 'y'"),  # no output feeds itself
    ],
)
def test_bad_definitions_name_the_term(outputs, match):
    with pytest.raises(ValueError, match=match):
        LinearMap(inputs=("x",), size=2, outputs=outputs)


def test_unused_input_is_rejected():
    with pytest.raises(ValueError, match="input 'u' is used by no output"):
        LinearMap(inputs=("x", "u"), size=2, outputs=(("y", (("x", 1.0),)),))
