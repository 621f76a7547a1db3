"""Random and gridded variants for :func:`dynalab.sweep`: distributions, grids, draws.

``dist.normal(mean, std)``, ``dist.uniform(low, high)`` and ``dist.lognormal(mu, sigma)``
are frozen descriptions of a random value; :meth:`Distribution.sample` draws the values of
variants ``[start, stop)`` of a stream named like ``"params.m1"``, ``"x0[1]"`` or
``"u[0]"``. Variant ``i`` takes element ``i % BLOCK`` of block ``i // BLOCK`` of the stream
``Generator(PCG64(SeedSequence(seed, spawn_key=(crc32(name), i // BLOCK))))``, so that

* any slice of variants draws exactly the values the whole run draws for them (chunks and
  workers do not change a number);
* adding a random variable does not change the others' draws (each name has its streams).

``grid(**axes)`` is the Cartesian product of 1-D axes as arrays, first name slowest.
"""

from __future__ import annotations

import math
import numbers
import types
import zlib
from dataclasses import dataclass

import numpy as np

from ..i18n import _

__all__ = ["Distribution", "Normal", "Uniform", "LogNormal", "dist", "grid", "BLOCK",
           "check_seed", "check_n", "fresh_seed", "split_random", "draw_all", "draw_variants",
           "place_draws"]

#: Variants per block of a stream (the draws do not depend on any other chunking).
BLOCK = 1024


def _real(value, argname: str, where: str) -> float:
    """``value`` as a finite float, or one line naming ``where``'s argument ``argname``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(_("{where}: {arg} must be a real number, got {got!r}")
                        .format(where=where, arg=argname, got=value))
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(_("{where}: {arg} must be finite, got {got!r}")
                         .format(where=where, arg=argname, got=value))
    return value


def check_seed(seed, argname: str = "seed") -> int:
    """``seed`` as a Python int >= 0 (what ``np.random.SeedSequence`` takes), or raise."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(_("{arg} must be an integer >= 0 or None, got {got!r}")
                        .format(arg=argname, got=seed))
    if seed < 0:
        raise ValueError(_("{arg} must be an integer >= 0 or None, got {got!r}")
                         .format(arg=argname, got=seed))
    return int(seed)


def fresh_seed() -> int:
    """A new seed from the operating system's entropy (record it to repeat the run)."""
    return int(np.random.SeedSequence().entropy)


