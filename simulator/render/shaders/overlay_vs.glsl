// A screen-space textured rectangle (HUD panels); rect = x, y, width, height in pixels
// from the top left of the viewport.
uniform vec4 rect;
uniform vec2 viewport_size;

out vec2 v_uv;

void main() {
    vec2 corner = vec2(float(gl_VertexID & 1), float((gl_VertexID >> 1) & 1));
    vec2 pixel = rect.xy + corner * rect.zw;
    v_uv = corner;
    gl_Position = vec4(pixel.x / viewport_size.x * 2.0 - 1.0, 1.0 - pixel.y / viewport_size.y * 2.0, 0.0, 1.0);
}
