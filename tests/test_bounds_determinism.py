"""The branch and bound's work counts and enclosures do not depend on the process (issue 25).

Regression: ``to_symengine`` turned a SymPy ``Dummy`` (the point parameters ``u_c``, ``Y`` of
:class:`~idapbc.bounds._solve.SolvedLaw`, the temporaries of ``cse_program``) into a symengine ``Dummy`` hashed by its
index, and SymPy draws the indices' base at random in every process (``Dummy._base_dummy_index``, not governed by
``PYTHONHASHSEED``): symengine's term order, its common subexpressions and so the rounding of the interval
programs changed between processes and between two builds in one process.  ``idapbc bounds aras-ucdr`` counted
308232 or 309454 boxes on leg 0; the enclosures stayed sound but moved in their last digits.

Each child builds a Krawczyk law twice in one process and runs a small search on it: the counts and the bounds'
bits must agree across builds, hash seeds and index bases (the base is set in each child, as the random draw would
set it; with the old conversion the bases below give different bits).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

_CHILD = textwrap.dedent(
    """
    import hashlib, json, sys
    import numpy as np
    import sympy as sp
    sp.Dummy._base_dummy_index = int(sys.argv[1])  # what SymPy draws at random in each process
    from idapbc.bounds._solve import SolvedLaw, SolvedQuantity
    from idapbc.expr import Budget, Region, cse_program, maximize

    x, y, t = sp.symbols("x y t", real=True)
    l1 = sp.sqrt((x - sp.cos(t)) ** 2 + (y - sp.sin(t)) ** 2)
    l2 = sp.sqrt((x + sp.cos(t) - 3) ** 2 + (y + sp.sin(t)) ** 2)
    G = sp.Matrix([[-(x - sp.cos(t)) / l1, -(x + sp.cos(t) - 3) / l2], [-(y - sp.sin(t)) / l1, -(y + sp.sin(t)) / l2],
                   [x * sp.sin(t) / l1, -y * sp.cos(t) / l2]])
    r = sp.Matrix([x - 1.5, 20 + y, sp.sin(2 * t)])
    box = np.array([[1.0, 2.0], [-3.0, -2.0], [-0.4, 0.4]])
    A = G.T * G
    expanded = (A.adjugate() * G.T * r / A.det())[0]
    out = []
    for _ in range(2):  # twice in one process: new Dummies, new indices
        law = SolvedLaw(G, r, (x, y, t), box[:, 1] - box[:, 0], None)
        q = SolvedQuantity(law, 0, sp.Integer(0), cse_program([expanded], (x, y, t)), "u0")
        enc = maximize(q, Region((x, y, t), box.tolist()), Budget(rel_tol=1e-9, max_evaluations=3000, batch=64),
                       workers=1)
        c = box[:, 0] + (box[:, 1] - box[:, 0]) * np.random.default_rng(5).random((200, 3))
        ulo, uhi, ok = law(c - 0.02, c + 0.02)
        out.append({"law": hashlib.sha256(ulo.tobytes() + uhi.tobytes() + ok.tobytes()).hexdigest(),
                    "evaluations": enc.evaluations, "boxes": enc.boxes, "proved": bool(enc.proved),
                    "bound": float(enc.bound).hex(), "estimate": float(enc.estimate).hex()})
    print(json.dumps(out))
    """
)


def test_search_counts_and_bound_bits_are_the_same_in_every_process_and_build():
    runs = (("1", "1000000"), ("2", "1000001"))  # (PYTHONHASHSEED, SymPy's Dummy index base)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CHILD, base],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONHASHSEED": seed, "IDAPBC_WORKERS": "1"},
        )
        for seed, base in runs
    ]
    results = []
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err[-2000:]
        results.extend(json.loads(out.strip().splitlines()[-1]))
    assert len(results) == 4
    first = results[0]
    assert first["proved"] and first["evaluations"] > 0 and first["boxes"] > 0
    for k, other in enumerate(results[1:], start=1):
        assert other == first, f"build {k} (process {k // 2}) differs: {other} != {first}"
