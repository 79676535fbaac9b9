"""Modal analysis of the plate: the lowest modes, participation, effective mass, energy shares.

The generalized eigenproblem ``K phi = omega^2 M phi`` of the constrained plate is solved by
shift-invert Lanczos (ARPACK through ``scipy.sparse.linalg.eigsh``) around a small negative
shift, so that plates with rigid-body motions (free edges everywhere) factor too. The shifted
matrix is factored once by SuperLU in a nested-dissection order (see :mod:`.fem`).

Conventions
-----------
- Shapes are mass-normalized (``phi^T M phi = 1``, units 1/sqrt(kg)) and stored on all degrees
  of freedom, zero on the constrained ones.
- Signs are fixed so that the participation factor is positive; modes that do not participate
  (antisymmetric ones) have their largest nodal deflection positive.
- Spatially uniform excitation is a unit acceleration of every point of the plate normal to it
  (the supports moving with it); its influence vector ``r`` is the rigid deflection ``w = 1``.
  The participation factor is ``Gamma = phi^T M r`` and the effective mass ``Gamma^2``; the
  shares are relative to the mass that can move, ``r^T M r`` on the free degrees of freedom,
  so that over all modes they sum to one.
- Modes with ``omega^2`` below ``1e-8`` of the plate's reference ``omega^2`` are rigid-body
  modes; their frequency is reported as 0 and they take no part in the response.

Cache
-----
A solve is stored in ``cache_dir`` as ``plate-modes-<key>.npz`` where ``key`` is a SHA-256 of
the plate definition (dimensions, grid, material, edges, every element's thickness), the number
of modes, and the solver itself: the bytes of its source files (:data:`SOLVER_SOURCES`) and the
numpy and scipy versions, so a change of the element, the solver or the libraries under it
never reads a stale result, and no version number has to be bumped by hand. A sweep of runs on
one plate solves it once. The cache only saves time: a cached result is bit-identical to a
fresh one.

- A cache file that cannot be read (truncated, garbage, missing arrays, wrong shapes) is
  reported by name (a :class:`CacheWarning`; the commands print it as one warning line, also
  under ``--quiet``), removed, and the plate
  is solved again (and cached again).
- A write that fails (no space, no permission, the directory is a file) warns
  (:class:`CacheWarning`) and leaves nothing behind: the file is written under a temporary name
  in the cache directory and renamed over the final name only when complete, so a reader never
  sees half a file, and the temporary file is removed on any failure.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import scipy
import scipy.sparse.linalg as spla

from host.outputs import whole_file
from host.sim.plate import fem
from host.sim.plate.scenario import PlateSpec, Scenario

if TYPE_CHECKING:
    from host.sim.plate.excitation import ExcitationConfig

SOLVER_SOURCES = (Path(fem.__file__), Path(__file__))
"""The solver's source files: the element and assembly (fem.py) and the solve (this file).
Their bytes are part of every cache key."""


class CacheWarning(UserWarning):
    """The mode cache could not be read or written; the solve went on without it."""

_RIGID_FRACTION = 1e-8
_SHIFT_FRACTION = 0.01


def default_cache_dir() -> Path:
    """``$SWARM_EMU_CACHE`` if set, else ``~/.cache/swarm-emu``."""
    env = os.environ.get("SWARM_EMU_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "swarm-emu"


@dataclass(frozen=True, eq=False)
class PlateModes:
    """The lowest modes of one plate.

    Attributes
    ----------
    plate : PlateSpec
        The nominal plate.
    thickness_m : ndarray
        Thickness of every element, ``(nx, ny)`` indexed ``[i, j]`` (damages included).
    frequencies_hz : ndarray
        Natural frequencies, ascending, ``(K,)``; 0 for rigid-body modes.
    shapes : ndarray
        Mass-normalized shapes on all degrees of freedom, ``(n_dofs, K)``.
    participation : ndarray
        Participation factors for uniform excitation, ``(K,)``, in sqrt(kg).
    movable_mass_kg : float
        ``r^T M r`` over the free degrees of freedom (the sum of all effective masses).
    total_mass_kg : float
        Mass of the whole plate.
    key : str
        The cache key (hash of the plate definition and the number of modes).
    """

    plate: PlateSpec
    thickness_m: np.ndarray
    frequencies_hz: np.ndarray
    shapes: np.ndarray
    participation: np.ndarray
    movable_mass_kg: float
    total_mass_kg: float
    key: str

    @property
    def mesh(self) -> fem.PlateMesh:
        return self.plate.mesh

    @property
    def n_modes(self) -> int:
        return len(self.frequencies_hz)

    @property
    def omega_rad_s(self) -> np.ndarray:
        return 2.0 * np.pi * self.frequencies_hz

    @property
    def rigid(self) -> np.ndarray:
        """True for rigid-body modes (frequency 0)."""
        return self.frequencies_hz == 0.0

    @property
    def effective_mass_kg(self) -> np.ndarray:
        return self.participation**2

    @property
    def effective_mass_share(self) -> np.ndarray:
        """Effective mass over the movable mass, ``(K,)``."""
        return self.effective_mass_kg / self.movable_mass_kg

    def values(self, points_m: np.ndarray, dx: int = 0, dy: int = 0) -> np.ndarray:
        """Mode shapes (or their derivatives) at points, from the element shape functions.

        Parameters
        ----------
        points_m : ndarray
            ``(P, 2)`` coordinates ``(x, y)`` in metres, inside the plate.
        dx, dy : int
            Derivative orders (each 0 to 2) in x and y: ``dx=2`` gives ``w_xx``.

        Returns
        -------
        ndarray
            ``(P, K)``.

        Notes
        -----
        The paper sampled Abaqus' nodal output by barycentric (piecewise-linear) interpolation,
        which is only continuous, has second-order error, ``O(h^2 k^2)`` relative for a mode of
        wavenumber ``k`` (up to 0.15 % for the 90 Hz mode, k = 11 rad/m, on the 10 mm grid),
        and zero curvature inside each triangle. Here the field is read through the element's
        own bicubic Hermite functions: the same field the finite-element solution is made of,
        continuous with its slopes, fourth-order accurate in values (about 4e-7 for that mode),
        and with curvatures defined everywhere.
        """
        mesh = self.mesh
        element, xi, eta = mesh.locate(points_m)
        n = mesh.shape_functions(xi, eta, dx, dy)
        dofs = mesh.element_dofs(element)
        return np.einsum("pl,plk->pk", n, self.shapes[dofs])

    def nodal_values(self) -> np.ndarray:
        """Deflection of every mode at the grid nodes, ``(nx + 1, ny + 1, K)``."""
        mesh = self.mesh
        return self.shapes[0::fem.DOFS_PER_NODE].reshape(mesh.nx + 1, mesh.ny + 1, -1)

    def element_integrals(self) -> np.ndarray:
        """``int phi dA`` over every element, ``(n_elements, K)`` (element order ``i * ny + j``).

        A pressure ``p`` uniform over element ``e`` puts the modal force ``p * result[e]``.
        """
        mesh = self.mesh
        weights = np.kron(fem.hermite_integral_1d(mesh.a_m), fem.hermite_integral_1d(mesh.b_m))
        return np.einsum("l,elk->ek", weights, self.shapes[mesh.element_dofs()])

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"frequencies_hz": self.frequencies_hz, "shapes": self.shapes,
                "participation": self.participation, "thickness_m": self.thickness_m,
                "movable_mass_kg": np.array(self.movable_mass_kg),
                "total_mass_kg": np.array(self.total_mass_kg), "key": np.array(self.key)}


@functools.lru_cache(maxsize=None)
def _code_digest(paths: tuple[Path, ...]) -> str:
    digest = hashlib.sha256()
    for path in paths:
        data = path.read_bytes()
        digest.update(f"{path.name}:{len(data)}:".encode())
        digest.update(data)
    return digest.hexdigest()


def solver_digest() -> str:
    """SHA-256 of the solver's code: its source files, numpy's and scipy's versions."""
    return _code_digest(SOLVER_SOURCES) + f"/numpy {np.__version__}/scipy {scipy.__version__}"


