"""`silent`: an informant that never speaks (a bystander who will not or cannot talk)."""

from informants.base import Informant
from informants.registry import register


@register("silent")
class Silent(Informant):
    """Never says anything; `said` stays empty."""

    speaks_only_when_asked = True
