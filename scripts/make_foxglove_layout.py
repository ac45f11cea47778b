#!/usr/bin/env python3
"""Write the stage's Foxglove layout, nctf_bringup/config/foxglove/nctf_stage_layout.json,
for Foxglove's "Import layout" (Layouts menu -> Import from file).

    python scripts/make_foxglove_layout.py            # rewrite the layout file
    python scripts/make_foxglove_layout.py --check    # exit 1 if the file is stale

Built with foxglove-sdk's typed layout classes (foxglove.layouts, pinned in
scripts/requirements.txt), then laid out as the file an exported layout is
(configById + a mosaic of splits), the form "Import layout" reads. The same layout serves
the live view (foxglove_view) and a bag opened in Foxglove, since both carry the same
topics with sim-time log times. Needs Foxglove 2.35 or newer (``.@mul`` math modifiers).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import foxglove.layouts as fl

OUT = (Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "nctf_bringup" / "config"
       / "foxglove" / "nctf_stage_layout.json")
COLORS = ["#4e98e2", "#f5774d", "#61cbff", "#b66ee0", "#59c36a", "#e0c041"]
WINDOW_S = 2.0  # sliding window of the time plots (s of log time = sim time)
# The layout API's panel names that differ from the app's own panel ids (an exported
# layout's configById keys), for the panels used here and the common others.
APP_PANEL_IDS = {"ServiceCall": "CallService", "ThreeDee": "3D", "Log": "RosOut"}


def series(path: str, label: str, color: int, dashed: bool = False) -> fl.PlotSeries:
    return fl.PlotSeries(value=path, label=label, color=COLORS[color], enabled=True,
                         timestamp_method="receiveTime", show_line=True, line_size=1.5,
                         line_style="dashed" if dashed else "solid")


def time_plot(title: str, unit: str, paths: list[fl.PlotSeries]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=paths, y_axis_label=unit, x_axis_val="timestamp", is_synced=True,
        show_legend=True, legend_display="floating", show_plot_values_in_legend=True,
        time_window_mode="sliding", following_view_width=WINDOW_S))


def phase_plane() -> fl.PlotPanel:
    # x: e, y: de/dt and the NCT's rate at the same e: the second series traces the NCT
    # curve itself as the error sweeps it, the first the motion against it.
    e_mm = "/controller/state.error_m.@mul(1000)"
    return fl.PlotPanel(title="NCT phase plane: error rate vs error", config=fl.PlotConfig(
        paths=[
            fl.PlotSeries(value="/controller/state.error_rate_m_s.@mul(1000)",
                          x_value_path=e_mm, label="motion de/dt", color=COLORS[0],
                          enabled=True, show_line=True, line_size=1.0),
            fl.PlotSeries(value="/controller/state.nct_rate_m_s.@mul(1000)",
                          x_value_path=e_mm, label="NCT", color=COLORS[1], enabled=True,
                          show_line=True, line_size=2.0, line_style="dashed"),
        ],
        x_axis_val="custom", x_axis_path=fl.PlotXAxisPath(value=e_mm, enabled=True),
        x_axis_label="error e [mm]", y_axis_label="error rate [mm/s]", time_range="all",
        show_legend=True, legend_display="floating"))


def service_call(title: str, service: str, request: dict[str, Any], button: str
                 ) -> fl.ServiceCallPanel:
    return fl.ServiceCallPanel(title=title, config=fl.ServiceCallConfig(
        service_name=service, request_payload=json.dumps(request, indent=1),
        layout="vertical", button_text=button, editing_mode=True, timeout_seconds=600))


def raw(title: str, topic: str) -> fl.RawMessagesPanel:
    return fl.RawMessagesPanel(title=title, config=fl.RawMessagesConfig(
        topic_path=topic, expansion="all"))


def split(direction: str, *items: tuple[float, Any]) -> fl.SplitContainer:
    return fl.SplitContainer(direction=direction, items=[
        fl.SplitItem(content=c, proportion=w) for w, c in items])


def build() -> fl.Layout:
    # Every panel reads /controller/state only: it is published after the command, off
    # the loop's round trip; a client reading it changed the lockstep rate by +2% and
    # -7% in two runs, adding /stage/state by -27% and -12% (docs/foxglove.md).
    limit = "$current_limit_a"
    zero = "/controller/state.command_a.@mul(0)"
    left = split(
        "column",
        (1, time_plot("Position and target [mm]", "mm", [
            series("/controller/state.position_m.@mul(1000)", "laser position x", 0),
            series("/controller/state.reference_m.@mul(1000)", "target r", 1, dashed=True),
        ])),
        (1, time_plot("Error e = r - x [nm]", "nm", [
            series("/controller/state.error_m.@mul(1000000000)", "error", 0),
        ])),
        (1, time_plot("Current command [A] and its limit", "A", [
            series("/controller/state.command_a", "current command", 0),
            series("/controller/state.u_a", "u before the limit", 3, dashed=True),
            series(f"{zero}.@add({limit})", "+limit", 1, dashed=True),
            series(f"{zero}.@sub({limit})", "-limit", 1, dashed=True),
        ])),
    )
    right = split(
        "column",
        (3, phase_plane()),
        (2, split("row",
                  (1, raw("Experiment markers", "/experiment_markers")),
                  (1, raw("Progress", "/tuner/progress")))),
        (2, split("row",
                  (1, service_call("Open-loop run (NCT)", "/tuner/run_open_loop", {
                      "current_a": 1.0, "duration_s": 0.38, "record_s": 1.0,
                      "load_nct": True}, "Run open loop")),
                  (1, service_call("Step", "/tuner/run_step", {
                      "relative": True, "target_m": 0.0, "step_m": 1e-5,
                      "duration_s": 0.3, "antiwindup": True, "compensator": "",
                      "settle_band_m": 1e-8}, "Run step")))),
    )
    return fl.Layout(content=split("row", (3, left), (2, right)),
                     variables={"current_limit_a": 6.0})


def to_import_file(api: dict[str, Any]) -> dict[str, Any]:
    """The layout API's JSON -> the file Foxglove exports and imports: panel configs by
    id, and the arrangement as a binary mosaic of splits (percent of the first)."""
    configs: dict[str, Any] = {}

    def walk(node: dict[str, Any]) -> Any:
        if node["type"] == "panel":
            config = {k: v for k, v in node.get("config", {}).items() if v is not None}
            if node.get("title"):
                config["foxglovePanelTitle"] = node["title"]
            kind = APP_PANEL_IDS.get(node["panelType"], node["panelType"])
            key = f"{kind}!nctf{len(configs) + 1}"
            configs[key] = config
            return key
        if node["type"] == "tabs":
            raise ValueError("tabs are not used in this layout")
        items = node["items"]
        if len(items) == 1:
            return walk(items[0]["content"])
        total = sum(i.get("proportion", 1) for i in items)
        first = items[0].get("proportion", 1)
        rest = dict(node, items=items[1:])
        return {"direction": node["direction"], "first": walk(items[0]["content"]),
                "second": walk(rest), "splitPercentage": round(100 * first / total, 2)}

    root = walk(api["content"])
    return {"configById": configs, "globalVariables": api.get("variables") or {},
            "userNodes": {}, "playbackConfig": {"speed": 1}, "layout": root}


def render() -> str:
    return json.dumps(to_import_file(json.loads(build().to_json())), indent=2) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="only check the file is current")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    text = render()
    if args.check:
        current = args.out.read_text() if args.out.is_file() else ""
        if current != text:
            print(f"{args.out} is stale: run {Path(sys.argv[0]).name}", file=sys.stderr)
            return 1
        print(f"{args.out} is current")
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
