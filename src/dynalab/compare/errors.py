"""The error of every comparison."""


class CompareError(ValueError):
    """Octave is missing or failed, or a results file is malformed or does not match."""
