"""Dynamic control laws: standard filter blocks in series on a loop, their state-space realisation and its
analytic derivatives with respect to every block parameter.

Karpel's law is static, ``u = G y``. A flight-control law adds filters to each loop: the loop from sensor j to
actuator i is ``K_ij(s) = G_ij F_ij(s)`` with ``F_ij`` a chain of standard blocks in series (a structural notch,
a roll-off, a washout, a lead-lag, ...). ``G`` stays the matrix of static gains (design variables, the roll
requirement of Eq. 40 on the steady part); each filter chain is a linear system

    x_f' = A_f x_f + B_f y_j,    z = C_f x_f + D_f y_j,    u_i += G_ij z,

whose states join the ASE model (:func:`omase.statespace.assemble`). The gain and phase margins of loop (i, j)
scale or rotate ``G_ij`` and so the loop's whole transfer function (Eq. 11-12 keep their meaning).

Blocks (frequencies in rad/s, dampings dimensionless, ``k`` in the loop's units):

- ``gain {k}``: ``k``;
- ``notch {omega, zeta_zero, zeta_pole}``: ``(s^2 + 2 zeta_zero omega s + omega^2) / (s^2 + 2 zeta_pole omega s +
  omega^2)``;
- ``lowpass2 {omega, zeta}``: ``omega^2 / (s^2 + 2 zeta omega s + omega^2)``;
- ``lowpass1 {omega}``: ``omega / (s + omega)``;
- ``washout {omega}``: ``s / (s + omega)``;
- ``leadlag {omega_zero, omega_pole}``: ``(s/omega_zero + 1) / (s/omega_pole + 1)``;
- ``tf {num, den}``: ``num(s)/den(s)``, coefficients highest power first, proper, ``den`` with a nonzero leading
  coefficient and its roots in the left half-plane.

A law may instead be given as matrices (``ControlLaw.from_matrices(Ac, Bc, Cc, Dc)``: ``x_c' = Ac x_c + Bc y``,
``u = Cc x_c + Dc y``), realised loop by loop as ``ss`` blocks so that each loop keeps its own transfer function;
its parameters are the matrix entries, shared by the loops that hold them (:meth:`ControlLaw.columns`).

Every block is realised in controllable canonical form, ``A = [[0, 1, ...], ..., [-a_0, -a_1, ...]]``,
``B = e_last``, ``C = b - b_n a``, ``D = b_n`` for ``(b_n s^n + ... + b_0)/(s^n + a_{n-1} s^{n-1} + ... + a_0)``:
linear in the numerator, and the derivatives follow by the chain rule through the coefficients.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

# Block kind -> its parameters, in order.
BLOCKS: dict[str, tuple[str, ...]] = {
    "gain": ("k",),
    "notch": ("omega", "zeta_zero", "zeta_pole"),
    "lowpass2": ("omega", "zeta"),
    "lowpass1": ("omega",),
    "washout": ("omega",),
    "leadlag": ("omega_zero", "omega_pole"),
    "tf": ("num", "den"),
}
SS = "ss"  # one entry of a law given as matrices (Ac, Bc[:, j], Cc[i, :], Dc[i, j]): not a case-file block
MATRICES = ("Ac", "Bc", "Cc", "Dc")
UNITS = {"k": "loop units", "omega": "rad/s", "omega_zero": "rad/s", "omega_pole": "rad/s"}


def _split_index(name: str) -> tuple[str, tuple[int, ...]]:
    """``"A[1,2]"`` -> ``("A", (1, 2))``; ``"D"`` -> ``("D", ())``."""
    if "[" not in name:
        return name, ()
    key, rest = name[:-1].split("[")
    return key, tuple(int(x) for x in rest.split(","))


class LawError(ValueError):
    """A block or loop that cannot be realised: ``field`` (``control.law[0].blocks[1].notch.omega``) and what is
    wrong with it."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


