"""The Foxglove layout for a run's ``run.mcap`` (``docs/foxglove-layout.json``).

Built with ``foxglove.layouts`` (foxglove-sdk), so the JSON follows the schema
the sdk's version of Foxglove reads. Panels:

- a 3D panel on ``/tf`` and ``/scene``, seen from the front left, the frames'
  axes small and unlabelled (a batch has ten frames per hole);
- the tracking error p_d - p (``/task_space.error``, x, y, z) of one hole;
- tau_f against tau_u (``/torque``, feedforward and commanded) of joints 2
  and 4, the ones that carry the tool's weight;
- e_p per epoch from ``/epoch_summary``: every hole as points, the chosen
  hole as a line;
- a slider for the global variable ``hole`` that the plots filter on
  (``{hole==$hole}``), and the table of the latest ``/epoch_summary``.

``experiments/foxglove_layout.py`` writes it.
"""

from __future__ import annotations

import json

import foxglove.layouts as fl

#: The hole the plots show when the layout is opened (the centre of the diamond).
DEFAULT_HOLE = 6


def layout(n_holes: int = 13) -> fl.Layout:
    """The layout; ``n_holes`` sets the slider's range (0 .. n_holes - 1)."""
    sel = "{hole==$hole}"
    three_d = fl.ThreeDeePanel(title="robot (/tf, /scene)", config=fl.ThreeDeeConfig(
        follow_tf="world", follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(target=(0.5, 0.0, 0.25), distance=1.6, phi=60.0,
                                            theta_offset=-150.0, perspective=True),
        scene=fl.BaseRendererSceneSettings(transforms=fl.BaseRendererTransforms(
            show_label=False, axis_size=0.02)),
        topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    error = fl.PlotPanel(title="tracking error p_d - p [m], hole $hole", config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"/task_space{sel}.error[{i}]", label=f"e_{axis}")
               for i, axis in enumerate("xyz")], show_legend=True, y_axis_label="m"))
    torque = fl.PlotPanel(title="tau_f (feedforward) against tau_u (commanded) [Nm], hole $hole",
                          config=fl.PlotConfig(paths=[
                              fl.PlotSeries(value=f"/torque{sel}.{field}[{j - 1}]",
                                            label=f"{name} joint {j}")
                              for j in (2, 4)
                              for field, name in (("commanded", "tau_u"),
                                                  ("feedforward", "tau_f"))],
                              show_legend=True, y_axis_label="Nm"))
    e_p = fl.PlotPanel(title="e_p per epoch (eq 21): all holes, and hole $hole",
                       config=fl.PlotConfig(
                           x_axis_val="custom",
                           x_axis_path=fl.PlotXAxisPath(value="/epoch_summary.epoch"),
                           x_axis_label="epoch", y_axis_label="e_p [m]", show_legend=True,
                           paths=[fl.PlotSeries(value="/epoch_summary.e_p", label="every hole",
                                                show_line=False),
                                  fl.PlotSeries(value=f"/epoch_summary{sel}.e_p",
                                                x_value_path=f"/epoch_summary{sel}.epoch",
                                                label="hole $hole")]))
    slider = fl.VariableSliderPanel(title="hole", config=fl.VariableSliderConfig(
        global_variable_name="hole",
        slider_props=fl.VariableSliderProps(min=0, max=n_holes - 1, step=1)))
    table = fl.TablePanel(title="/epoch_summary",
                          config=fl.TableConfig(topic_path="/epoch_summary"))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=0.35, content=slider),
        fl.SplitItem(proportion=2, content=error),
        fl.SplitItem(proportion=2, content=torque),
        fl.SplitItem(proportion=2, content=e_p),
        fl.SplitItem(proportion=1, content=table),
    ])
    return fl.Layout(variables={"hole": DEFAULT_HOLE}, content=fl.SplitContainer(
        direction="row", items=[fl.SplitItem(proportion=3, content=three_d),
                                fl.SplitItem(proportion=2, content=right)]))


def layout_json(n_holes: int = 13) -> str:
    """:func:`layout` as the text of ``docs/foxglove-layout.json`` (indented, a final
    line break)."""
    return json.dumps(json.loads(layout(n_holes).to_json()), indent=2) + "\n"
