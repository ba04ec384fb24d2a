// Depth only (see edge_mark_vs.glsl).
void main() {
}
