"""A JSON-answering client for any OpenAI-compatible chat endpoint (GPT-4o, vLLM, Ollama).

Through the official `openai` client: the base URL, the model and the name of the
environment variable that holds the API key come from configuration (a YAML file and/or
GRAVMAD_LLM_* environment variables). Every answer must be one JSON object that the
caller's validator accepts (a schema check, never code that is run); an invalid answer is
sent back to the model with the error, within a bounded number of retries; transport
errors and timeouts are retried the same way. Valid answers are cached on disk, keyed by a
hash of the request (model, endpoint, messages, sampling), written atomically, so a run
can be repeated without the endpoint. The API key is never logged, cached or hashed.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, TypeVar

import openai
import yaml

from gravmad_core.fileio import atomic_write_bytes

log = logging.getLogger(__name__)
T = TypeVar("T")

ENV_PREFIX = "GRAVMAD_LLM_"
_NO_KEY = "no-key"  # local servers (vLLM, Ollama) accept any key; the client needs one


class LlmError(RuntimeError):
    """The endpoint gave no usable answer (transport, timeout, or invalid replies)."""


@dataclass(frozen=True)
class LlmConfig:
    """Where and how to ask. timeout_s: per request; max_retries: attempts after the first;
    cache_dir: answers cache (None: no cache); api_key_env: the variable holding the key."""

    base_url: str = "https://api.openai.com/v1"
    model: str = "gpt-4o"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 30.0
    max_retries: int = 2
    cache_dir: str | None = None
    temperature: float = 0.0
    max_tokens: int = 1024

    def __post_init__(self) -> None:
        if not re.match(r"^https?://", self.base_url):
            raise ValueError(f"base_url must be an http(s) URL, got {self.base_url!r}")
        if not self.model:
            raise ValueError("model must be set")
        if not 0 < self.timeout_s <= 600:
            raise ValueError(f"timeout_s must be in (0, 600], got {self.timeout_s}")
        if not 0 <= self.max_retries <= 10:
            raise ValueError(f"max_retries must be in 0..10, got {self.max_retries}")
        if not 0 < self.max_tokens <= 32768:
            raise ValueError(f"max_tokens must be in 1..32768, got {self.max_tokens}")

    @staticmethod
    def load(path: str | os.PathLike | None = None, env: Mapping[str, str] | None = None) -> LlmConfig:
        """Defaults, then the YAML file's keys (the field names), then GRAVMAD_LLM_<FIELD>
        environment variables. A file may name the key's variable, never hold the key."""
        env = os.environ if env is None else env
        values: dict[str, Any] = {}
        if path is not None:
            data = yaml.safe_load(Path(path).read_text()) or {}
            if not isinstance(data, dict):
                raise ValueError(f"{path}: expected a mapping of settings")
            if "api_key" in data:
                raise ValueError(f"{path}: do not store the API key in a file; set api_key_env to the "
                                 "name of an environment variable that holds it")
            values.update(data)
        known = {f.name: f.type for f in fields(LlmConfig)}
        for name in known:
            if ENV_PREFIX + name.upper() in env:
                values[name] = env[ENV_PREFIX + name.upper()]
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"unknown LLM settings {unknown}; known: {sorted(known)}")
        cfg = LlmConfig()
        for name, value in values.items():
            default = getattr(cfg, name)
            if isinstance(default, float) and not isinstance(value, bool):
                value = float(value)
            elif isinstance(default, int) and not isinstance(default, bool):
                value = int(value)
            cfg = replace(cfg, **{name: value})
        return cfg


def _strip_fences(text: str) -> str:
    """A JSON object sometimes comes wrapped in a ```json fence; take what is inside."""
    m = re.fullmatch(r"\s*```(?:json)?\s*(.*?)\s*```\s*", text, re.DOTALL)
    return m.group(1) if m else text


