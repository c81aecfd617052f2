"""carefulness_ros: online recognition of human carefulness from a robot's camera."""

from __future__ import annotations

import os

# OpenCV reads this limit the first time it decodes an image; a crafted PNG/JPEG header claiming
# gigapixels must be refused, not allocated. 8192 x 8192 is far above any camera this pipeline sees.
os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(8192 * 8192))

__version__ = "0.1.0"
