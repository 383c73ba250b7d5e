"""Where each frame's reading goes: a Lab Streaming Layer outlet (pylsl), and JSON lines. The stream's layout:
docs/live.md."""

from __future__ import annotations

import json
import math

from .reading import Reading

STREAM_TYPE = "facemodes"


def channel_labels(n_coordinates: int) -> list[str]:
    """The LSL stream's channels, in order: the coordinates, the expression (its index among the stream's
    expressions, -1 without statistics), the confidence, the neutral points tracked, the FE nodes' measured share."""
    return [f"coordinate_{i + 1}" for i in range(n_coordinates)] + [
        "expression", "confidence", "tracked_points", "measured_share"]


class LslOutlet:
    """One float32 LSL stream of `n_coordinates` + 4 channels (channel_labels) at the source's nominal rate; its
    description lists the channels (label, unit, type) and the expressions by index. A sample's time stamp is
    the LSL clock when its frame was read, so that an inlet sees the latency itself."""

    def __init__(self, name: str, n_coordinates: int, expressions: list[str], rate_hz: float, source_id: str):
        import os

        import pylsl

        if "LSLAPICFG" not in os.environ:  # liblsl's own INFO lines off (its warnings and errors still show)
            pylsl.set_config_content("[log]\nlevel = -1\n")
        self._pylsl = pylsl
        labels = channel_labels(n_coordinates)
        info = pylsl.StreamInfo(name, STREAM_TYPE, len(labels), rate_hz or pylsl.IRREGULAR_RATE, "float32",
                                source_id)
        channels = info.desc().append_child("channels")
        units = ["modal coordinate"] * n_coordinates + ["index", "posterior", "points", "share"]
        for label, unit in zip(labels, units):
            channel = channels.append_child("channel")
            channel.append_child_value("label", label)
            channel.append_child_value("unit", unit)
            channel.append_child_value("type", "coordinate" if label.startswith("coordinate_") else "reading")
        listed = info.desc().append_child("expressions")
        for i, expression in enumerate(expressions):
            listed.append_child("expression").append_child_value("index", str(i)).append_child_value(
                "name", expression)
        self.expressions = list(expressions)
        self.outlet = pylsl.StreamOutlet(info)

    def wait(self, seconds: float) -> bool:
        """Wait up to `seconds` for an inlet to connect (LSL keeps no samples for inlets that come later)."""
        return bool(self.outlet.wait_for_consumers(seconds))

    def clock(self) -> float:
        return self._pylsl.local_clock()

    def push(self, reading: Reading, read_at: float) -> None:
        index = self.expressions.index(reading.expression) if reading.expression in self.expressions else -1
        self.outlet.push_sample([*map(float, reading.coordinates), float(index), reading.confidence,
                                 float(reading.tracked), reading.measured_share], read_at)

    def close(self) -> None:
        del self.outlet


def json_line(frame: int, time_s: float, reading: Reading, latency_s: float) -> str:
    """One frame's reading as a JSON object on one line (NaN, which JSON lacks, as null)."""
    finite = lambda x: None if isinstance(x, float) and not math.isfinite(x) else x
    return json.dumps({"frame": frame, "time_s": round(time_s, 6),
                       "coordinates": [float(c) for c in reading.coordinates],
                       "expression": reading.expression, "confidence": finite(reading.confidence),
                       "tracked_points": reading.tracked, "measured_share": round(reading.measured_share, 6),
                       "latency_ms": round(1000 * latency_s, 3)})
