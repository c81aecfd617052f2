"""The front end's configuration: presets, the model card's record (older cards included) and differences."""

from __future__ import annotations

import dataclasses

import pytest

from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.front_end import (
    PRESETS,
    FrontEndConfig,
    differences,
    differences_line,
    from_record,
    from_sections,
    node_parameters,
    preset,
    to_record,
)

EVERY_BLOB = dataclasses.replace(
    FrontEndConfig(), region=dataclasses.replace(FrontEndConfig().region, follow_radius=0.0),
    segmentation=dataclasses.replace(FrontEndConfig().segmentation, follow_fallback=False))


def old_card(pipeline: dict, name: str = "default") -> dict:
    """A card's features as releases before the one-field record wrote them."""
    return {"front_end": name, "flow_method": pipeline["flow"]["method"], "pipeline": pipeline}


def test_presets_are_the_default_and_the_paper_rule() -> None:
    assert PRESETS == ("default", "paper")
    assert preset("default") == FrontEndConfig()
    assert preset("paper", "dis").flow.method == "dis" and preset("paper").region.region_speed == "signed"
    with pytest.raises(ConfigError, match="unknown front end 'every-blob'; use one of default, paper"):
        preset("every-blob")


def test_the_record_round_trips_and_old_cards_read_the_same() -> None:
    for config in (FrontEndConfig(), preset("paper", "dis")):
        assert from_record({"front_end": to_record(config)}) == config
    today = to_record(FrontEndConfig())
    assert from_record(old_card(today)) == FrontEndConfig()
    assert from_record({}) == preset("paper")  # cards before the change gate recorded nothing


def test_fields_of_retired_options_in_an_old_card_are_ignored() -> None:
    today = to_record(FrontEndConfig())
    today["flow"]["brightness_model"] = "tone"
    today["region"]["follow_window"] = 0.0
    today["segmentation"] |= {"valley_depth": 0.0, "valley_samples": 7, "valley_rise": 1.25}
    assert from_record(old_card(today)) == FrontEndConfig()
    every_blob = to_record(EVERY_BLOB)
    assert from_record(old_card(every_blob, "every-blob")) == EVERY_BLOB


def test_the_card_dict_round_trips_and_tolerates_other_versions() -> None:
    paper = preset("paper", "dis")
    assert from_sections(to_record(paper), FrontEndConfig()) == paper
    data = to_record(paper)
    data["region"]["a_field_since_removed"] = 1.0
    del data["flow"]["change_gate"]  # a field the card's version did not have keeps the base's value
    assert from_sections(data, paper) == paper
    data["region"]["magnitude_threshold"] = -5.0
    with pytest.raises(ConfigError, match=r"region\.magnitude_threshold"):
        from_sections(data, paper)


def test_a_card_written_before_the_reversal_test_reads_as_trained_without_it() -> None:
    """region.reversal_test is on by default since the models were retrained with it; a card that lacks the field
    was trained on features without it, and running it today must show as a difference."""
    today = to_record(FrontEndConfig())
    assert FrontEndConfig().region.reversal_test and not preset("paper").region.reversal_test
    assert from_record(old_card(today)).region.reversal_test
    del today["region"]["reversal_test"]
    old = from_record(old_card(today))
    assert not old.region.reversal_test
    assert differences(old, FrontEndConfig()) == [("region.reversal_test", False, True)]


def test_a_card_written_before_the_follow_span_reads_as_trained_without_it() -> None:
    """segmentation.follow_span_s came with the models retrained on it: a card without it was trained on the
    followed spans as they were, which is a difference today; without following it changes nothing."""
    today = to_record(FrontEndConfig())
    del today["segmentation"]["follow_span_s"]
    old = from_record(old_card(today))
    assert old.segmentation.follow_span_s == 0.0 and FrontEndConfig().segmentation.follow_span_s > 0
    assert differences(old, FrontEndConfig()) == [("segmentation.follow_span_s", 0.0, 1.0)]
    # neither follows the hand: the two series are the same, so the fallback and the span are no difference
    every_blob = EVERY_BLOB
    no_span = dataclasses.replace(every_blob, segmentation=dataclasses.replace(
        every_blob.segmentation, follow_span_s=0.0, follow_fallback=True))
    assert differences(no_span, every_blob) == []
    # one of the two follows: every one of them counts
    assert [d[0] for d in differences(old, every_blob)] == ["region.follow_radius", "segmentation.follow_fallback",
                                                            "segmentation.follow_span_s"]




def test_the_warning_line_names_each_difference_and_the_nodes_get_exactly_those() -> None:
    paper = preset("paper")
    line = differences_line(paper, FrontEndConfig())
    assert line.startswith("flow.brightness_compensation false (model) vs true (this run), flow.change_gate 0.0 vs")
    assert differences_line(paper, paper) == ""
    params = node_parameters(paper)
    assert set(params) == {"carefulness_optical_flow", "carefulness_velocity", "carefulness_segmentation"}
    assert ("region.region_speed", "signed") in params["carefulness_velocity"]
    rebuilt = FrontEndConfig()
    for values in params.values():
        for name, text in values:
            section, field = name.split(".", 1)
            current = getattr(rebuilt, section)
            kind = type(getattr(current, field))
            value = (text == "true") if kind is bool else kind(text)
            rebuilt = dataclasses.replace(rebuilt, **{section: dataclasses.replace(current, **{field: value})})
    assert rebuilt == paper and differences(rebuilt, paper) == []
