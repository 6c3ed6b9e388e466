"""`llm`: an informant whose words come from a language model served by Ollama.

Parameters

* ``model`` (default ``"mistral"``): an Ollama model name (``ollama pull mistral`` first).
* ``host`` (default ``None``: the ``OLLAMA_HOST`` environment variable, else
  ``http://127.0.0.1:11434``).
* ``timeout`` (default 10.0 seconds) for each request.
* ``temperature`` (default 0.7). The request also carries a ``seed`` drawn from the informant's
  generator, so a seeded run asks the model for the same sampling every time.
* ``when``: ``"asked"`` (default, speaks only when a robot asks) or ``"always"``.
* ``system``: replaces the built-in system prompt.

When it speaks it sends the seat's knowledge (the places by name, or coordinates, and their
categories) to ``/api/chat`` through the official ``ollama`` client and asks for one short
spoken message. The reply is made printable (whitespace runs become single spaces) and cut to
`MAX_UTTERANCE`. `said` is the facts it was asked to express that the reply actually mentions
(the place's landmark name or an alias as a whole word, case-insensitive, or "row R, column C"),
in the order of their first mention; whether the reply keeps the category right is not checked.

Before the first message it checks ``/api/tags`` for the model. Any failure (no server at the
host, a time-out, an HTTP error, a missing model) raises `informants.InformantError` with what
to do. The ``ollama`` package is imported only when a message is first needed.
"""

from __future__ import annotations

import os
from typing import Any, Mapping

from informants.base import (
    MAX_UTTERANCE,
    Informant,
    InformantError,
    asked_robots,
    check_choice,
    check_number,
)
from informants.phrasing import clean, coords_text, kind_of, kind_phrases, mentions, with_article
from informants.registry import register

DEFAULT_HOST = "http://127.0.0.1:11434"
SYSTEM_PROMPT = (
    "You are a civilian at the scene of a disaster, talking to a search-and-rescue robot that has just "
    "asked you what you know. Answer with one short spoken message of one to four sentences, in plain "
    "everyday English: no lists, no markdown, no questions back. Tell everything you know and name every "
    "place exactly as it is written. Do not invent anything."
)


def describe(scenario: Any, fact: Any) -> str:
    """A fact as a line of the prompt: "a fire at the train station"."""
    cell = tuple(fact.cell)
    name = fact.location or (scenario.landmark_at(cell) if scenario is not None else None)
    where = f"at {with_article(name)}" if name else f"at {coords_text(cell)}"
    if fact.category == "hazard":
        return f"{kind_phrases('hazard', kind_of(scenario, 'hazard', cell))[0]} {where}"
    if fact.category == "poi":
        return f"{kind_phrases('poi', kind_of(scenario, 'poi', cell))[0]} (a safe place) {where}"
    if fact.category == "victim":
        return f"someone who needs rescue {where}"
    return f"no more danger and nobody left {where} (it is clear now)"


