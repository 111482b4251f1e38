"""The code generator builds the statement IR; the Python text and the machine code are two printings of it.

``generate_module`` returns the IR and its Python text, ``load_program_module`` writes the IR beside the text and
the LLVM printer compiles that IR (no text is read back).  Here: the text, read back with the tests' own reader
(``tests/_python_ir.py``), gives the same LLVM IR as the IR itself, function by function (constants folded as Python
folds them); a missing or stale IR is refused with ``Unsupported`` (the native loop then falls back to numba).
"""

import pytest

from _python_ir import python_ir
from idapbc.control import IDAPBCController, InputBounds
from idapbc.design import potential_shaping
from idapbc.model import get_model
from idapbc.numeric import Unsupported, compile_design, generate_module, load_module_ir, load_program_module, print_llvm
from idapbc.numeric import _llvm as P
from idapbc.sim import _kernel as K
from idapbc.sim._native import _LLVM_FUNCTIONS, _LLVM_GENERAL, _LLVM_LANES


@pytest.fixture(scope="module")
def program():
    d = potential_shaping(get_model("planar-ucdr"), [3.0, -3.5, None], invariants="chi_psi", gains=0.1, Kv=3.0)
    c = IDAPBCController(compile_design(d), InputBounds.create(2, [1.0, 1.0], [60.0, 60.0], input_kind="tension"))
    return c.program


def test_the_python_text_and_the_ir_give_the_same_machine_code(program):
    text, ir = generate_module(program)
    assert set(ir) == {"_observe", "_rhs", "_rhs_full", "_law", "_monitors", "_switch", "_jump", "_lengths"}
    read = python_ir(text)
    assert {k: v[0] for k, v in read.items()} == {k: v[0] for k, v in ir.items()}  # the same arguments
    for fns, lanes, footprints in (
        (_LLVM_FUNCTIONS, 0, None),
        (_LLVM_GENERAL, 0, None),
        (_LLVM_LANES, K.LANES, {"dist": K.distribute_footprint}),
    ):
        for vmath in (P.host_vector_math(), P._NO_VECTOR_MATH):
            ours = print_llvm(ir, fns, lanes=lanes, vector_math=vmath, footprints=footprints)
            assert print_llvm(read, fns, lanes=lanes, vector_math=vmath, footprints=footprints) == ours
    # the text is a printing of the IR, not another program: a changed statement changes the machine code
    name, (args, body) = "_lengths", ir["_lengths"]
    other = {name: (args, [*body[:-1], ("st", "out", 0, ("c", 1.0)), body[-1]])}
    assert print_llvm(other, {name: _LLVM_FUNCTIONS[name]}) != print_llvm(ir, {name: _LLVM_FUNCTIONS[name]})


def test_the_ir_beside_the_module_is_checked_against_its_text(program, tmp_path):
    _, loaded, _ = load_program_module(program, directory=tmp_path)
    ir = load_module_ir(loaded)
    assert ir == generate_module(program)[1]
    # corrupt a copy: a module loaded earlier in this process keeps its path in the shared cache, whose files
    # other tests in the same worker still read
    path = tmp_path / "copy" / loaded.name
    path.parent.mkdir()
    path.write_bytes(loaded.read_bytes())
    path.with_suffix(".ir").write_bytes(loaded.with_suffix(".ir").read_bytes())
    assert load_module_ir(path) == ir
    blob = path.with_suffix(".ir").read_bytes()
    path.with_suffix(".ir").write_bytes(bytes(32) + blob[32:])  # the digest of another text
    with pytest.raises(Unsupported, match="not that of its text"):
        load_module_ir(path)
    path.with_suffix(".ir").unlink()
    with pytest.raises(Unsupported, match="no statement IR"):
        load_module_ir(path)
