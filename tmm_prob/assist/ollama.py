"""Relevance by a large language model served by Ollama (the paper's qwen2.5-32B rows).

Talks to the Ollama HTTP API (``POST /api/generate`` with ``stream: false``)
with the standard library only.  Three prompt styles
(:mod:`tmm_prob.assist.prompts`): ``list_cot`` asks once per query for the
relevant subset of all unaware objects; ``single_cot`` and ``single_binary``
ask once per object.  Replies are parsed as JSON / yes-no with a fallback; an
unreadable reply chooses nothing and is counted (``details["parse_failures"]``).
Scores are 1.0 (relevant) or 0.0; the threshold is not tuned.

Every request has a total deadline (``timeout_s`` bounds connect, send and
reading the whole reply, not each socket read, so a server that trickles bytes
cannot hold a call past it) and a cap on the reply size
(``max_response_bytes``).  A refused connection, a missed deadline, an
oversized reply, an HTTP error or a non-JSON response body raise
:class:`ReasonerError` with a message that says what to check — the client
never hangs.
"""

from __future__ import annotations

import http.client
import io
import json
import logging
import socket
import time
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ValidationError
from .activities import ActivityMap
from .prompts import PROMPT_STYLES, build_prompt, parse_bool_reply, parse_list_reply
from .reasoners import BaseReasoner, ReasonerError

__all__ = ["OllamaClient", "OllamaParams", "OllamaReasoner"]

log = logging.getLogger(__name__)

DEFAULT_MAX_RESPONSE_BYTES = 4 * 1024 * 1024
"""Default cap on an Ollama reply body, bytes (a 1024-token reply is a few kB)."""

_CHUNK_BYTES = 64 * 1024


