"""The Ollama client and reasoner against a real HTTP server on 127.0.0.1 with canned replies."""

import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from tmm_prob.assist.ollama import OllamaParams, OllamaReasoner
from tmm_prob.assist.reasoners import ReasonerError
from tmm_prob.errors import ValidationError


class FakeOllama:
    """Serves POST /api/generate: each request pops the next canned (status, body, delay_s)."""

    def __init__(self):
        self.replies = []
        self.requests = []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep test output clean
                pass

            def do_POST(self):
                n = int(self.headers.get("Content-Length", 0))
                owner.requests.append((self.path, json.loads(self.rfile.read(n))))
                status, body, delay = owner.replies.pop(0) if owner.replies else (500, b"no canned reply", 0)
                if delay:
                    time.sleep(delay)
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def reply(self, text, status=200, delay=0.0):
        self.replies.append((status, json.dumps({"model": "m", "response": text, "done": True}).encode(), delay))

    def raw(self, body: bytes, status=200, delay=0.0):
        self.replies.append((status, body, delay))

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def fake():
    f = FakeOllama()
    yield f
    f.close()


def _reasoner(fake, style, activity_map, timeout_s=5.0):
    return OllamaReasoner(OllamaParams(model="qwen2.5:32b", style=style, url=fake.url, timeout_s=timeout_s),
                          activity_map)


def test_list_cot_parses_final_json_and_sends_the_request(fake, activity_map):
    fake.reply('The dishes need a sponge and the plates.\n{"relevant": ["washing sponge", "Plate"]}')
    sel = _reasoner(fake, "list_cot", activity_map).select(
        "washing the dishes", ["plate", "book", "washingsponge", "plate"])
    assert sel.mask.tolist() == [True, False, True, True]
    assert sel.details["parse_failures"] == 0 and sel.details["llm_calls"] == 1
    path, body = fake.requests[0]
    assert path == "/api/generate" and body["model"] == "qwen2.5:32b" and body["stream"] is False
    assert "washing the dishes" in body["prompt"] and "washing sponge" in body["prompt"]
    assert body["prompt"].count("plate") == 1  # duplicates are asked once
    assert body["options"]["temperature"] == 0.0


def test_single_styles_parse_yes_no_and_json(fake, activity_map):
    fake.reply("Yes.")
    fake.reply("no")
    sel = _reasoner(fake, "single_binary", activity_map).select("reading a book", ["book", "mug"])
    assert sel.mask.tolist() == [True, False] and sel.details["llm_calls"] == 2
    fake.reply('A frying pan is used to cook. So yes, it is needed.\n```json\n{"relevant": true}\n```')
    fake.reply("Not needed for cooking? Actually no.\n{\"relevant\": false}")
    sel = _reasoner(fake, "single_cot", activity_map).select("cooking a meal", ["fryingpan", "towel"])
    assert sel.mask.tolist() == [True, False]


def test_malformed_replies_fall_back_or_count_a_failure(fake, activity_map):
    r = _reasoner(fake, "list_cot", activity_map)
    fake.reply('Thinking...\n{"relevant": ["plate", "mug"\nAnswer: plate, mug')  # broken JSON, answer line
    sel = r.select("washing the dishes", ["plate", "mug", "book"])
    assert sel.mask.tolist() == [True, True, False] and sel.details["parse_failures"] == 0
    fake.reply("I am not sure what you mean.")
    sel = r.select("washing the dishes", ["plate", "mug", "book"])
    assert not sel.mask.any() and sel.details["parse_failures"] == 1
    fake.reply("Hmm.")
    sel = _reasoner(fake, "single_binary", activity_map).select("reading a book", ["book"])
    assert not sel.mask.any() and sel.details["parse_failures"] == 1


def test_body_that_is_not_json_is_a_clear_error(fake, activity_map):
    fake.raw(b"<html>proxy error</html>")
    with pytest.raises(ReasonerError, match="not JSON"):
        _reasoner(fake, "single_binary", activity_map).select("reading a book", ["book"])
    fake.raw(json.dumps({"error": "model 'qwen2.5:32b' not found"}).encode(), status=404)
    with pytest.raises(ReasonerError, match=r"HTTP 404.*ollama pull"):
        _reasoner(fake, "single_binary", activity_map).select("reading a book", ["book"])


