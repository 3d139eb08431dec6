"""``cosurgeon report``: figures, a statistics table, a self-contained HTML page and a JSON of every number shown.

Analysed are the test-phase trials of a study database, with the metric definitions of
:mod:`cosurgeon.study.metrics`:

- **success rate**: the fraction of a participant's test trials under a mode that succeeded, a success being a
  placed block without any failure event. For the simulation protocol's blocks this is ``3 / (failures + 3)``.
- **completion time**: over placed trials only. A timeout is censored, never averaged in: the report gives the number
  of timeouts per mode and a Kaplan-Meier median with its 95 % CI (trials pooled over participants).
- **human input**: hand path (master side), human contribution (tool side, under the active law) and the schema-1
  human input, each with the unit-free ratio to FC per participant.
- **obstacle interactions** per mode, over the physical-obstacle trials.

Each participant's trials under one mode are averaged per dependent variable by :func:`cosurgeon.study.stats.analyze`,
which records that in its notes; a participant without a placed trial under some mode drops out of the completion-time
test (listwise, noted).

Figures (PNG and SVG), in the style of the paper's Fig. 3 and Fig. 6. Every panel shows each participant's value as a
point, and the mean with its bootstrap 95 % CI (:func:`cosurgeon.study.stats.bootstrap_mean_ci`), which stays within
the data's range, so rates stay in [0, 1] and times above 0:

- ``modes``: completion time (placed trials; timeouts counted under each mode), success rate, hand path, human
  contribution, human input and clutch time by mode;
- ``conditions``: completion time and success rate by condition (co, cw, fo, fw) and mode;
- ``completion``: the Kaplan-Meier curves of completion time per mode (fraction of trials not yet completed), with
  the censored trials marked;
- ``ratios`` (when the study has FC and another mode): each participant's hand path, human contribution and human
  input relative to their own FC value;
- ``questionnaire`` and ``preferences`` (only when people answered the paper's questionnaire; simulated participants
  answer none): the Fig. 3(c) / Fig. 6(d) analogue, the four custom-TLX ratings by mode, and the preferred mode as an
  operator and as a potential patient.
"""

from __future__ import annotations

from cosurgeon.study.report.build import write_report
from cosurgeon.study.report.definitions import BLOCK_DV, DVS

__all__ = ["BLOCK_DV", "DVS", "write_report"]
