"""The evaluation views (split into modules next)."""
from .loop import *  # noqa: F401,F403
from .loop import MAX_RESPONSE_SAMPLES, __all__  # noqa: F401
