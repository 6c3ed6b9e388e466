"""The `llm` informant against a loopback HTTP server that speaks Ollama's API (/api/chat,
/api/tags), through the real `ollama` client."""

import json
import socket
import string
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest
from gymnasium import spaces

import informants
from informants import MAX_UTTERANCE, InformantError
from sar_pz import scenarios

TEXT = spaces.Text(max_length=MAX_UTTERANCE, min_length=0, charset=string.printable)
PAPER = scenarios.load("paper")
Z = 2


class FakeOllama(ThreadingHTTPServer):
    """Answers like `ollama serve`: GET /api/tags lists `models`; POST /api/chat (non-streaming)
    replies with `reply` after `delay` seconds, or with HTTP `status` and an error body."""

    daemon_threads = True
    block_on_close = False

    def __init__(self, reply="", status=200, delay=0.0, models=("mistral:latest",)):
        super().__init__(("127.0.0.1", 0), _Handler)
        self.reply, self.status, self.delay, self.models = reply, status, delay, models
        self.requests: list[tuple[str, str, dict | None]] = []
        self.release = threading.Event()
        self.thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)

    @property
    def url(self):
        return f"http://127.0.0.1:{self.server_address[1]}"

    def handle_error(self, request, client_address):  # a client that gave up (time-out test)
        pass


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):
        pass

    def _send(self, status, body):
        data = json.dumps(body).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json; charset=utf-8")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_GET(self):
        self.server.requests.append(("GET", self.path, None))
        if self.path != "/api/tags":
            return self._send(404, {"error": "not found"})
        self._send(200, {"models": [
            {"name": m, "model": m, "modified_at": "2024-05-01T10:00:00.000000000Z", "size": 4109865159,
             "digest": "f974a74358d62a017b37c6f424fcdf2744ca02926c4f952513ddf474b2fa5091",
             "details": {"parent_model": "", "format": "gguf", "family": "llama", "families": ["llama"],
                         "parameter_size": "7.2B", "quantization_level": "Q4_0"}}
            for m in self.server.models]})

    def do_POST(self):
        length = int(self.headers.get("Content-Length", 0))
        body = json.loads(self.rfile.read(length) or b"{}")
        self.server.requests.append(("POST", self.path, body))
        if self.path != "/api/chat":
            return self._send(404, {"error": "not found"})
        if self.server.delay:
            self.server.release.wait(self.server.delay)
        if self.server.status != 200:
            return self._send(self.server.status, {"error": "model runner has unexpectedly stopped"})
        if not any(body.get("model") in (m, m.split(":")[0]) for m in self.server.models):
            return self._send(404, {"error": f"model '{body.get('model')}' not found"})
        self._send(200, {
            "model": body["model"], "created_at": "2024-05-01T10:00:01.123456789Z",
            "message": {"role": "assistant", "content": self.server.reply},
            "done_reason": "stop", "done": True, "total_duration": 4883583458, "load_duration": 1334875,
            "prompt_eval_count": 26, "prompt_eval_duration": 342546000, "eval_count": 282,
            "eval_duration": 4535599000,
        })


CREATED = []


@pytest.fixture(autouse=True)
def close_clients():
    yield
    while CREATED:
        CREATED.pop().close()


@pytest.fixture
def server():
    started = []

    def start(**kw):
        s = FakeOllama(**kw)
        s.thread.start()
        started.append(s)
        return s

    yield start
    for s in started:
        s.release.set()
        s.shutdown()
        s.server_close()


def asked(flag=True, t=0):
    return {"asked": np.array([1 if flag else 0], np.int8), "time": np.array([t], np.int64)}


def llm(host, seed=0, **kw):
    inf = informants.create("llm", host=host, **kw)
    inf.attach(PAPER, Z)
    inf.reset(seed=seed)
    CREATED.append(inf)
    return inf


def test_llm_speaks_the_models_reply_and_said_is_what_it_mentions(server):
    s = server(reply="Listen!\n There's a FIRE at the Train Station, and someone hurt at the hospital.\t\u2014 Also "
                     "the shopping mall is safe.")
    inf = llm(s.url, seed=3, temperature=0.2)
    assert inf.act(asked(False)) == ""
    assert s.requests == []  # silent when not asked: no request
    text = inf.act(asked(True))
    assert text == ("Listen! There's a FIRE at the Train Station, and someone hurt at the hospital. Also the "
                    "shopping mall is safe.")
    assert TEXT.contains(text)
    # the facts it was asked to express that the reply names (by name or alias), in the order spoken
    assert inf.said == [
        {"location": "train station", "cell": [5, 6], "category": "hazard"},
        {"location": "hospital", "cell": [0, 3], "category": "victim"},
        {"location": "mall", "cell": [4, 1], "category": "poi"},
    ]
    # what went over the wire: a tags check, then one non-streaming chat request
    (m1, p1, _), (m2, p2, body) = s.requests
    assert (m1, p1, m2, p2) == ("GET", "/api/tags", "POST", "/api/chat")
    assert body["model"] == "mistral" and body["stream"] is False
    assert body["options"]["temperature"] == 0.2 and isinstance(body["options"]["seed"], int)
    roles = [m["role"] for m in body["messages"]]
    assert roles == ["system", "user"]
    prompt = body["messages"][1]["content"]
    for place in ("hospital", "train station", "bank", "mall", "school", "restaurant", "shop", "bakery",
                  "petrol station"):
        assert f"the {place}" in prompt
    assert "a fire at the train station" in prompt and "intense heat at the bakery" in prompt
    inf.act(asked(True))
    assert [r[1] for r in s.requests] == ["/api/tags", "/api/chat", "/api/chat"]  # tags checked once


