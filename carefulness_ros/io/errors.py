"""Errors raised by carefulness_ros.io; each message says what was wrong and what to do."""

from __future__ import annotations


class IoError(Exception):
    """Base of the io errors."""


class ImageError(IoError, ValueError):
    """An image message cannot be converted (bad encoding, size or data length)."""


class BagError(IoError):
    """A bag cannot be opened or read."""


class AnnotationError(IoError, ValueError):
    """An annotation file is malformed."""


class VideoError(IoError):
    """A video cannot be read."""