def test_timeout_is_an_error_not_a_hang(fake, activity_map):
    fake.reply("yes", delay=3.0)
    t0 = time.monotonic()
    with pytest.raises(ReasonerError, match="did not answer within 0.3 s"):
        _reasoner(fake, "single_binary", activity_map, timeout_s=0.3).select("reading a book", ["book"])
    assert time.monotonic() - t0 < 2.0


def test_connection_refused_is_a_clear_error(activity_map):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    r = OllamaReasoner(OllamaParams(url=f"http://127.0.0.1:{port}", timeout_s=2.0), activity_map)
    t0 = time.monotonic()
    with pytest.raises(ReasonerError, match="connection refused.*ollama serve"):
        r.select("reading a book", ["book"])
    assert time.monotonic() - t0 < 2.0


class _ScriptedServer:
    """A local HTTP server whose POST handler is ``script(handler)``: it writes the reply itself."""

    def __init__(self, script):
        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                self.rfile.read(int(self.headers.get("Content-Length", 0)))
                try:
                    script(self)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up, as it should

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def scripted():
    servers = []

    def start(script):
        servers.append(_ScriptedServer(script))
        return servers[-1]

    yield start
    for s in servers:
        s.close()


def _trickle_body(h):
    body = json.dumps({"model": "m", "response": "yes " * 100, "done": True}).encode()
    h.send_response(200)
    h.send_header("Content-Type", "application/json")
    h.send_header("Content-Length", str(len(body)))
    h.end_headers()
    h.wfile.flush()
    for b in body:  # one byte every 0.2 s: each read is quick, the whole reply takes 80 s
        h.wfile.write(bytes([b]))
        h.wfile.flush()
        time.sleep(0.2)


def _trickle_headers(h):
    for b in b"HTTP/1.0 200 OK\r\nX-Slow: " + b"a" * 400:
        h.wfile.write(bytes([b]))
        h.wfile.flush()
        time.sleep(0.2)


@pytest.mark.parametrize("script", [_trickle_body, _trickle_headers], ids=["body", "headers"])
def test_timeout_is_a_total_deadline_not_a_per_read_timeout(scripted, activity_map, script):
    server = scripted(script)
    r = OllamaReasoner(OllamaParams(style="single_binary", url=server.url, timeout_s=1.0), activity_map)
    t0 = time.monotonic()
    with pytest.raises(ReasonerError, match=r"did not answer within 1 s \(timeout_s, the total deadline"):
        r.select("reading a book", ["book"])
    assert time.monotonic() - t0 < 2.0


def _big_reply(with_length):
    def script(h):
        body = json.dumps({"model": "m", "response": "x" * 5000, "done": True}).encode()
        h.send_response(200)
        h.send_header("Content-Type", "application/json")
        if with_length:
            h.send_header("Content-Length", str(len(body)))
        h.end_headers()  # without Content-Length, HTTP/1.0: the body runs until the server closes
        h.wfile.write(body)

    return script


@pytest.mark.parametrize("with_length", [True, False], ids=["content-length", "close-delimited"])
def test_reply_over_max_response_bytes_is_an_error(scripted, activity_map, with_length):
    server = scripted(_big_reply(with_length))
    r = OllamaReasoner(OllamaParams(style="single_binary", url=server.url, timeout_s=5.0, max_response_bytes=1000),
                       activity_map)
    with pytest.raises(ReasonerError, match=r"over max_response_bytes=1000"):
        r.select("reading a book", ["book"])
    ok = OllamaReasoner(OllamaParams(style="single_binary", url=server.url, timeout_s=5.0), activity_map)
    assert ok.select("reading a book", ["book"]).details["parse_failures"] == 1  # "xxx…" is no yes/no, but is read


@pytest.mark.parametrize("value", [0, -1, 1.5, True, "4096"])
def test_max_response_bytes_is_validated(value):
    with pytest.raises(ValidationError, match="max_response_bytes must be a positive integer"):
        OllamaParams(max_response_bytes=value)
