"""The HUD fits any window: every line of text inside its panel, every panel inside the window,
no text cut off at a panel's edge; the concrete's split adds up; the loss banner says why."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.render.hud import SPLIT_PARTS, Hud, HudState, RequirementLine, split_percent
from simulator.render.scene import WARNING_TEXT

SIZES = [(800, 600), (1280, 720), (1920, 1080), (3840, 2160)]
LOSS = f"{WARNING_TEXT['device_lost']}; /dev/ttyUSB0 unplugged or failed; reconnecting"

BUSY = HudState(
    time_s=119.0, time_limit_s=1800.0, sprayed_m3=1.234, adhered_m3=0.95, overspray_m3=0.12,
    rebound_m3=0.25, fallout_m3=0.034, pump_m3h=18.0, accelerator_pct=6.5, air_pressure_bar=7.0,
    spraying=True, potential_adhesion=0.72, distance_m=1.6, angle_deg=12.0,
    requirements=(RequirementLine("coverage_ratio in crown >= 95 %", "pending", "40 %"),
                  RequirementLine("thickness_p10_mm in crown >= 45 mm", "met", "52 mm"),
                  RequirementLine("waste_ratio <= 25 %", "failed", "31 %")),
    warnings=(LOSS, "COLLISION: boom against the rock"), camera="tracking",
    extra=("frames      24/s", "dropped     312"))
RESULTS = HudState(results=("Session complete: passed", tuple(
    f"{name:<22}{value}" for name, value in (("coverage_ratio", "96 %"), ("thickness_mean_mm", "53 mm"),
                                           ("adhesion_ratio", "78 %"), ("waste_ratio", "22 %")))))
PAUSED = HudState(paused=True, warnings=(LOSS,))


def _inside(box, width, height) -> bool:
    left, top, right, bottom = box
    return 0 <= left and 0 <= top and right <= width and bottom <= height


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("state", [BUSY, RESULTS, PAUSED], ids=["busy", "results", "paused"])
def test_every_text_box_lies_inside_its_panel_and_every_panel_inside_the_window(size, state):
    width, height = size
    layout = Hud().layout(state, width, height)
    assert {"stats", "gauge"} <= {p.name for p in layout}
    for panel in layout:
        assert _inside((panel.x, panel.y, panel.x + panel.width, panel.y + panel.height), width, height), \
            f"{panel.name} at {panel.x},{panel.y} {panel.width}x{panel.height} leaves the {width}x{height} window"
        for line in panel.lines:
            assert _inside(line.box, panel.width, panel.height), \
                f"{panel.name}: {line.text!r} at {line.box} leaves its {panel.width}x{panel.height} panel"
        for shape in panel.shapes:
            assert _inside(shape.rect, panel.width, panel.height), f"{panel.name}: a bar leaves the panel"
    texts = " | ".join(line.text for panel in layout for line in panel.lines)
    if state is BUSY:  # nothing dropped on the way: the clock, the camera, the loss reason
        assert "1:59.0 / 30:00.0" in texts and "camera: tracking" in texts
        assert "unplugged or failed" in texts and "reconnecting" in texts


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_no_drawn_panel_has_text_reaching_its_edge(size):
    """Drawn panels keep a background border: text cut off by a panel too small for it shows
    as text pixels on the panel's edge."""
    width, height = size
    for state in (BUSY, RESULTS):
        for panel in Hud().panels(state, width, height):
            assert 0 <= panel.x and panel.x + panel.image.width <= width, f"{panel.name} leaves the window"
            assert 0 <= panel.y and panel.y + panel.image.height <= height, f"{panel.name} leaves the window"
            if panel.name == "warnings":
                continue  # red boxes run to its edges
            pixels = np.asarray(panel.image)[..., :3].astype(int)
            edge = np.concatenate([pixels[:, :3].reshape(-1, 3), pixels[:, -3:].reshape(-1, 3)])
            text = (edge > 100).any(axis=1)  # text (white or grey) is bright; the background dark
            assert not text.any(), f"{panel.name} at {width}x{height}: text runs into the panel's edge"


def test_the_panels_grow_with_the_window_and_the_display_scale():
    small = {p.name: p for p in Hud().layout(BUSY, 1280, 720)}
    large = {p.name: p for p in Hud().layout(BUSY, 3840, 2160)}
    high_dpi = {p.name: p for p in Hud(scale=2.0).layout(BUSY, 1280, 720)}
    for name in ("stats", "gauge"):
        assert large[name].height == pytest.approx(3 * small[name].height, rel=0.15)
        assert high_dpi[name].height > 1.6 * small[name].height
    with pytest.raises(ValueError, match="scale"):
        Hud(scale=0.0)


def test_the_split_of_the_sprayed_concrete_adds_up_to_all_of_it():
    # overspray is part of the adhered concrete: on target = adhered - overspray
    state = HudState(sprayed_m3=1.0, adhered_m3=0.7, overspray_m3=0.15, rebound_m3=0.25, fallout_m3=0.05)
    on_target, overspray, rebound, fallout = state.split_m3()
    assert on_target == pytest.approx(0.55) and overspray == pytest.approx(0.15)
    assert sum(state.split_m3()) == pytest.approx(state.sprayed_m3)
    shares = split_percent(state.split_m3())
    assert shares == (55, 15, 25, 5)
    assert sum(split_percent((1.0, 1.0, 1.0, 0.0))) == 100  # thirds round to 100, not 99
    assert split_percent((0.0, 0.0, 0.0, 0.0)) is None

    stats = next(p for p in Hud().layout(state, 1280, 720) if p.name == "stats")
    legend = [line.text for line in stats.lines if line.swatch is not None]
    assert [text.split()[-2] for text in legend] == ["55", "15", "25", "5"]
    assert [text.rsplit(None, 2)[0] for text in legend] == [label for label, _ in SPLIT_PARTS]
    # the bar: one segment per part, lengths in proportion, together the bar's full length
    frame, *segments = stats.shapes
    full = frame.rect[2] - frame.rect[0]
    lengths = [s.rect[2] - s.rect[0] for s in segments]
    assert sum(lengths) == pytest.approx(full, abs=2)
    assert lengths == pytest.approx([full * f for f in (0.55, 0.15, 0.25, 0.05)], abs=2)


def test_the_loss_banner_says_why_in_full_at_every_size():
    state = HudState(warnings=(LOSS,))
    for width, height in SIZES:
        warnings = next(p for p in Hud().layout(state, width, height) if p.name == "warnings")
        assert " ".join(line.text for line in warnings.lines) == LOSS


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_results_screen_s_thickness_map_stays_clear_of_the_gauge(size, tmp_path):
    # a tall map (a high wall) scales down into the room above the gauge instead of over it
    from PIL import Image

    picture = tmp_path / "thickness_map.png"
    Image.new("RGB", (400, 1000), (40, 160, 60)).save(picture)
    width, height = size
    layout = {p.name: p for p in Hud().layout(HudState(results=RESULTS.results, results_image=str(picture)),
                                              width, height)}
    results, gauge = layout["results"], layout["gauge"]
    assert results.picture_rect is not None
    assert results.y + results.height <= gauge.y
    assert results.y >= 0 and results.picture_rect[3] - results.picture_rect[1] > height // 3
