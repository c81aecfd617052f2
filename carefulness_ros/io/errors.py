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


class ImporterError(IoError):
    """A recording cannot be imported (missing or malformed input, an output that is already there)."""


class YarpDumpError(ImporterError, ValueError):
    """A yarpdatadumper folder is missing its log, or a log line is malformed."""


class VideoError(ImporterError):
    """A video cannot be read."""


class WorkbookError(ImporterError, ValueError):
    """The dataset's trial workbook cannot be read (missing sheet, column or value)."""