def _coefficients(kind: str, p: dict) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """``(num, den, d)``: numerator and monic denominator coefficients (highest power first, ``num`` padded to
    ``den``'s length) and their derivatives ``d[name] = (dnum, dden)`` for every scalar parameter name (``tf``:
    ``num[k]``, ``den[k]``)."""
    if kind == "gain":
        return np.array([p["k"]]), np.array([1.0]), {"k": (np.array([1.0]), np.zeros(1))}
    if kind == "notch":
        w, zz, zp = p["omega"], p["zeta_zero"], p["zeta_pole"]
        num, den = np.array([1.0, 2 * zz * w, w * w]), np.array([1.0, 2 * zp * w, w * w])
        d = {
            "omega": (np.array([0.0, 2 * zz, 2 * w]), np.array([0.0, 2 * zp, 2 * w])),
            "zeta_zero": (np.array([0.0, 2 * w, 0.0]), np.zeros(3)),
            "zeta_pole": (np.zeros(3), np.array([0.0, 2 * w, 0.0])),
        }
        return num, den, d
    if kind == "lowpass2":
        w, z = p["omega"], p["zeta"]
        num, den = np.array([0.0, 0.0, w * w]), np.array([1.0, 2 * z * w, w * w])
        d = {
            "omega": (np.array([0.0, 0.0, 2 * w]), np.array([0.0, 2 * z, 2 * w])),
            "zeta": (np.zeros(3), np.array([0.0, 2 * w, 0.0])),
        }
        return num, den, d
    if kind == "lowpass1":
        w = p["omega"]
        return np.array([0.0, w]), np.array([1.0, w]), {"omega": (np.array([0.0, 1.0]), np.array([0.0, 1.0]))}
    if kind == "washout":
        w = p["omega"]
        return np.array([1.0, 0.0]), np.array([1.0, w]), {"omega": (np.zeros(2), np.array([0.0, 1.0]))}
    if kind == "leadlag":
        wz, wp = p["omega_zero"], p["omega_pole"]
        # (s/wz + 1)/(s/wp + 1) = (wp/wz) (s + wz)/(s + wp)
        num, den = np.array([wp / wz, wp]), np.array([1.0, wp])
        d = {
            "omega_zero": (np.array([-wp / wz**2, 0.0]), np.zeros(2)),
            "omega_pole": (np.array([1.0 / wz, 1.0]), np.array([0.0, 1.0])),
        }
        return num, den, d
    if kind == "tf":
        b, a = np.asarray(p["num"], float), np.asarray(p["den"], float)
        lead = a[0]
        n = a.size
        bb = np.concatenate([np.zeros(n - b.size), b])
        num, den = bb / lead, a / lead
        d = {}
        for k in range(b.size):  # num[k] is the coefficient of s^(b.size - 1 - k)
            e = np.zeros(n)
            e[n - b.size + k] = 1.0 / lead
            d[f"num[{k}]"] = (e, np.zeros(n))
        for k in range(n):
            dn, dd = np.zeros(n), np.zeros(n)
            if k == 0:  # the leading coefficient normalises both
                dn, dd = -num / lead, -den / lead
                dd[0] = 0.0
            else:
                dd[k] = 1.0 / lead
            d[f"den[{k}]"] = (dn, dd)
        return num, den, d
    raise LawError("block", f"unknown block {kind!r} (known: {', '.join(BLOCKS)})")


def _realise(num: np.ndarray, den: np.ndarray):
    """Controllable canonical ``(A, B, C, D)`` of ``num/den`` (monic ``den``, ``num`` of the same length)."""
    n = den.size - 1
    dt = np.result_type(num, den, float)  # complex parameters (a complex-step check) give a complex realisation
    A = np.zeros((n, n), dtype=dt)
    if n:
        A[:-1, 1:] = np.eye(n - 1)
        A[-1] = -den[::-1][:-1]  # -a_0 ... -a_{n-1}
    B = np.zeros((n, 1))
    if n:
        B[-1, 0] = 1.0
    bn = num[0]
    C = (num[::-1][:-1] - bn * den[::-1][:-1]).reshape(1, n)  # b_k - b_n a_k, k = 0..n-1
    return A, B, C, np.array([[bn]])


