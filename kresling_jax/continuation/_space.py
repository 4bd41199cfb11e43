"""The host's view of a continuation's coordinates: the chain's own coordinates inside the
padded ones, its module coordinates, and the permutations of alike modules that act on them
(docs/model.md, "Equilibrium paths").
"""

from __future__ import annotations

import itertools

import numpy as np

from ._system import Problem

_MATCH = 1e-6  # branch points closer than this (module coordinates) are one


class Space:
    """The host's view of the padded coordinates ``y`` (`_system.padded`: ``S`` module slots,
    the chain's ``N`` modules on top of ``S - N`` inert ones): the chain's own coordinates,
    and its module coordinates ``(h_1 … h_N, R0 φ_1 … R0 φ_N)`` (axial model), on which
    permutations of alike modules act by permuting entries; in the full model ``W y`` (no
    permutations)."""

    def __init__(self, p: Problem, N: int, deduplicate: bool):
        ch = p.chain
        S = ch.num_modules
        self.S, self.N, self.pad, self.model = S, N, S - N, p.model
        self.R0 = float(ch.R0)
        self.w = np.asarray(p.weights)
        perms = [tuple(range(N))]
        if p.model == "axial" and deduplicate and N > 1:
            own = slice(self.pad, S)
            kv = np.sum(np.asarray(ch.k_vertical)[own], axis=1)
            kd = np.sum(np.asarray(ch.k_diagonal)[own], axis=1)
            key = np.stack([np.asarray(ch.delta0)[own], np.asarray(ch.r_k)[own], kv, kd,
                            np.asarray(ch.chirality_array, float)[own]], axis=1)
            perms = [q for q in itertools.permutations(range(N))
                     if all(np.array_equal(key[i], key[q[i]]) for i in range(N))]
        self.perms = [np.asarray(q) for q in perms]

    def slot_modules(self, y) -> tuple[np.ndarray, np.ndarray]:
        """Module heights and relative twists (radians) of every slot of ``y``, inert ones
        first."""
        y = np.asarray(y, float)
        S = self.S
        if self.model == "axial":
            z = np.concatenate([[0.0], y[: S - 1], [y[-1]]])
            g = np.concatenate([[0.0], y[S - 1: 2 * S - 1]])
        else:
            i = 6 * (S - 1) + 2
            q = np.concatenate([y[:i], y[-1:], y[i:-1]]).reshape(S, 6)
            z = np.concatenate([[0.0], q[:, 2]])
            g = np.concatenate([[0.0], q[:, 3]])
        return np.diff(z), np.diff(g)

    def modules(self, y) -> tuple[np.ndarray, np.ndarray]:
        """The chain's module heights and relative twists (radians) of ``y`` (or of a
        direction)."""
        h, g = self.slot_modules(y)
        return h[self.pad:], g[self.pad:]

    def unpad(self, y) -> np.ndarray:
        """The chain's own coordinates ``(x, H)`` of the padded ``y``."""
        y = np.asarray(y, float)
        S, pad = self.S, self.pad
        if self.model == "axial":
            return np.concatenate([y[pad:S - 1], y[S - 1 + pad:2 * S - 1], y[-1:]])
        i = 6 * (S - 1) + 2
        q = np.concatenate([y[:i], y[-1:], y[i:-1]]).reshape(S, 6)[pad:].reshape(-1)
        j = 6 * (self.N - 1) + 2
        return np.concatenate([np.delete(q, j), q[j:j + 1]])

    def unpad_x(self, x) -> np.ndarray:
        """The chain's own free coordinates of a padded ``x`` (a null vector)."""
        return self.unpad(np.concatenate([np.asarray(x, float), [0.0]]))[:-1]

    def pad_y(self, y) -> np.ndarray:
        """The padded ``y`` of the chain's own ``(x, H)`` (inert panels on the base)."""
        y = np.asarray(y, float)
        N, pad = self.N, self.pad
        if self.model == "axial":
            return np.concatenate([np.zeros(pad), y[:N - 1], np.zeros(pad), y[N - 1:]])
        j = 6 * (N - 1) + 2
        q = np.concatenate([y[:j], y[-1:], y[j:-1]])
        q = np.concatenate([np.zeros(6 * pad), q])
        i = 6 * (self.S - 1) + 2
        return np.concatenate([np.delete(q, i), q[i:i + 1]])

    def of(self, y) -> np.ndarray:
        if self.model != "axial":
            return self.w * np.asarray(y, float)
        h, g = self.modules(y)
        return np.concatenate([h, self.R0 * g])

    def direction(self, d) -> np.ndarray:
        v = self.of(d)
        return v / max(float(np.linalg.norm(v)), 1e-300)

    def act(self, q, v) -> np.ndarray:
        if self.model != "axial":
            return v
        N = self.N
        return np.concatenate([v[:N][q], v[N:][q]])

    def match(self, a, b, tol=_MATCH):
        """A permutation of alike modules taking point `a` onto `b` (module coordinates), or
        None."""
        for q in self.perms:
            if np.max(np.abs(self.act(q, a) - b)) < tol:
                return q
        return None

    def stabiliser(self, a):
        return [q for q in self.perms if np.max(np.abs(self.act(q, a) - a)) < _MATCH]

    def projector(self, y) -> np.ndarray:
        """``(D + 1, D + 1)``: the projection of ``y`` onto the states with the symmetry of
        `y`: the average over the permutations of alike modules that fix it (axial model), or
        the axisymmetric states where `y` is one (full model)."""
        D1 = self.w.shape[0]
        if self.model != "axial":
            q = np.delete(np.arange(6 * self.S), 6 * (self.S - 1) + 2)
            off = np.concatenate([np.isin(q % 6, (0, 1, 4, 5)), [False]])
            axisymmetric = np.max(np.abs(np.asarray(y)[off]), initial=0.0) < 1e-7
            return np.diag(np.where(off & axisymmetric, 0.0, 1.0))
        # y is linear in the module coordinates of every slot, m = (h, R0 φ); a permutation
        # of the chain's modules permutes the entries of its slots.
        S, pad = self.S, self.pad
        L = np.stack([self._y_of(e) for e in np.eye(2 * S)], axis=1)  # y = L m
        avg = np.zeros((2 * S, 2 * S))
        stab = self.stabiliser(self.of(y))
        for q in stab:
            full = np.arange(S)
            full[pad:] = pad + q
            avg += np.eye(2 * S)[np.concatenate([full, full + S])]
        scale = np.concatenate([np.ones(S), np.full(S, self.R0)])
        P = L @ np.diag(1 / scale) @ (avg / len(stab)) @ np.diag(scale) @ np.linalg.inv(L)
        assert P.shape == (D1, D1)
        return P

    def _y_of(self, m) -> np.ndarray:
        """Padded ``y`` of module coordinates ``m = (h, R0 φ)`` of every slot (axial)."""
        S = self.S
        z = np.cumsum(m[:S])
        g = np.cumsum(m[S:] / self.R0)
        return np.concatenate([z[:-1], g, z[-1:]])