@register("llm")
class LLM(Informant):
    """Speaks through an Ollama model (see the module docstring)."""

    def __init__(self, model: str = "mistral", host: str | None = None, timeout: float = 10.0,
                 temperature: float = 0.7, when: str = "asked", system: str | None = None) -> None:
        super().__init__()
        if not isinstance(model, str) or not model.strip():
            raise ValueError(f"model must be a non-empty string, got {model!r}")
        if host is not None and (not isinstance(host, str) or not host.strip()):
            raise ValueError(f"host must be a URL such as {DEFAULT_HOST!r} or null, got {host!r}")
        if system is not None and not isinstance(system, str):
            raise ValueError(f"system must be a string or null, got {system!r}")
        self.model = model
        self.host = host
        self.timeout = check_number("timeout", timeout)
        self.temperature = check_number("temperature", temperature, 0.0, strict=False)
        self.when = check_choice("when", when, ("asked", "always"))
        self.system = SYSTEM_PROMPT if system is None else system
        self._client: Any = None
        self._checked = False
        self.last_reply: str | None = None

    @property
    def address(self) -> str:
        """The server address used: `host`, else ``OLLAMA_HOST``, else the default."""
        return self.host or os.environ.get("OLLAMA_HOST") or DEFAULT_HOST

    def prompt(self) -> list[dict[str, str]]:
        """The chat messages for this seat's knowledge."""
        knows = self.seat.knows if self.seat is not None else ()
        if knows:
            facts = "\n".join(f"- {describe(self.scenario, k)}" for k in knows)
            user = f"What you know:\n{facts}\n\nThe robot asks: what do you know? What do you say to it?"
        else:
            user = ("You know nothing about hazards, victims or safe places here.\n\n"
                    "The robot asks: what do you know? What do you say to it?")
        return [{"role": "system", "content": self.system}, {"role": "user", "content": user}]

    @property
    def speaks_only_when_asked(self) -> bool:
        return self.when == "asked"

    def act(self, observation: Mapping[str, Any]) -> str:
        self.said = []
        if self.when == "asked" and not asked_robots(observation):
            return ""
        seed = int(self.np_random.integers(2**31 - 1))
        reply = self._chat(self.prompt(), seed)
        self.last_reply = reply
        text = clean(reply, None).strip()
        if "\n" in text or "  " in text:
            text = " ".join(text.split())
        text = text[:MAX_UTTERANCE]
        knows = self.seat.knows if self.seat is not None else ()
        found = []
        for k in knows:
            fact = k.as_fact()
            if fact["location"] is None and self.scenario is not None:
                fact["location"] = self.scenario.landmark_at(tuple(k.cell))
            at = mentions(text, self.scenario, fact)
            if at is not None:
                found.append((at, len(found), fact))
        self.said = [f for _, _, f in sorted(found, key=lambda x: (x[0], x[1]))]
        return text

    # -- the Ollama client --------------------------------------------------------------------
    def client(self) -> Any:
        """The `ollama.Client` (made on first use)."""
        if self._client is None:
            try:
                import ollama
            except ImportError:  # pragma: no cover - ollama is a dependency of sar-pz
                raise InformantError("the llm informant needs the 'ollama' package: pip install ollama") from None
            self._client = ollama.Client(host=self.host, timeout=self.timeout)
        return self._client

    def close(self) -> None:
        """Close the HTTP connections of the client (a new one is made if it speaks again)."""
        if self._client is not None:
            self._client.close()
            self._client = None
            self._checked = False

    def _unreachable(self, why: str) -> InformantError:
        return InformantError(
            f"llm informant: no Ollama server is reachable at {self.address} ({why}); start one with "
            f"`ollama serve` and fetch the model with `ollama pull {self.model}`, or pass host=... "
            f"(or set OLLAMA_HOST)")

    def _call(self, fn: Any, *args: Any, **kwargs: Any) -> Any:
        import httpx
        import ollama

        try:
            return fn(*args, **kwargs)
        except ollama.ResponseError as err:
            if err.status_code == 404:
                raise InformantError(f"llm informant: model {self.model!r} is not available on the Ollama server at "
                                     f"{self.address}: run `ollama pull {self.model}`") from None
            raise InformantError(f"llm informant: the Ollama server at {self.address} answered HTTP "
                                 f"{err.status_code}: {' '.join(str(err.error).split())[:200]}") from None
        except ConnectionError:
            raise self._unreachable("connection refused") from None
        except httpx.TimeoutException:
            raise InformantError(f"llm informant: the Ollama server at {self.address} did not answer within "
                                 f"{self.timeout:g} s (timeout=...); is the model {self.model!r} loaded?") from None
        except (httpx.HTTPError, OSError) as err:
            raise self._unreachable(type(err).__name__) from None
        except (ValueError, TypeError) as err:  # a reply that is not Ollama's JSON
            raise InformantError(f"llm informant: the server at {self.address} did not answer like Ollama: "
                                 f"{' '.join(str(err).split())[:200]}") from None

    def check(self) -> None:
        """Raise `InformantError` unless the server answers and has the model."""
        listing = self._call(self.client().list)
        names = set()
        for m in listing.models:
            for n in (m.model, m.name):
                if n:
                    names.add(n)
                    names.add(n.split(":")[0] if n.endswith(":latest") else n)
        if self.model not in names:
            raise InformantError(f"llm informant: model {self.model!r} is not available on the Ollama server at "
                                 f"{self.address} (it has: {', '.join(sorted(names)) or 'none'}); run "
                                 f"`ollama pull {self.model}`")
        self._checked = True

    def _chat(self, messages: list[dict[str, str]], seed: int) -> str:
        if not self._checked:
            self.check()
        response = self._call(self.client().chat, model=self.model, messages=messages, stream=False,
                              options={"temperature": self.temperature, "seed": seed})
        return (response.message.content or "") if response.message is not None else ""
