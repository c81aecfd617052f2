"""Early recognition across a valley cut: each side is its own series, ended by its own final segment."""

from __future__ import annotations

import numpy as np

from carefulness_ros.core.early import Cancellation, FinalSegment, Prefix, early_events, early_labels
from carefulness_ros.core.segmentation import SegmentationConfig

NS = 1_000_000_000
T0 = 40 * NS + 123_456
VALLEY = SegmentationConfig(valley_depth=0.45, valley_samples=7, valley_rise=1.25)


def test_a_valley_cut_ends_one_series_with_its_final_and_starts_the_next_at_the_valley() -> None:
    # the arm at 60 px/s twice, a passer-by at 10-12 px/s between them: V never falls below tau
    speeds = np.array([0.1] * 5 + [60.0] * 20 + [12.0] * 4 + [10.0] + [12.0] * 6 + [60.0] * 20 + [0.1] * 5,
                      np.float32)
    stamps = np.array([T0 + round(i * NS / 15) for i in range(len(speeds))], np.int64)
    events = early_events(stamps, speeds, VALLEY)
    finals = [e.segment for e in events if isinstance(e, FinalSegment)]
    assert [(s.start_ns, s.end_ns) for s in finals] == [(int(stamps[4]), int(stamps[29])),
                                                        (int(stamps[29]), int(stamps[56]))]
    assert not [e for e in events[1:] if isinstance(e, Cancellation)]  # nothing was aborted
    for final in finals:
        prefixes = [e for e in events if isinstance(e, Prefix) and e.start_ns == final.start_ns]
        assert prefixes and all(p.stamp_ns < final.ended_by_ns for p in prefixes)
    assert {e.start_ns for e in events if isinstance(e, Prefix)} == {s.start_ns for s in finals}
    labels = early_labels(events, lambda prefix: ("C", 0.7))
    assert labels and not [lab for lab in labels if lab.cancelled]