def test_llm_seeded_requests_repeat(server):
    s = server(reply="The bank is on fire.")
    seeds = []
    for _ in range(2):
        inf = llm(s.url, seed=42)
        inf.act(asked())
        inf.act(asked())
        seeds.append([b["options"]["seed"] for m, p, b in s.requests if p == "/api/chat"][-2:])
    assert seeds[0] == seeds[1]
    other = llm(s.url, seed=43)
    other.act(asked())
    assert s.requests[-1][2]["options"]["seed"] != seeds[0][0]


def test_llm_reply_is_cleaned_and_cut(server):
    s = server(reply="caf\u00e9 \u00bb " + "x" * (MAX_UTTERANCE + 100))
    text = llm(s.url).act(asked())
    assert TEXT.contains(text) and len(text) == MAX_UTTERANCE and text.startswith("caf  x") is False
    assert text.startswith("caf x")


def test_llm_uses_ollama_host_when_no_host_is_given(server, monkeypatch):
    s = server(reply="Nobody told me anything.")
    monkeypatch.setenv("OLLAMA_HOST", s.url)
    inf = llm(None)
    assert inf.act(asked()) == "Nobody told me anything." and inf.said == []
    assert inf.address == s.url


def test_llm_in_the_env(server):
    from sar_pz import sar_v0
    from sar_pz.scripted_robot import ShortestPathRobot

    s = server(reply="Fire at the bank and at the train station! Go round them.")
    env = sar_v0.scripted_env(scenario=PAPER, informants={Z: llm(s.url)})
    env.reset(seed=0)
    robot = ShortestPathRobot(PAPER)
    heard, truth = [], []
    for agent in env.agent_iter(200):
        o, _, term, trunc, info = env.last()
        if o["utterance"]:
            heard.append((int(o["speaker"]), o["utterance"]))
        truth += info.get("ground_truth", [])
        env.step(None if term or trunc else robot.act(o))
    assert heard == [(Z + 1, "Fire at the bank and at the train station! Go round them.")]
    assert truth == [{"speaker": "informant_2", "text": heard[0][1], "cycle": truth[0]["cycle"], "facts": [
        {"location": "bank", "cell": [6, 5], "category": "hazard"},
        {"location": "train station", "cell": [5, 6], "category": "hazard"}]}]


def closed_port():
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    return port


def test_llm_no_server_is_a_clear_error():
    host = f"http://127.0.0.1:{closed_port()}"
    inf = llm(host)
    with pytest.raises(InformantError, match=r"no Ollama server is reachable at http://127\.0\.0\.1:\d+") as err:
        inf.act(asked())
    assert "ollama serve" in str(err.value) and "ollama pull mistral" in str(err.value)
    assert isinstance(err.value, RuntimeError)
    assert inf.act(asked(False)) == ""  # not asked: no request, no error


def test_llm_http_500_is_a_clear_error(server):
    s = server(status=500)
    with pytest.raises(InformantError, match=r"answered HTTP 500: model runner has unexpectedly stopped"):
        llm(s.url).act(asked())


def test_llm_missing_model_is_a_clear_error(server):
    s = server(models=("llama3:latest",))
    with pytest.raises(InformantError, match=r"model 'mistral' is not available.*ollama pull mistral"):
        llm(s.url).act(asked())
    assert llm(s.url, model="llama3") is not None


def test_llm_slow_reply_beyond_the_timeout_is_a_clear_error(server):
    s = server(reply="too late", delay=5.0)
    inf = llm(s.url, timeout=0.3)
    start = time.monotonic()
    with pytest.raises(InformantError, match=r"did not answer within 0\.3 s"):
        inf.act(asked())
    assert time.monotonic() - start < 3


def test_llm_import_is_lazy():
    import subprocess
    import sys

    code = "import sys, informants; informants.create('llm'); print('ollama' in sys.modules, 'httpx' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