class Distribution:
    """A random value of a sweep, drawn per variant (see the module's notes)."""

    def standard(self, gen: np.random.Generator, size: int) -> np.ndarray:
        """``size`` draws from ``gen`` (a subclass's formula)."""
        raise NotImplementedError  # i18n: not translated (a subclass's duty)

    def sample(self, seed, name: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """The values of variants ``[start, stop)`` of the stream ``name`` under ``seed``.

        Parameters
        ----------
        seed : int
            The sweep's seed (>= 0).
        name : str
            The stream: ``"params.NAME"``, ``"x0[k]"`` or ``"u[k]"`` in a sweep.
        start, stop : int
            The variants (``stop`` default: ``start + 1``); ``0 <= start <= stop``.

        Returns
        -------
        ndarray, shape (stop - start,)
            Equal to ``sample(seed, name, 0, N)[start:stop]`` for any ``N >= stop``.
        """
        seed = check_seed(seed)
        if not isinstance(name, str):
            raise TypeError(_("name must be a string, got {got!r}").format(got=name))
        stop = start + 1 if stop is None else stop
        for argname, value in (("start", start), ("stop", stop)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(_("{arg} must be an integer >= 0, got {got!r}")
                                 .format(arg=argname, got=value))
        if stop < start:
            raise ValueError(_("stop must be >= start, got start={start}, stop={stop}")
                             .format(start=start, stop=stop))
        key = zlib.crc32(name.encode())
        out = np.empty(int(stop - start))
        for block in range(int(start) // BLOCK, (int(stop) + BLOCK - 1) // BLOCK):
            lo, hi = max(start, block * BLOCK), min(stop, (block + 1) * BLOCK)
            gen = np.random.Generator(np.random.PCG64(
                np.random.SeedSequence(seed, spawn_key=(key, block))))
            values = self.standard(gen, BLOCK)
            out[lo - start:hi - start] = values[lo - block * BLOCK:hi - block * BLOCK]
        return out


@dataclass(frozen=True, repr=False)
class Normal(Distribution):
    """The normal (Gaussian) distribution, ``dist.normal(mean, std)``.

    Parameters
    ----------
    mean : float
        The mean, in the unit of the value it describes.
    std : float
        The standard deviation (>= 0), in the same unit; 0 gives ``mean`` in every variant.

    Notes
    -----
    Each value is ``mean + std * z`` with ``z`` a standard normal draw: 68 % of the values
    fall within one ``std`` of ``mean``, 95 % within 1.96 ``std``. A normal value is not
    bounded: for a mass, choose ``std`` small beside ``mean`` (a negative draw fails the
    sweep, naming the variant).
    """

    mean: float
    std: float

    def __post_init__(self):
        object.__setattr__(self, "mean", _real(self.mean, "mean", "dist.normal"))
        object.__setattr__(self, "std", _real(self.std, "std", "dist.normal"))
        if self.std < 0:
            raise ValueError(_("dist.normal: std must be >= 0, got {got!r}")
                             .format(got=self.std))

    def standard(self, gen, size):
        return self.mean + self.std * gen.standard_normal(size)

    def __repr__(self):
        return f"dist.normal(mean={self.mean!r}, std={self.std!r})"


@dataclass(frozen=True, repr=False)
class Uniform(Distribution):
    """The uniform distribution on ``[low, high)``, ``dist.uniform(low, high)``.

    Parameters
    ----------
    low, high : float
        The ends of the interval, ``low < high``, in the unit of the value it describes.

    Notes
    -----
    Every value in the interval is equally likely: the mean is ``(low + high) / 2``, the
    standard deviation ``(high - low) / sqrt(12)``.
    """

    low: float
    high: float

    def __post_init__(self):
        object.__setattr__(self, "low", _real(self.low, "low", "dist.uniform"))
        object.__setattr__(self, "high", _real(self.high, "high", "dist.uniform"))
        if not self.high > self.low:
            raise ValueError(_("dist.uniform: high must be greater than low, got low={low!r}, "
                               "high={high!r}").format(low=self.low, high=self.high))

    def standard(self, gen, size):
        return self.low + (self.high - self.low) * gen.random(size)

    def __repr__(self):
        return f"dist.uniform(low={self.low!r}, high={self.high!r})"


@dataclass(frozen=True, repr=False)
class LogNormal(Distribution):
    """The log-normal distribution, ``dist.lognormal(mu, sigma)``: ``exp`` of a normal value.

    Parameters
    ----------
    mu : float
        The mean of the value's natural logarithm (``exp(mu)`` is the median, in the unit
        of the value).
    sigma : float
        The standard deviation (>= 0) of the value's natural logarithm (dimensionless).

    Notes
    -----
    Each value is ``exp(mu + sigma * z)`` with ``z`` a standard normal draw: always
    positive (a mass, a length, a friction coefficient). The mean is
    ``exp(mu + sigma**2 / 2)``; ``sigma`` near 0.1 is a spread of about 10 %.
    """

    mu: float
    sigma: float

    def __post_init__(self):
        object.__setattr__(self, "mu", _real(self.mu, "mu", "dist.lognormal"))
        object.__setattr__(self, "sigma", _real(self.sigma, "sigma", "dist.lognormal"))
        if self.sigma < 0:
            raise ValueError(_("dist.lognormal: sigma must be >= 0, got {got!r}")
                             .format(got=self.sigma))

    def standard(self, gen, size):
        return np.exp(self.mu + self.sigma * gen.standard_normal(size))

    def __repr__(self):
        return f"dist.lognormal(mu={self.mu!r}, sigma={self.sigma!r})"


def normal(mean, std) -> Normal:
    """A normal value: ``mean`` and standard deviation ``std`` (see :class:`Normal`)."""
    return Normal(mean, std)


def uniform(low, high) -> Uniform:
    """A uniform value on ``[low, high)`` (see :class:`Uniform`)."""
    return Uniform(low, high)


def lognormal(mu, sigma) -> LogNormal:
    """A log-normal value: ``exp(mu + sigma * z)`` (see :class:`LogNormal`)."""
    return LogNormal(mu, sigma)


#: ``dynalab.dist``: the distributions a sweep takes.
dist = types.SimpleNamespace(normal=normal, uniform=uniform, lognormal=lognormal,
                             Distribution=Distribution)


def grid(**axes) -> dict:
    """The Cartesian product of ``axes``, as one 1-D array per name.

    Parameters
    ----------
    **axes : 1-D sequences of finite numbers
        ``name=values``; at least one axis, each with at least one value.

    Returns
    -------
    dict
        name -> float ndarray of length ``prod(len(values))``, flattened in C order: the
        first name varies slowest (``np.meshgrid(*axes, indexing="ij")`` flattened). It
        is what ``sweep(params=...)`` takes.

    Examples
    --------
    >>> from dynalab import grid
    >>> g = grid(m1=[10, 20], b1=[0.4, 0.5, 0.6])
    >>> g["m1"].tolist(), g["b1"].tolist()
    ([10.0, 10.0, 10.0, 20.0, 20.0, 20.0], [0.4, 0.5, 0.6, 0.4, 0.5, 0.6])
    """
    if not axes:
        raise ValueError(_("grid needs at least one axis, as grid(m1=[...], b1=[...])"))
    arrays = []
    for name, values in axes.items():
        if isinstance(values, (str, bytes)) or np.ndim(values) != 1:
            raise ValueError(_("grid: {name} must be a 1-D sequence of numbers, got {got!r}")
                             .format(name=name, got=values))
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(_("grid: {name} must be a 1-D sequence of numbers, got {got!r}")
                            .format(name=name, got=values)) from None
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            raise ValueError(_("grid: {name} must have at least one value, all finite, "
                               "got {got!r}").format(name=name, got=values))
        arrays.append(arr)
    mesh = np.meshgrid(*arrays, indexing="ij")
    return {name: m.ravel() for name, m in zip(axes, mesh)}


def _entries(value):
    """``value`` with its Distribution entries replaced by 0.0, and {k: Distribution}."""
    if isinstance(value, Distribution):  # one state or one input: a scalar
        return [0.0], {0: value}
    if callable(value) or isinstance(value, (str, bytes, np.ndarray)) \
            or not isinstance(value, (list, tuple)):
        return value, {}
    found = {k: v for k, v in enumerate(value) if isinstance(v, Distribution)}
    if not found:
        return value, {}
    return [0.0 if k in found else v for k, v in enumerate(value)], found


def split_random(x0, u, params):
    """The sweep's arguments without their distributions, and the distributions.

    Returns ``x0, u, params, randoms``: ``randoms`` a list of ``(stream, where, key,
    distribution)`` with ``where`` one of ``"x0"``, ``"u"``, ``"params"`` and ``key`` the
    column or the parameter's name; each Distribution entry of ``x0`` or ``u`` is
    replaced by 0.0 (filled later), each random parameter is left out of ``params``.
    """
    randoms = []
    x0, found = _entries(x0)
    randoms += [(f"x0[{k}]", "x0", k, d) for k, d in found.items()]
    u, found = _entries(u)
    randoms += [(f"u[{k}]", "u", k, d) for k, d in found.items()]
    if params:
        plain = {}
        for name, value in params.items():
            if isinstance(value, Distribution):
                randoms.append((f"params.{name}", "params", name, value))
            else:
                plain[name] = value
        params = plain
    return x0, u, params, randoms


def draw_all(randoms, seed: int, start: int, stop: int) -> dict:
    """Stream name -> the values of variants ``[start, stop)`` for each of ``randoms``."""
    return {stream: d.sample(seed, stream, start, stop) for stream, _where, _key, d in randoms}


def check_n(n) -> int:
    """``sweep(n=)`` as an int >= 1, or one line naming n."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(_("n must be an integer >= 1 (the number of variants), got {got!r}")
                         .format(got=n))
    return int(n)


def draw_variants(parameters, randoms, seed: int, X0, U, P) -> dict:
    """Fill X0, U and P with the draws of ``randoms`` (in place); the drawn values.

    ``parameters``: the model's :class:`Parameter` list; a drawn value outside a
    parameter's domain raises one line naming the variant (the chunked outputs mark that
    variant failed instead: `place_draws`, `dynalab.ensembles.chunks`)."""
    samples = draw_all(randoms, seed, 0, len(X0))
    problems = place_draws(parameters, randoms, samples, X0, U, P)
    if problems:
        raise ValueError(problems[min(problems)])
    return samples


def place_draws(parameters, randoms, samples, X0, U, P, start: int = 0) -> dict:
    """Write the drawn ``samples`` of variants ``start, start + 1, ...`` into X0, U and P.

    Returns
    -------
    dict
        Row (0-based in X0) -> the one-line message of its first sampled parameter value
        outside the parameter's domain; empty when every value is valid.
    """
    params = {p.name: p for p in parameters}
    problems: dict[int, str] = {}
    for stream, where, key, _dist in randoms:
        values = samples[stream]
        if where == "x0":
            X0[:, key] = values
        elif where == "u":
            U[:, key] = values
        else:
            for j in np.flatnonzero(~params[key].valid(values)).tolist():
                _value, problem = params[key].check(float(values[j]))
                if problem and j not in problems:
                    problems[j] = _("variant {i}: the sampled value of params[{name!r}] is "
                                    "outside its domain: {problem}").format(
                                        i=start + j, name=key, problem=problem)
            P[key] = values.copy()  # res.samples stays what was drawn
    return problems
