"""Relevance by a large language model served by Ollama (the paper's qwen2.5-32B rows).

Talks to the Ollama HTTP API (``POST /api/generate`` with ``stream: false``)
with the standard library only.  Three prompt styles
(:mod:`tmm_prob.assist.prompts`): ``list_cot`` asks once per query for the
relevant subset of all unaware objects; ``single_cot`` and ``single_binary``
ask once per object.  Replies are parsed as JSON / yes-no with a fallback; an
unreadable reply chooses nothing and is counted (``details["parse_failures"]``).
Scores are 1.0 (relevant) or 0.0; the threshold is not tuned.

Every request has a timeout; a refused connection, a timeout, an HTTP error
or a non-JSON response body raise :class:`ReasonerError` with a message that
says what to check — the client never hangs.
"""

from __future__ import annotations

import json
import logging
import socket
import urllib.error
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ValidationError
from .activities import ActivityMap
from .prompts import PROMPT_STYLES, build_prompt, parse_bool_reply, parse_list_reply
from .reasoners import BaseReasoner, ReasonerError

__all__ = ["OllamaParams", "OllamaReasoner", "OllamaClient"]

log = logging.getLogger(__name__)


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
        Seconds allowed per request (connect and each read).
    temperature : float
    seed : int
        Passed to Ollama so that answers repeat.
    num_predict : int
        Maximum tokens generated per reply.
    """

    model: str = "qwen2.5:32b"
    style: str = "list_cot"
    url: str = "http://127.0.0.1:11434"
    timeout_s: float = 120.0
    temperature: float = 0.0
    seed: int = 0
    num_predict: int = 1024

    def __post_init__(self) -> None:
        if self.style not in PROMPT_STYLES:
            raise ValidationError(f"style must be one of {PROMPT_STYLES}, got {self.style!r}")
        if not isinstance(self.model, str) or not self.model:
            raise ValidationError(f"model must be a non-empty Ollama model tag, got {self.model!r}")
        if not (isinstance(self.url, str) and self.url.startswith(("http://", "https://"))):
            raise ValidationError(f"url must start with http:// or https://, got {self.url!r}")
        if not float(self.timeout_s) > 0.0:
            raise ValidationError(f"timeout_s must be > 0, got {self.timeout_s!r}")


class OllamaClient:
    """A minimal client of ``POST /api/generate`` (non-streaming)."""

    def __init__(self, url: str, timeout_s: float) -> None:
        self.url = url.rstrip("/")
        self.timeout_s = float(timeout_s)

    def generate(self, model: str, prompt: str, options: dict[str, Any] | None = None) -> str:
        """The reply text of ``model`` to ``prompt``.

        Raises
        ------
        ReasonerError
            Connection refused, timeout, HTTP error, or a response that is not the expected JSON.
        """
        body = json.dumps({"model": model, "prompt": prompt, "stream": False, "options": options or {}}).encode()
        req = urllib.request.Request(
            f"{self.url}/api/generate", data=body, headers={"Content-Type": "application/json"}, method="POST"
        )
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                raw = resp.read()
        except urllib.error.HTTPError as exc:
            detail = exc.read().decode(errors="replace")[:300]
            raise ReasonerError(
                f"Ollama at {self.url} answered HTTP {exc.code} for model {model!r}: {detail} "
                f"(is the model pulled? `ollama pull {model}`)"
            ) from exc
        except urllib.error.URLError as exc:
            reason = exc.reason
            if isinstance(reason, (TimeoutError, socket.timeout)):
                raise ReasonerError(f"Ollama at {self.url} did not answer within {self.timeout_s:g} s") from exc
            if isinstance(reason, ConnectionRefusedError):
                raise ReasonerError(
                    f"cannot reach Ollama at {self.url}: connection refused (is `ollama serve` running?)"
                ) from exc
            raise ReasonerError(f"cannot reach Ollama at {self.url}: {reason}") from exc
        except (TimeoutError, socket.timeout) as exc:
            raise ReasonerError(f"Ollama at {self.url} did not answer within {self.timeout_s:g} s") from exc
        except ConnectionError as exc:
            raise ReasonerError(f"connection to Ollama at {self.url} failed: {exc}") from exc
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
        self.client = OllamaClient(self.params.url, self.params.timeout_s)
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
