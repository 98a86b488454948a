"""Names used before the view was split (analytics.view.session and its modules).

Callers switch to the new homes at merge; then this module goes.
"""

from analytics.view.annotations import annotation as _annotation  # noqa: F401
from analytics.view.session import APP_ID, ViewSummary, log_parts, log_session  # noqa: F401
