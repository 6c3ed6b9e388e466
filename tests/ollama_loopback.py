"""A loopback HTTP server that speaks the parts of Ollama's API the ``ollama`` backend uses.

``/api/tags`` (the pulled models), ``/api/embed`` (deterministic hashed bag-of-words vectors, so
a Chroma retriever really retrieves) and ``/api/chat`` (streamed NDJSON or one JSON object, as
the request's ``stream`` asks), with a behaviour programmable per test:

========== ===========================================================================
mode       ``/api/chat`` answers
========== ===========================================================================
good       ``{"facts": facts}``: `facts` is a list, or a function of the utterance (a list, a
           dict, or a string sent verbatim as the content)
malformed  content that is not JSON
off_schema JSON with wrong fields and unknown categories (plus one valid fact about the bank)
off_map    cells off the grid and a place not in the gazetteer (plus one valid bank fact)
slow       sleeps `delay` seconds (longer than the client's timeout), then answers as good
fail       HTTP 500 ``{"error": ...}`` (also for ``/api/embed``)
no_model   ``/api/tags`` lacks the model; ``/api/chat`` and ``/api/embed`` give 404
========== ===========================================================================

`script` (a list of modes) overrides `mode` for the next chat requests, one each. Every request
is recorded in `requests` as ``{"method", "path", "body"}``.

>>> with LoopbackOllama(mode="good", facts=[...]) as server:
...     ex = OllamaExtractor(kb, host=server.host)

Only 127.0.0.1, an OS-chosen port, daemon threads; `stop` (or leaving the ``with``) shuts it
down and wakes sleeping handlers.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import threading
from datetime import datetime, timezone
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable

EMBED_DIM = 128
UTTERANCE_RE = re.compile(r"<utterance>\n?(.*?)\n?</utterance>", re.DOTALL)

OFF_SCHEMA_FACTS = [
    {"place": "bank", "type": "fire"},                                                # wrong fields
    {"location": "school", "cell": [3, 0], "category": "explosion", "confidence": 0.9},  # unknown category
    {"location": 42, "cell": "four, one", "category": "victim"},                      # wrong types
    {"location": "bank", "cell": [6, 5], "category": "hazard", "confidence": 0.9},    # valid
]
OFF_MAP_FACTS = [
    {"location": None, "cell": [99, 99], "category": "hazard", "confidence": 0.9},    # off the grid
    {"location": None, "cell": [-1, 3], "category": "victim", "confidence": 0.9},     # off the grid
    {"location": "Eiffel Tower", "cell": [2, 2], "category": "hazard", "confidence": 0.9},  # hallucinated
    {"location": "bank", "cell": [6, 5], "category": "hazard", "confidence": 0.9},    # valid
]
MALFORMED_CONTENT = 'Sure! Here are the facts: {facts: [{"location": "bank", cell: [6, 5'


def fake_embedding(text: str, dim: int = EMBED_DIM) -> list[float]:
    """A normalised hashed bag of words (and a light stemming), deterministic across runs."""
    vec = [0.0] * dim
    for word in re.findall(r"[a-z0-9]+", text.lower()):
        if word in {"search", "document", "query", "row", "column", "the", "a", "at", "is", "in", "of"}:
            continue
        for token in {word, word[:5]}:
            h = hashlib.sha256(token.encode()).digest()
            vec[int.from_bytes(h[:4], "little") % dim] += 1.0 if h[4] % 2 else -1.0
    norm = math.sqrt(sum(v * v for v in vec)) or 1.0
    return [v / norm for v in vec]


def utterance_of(body: dict) -> str:
    """The text between the delimiters of the last user message ('' when there is none)."""
    for msg in reversed(body.get("messages") or []):
        if msg.get("role") == "user":
            m = UTTERANCE_RE.search(msg.get("content", ""))
            if m:
                return m.group(1)
    return ""


class LoopbackOllama:
    def __init__(self, mode: str = "good", facts: list | Callable[[str], Any] | None = None,
                 models: tuple[str, ...] = ("mistral:latest", "nomic-embed-text:latest"),
                 delay: float = 2.0, script: list[str] | None = None) -> None:
        self.mode = mode
        self.facts = facts
        self.models = models
        self.delay = delay
        self.script = list(script or [])
        self.requests: list[dict] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._server: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> "LoopbackOllama":
        owner = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: Any) -> None:  # quiet
                pass

            def do_GET(self) -> None:
                owner._handle(self, "GET")

            def do_POST(self) -> None:
                owner._handle(self, "POST")

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                        daemon=True, name="loopback-ollama")
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def __enter__(self) -> "LoopbackOllama":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    @property
    def host(self) -> str:
        assert self._server is not None, "not started"
        return f"http://127.0.0.1:{self._server.server_address[1]}"

    # -- what was asked ---------------------------------------------------------------------
    def hits(self, path: str) -> int:
        with self._lock:
            return sum(1 for r in self.requests if r["path"] == path)

    def chat_bodies(self) -> list[dict]:
        with self._lock:
            return [r["body"] for r in self.requests if r["path"] == "/api/chat"]

    # -- answers ----------------------------------------------------------------------------
    def _send(self, h: BaseHTTPRequestHandler, status: int, payload: Any, ndjson: bool = False) -> None:
        if ndjson:
            data = "".join(json.dumps(p) + "\n" for p in payload).encode()
            ctype = "application/x-ndjson"
        else:
            data = json.dumps(payload).encode()
            ctype = "application/json; charset=utf-8"
        h.send_response(status)
        h.send_header("Content-Type", ctype)
        h.send_header("Content-Length", str(len(data)))
        h.send_header("Connection", "close")  # no idle keep-alive sockets left in client pools
        h.end_headers()
        try:
            h.wfile.write(data)
        except OSError:  # the client gave up (timeout)
            pass

    def _handle(self, h: BaseHTTPRequestHandler, method: str) -> None:
        length = int(h.headers.get("Content-Length") or 0)
        raw = h.rfile.read(length) if length else b""
        try:
            body = json.loads(raw) if raw else {}
        except ValueError:
            body = {"_raw": raw.decode("utf-8", "replace")}
        path = h.path.split("?")[0]
        with self._lock:
            self.requests.append({"method": method, "path": path, "body": body})
            mode = self.mode
            if path == "/api/chat" and self.script:
                mode = self.script.pop(0)
        if path == "/api/tags" and method == "GET":
            models = [m for m in self.models if not (mode == "no_model" and m.startswith("mistral"))]
            self._send(h, 200, {"models": [
                {"name": m, "model": m, "modified_at": "2024-06-01T00:00:00Z", "size": 4_100_000_000,
                 "digest": hashlib.sha256(m.encode()).hexdigest(),
                 "details": {"format": "gguf", "family": "llama", "parameter_size": "7B",
                             "quantization_level": "Q4_0"}} for m in models]})
        elif path == "/api/embed" and method == "POST":
            self._embed(h, body, mode)
        elif path == "/api/chat" and method == "POST":
            self._chat(h, body, mode)
        else:
            self._send(h, 404, {"error": f"{path} not found"})

    def _embed(self, h: BaseHTTPRequestHandler, body: dict, mode: str) -> None:
        model = body.get("model", "")
        if mode == "fail":
            return self._send(h, 500, {"error": "internal error"})
        if mode == "no_model" and not any(m.split(":")[0] == model.split(":")[0] for m in self.models):
            return self._send(h, 404, {"error": f'model "{model}" not found, try pulling it first'})
        inputs = body.get("input", [])
        if isinstance(inputs, str):
            inputs = [inputs]
        self._send(h, 200, {"model": model, "embeddings": [fake_embedding(str(t)) for t in inputs],
                            "total_duration": 1000, "load_duration": 100, "prompt_eval_count": len(inputs)})

    def _content(self, body: dict, mode: str) -> str:
        text = utterance_of(body)
        facts = self.facts
        if mode == "malformed":
            return MALFORMED_CONTENT
        if mode == "off_schema" and facts is None:
            facts = OFF_SCHEMA_FACTS
        if mode == "off_map" and facts is None:
            facts = OFF_MAP_FACTS
        if callable(facts):
            facts = facts(text)
        if isinstance(facts, str):
            return facts
        if isinstance(facts, dict):
            return json.dumps(facts)
        return json.dumps({"facts": list(facts or [])})

    def _chat(self, h: BaseHTTPRequestHandler, body: dict, mode: str) -> None:
        model = body.get("model", "")
        if mode == "fail":
            return self._send(h, 500, {"error": "llama runner process has terminated"})
        if mode == "no_model":
            return self._send(h, 404, {"error": f'model "{model}" not found, try pulling it first'})
        if mode == "slow":
            self._stop.wait(self.delay)
            if self._stop.is_set():
                return
        content = self._content(body, mode)
        now = datetime.now(timezone.utc).isoformat().replace("+00:00", "Z")
        done = {"model": model, "created_at": now, "message": {"role": "assistant", "content": ""},
                "done": True, "done_reason": "stop", "total_duration": 5_000_000, "load_duration": 1_000_000,
                "prompt_eval_count": 120, "prompt_eval_duration": 2_000_000, "eval_count": 40,
                "eval_duration": 2_000_000}
        if body.get("stream", True):
            pieces = [content[i:i + 16] for i in range(0, len(content), 16)] or [""]
            lines = [{"model": model, "created_at": now, "message": {"role": "assistant", "content": p},
                      "done": False} for p in pieces]
            self._send(h, 200, lines + [done], ndjson=True)
        else:
            self._send(h, 200, dict(done, message={"role": "assistant", "content": content}))