def modes_key(scenario: Scenario, n_modes: int) -> str:
    """SHA-256 of everything a solve depends on (see the module docstring, "Cache")."""
    digest = hashlib.sha256()
    header = {"solver": solver_digest(), "n_modes": int(n_modes),
              "plate": scenario.plate.as_dict()}
    digest.update(json.dumps(header, sort_keys=True).encode())
    digest.update(np.ascontiguousarray(scenario.thickness_map_m(), dtype="<f8").tobytes())
    return digest.hexdigest()


def solve_modes(scenario: Scenario, n_modes: int = 12, *, cache_dir: str | Path | None = None,
                use_cache: bool = True,
                progress: Callable[[str], None] | None = None) -> PlateModes:
    """The lowest ``n_modes`` modes of the scenario's (possibly damaged) plate.

    Parameters
    ----------
    scenario : Scenario
    n_modes : int
        Number of modes, at least 1 and fewer than the free degrees of freedom.
    cache_dir : path, optional
        Where solves are cached; default :func:`default_cache_dir`.
    use_cache : bool
        Read and write the cache. A damaged cache file is reported, removed and solved again;
        a failed write warns (:class:`CacheWarning`): the cache only saves time.
    progress : callable, optional
        Receives one-line messages about the solve (for a CLI to print on stderr).
    """
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise ValueError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    n_modes = int(n_modes)
    key = modes_key(scenario, n_modes)
    cache_path = Path(cache_dir if cache_dir is not None else default_cache_dir()) / \
        f"plate-modes-{key[:32]}.npz"
    if use_cache:
        cached = _load(cache_path, scenario.plate, key, n_modes)
        if cached is not None:
            if progress:
                progress(f"plate modes: loaded from cache {cache_path}")
            return cached
    modes = _solve(scenario, n_modes, key, progress)
    if use_cache:
        _store(cache_path, modes)
    return modes


