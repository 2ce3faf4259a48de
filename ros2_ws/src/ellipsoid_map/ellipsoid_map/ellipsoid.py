"""Ellipsoids M(M, m) = {x | (x - m)^T M (x - m) <= 1} in 2D and 3D (paper Sec. III-A)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """An ellipsoid by centre and shape matrix.

    ``shape`` is the symmetric positive-definite M of the paper's
    ||x - m||_M <= 1.  The equivalent affine form used by IRIS is
    {C u + m : ||u|| <= 1} with C = M^(-1/2) (symmetric).
    """

    center: FloatArray
    shape: FloatArray

    def __post_init__(self) -> None:
        c = np.asarray(self.center, dtype=np.float64).reshape(-1)
        m = np.asarray(self.shape, dtype=np.float64)
        if m.shape != (c.size, c.size):
            raise ValueError(f"shape matrix {m.shape} does not match centre dimension {c.size}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "shape", 0.5 * (m + m.T))

    @property
    def dim(self) -> int:
        return int(self.center.size)

    @classmethod
    def from_affine(cls, c_matrix: ArrayLike, center: ArrayLike) -> Ellipsoid:
        """From IRIS's {C u + d : ||u|| <= 1}: M = (C C^T)^-1."""
        c = np.asarray(c_matrix, dtype=np.float64)
        return cls(np.asarray(center, dtype=np.float64), np.linalg.inv(c @ c.T))  # type: ignore[arg-type]

    @classmethod
    def from_axes(cls, center: ArrayLike, semi_axes: ArrayLike, rotation: ArrayLike | None = None) -> Ellipsoid:
        """From semi-axis lengths and a rotation whose columns are the principal axes."""
        s = np.asarray(semi_axes, dtype=np.float64)
        r = np.eye(s.size) if rotation is None else np.asarray(rotation, dtype=np.float64)
        return cls(np.asarray(center, dtype=np.float64), r @ np.diag(1.0 / s**2) @ r.T)

    def principal_axes(self) -> tuple[FloatArray, FloatArray]:
        """(semi-axis lengths ascending-eigenvalue order, rotation with axes as columns, det +1)."""
        evals, evecs = np.linalg.eigh(self.shape)
        if np.linalg.det(evecs) < 0:
            evecs[:, -1] = -evecs[:, -1]
        return 1.0 / np.sqrt(evals), evecs

    def affine_matrix(self) -> FloatArray:
        """Symmetric C with {C u + m : ||u|| <= 1} equal to this ellipsoid."""
        semi, rot = self.principal_axes()
        return rot @ np.diag(semi) @ rot.T

    def level(self, points: ArrayLike) -> FloatArray:
        """(x - m)^T M (x - m) for each row of ``points`` (<= 1 means inside)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64)) - self.center
        return np.einsum("ni,ij,nj->n", p, self.shape, p)

    def contains(self, points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        return self.level(points) <= 1.0 + tol

    def volume(self) -> float:
        """Area in 2D, volume in 3D."""
        unit = np.pi if self.dim == 2 else 4.0 / 3.0 * np.pi
        return float(unit / np.sqrt(np.linalg.det(self.shape)))

    def log_volume(self) -> float:
        return float(np.log(self.volume()))


def stack_levels(ellipsoids: list[Ellipsoid], points: ArrayLike) -> FloatArray:
    """Level values of every point in every ellipsoid: array (n_ellipsoids, n_points)."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    if not ellipsoids:
        return np.empty((0, p.shape[0]))
    centers = np.stack([e.center for e in ellipsoids])
    shapes = np.stack([e.shape for e in ellipsoids])
    diff = p[None, :, :] - centers[:, None, :]
    return np.einsum("eni,eij,enj->en", diff, shapes, diff)


def covered(ellipsoids: list[Ellipsoid], points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
    """True for each point inside at least one ellipsoid."""
    levels = stack_levels(ellipsoids, points)
    if levels.size == 0:
        return np.zeros(np.atleast_2d(points).shape[0], dtype=bool)
    return (levels <= 1.0 + tol).any(axis=0)  # type: ignore[return-value]
