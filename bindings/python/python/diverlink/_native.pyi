# Typed stubs of the Rust extension module (bindings/python/src/). Keep in step with it.
import os
import pathlib
from typing import Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, "os.PathLike[str]"]
_Frame = Union[npt.NDArray[np.float32], npt.NDArray[np.float64]]

GESTURES: list[str]
"""Gesture names in class-index order, "NONE" last."""

class DiverlinkError(Exception):
    """Base class of every DiverLink error; the message is the Rust library's."""

class BundleError(DiverlinkError):
    """A model bundle could not be loaded."""

class ConfigError(DiverlinkError):
    """An engine config is invalid or unreadable."""

class FrameError(DiverlinkError):
    """A frame is not a keypoint vector (shape, dtype, NaN in part of a part, infinite values)."""

class EngineError(DiverlinkError):
    """The engine failed while running its models."""

class EvalError(DiverlinkError):
    """An evaluation failed."""

class SessionError(DiverlinkError):
    """The control session failed: the vehicle link, the engine or the mission."""

class Decision:
    """One decision step of the engine."""

    gesture: str
    """The active gesture ("STOP", "BUDDY_UP", ...); "NONE" = no gesture."""
    confidence: float
    """Fused probability of `gesture` (for "NONE": one minus the top gesture's)."""
    t: float
    """Timestamp (s) of the newest frame, or of the tick for a stall."""
    sttr: tuple[str, float]
    """The ST-TR's top class and calibrated probability (("NONE", 0.0) when it did not run)."""
    mlp: tuple[str, float]
    """The MLP's top pooled class and probability (("NONE", 0.0) when too few frames had a hand)."""
    weights: tuple[float, float]
    """The (ST-TR, MLP) fusion weights used for the decided class."""
    coverage: tuple[float, float, float]
    """Detection coverage of the window's frames: (pose, left hand, right hand)."""
    frames: tuple[int, int]
    """Engine frame numbers [start, end) the window holds."""
    fired: bool
    """True on the step a command fires."""
    stalled: bool
    """True when the stream has stalled: the vehicle must fail safe."""
    def to_dict(self) -> dict[str, Any]: ...

class Engine:
    """The streaming engine over a bundle and an engine config."""

    def __init__(self, bundle: Optional[_Path] = None, config: Optional[_Path] = None) -> None:
        """Load `bundle` (default: the committed default bundle) and `config` (default: the bundle's
        engine.toml, else the built-in default). Raises BundleError or ConfigError."""
    def push(
        self, frame: _Frame, t: float, presence: Optional[Sequence[bool]] = None
    ) -> Optional[Decision]:
        """Feed one frame, shape (225,) holistic or (126,) hands, taken at `t` seconds. A part all
        zeros or all NaN is missing; `presence` (pose, left hand, right hand) marks parts missing
        whatever their values. Returns the decision on a decision step, else None. Raises FrameError
        for a wrong shape or dtype and a part partly NaN, EngineError when a model fails. The GIL is
        released while the models run."""
    def tick(self, t: float) -> Optional[Decision]:
        """A stalled decision while no frame has come for `stream.stall_after_s`, else None."""
    def reset(self) -> None:
        """Forget the stream (window, MLP history, active gesture, clock); stats and config stay."""
    def set_config(self, path: _Path) -> None:
        """Replace the engine config from a TOML file; on ConfigError the old one stays."""
    @property
    def layout(self) -> str:
        """The layout the models read: "holistic" or "hands"."""
    @property
    def config_toml(self) -> str:
        """The engine config in use, as TOML."""
    def stats(self) -> dict[str, int]:
        """Counters of what happened to the frames pushed so far."""

def default_bundle_dir() -> pathlib.Path:
    """The committed default bundle's directory in the source tree the module was built from."""

def eval(
    data: Optional[_Path] = None,
    bundle: Optional[_Path] = None,
    config: Optional[_Path] = None,
    out: _Path = "eval-report",
    runs: int = 5,
    seed: int = 0,
    epochs: int = 40,
    mlp_epochs: int = 15,
    sweep: bool = False,
    lenient: bool = False,
    family_check: bool = True,
) -> dict[str, Any]:
    """`diverlink eval` (standard protocol) on an SDG11-layout folder, or on the built-in synthetic test
    set without `data`; returns report.json as a dict and writes the report into `out`. With `bundle`
    (or without data) that bundle is evaluated; with data and no bundle, `runs` models are trained and
    tested. `family_check`: also how the bundle does on synthetic families it was not trained on (the
    report's `family_check`, a few seconds). Raises EvalError."""

class Session:
    """The control session: engine -> mission -> vehicle over MAVLink, stepped with numpy frames."""

    def __init__(
        self,
        address: Optional[str] = None,
        deployment: Optional[_Path] = None,
        bundle: Optional[_Path] = None,
        mode: str = "ALT_HOLD",
        arm: Optional[bool] = None,
        wait_s: Optional[float] = None,
    ) -> None:
        """Connect to the vehicle at `address` ("udpin:0.0.0.0:14550", "udpout:HOST:PORT",
        "tcpout:HOST:PORT"; default: the deployment's link.address), wait up to `wait_s` for its
        heartbeat, arm (link.arm unless `arm` is given), set `mode`, load the engine. `deployment`: a
        deployment TOML ([engine] [mission] [link]); without it the bundle's engine config, the built-in
        mission and the default link settings. Raises ConfigError or SessionError."""
    def start(self) -> None:
        """Operator Start for the next step."""
    def abort(self) -> None:
        """Operator Abort for the next step: stop and hold."""
    def step(
        self, t: float, frame: Optional[_Frame] = None, presence: Optional[Sequence[bool]] = None
    ) -> dict[str, Any]:
        """One control step at `t` with a frame (rules as Engine.push), or None when the live source is
        late. Returns t, state, decision (t, gesture, confidence, fired, stalled, or None), diver_seen,
        command, sent, sticks, operator, log, vehicle. The GIL is released during the step."""
    def end(self, t: float) -> dict[str, Any]:
        """A step after the last frame: the mission hears that no diver is seen."""
    def shut_down(self) -> bool:
        """Neutral, then disarm if this session armed the vehicle; True when it disarmed."""
    @property
    def state(self) -> str:
        """The mission state, e.g. "Idle", "Engaged.Awaiting"."""