def _drealise(dnum: np.ndarray, dden: np.ndarray, num: np.ndarray, den: np.ndarray):
    """Derivative of :func:`_realise` for coefficient derivatives ``(dnum, dden)``."""
    n = den.size - 1
    dA = np.zeros((n, n), dtype=np.result_type(dden, float))
    if n:
        dA[-1] = -dden[::-1][:-1]
    bn, dbn = num[0], dnum[0]
    dC = (dnum[::-1][:-1] - dbn * den[::-1][:-1] - bn * dden[::-1][:-1]).reshape(1, n)
    return dA, np.zeros((n, 1)), dC, np.array([[dbn]])


@dataclass
class Block:
    """One standard element: ``kind`` (a key of :data:`BLOCKS`) and its parameters."""

    kind: str
    params: dict

    def parameter_names(self) -> list[str]:
        """The scalar parameters a derivative is taken with respect to (``tf``: ``num[k]``, ``den[k]``; ``ss``:
        ``A[a,b]``, ``B[a]``, ``C[b]``, ``D``)."""
        if self.kind == SS:
            n = np.asarray(self.params["A"]).shape[0]
            return (
                [f"A[{a},{b}]" for a in range(n) for b in range(n)]
                + [f"B[{a}]" for a in range(n)]
                + [f"C[{b}]" for b in range(n)]
                + ["D"]
            )
        if self.kind == "tf":
            return [f"num[{k}]" for k in range(len(self.params["num"]))] + [
                f"den[{k}]" for k in range(len(self.params["den"]))
            ]
        return list(BLOCKS[self.kind])

    def value(self, name: str):
        if self.kind == SS:
            key, idx = _split_index(name)
            return np.asarray(self.params[key])[idx].item() if idx else float(self.params[key])
        if self.kind == "tf" and "[" in name:
            key, k = name[:-1].split("[")
            return self.params[key][int(k)]
        return self.params[name]

    def with_value(self, name: str, v: float) -> Block:
        if self.kind == SS:
            key, idx = _split_index(name)
            p = {k: np.array(x, copy=True) for k, x in self.params.items()}
            if idx:
                p[key] = p[key].astype(np.result_type(p[key], v))
                p[key][idx] = v
            else:
                p[key] = np.asarray(v)
            return Block(SS, p)
        p = {k: (list(x) if isinstance(x, (list, tuple, np.ndarray)) else x) for k, x in self.params.items()}
        if self.kind == "tf" and "[" in name:
            key, k = name[:-1].split("[")
            p[key][int(k)] = v
        else:
            p[name] = v
        return Block(self.kind, p)

    def realise(self):
        if self.kind == SS:  # given as a realisation: one entry of a law in matrix form
            p = self.params
            A = np.asarray(p["A"])
            return (
                A,
                np.asarray(p["B"]).reshape(-1, 1),
                np.asarray(p["C"]).reshape(1, -1),
                np.asarray(p["D"]).reshape(1, 1),
            )
        num, den, _ = _coefficients(self.kind, self.params)
        return _realise(num, den)

    def derivatives(self) -> dict[str, tuple]:
        """``{parameter: (dA, dB, dC, dD)}`` of the realisation."""
        if self.kind == SS:
            n = np.asarray(self.params["A"]).shape[0]
            out = {}
            for name in self.parameter_names():
                key, idx = _split_index(name)
                d = {"A": np.zeros((n, n)), "B": np.zeros((n, 1)), "C": np.zeros((1, n)), "D": np.zeros((1, 1))}
                if key == "A":
                    d["A"][idx] = 1.0
                elif key == "B":
                    d["B"][idx[0], 0] = 1.0
                elif key == "C":
                    d["C"][0, idx[0]] = 1.0
                else:
                    d["D"][0, 0] = 1.0
                out[name] = (d["A"], d["B"], d["C"], d["D"])
            return out
        num, den, d = _coefficients(self.kind, self.params)
        return {name: _drealise(dn, dd, num, den) for name, (dn, dd) in d.items()}

    def response(self, s: complex) -> complex:
        """``F(s)`` from the coefficients (the reference the realisation is checked against); ``ss``: ``D + C (s I
        - A)^-1 B``."""
        if self.kind == SS:
            A, B, C, D = self.realise()
            if not A.size:
                return complex(D[0, 0])
            return complex(D[0, 0] + (C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B))[0, 0])
        num, den, _ = _coefficients(self.kind, self.params)
        return complex(np.polyval(num, s) / np.polyval(den, s))

    def response_many(self, s: np.ndarray) -> np.ndarray:
        """:meth:`response` at every s of an array (the exact solution's frequency grid)."""
        s = np.asarray(s, complex)
        if self.kind == SS:
            A, B, C, D = self.realise()
            if not A.size:
                return np.full(s.shape, complex(D[0, 0]))
            M = s[:, None, None] * np.eye(A.shape[0]) - A
            return D[0, 0] + (C @ np.linalg.solve(M, np.broadcast_to(B, (s.size, *B.shape))))[:, 0, 0]
        num, den, _ = _coefficients(self.kind, self.params)
        return np.polyval(num, s) / np.polyval(den, s)

    def poles(self) -> np.ndarray:
        if self.kind == SS:
            A = np.asarray(self.params["A"])
            return np.linalg.eigvals(A) if A.size else np.zeros(0)
        _, den, _ = _coefficients(self.kind, self.params)
        return np.roots(den) if den.size > 1 else np.zeros(0)


