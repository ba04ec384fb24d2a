"""The colours of SOE's documents, one set for the text, the tables and the charts."""

from __future__ import annotations

from reportlab.lib import colors

INK = colors.HexColor("#1f2933")  # text
MUTED = colors.HexColor("#6b7280")  # labels, captions, axes' numbers
RULE = colors.HexColor("#d1d5db")  # table rules
HEAD_FILL = colors.HexColor("#f3f4f6")  # table heads
GRID = colors.HexColor("#e5e7eb")  # chart grid lines
ACCENT = colors.HexColor("#1d5fa8")  # headings, a chart's recorded line
GOOD = colors.HexColor("#15803d")  # met, passed, verified; the tunnel outline
BAD = colors.HexColor("#b91c1c")  # not met, failed, rejected
PENDING = colors.HexColor("#b45309")  # awaiting
THRESHOLD = colors.HexColor("#c2410c")  # a chart's threshold line
