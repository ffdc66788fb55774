"""DiverLink from Python: the streaming gesture engine on numpy frames, and the evaluation report.

See docs/bindings.md. Everything is implemented in Rust (``diverlink._native``)."""

from ._native import (
    GESTURES,
    BundleError,
    ConfigError,
    Decision,
    DiverlinkError,
    Engine,
    EngineError,
    EvalError,
    FrameError,
    Session,
    SessionError,
    default_bundle_dir,
    eval,
)

__all__ = [
    "GESTURES",
    "BundleError",
    "ConfigError",
    "Decision",
    "DiverlinkError",
    "Engine",
    "EngineError",
    "EvalError",
    "FrameError",
    "Session",
    "SessionError",
    "default_bundle_dir",
    "eval",
]
