"""The Foxglove layout shipped as ``cpmctl/foxglove/layout.json``, built with foxglove-sdk's
layout API: open it in Foxglove (Layouts -> Import) next to ``cpmctl foxglove`` or an MCAP file
and the paper's figures are there live:

* the 3D view of the arm, the path circle and the wrist's trace (fixed frame cpm_base);
* Fig. 3 / Fig. 4: the wrist in the path's plane (y_mm against x_mm) with the circle;
* Figs. 3, 5: the transversal errors xi_1^1, xi_2^1 [mm] and the pitch error [deg] against time;
* Fig. 6: the motor voltages u1..u4 [V]; the path speed [mm/s];
* the log of mode changes and faults.

``python -m cpmctl.foxglove.layout > cpmctl/foxglove/layout.json`` regenerates the file (a test
checks they agree).
"""

from __future__ import annotations

import json
from pathlib import Path

from cpmctl.foxglove.channels import TOPIC_LOG, TOPIC_PATH_PLANE, TOPIC_SCENE, TOPIC_TRANSVERSAL, TOPIC_VOLTAGES
from cpmctl.foxglove.frames import BASE_FRAME

LAYOUT_FILE = Path(__file__).with_name("layout.json")


def build() -> str:
    """The layout as JSON text (sorted keys, indented, so that diffs are readable)."""
    import foxglove.layouts as fl

    def plot(title: str, series: list[tuple[str, str]], y_label: str, **kw) -> object:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=v, label=label) for v, label in series], y_axis_label=y_label,
            show_legend=True, **kw))

    three_d = fl.ThreeDeePanel(title="arm, path and wrist trace", config=fl.ThreeDeeConfig(
        follow_tf=BASE_FRAME, fixed_frame=BASE_FRAME,
        topics={TOPIC_SCENE: fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    plane = fl.PlotPanel(title="Figs. 3-4: the wrist in the path's plane [mm]", config=fl.PlotConfig(
        x_axis_val="custom", x_axis_path=fl.PlotXAxisPath(value=f"{TOPIC_PATH_PLANE}.x_mm"),
        x_axis_label="along Y_c1 [mm]", y_axis_label="along Y_c2 [mm]", show_legend=True,
        paths=[fl.PlotSeries(value=f"{TOPIC_PATH_PLANE}.y_mm", x_value_path=f"{TOPIC_PATH_PLANE}.x_mm",
                             label="wrist"),
               fl.PlotSeries(value=f"{TOPIC_PATH_PLANE}.ref_y_mm", x_value_path=f"{TOPIC_PATH_PLANE}.ref_x_mm",
                             label="circle", line_style="dashed")]))
    xi = plot("Figs. 3, 5: transversal errors", [
        (f"{TOPIC_TRANSVERSAL}.cylinder_error_mm", "xi_1^1 cylinder [mm]"),
        (f"{TOPIC_TRANSVERSAL}.plane_error_mm", "xi_2^1 plane [mm]"),
        (f"{TOPIC_TRANSVERSAL}.distance_mm", "distance [mm]")], "mm")
    pitch = plot("pitch error and path speed", [
        (f"{TOPIC_TRANSVERSAL}.pitch_error_deg", "xi_3^1 pitch [deg]"),
        (f"{TOPIC_TRANSVERSAL}.speed_mm_s", "path speed [mm/s]")], "deg, mm/s")
    volts = plot("Fig. 6: motor voltages", [(f"{TOPIC_VOLTAGES}.u[{i}]", f"u{i + 1} [V]") for i in range(4)], "V")
    log = fl.LogPanel(title="mode changes and faults", config=fl.LogConfig(topic_to_render=TOPIC_LOG))
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(proportion=1, content=log)])),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=plane), fl.SplitItem(content=xi), fl.SplitItem(content=pitch),
            fl.SplitItem(content=volts)])),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=1, sort_keys=True) + "\n"


if __name__ == "__main__":
    print(build(), end="")