class LlmClient:
    """Asks for JSON answers, validates them, retries within bounds, caches on disk."""

    def __init__(self, config: LlmConfig, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        self.config = config
        # The key lives only inside the openai client; nothing here logs or stores it.
        self._client = openai.OpenAI(base_url=config.base_url, api_key=env.get(config.api_key_env) or _NO_KEY,
                                     timeout=config.timeout_s, max_retries=0)
        self.requests = 0  # HTTP requests sent (cache hits send none)

    def cache_key(self, messages: list[dict[str, Any]]) -> str:
        c = self.config
        request = {"base_url": c.base_url, "model": c.model, "temperature": c.temperature,
                   "max_tokens": c.max_tokens, "messages": messages}
        return hashlib.sha256(json.dumps(request, sort_keys=True, ensure_ascii=True).encode()).hexdigest()

    def complete(self, messages: list[dict[str, Any]], validate: Callable[[Any], T], purpose: str) -> T:
        """The validated answer to a chat (LlmError when none came within the retries).

        validate: parsed JSON -> result, raising ValueError with a reason for the model."""
        key = self.cache_key(messages)
        cached = self._cached(key)
        if cached is not None:
            try:
                return validate(json.loads(cached))
            except ValueError as e:
                log.warning("%s: ignoring a cached answer that no longer validates (%s)", purpose, e)
        chat = list(messages)
        last = "no attempt"
        for attempt in range(1 + self.config.max_retries):
            try:
                self.requests += 1
                reply = self._client.chat.completions.create(
                    model=self.config.model, messages=chat, temperature=self.config.temperature,
                    max_tokens=self.config.max_tokens, response_format={"type": "json_object"},
                )
                content = reply.choices[0].message.content or ""
            except openai.APITimeoutError:
                last = f"timed out after {self.config.timeout_s:g} s"
                log.warning("%s: attempt %d %s", purpose, attempt + 1, last)
                continue
            except openai.APIStatusError as e:
                last = f"HTTP {e.status_code} from the endpoint"
                log.warning("%s: attempt %d: %s", purpose, attempt + 1, last)
                if e.status_code in (400, 401, 403, 404, 422):
                    break  # the request itself is wrong: asking again cannot help
                continue
            except (openai.APIConnectionError, openai.APIResponseValidationError) as e:
                last = f"cannot reach or read the endpoint ({type(e).__name__})"
                log.warning("%s: attempt %d: %s", purpose, attempt + 1, last)
                continue
            except (IndexError, AttributeError):
                last = "the endpoint's reply has no message"
                continue
            try:
                data = json.loads(_strip_fences(content))
                result = validate(data)
            except ValueError as e:  # json.JSONDecodeError and schema errors are ValueErrors
                last = f"invalid answer: {_short(str(e))}"
                log.warning("%s: attempt %d: %s", purpose, attempt + 1, last)
                chat = chat + [
                    {"role": "assistant", "content": content[:4000]},
                    {"role": "user", "content": f"That answer is not valid: {_short(str(e))}. "
                                                "Answer again with one JSON object only, following the format."},
                ]
                continue
            self._store(key, content)
            return result
        raise LlmError(f"{purpose}: no usable answer from {self.config.model} at {self.config.base_url} "
                       f"after {attempt + 1} attempt(s): {last}")

    def _path(self, key: str) -> Path | None:
        return Path(self.config.cache_dir) / f"{key}.json" if self.config.cache_dir else None

    def _cached(self, key: str) -> str | None:
        path = self._path(key)
        if path is None or not path.exists():
            return None
        try:
            return json.loads(path.read_text())["content"]
        except (ValueError, KeyError, OSError):
            return None

    def _store(self, key: str, content: str) -> None:
        path = self._path(key)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        record = {"model": self.config.model, "base_url": self.config.base_url, "content": content}
        atomic_write_bytes(path, json.dumps(record, indent=1).encode())


def _short(text: str, limit: int = 300) -> str:
    return text if len(text) <= limit else text[:limit] + "..."
