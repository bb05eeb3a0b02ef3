"""The MPC's QP data are plain fixed-order sums: the kernels against Python loops, to the bit.

No BLAS call (whose kernel, and so whose order of summation, the CPU picks) is on the path from
the ego's state to the QP that OSQP solves: every product and sum below is the one a plain loop
computes, in the loop's order, on drawn inputs.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hmdp_gym import mpc_kernels as kernels
from hmdp_gym.mpc import input_hessian

ROOT = Path(__file__).resolve().parents[2]
finite = st.floats(-50.0, 50.0, allow_nan=False, width=64)


def horizon_arrays(draw, horizon: int):
    nu = 2 * horizon
    return (
        draw(arrays(np.float64, (horizon, 4, 4), elements=finite)),
        draw(arrays(np.float64, (horizon, 4, 2), elements=finite)),
        draw(arrays(np.float64, (horizon, 4, nu), elements=finite)),
        draw(arrays(np.float64, (horizon, 4), elements=finite)),
        draw(arrays(np.float64, (horizon, 2), elements=finite)),
        draw(arrays(np.float64, (horizon, 3), elements=finite)),
    )


@st.composite
def qp_inputs(draw):
    return horizon_arrays(draw, draw(st.integers(1, 5)))


def plain_condense(jac_z, jac_u):
    n = len(jac_z)
    sens = [[[0.0] * (2 * n) for _ in range(4)] for _ in range(n)]
    for k in range(n):
        for i in range(4):
            if k:
                for j in range(2 * n):
                    total = 0.0
                    for m in range(4):
                        total = total + float(jac_z[k, i, m]) * sens[k - 1][m][j]
                    sens[k][i][j] = total
            sens[k][i][2 * k], sens[k][i][2 * k + 1] = float(jac_u[k, i, 0]), float(jac_u[k, i, 1])
    return np.array(sens)


def plain_states(base, sens, inputs, sign):
    flat = inputs.ravel().tolist()
    out = np.empty(base.shape)
    for k in range(base.shape[0]):
        for i in range(4):
            total = 0.0
            for c, u in enumerate(flat):
                total = total + float(sens[k, i, c]) * u
            out[k, i] = float(base[k, i]) + sign * total
    return out


@settings(max_examples=150, deadline=None)
@given(qp_inputs())
def test_condensing_and_the_predicted_states(data):
    jac_z, jac_u, sens, base, inputs, _ = data
    got = np.empty(sens.shape)
    kernels.condense(jac_z, jac_u, got)
    assert got.tobytes() == plain_condense(jac_z, jac_u).tobytes()
    for sign in (1.0, -1.0):
        states = np.empty(base.shape)
        kernels.condensed_states(base, sens, inputs, sign, states)
        assert states.tobytes() == plain_states(base, sens, inputs, sign).tobytes()


@settings(max_examples=150, deadline=None)
@given(qp_inputs(), st.lists(st.floats(0.0, 300.0), min_size=3, max_size=3))
def test_the_tracking_cost_and_its_gradient(data, tracking):
    _, _, sens, offset, _, reference = data
    n, nu = sens.shape[0], sens.shape[2]
    weights_2 = 2.0 * np.tile(tracking, n)
    hessian = np.arange(nu * nu, dtype=float).reshape(nu, nu)
    rows, cols = np.triu_indices(nu)
    error, weighted = np.empty(3 * n), np.empty((3 * n, nu))
    px, gradient = np.empty(len(rows)), np.empty(nu)
    kernels.tracking_cost(
        sens, offset, reference, weights_2, hessian, rows, cols, error, weighted, px, gradient
    )
    plain_error = [float(offset[k, i + 1]) - float(reference[k, i]) for k in range(n) for i in range(3)]
    plain_weighted = [[weights_2[3 * k + i] * float(sens[k, i + 1, c]) for c in range(nu)] for k in range(n) for i in range(3)]  # fmt: skip
    plain_gradient = []
    for c in range(nu):
        total = 0.0
        for row in range(3 * n):
            total = total + plain_error[row] * plain_weighted[row][c]
        plain_gradient.append(total)
    plain_px = []
    for a, b in zip(rows, cols, strict=True):
        total = 0.0
        for row in range(3 * n):
            total = total + float(sens[row // 3, row % 3 + 1, a]) * plain_weighted[row][b]
        plain_px.append(total + hessian[a, b])
    assert error.tobytes() == np.array(plain_error).tobytes()
    assert gradient.tobytes() == np.array(plain_gradient).tobytes()
    assert px.tobytes() == np.array(plain_px).tobytes()


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 6), st.data())
def test_the_input_hessian(horizon, data):
    nu = 2 * horizon
    weights = st.lists(st.floats(0.0, 200.0), min_size=nu, max_size=nu)
    input_weights, rate_weights = np.array(data.draw(weights)), np.array(data.draw(weights))
    hessian = input_hessian(input_weights, rate_weights)
    for a in range(nu):
        for b in range(nu):
            # D has 1 at (a, a) and -1 at (a + 2, a): Dᵀ W D sums the rows both columns touch.
            total = input_weights[a] if a == b else 0.0
            for row, (da, db) in enumerate(zip(column(a, nu), column(b, nu), strict=True)):
                if da and db:
                    total = total + rate_weights[row] * float(da * db)
            assert hessian[a, b] == 2.0 * total
    assert (hessian == hessian.T).all()


def column(index: int, size: int) -> list[int]:
    """Column ``index`` of the input-rate difference matrix D (rows u_k - u_{k-1})."""
    return [(row == index) - (row == index + 2) for row in range(size)]


RESULT_PATH = [
    path
    for folder in ("hmdp_gym", "agents/planning")
    for path in sorted((ROOT / folder).rglob("*.py"))
    if path.name not in ("rendering.py", "frame_panels.py")
] + [ROOT / "agents/rl" / name for name in ("shield.py", "observation.py", "policy_network.py")]
"""Every module an episode's outcome goes through (drawing aside)."""
MACHINE_CHOSEN = {
    "np": {"matmul", "dot", "einsum", "tensordot", "inner", "outer", "vdot", "linalg", "sin", "cos", "tan",
           "arcsin", "arccos", "arctan", "arctan2", "hypot", "exp", "expm1", "log", "log1p", "log2", "log10",
           "power", "float_power", "sinh", "cosh", "tanh", "cbrt", "sum", "mean", "cumsum", "prod", "average"},
    "math": {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "hypot", "exp", "expm1", "log", "log1p",
             "log2", "log10", "pow", "sinh", "cosh", "tanh", "cbrt"},
}  # fmt: skip
"""Library functions whose result depends on the kernel the CPU picks (BLAS, numpy's SIMD dispatch,
the C library's FMA variants) or whose summation order is the library's."""