def _report(message: str) -> None:
    """A cache problem, as a :class:`CacheWarning` only: progress lines are for progress, and a
    caller that turns progress off (``run --quiet``) must still see it."""
    warnings.warn(message, CacheWarning, stacklevel=4)  # at the caller of solve_modes


def _solve(scenario: Scenario, n_modes: int, key: str,
           progress: Callable[[str], None] | None) -> PlateModes:
    plate = scenario.plate
    mesh = plate.mesh
    mat = plate.material
    thickness = scenario.thickness_map_m()
    k_full, m_full = fem.assemble(mesh, thickness, mat.e_pa, mat.nu, mat.rho_kg_m3)
    fixed = fem.constrained_dofs(mesh, plate.edges.as_dict())
    order = fem.nested_dissection_order(mesh)
    free = order[~fixed[order]]
    n_free = len(free)
    if n_modes >= n_free:
        raise ValueError(f"n_modes must be < {n_free} (free degrees of freedom), got {n_modes}")
    if progress:
        progress(f"plate modes: solving {n_modes} modes of a {mesh.nx} x {mesh.ny} element "
                 f"plate ({n_free} free of {mesh.n_dofs} degrees of freedom)")
    k = k_full[free][:, free].tocsc()
    m = m_full[free][:, free].tocsc()
    # The unconstrained matrices are not needed past here: free them before the factor, which
    # is the largest allocation of the solve (bench/bench_plate_memory.py).
    r_full = fem.translation_vector(mesh)
    total_mass_kg = float(r_full @ (m_full @ r_full))
    del k_full, m_full, r_full

    # Reference stiffness-to-mass scale of the nominal plate: omega^2 of the (1, 1) simply
    # supported mode over the longer side. The shift sits below every eigenvalue, so K - sigma M
    # is positive definite (no pivoting needed) even with rigid-body modes.
    d_nominal = fem.flexural_rigidity(mat.e_pa, mat.nu, plate.thickness_m)
    omega_ref2 = (np.pi / max(plate.size_m)) ** 4 * d_nominal / (mat.rho_kg_m3 * plate.thickness_m)
    sigma = -_SHIFT_FRACTION * omega_ref2
    lu = spla.splu(k - sigma * m, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    op_inv = spla.LinearOperator(k.shape, matvec=lu.solve, dtype=float)
    # ARPACK starts from a random vector unless given one; a fixed one makes the solve (and so
    # the cache) reproducible. It must not be symmetric, or antisymmetric modes could be missed.
    v0 = np.random.default_rng(0).standard_normal(n_free)
    eigenvalues, vectors = spla.eigsh(k, k=n_modes, M=m, sigma=sigma, OPinv=op_inv, which="LM",
                                      v0=v0)
    sort = np.argsort(eigenvalues)
    eigenvalues, vectors = eigenvalues[sort], vectors[:, sort]
    # eigsh returns M-orthonormal vectors already; normalize again against round-off.
    vectors /= np.sqrt(np.einsum("ik,ik->k", vectors, m @ vectors))

    r = fem.translation_vector(mesh)[free]
    mr = m @ r
    gamma = vectors.T @ mr
    w_rows = free % fem.DOFS_PER_NODE == 0
    scale = np.sqrt(float(r @ mr))
    for j in range(n_modes):
        if abs(gamma[j]) > 1e-8 * scale:
            flip = gamma[j] < 0
        else:
            w = vectors[w_rows, j]
            flip = w[np.argmax(np.abs(w))] < 0
        if flip:
            vectors[:, j] *= -1.0
            gamma[j] *= -1.0

    rigid = eigenvalues < _RIGID_FRACTION * omega_ref2
    frequencies = np.where(rigid, 0.0, np.sqrt(np.abs(eigenvalues)) / (2.0 * np.pi))
    shapes = np.zeros((mesh.n_dofs, n_modes))
    shapes[free] = vectors
    return PlateModes(plate=plate, thickness_m=thickness, frequencies_hz=frequencies,
                      shapes=shapes, participation=gamma, movable_mass_kg=float(r @ mr),
                      total_mass_kg=total_mass_kg, key=key)


def _load(path: Path, plate: PlateSpec, key: str, n_modes: int) -> PlateModes | None:
    """The cached solve at ``path``; None when there is none (or it is another plate's).

    A file that is there but cannot be used is reported, removed, and None returned.
    """
    if not path.exists():
        return None
    mesh = plate.mesh
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None  # another plate whose key shares the first 32 digits: solve
            arrays = {name: data[name] for name in ("frequencies_hz", "shapes", "participation",
                                                    "thickness_m", "movable_mass_kg",
                                                    "total_mass_kg")}
        expected = {"frequencies_hz": (n_modes,), "shapes": (mesh.n_dofs, n_modes),
                    "participation": (n_modes,), "thickness_m": (mesh.nx, mesh.ny),
                    "movable_mass_kg": (), "total_mass_kg": ()}
        for name, shape in expected.items():
            if arrays[name].shape != shape or arrays[name].dtype != np.float64:
                raise ValueError(f"{name} is {arrays[name].dtype}{list(arrays[name].shape)}, "
                                 f"expected float64{list(shape)}")
        return PlateModes(plate=plate, thickness_m=arrays["thickness_m"],
                          frequencies_hz=arrays["frequencies_hz"], shapes=arrays["shapes"],
                          participation=arrays["participation"],
                          movable_mass_kg=float(arrays["movable_mass_kg"]),
                          total_mass_kg=float(arrays["total_mass_kg"]), key=key)
    except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        reason = str(exc) or type(exc).__name__
    try:
        path.unlink()
        outcome = "removed it"
    except OSError as exc:
        outcome = f"could not remove it ({exc.strerror or exc})"
    _report(f"plate modes: damaged cache file {path} ({reason}); {outcome}, solving again")
    return None


def _store(path: Path, modes: PlateModes) -> None:
    """Writes ``modes`` to ``path`` whole or not at all; a failure warns."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # A concurrent reader never sees half a file (host.outputs).
        with whole_file(path, "wb") as handle:
            np.savez(handle, **modes.to_arrays())
    except OSError as exc:
        _report(f"plate modes: cannot write cache file {path} ({exc.strerror or exc}); "
                "the result is not cached")


def energy_shares(modes: PlateModes, excitation: ExcitationConfig) -> np.ndarray:
    """Share of each mode in the acceleration energy under ``excitation``.

    The energy is the mean square normal acceleration over the plate, weighted by mass:
    ``int rho h E[a^2] dA / int rho h dA``. Mass-orthogonality of the shapes removes every
    cross-mode term from that integral, so it is a sum over modes of
    ``S_ii omega_i (1 + 4 zeta_i^2) / (4 zeta_i)``, the variance of a damped oscillator's
    absolute acceleration under white modal force of two-sided intensity ``S_ii``
    (``S = excitation.force_intensity(modes)``).

    Returns
    -------
    ndarray
        ``(K,)``, summing to 1 (all zero when nothing is excited); 0 for rigid-body modes.
    """
    zeta = excitation.damping.ratios(modes)
    intensity = np.diag(excitation.force_intensity(modes))
    omega = modes.omega_rad_s
    energy = np.zeros(modes.n_modes)
    elastic = ~modes.rigid
    energy[elastic] = (intensity[elastic] * omega[elastic] * (1 + 4 * zeta[elastic] ** 2)
                       / (4 * zeta[elastic]))
    total = energy.sum()
    return energy / total if total > 0 else energy
