"""Policy server: one policy process shared by many simulator workers (ZeroMQ REQ/REP, as GR00T's service).

    python -m sim_eval.server policy=<checkpoint dir> port=5555 [host=127.0.0.1]

Request: msgpack ``{"endpoint": name, "data": {...}}``; reply ``{"ok": true, "result": ...}`` or
``{"ok": false, "error": "..."}``. Endpoints: ``ping`` (policy metadata), ``get_action`` (one observation ->
``{"actions": (H, 13)}``), ``reset``, ``kill``. numpy arrays travel as ``{"__ndarray__": true, "dtype",
"shape", "data": bytes}`` (only plain numeric/bool dtypes are accepted, never object arrays). A malformed
or oversized request gets an error reply and the server keeps serving. Bound to 127.0.0.1 unless told.
``PolicyClient`` implements the policy interface over this protocol, so the loop uses it unchanged.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from typing import Any

import msgpack
import numpy as np
import zmq

ALLOWED_DTYPES = frozenset(
    {"bool", "uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "float16", "float32"}
    | {"float64"}
)
ENDPOINTS = ("ping", "get_action", "reset", "kill")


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


def policy_metadata(policy: Any) -> dict[str, Any]:
    return {
        "control_mode": str(getattr(policy, "control_mode", "chunk")),
        "chunk_size": int(getattr(policy, "chunk_size", 16)),
        "policy_class": type(policy).__name__,
        "action_dim": 13,
    }


class PolicyServer:
    """Serves ``policy`` on ``tcp://host:port`` until ``stop()``, a ``kill`` request, or ``max_requests``."""

    def __init__(self, policy: Any, host: str = "127.0.0.1", port: int = 5555, max_request_mb: float = 64.0):
        if getattr(policy, "needs_ground_truth", False):
            raise ValueError("a ground-truth (expert) policy needs the env and cannot be served")
        self.policy = policy
        self.max_request_bytes = int(max_request_mb * 2**20)
        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.REP)
        self._sock.setsockopt(zmq.LINGER, 0)
        # A hard guard far above the soft limit: zmq drops such a peer rather than buffer it.
        self._sock.setsockopt(zmq.MAXMSGSIZE, 4 * self.max_request_bytes)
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

    def stop(self) -> None:
        self._stop.set()

    def handle(self, message: bytes) -> dict[str, Any]:
        """One request -> one reply dict (never raises)."""
        try:
            if len(message) > self.max_request_bytes:
                raise ProtocolError(
                    f"request of {len(message)} bytes exceeds the {self.max_request_bytes} limit"
                )
            try:
                request = unpackb(message)
            except ProtocolError:
                raise
            except Exception as err:
                raise ProtocolError(f"request is not valid msgpack: {type(err).__name__}: {err}") from None
            if not isinstance(request, dict) or not isinstance(request.get("endpoint"), str):
                raise ProtocolError('request must be a map with a string "endpoint"')
            endpoint, data = request["endpoint"], request.get("data") or {}
            if not isinstance(data, dict):
                raise ProtocolError('"data" must be a map')
            if endpoint == "ping":
                return {"ok": True, "result": policy_metadata(self.policy)}
            if endpoint == "get_action":
                return {"ok": True, "result": {"actions": self._infer(data)}}
            if endpoint == "reset":
                self.policy.reset()
                return {"ok": True, "result": {}}
            if endpoint == "kill":
                self._stop.set()
                return {"ok": True, "result": {}}
            raise ProtocolError(f"unknown endpoint {endpoint!r}; valid: {', '.join(ENDPOINTS)}")
        except ProtocolError as err:
            self.errors += 1
            return {"ok": False, "error": str(err)}
        except Exception as err:  # the policy itself failed on this input; keep serving
            self.errors += 1
            return {"ok": False, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}

    def _infer(self, obs: dict) -> np.ndarray:
        if "observation.state" not in obs:
            raise ProtocolError('get_action needs an observation with "observation.state"')
        t0 = time.perf_counter()
        actions = np.asarray(self.policy.predict_action_chunk(obs), np.float32)
        self.infer_s += time.perf_counter() - t0
        return actions

    def serve(self, max_requests: int | None = None, poll_ms: int = 100) -> None:
        poller = zmq.Poller()
        poller.register(self._sock, zmq.POLLIN)
        try:
            while not self._stop.is_set() and (max_requests is None or self.requests < max_requests):
                if not dict(poller.poll(poll_ms)):
                    continue
                message = self._sock.recv()
                self.requests += 1
                reply = self.handle(message)
                try:
                    self._sock.send(packb(reply))
                except TypeError as err:  # an unencodable result: still answer
                    self._sock.send(packb({"ok": False, "error": f"cannot encode reply: {err}"}))
        finally:
            self._sock.close(0)


class PolicyClient:
    """The policy interface over a ``PolicyServer``: ``predict_action_chunk`` is remote, the queue local.

    ``select_action``'s queue lives here, one per client, so many workers can share one server. Timeouts
    rebuild the REQ socket (a REQ that missed its reply is stuck otherwise) and raise ``TimeoutError``.
    """

    def __init__(self, address: str = "tcp://127.0.0.1:5555", timeout_s: float = 60.0):
        self.address = address
        self.timeout_ms = int(timeout_s * 1000)
        self._ctx = zmq.Context.instance()
        self._sock = None
        self._queue: list[np.ndarray] = []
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
        sock = self._socket()
        sock.send(packb({"endpoint": endpoint, "data": data or {}}))
        if not sock.poll(timeout_ms or self.timeout_ms, zmq.POLLIN):
            sock.close(0)
            self._sock = None
            raise TimeoutError(f"policy server at {self.address} did not answer {endpoint!r}")
        reply = unpackb(sock.recv())
        if not reply.get("ok"):
            raise RuntimeError(f"policy server error on {endpoint!r}: {reply.get('error')}")
        return reply["result"]

    def predict_action_chunk(self, obs: dict) -> np.ndarray:
        data = {k: (np.asarray(v) if not isinstance(v, str) else v) for k, v in obs.items()}
        return np.asarray(self.call("get_action", data)["actions"], np.float32)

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


def serve_in_process(policy_spec: str, host: str, port: int, device: str = "cpu") -> None:
    """Process target: load ``policy_spec`` and serve it forever (the parent terminates the process)."""
    from .policies import build_policy

    PolicyServer(build_policy(policy_spec, device=device), host, port).serve()


def main(argv: list[str] | None = None) -> int:
    from .config import ConfigError, ServerConfig, parse_overrides
    from .policies import build_policy

    try:
        cfg = parse_overrides(ServerConfig, sys.argv[1:] if argv is None else argv)
        if cfg.policy == "expert":
            raise ConfigError(
                "the expert needs the env's ground truth and cannot be served; "
                "run `python -m sim_eval policy=expert` instead"
            )
        policy = build_policy(cfg.policy, device=cfg.device, expert_factory=cfg.expert_factory)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    server = PolicyServer(policy, cfg.host, cfg.port, cfg.max_request_mb)
    print(f"sim_eval.server: serving {cfg.policy} on {server.address}", file=sys.stderr, flush=True)
    try:
        server.serve()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
