"""Shape and finiteness validators shared by every skill (pytransform3d style: ``check_*`` returns the array).

Each validator converts its input to a float array (``check_descriptors``: float32), checks it and
returns it, or raises ``ValueError`` whose message starts with the argument's name and states the
expected shape, e.g. ``"obj2base: expected shape (4, 4), got (3, 4)"``. A shape is written with a
letter where any length is allowed (``(n, 3)``). Non-finite values are reported as
``"<name>: contains NaN or infinity"`` (``"<name>: row r contains ..."`` for arrays of rows).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

ShapeSpec = Sequence[int | str]
"""An expected shape: an int fixes an axis' length, a string (``"n"``) names an axis of any length."""


def format_shape(shape: ShapeSpec) -> str:
    """``(n, 3)`` for ``("n", 3)``; ``(3,)`` for ``(3,)`` (the way numpy prints shapes)."""
    items = [str(s) for s in shape]
    return f"({items[0]},)" if len(items) == 1 else "(" + ", ".join(items) + ")"


def _matches(shape: tuple[int, ...], spec: ShapeSpec) -> bool:
    return len(shape) == len(spec) and all(isinstance(s, str) or n == s for n, s in zip(shape, spec))


def check_finite(array: NDArray, name: str) -> NDArray:
    """Return ``array`` if every value is finite.

    Raises
    ------
    ValueError
        ``"<name>: contains NaN or infinity"``; for an array of two or more dimensions the first bad
        row is named (``"<name>: row 2 contains NaN or infinity"``).
    """
    finite = np.isfinite(array)
    if not finite.all():
        if array.ndim >= 2:
            row = int(np.argwhere(~finite)[0, 0])
            raise ValueError(f"{name}: row {row} contains NaN or infinity")
        raise ValueError(f"{name}: contains NaN or infinity")
    return array


def check_array(a: ArrayLike, shape: ShapeSpec, name: str, finite: bool = True, dtype: DTypeLike = float) -> NDArray:
    """Return ``a`` as an array of ``dtype`` with the expected ``shape`` (and finite values).

    Parameters
    ----------
    a : array_like
    shape : sequence of int or str
        Expected shape; a string entry allows any length on that axis.
    name : str
        The argument's name, first word of the error message.
    finite : bool
        Also require every value to be finite.
    dtype : dtype
        Type the array is converted to.

    Raises
    ------
    ValueError
        ``"<name>: expected shape (n, 3), got (4,)"`` or a non-finite value (:func:`check_finite`).
    """
    array = np.asarray(a, dtype=dtype)
    if not _matches(array.shape, shape):
        raise ValueError(f"{name}: expected shape {format_shape(shape)}, got {array.shape}")
    return check_finite(array, name) if finite else array


def check_vector(v: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    """Return ``v`` as a finite float array of shape (n,); a scalar counts as shape (1,)."""
    array = np.atleast_1d(np.asarray(v, dtype=float))
    if array.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {np.shape(v)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: contains NaN or infinity")
    return array


def check_points(points: ArrayLike, name: str = "points") -> NDArray[np.float64]:
    """Return ``points`` as a finite float array of shape (n, 3)."""
    return check_array(points, ("n", 3), name)


def check_samples(x: ArrayLike, name: str = "points") -> NDArray[np.float64]:
    """Return ``x`` as a finite float array of shape (n, d) with d >= 1."""
    array = np.asarray(x, dtype=float)
    if array.ndim != 2 or array.shape[1] < 1:
        raise ValueError(f"{name}: expected shape (n, d), got {array.shape}")
    return check_finite(array, name)


def check_queries(q: ArrayLike, m: int | None = None, name: str = "queries") -> NDArray[np.float64]:
    """Return queries as a finite float array (n, m); the first non-finite row is named."""
    return check_array(q, ("n", m if m is not None else "m"), name)


def check_descriptors(descriptors: ArrayLike, name: str = "descriptors") -> NDArray[np.float32]:
    """Return SIFT descriptors as a finite float32 array (n, 128)."""
    return check_array(descriptors, ("n", 128), name, dtype=np.float32)


def check_trajectory(y: ArrayLike, name: str = "y", dof: int | None = None) -> NDArray[np.float64]:
    """Return ``y`` as a finite float array of shape (T, dof) with T >= 2; a 1-D array is one degree of freedom.

    Raises
    ------
    ValueError
        Naming the array, the expected shape, and the first non-finite sample.
    """
    array = np.asarray(y, dtype=float)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2 or array.shape[0] < 2:
        raise ValueError(f"{name}: expected shape (T, dof) with T >= 2, got {np.shape(y)}")
    if dof is not None and array.shape[1] != dof:
        raise ValueError(f"{name}: expected shape (T, {dof}), got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        sample, column = np.argwhere(bad)[0]
        raise ValueError(f"{name}: sample {sample} (dof {column}) is {array[sample, column]} (NaN or infinite)")
    return array


def check_times(t: ArrayLike, n: int | None = None, name: str = "t") -> NDArray[np.float64]:
    """Return ``t`` as a finite, strictly increasing float array of shape (T,), shifted to start at 0."""
    array = np.asarray(t, dtype=float)
    if array.ndim != 1 or array.size < 2 or (n is not None and array.size != n):
        expected = f"({n},)" if n is not None else "(T,) with T >= 2"
        raise ValueError(f"{name}: expected shape {expected}, got {np.shape(t)}")
    check_finite(array, name)
    if np.any(np.diff(array) <= 0):
        raise ValueError(f"{name}: sample times must increase strictly")
    return array - array[0]


def check_rotation(rotation: ArrayLike, name: str = "rotation", tolerance: float = 1e-6) -> NDArray[np.float64]:
    """Return ``rotation`` as a (3, 3) proper rotation matrix (orthonormal within ``tolerance``, det +1).

    Raises
    ------
    ValueError
        Wrong shape, a non-finite value, or not a proper rotation.
    """
    array = check_array(rotation, (3, 3), name)
    if not np.allclose(array @ array.T, np.eye(3), atol=tolerance) or np.linalg.det(array) < 0:
        raise ValueError(f"{name}: not a proper rotation (orthonormal with determinant +1)")
    return array


def check_transform(a2b: ArrayLike, name: str = "transform", tolerance: float = 1e-6) -> NDArray[np.float64]:
    """Return ``a2b`` as a (4, 4) rigid transform after checking it is one.

    Raises
    ------
    ValueError
        If the shape is not (4, 4), the last row is not (0, 0, 0, 1), a value is not finite or the
        rotation block is not orthonormal with determinant +1.
    """
    array = check_array(a2b, (4, 4), name)
    if not np.allclose(array[3], (0.0, 0.0, 0.0, 1.0), atol=tolerance):
        raise ValueError(f"{name}: last row must be (0, 0, 0, 1)")
    rotation = array[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=tolerance) or np.linalg.det(rotation) < 0:
        raise ValueError(f"{name}: rotation block is not a proper rotation")
    return array


def check_quaternion(quaternion: ArrayLike, name: str = "quaternion") -> NDArray[np.float64]:
    """Return ``quaternion`` (x, y, z, w) as a finite float array (4,) of non-zero norm (not normalised)."""
    array = check_array(quaternion, (4,), name)
    if not np.linalg.norm(array) > 0:
        raise ValueError(f"{name}: expected a non-zero quaternion, got norm 0")
    return array
