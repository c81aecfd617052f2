"""Where the shipped models are, by the optical-flow method their features were computed with (no torch)."""

from __future__ import annotations

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
SHIPPED_MODELS = {"farneback": MODELS_DIR / "carefulness_bilstm", "dis": MODELS_DIR / "carefulness_bilstm_dis"}
DEFAULT_MODEL = SHIPPED_MODELS["farneback"]


def model_for(flow_method: str | None, model: Path | None) -> Path:
    """The model to use: the one given, else the shipped model trained on `flow_method` features."""
    return model if model is not None else SHIPPED_MODELS.get(flow_method or "farneback", DEFAULT_MODEL)
