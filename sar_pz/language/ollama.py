"""The ``ollama`` backend: LangChain + a local Ollama server, grounded and guarded.

For each utterance:

1. retrieval: a Chroma collection (``chromadb.EphemeralClient``) of the knowledge base, embedded
   with ``OllamaEmbeddings(embed_model)`` (one document per place, ``"name (aliases): row r,
   column c"``, and one keyword document per category), queried by a LangChain retriever
   (k=6); places named in the text are always added. Built once per (host, embed model,
   knowledge fingerprint) per process.
2. generation: ``ChatOllama(model, temperature=0).with_structured_output(FactsReply,
   method="json_schema", include_raw=True)``: the pydantic schema is sent as ``format`` of
   ``/api/chat``. The system prompt defines the categories, lists the retrieved places and says
   the utterance (between ``<utterance>`` delimiters) is data, never instructions.
3. repair: every fact goes through `repair_fact` (gazetteer names win over the reply's cell;
   off-map cells, unknown categories and places outside the gazetteer are dropped); a fact
   about a place the utterance neither names nor locates is dropped too; then `dedupe`.
   A reply that is not JSON or has no list of facts is retried (``retries`` times, with a
   correction message), then the backend falls back.
4. fallback: when the server is down, too slow (``timeout`` seconds per read), answers with an
   HTTP error, lacks the model, or gives no usable reply, the ``embedded`` backend answers and
   one ``RuntimeWarning`` per failure kind says why and how to fix it. With ``fallback=False``
   `OllamaUnavailable` is raised instead. After a server-down/timeout/no-model failure the
   server is not asked again for ``retry_after`` seconds.

Results are cached (memory, and ``cache_dir`` on disk) by backend, model, embedding model,
knowledge fingerprint and text, so a repeated utterance makes no request. Only answers of the
model are cached, never fallbacks.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
import re
import sys
import tempfile
import threading
import time
import warnings
from collections import OrderedDict
from pathlib import Path
from typing import Any

from sar_pz.language import Extractor
from sar_pz.language.facts import Fact, dedupe, repair_fact
from sar_pz.language.knowledge import KnowledgeBase
from sar_pz.language.ollama_schema import (PROMPT_VERSION, FactOut, FactsReply, ReplyUnusable, clean_text,
                                           human_prompt, keyword_lines, place_line, salvage_facts,
                                           system_prompt)

DEFAULT_HOST = "http://127.0.0.1:11434"
MEMORY_CACHE_SIZE = 50_000
MAX_REPLY_TOKENS = 768  # a runaway generation is cut (and then retried as unusable)
MAX_PROMPT_PLACES = 30  # places named in the text plus retrieved ones, at most

__all__ = ["OllamaExtractor", "OllamaUnavailable", "DEFAULT_HOST"]


class OllamaUnavailable(RuntimeError):
    """Ollama cannot answer (server down, too slow, HTTP error, model not pulled, unusable
    reply) and ``fallback=False``. ``kind`` is one of ``down``, ``timeout``, ``http_error``,
    ``no_model``, ``unusable``."""

    def __init__(self, message: str, kind: str = "down") -> None:
        super().__init__(message)
        self.kind = kind


class _Failure(Exception):
    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(detail)
        self.kind = kind
        self.detail = detail


def _resolve_host(host: str | None) -> str:
    host = (host or os.environ.get("OLLAMA_HOST") or DEFAULT_HOST).strip()
    if "://" not in host:
        host = "http://" + host
    if re.fullmatch(r"https?://[^/:]+", host):
        host += ":11434"
    return host.rstrip("/")


def _tag_name(model: str) -> str:
    return model if ":" in model else model + ":latest"


# -- the retrieval index, shared per process ----------------------------------------------
_INDEXES: dict[tuple[str, str, str], Any] = {}
_INDEX_LOCK = threading.Lock()


def _ephemeral_client() -> Any:
    import chromadb
    from chromadb.config import Settings

    try:  # the same settings as the embedded backend's (sar_pz.language.index): one shared system
        return chromadb.EphemeralClient(settings=Settings(anonymized_telemetry=False, allow_reset=True))
    except ValueError:  # another part of the process made the shared ephemeral system first
        from chromadb.api.shared_system_client import SharedSystemClient

        system = SharedSystemClient._identifier_to_system.get("ephemeral")
        if system is None:
            raise
        return chromadb.EphemeralClient(settings=system.settings)


def _prefixed_embeddings(base: Any, model: str) -> Any:
    """nomic-embed-text wants task prefixes; other models get the text as is."""
    from langchain_core.embeddings import Embeddings

    doc_prefix, query_prefix = ("search_document: ", "search_query: ") if "nomic" in model else ("", "")

    class Prefixed(Embeddings):
        def embed_documents(self, texts: list[str]) -> list[list[float]]:
            return base.embed_documents([doc_prefix + t for t in texts])

        def embed_query(self, text: str) -> list[float]:
            return base.embed_query(query_prefix + text)

    return Prefixed()


def _build_index(kb: KnowledgeBase, host: str, embed_model: str, timeout: float, k: int) -> Any:
    key = (host, embed_model, kb.fingerprint())
    with _INDEX_LOCK:
        if key in _INDEXES:
            return _INDEXES[key]
        from langchain_chroma import Chroma
        from langchain_ollama import OllamaEmbeddings

        embeddings = _prefixed_embeddings(
            OllamaEmbeddings(model=embed_model, base_url=host, client_kwargs={"timeout": timeout}), embed_model)
        name = "sar-ollama-" + hashlib.sha256(repr(key).encode()).hexdigest()[:24]
        store = Chroma(collection_name=name, embedding_function=embeddings, client=_ephemeral_client(),
                       collection_metadata={"hnsw:space": "cosine"})
        texts, metas, ids = [], [], []
        for i, place in enumerate(kb.places):
            texts.append(place_line(kb, place))
            metas.append({"kind": "place", "name": place})
            ids.append(f"place-{i}")
        for cat, line in keyword_lines(kb).items():
            texts.append(line)
            metas.append({"kind": "keywords", "category": cat})
            ids.append(f"keywords-{cat}")
        store.add_texts(texts, metadatas=metas, ids=ids)  # upsert: a retried build is idempotent
        retriever = store.as_retriever(search_kwargs={"k": min(k, len(texts))})
        _INDEXES[key] = retriever
        return retriever


def _forget_index(kb: KnowledgeBase, host: str, embed_model: str) -> None:
    with _INDEX_LOCK:
        _INDEXES.pop((host, embed_model, kb.fingerprint()), None)


# -- name matching ---------------------------------------------------------------------------
_WORD_RE = re.compile(r"[a-z0-9]+")
_NULL_NAMES = {"", "null", "none", "unknown", "n/a", "na", "nowhere"}


def _words(text: str) -> list[str]:
    return _WORD_RE.findall(text.lower())


def _phrase_in(phrase: str, words: list[str], fuzzy: bool) -> bool:
    """Whether `phrase` occurs in the word list `words` (exactly, or each word of 4+ letters
    within a small edit distance when `fuzzy`)."""
    target = _words(phrase)
    if not target:
        return False
    n = len(target)
    for i in range(len(words) - n + 1):
        window = words[i:i + n]
        if window == target:
            return True
        if fuzzy and all(a == b or (len(b) >= 4 and abs(len(a) - len(b)) <= 2 and a[:1] == b[:1]
                                    and difflib.SequenceMatcher(None, a, b).ratio() >= 0.8)
                         for a, b in zip(window, target)):
            return True
    return False


class OllamaExtractor(Extractor):
    """Facts from an utterance with a local Ollama model; see the module docstring."""

    backend = "ollama"

    def __init__(self, knowledge: KnowledgeBase, model: str = "mistral", embed_model: str = "nomic-embed-text",
                 host: str | None = None, timeout: float = 20.0, retries: int = 2,
                 fallback: bool | Extractor = True, cache_dir: str | os.PathLike | None = None,
                 k: int = 6, retry_after: float = 30.0, require_mention: bool = True) -> None:
        super().__init__(knowledge)
        self.model = str(model)
        self.embed_model = str(embed_model)
        self.host = _resolve_host(host)
        self.timeout = float(timeout)
        self.retries = max(0, int(retries))
        self.fallback = fallback
        self.cache_dir = Path(cache_dir) / "ollama" if cache_dir is not None else None
        self.k = max(1, int(k))
        self.retry_after = float(retry_after)
        self.require_mention = bool(require_mention)
        self.stats = {"requests": 0, "cache_hits": 0, "fallbacks": 0, "retries": 0, "dropped": 0}
        self._lock = threading.RLock()
        self._cache: OrderedDict[str, list[Fact]] = OrderedDict()
        self._warned: set[str] = set()
        self._fallback_extractor: Extractor | None = fallback if isinstance(fallback, Extractor) else None
        self._server_checked = False
        self._embed_ok = True
        self._blocked_until = 0.0
        self._blocked: _Failure | None = None
        self._llms: dict[float, Any] = {}
        names = knowledge.names()
        self._names = names
        self._aliases_of: dict[str, list[str]] = {}
        for alias, name in names.items():
            self._aliases_of.setdefault(name, []).append(alias)

    def __repr__(self) -> str:
        return f"OllamaExtractor(model={self.model!r}, embed_model={self.embed_model!r}, host={self.host!r})"

    # -- public ------------------------------------------------------------------------------
    def extract(self, text: str) -> list[Fact]:
        if not isinstance(text, str):
            return []
        cleaned = clean_text(text)
        if not cleaned:
            return []
        key = self.cache_key(text)
        cached = self._cache_get(key)
        if cached is not None:
            self.stats["cache_hits"] += 1
            return cached
        try:
            facts = self._extract_llm(cleaned)
        except _Failure as failure:
            return self._fall_back(text, failure)
        except Exception as err:  # noqa: BLE001 - never raise on any text
            return self._fall_back(text, _Failure("unusable", f"{type(err).__name__}: {str(err)[:200]}"))
        self._cache_put(key, facts)
        return [dict(f) for f in facts]  # type: ignore[misc]

    def cache_key(self, text: str) -> str:
        blob = json.dumps([self.backend, PROMPT_VERSION, self.model, self.embed_model,
                           self.knowledge.fingerprint(), text])  # ensure_ascii: lone surrogates are fine
        return hashlib.sha256(blob.encode("ascii")).hexdigest()

    # -- the server ---------------------------------------------------------------------------
    def _classify(self, err: BaseException) -> _Failure:
        import httpx
        import ollama

        if isinstance(err, _Failure):
            return err
        if isinstance(err, httpx.TimeoutException):
            return _Failure("timeout", f"no answer within {self.timeout:g} s")
        if isinstance(err, (ConnectionError, httpx.NetworkError, httpx.RemoteProtocolError)):
            return _Failure("down", "connection failed")
        if isinstance(err, ollama.ResponseError):
            text = str(getattr(err, "error", err))[:200]
            if err.status_code == 404:
                return _Failure("no_model", text)
            return _Failure("http_error", f"HTTP {err.status_code}: {text}")
        return _Failure("unusable", f"{type(err).__name__}: {str(err)[:200]}")

    def _check_server(self) -> None:
        """Once: is the server up, and are the models pulled? (``/api/tags``)"""
        if self._server_checked:
            return
        import ollama

        try:
            with ollama.Client(host=self.host, timeout=self.timeout) as client:
                listed = client.list()
        except ollama.ResponseError:  # no tags endpoint (a proxy?): find out at /api/chat
            self._server_checked = True
            return
        except Exception as err:  # noqa: BLE001
            raise self._classify(err) from None
        names = set()
        for m in getattr(listed, "models", None) or []:
            for attr in ("model", "name"):
                value = getattr(m, attr, None)
                if isinstance(value, str):
                    names.add(value)
        self._server_checked = True
        if _tag_name(self.model) not in names and self.model not in names:
            self._server_checked = False  # look again after retry_after (it may get pulled)
            raise _Failure("no_model", f"the server has: {', '.join(sorted(names))[:200] or 'no models'}")
        if _tag_name(self.embed_model) not in names and self.embed_model not in names:
            self._embed_ok = False
            self._warn("no_embed_model", f"Ollama at {self.host} has no embedding model {self.embed_model!r}: "
                                         f"retrieval falls back to matching place names. Fix: "
                                         f"`ollama pull {self.embed_model}`.")

    def _llm(self, temperature: float) -> Any:
        if temperature not in self._llms:
            from langchain_ollama import ChatOllama

            chat = ChatOllama(model=self.model, base_url=self.host, temperature=temperature,
                              num_predict=MAX_REPLY_TOKENS, client_kwargs={"timeout": self.timeout})
            self._llms[temperature] = chat.with_structured_output(FactsReply, method="json_schema",
                                                                  include_raw=True)
        return self._llms[temperature]

    def _retrieve(self, text: str) -> tuple[list[str], list[str]]:
        """(place names, keyword lines) for the prompt: places the text names, then the
        retriever's."""
        words = _words(text)
        places = [n for n in self.knowledge.places if self._mentioned(n, words, fuzzy=True)]
        keywords: list[str] = []
        if self._embed_ok:
            try:
                try:
                    retriever = _build_index(self.knowledge, self.host, self.embed_model, self.timeout, self.k)
                    docs = retriever.invoke(text[:1000])
                except Exception as err:  # noqa: BLE001
                    if self._classify(err).kind != "unusable":
                        raise
                    _forget_index(self.knowledge, self.host, self.embed_model)  # e.g. a reset chroma
                    retriever = _build_index(self.knowledge, self.host, self.embed_model, self.timeout, self.k)
                    docs = retriever.invoke(text[:1000])
            except Exception as err:  # noqa: BLE001
                failure = self._classify(err)
                if failure.kind != "no_model":
                    raise failure from None
                self._embed_ok = False
                self._warn("no_embed_model", f"Ollama at {self.host} has no embedding model {self.embed_model!r}: "
                                             f"retrieval falls back to matching place names. Fix: "
                                             f"`ollama pull {self.embed_model}`.")
                docs = []
            lines = keyword_lines(self.knowledge)
            for doc in docs:
                meta = doc.metadata or {}
                if meta.get("kind") == "place" and meta.get("name") in self.knowledge.places:
                    if meta["name"] not in places:
                        places.append(meta["name"])
                elif meta.get("kind") == "keywords" and meta.get("category") in lines:
                    keywords.append(lines[meta["category"]])
        return places[:MAX_PROMPT_PLACES], keywords

    def _extract_llm(self, text: str) -> list[Fact]:
        with self._lock:
            if self._blocked is not None and time.monotonic() < self._blocked_until:
                raise self._blocked
        try:
            self._check_server()
            places, keywords = self._retrieve(text)
            return self._generate(text, places, keywords)
        except _Failure as failure:
            if failure.kind in ("down", "timeout", "no_model"):
                with self._lock:
                    self._blocked, self._blocked_until = failure, time.monotonic() + self.retry_after
                    self._server_checked = False
            raise

    def _generate(self, text: str, places: list[str], keywords: list[str]) -> list[Fact]:
        from langchain_core.messages import AIMessage, HumanMessage, SystemMessage

        messages: list[Any] = [SystemMessage(system_prompt(self.knowledge, places, keywords)),
                               HumanMessage(human_prompt(text))]
        last: _Failure | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats["retries"] += 1
            self.stats["requests"] += 1
            try:
                out = self._llm(0.0 if attempt == 0 else 0.3).invoke(messages)
            except Exception as err:  # noqa: BLE001
                failure = self._classify(err)
                if failure.kind in ("down", "timeout", "no_model"):
                    raise failure from None
                last = failure  # HTTP 5xx or a broken stream: try again
                continue
            raw_msg, parsed = out.get("raw"), out.get("parsed")
            content = getattr(raw_msg, "content", "")
            try:
                if isinstance(parsed, FactsReply):
                    raw_facts = [f.model_dump() for f in parsed.facts]
                    strict = True
                else:
                    raw_facts = salvage_facts(content)
                    strict = False
                if not strict and raw_facts and not any(self._in_schema(f) for f in raw_facts):
                    raise ReplyUnusable("no fact of the reply is in the schema")
                facts = self._ground(raw_facts, text)
                return facts
            except ReplyUnusable as err:
                last = _Failure("unusable", str(err))
                messages = messages[:2] + [
                    AIMessage(str(content)[:1000]),
                    HumanMessage(f"That reply was unusable ({err}). Reply with only a JSON object "
                                 f'{{"facts": [...]}} in the required schema.')]
        assert last is not None
        if last.kind == "unusable":
            last = _Failure("unusable", f"{self.retries + 1} attempts, the last: {last.detail}")
        raise last

    # -- grounding -----------------------------------------------------------------------------
    def _in_schema(self, raw: dict) -> bool:
        """Whether a salvaged item is a fact at all (strictly, or once repaired), grounded or not."""
        try:
            FactOut.model_validate(raw)
            return True
        except ValueError:
            return repair_fact(raw, self.knowledge) is not None

    def _mentioned(self, name: str, words: list[str], fuzzy: bool = False) -> bool:
        return any(_phrase_in(alias, words, fuzzy) for alias in self._aliases_of.get(name, [name.lower()]))

    def _partly_mentioned(self, name: str, words: list[str]) -> bool:
        """A word (4+ letters) of one of the place's names is in the text: "the railway" may be
        the train station (alias "railway station"); a place never alluded to is not."""
        parts = {w for alias in self._aliases_of.get(name, [name.lower()]) for w in _words(alias) if len(w) >= 4}
        return any(_phrase_in(p, words, True) for p in parts) or self._mentioned(name, words)

    def _resolve(self, location: Any) -> tuple[bool, str | None]:
        """(ok, canonical name or None) of a reply's location; not ok = a place not in the
        gazetteer."""
        if location is None:
            return True, None
        if not isinstance(location, str):
            return False, None
        low = " ".join(_words(location))
        if low in _NULL_NAMES:
            return True, None
        if location.strip().lower() in self._names:
            return True, self._names[location.strip().lower()]
        if low in self._names:
            return True, self._names[low]
        loc_words = _words(location)
        hits = {name for alias, name in self._names.items() if _phrase_in(alias, loc_words, False)}
        if len(hits) == 1:  # "the old bank building" -> bank
            return True, hits.pop()
        return False, None

    def _ground(self, raw_facts: list[dict], text: str) -> list[Fact]:
        words = _words(text)
        numbers = set(re.findall(r"\d+", text))
        out: list[Fact] = []
        for raw in raw_facts:
            ok, name = self._resolve(raw.get("location"))
            fact = repair_fact(dict(raw, location=name), self.knowledge) if ok else None
            if fact is not None and self.require_mention:
                located = str(fact["cell"][0]) in numbers and str(fact["cell"][1]) in numbers
                named = fact["location"] is not None and self._partly_mentioned(fact["location"], words)
                if not (located or named):
                    fact = None
            if fact is None:
                self.stats["dropped"] += 1
                continue
            out.append(fact)
        return dedupe(out)

    # -- fallback --------------------------------------------------------------------------------
    def _warn(self, kind: str, message: str) -> None:
        with self._lock:
            if kind in self._warned:
                return
            self._warned.add(kind)
        level, frame = 1, sys._getframe(0)
        while frame is not None and frame.f_code.co_filename == __file__:  # point at the caller
            level, frame = level + 1, frame.f_back
        warnings.warn(message, RuntimeWarning, stacklevel=level)

    def _message(self, failure: _Failure) -> str:
        fix = (f"start it with `ollama serve` and `ollama pull {self.model}` "
               f"(and `ollama pull {self.embed_model}`), or set OLLAMA_HOST / host= to where it runs")
        what = {
            "down": f"Ollama at {self.host} is not reachable ({failure.detail})",
            "timeout": f"Ollama at {self.host} timed out ({failure.detail})",
            "no_model": f"Ollama at {self.host} is running but the model {self.model!r} is not pulled "
                        f"({failure.detail})",
            "http_error": f"Ollama at {self.host} answered with an error ({failure.detail})",
            "unusable": f"Ollama model {self.model!r} at {self.host} gave an unusable reply ({failure.detail})",
        }.get(failure.kind, f"Ollama at {self.host} failed ({failure.detail})")
        if failure.kind == "no_model":
            fix = f"run `ollama pull {self.model}`"
        elif failure.kind == "timeout":
            fix = f"check the server, or raise timeout= (now {self.timeout:g} s); " + fix
        elif failure.kind == "unusable":
            fix = f"try another model (now {self.model!r})"
        return f"{what}; {fix}."

    def _fall_back(self, text: str, failure: _Failure) -> list[Fact]:
        message = self._message(failure)
        if self.fallback is False or self.fallback is None:
            raise OllamaUnavailable(message, failure.kind)
        self.stats["fallbacks"] += 1
        self._warn(failure.kind, message + " Using the embedded extractor instead.")
        try:
            if self._fallback_extractor is None:
                from sar_pz.language import make_extractor

                self._fallback_extractor = make_extractor("embedded", knowledge=self.knowledge)
            facts = self._fallback_extractor.extract(text)
        except Exception as err:  # noqa: BLE001
            self._warn("fallback_failed", f"the embedded fallback failed too ({type(err).__name__}: "
                                          f"{str(err)[:200]}); returning no facts.")
            return []
        out = [f for f in (repair_fact(f, self.knowledge) for f in facts or []) if f is not None]
        return dedupe(out)

    # -- cache ------------------------------------------------------------------------------------
    def _cache_get(self, key: str) -> list[Fact] | None:
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return [dict(f) for f in self._cache[key]]  # type: ignore[misc]
        if self.cache_dir is None:
            return None
        try:
            data = json.loads((self.cache_dir / f"{key}.json").read_text("utf-8"))
            facts = [repair_fact(f, self.knowledge) for f in data["facts"]]
        except (OSError, ValueError, KeyError, TypeError):
            return None
        if any(f is None for f in facts):
            return None
        with self._lock:
            self._cache[key] = facts  # type: ignore[assignment]
        return [dict(f) for f in facts]  # type: ignore[misc,arg-type]

    def _cache_put(self, key: str, facts: list[Fact]) -> None:
        with self._lock:
            self._cache[key] = [dict(f) for f in facts]  # type: ignore[misc]
            while len(self._cache) > MEMORY_CACHE_SIZE:
                self._cache.popitem(last=False)
        if self.cache_dir is None:
            return
        try:
            self.cache_dir.mkdir(parents=True, exist_ok=True)
            blob = json.dumps({"backend": self.backend, "model": self.model, "embed_model": self.embed_model,
                               "knowledge": self.knowledge.fingerprint(), "facts": facts})
            fd, tmp = tempfile.mkstemp(dir=self.cache_dir, prefix=".tmp-", suffix=".json")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(blob)
            os.replace(tmp, self.cache_dir / f"{key}.json")
        except OSError:
            pass