def machine_chosen_arithmetic(path: Path) -> list[str]:
    """``file:line: code`` of every ``@``, ``**`` (but of an integer literal) and
    :data:`MACHINE_CHOSEN` function in a module."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Pow, ast.MatMult)):
            integer_power = isinstance(node.left, ast.Constant) and type(node.left.value) is int
            if isinstance(node.op, ast.MatMult) or not integer_power:  # 10**9 is exact
                found.append(node)
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            module = {"numpy": "np"}.get(node.value.id, node.value.id)
            if node.attr in MACHINE_CHOSEN.get(module, ()):
                found.append(node)
    return [f"{path.name}:{node.lineno}: {ast.unparse(node)}" for node in found]


def test_the_result_path_calls_no_machine_chosen_arithmetic():
    assert len(RESULT_PATH) > 40
    found = [line for path in RESULT_PATH for line in machine_chosen_arithmetic(path)]
    assert not found, "\n".join(found)


def test_the_scan_finds_what_it_looks_for(tmp_path):
    module = tmp_path / "module.py"
    module.write_text(
        "import numpy as np\nimport math\nx = a @ b\ny = c ** 2\nz = np.arctan2(1, 2) + math.sin(3)\n"
    )
    assert len(machine_chosen_arithmetic(module)) == 4
