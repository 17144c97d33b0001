"""Tolerances shared by several layers, named once (issue 16).

:data:`SAME_INSTANT_RTOL` is the tolerance under which two instants are one: save times in the
config, breakpoints of the step schedule, a PI step that lands on a save time. The others that
still compare instants use their own, larger values, each with its reason where it is defined
(``pi.stepping.END_RTOL`` and ``mcs.engine.TIME_RTOL``, 1e-9: a step time found by summing
steps; ``exact``'s 1e-13: its output instants). Making them one would change which instants a
run merges: a numerical decision, not part of this refactor.
"""

#: relative tolerance (times ``max(t, 1)``) under which two instants are the same instant
SAME_INSTANT_RTOL = 1e-12
#: subtracted from a ratio before rounding it up to whole steps or periods, so that a ratio
#: that is an integer up to rounding error gives that integer, not one more
CEIL_SLACK = 1e-9
