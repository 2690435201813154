"""Batched Pinocchio calls: (B, n) arrays checked, and passed to the ``*InParallel`` functions as
the column-major (n, B) matrices they read, without copies where none are needed."""

from __future__ import annotations

import numpy as np

from pdpso.exceptions import ShapeError

Array = np.ndarray


def batched_arrays(name: str, nq: int, *arrays: Array) -> tuple[list[Array], bool]:
    """The arrays as C-contiguous (B, nq) floats, and whether they were one state (nq,) each.

    Raises:
        ShapeError: an array is not (nq,) or (B, nq), or the batch sizes differ.
    """
    out, single = [], None
    for label, arr in zip(("q", "v", "third"), arrays, strict=False):
        a = np.asarray(arr, dtype=float)
        if a.ndim not in (1, 2) or a.shape[-1] != nq:
            raise ShapeError(f"{name}: {label}", f"shape ({nq},) or (B, {nq})", a.shape)
        single = a.ndim == 1 if single is None else single
        out.append(np.ascontiguousarray(np.atleast_2d(a)))
    batch = {a.shape[0] for a in out}
    if len(batch) > 1:
        raise ShapeError(name, "the same batch size for every argument", sorted(batch))
    return out, bool(single)


def _batched_call(fn, threads: int, pool, q: Array, v: Array, x: Array, out: Array) -> None:
    """Call a Pinocchio ``*InParallel`` function on (B, n) arrays.

    Pinocchio reads an (n, B) column-major matrix, which is the transpose of a C-contiguous
    (B, n) array. A strided view would be copied on the way in and, as an output, written to a
    temporary (or worse), so inputs are made contiguous and a strided output is written back.
    """
    if not q.flags.c_contiguous:
        q = np.ascontiguousarray(q)
    if not v.flags.c_contiguous:
        v = np.ascontiguousarray(v)
    if not x.flags.c_contiguous:
        x = np.ascontiguousarray(x)
    if out.flags.c_contiguous:
        fn(threads, pool, q.T, v.T, x.T, out.T)
    else:
        tmp = np.empty(out.shape)
        fn(threads, pool, q.T, v.T, x.T, tmp.T)
        out[...] = tmp
