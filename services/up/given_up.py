"""Which services ``zencomp up`` gave up on, said on the bus for ``zencomp doctor``.

A service past its restart limit that the robot can do without is left down while
everything else runs on; ``zencomp up`` then holds the liveliness token
``zencomp/given-up/<robot>/<service>`` until it stops, so any client can see it.
"""

from __future__ import annotations

from pathlib import Path

import zenoh

from shared.bus import ZenohOptions
from shared.keys import given_up_key


class GivenUp:
    """The services given up on, and the tokens that announce them (one session, lazily)."""

    def __init__(self, endpoint: str, robot: str, login: Path | None = None) -> None:
        self.endpoint, self.robot, self.login = endpoint, robot, login
        self.why: dict[str, str] = {}  # service -> why it was given up
        self._session: zenoh.Session | None = None
        self._tokens: list[zenoh.LivelinessToken] = []

    def announce(self, service: str, why: str) -> str | None:
        """Hold the service's token; what went wrong if the bus could not be told."""
        self.why[service] = why
        try:
            if self._session is None:
                options = ZenohOptions(mode="client", connect=(self.endpoint,),
                                       config_file=self.login)
                self._session = zenoh.open(options.to_config())
            self._tokens.append(self._session.liveliness().declare_token(
                given_up_key(self.robot, service)))
        except zenoh.ZError as exc:  # no router to tell: the log line still says it
            return str(exc)
        return None

    def close(self) -> None:
        for token in self._tokens:
            token.undeclare()
        if self._session is not None:
            self._session.close()
        self._tokens, self._session = [], None
