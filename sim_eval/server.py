"""Policy server: one policy process shared by many simulator workers (ZeroMQ REQ/REP, as GR00T's service).

    python -m sim_eval.server policy=<checkpoint dir> port=5555 [host=127.0.0.1] [token=...]

Request: msgpack ``{"endpoint": name, "data": {...}, "token": "..."}`` (token only where the server has
one); reply ``{"ok": true, "result": ...}`` or ``{"ok": false, "error": "<one line>", "error_id": "E…"}``
(the traceback goes to the server's log under that id, never to the client). Endpoints: ``ping`` (policy
metadata, declared features, limits), ``get_action`` (one observation [+ ``seed``] -> ``{"actions": (H,
13), "infer_ms", "batch"}``), ``reset``, ``shutdown`` (alias ``kill``; refused unless
``allow_shutdown=true``). Every observation is checked against the policy's declared features
(``sim_eval.features``) and every action chunk for finiteness before it is sent. numpy arrays travel as
``{"__ndarray__": true, "dtype", "shape", "data": bytes}`` (plain numeric/bool dtypes only). Bound to
127.0.0.1 unless told; any other address needs a shared-secret token. Requests per client are rate limited
and ZeroMQ's per-client queue is bounded, so a flood costs neither memory nor other clients' service.
``PolicyClient`` implements the policy interface over this protocol, so the loop uses it unchanged.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import os
import sys
import threading
import time
import uuid
from collections import OrderedDict
from typing import Any

import msgpack
import numpy as np
import zmq

from .features import (
    ActionError,
    ObservationError,
    check_actions,
    check_seed,
    describe,
    policy_features,
    validate_observation,
)

ALLOWED_DTYPES = frozenset(
    {"bool", "uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "float16", "float32"}
    | {"float64"}
)
ENDPOINTS = ("ping", "get_action", "reset", "shutdown", "kill")
TOKEN_ENV = "SIM_EVAL_SERVER_TOKEN"  # where PolicyClient (and policy=tcp://...) finds the token
MIN_TOKEN_CHARS = 16
MAX_ERROR_CHARS = 300
log = logging.getLogger("sim_eval.server")


class ProtocolError(ValueError):
    """A request the server cannot serve; its message goes back to the client."""


def _encode_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        arr = np.ascontiguousarray(obj)
        if arr.dtype.name not in ALLOWED_DTYPES:
            raise TypeError(f"cannot send arrays of dtype {arr.dtype}")
        return {"__ndarray__": True, "dtype": arr.dtype.name, "shape": list(arr.shape), "data": arr.tobytes()}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__}")


def _decode_hook(obj: dict) -> Any:
    if obj.get("__ndarray__") is True:
        dtype, shape, data = obj.get("dtype"), obj.get("shape"), obj.get("data")
        if dtype not in ALLOWED_DTYPES:
            raise ProtocolError(
                f"array dtype {dtype!r} not allowed; allowed: {', '.join(sorted(ALLOWED_DTYPES))}"
            )
        if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
            raise ProtocolError(f"bad array shape {shape!r}")
        if not isinstance(data, bytes):
            raise ProtocolError("array data must be bytes")
        expected = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
        if len(data) != expected:
            raise ProtocolError(f"array of {dtype}{tuple(shape)} needs {expected} bytes, got {len(data)}")
        return np.frombuffer(data, dtype=dtype).reshape(shape).copy()
    return obj


def packb(obj: Any) -> bytes:
    return msgpack.packb(obj, default=_encode_default, use_bin_type=True)


def unpackb(data: bytes) -> Any:
    return msgpack.unpackb(data, object_hook=_decode_hook, raw=False, strict_map_key=True)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a hostname or "*": could be anything


def check_bind(host: str, token: str | None) -> None:
    """A non-loopback bind needs a shared secret of at least ``MIN_TOKEN_CHARS`` characters."""
    if token is not None and len(token) < MIN_TOKEN_CHARS:
        raise ValueError(f"token must have at least {MIN_TOKEN_CHARS} characters, got {len(token)}")
    if not is_loopback(host) and not token:
        raise ValueError(
            f"binding to {host} (not loopback) needs token=<shared secret, >= {MIN_TOKEN_CHARS} chars> "
            f"(clients pass it as {TOKEN_ENV})"
        )


def policy_metadata(policy: Any) -> dict[str, Any]:
    return {
        "control_mode": str(getattr(policy, "control_mode", "chunk")),
        "chunk_size": int(getattr(policy, "chunk_size", 16)),
        "policy_class": type(policy).__name__,
        "action_dim": 13,
    }


def predict_many(
    policy: Any, observations: list[dict], seeds: list[int | None] | None = None
) -> list[np.ndarray]:
    """Chunks for several observations, in one batched forward pass where the policy allows it.

    A policy may offer ``predict_action_chunks(list) -> (B, H, 13)``; a u0 ``BasePolicy`` is batched
    through its own pieces (``u0.processor.to_batch`` per observation, ``sample_actions``, the normaliser),
    exactly as its ``predict_action_chunk`` does for one. Anything else is called once per observation.
    Seeded requests (a trial's sampling noise) are run one by one with their seed: one generator cannot
    give each member of a batch its own noise.
    """
    from .policies import no_autograd

    with no_autograd():
        return _predict_many(policy, observations, seeds or [None] * len(observations))


def _predict_many(policy: Any, observations: list[dict], seeds: list[int | None]) -> list[np.ndarray]:
    if any(s is not None for s in seeds):
        from .policies import predict_seeded

        pairs = zip(observations, seeds, strict=True)
        return [np.asarray(predict_seeded(policy, o, s), np.float32) for o, s in pairs]
    if len(observations) > 1 and hasattr(policy, "predict_action_chunks"):
        return list(np.asarray(policy.predict_action_chunks(observations), np.float32))
    if len(observations) > 1 and all(
        hasattr(policy, a) for a in ("sample_actions", "normalizer", "action_key")
    ):
        import torch

        from u0.processor import to_batch

        batches = [to_batch(o) for o in observations]
        merged: dict[str, Any] = {}
        for key, first in batches[0].items():
            if isinstance(first, torch.Tensor):
                merged[key] = torch.cat([b[key] for b in batches])
            else:
                merged[key] = [x for b in batches for x in b[key]]
        with torch.no_grad():
            actions = policy.normalizer.unnormalize(policy.action_key, policy.sample_actions(merged).float())
        return list(actions.cpu().numpy().astype(np.float32))
    return [np.asarray(policy.predict_action_chunk(o), np.float32) for o in observations]


class _RateLimiter:
    """Token bucket per client identity (at most ``max_clients`` tracked, least recent dropped)."""

    def __init__(self, rate: float, max_clients: int = 4096):
        self.rate = float(rate)
        self.max_clients = max_clients
        self._buckets: OrderedDict[bytes, tuple[float, float]] = OrderedDict()

    def allow(self, client: bytes) -> bool:
        if self.rate <= 0:
            return True
        now = time.monotonic()
        tokens, last = self._buckets.pop(client, (self.rate, now))
        tokens = min(self.rate, tokens + (now - last) * self.rate)
        ok = tokens >= 1.0
        self._buckets[client] = (tokens - 1.0 if ok else tokens, now)
        while len(self._buckets) > self.max_clients:
            self._buckets.popitem(last=False)
        return ok


class PolicyServer:
    """Serves ``policy`` on ``tcp://host:port`` until ``stop()``, an allowed shutdown, or ``max_requests``.

    A ROUTER socket (REQ clients need nothing else): every ``get_action`` request waiting when the server
    turns to its queue — at most ``max_batch`` — is answered from one batched inference, so N simulator
    workers cost far fewer than N forward passes. If a batch fails, its requests are retried one by one
    so that one bad observation gets the error and the others their actions. An ``async`` policy is run
    one observation at a time, so each reply's ``infer_ms`` is that observation's own inference time
    (the latency the async loop applies) and serving does not change its score.

    Limits: a request over ``max_request_mb`` gets an error reply (up to a hard cap of
    ``max(4 × limit, 256 MiB)``, above which ZeroMQ drops the connection; ``PolicyClient`` refuses such a
    request before sending, knowing the limit from ``ping``); at most ``max_queue`` requests wait per
    client inside ZeroMQ (then TCP back-pressure); each client gets at most ``max_rate`` requests/s
    (token bucket, burst ``max_rate``), more get an immediate error reply without inference.
    """

    def __init__(
        self,
        policy: Any,
        host: str = "127.0.0.1",
        port: int = 5555,
        max_request_mb: float = 64.0,
        max_batch: int = 32,
        *,
        token: str | None = None,
        allow_shutdown: bool = False,
        max_queue: int = 64,
        max_rate: float = 1000.0,
    ):
        if getattr(policy, "needs_ground_truth", False):
            raise ValueError("a ground-truth (expert) policy needs the env and cannot be served")
        check_bind(host, token or None)
        self.policy = policy
        self.features = policy_features(policy)
        self.token = token or None
        self.allow_shutdown = bool(allow_shutdown)
        self.max_request_bytes = int(max_request_mb * 2**20)
        self.hard_limit_bytes = max(4 * self.max_request_bytes, 256 * 2**20)
        self.max_batch = 1 if getattr(policy, "control_mode", "chunk") == "async" else max(1, int(max_batch))
        self.max_queue = max(1, int(max_queue))
        self._rate = _RateLimiter(max_rate)
        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.ROUTER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.MAXMSGSIZE, self.hard_limit_bytes)
        self._sock.setsockopt(zmq.RCVHWM, self.max_queue)
        self._sock.setsockopt(zmq.SNDHWM, self.max_queue)
        if port == 0:  # any free port (tests, in-process servers)
            port = self._sock.bind_to_random_port(f"tcp://{host}")
        else:
            self._sock.bind(f"tcp://{host}:{port}")
        self.port = port
        self.address = f"tcp://{host}:{port}"
        self._stop = threading.Event()
        self.requests = 0
        self.errors = 0
        self.infer_s = 0.0
        self.batch_sizes: list[int] = []  # of every get_action inference, for tests and benchmarks

    def stop(self) -> None:
        self._stop.set()

    def metadata(self) -> dict[str, Any]:
        return {
            **policy_metadata(self.policy),
            "features": describe(self.features),
            "max_request_bytes": self.max_request_bytes,
            "auth": self.token is not None,
            "allow_shutdown": self.allow_shutdown,
        }

    def _parse(self, message: bytes) -> tuple[str, dict]:
        if len(message) > self.max_request_bytes:
            raise ProtocolError(
                f"request of {len(message)} bytes exceeds the {self.max_request_bytes}-byte limit "
                "(max_request_mb)"
            )
        try:
            request = unpackb(message)
        except ProtocolError:
            raise
        except Exception as err:
            raise ProtocolError(f"request is not valid msgpack: {type(err).__name__}: {err}") from None
        if not isinstance(request, dict) or not isinstance(request.get("endpoint"), str):
            raise ProtocolError('request must be a map with a string "endpoint"')
        if self.token is not None:
            given = request.get("token")
            if not isinstance(given, str) or not hmac.compare_digest(given.encode(), self.token.encode()):
                raise ProtocolError(f"unauthorised: missing or wrong token (clients set {TOKEN_ENV})")
        endpoint, data = request["endpoint"], request.get("data") or {}
        if not isinstance(data, dict):
            raise ProtocolError('"data" must be a map')
        if endpoint not in ENDPOINTS:
            raise ProtocolError(f"unknown endpoint {endpoint!r}; valid: {', '.join(ENDPOINTS)}")
        return endpoint, data

    def _error(self, err: BaseException, expected: bool) -> dict[str, Any]:
        """A short reply with an id; the full story (traceback for unexpected errors) only in the log."""
        self.errors += 1
        error_id = "E" + uuid.uuid4().hex[:10]
        text = str(err) if expected else f"{type(err).__name__}: {err}"
        text = " ".join(text.split())  # one line
        if len(text) > MAX_ERROR_CHARS:
            text = text[: MAX_ERROR_CHARS - 1] + "…"
        if expected:
            log.warning("%s: %s", error_id, text)
        else:
            log.error("%s: policy failed: %s", error_id, text, exc_info=(type(err), err, err.__traceback__))
        return {"ok": False, "error": text, "error_id": error_id}

    def _infer(self, items: list[tuple[int, dict, int | None]], replies: list) -> None:
        t0 = time.perf_counter()
        try:
            chunks = [
                check_actions(c)
                for c in predict_many(self.policy, [o for _, o, _ in items], [s for *_, s in items])
            ]
        except Exception:
            if len(items) == 1:
                raise
            for item in items:  # isolate the observation that failed
                try:
                    self._infer([item], replies)
                except ActionError as err:
                    replies[item[0]] = self._error(err, expected=True)
                except Exception as err:
                    replies[item[0]] = self._error(err, expected=False)
            return
        ms = 1000 * (time.perf_counter() - t0)
        self.infer_s += ms / 1000
        self.batch_sizes.append(len(items))
        for (i, _, _), chunk in zip(items, chunks, strict=True):
            replies[i] = {"ok": True, "result": {"actions": chunk, "infer_ms": ms, "batch": len(items)}}

    def handle_many(self, messages: list[bytes], clients: list[bytes] | None = None) -> list[dict[str, Any]]:
        """Requests -> replies, in order (never raises); the ``get_action`` ones share inferences."""
        replies: list[dict[str, Any] | None] = [None] * len(messages)
        infer: list[tuple[int, dict, int | None]] = []
        for i, message in enumerate(messages):
            try:
                if clients is not None and not self._rate.allow(clients[i]):
                    raise ProtocolError(
                        f"rate limit: more than {self._rate.rate:g} requests/s from this client"
                    )
                endpoint, data = self._parse(message)
                if endpoint == "get_action":
                    infer.append((i, validate_observation(data, self.features), check_seed(data)))
                elif endpoint == "ping":
                    replies[i] = {"ok": True, "result": self.metadata()}
                elif endpoint == "reset":
                    self.policy.reset()
                    replies[i] = {"ok": True, "result": {}}
                elif not self.allow_shutdown:
                    raise ProtocolError(
                        f"{endpoint} refused: the server was started without allow_shutdown=true"
                    )
                else:
                    log.warning("shutdown requested by a client")
                    self._stop.set()
                    replies[i] = {"ok": True, "result": {}}
            except (ProtocolError, ObservationError) as err:
                replies[i] = self._error(err, expected=True)
            except Exception as err:
                replies[i] = self._error(err, expected=False)
        for start in range(0, len(infer), self.max_batch):
            items = infer[start : start + self.max_batch]
            try:
                self._infer(items, replies)
            except ActionError as err:
                replies[items[0][0]] = self._error(err, expected=True)
            except Exception as err:
                replies[items[0][0]] = self._error(err, expected=False)
        return replies  # type: ignore[return-value]

    def handle(self, message: bytes) -> dict[str, Any]:
        """One request -> one reply dict (never raises)."""
        return self.handle_many([message])[0]

    def _drain(self) -> list[list[bytes]]:
        frames = []
        while len(frames) < self.max_batch:
            try:
                frames.append(self._sock.recv_multipart(zmq.NOBLOCK))
            except zmq.Again:
                break
        return frames

    def serve(self, max_requests: int | None = None, poll_ms: int = 100) -> None:
        poller = zmq.Poller()
        poller.register(self._sock, zmq.POLLIN)
        try:
            while not self._stop.is_set() and (max_requests is None or self.requests < max_requests):
                if not dict(poller.poll(poll_ms)):
                    continue
                envelopes, messages = [], []
                for frames in self._drain():
                    if len(frames) < 2:  # not a REQ/DEALER envelope: nobody to answer
                        continue
                    envelopes.append(frames[:-1])  # identity (+ REQ's empty delimiter)
                    messages.append(frames[-1])
                self.requests += len(messages)
                replies = self.handle_many(messages, [e[0] for e in envelopes])
                for envelope, reply in zip(envelopes, replies, strict=True):
                    try:
                        payload = packb(reply)
                    except TypeError as err:  # an unencodable result: still answer
                        payload = packb(self._error(err, expected=False))
                    try:
                        self._sock.send_multipart([*envelope, payload], zmq.NOBLOCK)
                    except zmq.Again:  # that client stopped reading; its queue is full
                        log.warning(
                            "reply dropped: a client's send queue is full (max_queue=%d)", self.max_queue
                        )
        finally:
            self._sock.close(0)


class PolicyClient:
    """The policy interface over a ``PolicyServer``: ``predict_action_chunk`` is remote, the queue local.

    ``select_action``'s queue lives here, one per client, so many workers can share one server. Timeouts
    rebuild the REQ socket (a REQ that missed its reply is stuck otherwise) and raise ``TimeoutError``.
    After each ``predict_action_chunk``, ``last_infer_s`` is the server's inference time for it and
    ``last_queue_s`` the rest of the round trip (waiting behind other clients, transport): the async loop
    applies the first as latency and reports the second separately.
    """

    def __init__(
        self, address: str = "tcp://127.0.0.1:5555", timeout_s: float = 60.0, token: str | None = None
    ):
        self.address = address
        self.timeout_ms = int(timeout_s * 1000)
        self.token = token if token is not None else (os.environ.get(TOKEN_ENV) or None)
        self._ctx = zmq.Context.instance()
        self._sock = None
        self._queue: list[np.ndarray] = []
        self.max_request_bytes: int | None = None
        self.last_infer_s: float | None = None
        self.last_queue_s: float | None = None
        deadline = time.monotonic() + timeout_s
        while True:  # the server may still be loading its model: retry pings until the deadline
            try:
                meta = self.call("ping", timeout_ms=min(self.timeout_ms, 2000))
                break
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise TimeoutError(
                        f"no policy server answered at {address} within {timeout_s} s"
                    ) from None
        self.metadata = meta
        self.control_mode = meta["control_mode"]
        self.chunk_size = int(meta["chunk_size"])
        self.max_request_bytes = meta.get("max_request_bytes")

    @classmethod
    def from_pretrained(cls, path: str) -> PolicyClient:
        return cls(str(path))

    def _socket(self):
        if self._sock is None:
            self._sock = self._ctx.socket(zmq.REQ)
            self._sock.setsockopt(zmq.LINGER, 0)
            self._sock.connect(self.address)
        return self._sock

    def call(self, endpoint: str, data: dict | None = None, timeout_ms: int | None = None) -> Any:
        request: dict[str, Any] = {"endpoint": endpoint, "data": data or {}}
        if self.token:
            request["token"] = self.token
        payload = packb(request)
        if self.max_request_bytes and len(payload) > self.max_request_bytes:
            raise ValueError(
                f"{endpoint!r} request of {len(payload)} bytes exceeds the server's "
                f"{self.max_request_bytes}-byte limit (its max_request_mb)"
            )
        sock = self._socket()
        sock.send(payload)
        if not sock.poll(timeout_ms or self.timeout_ms, zmq.POLLIN):
            sock.close(0)
            self._sock = None
            raise TimeoutError(f"policy server at {self.address} did not answer {endpoint!r}")
        reply = unpackb(sock.recv())
        if not reply.get("ok"):
            raise RuntimeError(
                f"policy server error on {endpoint!r} [{reply.get('error_id', '?')}]: {reply.get('error')}"
            )
        return reply["result"]

    def predict_action_chunk(self, obs: dict, seed: int | None = None) -> np.ndarray:
        data: dict[str, Any] = {k: (np.asarray(v) if not isinstance(v, str) else v) for k, v in obs.items()}
        if seed is not None:
            data["seed"] = int(seed)
        t0 = time.perf_counter()
        result = self.call("get_action", data)
        wall = time.perf_counter() - t0
        infer = result.get("infer_ms")
        self.last_infer_s = float(infer) / 1000 if infer is not None else wall
        self.last_queue_s = max(0.0, wall - self.last_infer_s)
        return np.asarray(result["actions"], np.float32)

    def select_action(self, obs: dict) -> np.ndarray:
        if not self._queue:
            self._queue = list(self.predict_action_chunk(obs))
        return self._queue.pop(0)

    def reset(self) -> None:
        self._queue = []

    def save_pretrained(self, path) -> None:
        raise TypeError("a PolicyClient has no weights to save; save the policy in the server process")

    def forward(self, batch):
        raise TypeError("a PolicyClient serves inference only; train the policy itself")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close(0)
            self._sock = None


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent dies (``PR_SET_PDEATHSIG``)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:
        os._exit(1)


def serve_in_process(policy_spec: str, host: str, port: int, device: str = "cpu") -> None:
    """Process target: load ``policy_spec`` and serve it forever (the parent terminates the process)."""
    from .policies import build_policy

    _die_with_parent()  # a SIGKILLed evaluation must not leave its server holding the port and a model
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    PolicyServer(build_policy(policy_spec, device=device), host, port).serve()


def main(argv: list[str] | None = None) -> int:
    from .config import ConfigError, ServerConfig, parse_overrides
    from .policies import build_policy

    try:
        cfg = parse_overrides(ServerConfig, sys.argv[1:] if argv is None else argv)
        token = cfg.token or os.environ.get(TOKEN_ENV) or None
        try:
            check_bind(cfg.host, token)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        if cfg.policy == "expert":
            raise ConfigError(
                "the expert needs the env's ground truth and cannot be served; "
                "run `python -m sim_eval policy=expert` instead"
            )
        policy = build_policy(cfg.policy, device=cfg.device, expert_factory=cfg.expert_factory)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if cfg.log:
        handlers.append(logging.FileHandler(cfg.log))
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s", handlers=handlers
    )
    server = PolicyServer(
        policy,
        cfg.host,
        cfg.port,
        cfg.max_request_mb,
        cfg.max_batch,
        token=token,
        allow_shutdown=cfg.allow_shutdown,
        max_queue=cfg.max_queue,
        max_rate=cfg.max_rate,
    )
    log.info("serving %s on %s (auth %s)", cfg.policy, server.address, "on" if token else "off")
    print(f"sim_eval.server: serving {cfg.policy} on {server.address}", file=sys.stderr, flush=True)
    try:
        server.serve()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
