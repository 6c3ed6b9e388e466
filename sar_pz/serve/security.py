"""What keeps a served study safe: tokens, text checks, rate limits, origins, addresses.

* Every seat of every session, and the operator, has its own token (`new_token`:
  ``secrets.token_urlsafe(24)``, 192 random bits). A token opens only what it was made for;
  anything else is 403 with no detail. Tokens are compared in constant time and never logged
  (the server keeps no access log; its start lists the seats' links for the operator).
* An utterance is at most `MAX_UTTERANCE` printable characters (`check_text`: 413 when longer,
  400 when it holds anything else); a request body is at most `MAX_BODY` bytes (413).
* Each seat may say `RATE_BURST` lines at once and then one every `RATE_SECONDS` (429); a
  rejected line does not count: neither one the checks refuse nor one the session cannot take
  (409, or 429 when its queue is full: `RateLimiter.refund`).
* WebSocket handshakes (and POSTs) that carry an ``Origin`` must come from the server's own
  origin (`same_origin`).
* The server binds to 127.0.0.1 unless told otherwise; `is_loopback` tells when to warn.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import string
import threading
import time
from urllib.parse import urlsplit

from informants import MAX_UTTERANCE

MAX_BODY = 16 * 1024
"""The largest request body accepted (bytes): room for `MAX_UTTERANCE` characters in JSON."""
RATE_BURST = 5
RATE_SECONDS = 1.0
TOKEN_BYTES = 24
PRINTABLE = frozenset(string.printable)
"""The characters an utterance may hold (the env's Text space)."""


def new_token() -> str:
    """An unguessable URL-safe token."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def same_token(given: str, expected: str) -> bool:
    """Constant-time comparison of two tokens."""
    return hmac.compare_digest(given.encode("utf-8", "replace"), expected.encode("utf-8", "replace"))


class TextError(ValueError):
    """An utterance that cannot be accepted; `status` is the HTTP status to answer with."""

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(reason)
        self.status, self.reason = status, reason


def check_text(payload: object) -> str:
    """The utterance of a ``say`` body (``{"text": "..."}``), stripped; `TextError` otherwise."""
    if not isinstance(payload, dict) or set(payload) != {"text"}:
        raise TextError(400, 'the body must be a JSON object {"text": "..."}')
    text = payload["text"]
    if not isinstance(text, str):
        raise TextError(400, "text must be a string")
    if len(text) > MAX_UTTERANCE:
        raise TextError(413, f"text is {len(text)} characters long; the limit is {MAX_UTTERANCE}")
    if not PRINTABLE.issuperset(text):
        bad = next(c for c in text if c not in PRINTABLE)
        raise TextError(400, f"text holds {bad!r}: only printable ASCII characters are allowed")
    text = " ".join(text.split())
    if not text:
        raise TextError(400, "text is empty (to stay silent, say nothing)")
    return text


class RateLimiter:
    """A token bucket per key: `burst` at once, then one every `seconds`."""

    def __init__(self, burst: int = RATE_BURST, seconds: float = RATE_SECONDS) -> None:
        self.burst, self.seconds = burst, seconds
        self._buckets: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def allow(self, key: str) -> float:
        """0.0 when `key` may act now (and it is counted), else the seconds to wait."""
        now = time.monotonic()
        with self._lock:
            level, at = self._buckets.get(key, (float(self.burst), now))
            level = min(float(self.burst), level + (now - at) / self.seconds)
            if level >= 1.0:
                self._buckets[key] = (level - 1.0, now)
                return 0.0
            self._buckets[key] = (level, now)
            return (1.0 - level) * self.seconds

    def refund(self, key: str) -> None:
        """Give back the line `allow` counted for `key` (the line was not taken after all)."""
        with self._lock:
            if key in self._buckets:
                level, at = self._buckets[key]
                self._buckets[key] = (min(float(self.burst), level + 1.0), at)


def same_origin(origin: str | None, host: str | None) -> bool:
    """Whether a request's ``Origin`` header is the server's own (``Host`` header); a request
    without an ``Origin`` (not from a browser page) passes."""
    if origin is None:
        return True
    if not host:
        return False
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()


def is_loopback(host: str) -> bool:
    """Whether binding to `host` keeps the server on this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False
