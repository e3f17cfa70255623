"""The installed package's version (kept apart from ``echinus/__init__`` so every layer can import it)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("echinus")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"
