"""Hypothesis profiles: the full example counts for ``make test``, a fraction of them for ``make test-fast``.

``make test-fast`` runs pytest with ``--hypothesis-profile=fast``. A test that asks for its own number of
examples passes it through :func:`examples`, which gives that number under every other profile and a tenth of
it (at least :data:`FAST_MIN_EXAMPLES`) under the fast one; tests that leave the count to Hypothesis get the
fast profile's ``max_examples``. ``make test`` keeps every count as written.
"""

from __future__ import annotations

from hypothesis import settings

#: the profile ``make test-fast`` loads
FAST_PROFILE = "fast"
#: the share of a test's examples the fast profile runs
FAST_SHARE = 10
#: the fewest examples a property test runs under the fast profile
FAST_MIN_EXAMPLES = 5

settings.register_profile(FAST_PROFILE, max_examples=10)


def examples(count: int) -> int:
    """``count``, or ``count // FAST_SHARE`` (at least :data:`FAST_MIN_EXAMPLES`, at most ``count``) under
    the fast profile."""
    if settings.get_current_profile_name() != FAST_PROFILE:
        return count
    return min(count, max(FAST_MIN_EXAMPLES, count // FAST_SHARE))