def _check_max_response_bytes(value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValidationError(f"max_response_bytes must be a positive integer, got {value!r}")


class _DeadlineReader(io.RawIOBase):
    """The receiving side of a socket that refuses to read past a monotonic deadline.

    Before every ``recv`` the socket timeout is set to the time left, so no single
    read can outlast the deadline, and a read that starts after it raises
    :class:`TimeoutError` at once.
    """

    def __init__(self, sock: socket.socket, deadline: float) -> None:
        super().__init__()
        self._sock = sock
        self._deadline = deadline

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:  # type: ignore[override]
        remaining = self._deadline - time.monotonic()
        if remaining <= 0.0:
            raise TimeoutError("request deadline passed")
        self._sock.settimeout(remaining)
        return self._sock.recv_into(b)


class _DeadlineSocket:
    """Wraps a connected socket so that every send and receive ``http.client`` makes ends by ``deadline``.

    ``close`` is left to whoever opened the socket (:meth:`OllamaClient._post`).
    """

    def __init__(self, sock: socket.socket, deadline: float) -> None:
        self._sock = sock
        self._deadline = deadline

    def _arm(self) -> None:
        remaining = self._deadline - time.monotonic()
        if remaining <= 0.0:
            raise TimeoutError("request deadline passed")
        self._sock.settimeout(remaining)

    def sendall(self, data) -> None:
        self._arm()
        self._sock.sendall(data)

    def makefile(self, mode: str = "rb", *args: Any, **kwargs: Any) -> io.BufferedReader:
        if mode != "rb":
            raise ValueError(f"only mode 'rb' is supported, got {mode!r}")
        return io.BufferedReader(_DeadlineReader(self._sock, self._deadline))

    def close(self) -> None:
        """Nothing: ``http.client`` closes its socket while the reply is still read; the owner closes it."""

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


@dataclass(frozen=True)
class OllamaParams:
    """Parameters of :class:`OllamaReasoner`.

    Attributes
    ----------
    model : str
        Ollama model tag (the paper: qwen2.5 32B).
    style : {"list_cot", "single_cot", "single_binary"}
    url : str
        Base URL of the Ollama server.
    timeout_s : float
        Total seconds allowed per request: connect, send and reading the whole reply.
    temperature : float
    seed : int
        Passed to Ollama so that answers repeat.
    num_predict : int
        Maximum tokens generated per reply.
    max_response_bytes : int
        Largest reply body accepted, in bytes (default 4 MiB); a larger one is an error.
    """

    model: str = "qwen2.5:32b"
    style: str = "list_cot"
    url: str = "http://127.0.0.1:11434"
    timeout_s: float = 120.0
    temperature: float = 0.0
    seed: int = 0
    num_predict: int = 1024
    max_response_bytes: int = DEFAULT_MAX_RESPONSE_BYTES

    def __post_init__(self) -> None:
        if self.style not in PROMPT_STYLES:
            raise ValidationError(f"style must be one of {PROMPT_STYLES}, got {self.style!r}")
        if not isinstance(self.model, str) or not self.model:
            raise ValidationError(f"model must be a non-empty Ollama model tag, got {self.model!r}")
        if not (isinstance(self.url, str) and self.url.startswith(("http://", "https://"))):
            raise ValidationError(f"url must start with http:// or https://, got {self.url!r}")
        if not float(self.timeout_s) > 0.0:
            raise ValidationError(f"timeout_s must be > 0, got {self.timeout_s!r}")
        _check_max_response_bytes(self.max_response_bytes)


class OllamaClient:
    """A minimal client of ``POST /api/generate`` (non-streaming).

    Parameters
    ----------
    url : str
        Base URL of the server, ``http://`` or ``https://``.
    timeout_s : float
        Total deadline of one request, seconds: connect, send and reading the whole reply
        (the clock is checked before every socket read and the socket timeout is set to
        the time left).  Name resolution of the host is not covered.
    max_response_bytes : int
        Largest reply body accepted, bytes.

    Notes
    -----
    Talks to the server directly with :mod:`http.client`: no proxy and no redirects.
    """

    def __init__(self, url: str, timeout_s: float, max_response_bytes: int = DEFAULT_MAX_RESPONSE_BYTES) -> None:
        self.url = url.rstrip("/")
        self.timeout_s = float(timeout_s)
        if not self.timeout_s > 0.0:
            raise ValidationError(f"timeout_s must be > 0, got {timeout_s!r}")
        _check_max_response_bytes(max_response_bytes)
        self.max_response_bytes = max_response_bytes
        parts = urllib.parse.urlsplit(self.url)
        try:
            port = parts.port
        except ValueError:
            port = -1
        if parts.scheme not in ("http", "https") or not parts.hostname or port == -1:
            raise ValidationError(f"url must be http://HOST[:PORT] or https://HOST[:PORT], got {url!r}")
        self._parts = parts
        self._port = port if port is not None else (443 if parts.scheme == "https" else 80)

    def _timeout_error(self) -> ReasonerError:
        return ReasonerError(
            f"Ollama at {self.url} did not answer within {self.timeout_s:g} s "
            f"(timeout_s, the total deadline for connect, send and the whole reply)"
        )

    def _read_body(self, resp: http.client.HTTPResponse, limit: int, truncate: bool = False) -> bytes:
        """The reply body, read in chunks; more than ``limit`` bytes raises :class:`ReasonerError`
        (or, with ``truncate``, ends the read there)."""
        length = resp.getheader("Content-Length")
        if not truncate and length is not None and length.strip().isdigit() and int(length) > limit:
            raise ReasonerError(
                f"Ollama at {self.url} announced a {int(length)}-byte reply, over max_response_bytes={limit}"
            )
        chunks: list[bytes] = []
        size = 0
        while True:
            chunk = resp.read(min(_CHUNK_BYTES, limit + 1 - size))
            if not chunk:
                return b"".join(chunks)
            size += len(chunk)
            if size > limit and truncate:
                return b"".join(chunks + [chunk])[:limit]
            if size > limit:
                raise ReasonerError(f"Ollama at {self.url} sent a reply over max_response_bytes={limit} bytes")
            chunks.append(chunk)

    def _post(self, path: str, body: bytes) -> tuple[int, bytes]:
        """Status and body of one POST, all within the deadline."""
        deadline = time.monotonic() + self.timeout_s
        parts = self._parts
        cls = http.client.HTTPSConnection if parts.scheme == "https" else http.client.HTTPConnection
        conn = cls(parts.hostname, self._port, timeout=self.timeout_s)
        sock = None
        try:
            conn.connect()
            sock = conn.sock
            if time.monotonic() >= deadline:
                raise TimeoutError("request deadline passed")
            conn.sock = _DeadlineSocket(sock, deadline)
            prefix = parts.path.rstrip("/")
            conn.request("POST", f"{prefix}{path}", body=body, headers={"Content-Type": "application/json"})
            resp = conn.getresponse()
            if resp.status >= 400:
                return resp.status, self._read_body(resp, min(self.max_response_bytes, 4096), truncate=True)
            return resp.status, self._read_body(resp, self.max_response_bytes)
        finally:
            conn.close()
            if sock is not None:
                sock.close()

    def generate(self, model: str, prompt: str, options: dict[str, Any] | None = None) -> str:
        """The reply text of ``model`` to ``prompt``.

        Raises
        ------
        ReasonerError
            Connection refused, the deadline ``timeout_s`` missed, a reply over
            ``max_response_bytes``, an HTTP error, or a response that is not the expected JSON.
        """
        body = json.dumps({"model": model, "prompt": prompt, "stream": False, "options": options or {}}).encode()
        try:
            status, raw = self._post("/api/generate", body)
        except TimeoutError as exc:  # socket.timeout is TimeoutError
            raise self._timeout_error() from exc
        except ConnectionRefusedError as exc:
            raise ReasonerError(
                f"cannot reach Ollama at {self.url}: connection refused (is `ollama serve` running?)"
            ) from exc
        except (http.client.HTTPException, OSError) as exc:
            raise ReasonerError(f"connection to Ollama at {self.url} failed: {exc}") from exc
        if status >= 400:
            detail = raw.decode(errors="replace")[:300]
            raise ReasonerError(
                f"Ollama at {self.url} answered HTTP {status} for model {model!r}: {detail} "
                f"(is the model pulled? `ollama pull {model}`)"
            )
        try:
            data = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ReasonerError(f"Ollama at {self.url} returned a body that is not JSON: {raw[:200]!r}") from exc
        if not isinstance(data, dict) or not isinstance(data.get("response"), str):
            raise ReasonerError(f"Ollama at {self.url} returned JSON without a 'response' string: {str(data)[:200]}")
        return data["response"]


class OllamaReasoner(BaseReasoner):
    """Relevance by an LLM over the Ollama HTTP API, in one of the paper's three prompt styles."""

    name = "ollama"
    tunable = False

    def __init__(self, params: OllamaParams | None = None, activity_map: ActivityMap | None = None) -> None:
        self.params = OllamaParams() if params is None else params
        super().__init__(0.5, activity_map)
        self.name = f"ollama_{self.params.style}"
        self.client = OllamaClient(self.params.url, self.params.timeout_s, self.params.max_response_bytes)
        self._cache: dict[tuple[str, str], bool] = {}

    def _options(self) -> dict[str, Any]:
        p = self.params
        return {"temperature": p.temperature, "seed": p.seed, "num_predict": p.num_predict}

    def _ask(self, prompt: str) -> str:
        log.debug("ollama prompt: %s", prompt)
        return self.client.generate(self.params.model, prompt, self._options())

    def score_with_details(self, activity: str, objects: tuple[str, ...]) -> tuple[np.ndarray, dict[str, Any]]:
        uniq = list(dict.fromkeys(objects))
        names = {c: self.display(c) for c in uniq}
        calls = failures = 0
        replies: list[str] = []
        if self.params.style == "list_cot":
            reply = self._ask(build_prompt("list_cot", activity, [names[c] for c in uniq]))
            calls += 1
            replies.append(reply)
            chosen = parse_list_reply(reply, list(names.values()))
            if chosen is None:
                failures += 1
                chosen = set()
            decided = {c: names[c] in chosen for c in uniq}
        else:
            decided = {}
            for c in uniq:
                if (activity, c) in self._cache:
                    decided[c] = self._cache[(activity, c)]
                    continue
                reply = self._ask(build_prompt(self.params.style, activity, names[c]))
                calls += 1
                replies.append(reply)
                ans = parse_bool_reply(reply, first_word=self.params.style == "single_binary")
                if ans is None:
                    failures += 1
                    ans = False
                else:
                    self._cache[(activity, c)] = ans
                decided[c] = ans
        scores = np.array([1.0 if decided[c] else 0.0 for c in objects])
        return scores, {"llm_calls": calls, "parse_failures": failures, "replies": replies}

    def score(self, activity: str, objects: Sequence[str]) -> np.ndarray:
        """1.0 for the objects the LLM calls relevant, 0.0 otherwise."""
        return self.score_with_details(activity, tuple(objects))[0]