def series(blocks: list[tuple]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Realisation of SISO blocks ``(A_k, B_k, C_k, D_k)`` in series (the first block sees the input).

    Stacked states; ``A`` has the blocks' ``A_k`` on its diagonal and ``B_k D_{k-1}..D_{l+1} C_l`` below it, ``B``
    the ``B_k D_{k-1}..D_1``, ``C`` the ``D_m..D_{l+1} C_l``, ``D = D_m..D_1``. Every term holds at most one factor
    of each block, so the derivative with respect to one block's parameter is the same sum with that block's
    matrices replaced by their derivatives and the other blocks' diagonal ``A`` set to zero (:func:`dseries`).
    """
    return _series(blocks, None)


def dseries(blocks: list[tuple], k: int, dblock: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivative of :func:`series` when block ``k``'s matrices change by ``dblock = (dA, dB, dC, dD)``."""
    return _series([dblock if i == k else b for i, b in enumerate(blocks)], k)


def _series(blocks, k):
    """:func:`series`, or with ``k`` its derivative: only the terms that hold a factor of block ``k``."""
    sizes = [b[0].shape[0] for b in blocks]
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    n = int(off[-1])
    dt = np.result_type(*[x for b in blocks for x in b], float)
    A, B, C = np.zeros((n, n), dtype=dt), np.zeros((n, 1), dtype=dt), np.zeros((1, n), dtype=dt)
    m = len(blocks)

    def involves(lo: int, hi: int) -> bool:  # the term's factors come from blocks lo..hi
        return k is None or lo <= k <= hi

    for i, (Ai, Bi, Ci, _) in enumerate(blocks):
        si = slice(off[i], off[i + 1])
        if involves(i, i):
            A[si, si] = Ai
        g = np.array([[1.0]])  # the feedthrough of the blocks between j and i
        for j in range(i - 1, -1, -1):
            if involves(j, i):
                A[si, off[j] : off[j + 1]] = Bi @ g @ blocks[j][2]
            g = g @ blocks[j][3]
        if involves(0, i):
            B[si] = Bi @ g
        h = np.array([[1.0]])
        for j in range(m - 1, i, -1):
            h = h @ blocks[j][3]
        if involves(i, m - 1):
            C[:, si] = h @ Ci
    D = np.array([[1.0]], dtype=dt)
    for b in blocks:
        D = b[3] @ D
    return A, B, C, D


@dataclass
class Loop:
    """The filter chain on loop ``(actuator, sensor)`` (indices into the model's actuators and sensors)."""

    actuator: int
    sensor: int
    blocks: list[Block]
    name: str = ""

    def realise(self):
        return series([b.realise() for b in self.blocks])

    def response(self, s: complex) -> complex:
        return complex(np.prod([b.response(s) for b in self.blocks])) if self.blocks else 1.0 + 0j

    def dresponse(self, s: complex) -> complex:
        """``dF/ds = -C (sI - A)^-2 B`` from the chain's realisation."""
        A, B, C, _ = self.realise()
        if not A.size:
            return 0j
        M = s * np.eye(A.shape[0]) - A
        return complex(-(C @ np.linalg.solve(M, np.linalg.solve(M, B)))[0, 0])

    def response_many(self, s: np.ndarray) -> np.ndarray:
        """:meth:`response` at every s of an array."""
        s = np.asarray(s, complex)
        return np.prod([b.response_many(s) for b in self.blocks], axis=0) if self.blocks else np.ones(s.shape, complex)

    def dresponse_many(self, s: np.ndarray) -> np.ndarray:
        """:meth:`dresponse` at every s of an array (one realisation, stacked solves)."""
        s = np.asarray(s, complex)
        A, B, C, _ = self.realise()
        if not A.size:
            return np.zeros(s.shape, complex)
        M = s[:, None, None] * np.eye(A.shape[0]) - A
        Bm = np.broadcast_to(B, (s.size, *B.shape))
        return -(C @ np.linalg.solve(M, np.linalg.solve(M, Bm)))[:, 0, 0]

    def block_names(self) -> list[str]:
        """``notch``, ``lowpass2``, ...; a kind repeated in the chain gets ``_2``, ``_3``."""
        seen: dict[str, int] = {}
        out = []
        for b in self.blocks:
            seen[b.kind] = seen.get(b.kind, 0) + 1
            out.append(b.kind if seen[b.kind] == 1 else f"{b.kind}_{seen[b.kind]}")
        return out

    def derivatives(self) -> dict[str, tuple]:
        """``{"<block>.<param>": (dA, dB, dC, dD)}`` of the chain's realisation."""
        real = [b.realise() for b in self.blocks]
        out = {}
        for k, (b, nm) in enumerate(zip(self.blocks, self.block_names())):
            for p, d in b.derivatives().items():
                out[f"{nm}.{p}"] = dseries(real, k, d)
        return out


@dataclass
class ControlLaw:
    """Filter chains on some loops of the static law ``G`` (at most one chain per loop), or a law given as matrices.

    ``matrices = (Ac, Bc, Cc, Dc)``: the law ``x_c' = Ac x_c + Bc y``, ``u = Cc x_c + Dc y`` (each loop's ``K_ij`` then
    also scaled by ``G_ij``, 1 by default). It is realised entry by entry, loop ``(i, j)`` holding the states of
    ``Dc_ij + Cc_i (sI - Ac)^-1 Bc_j`` (the ``ss`` block), so that the gain and phase margins of loop (i, j) scale or
    rotate that loop's whole transfer function as for a filter chain; the realisation is not minimal (the
    eigenvalues of Ac appear once per loop, stable and uncontrollable from the other loops). Its parameters are the
    matrix entries, ``law.Ac[a,b]``, ..., each shared by the loops that hold it."""

    loops: list[Loop] = field(default_factory=list)
    matrices: tuple | None = None

    @classmethod
    def from_matrices(cls, Ac, Bc, Cc, Dc) -> ControlLaw:
        """The law in matrix form: one loop (one ``ss`` block) per actuator and sensor."""
        Ac, Bc, Cc, Dc = (np.asarray(x) for x in (Ac, Bc, Cc, Dc))
        na, ns = Dc.shape
        loops = [
            Loop(i, j, [Block(SS, {"A": Ac, "B": Bc[:, j], "C": Cc[i, :], "D": Dc[i, j]})])
            for i in range(na)
            for j in range(ns)
        ]
        return cls(loops, (Ac, Bc, Cc, Dc))

    @property
    def n_states(self) -> int:
        return int(sum(lp.realise()[0].shape[0] for lp in self.loops))

    def state_slices(self, start: int = 0) -> list[slice]:
        out, s = [], start
        for lp in self.loops:
            n = lp.realise()[0].shape[0]
            out.append(slice(s, s + n))
            s += n
        return out

    def loop_name(self, lp: Loop, actuators: list[str], sensors: list[str]) -> str:
        return lp.name or f"{actuators[lp.actuator]}<-{sensors[lp.sensor]}"

    def parameters(self, actuators: list[str], sensors: list[str]) -> list[tuple[str, int, str]]:
        """``(variable name, loop index, "<block>.<param>")`` of every block parameter, named
        ``law[<loop>].<block>.<param>`` (docs/conventions.md); in matrix form ``(law.Ac[a,b], -1, "Ac[a,b]")`` and
        so on for every entry of Ac, Bc, Cc, Dc (row by row)."""
        if self.matrices is not None:
            return [
                (f"law.{key}[{a},{b}]", -1, f"{key}[{a},{b}]")
                for key, M in zip(MATRICES, self.matrices)
                for a in range(M.shape[0])
                for b in range(M.shape[1])
            ]
        out = []
        for li, lp in enumerate(self.loops):
            ln = self.loop_name(lp, actuators, sensors)
            for nm, b in zip(lp.block_names(), lp.blocks):
                for p in b.parameter_names():
                    out.append((f"law[{ln}].{nm}.{p}", li, f"{nm}.{p}"))
        return out

    def columns(self) -> list[np.ndarray]:
        """Per loop, the index in the parameter vector (:meth:`parameters` order) of each of its realisation
        derivatives (:meth:`Loop.derivatives` order): consecutive for filter chains; in matrix form the entry of
        Ac, Bc, Cc or Dc that the loop's ``ss`` parameter is."""
        if self.matrices is None:
            out, c = [], 0
            for lp in self.loops:
                k = sum(len(b.parameter_names()) for b in lp.blocks)  # one derivative per block parameter
                out.append(np.arange(c, c + k))
                c += k
            return out
        Ac, Bc, Cc, Dc = self.matrices
        nc, ns = Bc.shape
        off = np.cumsum([0] + [M.size for M in self.matrices])
        out = []
        for lp in self.loops:
            i, j = lp.actuator, lp.sensor
            cols = [off[0] + a * nc + b for a in range(nc) for b in range(nc)]
            cols += [off[1] + a * ns + j for a in range(nc)]
            cols += [off[2] + i * nc + b for b in range(nc)]
            cols += [off[3] + i * ns + j]
            out.append(np.array(cols, int))
        return out

    def value(self, li: int, key: str) -> float:
        if self.matrices is not None:
            name, idx = _split_index(key)
            return float(self.matrices[MATRICES.index(name)][idx])
        nm, p = key.split(".", 1)
        lp = self.loops[li]
        return lp.blocks[lp.block_names().index(nm)].value(p)

    def with_value(self, li: int, key: str, v: float) -> ControlLaw:
        if self.matrices is not None:
            name, idx = _split_index(key)
            mats = [np.array(M, copy=True) for M in self.matrices]
            k = MATRICES.index(name)
            mats[k] = mats[k].astype(np.result_type(mats[k], v))
            mats[k][idx] = v
            return ControlLaw.from_matrices(*mats)
        nm, p = key.split(".", 1)
        lp = self.loops[li]
        k = lp.block_names().index(nm)
        blocks = list(lp.blocks)
        blocks[k] = blocks[k].with_value(p, v)
        loops = list(self.loops)
        loops[li] = replace(lp, blocks=blocks)
        return ControlLaw(loops)

    def vector(self, actuators: list[str], sensors: list[str]) -> np.ndarray:
        """Every block parameter's value, in the order of :meth:`parameters`."""
        if self.matrices is not None:
            return np.concatenate([np.ravel(M) for M in self.matrices])
        return np.array([self.value(li, key) for _, li, key in self.parameters(actuators, sensors)])

    def with_vector(self, x, actuators: list[str], sensors: list[str]) -> ControlLaw:
        x = np.asarray(x)
        if self.matrices is not None:
            off = np.cumsum([0] + [M.size for M in self.matrices])
            mats = [x[off[k] : off[k + 1]].reshape(M.shape) for k, M in enumerate(self.matrices)]
            return ControlLaw.from_matrices(*mats)
        law = self
        for (_, li, key), v in zip(self.parameters(actuators, sensors), x):
            law = law.with_value(li, key, v.item())
        return law

    def response(self, s: complex, shape: tuple[int, int]) -> np.ndarray:
        """``F(s)`` (n_actuators, n_sensors): each loop's chain, 1 where a loop has none."""
        F = np.ones(shape, complex)
        for lp in self.loops:
            F[lp.actuator, lp.sensor] = lp.response(s)
        return F

    def dresponse(self, s: complex, shape: tuple[int, int]) -> np.ndarray:
        """``dF/ds`` (n_actuators, n_sensors)."""
        dF = np.zeros(shape, complex)
        for lp in self.loops:
            dF[lp.actuator, lp.sensor] = lp.dresponse(s)
        return dF

    def response_many(self, s: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """:meth:`response` at every s of an array: (m, n_actuators, n_sensors)."""
        s = np.asarray(s, complex)
        F = np.ones((s.size, *shape), complex)
        for lp in self.loops:
            F[:, lp.actuator, lp.sensor] = lp.response_many(s)
        return F

    def dresponse_many(self, s: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """:meth:`dresponse` at every s of an array: (m, n_actuators, n_sensors)."""
        s = np.asarray(s, complex)
        dF = np.zeros((s.size, *shape), complex)
        for lp in self.loops:
            dF[:, lp.actuator, lp.sensor] = lp.dresponse_many(s)
        return dF

    def steady(self, shape: tuple[int, int]) -> np.ndarray:
        """``F(0)`` (n_actuators, n_sensors): the steady gain of each loop's filters (1 without a chain)."""
        return np.real(self.response(0.0, shape))


def stacked(law: ControlLaw, ns: int):
    """The filters as one system from the ``ns`` sensors to one output per filtered loop: ``(A_f, B_f, C_f, D_f,
    pairs)`` with ``x_f' = A_f x_f + B_f y``, ``z = C_f x_f + D_f y`` and ``pairs[l] = (actuator, sensor)``."""
    nl, nz = law.n_states, len(law.loops)
    A, B, C, D = np.zeros((nl, nl)), np.zeros((nl, ns)), np.zeros((nz, nl)), np.zeros((nz, ns))
    for l, (lp, sl) in enumerate(zip(law.loops, law.state_slices())):
        A_l, B_l, C_l, D_l = lp.realise()
        A[sl, sl], B[sl, lp.sensor], C[l, sl], D[l, lp.sensor] = A_l, B_l[:, 0], C_l[0], D_l[0, 0]
    return A, B, C, D, [(lp.actuator, lp.sensor) for lp in law.loops]


def to_spec(law: ControlLaw, actuators: list[str], sensors: list[str]) -> list[dict]:
    """The case-file form of a law (``control.law``): a list of loops with their blocks."""
    out = []
    for lp in law.loops:
        d = {"actuator": actuators[lp.actuator], "sensor": sensors[lp.sensor]}
        if lp.name:
            d["name"] = lp.name
        d["blocks"] = [
            {
                b.kind: {
                    k: ([float(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else float(v))
                    for k, v in b.params.items()
                }
            }
            for b in lp.blocks
        ]
        out.append(d)
    return out


def validate(law: ControlLaw, where: str) -> None:
    """Refuse what cannot be a filter: unknown kinds and parameters, frequencies that are not positive, poles
    not in the left half-plane, improper transfer functions, two chains on one loop. Raises :class:`LawError`
    with ``where`` and the field."""
    if law.matrices is not None:
        _validate_matrices(law.matrices, where)
        return
    pairs = set()
    for li, lp in enumerate(law.loops):
        w = f"{where}[{li}]"
        if (lp.actuator, lp.sensor) in pairs:
            raise LawError(w, "a second filter chain on the same loop (one chain per actuator and sensor)")
        pairs.add((lp.actuator, lp.sensor))
        for bi, b in enumerate(lp.blocks):
            wb = f"{w}.blocks[{bi}]"
            if b.kind not in BLOCKS:
                raise LawError(wb, f"unknown block {b.kind!r} (known: {', '.join(BLOCKS)})")
            need = set(BLOCKS[b.kind])
            if set(b.params) != need:
                raise LawError(
                    f"{wb}.{b.kind}", f"needs {', '.join(BLOCKS[b.kind])}, got {', '.join(sorted(b.params))}"
                )
            if b.kind == "tf":
                num, den = np.atleast_1d(b.params["num"]), np.atleast_1d(b.params["den"])
                if num.ndim != 1 or den.ndim != 1 or not num.size or not den.size:
                    raise LawError(f"{wb}.tf", "num and den are lists of coefficients, highest power first")
                if not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)) or den[0] == 0:
                    raise LawError(f"{wb}.tf.den", "finite coefficients with a nonzero leading one")
                if num.size > den.size:
                    raise LawError(
                        f"{wb}.tf", f"improper: numerator degree {num.size - 1} > denominator {den.size - 1}"
                    )
            else:
                for p in BLOCKS[b.kind]:
                    v = b.params[p]
                    if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v):
                        raise LawError(f"{wb}.{b.kind}.{p}", f"expected a number, got {v!r}")
                    if p.startswith("omega") and not v > 0:
                        raise LawError(f"{wb}.{b.kind}.{p}", f"a frequency must be positive [rad/s], got {v:g}")
                    if p.startswith("zeta") and not v >= 0:
                        raise LawError(f"{wb}.{b.kind}.{p}", f"a damping ratio must not be negative, got {v:g}")
            poles = b.poles()
            if poles.size and not np.all(poles.real < 0):
                raise LawError(f"{wb}.{b.kind}", f"unstable or marginal pole(s) {', '.join(f'{p:.4g}' for p in poles)}")


def _validate_matrices(mats: tuple, where: str) -> None:
    """A law in matrix form: real finite Ac (nc, nc), Bc (nc, ns), Cc (na, nc), Dc (na, ns), Ac stable."""
    Ac, Bc, Cc, Dc = mats
    na, ns = Dc.shape
    nc = Ac.shape[0]
    for key, M, shape in zip(MATRICES, mats, ((nc, nc), (nc, ns), (na, nc), (na, ns))):
        if M.shape != shape:
            raise LawError(f"{where}.{key}", f"expected shape {shape} (actuators, sensors, law states), got {M.shape}")
        if not np.all(np.isfinite(M)):
            raise LawError(f"{where}.{key}", "NaN or infinite entries")
    if nc:
        poles = np.linalg.eigvals(Ac)
        if not np.all(poles.real < 0):
            bad = ", ".join(f"{p:.4g}" for p in poles[poles.real >= 0])
            raise LawError(f"{where}.Ac", f"unstable or marginal eigenvalue(s) {bad}: the law must be stable")
