"""A ROS 2 parameter file read into the front end's PipelineConfig (tests/ros/test_params_file_nodes.py checks
the same files against the nodes themselves)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from carefulness_ros.core.pipeline import PipelineConfig, front_end
from carefulness_ros.io.params_file import (
    STAGES,
    ParamsFileError,
    card_front_end,
    config_from_dict,
    config_to_dict,
    differences,
    read_pipeline_config,
)


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def test_a_file_overrides_the_base_front_end(tmp_path: Path) -> None:
    path = _file(tmp_path, """
/**:
  ros__parameters:
    segmentation.tau: 7.5
velocity:
  ros__parameters:
    region: {magnitude_threshold: 25.0}
optical_flow:
  ros__parameters: {flow.method: dis, image_transport: compressed}
classifier:
  ros__parameters: {model: models/elsewhere}
""")
    config = read_pipeline_config(path, base=front_end("paper"))
    assert differences(front_end("paper"), config) == [("flow.method", "farneback", "dis"),
                                                       ("region.magnitude_threshold", 20.0, 25.0),
                                                       ("segmentation.tau", 5.25, 7.5)]
    assert read_pipeline_config(path).region.release_threshold == PipelineConfig().region.release_threshold


def test_every_field_of_every_stage_is_a_parameter(tmp_path: Path) -> None:
    """Generic over the dataclasses: a file setting every field to its default changes nothing."""
    lines = []
    for node, stages in STAGES.items():
        lines += [f"{node}:", "  ros__parameters:"]
        for prefix, config_type in stages:
            defaults = config_type()
            for f in dataclasses.fields(defaults):
                value = getattr(defaults, f.name)
                text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
                lines.append(f"    {prefix}.{f.name}: {text}")
    assert read_pipeline_config(_file(tmp_path, "\n".join(lines) + "\n")) == PipelineConfig()


@pytest.mark.parametrize(("text", "says"), [
    ("velocity:\n  ros__parameters:\n    region.magnitude_treshold: 9.0\n",
     "region.magnitude_treshold is not a parameter of velocity; did you mean region.magnitude_threshold?"),
    ("/**:\n  ros__parameters:\n    flow.speed: 9.0\n", "flow.speed is not a parameter of any node of the graph"),
    ("velocty:\n  ros__parameters:\n    region.magnitude_threshold: 9.0\n", "'velocty' names no node of the graph"),
    ("velocity:\n  ros__parameters:\n    region.magnitude_threshold: 9\n",
     "velocity's region.magnitude_threshold must be a floating-point number, not 9 (write 9.0"),
    ("velocity:\n  ros__parameters:\n    region.min_component_area: big\n",
     "velocity's region.min_component_area must be an integer, not 'big'"),
    ("optical_flow:\n  ros__parameters:\n    flow.brightness_compensation: 1\n",
     "flow.brightness_compensation must be a boolean"),
    ("velocity:\n  ros__parameters:\n    region.magnitude_threshold: -1.0\n",
     "region.magnitude_threshold=-1.0 is below its minimum"),
    ("optical_flow:\n  ros__parameters:\n    flow.method: lucas\n", "flow.method='lucas' is not one of farneback, dis"),
    ("velocity:\n  ros__parameters:\n    region.release_threshold: 9.0\n",
     "region.release_threshold=9.0 must not exceed magnitude_threshold=6.0"),
    ("velocity:\n  ros__parameters: [1, 2]\n", "ros__parameters must be a mapping"),
    ("velocity:\n  ros__parameters:\n    region.magnitude_threshold: [1.0\n", "not valid YAML at line"),
    ("", "holds no node entries"),
    ("ros__parameters: {segmentation.tau: 6.0}\n", "must sit under a node name"),
])
def test_a_bad_file_is_one_sentence_naming_the_file_and_the_parameter(tmp_path: Path, text: str, says: str) -> None:
    path = _file(tmp_path, text)
    with pytest.raises(ParamsFileError) as err:
        read_pipeline_config(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and says in message and "\n" not in message


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ParamsFileError, match=r"nope\.yaml: no such parameter file"):
        read_pipeline_config(tmp_path / "nope.yaml")


def test_an_entry_for_another_namespace_is_left_to_that_graph(tmp_path: Path) -> None:
    path = _file(tmp_path, "/robot2/velocity:\n  ros__parameters:\n    region.magnitude_threshold: 9.0\n")
    assert read_pipeline_config(path, namespace="/robot1") == PipelineConfig()
    assert read_pipeline_config(path, namespace="/robot2").region.magnitude_threshold == 9.0
    assert read_pipeline_config(path).region.magnitude_threshold == 9.0  # offline: any namespace


def test_the_card_dict_round_trips_and_tolerates_other_versions() -> None:
    paper = front_end("paper", "dis")
    assert config_from_dict(config_to_dict(paper), PipelineConfig()) == paper
    data = config_to_dict(paper)
    data["region"]["a_field_since_removed"] = 1.0
    del data["flow"]["change_gate"]  # a field the card's version did not have keeps the base's value
    assert config_from_dict(data, paper) == paper
    data["region"]["magnitude_threshold"] = -5.0
    with pytest.raises(ValueError, match=r"region\.magnitude_threshold"):
        config_from_dict(data, paper)


def test_a_card_written_before_the_tone_curve_reads_as_trained_with_one_global_gain() -> None:
    """Cards of earlier releases have no flow.brightness_model: their features were compensated by one gain, so
    running them with today's default (the tone curve) must show as a difference, not pass as the same."""
    today = config_to_dict(PipelineConfig())
    assert card_front_end({"front_end": "default", "pipeline": today}).flow.brightness_model == "tone"
    del today["flow"]["brightness_model"]
    old = card_front_end({"front_end": "default", "pipeline": today})
    assert old.flow.brightness_model == "gain"
    assert ("flow.brightness_model", "gain", "tone") in differences(old, PipelineConfig())


def test_a_card_written_before_the_reversal_test_reads_as_trained_without_it() -> None:
    """region.reversal_test is on by default since the models were retrained with it; a card that lacks the field
    was trained on features without it, and running it today must show as a difference."""
    today = config_to_dict(PipelineConfig())
    assert PipelineConfig().region.reversal_test and not front_end("paper").region.reversal_test
    assert card_front_end({"front_end": "default", "pipeline": today}).region.reversal_test
    del today["region"]["reversal_test"]
    old = card_front_end({"front_end": "default", "pipeline": today})
    assert not old.region.reversal_test
    assert differences(old, PipelineConfig()) == [("region.reversal_test", False, True)]


def test_a_card_written_before_the_follow_span_reads_as_trained_without_it() -> None:
    """segmentation.follow_span_s came with the models retrained on it: a card without it was trained on the
    followed spans as they were, which is a difference today; without following it changes nothing."""
    today = config_to_dict(PipelineConfig())
    del today["segmentation"]["follow_span_s"]
    old = card_front_end({"front_end": "default", "pipeline": today})
    assert old.segmentation.follow_span_s == 0.0 and PipelineConfig().segmentation.follow_span_s > 0
    assert differences(old, PipelineConfig()) == [("segmentation.follow_span_s", 0.0, 1.0)]
    # neither follows the hand: the two series are the same, so the fallback and the span are no difference
    every_blob = front_end("every-blob")
    no_span = dataclasses.replace(every_blob, segmentation=dataclasses.replace(
        every_blob.segmentation, follow_span_s=0.0, follow_fallback=True))
    assert differences(no_span, every_blob) == []
    # one of the two follows: every one of them counts
    assert [d[0] for d in differences(old, every_blob)] == ["region.follow_radius", "segmentation.follow_fallback",
                                                            "segmentation.follow_span_s"]


def test_a_card_written_before_the_window_reads_as_trained_without_it() -> None:
    """region.follow_window is off by default: a card without it (every card before it) reads as trained with it
    off, the same as today; a model trained with the window differs from the default, and without following the
    window changes nothing."""
    today = config_to_dict(PipelineConfig())
    del today["region"]["follow_window"]
    old = card_front_end({"front_end": "default", "pipeline": today})
    assert old.region.follow_window == 0.0 and differences(old, PipelineConfig()) == []
    windowed = dataclasses.replace(PipelineConfig(), region=dataclasses.replace(PipelineConfig().region,
                                                                                 follow_window=60.0))
    assert differences(windowed, PipelineConfig()) == [("region.follow_window", 60.0, 0.0)]
    every_blob = front_end("every-blob")
    assert differences(every_blob, dataclasses.replace(every_blob, region=dataclasses.replace(
        every_blob.region, follow_window=60.0))) == []
