"""The renderer a session plan asks for: the iCub eye's 3D scene, or the independent flat 2D scene."""

from __future__ import annotations

from carefulness_ros.synth.flat import FlatSessionRenderer
from carefulness_ros.synth.session import SessionPlan, SessionRenderer


def session_renderer(plan: SessionPlan) -> SessionRenderer | FlatSessionRenderer:
    """A renderer for `plan` (its variation's `renderer` knob); both draw frames(fps) and pose_at(t)."""
    v = plan.variation
    if v.renderer == "flat":
        # the flat scene's own defaults (noise 3, JPEG 75) unless the variation sets them
        return FlatSessionRenderer(plan, jpeg_quality=v.jpeg_quality or 75,
                                   noise_sigma=3.0 if v.noise_sigma is None else v.noise_sigma,
                                   elbow_swing=0.3 + 0.3 * v.elbow_counter)
    return SessionRenderer(plan)
