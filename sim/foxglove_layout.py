"""The Foxglove layout for mapping runs: `python -m sim.foxglove_layout > docs/foxglove/lunar-mapping.json`.

Built with foxglove-sdk's layout types, so the file is what the Foxglove app imports
("Layouts" -> "Import from file"). One layout serves both sources: a live view (`sim.run --live`,
robots' topics under `/<robot>/`, the default scenario's robots r1 and r2 switched on) and a
bag of one job (`bag/bag.mcap`, plain topic names). Topics a source does not have are ignored.

A 3D panel seen from above in the `map` frame: the maps (the job's in its cell frame, the
finished ones on `/map`), the hexagons with their ids, the scans, the paths and the robots;
beside it the robots' forward speed from their odometry, and the latest `/robots` message.
"""

from __future__ import annotations

import json
import sys

import foxglove.layouts as fl

ROBOTS = ("r1", "r2")  # the default scenario's; other robots' topics are a click away
COLOURS = ("#e0301e", "#1e78dc", "#149632", "#c87800")


def layout(robots: tuple[str, ...] = ROBOTS) -> fl.Layout:
    topics: dict[str, fl.BaseRendererTopicSettings] = {
        "/map": fl.BaseRendererRosOccupancyGridTopicSettings(
            visible=True, color_mode="map", draw_behind=True
        ),
        "/hexagons": fl.BaseRendererRosMarkerTopicSettings(visible=True),
        "/hexagon": fl.BaseRendererRosPolygonTopicSettings(visible=True, color="#2858c8"),
        "/robots": fl.BaseRendererPosesTopicSettings(
            visible=True, type="arrow", arrow_scale=(0.4, 0.1, 0.1)
        ),
        "/scan": fl.BaseRendererLaserScanTopicSettings(
            visible=True, point_size=3.0, color_mode="flat", flat_color="#e0301e", decay_time=0.0
        ),
        "/plan": fl.BaseRendererPosesTopicSettings(
            visible=True, type="line", line_width=0.03, gradient=("#4682ff", "#4682ff")
        ),
        "/priced_plan": fl.BaseRendererPosesTopicSettings(
            visible=False, type="line", line_width=0.02
        ),
    }
    for name, colour in zip(robots, COLOURS, strict=False):
        topics |= {
            f"/{name}/map": fl.BaseRendererRosOccupancyGridTopicSettings(
                visible=True, color_mode="map", alpha=0.8
            ),
            f"/{name}/scan": fl.BaseRendererLaserScanTopicSettings(
                visible=True, point_size=3.0, color_mode="flat", flat_color=colour, decay_time=0.0
            ),
            f"/{name}/plan": fl.BaseRendererPosesTopicSettings(
                visible=True, type="line", line_width=0.03, gradient=(colour, colour)
            ),
        }
    three_d = fl.ThreeDeePanel(
        title="lunar site (map frame)",
        config=fl.ThreeDeeConfig(
            follow_tf="map",
            camera_state=fl.ThreeDeeCameraState(
                distance=32.0, perspective=False, phi=0.0, theta_offset=0.0, target=(0.0, 0.0, 0.0)
            ),
            topics=topics,
        ),
    )
    series = [fl.PlotSeries(value="/odom.twist.twist.linear.x", label="speed (bag)", enabled=True)]
    series += [
        fl.PlotSeries(
            value=f"/{name}/odom.twist.twist.linear.x",
            label=f"{name} speed",
            enabled=True,
            color=colour,
        )
        for name, colour in zip(robots, COLOURS, strict=False)
    ]
    plot = fl.PlotPanel(title="forward speed (m/s, odometry)", config=fl.PlotConfig(paths=series))
    raw = fl.RawMessagesPanel(title="robots", config=fl.RawMessagesConfig(topic_path="/robots"))
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=three_d),
                fl.SplitItem(
                    proportion=1,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=1, content=plot),
                            fl.SplitItem(proportion=1, content=raw),
                        ],
                    ),
                ),
            ],
        )
    )


def layout_json(robots: tuple[str, ...] = ROBOTS) -> str:
    """The layout as the committed file holds it (indented, keys in a stable order)."""
    return json.dumps(json.loads(layout(robots).to_json()), indent=2) + "\n"


if __name__ == "__main__":
    sys.stdout.write(layout_json())
