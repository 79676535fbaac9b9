"""White-noise excitation of the plate and its response at any point and time.

Model
-----
Each elastic mode ``i`` is a damped oscillator driven by a white modal force,
``q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = f_i(t)``. Spatially uniform white-noise
acceleration ``a_g(t)`` of one-sided PSD ``G_a`` (the paper's excitation) gives
``f_i = -Gamma_i a_g``; an optional spatially random pressure, white in time and independent
between square patches of side ``pressure_patch_m``, gives ``f_i = sum_patch p_patch int phi_i``.
Both together make the modal forces jointly white with two-sided intensity matrix ``S``
(:meth:`ExcitationConfig.force_intensity`).

What the sensor reads is the normal acceleration the retained modes carry,
``a(x, t) = -sum_i phi_i(x) (omega_i^2 q_i + 2 zeta_i omega_i q_i')``. With every mode kept this
is exactly the absolute acceleration (``a_g + sum_i phi_i q_i''``, since ``sum_i phi_i Gamma_i
= 1``); dropping modes drops only their quasi-static part, which is white and has no finite
variance. Displacement is the elastic deflection ``sum_i phi_i q_i`` relative to the supports.

Exact discretization
--------------------
In complex modal coordinates ``q_i = 2 Re z_i`` with ``z_i' = s_i z_i + f_i / (2 j omega_di)``
(``s_i = -zeta_i omega_i + j omega_di``) and ``a = 2 Re sum_i phi_i s_i^2 z_i``. Over one step
``dt`` of a fixed base grid, ``z[k+1] = exp(s dt) z[k] + nu[k]``, where the increments ``nu``
are Gaussian with the exact covariance of the integrated white noise (closed form below); the
base-grid samples are therefore samples of the continuous-time process itself, with no
discretization error. Times off the base grid are read by 4-point Lagrange interpolation of the
base samples (exact on the grid; relative error below ``(omega dt)^4 / 40``, 1.5e-4 for a
90 Hz mode on the default 2 kHz grid).

Time models
-----------
``continuous``
    One stationary process over the whole mission. The base grid is cut into blocks; block
    ``b``'s noise comes from ``SeedSequence(seed, spawn_key=(1, b + 2**40))`` alone, and its
    starting state is the sum of the zero-start end states of the blocks before it, truncated
    where their decay reaches ``exp(-40)`` (below double precision). Any window is thus built
    from a bounded number of blocks, in the same arithmetic whatever was asked before:
    identical windows give bit-identical samples, overlapping windows agree, and memory does
    not grow with the mission (a few blocks and end states are kept in bounded LRU caches).
``frozen``
    The paper's: one stationary ``record_s`` record (default 30 s) from its own stream, of
    which one ``segment_s`` segment (default 15 s, start drawn from the seed) is kept; every
    read maps its times to ``(t - record_start_s) mod segment_s`` in that segment, so all
    records are phase-coherent as if taken at the same instant.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from host.sim.plate.modes import PlateModes

TIME_MODELS = ("continuous", "frozen")

_STREAM_CONTINUOUS = 1
_STREAM_FROZEN = 2
_STREAM_FROZEN_OFFSET = 3
_BLOCK_KEY_OFFSET = 2**40
_DECAY_NEPERS = 40.0
_MAX_BLOCKS_KEPT = 3
_MAX_ENDS_KEPT = 64
_ON_GRID_TOLERANCE = 1e-6
_RANK_TOLERANCE = 1e-13
_DRIVEN_FRACTION = 1e-14


@dataclass(frozen=True)
class ModalDamping:
    """Modal damping ratio ``zeta_i = zeta + alpha_per_s / (2 omega_i) + beta_s omega_i / 2``.

    A constant part plus Rayleigh damping (``C = alpha M + beta K``). The default is Rayleigh
    damping with 1.0 % at the paper's first mode (16.56 Hz) and 2.4 % at its second responding
    mode (89.75 Hz): with it the two dominant modes carry 69 % and 30 % of the acceleration
    energy under uniform excitation, the paper's 66 : 29 ratio (the paper's remaining 5 % lies
    in modes or excitation content outside the 12 modes solved by default). A constant ratio
    cannot do that: the share of mode ``i`` goes as ``Gamma_i^2 omega_i / zeta_i``, and the
    two modes' ``Gamma^2 omega`` are nearly equal (0.70 x 16.6 Hz against 0.134 x 89.7 Hz), so
    constant damping splits the energy 49 : 51.
    """

    zeta: float = 0.0
    alpha_per_s: float = 1.2
    beta_s: float = 8.0e-5

    def __post_init__(self) -> None:
        for name in ("zeta", "alpha_per_s", "beta_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"damping.{name}: must be finite and >= 0, got {value}")
        if self.zeta == 0 and self.alpha_per_s == 0 and self.beta_s == 0:
            raise ValueError("damping: at least one of zeta, alpha_per_s, beta_s must be > 0")

    def ratios(self, modes: PlateModes) -> np.ndarray:
        """Damping ratio of every mode, ``(K,)``; NaN for rigid-body modes.

        Raises
        ------
        ValueError
            If an elastic mode would be critically damped or more (``zeta >= 1``).
        """
        omega = modes.omega_rad_s
        zeta = np.full(modes.n_modes, np.nan)
        elastic = ~modes.rigid
        w = omega[elastic]
        zeta[elastic] = self.zeta + self.alpha_per_s / (2 * w) + self.beta_s * w / 2
        if np.any(zeta[elastic] >= 1):
            worst = int(np.flatnonzero(elastic)[np.argmax(zeta[elastic])])
            raise ValueError(f"damping: mode {worst + 1} ({modes.frequencies_hz[worst]:.3f} Hz) "
                             f"would have zeta = {zeta[worst]:.3f} >= 1")
        return zeta


@dataclass(frozen=True)
class ExcitationConfig:
    """Excitation, damping and time model of the plate's response.

    Attributes
    ----------
    time_model : str
        ``continuous`` or ``frozen`` (module docstring).
    uniform_psd_m2_s3 : float
        One-sided PSD of the spatially uniform white-noise acceleration, (m/s^2)^2/Hz. The
        default, 1e-4 (10 mm/s^2/sqrt(Hz), about 1 mg/sqrt(Hz)), gives the paper's plate an RMS
        acceleration of about 0.36 m/s^2 (mass-weighted mean over the plate).
    pressure_psd_pa2_s : float
        One-sided PSD, Pa^2/Hz, of the white-noise pressure on each patch (0: none).
    pressure_patch_m : float
        Side of the square patches over which the pressure is uniform and between which it is
        independent (its correlation length); rounded to whole elements.
    damping : ModalDamping
    base_rate_hz : float or None
        Rate of the base grid of the exact discretization; None picks the smallest multiple of
        1 kHz that is at least 2 kHz and 10 times the highest modal frequency.
    block_s : float
        Length of a ``continuous`` block (memory per block: 16 bytes x modes x samples).
    record_s, segment_s : float
        ``frozen``: length of the record and of the segment every read uses.
    """

    time_model: str = "continuous"
    uniform_psd_m2_s3: float = 1.0e-4
    pressure_psd_pa2_s: float = 0.0
    pressure_patch_m: float = 0.1
    damping: ModalDamping = field(default_factory=ModalDamping)
    base_rate_hz: float | None = None
    block_s: float = 8.0
    record_s: float = 30.0
    segment_s: float = 15.0

    def __post_init__(self) -> None:
        if self.time_model not in TIME_MODELS:
            raise ValueError(f"time_model: must be one of {', '.join(TIME_MODELS)}, got "
                             f"{self.time_model!r}")
        for name in ("uniform_psd_m2_s3", "pressure_psd_pa2_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be finite and >= 0, got {value}")
        for name in ("pressure_patch_m", "block_s", "record_s", "segment_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be finite and > 0, got {value}")
        if self.base_rate_hz is not None and not (math.isfinite(self.base_rate_hz)
                                                  and self.base_rate_hz > 0):
            raise ValueError(f"base_rate_hz: must be > 0 or None, got {self.base_rate_hz}")
        if self.segment_s > self.record_s:
            raise ValueError(f"segment_s ({self.segment_s}) must not exceed record_s "
                             f"({self.record_s})")

    def force_intensity(self, modes: PlateModes) -> np.ndarray:
        """Two-sided intensity matrix ``S`` of the white modal forces, ``(K, K)``.

        ``E[f_i(t) f_j(t + tau)] = S_ij delta(tau)``; rows and columns of rigid-body modes are 0.
        """
        gamma = modes.participation
        intensity = 0.5 * self.uniform_psd_m2_s3 * np.outer(gamma, gamma)
        if self.pressure_psd_pa2_s > 0:
            patches = pressure_patch_integrals(modes, self.pressure_patch_m)
            intensity = intensity + 0.5 * self.pressure_psd_pa2_s * patches.T @ patches
        intensity[modes.rigid, :] = 0.0
        intensity[:, modes.rigid] = 0.0
        return intensity


def pressure_patch_integrals(modes: PlateModes, patch_m: float) -> np.ndarray:
    """``int_patch phi_i dA`` for every pressure patch and mode, ``(n_patches, K)``."""
    mesh = modes.mesh
    npx = max(1, min(mesh.nx, int(round(mesh.lx_m / patch_m))))
    npy = max(1, min(mesh.ny, int(round(mesh.ly_m / patch_m))))
    i, j = np.meshgrid(np.arange(mesh.nx), np.arange(mesh.ny), indexing="ij")
    patch = ((i * npx) // mesh.nx * npy + (j * npy) // mesh.ny).ravel()
    integrals = modes.element_integrals()
    out = np.zeros((npx * npy, modes.n_modes))
    np.add.at(out, patch, integrals)
    return out


def _expm1_over(c: np.ndarray, dt: float) -> np.ndarray:
    """``(exp(c dt) - 1) / c``, the integral of ``exp(c u)`` over ``[0, dt]``."""
    return np.expm1(c * dt) / c


class _ModalProcess:
    """Base-grid samples of the complex modal coordinates of one stationary process."""

    def __init__(self, s: np.ndarray, noise_factor: np.ndarray, dt_s: float, block_len: int,
                 seed: int, stream: int) -> None:
        self.s = s
        self.noise_re = np.ascontiguousarray(noise_factor.real)
        self.noise_im = np.ascontiguousarray(noise_factor.imag)
        self.rank = noise_factor.shape[1]
        self.block_len = block_len
        self.seed = seed
        self.stream = stream
        steps = np.arange(block_len)
        self.step = np.exp(s * dt_s)
        self.powers = np.exp(np.outer(s, steps * dt_s))
        self.powers_rev = np.ascontiguousarray(self.powers[:, ::-1])
        self.block_decay = np.exp(s * dt_s * block_len)
        slowest = float(np.min(-s.real)) if len(s) else 1.0
        self.warmup_blocks = max(1, math.ceil(_DECAY_NEPERS / (slowest * dt_s * block_len)))
        self._blocks: OrderedDict[int, np.ndarray] = OrderedDict()
        self._ends: OrderedDict[int, np.ndarray] = OrderedDict()
        self._max_ends = max(_MAX_ENDS_KEPT, 2 * self.warmup_blocks)

    def _increments(self, b: int) -> np.ndarray:
        seq = np.random.SeedSequence(self.seed, spawn_key=(self.stream, b + _BLOCK_KEY_OFFSET))
        xi = np.random.default_rng(seq).standard_normal((self.rank, self.block_len))
        nu = np.empty((len(self.s), self.block_len), dtype=complex)
        nu.real = self.noise_re @ xi
        nu.imag = self.noise_im @ xi
        return nu

    def _end(self, b: int, increments: np.ndarray | None = None) -> np.ndarray:
        """State at the end of block ``b`` started from zero (one formula, always)."""
        end = self._ends.get(b)
        if end is None:
            nu = self._increments(b) if increments is None else increments
            end = np.einsum("kn,kn->k", self.powers_rev, nu)
            self._ends[b] = end
            if len(self._ends) > self._max_ends:
                self._ends.popitem(last=False)
        else:
            self._ends.move_to_end(b)
        return end

    def block(self, b: int) -> np.ndarray:
        """Modal coordinates over block ``b`` as ``[Re z; Im z]``, ``(2K, block_len)``.

        Stored real so that projecting onto points is one real matrix product.
        """
        z = self._blocks.get(b)
        if z is not None:
            self._blocks.move_to_end(b)
            return z
        start = np.zeros(len(self.s), dtype=complex)
        for m in range(self.warmup_blocks, 0, -1):
            start = start * self.block_decay + self._end(b - m)
        nu = self._increments(b)
        self._end(b, nu)
        n_modes = len(self.s)
        z = np.empty((2 * n_modes, self.block_len))
        for k in range(n_modes):
            zk = self.powers[k] * start[k]
            # z[n] = step z[n-1] + nu[n-1]: the zero-start part, one first-order recursion.
            zk[1:] += lfilter([1.0], [1.0, -self.step[k]], nu[k, :-1])
            z[k], z[n_modes + k] = zk.real, zk.imag
        self._blocks[b] = z
        if len(self._blocks) > _MAX_BLOCKS_KEPT:
            self._blocks.popitem(last=False)
        return z

    def pieces(self, lo: int, hi: int):
        """Slices of the modal coordinates covering base samples ``[lo, hi)``, in order."""
        n = self.block_len
        for b in range(lo // n, (hi - 1) // n + 1):
            z = self.block(b)
            yield z[:, max(lo - b * n, 0):min(hi - b * n, n)]


class PlateField:
    """The plate's random vibration field, sampled at any points and times.

    Parameters
    ----------
    modes : PlateModes
    excitation : ExcitationConfig
    seed : int
        Seed of every random draw (non-negative); same seed, same samples, bit for bit.

    Notes
    -----
    The field keeps bounded caches (a few blocks of modal coordinates, block end states, the
    shape-function values of the last point sets), so reads are fast for the sensor that
    reads on through a mission and for robots that read the same time span; they change speed
    only, never values. A field is not safe to share between threads.

    Examples
    --------
    >>> field = PlateField(modes, ExcitationConfig(), seed=1)   # doctest: +SKIP
    >>> a = field.acceleration(np.array([[0.5, 0.0]]), 60.0, 6000, 400.0)   # (6000, 1)
    """

    def __init__(self, modes: PlateModes, excitation: ExcitationConfig, seed: int) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.modes = modes
        self.excitation = excitation
        self.seed = int(seed)
        zeta_all = excitation.damping.ratios(modes)
        intensity = excitation.force_intensity(modes)
        # Only driven modes are simulated: under uniform excitation the antisymmetric ones have
        # Gamma ~ 1e-10 (round-off), so they would cost time and add nothing.
        driven = np.diag(intensity)
        self._active = np.flatnonzero(~modes.rigid & (driven > _DRIVEN_FRACTION * driven.max()))
        omega = modes.omega_rad_s[self._active]
        zeta = zeta_all[self._active]
        self.damping_ratios = zeta
        omega_d = omega * np.sqrt(1 - zeta**2)
        self._s = -zeta * omega + 1j * omega_d
        self._omega_d = omega_d
        self._intensity = intensity[np.ix_(self._active, self._active)]
        f_max = float(modes.frequencies_hz[self._active].max()) if len(self._active) else 0.0
        if excitation.base_rate_hz is None:
            self.base_rate_hz = max(2000.0, 1000.0 * math.ceil(10 * f_max / 1000.0))
        else:
            self.base_rate_hz = float(excitation.base_rate_hz)
        if self.base_rate_hz < 2.5 * f_max:
            raise ValueError(f"base_rate_hz ({self.base_rate_hz}) must be at least 2.5 times the "
                             f"highest modal frequency ({f_max:.1f} Hz)")
        dt = 1.0 / self.base_rate_hz
        self._noise = self._noise_factor(dt)
        self._block_len = max(1, int(round(excitation.block_s * self.base_rate_hz)))
        self._continuous: _ModalProcess | None = None
        self._segment: np.ndarray | None = None
        self.segment_offset_s: float | None = None
        self._coefficient_cache: OrderedDict[tuple, np.ndarray] = OrderedDict()

    # -- public sampling API ---------------------------------------------------------------

    def acceleration(self, points_m: np.ndarray, t0_s: float, n: int, rate_hz: float, *,
                     record_start_s: float = 0.0) -> np.ndarray:
        """Normal acceleration in m/s^2 at times ``t0_s + k / rate_hz``, ``k < n``.

        Parameters
        ----------
        points_m : ndarray
            ``(P, 2)`` positions ``(x, y)`` in metres on the plate.
        t0_s : float
            Simulated time of the first sample.
        n : int
            Number of samples.
        rate_hz : float
            Sample rate.
        record_start_s : float
            ``frozen`` only: the time that maps to the start of the segment (the start of the
            current record); reads in several chunks of one record must pass the same value.

        Returns
        -------
        ndarray
            ``(n, P)``.
        """
        return self._sample(points_m, t0_s, n, rate_hz, record_start_s, acceleration=True)

    def acceleration_coefficients(self, points_m: np.ndarray) -> np.ndarray:
        """The acceleration's real coefficients at points, ``(P, C)``: what
        :meth:`acceleration_of` needs to sample there (for a caller that keeps them, e.g. a
        moving sensor that passes each point of its path in two consecutive reads)."""
        c = self._coefficients(np.ascontiguousarray(points_m, dtype=float), True)
        return np.concatenate([2 * c.real, -2 * c.imag], axis=1)

    def acceleration_of(self, coefficients: np.ndarray, t0_s: float, n: int, rate_hz: float, *,
                        record_start_s: float = 0.0) -> np.ndarray:
        """:meth:`acceleration` at the points whose :meth:`acceleration_coefficients` are
        given (the same values, bit for bit), ``(n, P)``."""
        self._check_times(t0_s, n, rate_hz, record_start_s)
        return self._sample_with(np.asarray(coefficients), t0_s, n, rate_hz, record_start_s)

    def displacement(self, points_m: np.ndarray, t0_s: float, n: int, rate_hz: float, *,
                     record_start_s: float = 0.0) -> np.ndarray:
        """Normal elastic deflection in metres, like :meth:`acceleration`."""
        return self._sample(points_m, t0_s, n, rate_hz, record_start_s, acceleration=False)

    def psd(self, points_m: np.ndarray, f_hz: np.ndarray, *, acceleration: bool = True,
            rate_hz: float | None = None, aliases: int = 200) -> np.ndarray:
        """One-sided power spectral density of the response at points, ``(F, P)``.

        From the modal transfer functions (frequency domain). With ``rate_hz``, the PSD of the
        process sampled at that rate (aliases folded in, for ``0 <= f <= rate_hz / 2``).
        """
        f = np.asarray(f_hz, dtype=float)
        phi = self.modes.values(points_m)[:, self._active]
        if rate_hz is None:
            return 2.0 * self._two_sided_psd(phi, f, acceleration)
        total = np.zeros((len(f), len(phi)))
        for k in range(-aliases, aliases + 1):
            total += self._two_sided_psd(phi, f + k * rate_hz, acceleration)
        return 2.0 * total

    def variance(self, points_m: np.ndarray, *, acceleration: bool = True) -> np.ndarray:
        """Stationary variance of the response at points, ``(P,)``."""
        c = self._coefficients(points_m, acceleration)
        scale = self._intensity / (4 * np.outer(self._omega_d, self._omega_d))
        cov = scale * (-1.0 / (self._s[:, None] + self._s.conj()[None, :]))
        pcov = -scale * (-1.0 / (self._s[:, None] + self._s[None, :]))
        return 2 * np.real(np.einsum("pi,ij,pj->p", c, pcov, c)) \
            + 2 * np.real(np.einsum("pi,ij,pj->p", c, cov, c.conj()))

    # -- internals -------------------------------------------------------------------------

    def _noise_factor(self, dt: float) -> np.ndarray:
        """Factor ``G`` (K x r complex) with ``nu = G xi``, ``xi`` standard normal.

        The increment ``nu_i = int_0^dt exp(s_i (dt - u)) f_i(u) du / (2 j omega_di)`` has
        ``E[nu nu^H]_ij = S_ij E(s_i + conj s_j) / (4 omega_di omega_dj)`` and
        ``E[nu nu^T]_ij = -S_ij E(s_i + s_j) / (4 omega_di omega_dj)`` with
        ``E(c) = (exp(c dt) - 1) / c``; the factor is taken from the covariance of
        ``(Re nu, Im nu)``. That matrix is numerically of low rank (a scalar drive over a short
        step hardly separates the modes), so only its significant directions are kept.
        """
        k = len(self._s)
        if k == 0 or not np.any(self._intensity):
            return np.zeros((k, 0), dtype=complex)
        s = self._s
        scale = self._intensity / (4 * np.outer(self._omega_d, self._omega_d))
        cov = scale * _expm1_over(s[:, None] + s.conj()[None, :], dt)
        pcov = -scale * _expm1_over(s[:, None] + s[None, :], dt)
        sigma = np.block([[np.real(cov + pcov) / 2, np.imag(pcov - cov) / 2],
                          [np.imag(pcov - cov).T / 2, np.real(cov - pcov) / 2]])
        sigma = 0.5 * (sigma + sigma.T)
        d = np.sqrt(np.clip(np.diag(sigma), 0.0, None))
        inv_d = np.divide(1.0, d, out=np.zeros_like(d), where=d > 0)
        values, vectors = np.linalg.eigh(sigma * np.outer(inv_d, inv_d))
        keep = values > _RANK_TOLERANCE * values.max()
        factor = d[:, None] * vectors[:, keep] * np.sqrt(values[keep])
        return factor[:k] + 1j * factor[k:]

    def _process(self, stream: int) -> _ModalProcess:
        return _ModalProcess(self._s, self._noise, 1.0 / self.base_rate_hz, self._block_len,
                             self.seed, stream)

    def _frozen_segment(self) -> np.ndarray:
        if self._segment is None:
            fs = self.base_rate_hz
            n_record = int(round(self.excitation.record_s * fs))
            n_segment = int(round(self.excitation.segment_s * fs))
            seq = np.random.SeedSequence(self.seed, spawn_key=(_STREAM_FROZEN_OFFSET,))
            offset = int(np.random.default_rng(seq).integers(0, n_record - n_segment + 1))
            process = self._process(_STREAM_FROZEN)
            self._segment = np.concatenate(list(process.pieces(offset, offset + n_segment)),
                                           axis=1)
            self.segment_offset_s = offset / fs
        return self._segment

    def _pieces(self, lo: int, hi: int):
        if self.excitation.time_model == "continuous":
            if self._continuous is None:
                self._continuous = self._process(_STREAM_CONTINUOUS)
            yield from self._continuous.pieces(lo, hi)
            return
        segment = self._frozen_segment()
        n = segment.shape[1]
        start = lo
        while start < hi:
            offset = start % n
            stop = min(hi, start + n - offset)
            yield segment[:, offset:offset + stop - start]
            start = stop

    def _coefficients(self, points_m: np.ndarray, acceleration: bool) -> np.ndarray:
        """``c`` with ``output = 2 Re(c z)`` at each point, ``(P, K)`` complex."""
        phi = self.modes.values(points_m)[:, self._active]
        return phi * self._s**2 if acceleration else phi.astype(complex)

    def _real_coefficients(self, points_m: np.ndarray, acceleration: bool) -> np.ndarray:
        """``[2 Re c, -2 Im c]``, so that ``output = coef @ [Re z; Im z]``, ``(P, 2K)``.

        A sensor reads many windows at one place; the last few point sets are remembered.
        """
        pts = np.ascontiguousarray(points_m, dtype=float)
        key = (pts.shape, pts.tobytes(), acceleration)
        coef = self._coefficient_cache.get(key)
        if coef is None:
            c = self._coefficients(pts, acceleration)
            coef = np.concatenate([2 * c.real, -2 * c.imag], axis=1)
            self._coefficient_cache[key] = coef
            if len(self._coefficient_cache) > 16:
                self._coefficient_cache.popitem(last=False)
        else:
            self._coefficient_cache.move_to_end(key)
        return coef

    @staticmethod
    def _check_times(t0_s: float, n: int, rate_hz: float, record_start_s: float) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz}")
        if not (math.isfinite(t0_s) and math.isfinite(record_start_s)):
            raise ValueError(f"times must be finite, got t0_s={t0_s}, "
                             f"record_start_s={record_start_s}")

    def _sample(self, points_m: np.ndarray, t0_s: float, n: int, rate_hz: float,
                record_start_s: float, acceleration: bool) -> np.ndarray:
        self._check_times(t0_s, n, rate_hz, record_start_s)
        return self._sample_with(self._real_coefficients(points_m, acceleration), t0_s, n, rate_hz,
                                 record_start_s)

    def _sample_with(self, coef: np.ndarray, t0_s: float, n: int, rate_hz: float,
                     record_start_s: float) -> np.ndarray:
        n_points = coef.shape[0]
        if n == 0 or len(self._active) == 0 or self._noise.shape[1] == 0:
            return np.zeros((n, n_points))
        fs = self.base_rate_hz
        u = np.arange(n) * (fs / rate_hz)
        if self.excitation.time_model == "continuous":
            u += t0_s * fs
        else:
            n_segment = self._frozen_segment().shape[1]
            u = np.mod(u + (t0_s - record_start_s) * fs, n_segment)
        nearest = np.rint(u)
        on_grid = bool(np.all(np.abs(u - nearest) < _ON_GRID_TOLERANCE))
        if on_grid:
            base = nearest.astype(np.int64)
            lo, hi = int(base.min()), int(base.max()) + 1
        else:
            base = np.floor(u).astype(np.int64)
            lo, hi = int(base.min()) - 1, int(base.max()) + 3
        # Project the modal coordinates onto the points before interpolating when there are
        # few points (the common case: one sensor), after when there are many.
        project_first = n_points * (hi - lo) <= n * (4 * coef.shape[1] + n_points)
        if project_first:
            series = np.concatenate([coef @ z for z in self._pieces(lo, hi)], axis=1)
        else:
            series = np.concatenate(list(self._pieces(lo, hi)), axis=1)
        if on_grid:
            values = series[:, base - lo]
        else:
            tau = u - base
            idx = base - lo
            tm1, tm2, tp1 = tau - 1, tau - 2, tau + 1
            # Lagrange weights of the nodes -1, 0, 1, 2 (they sum to 1 for every tau).
            values = (series[:, idx - 1] * (-tau * tm1 * tm2 / 6)
                      + series[:, idx] * (tp1 * tm1 * tm2 / 2)
                      + series[:, idx + 1] * (-tp1 * tau * tm2 / 2)
                      + series[:, idx + 2] * (tp1 * tau * tm1 / 6))
        if not project_first:
            values = coef @ values
        return np.ascontiguousarray(values.T)

    def _two_sided_psd(self, phi: np.ndarray, f_hz: np.ndarray,
                       acceleration: bool) -> np.ndarray:
        """Two-sided PSD ``(F, P)`` at points whose (driven) mode values are ``phi``."""
        omega_i = self.modes.omega_rad_s[self._active]
        zeta = self.damping_ratios
        w = 2 * np.pi * np.abs(f_hz)[:, None]
        denominator = omega_i**2 - w**2 + 2j * zeta * omega_i * w
        gain = -(omega_i**2 + 2j * zeta * omega_i * w) if acceleration else 1.0
        h = gain / denominator
        transfer = h[:, None, :] * phi[None, :, :]
        return np.real(np.einsum("fpi,ij,fpj->fp", transfer, self._intensity,
                                 transfer.conj()))
